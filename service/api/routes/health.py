"""``GET /health`` (liveness) and ``GET /ready`` (readiness), open without an API key.

``/health`` answers as long as the process serves HTTP. ``/ready`` also checks that the
database answers ``SELECT 1``, that the executor has a live worker (a running local
worker process, or a Dask scheduler that knows at least one worker) and that the first
warm-up of the workers has ended (``"warm"``, see :mod:`service.jobs.warmup`); otherwise
it answers 503 with a ``not-ready`` problem naming what is not ready.
"""

from __future__ import annotations

import asyncio
import sqlite3

from fastapi import APIRouter, Request

from service.api.schemas import Health, Problem, Ready
from service.jobs.executor import Executor
from service.problems import ApiProblem
from service.store import Store
from service.version import VERSION

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="Liveness and version")
def health() -> Health:
    """The service is up."""
    return Health(status="ok", version=VERSION)


async def _database_problem(store: Store) -> str:
    """Empty if the database answers, else what went wrong."""
    try:
        await asyncio.to_thread(store.ping)
    except sqlite3.Error as exc:
        return f"database: {exc}"
    return ""


@router.get(
    "/ready",
    response_model=Ready,
    summary="Readiness: database and a live worker",
    responses={503: {"model": Problem, "description": "The database or the executor is not ready"}},
)
async def ready(request: Request) -> Ready:
    """The database answers and the executor has at least one live worker."""
    store: Store = request.app.state.store
    executor: Executor = request.app.state.pool
    warmer = getattr(request.app.state, "warmer", None)
    warm = warmer is None or warmer.warm
    database = await _database_problem(store)
    readiness = await executor.ready()
    failures = [database] if database else []
    if not readiness.ready:
        failures.append(f"executor ({readiness.kind}): {readiness.detail}")
    if not warm:
        failures.append(
            "warming up: the workers are loading the kernels and building the tables of "
            "the libraries in use"
        )
    if failures:
        raise ApiProblem(
            "; ".join(failures),
            status=503,
            slug="not-ready",
            title="Not ready",
            database="ok" if not database else "failed",
            executor=readiness.kind,
            workers=readiness.workers,
            warm=warm,
        )
    return Ready(version=VERSION, executor=readiness.kind, workers=readiness.workers, warm=warm)
