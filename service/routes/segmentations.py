"""``/segmentations``: queue a segmentation job, poll it, list recent ones."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, Query, Response, UploadFile, status

from engine.result import SegmentOptions
from service.deps import PoolDep, ReaderDep, RunnerDep, SettingsDep, StoreDep
from service.problems import InvalidInputProblem
from service.routes import problem_responses
from service.schemas import (
    JobStatus,
    SegmentationAccepted,
    SegmentationList,
    SegmentationPublic,
    SegmentationSummary,
)
from service.store import JobRecord, LibraryRecord, RecordingRecord
from service.uploads import inspect_and_store, read_upload

router = APIRouter(
    prefix="/segmentations", tags=["segmentations"], responses=problem_responses(401)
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
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
    }


@router.post(
    "",
    response_model=SegmentationAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    summary="Queue a segmentation",
    responses=problem_responses(400, 404, 413, 415, 422, 500),
)
async def create_segmentation(
    library: Annotated[str, Form(description="Library to segment against")],
    reader: ReaderDep,
    store: StoreDep,
    pool: PoolDep,
    runner: RunnerDep,
    settings: SettingsDep,
    response: Response,
    file: Annotated[UploadFile | None, File(description="A CSV or MCAP recording")] = None,
    recording: Annotated[str | None, Form(description="Id of an uploaded recording")] = None,
    method: Annotated[Literal["dmp", "dtw"], Form()] = "dmp",
    search: Annotated[Literal["greedy", "global"], Form()] = "global",
    learn: Annotated[
        bool | None, Form(description="Learn unknown pieces (default: true for dmp, false for dtw)")
    ] = None,
    threshold: Annotated[float | None, Form(description="Match threshold l_min")] = None,
) -> SegmentationAccepted:
    """Segment ``file`` or ``recording`` against ``library``; poll the ``Location`` returned."""
    if (file is None) == (recording is None):
        raise InvalidInputProblem(
            "send exactly one of the fields 'file' and 'recording'",
            slug="file-or-recording",
            title="File or recording",
        )
    lib = await asyncio.to_thread(store.libraries.get, library)
    segment = SegmentOptions(
        method=method,
        search=search,
        learn=(method == "dmp") if learn is None else learn,
        threshold=threshold,
    )
    if file is not None:
        data = await read_upload(file, "file")
        record = await inspect_and_store(
            data,
            file.filename or "recording",
            reader,
            store=store,
            pool=pool,
            max_bytes=settings.max_upload_bytes,
        )
        fields = reader
    else:
        record = await asyncio.to_thread(store.recordings.get, recording)
        stored = record.info.get("reader", {})
        fields = {k: reader.get(k) if reader.get(k) is not None else stored.get(k) for k in reader}
    _check_streams(record, lib, fields)
    options = {
        "reader": fields,
        "segment": {
            "method": segment.method,
            "search": segment.search,
            "learn": segment.learn,
            "threshold": segment.threshold,
        },
    }
    job = await asyncio.to_thread(store.jobs.create, lib.name, record.id, options)
    runner.submit(job.id)
    response.headers["Location"] = f"/segmentations/{job.id}"
    return SegmentationAccepted(id=job.id, status="queued")


def _check_streams(record: RecordingRecord, library: LibraryRecord, reader: dict[str, Any]) -> None:
    """Refuse at once a recording whose chosen (or only) stream has the wrong number of DOF."""
    streams = record.info.get("streams", [])
    selected = record.info.get("selected")
    chose = any(reader.get(k) for k in ("topic", "body", "columns"))
    if selected and chose and reader == record.info.get("reader"):
        dof, what = selected["dof"], "the chosen stream"
    elif len(streams) == 1 and not chose:
        dof, what = streams[0]["dof"], f"the stream {streams[0]['name']!r}"
    else:
        return
    if dof != library.dof:
        raise InvalidInputProblem(
            f"{what} of the recording has {dof} degrees of freedom but library "
            f"{library.name!r} holds {library.dof}-DOF primitives",
            slug="dof-mismatch",
            title="DOF mismatch",
        )


@router.get(
    "/{id}",
    response_model=SegmentationPublic,
    summary="Poll a segmentation",
    responses=problem_responses(404),
)
def get_segmentation(id: str, store: StoreDep, runner: RunnerDep) -> SegmentationPublic:
    """Status, progress and, when finished, the error or the segments."""
    job = store.jobs.get(id)
    return SegmentationPublic(
        **summary_fields(job, runner.progress(id)), error=job.error, result=job.result
    )


@router.get("", response_model=SegmentationList, summary="List recent segmentations")
def list_segmentations(
    store: StoreDep,
    runner: RunnerDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0)] = 0,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
) -> SegmentationList:
    """The most recent jobs first, without their results."""
    jobs, total = store.jobs.list(limit=limit, offset=offset, status=status_)
    items = [SegmentationSummary(**summary_fields(j, runner.progress(j.id))) for j in jobs]
    return SegmentationList(items=items, total=total, limit=limit, offset=offset)
