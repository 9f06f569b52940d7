"""Rows of the store as frozen records."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any


def _load(text: str | None) -> Any:
    return None if text is None else json.loads(text)


@dataclass(frozen=True)
class LibraryRecord:
    """A library: primitives of one number of DOF; ``version`` counts its changes."""

    id: int
    name: str
    dof: int
    version: int
    created_at: str
    updated_at: str
    n_primitives: int = 0

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> LibraryRecord:
        keys = row.keys()
        return cls(
            id=row["id"],
            name=row["name"],
            dof=row["dof"],
            version=row["version"],
            created_at=row["created_at"],
            updated_at=row["updated_at"],
            n_primitives=row["n_primitives"] if "n_primitives" in keys else 0,
        )


@dataclass(frozen=True)
class PrimitiveRecord:
    """A stored primitive; ``parameters`` is :meth:`engine.Primitive.to_dict` (the model,
    with the primitive's current name); ``origin`` is its provenance, kept beside it.

    ``document`` is the model as stored, JSON text whose ``name`` may be an older one;
    ``parameters`` is parsed from it when first read, so a job that sends ``document`` to
    a worker (:func:`service.jobs.tasks.library_payload`) does not parse it here.
    """

    id: int
    library_id: int
    library: str
    name: str
    origin: str
    dof: int
    n_basis: int
    created_at: str
    document: str = field(repr=False)

    @cached_property
    def parameters(self) -> dict[str, Any]:
        """The model as a dictionary, with the primitive's current name."""
        parameters = json.loads(self.document)
        parameters["name"] = self.name
        return parameters

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> PrimitiveRecord:
        return cls(
            id=row["id"],
            library_id=row["library_id"],
            library=row["library"],
            name=row["name"],
            origin=row["origin"],
            dof=row["dof"],
            n_basis=row["n_basis"],
            created_at=row["created_at"],
            document=row["parameters"],
        )


@dataclass(frozen=True)
class RecordingRecord:
    """An uploaded recording; ``info`` holds format, streams, warnings and reader options."""

    id: str
    sha256: str
    format: str
    size: int
    info: dict[str, Any]
    created_at: str

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> RecordingRecord:
        return cls(
            id=row["id"],
            sha256=row["sha256"],
            format=row["format"],
            size=row["size"],
            info=json.loads(row["info"]),
            created_at=row["created_at"],
        )


@dataclass(frozen=True)
class JobRecord:
    """A segmentation job and, once finished, its error or result."""

    id: str
    library_id: int | None
    library: str
    recording_id: str
    options: dict[str, Any]
    status: str
    progress: float
    library_version: int | None
    attempts: int
    created_at: str
    started_at: str | None
    finished_at: str | None
    error: dict[str, Any] | None
    result: dict[str, Any] | None
    callback_url: str | None = None

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> JobRecord:
        return cls(
            id=row["id"],
            library_id=row["library_id"],
            library=row["library_name"],
            recording_id=row["recording_id"],
            options=json.loads(row["options"]),
            status=row["status"],
            progress=row["progress"],
            library_version=row["library_version"],
            attempts=row["attempts"],
            created_at=row["created_at"],
            started_at=row["started_at"],
            finished_at=row["finished_at"],
            error=_load(row["error"]),
            result=_load(row["result"]),
            callback_url=row["callback_url"],
        )
