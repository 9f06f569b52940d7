"""The Dask executor: the same calls on a ``distributed`` cluster (``DMPSEG_EXECUTOR=tcp://…``).

:class:`DaskExecutor` submits through ``distributed.Client(address).get_executor(
pure=False)`` (every call is a new task, never a cached result). Tasks carry plain data
(the recording's bytes, reader options, a snapshot of the library's primitives as
dictionaries) and return plain dictionaries; only the API process writes to SQLite.
Workers must have dmpseg installed (the same image), since functions travel by name.

Faults: when a worker dies mid-task the scheduler reschedules the task on another
worker by itself, up to ``distributed.scheduler.allowed-failures`` deaths; past that it
raises ``KilledWorker``, turned here into :class:`WorkerCrashedError` (set the option to
1 on the scheduler to get the local pool's "retried once"). A task past its time limit
is cancelled and :class:`JobTimeoutError` raised; Dask cannot interrupt a running task,
so that worker thread is busy until the function returns.

Progress travels through a ``distributed.Queue`` held by the scheduler
(:class:`DaskQueueChannel`). ``distributed`` is imported only when this executor is
built; without the extra, :class:`ExecutorUnavailableError` says how to install it.
"""

from __future__ import annotations

import asyncio
import logging
import uuid
from collections.abc import Callable
from typing import Any, TypeVar

from service.jobs.executor import (
    ExecutorUnavailableError,
    JobTimeoutError,
    Readiness,
    WorkerCrashedError,
)

logger = logging.getLogger(__name__)

T = TypeVar("T")

#: Seconds to wait for the scheduler when connecting and when asking it for its workers.
CONNECT_TIMEOUT = 30.0
READY_TIMEOUT = 5.0


def _distributed() -> Any:
    """The ``distributed`` module, or :class:`ExecutorUnavailableError` naming the extra."""
    try:
        import distributed
    except ImportError as exc:
        raise ExecutorUnavailableError(
            "DMPSEG_EXECUTOR names a Dask scheduler but the 'distributed' package is not "
            "installed; install the extra: pip install 'dmpseg[dask]'"
        ) from exc
    return distributed


class DaskQueueSender:
    """The picklable end of a :class:`DaskQueueChannel`: puts into the queue by name.

    The ``distributed.Queue`` is opened on the first ``put``, inside the worker's task,
    where it finds the worker's client.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._queue: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {"name": self.name}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.name = state["name"]
        self._queue = None

    def put(self, item: tuple[str, float]) -> None:
        """Send one progress pair to the scheduler's queue."""
        if self._queue is None:
            self._queue = _distributed().Queue(self.name)
        self._queue.put(item)


class DaskQueueChannel:
    """A ``distributed.Queue`` on the scheduler, drained by the API process."""

    def __init__(self, client: Any) -> None:
        name = f"dmpseg-progress-{uuid.uuid4().hex}"
        self._queue = _distributed().Queue(name, client=client)
        self._sender = DaskQueueSender(name)
        self._sender._queue = self._queue

    @property
    def sender(self) -> DaskQueueSender:
        """The end sent to workers."""
        return self._sender

    def get(self) -> tuple[str, float]:
        """The next pair (a list from the queue becomes a tuple)."""
        job_id, fraction = self._queue.get()
        return str(job_id), float(fraction)

    def close(self) -> None:
        """Release the queue on the scheduler."""
        try:
            self._queue.close()
        except (OSError, RuntimeError) as exc:  # the client is already gone
            logger.debug("progress queue not released: %s", exc)


