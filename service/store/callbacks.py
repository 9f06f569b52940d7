"""The outbox of job callbacks: one row per finished job with a ``callback_url``.

The row is inserted by a trigger on ``jobs`` (schema v3) in the same statement that
ends the job, so a job never ends without its callback being recorded, even if the
server is killed right after. The sender (:class:`service.jobs.callbacks.CallbackOutbox`)
takes due rows, records each attempt, and marks the row ``delivered`` or ``failed``.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from service.store.database import Database, utc_now


@dataclass(frozen=True)
class CallbackRecord:
    """One callback to send.

    Attributes
    ----------
    job_id, url, event : str
    status : str
        ``pending``, ``delivered`` or ``failed``.
    attempts : int
        POSTs tried so far.
    last_error : str or None
        Why the last failed attempt failed (kept after a later delivery).
    body : bytes or None
        The exact bytes signed and sent; fixed at the first attempt.
    """

    job_id: str
    url: str
    event: str
    status: str
    attempts: int
    last_error: str | None
    body: bytes | None

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> CallbackRecord:
        body = row["body"]
        return cls(
            job_id=row["job_id"],
            url=row["url"],
            event=row["event"],
            status=row["status"],
            attempts=int(row["attempts"]),
            last_error=row["last_error"],
            body=bytes(body) if body is not None else None,
        )

    def public(self) -> dict[str, Any]:
        """The job resource's ``callback`` member (the URL without its query)."""
        return {
            "url": redacted(self.url),
            "status": self.status,
            "attempts": self.attempts,
            "last_error": self.last_error,
        }


def redacted(url: str) -> str:
    """``url`` without its query or fragment (which may carry a token)."""
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}{parts.path}"


class CallbackRepository:
    """Queries on the ``callbacks`` table."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def get(self, job_id: str) -> CallbackRecord | None:
        """The callback of a job, if it has one."""
        with self._db.reading() as conn:
            row = conn.execute("SELECT * FROM callbacks WHERE job_id = ?", (job_id,)).fetchone()
        return None if row is None else CallbackRecord.from_row(row)

    def due(self, now: float, limit: int = 64) -> list[CallbackRecord]:
        """Pending callbacks whose next attempt is due at ``now`` (unix seconds), oldest first."""
        with self._db.reading() as conn:
            rows = conn.execute(
                "SELECT * FROM callbacks WHERE status = 'pending' AND next_attempt_at <= ?"
                " ORDER BY next_attempt_at, rowid LIMIT ?",
                (now, limit),
            ).fetchall()
        return [CallbackRecord.from_row(r) for r in rows]

    def next_due(self) -> float | None:
        """When the earliest pending callback is due (unix seconds), or None."""
        with self._db.reading() as conn:
            row = conn.execute(
                "SELECT MIN(next_attempt_at) FROM callbacks WHERE status = 'pending'"
            ).fetchone()
        return None if row[0] is None else float(row[0])

    def begin_attempt(self, job_id: str, body: bytes) -> int:
        """Count an attempt (before it is sent) and fix the body; return the attempt number."""
        with self._db.transaction() as conn:
            conn.execute(
                "UPDATE callbacks SET attempts = attempts + 1, body = COALESCE(body, ?),"
                " updated_at = ? WHERE job_id = ?",
                (body, utc_now(), job_id),
            )
            row = conn.execute(
                "SELECT attempts FROM callbacks WHERE job_id = ?", (job_id,)
            ).fetchone()
        return int(row[0]) if row else 0

    def finish_attempt(
        self, job_id: str, *, status: str, error: str | None, retry_at: float | None = None
    ) -> None:
        """Record an attempt: ``delivered``, ``failed``, or ``pending`` again until ``retry_at``
        (a delivery keeps the error of the attempt before it)."""
        with self._db.transaction() as conn:
            conn.execute(
                "UPDATE callbacks SET status = ?, last_error = COALESCE(?, last_error),"
                " next_attempt_at = ?,"
                " updated_at = ? WHERE job_id = ?",
                (status, error, retry_at or 0.0, utc_now(), job_id),
            )
