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

A lost scheduler: the client cancels every task it had submitted, and each call in
flight raises :class:`ExecutorLostError` (as does a call made while disconnected), so
the job runner queues the job again instead of failing it. The client reconnects by
itself for :data:`CONNECT_TIMEOUT` seconds and then closes; :meth:`DaskExecutor.ready`
then builds a new client (at most every :data:`RECONNECT_INTERVAL` seconds), so the
service resumes when the scheduler is back, however long it was gone. Until then
``ready`` says not ready. :meth:`DaskExecutor.shutdown` takes at most a few seconds
whatever the scheduler's state.

Progress travels through a ``distributed.Queue`` held by the scheduler
(:class:`DaskQueueChannel`), opened again on a scheduler that came back. ``distributed``
is imported only when this executor is built; without the extra,
:class:`ExecutorUnavailableError` says how to install it.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any, TypeVar

from service.jobs.executor import (
    ExecutorLostError,
    ExecutorUnavailableError,
    JobTimeoutError,
    Readiness,
    WorkerCrashedError,
    settle_within,
)

logger = logging.getLogger(__name__)

T = TypeVar("T")

#: Seconds to wait for the scheduler when connecting (and for the client to reconnect by
#: itself after losing it), and when asking it for its workers.
CONNECT_TIMEOUT = 30.0
READY_TIMEOUT = 5.0
#: Seconds a new client waits for a scheduler that is back, and between two attempts.
RECONNECT_TIMEOUT = 3.0
RECONNECT_INTERVAL = 1.0
#: Longest wait for cancelling this client's tasks and for closing the client at shutdown.
CLOSE_TIMEOUT = 3.0
#: Longest wait of the progress reader for one item while connected.
PROGRESS_POLL_S = 0.5
#: Client-side connect timeout of the API process's RPCs to the scheduler (Dask's default
#: is 30 s, which a call made just after the scheduler went away would wait out).
COMM_CONNECT_TIMEOUT = "5s"

_STOP = ("", -1.0)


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


