"""Accepting an uploaded recording: inspect it in a worker, then store it."""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import UploadFile

from service import tasks
from service.pool import WorkerCrashedError, WorkerPool
from service.problems import InvalidInputProblem, raise_problem
from service.store import RecordingRecord, Store


async def read_upload(file: UploadFile, field: str) -> bytes:
    """The bytes of an uploaded file (already capped by the upload middleware)."""
    data = await file.read()
    if not data:
        raise InvalidInputProblem(
            f"the file in field {field!r} is empty", slug="empty-file", title="Empty file"
        )
    return data


async def inspect_and_store(
    data: bytes,
    filename: str,
    reader: dict[str, Any],
    *,
    store: Store,
    pool: WorkerPool,
    max_bytes: int,
) -> RecordingRecord:
    """Inspect ``data`` in a worker (415/422 if unreadable) and store it with what was found."""
    try:
        outcome = await pool.run(tasks.inspect_recording, data, {**reader, "max_bytes": max_bytes})
    except WorkerCrashedError as exc:
        raise_problem(
            {"type": "worker-crashed", "title": "Worker crashed", "status": 500, "detail": str(exc)}
        )
    if not outcome["ok"]:
        raise_problem(outcome["problem"])
    info = {
        "streams": outcome["streams"],
        "warnings": outcome["warnings"],
        "reader": reader,
        "filename": filename,
    }
    return await asyncio.to_thread(store.recordings.add, data, outcome["format"], info)


def recording_document(record: RecordingRecord) -> dict[str, Any]:
    """The public form of a stored recording."""
    return {
        "id": record.id,
        "format": record.format,
        "size": record.size,
        "sha256": record.sha256,
        "created_at": record.created_at,
        "streams": record.info.get("streams", []),
        "warnings": record.info.get("warnings", []),
    }
