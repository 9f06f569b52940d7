"""Request and response bodies of the HTTP API (pydantic), with examples.

Create / update / public models are separate: what a client sends is never the stored
row, and what the API returns never exposes more than the public fields.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

# The job's models are defined with the job documents (below the API, for the runner and
# the callbacks) and re-exported here with the other bodies.
from service.jobs.documents import JobStatus as JobStatus
from service.jobs.documents import PosteriorPublic as PosteriorPublic
from service.jobs.documents import Problem as Problem
from service.jobs.documents import RunPublic as RunPublic
from service.jobs.documents import SegmentationPublic as SegmentationPublic
from service.jobs.documents import SegmentationResultPublic as SegmentationResultPublic
from service.jobs.documents import SegmentationSummary as SegmentationSummary
from service.jobs.documents import SegmentPublic as SegmentPublic

LIBRARY_NAME = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
Origin = Literal["demonstrations", "learned", "imported"]


class Health(BaseModel):
    """Liveness of the service."""

    status: Literal["ok"] = "ok"
    version: str


class Ready(BaseModel):
    """Readiness: the database answers and the executor has a live worker."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "status": "ready",
                    "version": "0.1.0",
                    "database": "ok",
                    "executor": "local",
                    "workers": 2,
                    "warm": True,
                }
            ]
        }
    )

    status: Literal["ready"] = "ready"
    version: str
    database: Literal["ok"] = "ok"
    executor: str = Field(description="`local` or `dask`")
    workers: int = Field(description="Live worker processes (local) or Dask workers")
    warm: bool = Field(
        default=True,
        description="The first warm-up of the workers has ended (kernels loaded, the "
        "tables of the libraries in use built); /ready is 503 until then",
    )


# --- libraries -------------------------------------------------------------------------


class LibraryCreate(BaseModel):
    """A new, empty library."""

    model_config = ConfigDict(
        extra="forbid", json_schema_extra={"examples": [{"name": "arm-3d", "dof": 3}]}
    )

    name: str = Field(pattern=LIBRARY_NAME, description="Unique name, used in URLs")
    dof: int = Field(ge=1, le=64, description="Degrees of freedom of every primitive in it")


class LibraryPublic(BaseModel):
    """A library of primitives of one number of degrees of freedom."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "name": "drawing-2d",
                    "dof": 2,
                    "version": 7,
                    "n_primitives": 5,
                    "created_at": "2025-01-01T12:00:00.000000Z",
                    "updated_at": "2025-01-01T12:05:00.000000Z",
                }
            ]
        }
    )

    name: str
    dof: int
    version: int = Field(description="Incremented on every change of its primitives")
    n_primitives: int
    created_at: str
    updated_at: str


class LibraryList(BaseModel):
    """All libraries."""

    items: list[LibraryPublic]
    total: int


# --- primitives ------------------------------------------------------------------------


class DurationSummary(BaseModel):
    """Mean, shortest and longest of the demonstrations' durations, in seconds."""

    mean: float
    min: float
    max: float


class DemonstrationsSummary(BaseModel):
    """What a primitive's training demonstrations showed (``parameters.demonstrations``)."""

    n: int = Field(description="Demonstrations the primitive was trained from")
    duration: DurationSummary = Field(
        description="Of each demonstration; of each unit of a repeated movement, each "
        "period of a rhythmic primitive"
    )
    repetitions: list[int] = Field(
        description="Per demonstration, the units (cycles, for a rhythmic primitive) it held"
    )
    residual: list[float] = Field(
        description="Training residual per DOF: RMS difference between the demonstrations "
        "and the primitive's rollout, relative to their extent"
    )
    held_out: list[float] | None = Field(
        description="The same residual on demonstrations left out of the fit (null when "
        "they could not be split)"
    )
    start_speed: float | None = Field(
        default=None,
        description="Median speed at the demonstrations' first sample over their peak "
        "speed (0: they start at rest); cuts before this primitive move to where the "
        "recording reaches it. Null for a learned primitive or an older document",
    )
    end_speed: float | None = Field(
        default=None,
        description="Median speed at the demonstrations' last sample over their peak "
        "speed (0: they end at rest). A rhythmic primitive whose demonstrations all start "
        "(end) at 0.2 or more explains no piece that starts (ends) at rest, below a tenth "
        "of the piece's peak speed. Null for a learned primitive or an older document",
    )
    pauses_inside: bool | None = Field(
        default=None,
        description="Whether most demonstrations stop on their way (a full stop with "
        "movement before and after it). When no primitive of a library pauses inside, a "
        "new piece that runs through a stop is cut there before it is learned. Null for "
        "a learned primitive or an older document",
    )


