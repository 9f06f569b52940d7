"""A local process pool that survives a dead worker and stops calls past their time limit.

:class:`WorkerPool` (the ``local`` :class:`service.jobs.executor.Executor`) holds one *slot*
per worker: a :class:`concurrent.futures.ProcessPoolExecutor` of exactly one spawned
process, running one call at a time. A standard pool of N processes breaks as a whole
when one worker dies (every pending future fails with :class:`BrokenProcessPool`); with
one executor per slot a death breaks only the slot whose call was running, so the
other calls in flight finish undisturbed. The broken slot is rebuilt (a new process is
spawned at once) and its call retried once; a second death raises
:class:`WorkerCrashedError`.

A call given a ``timeout`` that runs past it has its worker killed (a running call
cannot be cancelled otherwise), the slot rebuilt, and :class:`JobTimeoutError` raised.

:meth:`WorkerPool.warm` queues a call on every worker (behind the call it runs, before
the next; all workers but one, then the last, so one is free meanwhile, and a call
prefers a worker that is not warming up) and on every worker spawned later, until the
next ``warm``; a warm-up that ends its worker is dropped, so a respawned worker does not
die of it again.

Ready (``GET /ready``) means at least one slot has a live worker process. Workers are
spawned when the pool is built and again right after a slot is rebuilt, so a live
process is there before the first call; a worker that dies while idle is replaced when
readiness is checked or at the slot's next call.

Workers run BLAS and OpenMP single-threaded unless the environment says otherwise: the
engine works on many small matrices, for which OpenBLAS threads only cost time (about 4x
on two cores). The limits are set with ``os.environ.setdefault`` in this process before
workers start, as spawned workers inherit the environment and numpy reads it on import;
an initializer would run too late (the child imports the parent's main module first).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.context import BaseContext
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

from service.jobs.executor import (
    JobTimeoutError,
    Readiness,
    WorkerCrashedError,
    settle_within,
)
from service.jobs.progress import ManagerChannel, ProgressChannel

__all__ = ["BLAS_THREAD_VARS", "JobTimeoutError", "WorkerCrashedError", "WorkerPool"]

logger = logging.getLogger(__name__)

T = TypeVar("T")

#: Thread-count variables of OpenMP, OpenBLAS and MKL, set to "1" for workers by default.
BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: How long to wait for a killed worker to be reaped, in seconds.
_REAP_SECONDS = 5.0
#: How often a call waiting for a worker that is not warming up looks again, in seconds.
_WARM_RECHECK_S = 0.05


def _worker_processes(executor: ProcessPoolExecutor) -> list[BaseProcess]:
    """The worker processes of ``executor`` (private attribute; no public API before 3.14)."""
    return list((getattr(executor, "_processes", None) or {}).values())


#: A call every new worker process runs first (``fn``, ``args``), or None.
WarmCall = tuple[Callable[..., Any], tuple[Any, ...]] | None


class _Slot:
    """One worker process in a single-process executor of its own."""

    def __init__(
        self,
        index: int,
        context: BaseContext,
        warm_call: Callable[[], WarmCall],
        warm_done: Callable[[Future[Any]], None],
    ) -> None:
        self.index = index
        self._context = context
        self._warm_call = warm_call
        self._warm_done = warm_done
        #: warm-up calls queued on this worker (done ones are dropped when looked at)
        self.warm_ups: list[Future[Any]] = []
        self.executor = self._spawn()

    def _spawn(self) -> ProcessPoolExecutor:
        for var in BLAS_THREAD_VARS:
            os.environ.setdefault(var, "1")
        executor = ProcessPoolExecutor(max_workers=1, mp_context=self._context)
        executor.submit(os.getpid)  # start the process now, so readiness sees it
        warm = self._warm_call()
        self.warm_ups = []
        if warm is not None:  # queued before any call: a respawned worker starts warm
            future = executor.submit(warm[0], *warm[1])
            future.add_done_callback(self._warm_done)
            self.warm_ups.append(future)
        return executor

    def warming(self) -> bool:
        """Whether a warm-up call is queued or running on this worker."""
        self.warm_ups = [f for f in self.warm_ups if not f.done()]
        return bool(self.warm_ups)

    def warm(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        """Queue a warm-up call (behind the call running, before the next)."""
        future = self.executor.submit(fn, *args)
        future.add_done_callback(self._warm_done)
        self.warm_ups.append(future)
        return future

    def alive(self) -> bool:
        """Whether the slot's worker process is running."""
        return any(process.is_alive() for process in _worker_processes(self.executor))

    def submit(self, fn: Callable[..., T], *args: Any) -> Future[T]:
        """Queue ``fn(*args)`` on this slot's process (respawned first if it died idle)."""
        try:
            return self.executor.submit(fn, *args)
        except BrokenProcessPool:  # the worker died while idle: the call has not started
            logger.warning("idle worker %d had died; respawning", self.index)
            self.rebuild()
            return self.executor.submit(fn, *args)

    def rebuild(self) -> None:
        """Kill the worker (if still running), drop the executor, spawn a new one."""
        self.kill()
        self.executor = self._spawn()

    def kill(self) -> None:
        """End the worker now and reap it."""
        processes = _worker_processes(self.executor)
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.kill()
        for process in processes:
            process.join(timeout=_REAP_SECONDS)


