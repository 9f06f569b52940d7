"""Typed dependencies: the objects the lifespan opened, looked-up resources, reader fields."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Form, Path, Query, Request

from service.jobs.executor import Executor
from service.jobs.runner import JobRunner
from service.settings import Settings
from service.store import LibraryRecord, Store


def get_settings(request: Request) -> Settings:
    """The app's validated settings."""
    return request.app.state.settings


def get_store(request: Request) -> Store:
    """The SQLite store opened by the lifespan."""
    return request.app.state.store


def get_pool(request: Request) -> Executor:
    """The executor (local worker pool or Dask client) opened by the lifespan."""
    return request.app.state.pool


def get_runner(request: Request) -> JobRunner:
    """The job runner started by the lifespan."""
    return request.app.state.runner


#: Largest integer SQLite stores (int64): ids and offsets beyond it cannot name a row.
MAX_SQL_INTEGER = 2**63 - 1
#: Largest ``offset`` of a list; a page past it would be empty anyway.
MAX_OFFSET = 2**31 - 1

PrimitiveId = Annotated[int, Path(ge=1, le=MAX_SQL_INTEGER, description="Primitive id")]
Offset = Annotated[int, Query(ge=0, le=MAX_OFFSET, description="Items to skip")]

SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
PoolDep = Annotated[Executor, Depends(get_pool)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]


def get_library(
    store: StoreDep, lib: Annotated[str, Path(description="Library name")]
) -> LibraryRecord:
    """The library named in the path (404 if absent)."""
    return store.libraries.get(lib)


LibraryDep = Annotated[LibraryRecord, Depends(get_library)]


def parse_columns(columns: str | None) -> list[str] | None:
    """``"x, y"`` -> ``["x", "y"]``; ``None`` or blank -> ``None``."""
    if columns is None or not columns.strip():
        return None
    return [c.strip() for c in columns.split(",") if c.strip()]


def reader_fields(
    topic: Annotated[str | None, Form(description="MCAP topic to read")] = None,
    body: Annotated[str | None, Form(description="Rigid body or marker to read")] = None,
    columns: Annotated[
        str | None, Form(description="CSV position columns, comma-separated", examples=["x,y"])
    ] = None,
    rate: Annotated[
        float | None, Form(gt=0, le=100_000, description="Resample to this rate (Hz)")
    ] = None,
) -> dict[str, Any]:
    """The reader fields of a multipart upload as plain ``ReadOptions`` keyword values."""
    return {
        "topic": topic or None,
        "body": body or None,
        "columns": parse_columns(columns),
        "rate": rate,
    }


ReaderDep = Annotated[dict[str, Any], Depends(reader_fields)]
