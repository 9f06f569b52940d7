"""Typed dependencies: the objects the lifespan opened, looked-up resources, reader fields.

The dependencies that do no I/O (the objects the lifespan opened, the reader fields) are
``async`` functions: FastAPI runs a plain ``def`` dependency in its thread pool, a round
trip to another thread for an attribute read (a poll of a finished job took 1.4-1.7 ms
of the API process's CPU with them, 1.0-1.3 ms without). Those that read the store stay
plain functions, off the event loop.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Form, Path, Query, Request
from fastapi.exceptions import RequestValidationError

from service.jobs.executor import Executor
from service.jobs.options import MAX_SECONDS, OptionError, reader_options
from service.jobs.runner import JobRunner
from service.settings import Settings
from service.store import LibraryRecord, Store


async def get_settings(request: Request) -> Settings:
    """The app's validated settings."""
    return request.app.state.settings


async def get_store(request: Request) -> Store:
    """The SQLite store opened by the lifespan."""
    return request.app.state.store


async def get_pool(request: Request) -> Executor:
    """The executor (local worker pool or Dask client) opened by the lifespan."""
    return request.app.state.pool


async def get_runner(request: Request) -> JobRunner:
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


def option_error(exc: OptionError) -> RequestValidationError:
    """A bad form field as the framework's own validation error (422 naming the field)."""
    return RequestValidationError(
        [{"loc": ("body", exc.field), "msg": exc.message, "type": "value_error"}]
    )


async def reader_fields(
    topic: Annotated[str | None, Form(description="MCAP topic to read")] = None,
    body: Annotated[str | None, Form(description="Rigid body or marker to read")] = None,
    columns: Annotated[
        str | None, Form(description="CSV position columns, comma-separated", examples=["x,y"])
    ] = None,
    rate: Annotated[
        float | None, Form(gt=0, le=100_000, description="Resample to this rate (Hz)")
    ] = None,
    max_gap: Annotated[
        float | None,
        Form(
            ge=0,
            le=MAX_SECONDS,
            description="Seconds: longer gaps are refused (or split); shorter ones filled",
        ),
    ] = None,
    split: Annotated[
        bool | None, Form(description="Split at gaps longer than max_gap instead of refusing")
    ] = None,
    time_range: Annotated[
        str | None,
        Form(description="Seconds from the first sample, 'start,end'", examples=["2.5,10"]),
    ] = None,
) -> dict[str, Any]:
    """The reader fields of a multipart upload as plain ``ReadOptions`` keyword values."""
    try:
        return reader_options(
            topic=topic,
            body=body,
            columns=columns,
            rate=rate,
            max_gap=max_gap,
            split=split,
            time_range=time_range,
        )
    except OptionError as exc:
        raise option_error(exc) from exc


ReaderDep = Annotated[dict[str, Any], Depends(reader_fields)]
