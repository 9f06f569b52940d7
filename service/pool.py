"""A process pool that survives a dead worker.

:class:`WorkerPool` wraps :class:`concurrent.futures.ProcessPoolExecutor`. When a worker
dies (killed, out of memory, a segfault in a native library) the executor breaks and
every pending call fails with :class:`BrokenProcessPool`; the pool is then rebuilt once
per breakage and the call retried once. A call that breaks the pool twice raises
:class:`WorkerCrashedError`.

Workers run BLAS and OpenMP single-threaded unless the environment says otherwise: the
engine works on many small matrices, for which OpenBLAS threads only cost time (about 4x
on two cores). The limits are set with ``os.environ.setdefault`` in this process before
workers start, as spawned workers inherit the environment and numpy reads it on import;
an initializer would run too late (the child imports the parent's main module first).
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

logger = logging.getLogger(__name__)

T = TypeVar("T")

#: Thread-count variables of OpenMP, OpenBLAS and MKL, set to "1" for workers by default.
BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class WorkerCrashedError(RuntimeError):
    """A worker process died twice while running the same call."""


class WorkerPool:
    """A rebuildable process pool for CPU-bound calls on plain data.

    Parameters
    ----------
    workers : int
        Number of worker processes.
    start_method : str
        ``"spawn"`` (default): workers do not inherit the server's threads or sockets.
    """

    def __init__(self, workers: int, *, start_method: str = "spawn") -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = workers
        self._context = multiprocessing.get_context(start_method)
        self._lock = threading.Lock()
        self._generation = 0
        self._executor: ProcessPoolExecutor | None = self._new_executor()

    def _new_executor(self) -> ProcessPoolExecutor:
        # Workers are spawned lazily (at submit, and again after a crash), so the limits
        # stay in this process's environment rather than being set around creation.
        for var in BLAS_THREAD_VARS:
            os.environ.setdefault(var, "1")
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=self._context)

    def _current(self) -> tuple[ProcessPoolExecutor, int]:
        with self._lock:
            if self._executor is None:
                raise RuntimeError("the worker pool is shut down")
            return self._executor, self._generation

    def _rebuild(self, broken_generation: int) -> None:
        """Replace the executor, unless another caller already replaced this generation."""
        with self._lock:
            if self._executor is None or self._generation != broken_generation:
                return
            logger.warning("a worker process died; rebuilding the pool of %d", self.workers)
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = self._new_executor()
            self._generation += 1

    async def run(self, fn: Callable[..., T], *args: Any) -> T:
        """Run ``fn(*args)`` in a worker without blocking the event loop.

        ``fn`` must be a module-level function and ``args`` picklable. Raises
        :class:`WorkerCrashedError` if the worker dies on the retry too.
        """
        for attempt in (1, 2):
            executor, generation = self._current()
            try:
                return await asyncio.wrap_future(executor.submit(fn, *args))
            except BrokenProcessPool as exc:
                self._rebuild(generation)
                if attempt == 2:
                    raise WorkerCrashedError(
                        f"a worker process died twice while running {fn.__name__}"
                    ) from exc
        raise AssertionError("unreachable")  # pragma: no cover

    def shutdown(self) -> None:
        """Stop the workers now: cancel queued calls and terminate running ones."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is None:
            return
        # ProcessPoolExecutor (before 3.14) cannot terminate busy workers; a running
        # segmentation is re-queued at the next start, so end it instead of waiting.
        processes = list((getattr(executor, "_processes", None) or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)
