"""Helpers of the segmentation routes: request fingerprints and result exports."""

from __future__ import annotations

import csv
import hashlib
import io
import json
from typing import Any

from service.problems import ConflictProblem, NotFoundProblem
from service.store import JobRecord, RecordingRecord

CSV_COLUMNS = (
    "start",
    "end",
    "t_start",
    "t_end",
    "primitive_id",
    "primitive_name",
    "learned",
    "score",
    "tau",
    "confidence",
    "runner_up_id",
    "runner_up_name",
    "margin",
    "margin_new",
    "uncertain",
    "run",
)
RUN_COLUMNS = (
    "run",
    "start",
    "end",
    "t_start",
    "t_end",
    "primitive_id",
    "primitive_name",
    "learned",
    "first",
    "count",
)


def request_hash(
    sha256: str,
    library: str,
    segment: dict[str, Any],
    reader: dict[str, Any],
    callback_url: str | None,
) -> str:
    """Fingerprint of a ``POST /segmentations``: the recording's bytes and every option."""
    document = {
        "sha256": sha256,
        "library": library,
        "segment": segment,
        "reader": reader,
        "callback_url": callback_url,
    }
    canonical = json.dumps(document, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def finished_result(job: JobRecord) -> dict[str, Any]:
    """The result of a succeeded job; a 409 problem while it runs or if it failed."""
    if job.status == "succeeded" and job.result is not None:
        return job.result
    if job.status == "failed":
        title = (job.error or {}).get("title", "failed")
        raise ConflictProblem(
            f"segmentation {job.id} failed ({title}); it has no segments",
            slug="job-failed",
            title="Job failed",
        )
    raise ConflictProblem(
        f"segmentation {job.id} is {job.status}; its results exist once it has succeeded",
        slug="job-not-finished",
        title="Job not finished",
    )


def require_mcap(record: RecordingRecord, job_id: str) -> None:
    """404 problem unless the job's recording is an MCAP file."""
    if record.format != "mcap":
        raise NotFoundProblem(
            f"segmentation {job_id} was run on a {record.format.upper()} recording; "
            "annotated.mcap exists for MCAP uploads only (use segments.csv)",
            slug="not-an-mcap-recording",
            title="Not an MCAP recording",
        )


def run_of_segments(result: dict[str, Any]) -> list[int | None]:
    """Per segment, the index of the run it belongs to (``None`` in results without runs)."""
    index: list[int | None] = [None] * len(result.get("segments", []))
    for i, run in enumerate(result.get("runs", [])):
        for k in range(run["first"], min(run["first"] + run["count"], len(index))):
            index[k] = i
    return index


def _table(columns: tuple[str, ...], rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        values = [row.get(column) for column in columns]
        writer.writerow(["" if value is None else _cell(value) for value in values])
    return buffer.getvalue()


def segments_csv(result: dict[str, Any]) -> str:
    """The segments of a result as CSV, one row per segment, with a header."""
    runs = run_of_segments(result)
    rows = [{**seg, "run": run} for seg, run in zip(result.get("segments", []), runs, strict=True)]
    return _table(CSV_COLUMNS, rows)


def runs_csv(result: dict[str, Any]) -> str:
    """The runs of a result as CSV, one row per run, with a header."""
    return _table(RUN_COLUMNS, [{**run, "run": i} for i, run in enumerate(result.get("runs", []))])


def _cell(value: Any) -> str:
    """A CSV cell: booleans as ``true``/``false``, floats with full precision."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)
