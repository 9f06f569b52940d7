"""Libraries: create, list, look up, delete, bump the version."""

from __future__ import annotations

import sqlite3

from service.store.database import Database, utc_now
from service.store.errors import ConflictError, NotFoundError
from service.store.records import LibraryRecord

_SELECT = """
    SELECT l.*, (SELECT COUNT(*) FROM primitives p WHERE p.library_id = l.id) AS n_primitives
    FROM libraries l
"""


def bump_version(conn: sqlite3.Connection, library_id: int) -> None:
    """Increment a library's version inside the caller's transaction."""
    conn.execute(
        "UPDATE libraries SET version = version + 1, updated_at = ? WHERE id = ?",
        (utc_now(), library_id),
    )


class LibraryRepository:
    """Queries on the ``libraries`` table."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def create(self, name: str, dof: int) -> LibraryRecord:
        """Create an empty library; :class:`ConflictError` if the name is taken."""
        now = utc_now()
        try:
            with self._db.transaction() as conn:
                conn.execute(
                    "INSERT INTO libraries (name, dof, version, created_at, updated_at)"
                    " VALUES (?, ?, 1, ?, ?)",
                    (name, dof, now, now),
                )
        except sqlite3.IntegrityError as exc:
            raise ConflictError(f"a library named {name!r} already exists") from exc
        return self.get(name)

    def get(self, name: str) -> LibraryRecord:
        """The library called ``name``; :class:`NotFoundError` if there is none."""
        with self._db.reading() as conn:
            row = conn.execute(_SELECT + " WHERE l.name = ?", (name,)).fetchone()
        if row is None:
            raise NotFoundError(f"no library named {name!r}")
        return LibraryRecord.from_row(row)

    def list(self) -> list[LibraryRecord]:
        """All libraries by name."""
        with self._db.reading() as conn:
            rows = conn.execute(_SELECT + " ORDER BY l.name").fetchall()
        return [LibraryRecord.from_row(r) for r in rows]

    def count(self) -> int:
        """Number of libraries."""
        with self._db.reading() as conn:
            return int(conn.execute("SELECT COUNT(*) FROM libraries").fetchone()[0])

    def delete(self, name: str) -> None:
        """Delete a library and its primitives; 409 while jobs on it are queued or running."""
        with self._db.transaction() as conn:
            row = conn.execute("SELECT id FROM libraries WHERE name = ?", (name,)).fetchone()
            if row is None:
                raise NotFoundError(f"no library named {name!r}")
            active = conn.execute(
                "SELECT COUNT(*) FROM jobs"
                " WHERE library_id = ? AND status IN ('queued', 'running')",
                (row["id"],),
            ).fetchone()[0]
            if active:
                raise ConflictError(
                    f"library {name!r} has {active} queued or running segmentation job(s)"
                )
            conn.execute("DELETE FROM libraries WHERE id = ?", (row["id"],))
