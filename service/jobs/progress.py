"""Progress of running jobs, sent from workers through a channel of the executor.

Workers put ``(job_id, fraction)`` pairs, throttled to steps of 1 % and 0.1 s; a thread in the
API process drains the channel into an in-memory map that ``GET /segmentations/{id}``
reads. Progress is not written to SQLite while a job runs (it becomes 1 when it ends).

The channel belongs to the executor: the local pool uses a ``Manager().Queue()``
(:class:`ManagerChannel`), the Dask executor a ``distributed.Queue`` on the scheduler
(:class:`service.jobs.dask_executor.DaskQueueChannel`). A channel's ``sender`` is the
picklable part that travels to workers inside a :class:`ProgressReporter`. The manager
queue's sender (:class:`ManagerSender`) is rebuilt once per worker process and reused
by the jobs after the first: a proxy unpickled afresh for each job opened two extra
authenticated connections to the manager (its reference count up, then down). Its
sends go through a thread of the worker (:class:`_Outbox`), so a job does not wait for
the manager's answer: the last one (1 at the end) held every short job ~4 ms on a busy
machine (10 ms at the 90th percentile), inside its job time.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import queue
import threading
import time
from multiprocessing.managers import SyncManager
from typing import Any, Protocol

logger = logging.getLogger(__name__)

_STOP = ("", -1.0)

#: What a channel's ``get`` may raise once the channel is closing.
CHANNEL_CLOSED_ERRORS: tuple[type[BaseException], ...] = (OSError, EOFError, queue.Empty)


class ProgressSender(Protocol):
    """The picklable end of a channel: ``put((job_id, fraction))``."""

    def put(self, item: tuple[str, float]) -> Any:
        """Send one progress pair."""
        ...


class ProgressChannel(Protocol):
    """A queue from workers to the API process."""

    @property
    def sender(self) -> ProgressSender:
        """The end sent to workers."""
        ...

    def get(self) -> tuple[str, float]:
        """The next pair, blocking."""
        ...

    def interrupt(self) -> None:
        """Make a blocked :meth:`get` return the stop pair ``("", -1.0)`` soon."""
        ...

    def close(self) -> None:
        """Release the channel's resources."""
        ...


#: Queue proxies this process rebuilt from a pickled :class:`ManagerSender`, by manager
#: address and queue id; kept for the life of the process (one per server's manager).
_rebuilt: dict[tuple[Any, str], Any] = {}
_rebuilt_lock = threading.Lock()


def _rebuilt_proxy(rebuild: Any, args: tuple[Any, ...]) -> Any:
    """The queue proxy ``rebuild(*args)`` makes, made once per process and then reused."""
    token = args[1]
    key = (token.address, token.id)
    with _rebuilt_lock:
        proxy = _rebuilt.get(key)
        if proxy is None:
            proxy = _rebuilt[key] = rebuild(*args)
    return proxy


def _manager_sender(rebuild: Any, args: tuple[Any, ...]) -> ManagerSender:
    return ManagerSender(_rebuilt_proxy(rebuild, args))


class _Outbox:
    """Pairs put here are sent to ``proxy`` by a daemon thread, in order; ``put`` returns
    at once. A send that fails is dropped (progress is best effort)."""

    def __init__(self, proxy: Any) -> None:
        self._proxy = proxy
        self._items: queue.SimpleQueue[tuple[str, float]] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._send, name="dmpseg-progress-out", daemon=True)
        self._thread.start()

    def put(self, item: tuple[str, float]) -> None:
        self._items.put(item)

    def _send(self) -> None:
        while True:
            item = self._items.get()
            try:
                self._proxy.put(item)
            except Exception as exc:  # the server is stopping, or the channel was lost
                logger.debug("progress %r not sent: %r", item, exc)


#: One outbox per queue proxy of this process (by ``id`` of the proxy).
_outboxes: dict[int, _Outbox] = {}


def _outbox(proxy: Any) -> _Outbox:
    with _rebuilt_lock:
        box = _outboxes.get(id(proxy))
        if box is None or box._proxy is not proxy:
            box = _outboxes[id(proxy)] = _Outbox(proxy)
    return box


