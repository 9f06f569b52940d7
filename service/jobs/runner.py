"""Runs queued segmentation jobs on the executor, one consumer per worker.

Job ids wait in an :class:`asyncio.Queue`; each consumer marks a job running (recording
the library version it uses), sends plain data to a worker, and writes the outcome, with
any learned primitives, in one transaction. Jobs found queued or running at start-up
(the server stopped before they ended) are queued again. A job running past the time
limit is stopped and fails with ``job-timeout``; one whose worker died twice fails with
``worker-crashed``. Workers get plain data (the recording's bytes and a snapshot of the
library's primitives) and return plain results, which only this process writes to
SQLite. A job that ends with a
``callback_url`` is POSTed there in the background (:mod:`service.jobs.callbacks`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from service.jobs import tasks
from service.jobs.callbacks import CallbackSender
from service.jobs.documents import job_resource
from service.jobs.executor import Executor, JobTimeoutError, WorkerCrashedError
from service.jobs.progress import ProgressHub
from service.problems import make_problem
from service.store import NotFoundError, Store

logger = logging.getLogger(__name__)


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
        job_timeout: float | None = None,
    ) -> None:
        self._job_timeout = job_timeout
        self._max_bytes = max_bytes
        self._callbacks = CallbackSender(callback_secret)
        self._store = store
        self._pool = pool
        self._progress = progress
        self._n_consumers = consumers
        self._queue: asyncio.Queue[str] = asyncio.Queue()
        self._tasks: list[asyncio.Task[None]] = []

    async def start(self) -> int:
        """Re-queue interrupted jobs and start the consumers; return how many were re-queued."""
        pending = await asyncio.to_thread(self._store.jobs.requeue_interrupted)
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
        await self._callbacks.stop()

    async def _consume(self) -> None:
        while True:
            job_id = await self._queue.get()
            try:
                await self._run(job_id)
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
            await self._notify(job_id)

    async def _notify(self, job_id: str) -> None:
        """Send a finished job with a ``callback_url`` to it, in the background."""
        try:
            job = await asyncio.to_thread(self._store.jobs.get, job_id)
        except NotFoundError:
            return
        if job.callback_url and job.status in ("succeeded", "failed"):
            body = job_resource(job).model_dump_json().encode()
            self._callbacks.send(job.callback_url, body, f"segmentation.{job.status}")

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
        library = await asyncio.to_thread(store.libraries.get, job.library)
        data = await asyncio.to_thread(store.recordings.data, job.recording_id)
        payload = [{"key": str(p.id), "parameters": p.parameters} for p in primitives]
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
            )
        except WorkerCrashedError as exc:
            outcome = {
                "ok": False,
                "problem": make_problem(500, "worker-crashed", "Worker crashed", str(exc)),
            }
        except JobTimeoutError as exc:
            problem = make_problem(
                504, "job-timeout", "Job timed out", str(exc), timeout=exc.timeout
            )
            outcome = {"ok": False, "problem": problem}
        if outcome["ok"]:
            await asyncio.to_thread(store.jobs.succeed, job_id, outcome)
        else:
            await asyncio.to_thread(store.jobs.fail, job_id, outcome["problem"])
        self._progress.forget(job_id)
        logger.info("job %s: %s", job_id, "succeeded" if outcome["ok"] else "failed")
