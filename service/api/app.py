"""The application factory: settings in, a FastAPI app out.

The lifespan opens the SQLite store, the executor (the local worker pool or a Dask
client), its progress channel and the job runner (re-queueing unfinished jobs), seeds
an empty database, starts warming the workers in the background, and closes them all.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Security
from fastapi.openapi.utils import get_openapi

from service.api.auth import ApiKeyMiddleware, bearer_scheme
from service.api.handlers import install_exception_handlers
from service.api.limits import UploadLimitMiddleware
from service.api.routes import health, libraries, primitives, recordings, segmentations
from service.api.routes import plots as plot_routes
from service.api.routes.page import install_page
from service.api.schemas import PrimitiveImport, Problem
from service.jobs.executor import Executor
from service.jobs.progress import ProgressHub
from service.jobs.runner import JobRunner
from service.jobs.seed import seed_default_libraries
from service.jobs.warmup import Warmer
from service.problems import PROBLEM_MEDIA_TYPE
from service.settings import Settings
from service.store import Store
from service.version import VERSION

logger = logging.getLogger(__name__)

DESCRIPTION = """Segment motion-capture recordings (CSV or MCAP) into Dynamic Movement
Primitives (Meier, Theodorou & Schaal 2012), recognise each piece against a library of
primitives and learn new ones. Errors are `application/problem+json` (RFC 9457)."""


def build_executor(settings: Settings) -> Executor:
    """The executor ``settings.executor`` names: the local pool or a Dask scheduler.

    Blocks while connecting to a Dask scheduler; raises
    :class:`~service.jobs.executor.ExecutorUnavailableError` if ``distributed`` is not
    installed or the scheduler cannot be reached.
    """
    if settings.executor == "local":
        from service.jobs.pool import WorkerPool

        return WorkerPool(settings.workers)
    from service.jobs.dask_executor import DaskExecutor

    return DaskExecutor(settings.executor)


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Open the store, executor, progress channel and runner; close them at shutdown."""
    settings: Settings = app.state.settings
    store = Store(settings.db)
    try:
        pool = await asyncio.to_thread(build_executor, settings)
    except BaseException:
        store.close()
        raise
    progress = ProgressHub()
    try:
        progress.start(pool.progress_channel())
    except BaseException:
        pool.shutdown()
        store.close()
        raise
    warmer = Warmer(store, pool, enabled=settings.warm_up)
    runner = JobRunner(
        store,
        pool,
        progress,
        consumers=settings.workers,
        max_bytes=settings.max_upload_bytes,
        callback_secret=settings.callback_secret,
        callback_hosts=tuple(settings.callback_hosts),
        job_timeout=settings.job_timeout,
        warmer=warmer,
    )
    app.state.store, app.state.pool, app.state.runner = store, pool, runner
    app.state.warmer = warmer
    try:
        if settings.seed_libraries:
            await seed_default_libraries(store, pool)
        warmer.start()
        await runner.start()
        logger.info(
            "dmpseg %s ready: db=%s executor=%s workers=%d job_timeout=%gs auth=%s",
            VERSION,
            settings.db,
            settings.executor,
            settings.workers,
            settings.job_timeout,
            "on" if settings.api_keys else "off",
        )
        yield
    finally:
        await warmer.stop()
        await runner.stop()
        progress.stop()
        pool.shutdown()
        store.close()


def _problem_openapi(app: FastAPI) -> dict[str, Any]:
    """OpenAPI with error bodies declared as ``application/problem+json``."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    problem_ref = {"$ref": "#/components/schemas/Problem"}
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for code, response in operation.get("responses", {}).items():
                if code[0] in "45":  # FastAPI's own 422 declares HTTPValidationError
                    response["content"] = {PROBLEM_MEDIA_TYPE: {"schema": dict(problem_ref)}}
    schemas = schema.setdefault("components", {}).setdefault("schemas", {})
    schemas["Problem"] = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    for unused in ("HTTPValidationError", "ValidationError"):
        schemas.pop(unused, None)
    schemas["PrimitiveImport"] = PrimitiveImport.model_json_schema(
        ref_template="#/components/schemas/{model}"
    )
    app.openapi_schema = schema
    return schema


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app for ``settings`` (read from ``DMPSEG_*`` variables if omitted)."""
    settings = settings or Settings()
    app = FastAPI(title="dmpseg", version=VERSION, description=DESCRIPTION, lifespan=lifespan)
    app.state.settings = settings
    secured = [Security(bearer_scheme)]
    app.include_router(health.router)
    for module in (libraries, primitives, recordings, segmentations, plot_routes):
        app.include_router(module.router, dependencies=secured)
    install_page(app)
    install_exception_handlers(app)
    app.add_middleware(UploadLimitMiddleware, max_bytes=settings.max_upload_bytes)
    app.add_middleware(ApiKeyMiddleware, keys=settings.api_keys, open_page=settings.open_page)
    app.openapi = lambda: _problem_openapi(app)  # type: ignore[method-assign]
    return app
