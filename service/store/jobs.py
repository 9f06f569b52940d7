"""Segmentation jobs: queue, start, finish (writing learned primitives), fail, re-queue."""

from __future__ import annotations

import json
import sqlite3
import uuid
from collections.abc import Callable
from typing import Any

from service.store.database import Database, utc_now
from service.store.errors import ConflictError, NotFoundError
from service.store.job_results import result_document
from service.store.libraries import bump_version
from service.store.primitives import insert_primitive, next_learned_name
from service.store.records import JobRecord, PrimitiveRecord

_PRIMITIVES_OF = """
    SELECT p.*, l.name AS library, l.dof AS dof
    FROM primitives p JOIN libraries l ON l.id = p.library_id
    WHERE p.library_id = ? ORDER BY p.id
"""
_ADDED_SINCE = """
    SELECT p.*, l.name AS library, l.dof AS dof
    FROM primitives p JOIN libraries l ON l.id = p.library_id
    WHERE p.library_id = ? AND p.created_at >= ? ORDER BY p.id
"""


#: ``match(learned, added)``: for learned items ``{"key", "parameters"}`` of a job and the
#: primitives added to its library while it ran, the added primitive (by position) that
#: each learned key is the same movement as; keys left out are new. It runs inside the
#: job's write transaction (:meth:`JobRepository.succeed`).
LearnedMatcher = Callable[[list[dict[str, Any]], list[PrimitiveRecord]], dict[str, int]]


class IdempotencyConflictError(ConflictError):
    """An idempotency key reused for a request with other content or options."""


def _insert_job(
    conn: sqlite3.Connection,
    library: str,
    recording_id: str,
    options: dict[str, Any],
    callback_url: str | None,
) -> str:
    """Insert a queued job inside the caller's transaction; return its id."""
    row = conn.execute("SELECT id FROM libraries WHERE name = ?", (library,)).fetchone()
    if row is None:
        raise NotFoundError(f"no library named {library!r}")
    job_id = uuid.uuid4().hex
    conn.execute(
        "INSERT INTO jobs (id, library_id, library_name, recording_id, options, status,"
        " created_at, callback_url) VALUES (?, ?, ?, ?, ?, 'queued', ?, ?)",
        (job_id, row["id"], library, recording_id, json.dumps(options), utc_now(), callback_url),
    )
    return job_id


