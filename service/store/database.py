"""One SQLite connection, its pragmas, its lock and its schema migrations.

The API process owns the connection; every statement runs under a lock, so the
connection can be shared by the event loop and the threadpool. Migrations are numbered
SQL scripts applied in order, tracked by ``PRAGMA user_version``.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

_MIGRATIONS: tuple[str, ...] = (
    # 1: the initial schema
    """
    CREATE TABLE libraries (
        id          INTEGER PRIMARY KEY,
        name        TEXT NOT NULL UNIQUE,
        dof         INTEGER NOT NULL CHECK (dof >= 1),
        version     INTEGER NOT NULL DEFAULT 1,
        created_at  TEXT NOT NULL,
        updated_at  TEXT NOT NULL
    );
    CREATE TABLE primitives (
        id          INTEGER PRIMARY KEY,
        library_id  INTEGER NOT NULL REFERENCES libraries(id) ON DELETE CASCADE,
        name        TEXT NOT NULL,
        origin      TEXT NOT NULL CHECK (origin IN ('demonstrations', 'learned', 'imported')),
        n_basis     INTEGER NOT NULL,
        created_at  TEXT NOT NULL,
        parameters  TEXT NOT NULL,
        UNIQUE (library_id, name)
    );
    CREATE TABLE recordings (
        id          TEXT PRIMARY KEY,
        sha256      TEXT NOT NULL,
        format      TEXT NOT NULL,
        size        INTEGER NOT NULL,
        bytes       BLOB NOT NULL,
        info        TEXT NOT NULL,
        created_at  TEXT NOT NULL
    );
    CREATE INDEX recordings_sha256 ON recordings (sha256);
    CREATE TABLE jobs (
        id              TEXT PRIMARY KEY,
        library_id      INTEGER REFERENCES libraries(id) ON DELETE SET NULL,
        library_name    TEXT NOT NULL,
        recording_id    TEXT NOT NULL REFERENCES recordings(id),
        options         TEXT NOT NULL,
        status          TEXT NOT NULL
                        CHECK (status IN ('queued', 'running', 'succeeded', 'failed')),
        progress        REAL NOT NULL DEFAULT 0,
        library_version INTEGER,
        attempts        INTEGER NOT NULL DEFAULT 0,
        created_at      TEXT NOT NULL,
        started_at      TEXT,
        finished_at     TEXT,
        error           TEXT,
        result          TEXT
    );
    CREATE INDEX jobs_status ON jobs (status, created_at);
    CREATE INDEX jobs_created ON jobs (created_at);
    """,
    # 2: one recording per SHA-256, idempotency keys of POST /segmentations, callbacks
    """
    UPDATE jobs SET recording_id = (
        SELECT first.id FROM recordings first
        WHERE first.sha256 = (SELECT r.sha256 FROM recordings r WHERE r.id = jobs.recording_id)
        ORDER BY first.rowid LIMIT 1
    );
    DELETE FROM recordings
    WHERE rowid NOT IN (SELECT MIN(rowid) FROM recordings GROUP BY sha256);
    DROP INDEX recordings_sha256;
    CREATE UNIQUE INDEX recordings_sha256_unique ON recordings (sha256);
    ALTER TABLE jobs ADD COLUMN callback_url TEXT;
    CREATE TABLE idempotency (
        key          TEXT PRIMARY KEY,
        request_hash TEXT NOT NULL,
        job_id       TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
        created_at   TEXT NOT NULL
    );
    """,
    # 3: provenance out of the model parameters (origin is the primitives column);
    #    the outbox of job callbacks, filled by the same statement that ends the job
    """
    UPDATE primitives SET parameters = json_remove(parameters, '$.origin')
    WHERE json_type(parameters, '$.origin') IS NOT NULL;
    CREATE TABLE callbacks (
        job_id          TEXT PRIMARY KEY REFERENCES jobs(id) ON DELETE CASCADE,
        url             TEXT NOT NULL,
        event           TEXT NOT NULL,
        status          TEXT NOT NULL DEFAULT 'pending'
                        CHECK (status IN ('pending', 'delivered', 'failed')),
        attempts        INTEGER NOT NULL DEFAULT 0,
        last_error      TEXT,
        body            BLOB,
        next_attempt_at REAL NOT NULL DEFAULT 0,
        created_at      TEXT NOT NULL,
        updated_at      TEXT NOT NULL
    );
    CREATE INDEX callbacks_due ON callbacks (status, next_attempt_at);
    CREATE TRIGGER jobs_callback_outbox
    AFTER UPDATE OF status ON jobs
    WHEN NEW.status IN ('succeeded', 'failed') AND NEW.callback_url IS NOT NULL
    BEGIN
        INSERT OR IGNORE INTO callbacks (job_id, url, event, created_at, updated_at)
        VALUES (NEW.id, NEW.callback_url, 'segmentation.' || NEW.status,
                strftime('%Y-%m-%dT%H:%M:%fZ', 'now'), strftime('%Y-%m-%dT%H:%M:%fZ', 'now'));
    END;
    """,
)

SCHEMA_VERSION = len(_MIGRATIONS)


def utc_now() -> str:
    """The current time as an ISO 8601 UTC string with microseconds."""
    return datetime.now(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


class Database:
    """A locked SQLite connection in WAL mode with foreign keys on.

    Parameters
    ----------
    path : Path
        The database file; its parent directory is created.
    busy_timeout_ms : int
        How long a statement waits for another process's lock (the CLI) before failing.
    """

    def __init__(self, path: Path, *, busy_timeout_ms: int = 10_000) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._lock = threading.RLock()
        self._conn = sqlite3.connect(
            path, isolation_level=None, check_same_thread=False, timeout=busy_timeout_ms / 1000
        )
        self._conn.row_factory = sqlite3.Row
        self._conn.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")
        self._conn.execute("PRAGMA journal_mode = WAL")
        self._conn.execute("PRAGMA synchronous = NORMAL")
        self._conn.execute("PRAGMA foreign_keys = ON")
        self.migrate()

    def migrate(self) -> int:
        """Apply the migrations past ``PRAGMA user_version``; return the schema version."""
        with self._lock:
            current = int(self._conn.execute("PRAGMA user_version").fetchone()[0])
            if current > SCHEMA_VERSION:
                raise RuntimeError(
                    f"database {self.path} has schema version {current}, newer than this "
                    f"dmpseg's {SCHEMA_VERSION}"
                )
            for version in range(current + 1, SCHEMA_VERSION + 1):
                script = _MIGRATIONS[version - 1]
                self._conn.executescript(
                    f"BEGIN IMMEDIATE;\n{script}\nPRAGMA user_version = {version};\nCOMMIT;"
                )
            return SCHEMA_VERSION

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """Run statements in one ``BEGIN IMMEDIATE`` transaction (commit or roll back)."""
        with self._lock:
            self._conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._conn
            except BaseException:
                self._conn.execute("ROLLBACK")
                raise
            self._conn.execute("COMMIT")

    @contextmanager
    def reading(self) -> Iterator[sqlite3.Connection]:
        """Run read statements under the lock (autocommit)."""
        with self._lock:
            yield self._conn

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._conn.close()
