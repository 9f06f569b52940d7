"""``/segmentations``: queue a segmentation job, poll it, list recent ones, export results.

``POST`` takes an optional ``Idempotency-Key`` header: the same key with the same content
(the recording's SHA-256 and every option) answers 200 with the job created first; the
same key with other content is a 409 problem.
"""

from __future__ import annotations

import asyncio
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, Header, Query, Response, UploadFile, status

from engine import SegmentOptions
from service.api.deps import (
    Offset,
    PoolDep,
    ReaderDep,
    RunnerDep,
    SettingsDep,
    StoreDep,
    option_error,
)
from service.api.routes import problem_responses
from service.api.schemas import (
    JobStatus,
    SegmentationAccepted,
    SegmentationList,
    SegmentationPublic,
    SegmentationSummary,
)
from service.api.uploads import read_upload, store_recording
from service.jobs import results
from service.jobs.callbacks import check_callback_target, check_callback_url
from service.jobs.documents import job_resource, summary_fields
from service.jobs.options import (
    MAX_SECONDS,
    READER_CHOICES,
    OptionError,
    confidence_option,
    segment_window,
    stored_reader,
)
from service.problems import ApiProblem, ConflictProblem, InvalidInputProblem
from service.store import LibraryRecord, RecordingRecord
from service.store.jobs import IdempotencyConflictError
from service.store.recordings import sha256_hex

