"""The Dask executor on a real LocalCluster of two worker processes: calls, progress,
a worker killed mid-task, a task that kills every worker, time limits, the whole app."""

from __future__ import annotations

import asyncio
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from service.client.local_server import free_port
from service.jobs.dask_executor import DaskExecutor, _distributed
from service.jobs.executor import ExecutorUnavailableError, JobTimeoutError, WorkerCrashedError
from service.jobs.progress import ProgressHub, ProgressReporter
from service.settings import Settings
from tests.service.test_pool import _pid_of, always_crash, pid, sleep_and_mark, square

pytestmark = pytest.mark.anyio


def report_progress(reporter: ProgressReporter, fraction: float) -> str:
    """Worker task: report ``fraction`` through the reporter, return where it ran."""
    reporter(fraction)
    return "reported"


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A LocalCluster of two single-threaded worker processes; a task is retried once
    after a worker death (``allowed-failures`` 1, as the local pool does)."""
    import dask
    from distributed import LocalCluster

    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 1}),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
    ):
        yield cluster.scheduler_address


@pytest.fixture
async def executor(scheduler: str) -> Any:
    """A DaskExecutor connected to the module's cluster, waiting until both workers are up."""
    dask_executor = await asyncio.to_thread(DaskExecutor, scheduler)
    deadline = time.monotonic() + 60
    while (await dask_executor.ready()).workers < 2:
        if time.monotonic() > deadline:
            raise TimeoutError("the cluster did not get its two workers back")
        await asyncio.sleep(0.2)
    yield dask_executor
    dask_executor.shutdown()


async def test_calls_run_on_a_worker_process_and_it_is_ready(executor: DaskExecutor) -> None:
    """Results come back from a Dask worker whose pid is not ours; ready with two workers."""
    assert await executor.run(square, 7) == 49
    assert await executor.run(pid) != os.getpid()
    readiness = await executor.ready()
    assert (readiness.ready, readiness.kind, readiness.workers) == (True, "dask", 2)


async def test_progress_travels_through_the_scheduler_queue(executor: DaskExecutor) -> None:
    """A reporter sent inside a task puts its fraction where the API's hub reads it."""
    hub = ProgressHub()
    hub.start(executor.progress_channel())
    try:
        reporter = hub.reporter("job-1")
        assert reporter is not None
        assert await executor.run(report_progress, reporter, 0.5) == "reported"
        deadline = time.monotonic() + 10
        while hub.get("job-1") != 0.5 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert hub.get("job-1") == 0.5
    finally:
        hub.stop()


async def test_worker_killed_mid_task_is_survived_by_rescheduling(
    executor: DaskExecutor, tmp_path: Path
) -> None:
    """SIGKILL the worker running a task: Dask runs it again elsewhere and it succeeds."""
    task = asyncio.create_task(executor.run(sleep_and_mark, str(tmp_path), "victim", 2.0))
    os.kill(await _pid_of(tmp_path, "victim", 1), signal.SIGKILL)
    assert await task == ("victim", 2)


async def test_task_that_kills_its_workers_raises_worker_crashed(executor: DaskExecutor) -> None:
    """A task whose worker dies on the retry too ends as WorkerCrashedError (KilledWorker)."""
    with pytest.raises(WorkerCrashedError, match="KilledWorker"):
        await executor.run(always_crash)


async def test_task_past_its_time_limit_is_cancelled(
    executor: DaskExecutor, tmp_path: Path
) -> None:
    """A sleeping task past its limit raises JobTimeoutError; the cluster takes the next."""
    started = time.monotonic()
    with pytest.raises(JobTimeoutError, match="time limit of 0.5 s"):
        await executor.run(sleep_and_mark, str(tmp_path), "slow", 3.0, timeout=0.5)
    assert time.monotonic() - started < 3.0
    assert await executor.run(square, 3) == 9


def test_unreachable_scheduler_is_executor_unavailable() -> None:
    """Nothing listening at the address: ExecutorUnavailableError naming it."""
    address = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(ExecutorUnavailableError, match="cannot reach the Dask scheduler"):
        DaskExecutor(address, connect_timeout=1.0)


def test_missing_extra_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the distributed package the error names the dmpseg[dask] extra."""
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ExecutorUnavailableError, match=r"dmpseg\[dask\]"):
        _distributed()


async def test_app_on_dask_segments_and_is_ready(
    scheduler: str,
    executor: DaskExecutor,
    make_settings: Callable[..., Settings],
    drawing_csv: bytes,
    helpers: Any,
) -> None:
    """The whole service with DMPSEG_EXECUTOR set to the cluster: /ready names Dask and
    its two workers; an upload is inspected and a job segmented on the cluster."""
    async with helpers.running_app(make_settings(executor=scheduler, workers=2)) as client:
        ready = await helpers.wait_ready(client)
        assert ready.status_code == 200, ready.text
        assert ready.json() | {"version": "-"} == {
            "status": "ready",
            "version": "-",
            "database": "ok",
            "executor": "dask",
            "workers": 2,
            "warm": True,
        }
        ids = await helpers.import_trained_drawing_library(client)
        response = await client.post(
            "/segmentations",
            data={"library": "draw", "learn": "false"},
            files={"file": ("seq.csv", drawing_csv)},
        )
        assert response.status_code == 202, response.text
        job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    assert {s["primitive_id"] for s in job["result"]["segments"]} <= set(ids.values())
