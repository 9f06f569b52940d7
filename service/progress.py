"""Progress of running jobs, sent from workers through a ``Manager().Queue()``.

Workers put ``(job_id, fraction)`` pairs, throttled to steps of 1 %; a thread in the
API process drains the queue into an in-memory map that ``GET /segmentations/{id}``
reads. Progress is not written to SQLite while a job runs (it becomes 1 when it ends).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import queue
import threading
from multiprocessing.managers import SyncManager
from typing import Any

logger = logging.getLogger(__name__)

_STOP = ("", -1.0)


class ProgressReporter:
    """A picklable callable a worker calls with a fraction in [0, 1]."""

    def __init__(self, channel: Any, job_id: str, *, step: float = 0.01) -> None:
        self._channel = channel
        self._job_id = job_id
        self._step = step
        self._last = -1.0

    def __call__(self, fraction: float) -> None:
        fraction = min(1.0, max(0.0, float(fraction)))
        if fraction - self._last < self._step and fraction < 1.0:
            return
        self._last = fraction
        with contextlib.suppress(OSError, EOFError):  # the server is shutting down
            self._channel.put((self._job_id, fraction))


class ProgressHub:
    """Owns the manager process, the queue and the draining thread."""

    def __init__(self) -> None:
        self._manager: SyncManager | None = None
        self._channel: Any = None
        self._thread: threading.Thread | None = None
        self._values: dict[str, float] = {}
        self._lock = threading.Lock()

    def start(self) -> None:
        """Start the manager process and the draining thread."""
        self._manager = multiprocessing.get_context("spawn").Manager()
        self._channel = self._manager.Queue()
        self._thread = threading.Thread(target=self._drain, name="dmpseg-progress", daemon=True)
        self._thread.start()

    def reporter(self, job_id: str) -> ProgressReporter | None:
        """A reporter for ``job_id`` to send to a worker (``None`` if not started)."""
        if self._channel is None:
            return None
        with self._lock:
            self._values[job_id] = 0.0
        return ProgressReporter(self._channel, job_id)

    def get(self, job_id: str) -> float | None:
        """Latest progress of a running job, if any arrived."""
        with self._lock:
            return self._values.get(job_id)

    def forget(self, job_id: str) -> None:
        """Drop a finished job's progress."""
        with self._lock:
            self._values.pop(job_id, None)

    def _drain(self) -> None:
        while True:
            try:
                job_id, fraction = self._channel.get()
            except (OSError, EOFError, queue.Empty):
                return
            if (job_id, fraction) == _STOP:
                return
            with self._lock:
                if job_id in self._values:
                    self._values[job_id] = max(self._values[job_id], fraction)

    def stop(self) -> None:
        """Stop the thread and the manager process."""
        if self._channel is not None:
            with contextlib.suppress(OSError, EOFError):
                self._channel.put(_STOP)
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._manager is not None:
            self._manager.shutdown()
        self._manager = self._channel = self._thread = None
