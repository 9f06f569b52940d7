"""Uploaded recordings: bytes plus what the readers found in them."""

from __future__ import annotations

import hashlib
import json
import uuid
from typing import Any

from service.store.database import Database, utc_now
from service.store.errors import NotFoundError
from service.store.records import RecordingRecord


class RecordingRepository:
    """Queries on the ``recordings`` table."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def add(self, data: bytes, fmt: str, info: dict[str, Any]) -> RecordingRecord:
        """Store a recording's bytes and its ``info`` (streams, warnings, reader options)."""
        recording_id = uuid.uuid4().hex
        digest = hashlib.sha256(data).hexdigest()
        with self._db.transaction() as conn:
            conn.execute(
                "INSERT INTO recordings (id, sha256, format, size, bytes, info, created_at)"
                " VALUES (?, ?, ?, ?, ?, ?, ?)",
                (recording_id, digest, fmt, len(data), data, json.dumps(info), utc_now()),
            )
        return self.get(recording_id)

    def get(self, recording_id: str) -> RecordingRecord:
        """The recording's metadata (without bytes); :class:`NotFoundError` if absent."""
        with self._db.reading() as conn:
            row = conn.execute(
                "SELECT id, sha256, format, size, info, created_at FROM recordings WHERE id = ?",
                (recording_id,),
            ).fetchone()
        if row is None:
            raise NotFoundError(f"no recording with id {recording_id!r}")
        return RecordingRecord.from_row(row)

    def data(self, recording_id: str) -> bytes:
        """The recording's bytes."""
        with self._db.reading() as conn:
            row = conn.execute(
                "SELECT bytes FROM recordings WHERE id = ?", (recording_id,)
            ).fetchone()
        if row is None:
            raise NotFoundError(f"no recording with id {recording_id!r}")
        return bytes(row["bytes"])
