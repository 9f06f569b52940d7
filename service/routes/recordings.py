"""``/recordings``: upload a recording once, see what is in it, segment it many times."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Response, UploadFile, status

from service.deps import PoolDep, ReaderDep, SettingsDep, StoreDep
from service.routes import problem_responses
from service.schemas import RecordingPublic
from service.uploads import inspect_and_store, read_upload, recording_document

router = APIRouter(prefix="/recordings", tags=["recordings"], responses=problem_responses(401))


@router.post(
    "",
    response_model=RecordingPublic,
    status_code=status.HTTP_201_CREATED,
    summary="Upload a recording",
    responses=problem_responses(400, 413, 415, 422, 500),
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
    record = await inspect_and_store(
        data,
        file.filename or "recording",
        reader,
        store=store,
        pool=pool,
        max_bytes=settings.max_upload_bytes,
    )
    response.headers["Location"] = f"/recordings/{record.id}"
    return RecordingPublic(**recording_document(record))


@router.get(
    "/{id}",
    response_model=RecordingPublic,
    summary="Show a recording",
    responses=problem_responses(404),
)
def get_recording(id: str, store: StoreDep) -> RecordingPublic:
    """What was found in an uploaded recording."""
    return RecordingPublic(**recording_document(store.recordings.get(id)))
