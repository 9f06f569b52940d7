"""``/recordings``: upload a recording once, see what is in it, segment it many times.

Recordings are keyed by the SHA-256 of their bytes: uploading bytes already stored
answers 200 with the stored recording instead of storing them twice, and
``GET /recordings?sha256=...`` tells a client whether it needs to upload at all.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Query, Response, UploadFile, status

from service.api.deps import Offset, PoolDep, ReaderDep, SettingsDep, StoreDep
from service.api.routes import problem_responses
from service.api.schemas import RecordingList, RecordingPublic
from service.api.uploads import read_upload, recording_document, store_recording

router = APIRouter(prefix="/recordings", tags=["recordings"], responses=problem_responses(401))


@router.post(
    "",
    response_model=RecordingPublic,
    status_code=status.HTTP_201_CREATED,
    summary="Upload a recording",
    responses={
        200: {"model": RecordingPublic, "description": "These bytes were already stored"},
        **problem_responses(400, 413, 415, 422, 500),
    },
)
async def upload_recording(
    file: Annotated[UploadFile, File(description="A CSV or MCAP recording")],
    reader: ReaderDep,
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    response: Response,
) -> RecordingPublic:
    """Store a recording and report its format, position streams and reader warnings."""
    data = await read_upload(file, "file")
    record, created = await store_recording(
        data,
        file.filename or "recording",
        reader,
        store=store,
        pool=pool,
        max_bytes=settings.max_upload_bytes,
    )
    if not created:
        response.status_code = status.HTTP_200_OK
    response.headers["Location"] = f"/recordings/{record.id}"
    return RecordingPublic(**recording_document(record))


@router.get("", response_model=RecordingList, summary="List or find recordings")
def list_recordings(
    store: StoreDep,
    sha256: Annotated[
        str | None,
        Query(pattern=r"^[0-9a-fA-F]{64}$", description="Only the recording with these bytes"),
    ] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Offset = 0,
) -> RecordingList:
    """Recordings newest first, or the one whose bytes have the SHA-256 ``sha256``."""
    records, total = store.recordings.list(limit=limit, offset=offset, sha256=sha256)
    items = [RecordingPublic(**recording_document(r)) for r in records]
    return RecordingList(items=items, total=total, limit=limit, offset=offset)


@router.get(
    "/{id}",
    response_model=RecordingPublic,
    summary="Show a recording",
    responses=problem_responses(404),
)
def get_recording(id: str, store: StoreDep) -> RecordingPublic:
    """What was found in an uploaded recording."""
    return RecordingPublic(**recording_document(store.recordings.get(id)))