def _bounded(fn: Callable[[], Any], seconds: float, what: str) -> None:
    """Run ``fn()`` in a daemon thread and wait at most ``seconds`` for it."""

    def guarded() -> None:
        try:
            fn()
        except Exception as exc:  # the scheduler is gone: nothing left to tidy there
            logger.debug("%s: %r", what, exc)

    thread = threading.Thread(target=guarded, name=f"dmpseg-{what}", daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        logger.warning("%s did not end within %g s; left behind", what, seconds)


class DaskQueueSender:
    """The picklable end of a :class:`DaskQueueChannel`: puts into the queue by name.

    The ``distributed.Queue`` is opened on the first ``put``, inside the worker's task,
    where it finds the worker's client (opening it creates it on the scheduler if a
    restarted scheduler does not have it yet).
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
    """A ``distributed.Queue`` on the scheduler, drained by the API process.

    ``client`` returns the executor's current client (a new one after a long outage).
    :meth:`get` waits without talking to the scheduler while the client is not
    connected, opens the queue again after an error (a restarted scheduler has none),
    and returns the stop pair soon after :meth:`interrupt`.
    """

    def __init__(self, client: Callable[[], Any]) -> None:
        self.name = f"dmpseg-progress-{uuid.uuid4().hex}"
        self._client = client
        self._stopped = threading.Event()
        self._queue: Any = None
        self._queue_client: Any = None
        self._open()
        self._sender = DaskQueueSender(self.name)

    def _open(self) -> None:
        client = self._client()
        self._queue = _distributed().Queue(self.name, client=client)
        self._queue_client = client

    @property
    def sender(self) -> DaskQueueSender:
        """The end sent to workers."""
        return self._sender

    def get(self) -> tuple[str, float]:
        """The next pair (a list from the queue becomes a tuple), or the stop pair."""
        while not self._stopped.is_set():
            client = self._client()
            if client.status != "running":
                self._stopped.wait(0.2)
                continue
            try:
                if self._queue is None or self._queue_client is not client:
                    self._open()
                job_id, fraction = self._queue.get(timeout=PROGRESS_POLL_S)
            except TimeoutError:
                continue
            except Exception as exc:  # connection lost, or a restarted scheduler without it
                logger.debug("progress queue unavailable (%r); opening it again", exc)
                self._queue = None
                self._stopped.wait(0.5)
                continue
            return str(job_id), float(fraction)
        return _STOP

    def interrupt(self) -> None:
        """Make :meth:`get` return the stop pair (within about a second)."""
        self._stopped.set()

    def close(self) -> None:
        """Release the queue on the scheduler (if it is still there)."""
        self._stopped.set()
        queue = self._queue
        if queue is not None and self._client().status == "running":
            _bounded(queue.close, CLOSE_TIMEOUT, "progress-queue-release")


class DaskExecutor:
    """Runs calls as tasks on a Dask cluster.

    Parameters
    ----------
    address : str
        The scheduler, e.g. ``tcp://scheduler:8786``.
    connect_timeout : float
        Seconds to wait for the scheduler before :class:`ExecutorUnavailableError` (and
        for the client to reconnect by itself after losing it).
    """

    kind = "dask"

    def __init__(self, address: str, *, connect_timeout: float = CONNECT_TIMEOUT) -> None:
        distributed = _distributed()
        import dask

        dask.config.set({"distributed.comm.timeouts.connect": COMM_CONNECT_TIMEOUT})
        self.address = address
        self._connect_timeout = connect_timeout
        self._killed_worker: type[BaseException] = distributed.KilledWorker
        self._lock = threading.Lock()
        self._closed = False
        self._next_attempt = 0.0
        self._warm: tuple[Callable[..., Any], tuple[Any, ...]] | None = None
        self._warmed: set[str] = set()
        self._warming: set[asyncio.Future[Any]] = set()
        try:
            self._client = self._connect(connect_timeout)
        except OSError as exc:  # includes distributed's connection timeouts
            raise ExecutorUnavailableError(
                f"cannot reach the Dask scheduler at {address}: {exc}"
            ) from exc
        self._executor = self._client.get_executor(pure=False)

    def _connect(self, timeout: float) -> Any:
        return _distributed().Client(self.address, timeout=timeout, set_as_default=False)

    def _reconnect(self) -> None:
        """A new client if the old one gave up reconnecting (one attempt at a time, at
        most every :data:`RECONNECT_INTERVAL` seconds; blocks up to
        :data:`RECONNECT_TIMEOUT`)."""
        if not self._lock.acquire(blocking=False):
            return  # another attempt is under way
        try:
            if self._closed or self._client.status not in ("closed", "closing"):
                return
            if time.monotonic() < self._next_attempt:
                return
            self._next_attempt = time.monotonic() + RECONNECT_INTERVAL
            try:
                client = self._connect(RECONNECT_TIMEOUT)
            except OSError as exc:
                logger.info("the Dask scheduler at %s is still unreachable: %s", self.address, exc)
                return
            if self._closed:  # shut down while connecting
                _bounded(lambda: client.close(timeout=CLOSE_TIMEOUT), CLOSE_TIMEOUT, "dask-close")
                return
            logger.warning("connected to the Dask scheduler at %s again", self.address)
            self._client, self._executor = client, client.get_executor(pure=False)
            self._warmed = set()
        finally:
            self._lock.release()

    def _lost(self, what: str) -> ExecutorLostError:
        return ExecutorLostError(
            f"the connection to the Dask scheduler at {self.address} was lost {what}; "
            "the call can run again once it is back"
        )

    async def run(
        self, fn: Callable[..., T], *args: Any, timeout: float | None = None, retries: int = 1
    ) -> T:
        """Run ``fn(*args)`` as a task; raises :class:`WorkerCrashedError` when the task
        killed too many workers (the scheduler's ``allowed-failures``; ``retries`` is not
        used), :class:`JobTimeoutError` past ``timeout`` seconds and
        :class:`ExecutorLostError` when the scheduler is (or went) away."""
        client, executor = self._client, self._executor
        if self._closed or client.status != "running":
            raise self._lost(f"before {fn.__name__} could be sent")
        try:
            future = executor.submit(fn, *args)
        except RuntimeError as exc:  # the client closed under us
            raise self._lost(f"while sending {fn.__name__}") from exc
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
        if wrapped.cancelled():  # not by us: the client cancels all tasks when it is cut off
            raise self._lost(f"while {fn.__name__} ran")
        try:
            return wrapped.result()
        except self._killed_worker as exc:
            raise WorkerCrashedError(
                f"Dask workers died while running {fn.__name__} (KilledWorker: {exc})"
            ) from exc
        except asyncio.CancelledError as exc:
            raise self._lost(f"while {fn.__name__} ran") from exc

    async def ready(self) -> Readiness:
        """Ready when the client is connected and the scheduler has at least one worker.

        A client that gave up reconnecting is replaced here by a new one; workers seen
        for the first time get the last warm-up call.
        """
        if self._closed:
            return Readiness(False, self.kind, 0, "the Dask executor is shut down")
        if self._client.status in ("closed", "closing"):
            await asyncio.to_thread(self._reconnect)
        client = self._client
        status = client.status
        if status != "running":
            detail = f"not connected to the Dask scheduler at {self.address} (status {status})"
            return Readiness(False, self.kind, 0, detail)
        try:
            nthreads = await asyncio.wait_for(asyncio.to_thread(client.nthreads), READY_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            detail = f"the Dask scheduler at {self.address} did not answer: {exc!r}"
            return Readiness(False, self.kind, 0, detail)
        self._warm_new(list(nthreads))
        workers = len(nthreads)
        detail = "" if workers else f"the Dask scheduler at {self.address} has no workers"
        return Readiness(workers > 0, self.kind, workers, detail)

    async def warm(
        self, fn: Callable[..., Any], *args: Any, timeout: float | None = None
    ) -> list[Any]:
        """Run ``fn(*args)`` as one task pinned to each worker the scheduler knows."""
        self._warm = (fn, args)
        self._warmed = set()
        if self._closed or self._client.status != "running":
            return []
        try:
            workers = await asyncio.wait_for(
                asyncio.to_thread(self._client.nthreads), READY_TIMEOUT
            )
        except (OSError, TimeoutError) as exc:
            logger.warning("cannot list the Dask workers to warm them: %r", exc)
            return []
        futures = [self._pinned(address, fn, *args) for address in workers]
        self._warmed.update(workers)
        return await settle_within(futures, timeout)

    def _warm_new(self, workers: list[str]) -> None:
        """Send the last warm-up to workers that joined since (in the background)."""
        if self._warm is None:
            return
        fn, args = self._warm
        for address in set(workers) - self._warmed:
            self._warmed.add(address)
            future = self._pinned(address, fn, *args)
            self._warming.add(future)
            future.add_done_callback(self._warming.discard)

    def _pinned(self, address: str, fn: Callable[..., Any], *args: Any) -> asyncio.Future[Any]:
        """``fn(*args)`` as a task that only the worker at ``address`` may run."""
        pinned = self._client.get_executor(pure=False, workers=[address], allow_other_workers=False)
        return asyncio.wrap_future(pinned.submit(fn, *args))

    def progress_channel(self) -> DaskQueueChannel:
        """A queue on the scheduler that tasks put progress into."""
        return DaskQueueChannel(lambda: self._client)

    def shutdown(self) -> None:
        """Cancel this client's tasks and close the connection (the cluster keeps running),
        within about :data:`CLOSE_TIMEOUT` seconds each, whatever the scheduler's state."""
        self._closed = True
        client, executor = self._client, self._executor
        if client.status == "running":
            _bounded(lambda: executor.shutdown(wait=False), CLOSE_TIMEOUT, "dask-cancel")
        _bounded(lambda: client.close(timeout=CLOSE_TIMEOUT), CLOSE_TIMEOUT + 1, "dask-close")
