"""The two ready libraries an empty database starts with, trained from ``fixtures/``.

``drawing-2d`` holds the 2D drawing primitives of :mod:`fixtures.drawing`, ``kitchen-3d``
the 3D arm movements of :mod:`fixtures.kitchen`. Training runs on the worker pool.
A fixture module that is missing is skipped with a log line.
"""

from __future__ import annotations

import asyncio
import importlib
import importlib.util
import logging
from typing import NamedTuple

from service.jobs.executor import Executor
from service.jobs.tasks import Outcome, _guarded
from service.store import ConflictError, Store

logger = logging.getLogger(__name__)


class SeedLibrary(NamedTuple):
    """A default library and the fixture module it is trained from."""

    name: str
    dof: int
    module: str


SEED_LIBRARIES = (
    SeedLibrary("drawing-2d", 2, "fixtures.drawing"),
    SeedLibrary("kitchen-3d", 3, "fixtures.kitchen"),
)


def train_fixture_library(module_name: str, seed: int = 0) -> Outcome:
    """Worker task: train every primitive of a fixture module's ``library_demonstrations``."""

    def work() -> Outcome:
        import engine

        module = importlib.import_module(module_name)
        demonstrations, dt = module.library_demonstrations(seed)
        trained = [
            {"name": name, "parameters": engine.train_primitive(demos, dt, name=name).to_dict()}
            for name, demos in demonstrations.items()
        ]
        return {"primitives": trained}

    return _guarded(work)


def _available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


async def _train_one(pool: Executor, spec: SeedLibrary) -> list[tuple[str, str, dict]] | None:
    """The primitives of one default library as ``(name, origin, parameters)``, or None."""
    if not _available(spec.module):
        logger.info("not seeding %s: %s is not available yet", spec.name, spec.module)
        return None
    outcome = await pool.run(train_fixture_library, spec.module)
    if not outcome["ok"]:
        logger.warning("not seeding %s: %s", spec.name, outcome["problem"]["detail"])
        return None
    return [(p["name"], "demonstrations", p["parameters"]) for p in outcome["primitives"]]


async def seed_default_libraries(store: Store, pool: Executor) -> list[str]:
    """On an empty database, create the default libraries; return the names created.

    They are trained first and written in one transaction, so a server killed while
    seeding leaves an empty database (seeded again at the next start), never one library
    of the two.
    """
    if await asyncio.to_thread(store.libraries.count):
        return []
    trained = await asyncio.gather(*(_train_one(pool, spec) for spec in SEED_LIBRARIES))
    libraries = [
        (spec.name, spec.dof, items)
        for spec, items in zip(SEED_LIBRARIES, trained, strict=True)
        if items is not None
    ]
    try:
        await asyncio.to_thread(store.primitives.create_libraries_with, libraries)
    except ConflictError:
        return []
    for name, _, items in libraries:
        logger.info("seeded library %s with %d primitives", name, len(items))
    return [name for name, _, _ in libraries]
