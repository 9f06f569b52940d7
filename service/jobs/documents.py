"""The public JSON of a segmentation job, shared by the routes and the callbacks.

The job's pydantic models live here, below the API, so the runner and the callbacks
build the same document as ``GET /segmentations/{id}`` without importing the HTTP
layer; :mod:`service.api.schemas` re-exports them for the routes and the OpenAPI schema.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from service.store import CallbackRecord, JobRecord
from service.store.callbacks import redacted

JobStatus = Literal["queued", "running", "succeeded", "failed"]


class Problem(BaseModel):
    """An error, as RFC 9457 problem details (``application/problem+json``)."""

    model_config = ConfigDict(
        extra="allow",
        json_schema_extra={
            "examples": [
                {
                    "type": "https://dmpseg.dev/problems/not-found",
                    "title": "Not found",
                    "status": 404,
                    "detail": "no library named 'kitchen-4d'",
                }
            ]
        },
    )

    type: str = Field(description="URI naming the kind of problem")
    title: str
    status: int
    detail: str


class PosteriorPublic(BaseModel):
    """One hypothesis of a segment's label and its posterior probability."""

    primitive_id: int | None = Field(
        description="A primitive of the library; null for a primitive not in it ('new')"
    )
    name: str | None
    probability: float = Field(ge=0, le=1)


class SegmentPublic(BaseModel):
    """One recognised piece: samples ``start`` (first) to ``end`` (one past the last).

    The confidence fields are null (``posterior`` empty) for the DTW baseline and in
    results stored before they existed.
    """

    start: int
    end: int
    t_start: float
    t_end: float
    primitive_id: int | None
    primitive_name: str
    learned: bool = Field(description="True if the primitive was learned from this piece")
    score: float | None
    tau: float | None = Field(
        description="Fitted time scale, 1/s (a rhythmic primitive: one over its period)"
    )
    goal: list[float] = Field(description="Fitted goal (a rhythmic primitive: its centre)")
    fit_start: int | None = Field(
        default=None, description="Sample where the fitted start state applies"
    )
    fit_end: int | None = Field(
        default=None,
        description="Last sample of the piece the primitive was fitted to (a segment "
        "reported to end later also holds the rest that followed it)",
    )
    amplitude: list[float] | None = Field(
        default=None, description="Fitted amplitude per DOF of a rhythmic primitive"
    )
    confidence: float | None = Field(
        default=None,
        ge=0,
        le=1,
        description="Posterior probability of the label over the library's primitives "
        "and a new primitive",
    )
    runner_up_id: int | None = Field(
        default=None, description="The best alternative; null when it is a new primitive"
    )
    runner_up_name: str | None = Field(default=None, description="'new' for a new primitive")
    margin: float | None = Field(
        default=None,
        description="Log-likelihood ratio per sample (and DOF) against the runner-up",
    )
    margin_new: float | None = Field(
        default=None,
        description="Log-likelihood ratio per sample (and DOF) against a new primitive",
    )
    posterior: list[PosteriorPublic] = Field(
        default_factory=list, description="The most probable hypotheses, most probable first"
    )
    uncertain: bool = Field(
        default=False, description="confidence is below the job's min_confidence"
    )


class RunPublic(BaseModel):
    """Consecutive segments of one primitive: a repeated movement, or one phase."""

    start: int = Field(description="First sample of the run's first segment")
    end: int = Field(description="One past the last sample of its last segment")
    t_start: float
    t_end: float
    primitive_id: int | None
    primitive_name: str
    learned: bool = Field(description="True if its first segment learned the primitive")
    first: int = Field(description="Index of the run's first segment in segments")
    count: int = Field(ge=1, description="Segments in the run")


class PartPublic(BaseModel):
    """A gap-free part of the recording: samples ``start`` to ``end`` (one past the last)."""

    start: int
    end: int
    t_start: float = Field(description="Time of the first sample, s from sample 0")
    t_end: float = Field(description="Time of the last sample, s from sample 0")


class GapPublic(BaseModel):
    """A gap between two parts (longer than ``max_gap``, read with ``split``)."""

    t_start: float = Field(description="Last sample before the gap, s from sample 0")
    t_end: float = Field(description="First sample after the gap, s from sample 0")