class DaskExecutor:
    """Runs calls as tasks on a Dask cluster.

    Parameters
    ----------
    address : str
        The scheduler, e.g. ``tcp://scheduler:8786``.
    connect_timeout : float
        Seconds to wait for the scheduler before :class:`ExecutorUnavailableError`.
    """

    kind = "dask"

    def __init__(self, address: str, *, connect_timeout: float = CONNECT_TIMEOUT) -> None:
        distributed = _distributed()
        self.address = address
        try:
            self._client = distributed.Client(
                address, timeout=connect_timeout, set_as_default=False
            )
        except OSError as exc:  # includes distributed's connection timeouts
            raise ExecutorUnavailableError(
                f"cannot reach the Dask scheduler at {address}: {exc}"
            ) from exc
        self._executor = self._client.get_executor(pure=False)
        self._warm: tuple[Callable[..., Any], tuple[Any, ...]] | None = None
        self._killed_worker: type[BaseException] = distributed.KilledWorker

    async def run(
        self, fn: Callable[..., T], *args: Any, timeout: float | None = None, retries: int = 1
    ) -> T:
        """Run ``fn(*args)`` as a task; raises :class:`WorkerCrashedError` when the task
        killed too many workers (the scheduler's ``allowed-failures``; ``retries`` is not
        used), :class:`JobTimeoutError` past ``timeout`` seconds."""
        future = self._executor.submit(fn, *args)
        wrapped = asyncio.wrap_future(future)
        try:
            done, _ = await asyncio.wait({wrapped}, timeout=timeout)
        except asyncio.CancelledError:
            wrapped.cancel()  # cancels the task on the cluster too
            raise
        if not done:
            wrapped.cancel()
            raise JobTimeoutError(
                f"{fn.__name__} ran past its time limit of {timeout:g} s; its Dask task "
                "was cancelled",
                timeout=float(timeout or 0),
            )
        try:
            return wrapped.result()
        except self._killed_worker as exc:
            raise WorkerCrashedError(
                f"Dask workers died while running {fn.__name__} (KilledWorker: {exc})"
            ) from exc

    async def ready(self) -> Readiness:
        """Ready when the client is connected and the scheduler has at least one worker."""
        status = self._client.status
        if status != "running":
            detail = f"not connected to the Dask scheduler at {self.address} (status {status})"
            return Readiness(False, self.kind, 0, detail)
        try:
            nthreads = await asyncio.wait_for(
                asyncio.to_thread(self._client.nthreads), READY_TIMEOUT
            )
        except (OSError, TimeoutError) as exc:
            detail = f"the Dask scheduler at {self.address} did not answer: {exc!r}"
            return Readiness(False, self.kind, 0, detail)
        workers = len(nthreads)
        detail = "" if workers else f"the Dask scheduler at {self.address} has no workers"
        return Readiness(workers > 0, self.kind, workers, detail)

    async def warm(
        self, fn: Callable[..., Any], *args: Any, timeout: float | None = None
    ) -> list[Any]:
        """Run ``fn(*args)`` as one task pinned to each worker the scheduler knows."""
        self._warm = (fn, args)
        try:
            workers = await asyncio.to_thread(self._client.nthreads)
        except (OSError, TimeoutError) as exc:
            logger.warning("cannot list the Dask workers to warm them: %r", exc)
            return []
        futures = [self._pinned(address, fn, *args) for address in workers]
        if not futures:
            return []
        done, pending = await asyncio.wait(futures, timeout=timeout)
        for future in pending:
            future.cancel()
        return [f.exception() or f.result() for f in futures if f in done and not f.cancelled()]

    def _pinned(self, address: str, fn: Callable[..., Any], *args: Any) -> asyncio.Future[Any]:
        """``fn(*args)`` as a task that only the worker at ``address`` may run."""
        pinned = self._client.get_executor(pure=False, workers=[address], allow_other_workers=False)
        return asyncio.wrap_future(pinned.submit(fn, *args))

    def progress_channel(self) -> DaskQueueChannel:
        """A queue on the scheduler that tasks put progress into."""
        return DaskQueueChannel(self._client)

    def shutdown(self) -> None:
        """Cancel this client's tasks and close the connection (the cluster keeps running)."""
        self._executor.shutdown(wait=False)
        self._client.close()
