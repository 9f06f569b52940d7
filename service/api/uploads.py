"""Accepting an uploaded recording: inspect it in a worker, then store it."""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import UploadFile

from service.jobs import tasks
from service.jobs.executor import Executor, WorkerCrashedError
from service.jobs.options import READER_CHOICES
from service.problems import InvalidInputProblem, raise_problem
from service.store import RecordingRecord, Store
from service.store.recordings import sha256_hex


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
    pool: Executor,
    max_bytes: int,
) -> RecordingRecord:
    """Inspect ``data`` in a worker (415/422 if unreadable) and store it with what was found."""
    record, _ = await store_recording(
        data, filename, reader, store=store, pool=pool, max_bytes=max_bytes
    )
    return record


async def store_recording(
    data: bytes,
    filename: str,
    reader: dict[str, Any],
    *,
    store: Store,
    pool: Executor,
    max_bytes: int,
) -> tuple[RecordingRecord, bool]:
    """Store ``data`` once per SHA-256; return the recording and whether it is new.

    Bytes already stored are not inspected again, unless the reader fields choose a
    stream other than the stored choice (the choice is checked at once, 422 if bad).
    """
    known = await asyncio.to_thread(store.recordings.find, sha256_hex(data))
    chose = any(reader.get(k) for k in READER_CHOICES)
    if known is not None and (not chose or known.info.get("reader") == reader):
        return known, False
    outcome = await _inspect(data, reader, pool=pool, max_bytes=max_bytes)
    if known is not None:
        return known, False
    info = {
        "streams": outcome["streams"],
        "warnings": outcome["warnings"],
        "reader": reader,
        "filename": filename,
        "selected": outcome.get("selected"),
    }
    return await asyncio.to_thread(store.recordings.add_or_get, data, outcome["format"], info)


async def _inspect(
    data: bytes, reader: dict[str, Any], *, pool: Executor, max_bytes: int
) -> dict[str, Any]:
    """What a worker finds in ``data``; raises the problem if it cannot be read."""
    try:
        outcome = await pool.run(tasks.inspect_recording, data, {**reader, "max_bytes": max_bytes})
    except WorkerCrashedError as exc:
        raise_problem(
            {"type": "worker-crashed", "title": "Worker crashed", "status": 500, "detail": str(exc)}
        )
    if not outcome["ok"]:
        raise_problem(outcome["problem"])
    return outcome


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
        "selected": record.info.get("selected"),
    }