class ManagerSender:
    """The sender of a :class:`ManagerChannel`: its queue proxy, rebuilt once per process.

    Pickled, it carries what the proxy pickles to (the manager's address and the queue's
    id); unpickled in a process that already has that proxy, it uses it, with the
    connection that proxy's first send opened. ``put`` hands the pair to this process's
    sending thread for that proxy and returns without waiting for the manager.
    """

    def __init__(self, proxy: Any) -> None:
        self._proxy = proxy

    def put(self, item: tuple[str, float]) -> None:
        """Send one progress pair (from a thread of this process, in order)."""
        _outbox(self._proxy).put(item)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        rebuild, args = self._proxy.__reduce__()
        return _manager_sender, (rebuild, args)


class ManagerChannel:
    """A ``multiprocessing`` manager process holding one queue (local workers)."""

    def __init__(self) -> None:
        self._manager: SyncManager = multiprocessing.get_context("spawn").Manager()
        self._queue: Any = self._manager.Queue()
        self._sender = ManagerSender(self._queue)

    @property
    def sender(self) -> ProgressSender:
        """The queue's sender; it pickles into spawned workers (see :class:`ManagerSender`)."""
        return self._sender

    def get(self) -> tuple[str, float]:
        """The next pair."""
        return self._queue.get()

    def interrupt(self) -> None:
        """Put the stop pair into the queue."""
        with contextlib.suppress(OSError, EOFError):
            self._queue.put(_STOP)

    def close(self) -> None:
        """Stop the manager process."""
        self._manager.shutdown()


class ProgressReporter:
    """A picklable callable a worker calls with a fraction in [0, 1].

    It sends the first fraction, then at most one every ``interval`` seconds that moved
    by ``step`` or more, and 1. Each send is a round trip to another process (about
    0.1 ms when idle, milliseconds on a busy machine; the manager queue's sender makes
    it from a thread of its own), so a short job must not pay one per percent. Progress
    is best effort: a channel that fails never fails the job.
    """

    def __init__(
        self, sender: ProgressSender, job_id: str, *, step: float = 0.01, interval: float = 0.1
    ) -> None:
        self._channel = sender
        self._job_id = job_id
        self._step = step
        self._interval = interval
        self._last = -1.0
        self._sent_at = -float("inf")

    def __call__(self, fraction: float) -> None:
        fraction = min(1.0, max(0.0, float(fraction)))
        now = time.monotonic()
        moved = fraction - self._last >= self._step and now - self._sent_at >= self._interval
        if fraction == self._last or (fraction < 1.0 and self._last >= 0.0 and not moved):
            return
        self._last, self._sent_at = fraction, now
        try:
            self._channel.put((self._job_id, fraction))
        except Exception as exc:  # the server is stopping, or the channel was lost
            logger.debug("progress of %s not sent: %r", self._job_id, exc)


class ProgressHub:
    """Drains a channel into an in-memory map of job progress."""

    def __init__(self) -> None:
        self._channel: ProgressChannel | None = None
        self._thread: threading.Thread | None = None
        self._values: dict[str, float] = {}
        self._lock = threading.Lock()

    def start(self, channel: ProgressChannel | None = None) -> None:
        """Start draining ``channel`` (default: a new :class:`ManagerChannel`)."""
        self._channel = channel if channel is not None else ManagerChannel()
        self._thread = threading.Thread(target=self._drain, name="dmpseg-progress", daemon=True)
        self._thread.start()

    def reporter(self, job_id: str) -> ProgressReporter | None:
        """A reporter for ``job_id`` to send to a worker (``None`` if not started)."""
        if self._channel is None:
            return None
        with self._lock:
            self._values[job_id] = 0.0
        return ProgressReporter(self._channel.sender, job_id)

    def get(self, job_id: str) -> float | None:
        """Latest progress of a running job, if any arrived."""
        with self._lock:
            return self._values.get(job_id)

    def forget(self, job_id: str) -> None:
        """Drop a finished job's progress."""
        with self._lock:
            self._values.pop(job_id, None)

    def _drain(self) -> None:
        channel = self._channel
        while channel is not None:
            try:
                job_id, fraction = channel.get()
            except CHANNEL_CLOSED_ERRORS:
                return
            if (job_id, fraction) == _STOP:
                return
            with self._lock:
                if job_id in self._values:
                    self._values[job_id] = max(self._values[job_id], fraction)

    def stop(self) -> None:
        """Stop the thread and close the channel."""
        if self._channel is not None:
            self._channel.interrupt()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._channel is not None:
            self._channel.close()
        self._channel = self._thread = None