class SegmentationResultPublic(BaseModel):
    """Segments sorted and covering the recording, and the primitives learned."""

    segments: list[SegmentPublic]
    runs: list[RunPublic] = Field(
        default_factory=list,
        description="Consecutive segments of one primitive merged, with their count "
        "(a gap between split parts ends a run)",
    )
    window: list[float] | None = Field(
        default=None,
        description="Shortest and longest segment of the run in seconds (the library's "
        "own, unless min_duration/max_duration were given)",
    )
    learned_primitives: list[int]
    n_samples: int
    sample_rate: float
    t0_ns: int | None = Field(
        default=None, description="Time of sample 0 in the recording's clock, in nanoseconds"
    )
    warnings: list[str]
    parts: list[PartPublic] = Field(
        default_factory=list,
        description="Gap-free parts segmented one by one (one part unless split)",
    )
    gaps: list[GapPublic] = Field(
        default_factory=list, description="Gaps between the parts; no segment spans one"
    )


class CallbackPublic(BaseModel):
    """The delivery of a job's ``callback_url`` (from the outbox)."""

    url: str = Field(description="The callback URL without its query")
    status: Literal["pending", "delivered", "failed"]
    attempts: int = Field(description="POSTs tried so far")
    last_error: str | None = Field(description="Why the last attempt failed")


class SegmentationSummary(BaseModel):
    """A job without its result."""

    id: str
    status: JobStatus
    progress: float = Field(ge=0, le=1)
    library: str
    recording: str
    library_version: int | None = Field(description="Library version the job used")
    attempts: int = Field(
        default=0, description="Times the job was started (a worker death starts it again)"
    )
    created_at: str
    started_at: str | None
    finished_at: str | None


class SegmentationPublic(SegmentationSummary):
    """A job with its error or result."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": "a3f1c9e07b2d4c5e9f0a1b2c3d4e5f60",
                    "status": "succeeded",
                    "progress": 1.0,
                    "library": "drawing-2d",
                    "recording": "5d0c3e2b9f6a4f0e8c1d2b3a4f5e6d7c",
                    "library_version": 7,
                    "created_at": "2025-01-01T12:00:00.000000Z",
                    "started_at": "2025-01-01T12:00:00.100000Z",
                    "finished_at": "2025-01-01T12:00:02.0Z",
                    "error": None,
                    "result": {
                        "segments": [
                            {
                                "start": 0,
                                "end": 130,
                                "t_start": 0.0,
                                "t_end": 1.29,
                                "primitive_id": 3,
                                "primitive_name": "circle",
                                "learned": False,
                                "score": 2.4,
                                "tau": 0.77,
                                "goal": [0.1, 0.05],
                                "fit_start": 0,
                                "fit_end": 129,
                                "amplitude": None,
                                "confidence": 0.97,
                                "runner_up_id": None,
                                "runner_up_name": "new",
                                "margin": 0.8,
                                "margin_new": 0.8,
                                "posterior": [
                                    {"primitive_id": 3, "name": "circle", "probability": 0.97},
                                    {"primitive_id": None, "name": "new", "probability": 0.03},
                                ],
                                "uncertain": False,
                            }
                        ],
                        "runs": [
                            {
                                "start": 0,
                                "end": 130,
                                "t_start": 0.0,
                                "t_end": 1.29,
                                "primitive_id": 3,
                                "primitive_name": "circle",
                                "learned": False,
                                "first": 0,
                                "count": 1,
                            }
                        ],
                        "window": [0.3, 3.0],
                        "learned_primitives": [],
                        "n_samples": 130,
                        "sample_rate": 100.0,
                        "warnings": [],
                    },
                }
            ]
        }
    )

    error: Problem | None
    result: SegmentationResultPublic | None
    callback: CallbackPublic | None = Field(
        default=None, description="The callback's delivery, for a job with a callback_url"
    )


def summary_fields(job: JobRecord, progress: float | None = None) -> dict[str, Any]:
    """The fields of a job shared by the list and the detail view."""
    value = job.progress if progress is None or job.status != "running" else progress
    return {
        "id": job.id,
        "status": job.status,
        "progress": value,
        "library": job.library,
        "recording": job.recording_id,
        "library_version": job.library_version,
        "attempts": job.attempts,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
    }


def job_resource(
    job: JobRecord, progress: float | None = None, callback: CallbackRecord | None = None
) -> SegmentationPublic:
    """The job as ``GET /segmentations/{id}`` returns it (``callback``: its outbox row)."""
    delivery = None
    if callback is not None:
        delivery = CallbackPublic(**callback.public())
    elif job.callback_url:  # not finished yet: the callback waits for the job's end
        delivery = CallbackPublic(
            url=redacted(job.callback_url), status="pending", attempts=0, last_error=None
        )
    return SegmentationPublic(
        **summary_fields(job, progress), error=job.error, result=job.result, callback=delivery
    )
