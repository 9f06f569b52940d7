"""Primitives of a library: add, list, get, rename, delete (each bumps the version)."""

from __future__ import annotations

import json
import re
import sqlite3
from typing import Any

from service.store.database import Database, utc_now
from service.store.errors import ConflictError, NotFoundError
from service.store.libraries import bump_version
from service.store.records import PrimitiveRecord

_SELECT = """
    SELECT p.*, l.name AS library, l.dof AS dof
    FROM primitives p JOIN libraries l ON l.id = p.library_id
"""
_LEARNED_NAME = re.compile(r"^learned-(\d+)$")


def _library_id(conn: sqlite3.Connection, library: str) -> int:
    row = conn.execute("SELECT id FROM libraries WHERE name = ?", (library,)).fetchone()
    if row is None:
        raise NotFoundError(f"no library named {library!r}")
    return int(row["id"])


def next_learned_name(conn: sqlite3.Connection, library_id: int) -> str:
    """``learned-N`` with N one past the largest used in the library."""
    names = conn.execute(
        "SELECT name FROM primitives WHERE library_id = ? AND name LIKE 'learned-%'",
        (library_id,),
    ).fetchall()
    used = [int(m.group(1)) for (name,) in names if (m := _LEARNED_NAME.match(name))]
    return f"learned-{max(used, default=0) + 1}"


def insert_primitive(
    conn: sqlite3.Connection, library_id: int, name: str, origin: str, parameters: dict[str, Any]
) -> int:
    """Insert one primitive inside the caller's transaction; return its id."""
    # provenance is a column, not a model parameter (documents exported before carry it)
    doc = {k: v for k, v in parameters.items() if k != "origin"} | {"name": name}
    try:
        cursor = conn.execute(
            "INSERT INTO primitives (library_id, name, origin, n_basis, created_at, parameters)"
            " VALUES (?, ?, ?, ?, ?, ?)",
            (library_id, name, origin, int(doc["n_basis"]), utc_now(), json.dumps(doc)),
        )
    except sqlite3.IntegrityError as exc:
        raise ConflictError(f"the library already has a primitive named {name!r}") from exc
    return int(cursor.lastrowid)


class PrimitiveRepository:
    """Queries on the ``primitives`` table."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def add(
        self, library: str, name: str, origin: str, parameters: dict[str, Any]
    ) -> PrimitiveRecord:
        """Add a primitive (``parameters`` from ``Primitive.to_dict()``) and bump the version."""
        with self._db.transaction() as conn:
            library_id = _library_id(conn, library)
            primitive_id = insert_primitive(conn, library_id, name, origin, parameters)
            bump_version(conn, library_id)
        return self.get(library, primitive_id)

    def get(self, library: str, primitive_id: int) -> PrimitiveRecord:
        """One primitive of the library; :class:`NotFoundError` if absent."""
        with self._db.reading() as conn:
            row = conn.execute(
                _SELECT + " WHERE l.name = ? AND p.id = ?", (library, primitive_id)
            ).fetchone()
        if row is None:
            raise NotFoundError(f"library {library!r} has no primitive with id {primitive_id}")
        return PrimitiveRecord.from_row(row)

    def list(
        self, library: str, *, limit: int = 100, offset: int = 0
    ) -> tuple[list[PrimitiveRecord], int]:
        """A page of the library's primitives by id, and the total count."""
        with self._db.reading() as conn:
            library_id = _library_id(conn, library)
            total = conn.execute(
                "SELECT COUNT(*) FROM primitives WHERE library_id = ?", (library_id,)
            ).fetchone()[0]
            rows = conn.execute(
                _SELECT + " WHERE p.library_id = ? ORDER BY p.id LIMIT ? OFFSET ?",
                (library_id, limit, offset),
            ).fetchall()
        return [PrimitiveRecord.from_row(r) for r in rows], int(total)

    def all(self, library: str) -> list[PrimitiveRecord]:
        """Every primitive of the library."""
        items, _ = self.list(library, limit=-1)
        return items

    def rename(self, library: str, primitive_id: int, name: str) -> PrimitiveRecord:
        """Rename a primitive; 409 if the name is taken in the library."""
        with self._db.transaction() as conn:
            library_id = _library_id(conn, library)
            try:
                cursor = conn.execute(
                    "UPDATE primitives SET name = ? WHERE id = ? AND library_id = ?",
                    (name, primitive_id, library_id),
                )
            except sqlite3.IntegrityError as exc:
                raise ConflictError(f"the library already has a primitive named {name!r}") from exc
            if cursor.rowcount == 0:
                raise NotFoundError(f"library {library!r} has no primitive with id {primitive_id}")
            bump_version(conn, library_id)
        return self.get(library, primitive_id)

    def delete(self, library: str, primitive_id: int) -> None:
        """Remove a primitive from the library."""
        with self._db.transaction() as conn:
            library_id = _library_id(conn, library)
            cursor = conn.execute(
                "DELETE FROM primitives WHERE id = ? AND library_id = ?", (primitive_id, library_id)
            )
            if cursor.rowcount == 0:
                raise NotFoundError(f"library {library!r} has no primitive with id {primitive_id}")
            bump_version(conn, library_id)

    def create_library_with(
        self, library: str, dof: int, items: list[tuple[str, str, dict[str, Any]]]
    ) -> int:
        """Create a library and its primitives ``(name, origin, parameters)`` in one
        transaction (``dmpseg library import``); return the library id."""
        return self.create_libraries_with([(library, dof, items)])[0]

    def create_libraries_with(
        self, libraries: list[tuple[str, int, list[tuple[str, str, dict[str, Any]]]]]
    ) -> list[int]:
        """Create libraries ``(name, dof, items)`` with their primitives in one transaction
        (seeding): all of them or, on a :class:`ConflictError`, none. Returns their ids."""
        now = utc_now()
        ids = []
        with self._db.transaction() as conn:
            for library, dof, items in libraries:
                try:
                    cursor = conn.execute(
                        "INSERT INTO libraries (name, dof, version, created_at, updated_at)"
                        " VALUES (?, ?, 1, ?, ?)",
                        (library, dof, now, now),
                    )
                except sqlite3.IntegrityError as exc:
                    raise ConflictError(f"a library named {library!r} already exists") from exc
                library_id = int(cursor.lastrowid)
                for name, origin, parameters in items:
                    insert_primitive(conn, library_id, name, origin, parameters)
                ids.append(library_id)
        return ids
