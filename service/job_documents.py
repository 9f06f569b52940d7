"""The public JSON of a segmentation job, shared by the routes and the callbacks."""

from __future__ import annotations

from typing import Any

from service.schemas import SegmentationPublic
from service.store import JobRecord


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
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
    }


def job_resource(job: JobRecord, progress: float | None = None) -> SegmentationPublic:
    """The job as ``GET /segmentations/{id}`` returns it."""
    return SegmentationPublic(**summary_fields(job, progress), error=job.error, result=job.result)
