"""The interface the service runs CPU-bound calls through, and the errors of every executor.

An :class:`Executor` runs a module-level function on plain, picklable data somewhere
else (a local worker process or a Dask worker) and returns its plain result; only the
API process writes to SQLite. Two implementations:

- :class:`service.jobs.pool.WorkerPool` (``DMPSEG_EXECUTOR=local``, the default): spawned
  worker processes on this machine.
- :class:`service.jobs.dask_executor.DaskExecutor` (``DMPSEG_EXECUTOR=tcp://host:port``):
  ``distributed.Client(address).get_executor(pure=False)``, with Dask as the optional
  extra ``dmpseg[dask]``.

Which one runs is chosen where the app is built (:func:`service.api.app.build_executor`),
so no implementation imports its chooser.

Errors every executor raises instead of its own::

    ExecutorError (RuntimeError)
    ├── WorkerCrashedError       the worker running a call died, on the retry too
    ├── JobTimeoutError          a call ran past its time limit and was stopped
    ├── ExecutorLostError        the executor lost a call it had not finished (the Dask
    │                            scheduler went away): run it again once it is back
    └── ExecutorUnavailableError the executor cannot be built (extra missing, no scheduler)
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

if TYPE_CHECKING:
    from service.jobs.progress import ProgressChannel

T = TypeVar("T")


class ExecutorError(RuntimeError):
    """A call could not be run to its end by the executor."""


class WorkerCrashedError(ExecutorError):
    """A worker process died twice while running the same call."""


class JobTimeoutError(ExecutorError):
    """A call ran past its time limit; its worker was stopped (or its task cancelled).

    Attributes
    ----------
    timeout : float
        The limit that was exceeded, in seconds.
    """

    def __init__(self, message: str, *, timeout: float) -> None:
        super().__init__(message)
        self.timeout = timeout


class ExecutorLostError(ExecutorError):
    """The executor lost a call before it finished, through no fault of the call (the
    connection to the Dask scheduler broke, or there is none now). Nothing of the call's
    result was kept; it can run again once :meth:`Executor.ready` says ready."""


class ExecutorUnavailableError(ExecutorError):
    """The executor named by the settings cannot be used (extra not installed, unreachable)."""


@dataclass(frozen=True)
class Readiness:
    """Whether an executor can take work now.

    Attributes
    ----------
    ready : bool
        At least one live worker.
    kind : str
        ``"local"`` or ``"dask"``.
    workers : int
        Live workers (local processes, or workers the Dask scheduler knows).
    detail : str
        What is wrong when not ready (empty otherwise).
    """

    ready: bool
    kind: str
    workers: int
    detail: str = ""


async def settle_within(futures: list[asyncio.Future[Any]], timeout: float) -> list[Any]:
    """What each of ``futures`` ended with (its result or its exception) within ``timeout``
    seconds; those still pending then are cancelled and left out."""
    if not futures:
        return []
    done, pending = await asyncio.wait(futures, timeout=timeout)
    for future in pending:
        future.cancel()
    return [f.exception() or f.result() for f in futures if f in done and not f.cancelled()]


class Executor(Protocol):
    """Runs ``fn(*args)`` away from the event loop, on plain data."""

    async def run(
        self, fn: Callable[..., T], *args: Any, timeout: float | None = None, retries: int = 1
    ) -> T:
        """The result of ``fn(*args)``.

        Raises :class:`WorkerCrashedError` when the worker dies on the ``retries``
        retries too (the local pool; Dask's scheduler has its own count),
        :class:`JobTimeoutError` after ``timeout`` seconds (``None``: no limit) and
        :class:`ExecutorLostError` when the executor lost the call (run it again later).
        """
        ...

    async def ready(self) -> Readiness:
        """Whether a live worker can take a call now."""
        ...

    async def warm(
        self, fn: Callable[..., Any], *args: Any, timeout: float | None = None
    ) -> list[Any]:
        """Run ``fn(*args)`` once on every live worker; what each returned or raised.

        The call is also run on every worker started later (a respawned process, a
        worker that joined), until the next ``warm``. Waits at most ``timeout`` seconds
        (the results of workers that have not answered by then are left out).
        """
        ...

    def progress_channel(self) -> ProgressChannel:
        """A channel workers of this executor can send job progress through."""
        ...

    def shutdown(self) -> None:
        """Stop: cancel queued calls and end running ones, in bounded time (seconds, even
        when a remote scheduler is gone)."""
        ...
