"""The SQLite store: libraries, primitives, recordings, jobs and the callbacks outbox.

Only the API process (or the CLI, when no server runs) writes. Arrays are stored as
JSON (``Primitive.to_dict()``), never pickled.
"""

from __future__ import annotations

from pathlib import Path

from service.store.callbacks import CallbackRecord, CallbackRepository
from service.store.database import SCHEMA_VERSION, Database, utc_now
from service.store.errors import ConflictError, NotFoundError, StoreError
from service.store.jobs import JobRepository
from service.store.libraries import LibraryRepository
from service.store.primitives import PrimitiveRepository
from service.store.recordings import RecordingRepository
from service.store.records import JobRecord, LibraryRecord, PrimitiveRecord, RecordingRecord

__all__ = [
    "SCHEMA_VERSION",
    "CallbackRecord",
    "ConflictError",
    "Database",
    "JobRecord",
    "LibraryRecord",
    "NotFoundError",
    "PrimitiveRecord",
    "RecordingRecord",
    "Store",
    "StoreError",
    "utc_now",
]


class Store:
    """The repositories over one :class:`Database`."""

    def __init__(self, path: Path) -> None:
        self.db = Database(path)
        self.libraries = LibraryRepository(self.db)
        self.primitives = PrimitiveRepository(self.db)
        self.recordings = RecordingRepository(self.db)
        self.jobs = JobRepository(self.db)
        self.callbacks = CallbackRepository(self.db)

    def ping(self) -> None:
        """Run ``SELECT 1``; raises :class:`sqlite3.Error` if the database cannot answer."""
        with self.db.reading() as conn:
            conn.execute("SELECT 1").fetchone()

    def close(self) -> None:
        """Close the connection."""
        self.db.close()