class _LimitReachedError(Exception):
    """Internal: the wait for a call ran out (kept apart from a TimeoutError of the call)."""


async def _wait_with_limit(future: Future[T], timeout: float | None) -> T:
    """The result of ``future``; :class:`_LimitReachedError` if ``timeout`` s pass first."""
    wrapped = asyncio.wrap_future(future)
    try:
        done, _ = await asyncio.wait({wrapped}, timeout=timeout)
    except asyncio.CancelledError:
        wrapped.cancel()
        raise
    if not done:
        wrapped.cancel()
        raise _LimitReachedError
    return wrapped.result()


class WorkerPool:
    """Worker processes for CPU-bound calls on plain data, one call per process at a time.

    Parameters
    ----------
    workers : int
        Number of worker processes (and of calls running at once).
    start_method : str
        ``"spawn"`` (default): workers do not inherit the server's threads or sockets.
    """

    kind = "local"

    def __init__(self, workers: int, *, start_method: str = "spawn") -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = workers
        context = multiprocessing.get_context(start_method)
        self._warm: WarmCall = None
        self._slots = [
            _Slot(i, context, lambda: self._warm, self._warm_done) for i in range(workers)
        ]
        self._idle: asyncio.Queue[_Slot] = asyncio.Queue()
        for slot in self._slots:
            self._idle.put_nowait(slot)
        self._busy: set[int] = set()
        self._released = asyncio.Event()
        self._closed = False

    async def run(
        self, fn: Callable[..., T], *args: Any, timeout: float | None = None, retries: int = 1
    ) -> T:
        """Run ``fn(*args)`` in a worker without blocking the event loop.

        ``fn`` must be a module-level function and ``args`` picklable. Waits for a free
        worker first. Raises :class:`WorkerCrashedError` if the worker dies on each of
        the ``1 + retries`` tries, :class:`JobTimeoutError` if the call runs past
        ``timeout`` seconds.
        """
        slot = await self._take()
        last = 1 + max(0, retries)
        try:
            for attempt in range(1, last + 1):
                try:
                    return await _wait_with_limit(slot.submit(fn, *args), timeout)
                except BrokenProcessPool as exc:
                    logger.warning("worker %d died running %s; respawning", slot.index, fn.__name__)
                    slot.rebuild()
                    if attempt == last:
                        times = "twice" if last == 2 else f"{last} time(s)"
                        raise WorkerCrashedError(
                            f"a worker process died {times} while running {fn.__name__}"
                        ) from exc
                except _LimitReachedError:
                    logger.warning(
                        "%s ran past %g s on worker %d; killing it",
                        fn.__name__,
                        timeout,
                        slot.index,
                    )
                    slot.rebuild()
                    raise JobTimeoutError(
                        f"{fn.__name__} ran past its time limit of {timeout:g} s and was stopped",
                        timeout=float(timeout or 0),
                    ) from None
            raise AssertionError("unreachable")  # pragma: no cover
        finally:
            self._release(slot)

    async def _take(self) -> _Slot:
        if self._closed:
            raise RuntimeError("the worker pool is shut down")
        while True:
            slot = await self._idle.get()
            if not slot.warming():
                break
            # Rather a worker that is not warming up: an idle one, else wait for one that
            # is busy to be released (or for this warm-up to end), unless all are warming.
            others = [self._idle.get_nowait() for _ in range(self._idle.qsize())]
            free = next((other for other in others if not other.warming()), None)
            if free is not None:
                others[others.index(free)], slot = slot, free
            for other in others:
                self._idle.put_nowait(other)
            if free is not None or all(other.warming() for other in self._slots):
                break
            self._idle.put_nowait(slot)
            self._released.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._released.wait(), _WARM_RECHECK_S)
        self._busy.add(slot.index)
        return slot

    def _release(self, slot: _Slot) -> None:
        self._busy.discard(slot.index)
        self._idle.put_nowait(slot)
        self._released.set()

    async def ready(self) -> Readiness:
        """Ready when at least one worker process is alive; idle dead workers are respawned."""
        if self._closed:
            return Readiness(False, self.kind, 0, "the worker pool is shut down")
        for slot in self._slots:
            if slot.index not in self._busy and not slot.alive():
                logger.warning("idle worker %d is not running; respawning", slot.index)
                slot.rebuild()
        alive = sum(slot.alive() for slot in self._slots)
        detail = "" if alive else f"none of the {self.workers} worker processes is alive"
        return Readiness(alive > 0, self.kind, alive, detail)

    async def warm(
        self, fn: Callable[..., Any], *args: Any, timeout: float | None = None
    ) -> list[Any]:
        """Queue ``fn(*args)`` on every worker (after the call it runs, before the next).

        All workers but one first, then the last one, so that with two or more workers
        one is free to take a call (an upload to inspect) while the others warm up; a
        call prefers a worker that is not warming up. Returns what each worker returned,
        or the exception it raised; a respawned worker runs the same call first, until
        the next ``warm``.
        """
        if self._closed:
            return []
        self._warm = (fn, args)
        deadline = None if timeout is None else time.monotonic() + timeout
        slots = self._slots
        rounds = [slots[:-1], slots[-1:]] if len(slots) > 1 else [slots]
        outcomes: list[Any] = []
        for group in rounds:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            outcomes += await self._warm_group(group, fn, args, left)
        return outcomes

    async def _warm_group(
        self,
        group: list[_Slot],
        fn: Callable[..., Any],
        args: tuple[Any, ...],
        timeout: float | None,
    ) -> list[Any]:
        futures = []
        for slot in group:
            try:
                futures.append(asyncio.wrap_future(slot.warm(fn, *args)))
            except (BrokenProcessPool, RuntimeError) as exc:  # dead or shut down: respawned later
                logger.warning("worker %d cannot be warmed now: %s", slot.index, exc)
        return await settle_within(futures, timeout)

    def _warm_done(self, future: Future[Any]) -> None:
        """A warm-up that ended its worker is not run on respawned workers again (it would
        end them too) until the next :meth:`warm`."""
        if not future.cancelled() and isinstance(future.exception(), BrokenProcessPool):
            logger.warning("a worker died during its warm-up; respawned workers start cold")
            self._warm = None

    def progress_channel(self) -> ProgressChannel:
        """A manager queue; its proxy pickles into spawned workers."""
        return ManagerChannel()

    def shutdown(self) -> None:
        """Stop the workers now: cancel queued calls and kill running ones.

        A running segmentation is re-queued at the next start, so it is ended rather
        than waited for.
        """
        self._closed = True
        for slot in self._slots:
            slot.kill()