class JobRepository:
    """Queries on the ``jobs`` table."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def create(
        self,
        library: str,
        recording_id: str,
        options: dict[str, Any],
        *,
        callback_url: str | None = None,
    ) -> JobRecord:
        """Queue a job segmenting ``recording_id`` against ``library``."""
        with self._db.transaction() as conn:
            job_id = _insert_job(conn, library, recording_id, options, callback_url)
        return self.get(job_id)

    def create_idempotent(
        self,
        key: str,
        request_hash: str,
        library: str,
        recording_id: str,
        options: dict[str, Any],
        *,
        callback_url: str | None = None,
    ) -> tuple[JobRecord, bool]:
        """Queue a job under an idempotency key, in one transaction with the key.

        Returns the job and whether it is new. The same ``key`` with the same
        ``request_hash`` returns the job created first; with another hash it raises
        :class:`IdempotencyConflictError`.
        """
        with self._db.transaction() as conn:
            row = conn.execute(
                "SELECT request_hash, job_id FROM idempotency WHERE key = ?", (key,)
            ).fetchone()
            if row is None:
                job_id = _insert_job(conn, library, recording_id, options, callback_url)
                conn.execute(
                    "INSERT INTO idempotency (key, request_hash, job_id, created_at)"
                    " VALUES (?, ?, ?, ?)",
                    (key, request_hash, job_id, utc_now()),
                )
            elif row["request_hash"] != request_hash:
                raise IdempotencyConflictError(
                    f"the Idempotency-Key {key!r} was already used for a different request "
                    f"(job {row['job_id']}); use a new key for different content or options"
                )
            else:
                job_id = row["job_id"]
        return self.get(job_id), row is None

    def find_idempotent(self, key: str) -> tuple[str, JobRecord] | None:
        """The request hash and job stored under an idempotency key, if any."""
        with self._db.reading() as conn:
            row = conn.execute(
                "SELECT request_hash, job_id FROM idempotency WHERE key = ?", (key,)
            ).fetchone()
        return None if row is None else (row["request_hash"], self.get(row["job_id"]))

    def get(self, job_id: str) -> JobRecord:
        """One job; :class:`NotFoundError` if absent."""
        with self._db.reading() as conn:
            row = conn.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            raise NotFoundError(f"no segmentation with id {job_id!r}")
        return JobRecord.from_row(row)

    def list(
        self, *, limit: int = 50, offset: int = 0, status: str | None = None
    ) -> tuple[list[JobRecord], int]:
        """The most recent jobs first, optionally of one status, and the total count."""
        where, params = ("WHERE status = ?", [status]) if status else ("", [])
        with self._db.reading() as conn:
            total = conn.execute(f"SELECT COUNT(*) FROM jobs {where}", params).fetchone()[0]
            rows = conn.execute(
                f"SELECT * FROM jobs {where} ORDER BY created_at DESC, rowid DESC LIMIT ? OFFSET ?",
                [*params, limit, offset],
            ).fetchall()
        return [JobRecord.from_row(r) for r in rows], int(total)

    def requeue_interrupted(
        self, max_attempts: int | None = None, problem: dict[str, Any] | None = None
    ) -> tuple[list[str], list[str]]:
        """Put jobs left ``running`` back to ``queued``; return every queued id, oldest first,
        and the ids of those failed instead.

        A job left running had its attempt cut short by the server's end; one that has
        had ``max_attempts`` attempts fails with ``problem`` instead of running again.
        """
        with self._db.transaction() as conn:
            failed: list[str] = []
            if max_attempts is not None:
                rows = conn.execute(
                    "SELECT id FROM jobs WHERE status = 'running' AND attempts >= ?",
                    (max_attempts,),
                ).fetchall()
                failed = [row["id"] for row in rows]
                conn.executemany(
                    "UPDATE jobs SET status = 'failed', finished_at = ?, error = ? WHERE id = ?",
                    [(utc_now(), json.dumps(problem or {}), job_id) for job_id in failed],
                )
            conn.execute(
                "UPDATE jobs SET status = 'queued', started_at = NULL, progress = 0"
                " WHERE status = 'running'"
            )
            rows = conn.execute(
                "SELECT id FROM jobs WHERE status = 'queued' ORDER BY created_at, rowid"
            ).fetchall()
        return [row["id"] for row in rows], failed

    def recent_grids(self, limit: int) -> list[tuple[str, dict[str, Any], float | None]]:
        """``(library, segment options, sample rate)`` of the most recent succeeded jobs."""
        with self._db.reading() as conn:
            rows = conn.execute(
                "SELECT library_name, options, json_extract(result, '$.sample_rate') AS rate"
                " FROM jobs WHERE status = 'succeeded' ORDER BY created_at DESC, rowid DESC"
                " LIMIT ?",
                (limit,),
            ).fetchall()
        out = []
        for row in rows:
            segment = json.loads(row["options"]).get("segment", {})
            out.append((row["library_name"], segment, row["rate"]))
        return out

    def release(self, job_id: str, *, keep_attempt: bool = False) -> None:
        """Put a running job back to ``queued``: its worker died (``keep_attempt``), or the
        server is stopping or the executor lost it (then the attempt is not counted)."""
        with self._db.transaction() as conn:
            conn.execute(
                "UPDATE jobs SET status = 'queued', started_at = NULL, progress = 0,"
                " attempts = attempts - ? WHERE id = ? AND status = 'running'",
                (0 if keep_attempt else 1, job_id),
            )

    def start(self, job_id: str) -> tuple[JobRecord, list[PrimitiveRecord]]:
        """Mark a queued job running; return it with the library's primitives at this version.

        Raises :class:`NotFoundError` if the job or its library is gone.
        """
        with self._db.transaction() as conn:
            job_row = conn.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if job_row is None:
                raise NotFoundError(f"no segmentation with id {job_id!r}")
            library = conn.execute(
                "SELECT id, version FROM libraries WHERE id = ?", (job_row["library_id"],)
            ).fetchone()
            if library is None:
                raise NotFoundError(f"library {job_row['library_name']!r} was deleted")
            conn.execute(
                "UPDATE jobs SET status = 'running', started_at = ?, library_version = ?,"
                " attempts = attempts + 1, progress = 0 WHERE id = ?",
                (utc_now(), library["version"], job_id),
            )
            rows = conn.execute(_PRIMITIVES_OF, (library["id"],)).fetchall()
        return self.get(job_id), [PrimitiveRecord.from_row(r) for r in rows]

    def succeed(
        self, job_id: str, outcome: dict[str, Any], *, match: LearnedMatcher | None = None
    ) -> JobRecord:
        """Finish a job in one transaction: write learned primitives, bump the version, store
        the result with segments and runs referring to primitive ids
        (:func:`service.store.job_results.result_document`).

        ``outcome`` is what :func:`service.jobs.tasks.segment_recording` returns: ``segments``
        and ``runs`` with engine ``primitive_key`` values (a library primitive's key is its
        id), ``learned`` as ``[{"key", "parameters"}]``, ``n_samples``, ``sample_rate``,
        ``warnings``.

        When the library changed while the job ran (its version is past the job's) and
        ``match`` is given, the learned primitives are first matched against the
        primitives added since the job started: a learned one that ``match`` pairs with
        an added one is not inserted, and its segments name that primitive instead (with
        ``learned`` false). Matching in this transaction means two jobs that finish side
        by side cannot both add the same movement.
        """
        with self._db.transaction() as conn:
            job = conn.execute(
                "SELECT j.library_id, j.library_version, j.started_at, l.version"
                " FROM jobs j LEFT JOIN libraries l ON l.id = j.library_id WHERE j.id = ?",
                (job_id,),
            ).fetchone()
            if job is None:
                raise NotFoundError(f"no segmentation with id {job_id!r}")
            library_id = job["library_id"]
            learned = list(outcome.get("learned", []))
            reused = self._matched(conn, job, learned, match)
            learned_ids: dict[str, tuple[int, str]] = {}
            for item in learned:
                if item["key"] in reused:
                    continue
                name = next_learned_name(conn, library_id)
                new_id = insert_primitive(conn, library_id, name, "learned", item["parameters"])
                learned_ids[item["key"]] = (new_id, name)
            if learned_ids:
                bump_version(conn, library_id)
            result = result_document(outcome, learned_ids, reused)
            conn.execute(
                "UPDATE jobs SET status = 'succeeded', progress = 1, finished_at = ?, result = ?,"
                " error = NULL WHERE id = ?",
                (utc_now(), json.dumps(result), job_id),
            )
        return self.get(job_id)

    @staticmethod
    def _matched(
        conn: sqlite3.Connection,
        job: sqlite3.Row,
        learned: list[dict[str, Any]],
        match: LearnedMatcher | None,
    ) -> dict[str, tuple[int, str]]:
        """Learned keys that are primitives added while the job ran: ``key -> (id, name)``."""
        if match is None or not learned or job["library_version"] is None:
            return {}
        if job["version"] is None or job["version"] <= job["library_version"]:
            return {}
        rows = conn.execute(_ADDED_SINCE, (job["library_id"], job["started_at"])).fetchall()
        added = [PrimitiveRecord.from_row(r) for r in rows]
        if not added:
            return {}
        return {key: (added[i].id, added[i].name) for key, i in match(learned, added).items()}

    def fail(self, job_id: str, problem: dict[str, Any]) -> JobRecord:
        """Finish a job with a problem document as its error."""
        with self._db.transaction() as conn:
            conn.execute(
                "UPDATE jobs SET status = 'failed', finished_at = ?, error = ? WHERE id = ?",
                (utc_now(), json.dumps(problem), job_id),
            )
        return self.get(job_id)
