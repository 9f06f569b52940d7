"""Uploaded recordings: bytes plus what the readers found in them, one row per SHA-256."""

from __future__ import annotations

import hashlib
import json
import uuid
from typing import Any

from service.store.database import Database, utc_now
from service.store.errors import NotFoundError
from service.store.records import RecordingRecord

_COLUMNS = "id, sha256, format, size, info, created_at"


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data`` as lower-case hex: a recording's identity."""
    return hashlib.sha256(data).hexdigest()


class RecordingRepository:
    """Queries on the ``recordings`` table."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def add(self, data: bytes, fmt: str, info: dict[str, Any]) -> RecordingRecord:
        """Store a recording (or return the one already stored with the same bytes)."""
        record, _ = self.add_or_get(data, fmt, info)
        return record

    def add_or_get(
        self, data: bytes, fmt: str, info: dict[str, Any]
    ) -> tuple[RecordingRecord, bool]:
        """Store a recording unless its SHA-256 is known; return it and whether it is new."""
        digest = sha256_hex(data)
        with self._db.transaction() as conn:
            row = conn.execute("SELECT id FROM recordings WHERE sha256 = ?", (digest,)).fetchone()
            if row is not None:
                recording_id, created = row["id"], False
            else:
                recording_id, created = uuid.uuid4().hex, True
                conn.execute(
                    "INSERT INTO recordings (id, sha256, format, size, bytes, info, created_at)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (recording_id, digest, fmt, len(data), data, json.dumps(info), utc_now()),
                )
        return self.get(recording_id), created

    def find(self, sha256: str) -> RecordingRecord | None:
        """The recording whose bytes have this SHA-256, if stored."""
        with self._db.reading() as conn:
            row = conn.execute(
                f"SELECT {_COLUMNS} FROM recordings WHERE sha256 = ?", (sha256.lower(),)
            ).fetchone()
        return None if row is None else RecordingRecord.from_row(row)

    def get(self, recording_id: str) -> RecordingRecord:
        """The recording's metadata (without bytes); :class:`NotFoundError` if absent."""
        with self._db.reading() as conn:
            row = conn.execute(
                f"SELECT {_COLUMNS} FROM recordings WHERE id = ?", (recording_id,)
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

    def list(
        self, *, limit: int = 50, offset: int = 0, sha256: str | None = None
    ) -> tuple[list[RecordingRecord], int]:
        """Recordings newest first, optionally only the one with this SHA-256, and the count."""
        where, params = ("WHERE sha256 = ?", [sha256.lower()]) if sha256 else ("", [])
        with self._db.reading() as conn:
            total = conn.execute(f"SELECT COUNT(*) FROM recordings {where}", params).fetchone()[0]
            rows = conn.execute(
                f"SELECT {_COLUMNS} FROM recordings {where}"
                " ORDER BY created_at DESC, rowid DESC LIMIT ? OFFSET ?",
                [*params, limit, offset],
            ).fetchall()
        return [RecordingRecord.from_row(r) for r in rows], int(total)
