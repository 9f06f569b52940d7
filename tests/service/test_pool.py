"""The worker pool: real processes, survives a dead worker, gives up after a second death,
stops a call past its time limit, and a death touches only the call that was running."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from pathlib import Path

import pytest

from service.jobs.pool import BLAS_THREAD_VARS, JobTimeoutError, WorkerCrashedError, WorkerPool

pytestmark = pytest.mark.anyio


def square(x: int) -> int:
    """Worker task: x squared, and the worker's pid."""
    return x * x


def pid() -> int:
    """Worker task: the worker's process id."""
    return os.getpid()


def thread_env() -> dict[str, str | None]:
    """Worker task: the BLAS/OpenMP thread-count variables the worker sees."""
    return {var: os.environ.get(var) for var in BLAS_THREAD_VARS}


def crash_once(marker: str) -> str:
    """Worker task: die the first time (no marker file yet), succeed the second."""
    path = Path(marker)
    if not path.exists():
        path.write_text("crashed")
        os._exit(13)
    return "survived"


def always_crash() -> None:
    """Worker task: die every time."""
    os._exit(13)


def sleep_and_mark(directory: str, name: str, seconds: float) -> tuple[str, int]:
    """Worker task: write ``<name>.<attempt>.pid`` holding our pid, sleep, return both."""
    attempt = len(list(Path(directory).glob(f"{name}.*.pid"))) + 1
    (Path(directory) / f"{name}.{attempt}.pid").write_text(str(os.getpid()))
    time.sleep(seconds)
    return name, attempt


async def _pid_of(directory: Path, name: str, attempt: int, timeout: float = 30.0) -> int:
    """The pid a ``sleep_and_mark`` call wrote for ``attempt`` (waits for the file)."""
    path = directory / f"{name}.{attempt}.pid"
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.read_text()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path.name} was not written")
        await asyncio.sleep(0.05)
    return int(path.read_text())


def _is_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


async def test_calls_run_in_another_process() -> None:
    """Results come back from a worker whose pid is not ours."""
    pool = WorkerPool(1)
    try:
        assert await pool.run(square, 7) == 49
        assert await pool.run(pid) != os.getpid()
    finally:
        pool.shutdown()


async def test_workers_are_single_threaded_unless_the_environment_says_otherwise() -> None:
    """Workers see each thread-count variable as "1" unless it was already set."""
    expected = {var: os.environ.get(var, "1") for var in BLAS_THREAD_VARS}
    pool = WorkerPool(1)
    try:
        assert await pool.run(thread_env) == expected
    finally:
        pool.shutdown()


async def test_dead_worker_is_replaced_and_the_call_retried(tmp_path: Path) -> None:
    """A worker dying mid-call rebuilds the pool; the retry succeeds; the pool still works."""
    pool = WorkerPool(1)
    try:
        assert await pool.run(crash_once, str(tmp_path / "marker")) == "survived"
        assert await pool.run(square, 3) == 9
    finally:
        pool.shutdown()


async def test_call_that_kills_twice_raises_worker_crashed() -> None:
    """A call killing its worker on the retry too raises WorkerCrashedError."""
    pool = WorkerPool(1)
    try:
        with pytest.raises(WorkerCrashedError, match="died twice"):
            await pool.run(always_crash)
        assert await pool.run(square, 2) == 4
    finally:
        pool.shutdown()


async def test_call_past_its_time_limit_is_stopped_and_the_next_call_runs(
    tmp_path: Path,
) -> None:
    """A sleeping call past its limit raises JobTimeoutError quickly, its worker process is
    gone, and the pool runs the next call and stays ready."""
    pool = WorkerPool(1)
    try:
        started = time.monotonic()
        with pytest.raises(JobTimeoutError, match="time limit of 1 s") as caught:
            await pool.run(sleep_and_mark, str(tmp_path), "slow", 60.0, timeout=1.0)
        assert time.monotonic() - started < 15
        assert caught.value.timeout == 1.0
        assert not _is_running(await _pid_of(tmp_path, "slow", 1))
        assert await pool.run(square, 3, timeout=30.0) == 9
        assert (await pool.ready()).ready
    finally:
        pool.shutdown()


@pytest.mark.parametrize("kills", [1, 2])
async def test_killing_one_busy_worker_leaves_the_other_call_running(
    tmp_path: Path, kills: int
) -> None:
    """Two calls run at once on two workers; SIGKILL the worker of one (and of its retry):
    the other returns from its first and only attempt; the killed one succeeds on its
    retry after one kill and raises WorkerCrashedError after two."""
    pool = WorkerPool(2)
    try:
        victim = asyncio.create_task(pool.run(sleep_and_mark, str(tmp_path), "victim", 3.0))
        other = asyncio.create_task(pool.run(sleep_and_mark, str(tmp_path), "other", 3.0))
        await _pid_of(tmp_path, "other", 1)
        for attempt in range(1, kills + 1):
            os.kill(await _pid_of(tmp_path, "victim", attempt), signal.SIGKILL)
        assert await other == ("other", 1)
        if kills == 1:
            assert await victim == ("victim", 2)
        else:
            with pytest.raises(WorkerCrashedError, match="died twice"):
                await victim
        assert await pool.run(square, 4) == 16
    finally:
        pool.shutdown()


async def test_ready_counts_live_workers_and_respawns_an_idle_dead_one() -> None:
    """A new pool is ready with every worker alive; an idle worker killed from outside is
    respawned by the readiness check; a shut-down pool is not ready."""
    pool = WorkerPool(2)
    try:
        readiness = await pool.ready()
        assert (readiness.ready, readiness.kind, readiness.workers) == (True, "local", 2)
        os.kill(await pool.run(pid), signal.SIGKILL)
        await asyncio.sleep(0.5)
        assert (await pool.ready()).workers == 2
        assert await pool.run(square, 5) == 25
    finally:
        pool.shutdown()
    readiness = await pool.ready()
    assert not readiness.ready and "shut down" in readiness.detail


async def test_worker_dead_while_idle_does_not_use_up_the_next_calls_retry(
    tmp_path: Path,
) -> None:
    """The only worker is killed while idle; the next call, which kills its worker once,
    still succeeds on its retry (the idle death was not counted against it)."""
    pool = WorkerPool(1)
    try:
        os.kill(await pool.run(pid), signal.SIGKILL)
        await asyncio.sleep(0.5)
        assert await pool.run(crash_once, str(tmp_path / "marker")) == "survived"
    finally:
        pool.shutdown()


def test_zero_workers_is_refused() -> None:
    """A pool needs at least one worker."""
    with pytest.raises(ValueError, match="at least 1"):
        WorkerPool(0)