class PrimitivePublic(BaseModel):
    """A primitive's summary."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": 3,
                    "library": "drawing-2d",
                    "name": "circle",
                    "dof": 2,
                    "n_basis": 20,
                    "origin": "demonstrations",
                    "kind": "discrete",
                    "demonstrations": {
                        "n": 10,
                        "duration": {"mean": 1.2, "min": 1.0, "max": 1.5},
                        "repetitions": [1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
                        "residual": [0.012, 0.015],
                        "held_out": [0.02, 0.022],
                        "start_speed": 0.01,
                        "end_speed": 0.02,
                        "pauses_inside": False,
                    },
                    "created_at": "2025-01-01T12:00:00.000000Z",
                }
            ]
        }
    )

    id: int
    library: str
    name: str
    dof: int
    n_basis: int
    origin: Origin
    kind: Literal["discrete", "rhythmic"] = Field(
        description="A point-to-point DMP, or a rhythmic one (a limit cycle)"
    )
    demonstrations: DemonstrationsSummary | None = Field(
        description="Null for a primitive imported from a document exported before they were kept"
    )
    created_at: str


class PrimitiveDetail(PrimitivePublic):
    """A primitive with everything the engine needs: the export / import document."""

    parameters: dict[str, Any] = Field(
        description=(
            "Engine parameters (Primitive.to_dict): weights, delta_g, scaled, noise, duration "
            "(nominal 1/tau), goal, start, template and template_dt for DTW, gains"
        )
    )


class PrimitiveImport(BaseModel):
    """A primitive document as ``GET .../primitives/{id}`` returns it; extra fields ignored."""

    model_config = ConfigDict(
        extra="ignore",
        json_schema_extra={
            "examples": [
                {
                    "name": "circle",
                    "parameters": {"version": 1, "weights": [[0.0, 0.0]], "...": "..."},
                }
            ]
        },
    )

    name: str | None = Field(
        default=None, min_length=1, max_length=100, description="Defaults to parameters.name"
    )
    parameters: dict[str, Any]


class PrimitiveUpdate(BaseModel):
    """A rename."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"name": "wipe"}]})

    name: str = Field(min_length=1, max_length=100)


class PrimitiveList(BaseModel):
    """A page of a library's primitives."""

    items: list[PrimitivePublic]
    total: int
    limit: int
    offset: int


class RolloutRequest(BaseModel):
    """Where the generated movement starts and ends, how long it takes, how finely sampled."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"start": [0.0, 0.0], "goal": [0.1, 0.05], "duration": 1.2, "rate": 100}]
        },
    )

    start: list[float] | None = Field(
        default=None,
        description="Defaults to the nominal start (a rhythmic primitive starts at the "
        "phase of its cycle closest to it)",
    )
    goal: list[float] | None = Field(
        default=None,
        description="Defaults to the nominal goal (a rhythmic primitive: the centre of its cycle)",
    )
    duration: float | None = Field(
        default=None,
        gt=0,
        le=600,
        description="Seconds; defaults to the nominal duration (a rhythmic primitive: its period)",
    )
    rate: float = Field(default=100.0, gt=0, le=10_000, description="Samples per second")
    cycles: float | None = Field(
        default=None,
        gt=0,
        le=1000,
        description="Rhythmic primitives only: cycles to generate (default 1)",
    )


class RolloutResponse(BaseModel):
    """The trajectory the primitive generates."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"t": [0.0, 0.01], "positions": [[0.0, 0.0], [0.001, 0.0004]]}]
        }
    )

    t: list[float] = Field(description="Seconds from the start, t[i] = i / rate")
    positions: list[list[float]] = Field(description="shape (n_steps, dof)")


# --- recordings ------------------------------------------------------------------------


class StreamPublic(BaseModel):
    """One position stream found in a recording."""

    name: str
    dof: int
    n_samples: int
    sample_rate: float
    units: str
    channels: list[str] = []


class SelectedPublic(BaseModel):
    """The stream the reader fields of the upload chose, as read (resampled, gaps handled)."""

    dof: int
    n_samples: int = Field(description="Samples after resampling, over every part")
    sample_rate: float
    parts: int = Field(default=1, description="Gap-free parts (more than 1 with split)")


class RecordingPublic(BaseModel):
    """An uploaded recording and what the readers found in it."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": "5d0c3e2b9f6a4f0e8c1d2b3a4f5e6d7c",
                    "format": "csv",
                    "size": 48213,
                    "sha256": "9f86d0...",
                    "created_at": "2025-01-01T12:00:00.000000Z",
                    "streams": [
                        {
                            "name": "drawing_sequence.csv",
                            "dof": 2,
                            "n_samples": 1200,
                            "sample_rate": 100.0,
                            "units": "m",
                            "channels": ["x", "y"],
                        }
                    ],
                    "warnings": [],
                }
            ]
        }
    )

    id: str
    format: str
    size: int
    sha256: str
    created_at: str
    streams: list[StreamPublic]
    warnings: list[str]
    selected: SelectedPublic | None = Field(
        default=None,
        description="The stream the upload's reader fields chose (null when none was chosen)",
    )


# --- segmentations ---------------------------------------------------------------------


class SegmentationAccepted(BaseModel):
    """A queued segmentation job; poll its ``Location``."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"id": "a3f1c9e07b2d4c5e9f0a1b2c3d4e5f60", "status": "queued"}]
        }
    )

    id: str
    status: JobStatus


class RecordingList(BaseModel):
    """Stored recordings, newest first (``sha256`` finds the one with those bytes)."""

    items: list[RecordingPublic]
    total: int
    limit: int
    offset: int


class SegmentationList(BaseModel):
    """Recent jobs, newest first."""

    items: list[SegmentationSummary]
    total: int
    limit: int
    offset: int