router = APIRouter(
    prefix="/segmentations", tags=["segmentations"], responses=problem_responses(401)
)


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
    min_duration: Annotated[
        float | None,
        Form(gt=0, le=MAX_SECONDS, description="Shortest piece, seconds (default: the engine's)"),
    ] = None,
    max_duration: Annotated[
        float | None,
        Form(gt=0, le=MAX_SECONDS, description="Longest piece, seconds (default: the engine's)"),
    ] = None,
    min_confidence: Annotated[
        float | None,
        Form(
            ge=0,
            le=1,
            description="Mark segments whose confidence is below it uncertain (0 to 1)",
        ),
    ] = None,
    callback_url: Annotated[
        str | None, Form(description="http(s) URL POSTed the job, signed, when it ends")
    ] = None,
    idempotency_key: Annotated[
        str | None,
        Header(description="Repeat a request safely: same key and content -> the same job"),
    ] = None,
) -> SegmentationAccepted:
    """Segment ``file`` or ``recording`` against ``library``; poll the ``Location`` returned."""
    if (file is None) == (recording is None):
        raise InvalidInputProblem(
            "send exactly one of the fields 'file' and 'recording'",
            slug="file-or-recording",
            title="File or recording",
        )
    key = _check_key(idempotency_key)
    callback = check_callback_url(callback_url, settings.callback_secret)
    await check_callback_target(callback, runner.callbacks.policy)
    try:
        window = segment_window(min_duration, max_duration)
        labels = confidence_option(min_confidence)
    except OptionError as exc:
        raise option_error(exc) from exc
    segment = SegmentOptions(
        method=method,
        search=search,
        learn=(method == "dmp") if learn is None else learn,
        threshold=threshold,
        **window,
        **labels,
    )
    segment_fields = {
        "method": segment.method,
        "search": segment.search,
        "learn": segment.learn,
        "threshold": segment.threshold,
        **window,
        **labels,
    }
    data = await read_upload(file, "file") if file is not None else None
    if data is not None:
        digest = sha256_hex(data)
    else:
        digest = (await asyncio.to_thread(store.recordings.get, recording)).sha256
    request_hash = results.request_hash(digest, library, segment_fields, reader, callback)
    if key is not None and (replay := await _replay(store, key, request_hash, response)):
        return replay
    lib = await asyncio.to_thread(store.libraries.get, library)
    if data is not None:
        record, _ = await store_recording(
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
        fields = stored_reader(reader, record.info.get("reader", {}))
    _check_streams(record, lib, fields)
    options = {"reader": fields, "segment": segment_fields}
    if key is None:
        job = await asyncio.to_thread(
            store.jobs.create, lib.name, record.id, options, callback_url=callback
        )
    else:
        try:
            job, created = await asyncio.to_thread(
                store.jobs.create_idempotent,
                key,
                request_hash,
                lib.name,
                record.id,
                options,
                callback_url=callback,
            )
        except IdempotencyConflictError as exc:
            raise _key_conflict(str(exc)) from exc
        if not created:  # a concurrent request with the same key won the race
            return _replayed(job.id, job.status, response)
    runner.submit(job.id)
    response.headers["Location"] = f"/segmentations/{job.id}"
    return SegmentationAccepted(id=job.id, status="queued")


def _check_key(key: str | None) -> str | None:
    """An ``Idempotency-Key`` of 1 to 200 printable ASCII characters, or a 400 problem."""
    if key is None:
        return None
    if not 1 <= len(key) <= 200 or not key.isascii() or not key.isprintable():
        raise ApiProblem(
            "Idempotency-Key must be 1 to 200 printable ASCII characters",
            slug="invalid-idempotency-key",
            title="Invalid idempotency key",
            status=400,
        )
    return key


def _key_conflict(detail: str) -> ConflictProblem:
    return ConflictProblem(detail, slug="idempotency-key-reused", title="Idempotency key reused")


async def _replay(
    store: StoreDep, key: str, request_hash: str, response: Response
) -> SegmentationAccepted | None:
    """The job an earlier request with ``key`` created (409 if its content differed)."""
    found = await asyncio.to_thread(store.jobs.find_idempotent, key)
    if found is None:
        return None
    stored_hash, job = found
    if stored_hash != request_hash:
        raise _key_conflict(
            f"the Idempotency-Key {key!r} was already used for a different request "
            f"(job {job.id}); use a new key for different content or options"
        )
    return _replayed(job.id, job.status, response)


def _replayed(job_id: str, job_status: str, response: Response) -> SegmentationAccepted:
    """200 with the existing job's id and ``Location``."""
    response.status_code = status.HTTP_200_OK
    response.headers["Location"] = f"/segmentations/{job_id}"
    response.headers["Idempotent-Replayed"] = "true"
    return SegmentationAccepted(id=job_id, status=job_status)


def _check_streams(record: RecordingRecord, library: LibraryRecord, reader: dict[str, Any]) -> None:
    """Refuse at once a recording whose chosen (or only) stream has the wrong number of DOF."""
    streams = record.info.get("streams", [])
    selected = record.info.get("selected")
    chose = any(reader.get(k) for k in READER_CHOICES)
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
    return job_resource(store.jobs.get(id), runner.progress(id), store.callbacks.get(id))


@router.get("", response_model=SegmentationList, summary="List recent segmentations")
def list_segmentations(
    store: StoreDep,
    runner: RunnerDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Offset = 0,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
) -> SegmentationList:
    """The most recent jobs first, without their results."""
    jobs, total = store.jobs.list(limit=limit, offset=offset, status=status_)
    items = [SegmentationSummary(**summary_fields(j, runner.progress(j.id))) for j in jobs]
    return SegmentationList(items=items, total=total, limit=limit, offset=offset)


@router.get(
    "/{id}/segments.csv",
    summary="A finished job's segments as CSV",
    response_class=Response,
    responses={
        200: {"content": {"text/csv": {}}, "description": "One row per segment"},
        **problem_responses(404, 409),
    },
)
def get_segments_csv(id: str, store: StoreDep) -> Response:
    """One row per segment: ``start,end,t_start,t_end,primitive_id,primitive_name,learned,
    score,tau``, then ``confidence,runner_up_id,runner_up_name,margin,margin_new,uncertain``
    and ``run`` (the index of its run in ``runs.csv``)."""
    job = store.jobs.get(id)
    return _csv(results.segments_csv(results.finished_result(job)), f"{id}.segments.csv")


@router.get(
    "/{id}/runs.csv",
    summary="A finished job's runs as CSV",
    response_class=Response,
    responses={
        200: {"content": {"text/csv": {}}, "description": "One row per run"},
        **problem_responses(404, 409),
    },
)
def get_runs_csv(id: str, store: StoreDep) -> Response:
    """One row per run of consecutive segments of one primitive: ``run,start,end,t_start,
    t_end,primitive_id,primitive_name,learned,first,count``."""
    job = store.jobs.get(id)
    return _csv(results.runs_csv(results.finished_result(job)), f"{id}.runs.csv")


def _csv(text: str, filename: str) -> Response:
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.get(
    "/{id}/annotated.mcap",
    summary="The MCAP recording with a /dmpseg/segments channel",
    response_class=Response,
    responses={
        200: {"content": {"application/x-mcap": {}}, "description": "Original + segments"},
        **problem_responses(404, 409),
    },
)
async def get_annotated_mcap(id: str, store: StoreDep) -> Response:
    """Every schema, channel and message of the upload plus one JSON message per segment."""
    from service.outputs.annotate import annotate_mcap

    job = await asyncio.to_thread(store.jobs.get, id)
    result = results.finished_result(job)
    record = await asyncio.to_thread(store.recordings.get, job.recording_id)
    results.require_mcap(record, id)
    data = await asyncio.to_thread(store.recordings.data, record.id)
    annotated = await asyncio.to_thread(annotate_mcap, data, result, job.library)
    return Response(
        annotated,
        media_type="application/x-mcap",
        headers={"Content-Disposition": f'attachment; filename="{id}.annotated.mcap"'},
    )
