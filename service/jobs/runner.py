"""Runs queued segmentation jobs on the executor, one consumer per worker.

Job ids wait in an :class:`asyncio.Queue`; each consumer marks a job running (recording
the library version it uses), sends plain data to a worker, and writes the outcome, with
any learned primitives, in one transaction (a learned primitive that is the same movement
as one added to the library while the job ran is reused, :mod:`service.jobs.learned`).
Jobs found queued or running at start-up (the server stopped before they ended) are
queued again. A job running past the time
limit is stopped and fails with ``job-timeout``. A job the executor lost (the Dask
scheduler went away) is queued again, without counting the attempt, and runs once the
executor is ready again. Each start of a job is an attempt,
counted in SQLite: a job whose worker dies is queued again (behind the jobs already
waiting) until :data:`MAX_ATTEMPTS` attempts ended that way, then it fails with
``worker-crashed``; a job found running at start-up (the server was killed while it
ran) counts the same, so a job that takes the server down with it is not run forever.
A stop of the server does not count against the job it interrupts. Workers get plain
data (the recording's bytes and a snapshot of the library's primitives) and return
plain results, which only this process writes to SQLite. A job that ends with a
``callback_url`` has its callback in the outbox table, sent in the background
(:mod:`service.jobs.callbacks`).
With a :class:`~service.jobs.warmup.Warmer`, consumers take their first job once the
workers are warm, and a job that wrote learned primitives has the workers warmed again.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from service.jobs import tasks
from service.jobs.callback_hosts import CallbackPolicy
from service.jobs.callbacks import CallbackOutbox
from service.jobs.executor import (
    Executor,
    ExecutorLostError,
    JobTimeoutError,
    WorkerCrashedError,
)
from service.jobs.learned import learned_matcher
from service.jobs.progress import ProgressHub
from service.jobs.warmup import Warmer
from service.problems import make_problem
from service.store import JobRecord, LibraryRecord, NotFoundError, Store

logger = logging.getLogger(__name__)

#: Attempts ended by a worker's death (or the server's, while the job ran) after which a
#: job fails as worker-crashed. With Dask, one attempt is the scheduler's allowed-failures.
MAX_ATTEMPTS = 3


def _attempts_problem(attempts: int, cause: str = "") -> dict:
    """The ``worker-crashed`` problem of a job whose every attempt killed its worker."""
    detail = (
        f"the worker running this job died in each of its {attempts} attempts"
        " (or the server was killed while it ran); it is not run again"
    )
    return make_problem(
        500,
        "worker-crashed",
        "Worker crashed",
        f"{detail}: {cause}" if cause else detail,
        attempts=attempts,
    )


#: Seconds between two readiness checks while the executor is lost.
LOST_POLL_S = 0.5


class JobRunner:
    """Consumers that take job ids off a queue and run them on the pool."""

    def __init__(
        self,
        store: Store,
        pool: Executor,
        progress: ProgressHub,
        *,
        consumers: int,
        max_bytes: int,
        callback_secret: str = "",
        callback_hosts: tuple[str, ...] = (),
        job_timeout: float | None = None,
        warmer: Warmer | None = None,
    ) -> None:
        self._warmer = warmer
        self._job_timeout = job_timeout
        self._max_bytes = max_bytes
        self.callbacks = CallbackOutbox(store, callback_secret, CallbackPolicy(callback_hosts))
        self._store = store
        self._pool = pool
        self._progress = progress
        self._n_consumers = consumers
        self._queue: asyncio.Queue[str] = asyncio.Queue()
        self._tasks: list[asyncio.Task[None]] = []

    async def start(self) -> int:
        """Re-queue interrupted jobs and start the consumers; return how many were re-queued."""
        pending, poisoned = await asyncio.to_thread(
            self._store.jobs.requeue_interrupted, MAX_ATTEMPTS, _attempts_problem(MAX_ATTEMPTS)
        )
        if poisoned:
            logger.warning(
                "%d job(s) were running when the server died, %d times: failed as worker-crashed",
                len(poisoned),
                MAX_ATTEMPTS,
            )
        self.callbacks.start()
        for job_id in pending:
            self._queue.put_nowait(job_id)
        if pending:
            logger.info("re-queued %d unfinished segmentation job(s)", len(pending))
        self._tasks = [
            asyncio.create_task(self._consume(), name=f"dmpseg-job-consumer-{i}")
            for i in range(self._n_consumers)
        ]
        return len(pending)

    def submit(self, job_id: str) -> None:
        """Queue a job already stored with status ``queued``."""
        self._queue.put_nowait(job_id)

    def progress(self, job_id: str) -> float | None:
        """In-memory progress of a running job."""
        return self._progress.get(job_id)

    async def stop(self) -> None:
        """Cancel the consumers; unfinished jobs stay queued/running in the database."""
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        await self.callbacks.stop()

    async def _consume(self) -> None:
        if self._warmer is not None:  # the first jobs run on warm workers
            await self._warmer.wait_warm()
        while True:
            job_id = await self._queue.get()
            lost: ExecutorLostError | None = None
            try:
                await self._run(job_id)
            except ExecutorLostError as exc:
                lost = exc
            except asyncio.CancelledError:
                raise
            except Exception:  # keep the consumer alive whatever one job does
                logger.exception("segmentation job %s failed unexpectedly", job_id)
                await asyncio.to_thread(
                    self._store.jobs.fail,
                    job_id,
                    make_problem(
                        500, "internal-error", "Internal error", "the job failed unexpectedly"
                    ),
                )
            finally:
                self._queue.task_done()
            if lost is not None:
                await self._requeue_when_back(job_id, lost)
                continue
            await self._notify(job_id)

    async def _requeue_when_back(self, job_id: str, exc: ExecutorLostError) -> None:
        """Queue a job the executor lost again, once the executor is ready again."""
        logger.warning("job %s: %s; queued again", job_id, exc)
        self._progress.forget(job_id)
        await asyncio.to_thread(self._store.jobs.release, job_id)  # not counted
        while not (await self._pool.ready()).ready:  # stopping here leaves it queued
            await asyncio.sleep(LOST_POLL_S)
        self._queue.put_nowait(job_id)

    async def _notify(self, job_id: str) -> None:
        """A job ended: its callback, if any, is in the outbox; send it now."""
        self.callbacks.wake()

    def _inputs(self, job: JobRecord) -> tuple[LibraryRecord, bytes]:
        """The job's library and recording bytes (one trip to the store's thread)."""
        return self._store.libraries.get(job.library), self._store.recordings.data(job.recording_id)

    async def _run(self, job_id: str) -> None:
        store = self._store
        try:
            job, primitives = await asyncio.to_thread(store.jobs.start, job_id)
        except NotFoundError as exc:
            logger.warning("job %s cannot start: %s", job_id, exc)
            with contextlib.suppress(NotFoundError):
                await asyncio.to_thread(
                    store.jobs.fail,
                    job_id,
                    make_problem(404, "library-not-found", "Library not found", str(exc)),
                )
            return
        library, data = await asyncio.to_thread(self._inputs, job)
        payload = tasks.library_payload(primitives)
        reader = {**job.options.get("reader", {}), "max_bytes": self._max_bytes}
        options = job.options.get("segment", {})
        logger.info("job %s: segmenting against %s v%s", job_id, job.library, job.library_version)
        try:
            outcome = await self._pool.run(
                tasks.segment_recording,
                data,
                reader,
                payload,
                options,
                library.dof,
                self._progress.reporter(job_id),
                timeout=self._job_timeout,
                retries=0,  # the job's own attempts, counted in SQLite, are the retries
            )
        except asyncio.CancelledError:  # the server is stopping: this attempt did not fail
            store.jobs.release(job_id)
            raise
        except WorkerCrashedError as exc:
            self._progress.forget(job_id)
            if job.attempts < MAX_ATTEMPTS:
                logger.warning(
                    "job %s: worker died (attempt %d); queued again", job_id, job.attempts
                )
                await asyncio.to_thread(store.jobs.release, job_id, keep_attempt=True)
                self._queue.put_nowait(job_id)
                return
            outcome = {"ok": False, "problem": _attempts_problem(job.attempts, str(exc))}
        except JobTimeoutError as exc:
            problem = make_problem(
                504, "job-timeout", "Job timed out", str(exc), timeout=exc.timeout
            )
            outcome = {"ok": False, "problem": problem}
        if outcome["ok"]:
            match = learned_matcher(options)
            await asyncio.to_thread(store.jobs.succeed, job_id, outcome, match=match)
            if outcome.get("learned") and self._warmer is not None:
                self._warmer.poke()  # the library changed: warm the workers for it
        else:
            await asyncio.to_thread(store.jobs.fail, job_id, outcome["problem"])
        self._progress.forget(job_id)
        logger.info("job %s: %s", job_id, "succeeded" if outcome["ok"] else "failed")
