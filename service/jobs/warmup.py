"""Warm workers: compiled kernels loaded and the tables of the libraries in use built.

A segmentation needs the engine's numba kernels (compiled once per machine into the
numba cache, ``./scripts/setup`` does it at install; loading them costs a fresh process
about 0.3-0.6 s; the warm-up also loads the compiled CSV reader, about 0.5 s, and reads
every upload of the worker with it, :func:`service.ingest.text.use_compiled_reader`)
and, per library, data-independent tables that depend on the library's
primitives and on the grid of the recording (its sample period and the search options;
about 0.3 s for the 10 drawing primitives). Without warming, the first job on each
worker, and the first after a library changed, pays for both.

:class:`Warmer` decides what to warm and when (the engine only offers
:func:`engine.prepare_library`): at start, every worker runs :func:`warm_worker` before
the job consumers take their first job (``GET /ready`` answers 503 with ``"warm":
false`` until then); afterwards it checks the library versions every
:data:`CHECK_INTERVAL_S` seconds (and at once when a job has written learned primitives)
and warms every worker again when a library in use changed. The executor also runs the
last warm-up on every worker it starts later (a respawned local worker, a Dask worker
that joined). Tables live in each worker's memory only: nothing is written to disk.
During the first warm-up the API process loads the kernels too (in a thread), for
:mod:`service.jobs.learned`.

*In use* means the grids of the last :data:`RECENT_JOBS` succeeded DMP jobs (library,
sample rate, search, learning on or off, duration window), most recent first, then the
libraries without such jobs at their primitives' sample rate with the default options,
at most :data:`MAX_TARGETS` of them.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
from typing import Any, NamedTuple

from service.jobs.executor import Executor
from service.jobs.tasks import Outcome, _guarded, library_of, library_payload
from service.store import Store

logger = logging.getLogger(__name__)

#: Seconds between two looks at the library versions.
CHECK_INTERVAL_S = 2.0
#: Most (library, grid) pairs kept warm: the engine memoises the stacked arrays of two
#: and the tables of 64 primitives per worker (see ``engine.matching``), so more would
#: only evict what was just built.
MAX_TARGETS = 2
#: How many recent succeeded jobs say which libraries and grids are in use.
RECENT_JOBS = 50
#: Longest wait for one warm-up on every worker (a cold numba cache compiles ~7 s).
WARM_TIMEOUT_S = 180.0
#: The fields of a job's segment options that decide the tables' grid: ``learn`` too, as
#: a DMP run that learns widens the window of durations (``engine.segment_window``).
GRID_FIELDS = ("method", "search", "learn", "min_duration", "max_duration")

_kernels_loaded = False


def warm_worker(targets: list[dict[str, Any]]) -> Outcome:
    """Worker task: load the kernels once per process, then build each target's tables.

    Each target is ``{"library", "version", "dt", "options", "primitives"}`` with
    ``primitives`` as the job runner sends them (:func:`~service.jobs.tasks.library_payload`;
    the primitives built here are the ones this worker's jobs then use). Targets
    are prepared in order, so the last one is the most recently used in the memos.
    """

    def work() -> Outcome:
        global _kernels_loaded
        import engine
        from service.ingest.text import use_compiled_reader

        started = time.perf_counter()
        if not _kernels_loaded:
            engine.warm_up()
            use_compiled_reader()  # every upload of this worker read by the compiled reader
            _kernels_loaded = True
        kernels_s = time.perf_counter() - started
        prepared = []
        for target in targets:
            t0 = time.perf_counter()
            library = library_of(target["primitives"])
            options = engine.SegmentOptions(**target["options"])
            count = engine.prepare_library(library, float(target["dt"]), options)
            prepared.append(
                {
                    "library": target["library"],
                    "primitives": count,
                    "seconds": time.perf_counter() - t0,
                }
            )
        return {"pid": os.getpid(), "kernels_s": kernels_s, "prepared": prepared}

    return _guarded(work)


def load_kernels_here() -> float:
    """Load (or compile) the engine's kernels in this process; the seconds it took.

    The API process runs the engine only to match a job's learned primitives against
    those added while it ran (:mod:`service.jobs.learned`), inside the job's write
    transaction; loaded ahead, that costs no kernel load while the database waits.
    """
    import engine

    return engine.warm_up()


class Target(NamedTuple):
    """One library at one version on one grid."""

    library: str
    version: int
    dt: float
    options: tuple[tuple[str, Any], ...]


def _grid_options(segment: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """The grid fields of a job's segment options, defaults filled in (so that a job with
    the default options and a library warmed with them name the same target)."""
    import engine

    defaults = engine.SegmentOptions()
    return tuple(
        (k, segment[k] if segment.get(k) is not None else getattr(defaults, k)) for k in GRID_FIELDS
    )


def targets_in_use(store: Store, limit: int = MAX_TARGETS) -> list[Target]:
    """The (library, grid) pairs to keep warm, most important first (see the module)."""
    libraries = {lib.name: lib for lib in store.libraries.list() if lib.n_primitives}
    found: list[Target] = []
    for name, segment, rate in store.jobs.recent_grids(RECENT_JOBS):
        library = libraries.get(name)
        if library is None or segment.get("method", "dmp") != "dmp" or not rate:
            continue
        target = Target(library.name, library.version, 1.0 / float(rate), _grid_options(segment))
        if target not in found:
            found.append(target)
    used = {t.library for t in found}
    for library in sorted(libraries.values(), key=lambda lib: lib.updated_at, reverse=True):
        if len(found) >= limit:
            break
        if library.name not in used:
            first = store.primitives.list(library.name, limit=1)[0][0]
            dt = float(first.parameters.get("template_dt") or 0.0)
            if dt > 0:
                found.append(Target(library.name, library.version, dt, _grid_options({})))
    return found[:limit]


def warm_payload(store: Store, targets: list[Target]) -> list[dict[str, Any]]:
    """What :func:`warm_worker` needs, least important target first."""
    payload = []
    for target in reversed(targets):
        primitives = store.primitives.all(target.library)
        payload.append(
            {
                "library": target.library,
                "version": target.version,
                "dt": target.dt,
                "options": dict(target.options),
                "primitives": library_payload(primitives),
            }
        )
    return payload


class Warmer:
    """Keeps the executor's workers warm for the libraries in use.

    Parameters
    ----------
    store, executor
        Where the libraries and jobs are, and the workers to warm.
    enabled : bool
        ``False`` (``DMPSEG_WARM_UP=false``): nothing is warmed and :attr:`warm` is true
        at once; each worker then builds what it needs during its first jobs.
    interval : float
        Seconds between two looks at the library versions.
    """

    def __init__(
        self,
        store: Store,
        executor: Executor,
        *,
        enabled: bool = True,
        interval: float = CHECK_INTERVAL_S,
        timeout: float = WARM_TIMEOUT_S,
    ) -> None:
        self._store = store
        self._executor = executor
        self._enabled = enabled
        self._interval = interval
        self._timeout = timeout
        self._warm = asyncio.Event()
        self._poke = asyncio.Event()
        self._current: list[Target] = []
        self._task: asyncio.Task[None] | None = None
        #: seconds the first warm-up took (None until it ended)
        self.first_warm_up_s: float | None = None

    @property
    def warm(self) -> bool:
        """Whether the first warm-up has ended (or warming is off)."""
        return self._warm.is_set()

    def start(self) -> None:
        """Begin the first warm-up in the background, then watch the libraries."""
        if not self._enabled:
            self._warm.set()
            return
        self._task = asyncio.create_task(self._watch(), name="dmpseg-warmer")

    async def wait_warm(self) -> None:
        """Return once the first warm-up has ended (successfully or not)."""
        await self._warm.wait()

    def poke(self) -> None:
        """A library may have changed: look now rather than at the next interval."""
        self._poke.set()

    async def stop(self) -> None:
        """Stop watching (a warm-up in flight on the workers is left to finish)."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    async def _watch(self) -> None:
        started = time.monotonic()
        # this process matches learned primitives inside a write transaction: its kernels
        # load meanwhile, in a thread, rather than while the first jobs run
        here = asyncio.create_task(asyncio.to_thread(load_kernels_here))
        try:
            await self._refresh(first=True)
        except Exception:  # warming is an optimisation: jobs run cold rather than not at all
            logger.exception("the first warm-up failed; workers build their tables on first use")
        try:
            await here
        except Exception:
            logger.exception("loading the engine's kernels in the API process failed")
        finally:
            self.first_warm_up_s = time.monotonic() - started
            self._warm.set()
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._poke.wait(), self._interval)
            self._poke.clear()
            try:
                await self._executor.ready()  # respawns idle dead workers, sees new ones
                await self._refresh()
            except Exception:
                logger.exception("warming the workers after a library change failed")

    async def _refresh(self, *, first: bool = False) -> None:
        """Warm every worker if the targets changed (or on the first call)."""
        targets = await asyncio.to_thread(targets_in_use, self._store)
        if set(targets) == set(self._current) and not first:  # the order only ranks them
            return
        payload = await asyncio.to_thread(warm_payload, self._store, targets)
        t0 = time.monotonic()
        outcomes = await self._executor.warm(warm_worker, payload, timeout=self._timeout)
        self._current = targets
        ok = [o for o in outcomes if isinstance(o, dict) and o.get("ok")]
        names = ", ".join(f"{t.library} v{t.version} at {1 / t.dt:g} Hz" for t in targets)
        logger.info(
            "warmed %d of %d worker(s) in %.2f s for %s",
            len(ok),
            len(outcomes),
            time.monotonic() - t0,
            names or "no library",
        )
        for outcome in outcomes:
            if not (isinstance(outcome, dict) and outcome.get("ok")):
                logger.warning("a worker's warm-up did not succeed: %r", outcome)
