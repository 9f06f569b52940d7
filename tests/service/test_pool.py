"""The worker pool: real processes, survives a dead worker, gives up after a second death."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from service.pool import BLAS_THREAD_VARS, WorkerCrashedError, WorkerPool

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


def test_zero_workers_is_refused() -> None:
    """A pool needs at least one worker."""
    with pytest.raises(ValueError, match="at least 1"):
        WorkerPool(0)
