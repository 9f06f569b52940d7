"""Warm workers: the real pool warmed for the libraries in use at start, after a library
changed and after a respawn; what is in use; progress sends throttled in time, through
a queue proxy each worker rebuilds once."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from collections.abc import AsyncIterator, Callable
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import pytest

from engine.primitives.primitive import Primitive
from service.jobs.pool import WorkerPool
from service.jobs.progress import ProgressHub, ProgressReporter
from service.jobs.warmup import Target, Warmer, targets_in_use
from service.store import Store
from tests.service.test_pool import always_crash, sleep_and_mark, square

pytestmark = pytest.mark.anyio


def memo_counts(pause: float = 0.0) -> tuple[int, int]:
    """Worker task: this worker's pid and how many primitives' tables its engine holds."""
    from engine.matching import entries

    time.sleep(pause)
    return os.getpid(), len(entries._entries)


@pytest.fixture
def store(tmp_path: Path) -> Store:
    s = Store(tmp_path / "db.sqlite3")
    yield s
    s.close()


def _library(store: Store, name: str, make_primitive: Callable[..., Primitive], n: int) -> None:
    store.libraries.create(name, 2)
    for i in range(n):
        store.primitives.add(name, f"p{i}", "demonstrations", make_primitive(2, seed=i).to_dict())


@pytest.fixture
async def warm_pool(store: Store) -> AsyncIterator[Callable[[int], Any]]:
    """``await start(workers)``: a real pool and a warmer on ``store``, both stopped after."""
    running: list[tuple[WorkerPool, Warmer]] = []

    async def start(workers: int) -> tuple[WorkerPool, Warmer]:
        pool = WorkerPool(workers)
        warmer = Warmer(store, pool, interval=0.2)
        running.append((pool, warmer))
        warmer.start()
        await asyncio.wait_for(warmer.wait_warm(), 120)
        return pool, warmer

    yield start
    for pool, warmer in running:
        await warmer.stop()
        pool.shutdown()


async def _entries_reach(pool: WorkerPool, count: int, timeout: float = 30.0) -> int:
    deadline = time.monotonic() + timeout
    while True:
        _, entries = await pool.run(memo_counts)
        if entries >= count or time.monotonic() > deadline:
            return entries
        await asyncio.sleep(0.1)


async def test_every_worker_holds_the_library_tables_after_the_first_warm_up(
    store: Store, make_primitive: Callable[..., Primitive], warm_pool: Any
) -> None:
    """Both workers of the pool built the tables of the library's three primitives
    before any job ran."""
    _library(store, "draw", make_primitive, 3)
    pool, warmer = await warm_pool(2)
    assert warmer.warm
    counts = await asyncio.gather(pool.run(memo_counts, 0.5), pool.run(memo_counts, 0.5))
    assert len({pid for pid, _ in counts}) == 2
    assert [entries for _, entries in counts] == [3, 3]


async def test_a_primitive_added_while_running_is_warmed_without_a_job(
    store: Store, make_primitive: Callable[..., Primitive], warm_pool: Any
) -> None:
    """A library version bump makes the warmer build the new primitive's tables too."""
    _library(store, "draw", make_primitive, 2)
    pool, _ = await warm_pool(1)
    assert (await pool.run(memo_counts))[1] == 2
    store.primitives.add("draw", "late", "learned", make_primitive(2, seed=9).to_dict())
    assert await _entries_reach(pool, 3) == 3


async def test_a_respawned_worker_starts_warm(
    store: Store, make_primitive: Callable[..., Primitive], warm_pool: Any
) -> None:
    """A worker killed while idle is respawned by readiness and runs the warm-up first."""
    _library(store, "draw", make_primitive, 2)
    pool, _ = await warm_pool(1)
    first_pid, _ = await pool.run(memo_counts)
    os.kill(first_pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while (await pool.ready()).workers != 1 or pool._slots[0].alive() is False:
        assert time.monotonic() < deadline
        await asyncio.sleep(0.05)
    pid, entries = await pool.run(memo_counts)
    assert pid != first_pid and entries == 2


async def test_a_call_during_a_long_warm_up_runs_at_once_on_the_worker_left_free(
    tmp_path: Path,
) -> None:
    """Two workers, a 3 s warm-up: one worker warms first, and calls made meanwhile (six
    at once, as uploads sent together) all run on the other without waiting for it."""
    pool = WorkerPool(2)
    try:
        await asyncio.gather(pool.run(square, 1), pool.run(square, 2))  # both processes up
        warming = asyncio.create_task(pool.warm(sleep_and_mark, str(tmp_path), "warm", 3.0))
        await asyncio.sleep(0.2)
        started = time.monotonic()
        results = await asyncio.gather(*(pool.run(square, i) for i in range(6)))
        assert results == [i * i for i in range(6)]
        assert time.monotonic() - started < 1.5
        outcomes = await warming
        assert sorted(outcomes) == [("warm", 1), ("warm", 2)]
    finally:
        pool.shutdown()


async def test_a_warm_up_that_ends_its_worker_is_not_run_again_on_the_respawned_one() -> None:
    """A warm-up call that kills the worker is reported, and dropped: the next call runs
    on a respawned worker instead of dying of the same warm-up (worker-crashed)."""
    pool = WorkerPool(1)
    try:
        outcomes = await pool.warm(always_crash, timeout=60)
        assert len(outcomes) == 1 and isinstance(outcomes[0], BrokenProcessPool)
        assert await pool.run(square, 3) == 9
    finally:
        pool.shutdown()


def _succeeded_job(store: Store, library: str, rate: float, segment: dict[str, Any]) -> None:
    recording = store.recordings.add(f"{library}{rate}{segment}".encode(), "csv", {})
    job = store.jobs.create(library, recording.id, {"reader": {}, "segment": segment})
    store.jobs.start(job.id)
    outcome = {"segments": [], "learned": [], "n_samples": 10, "sample_rate": rate}
    store.jobs.succeed(job.id, outcome)


def test_recent_job_grids_come_first_then_libraries_without_jobs(
    store: Store, make_primitive: Callable[..., Primitive]
) -> None:
    """Targets: the grid of each recent DMP job's library (newest first, once), then the
    other libraries at their primitives' rate; DTW jobs and empty libraries say nothing,
    and a job on a library's own rate with default options names its default target."""
    for name in ("a", "b", "c"):
        _library(store, name, make_primitive, 1)
    store.libraries.create("empty", 2)
    _succeeded_job(store, "b", 50.0, {"method": "dmp", "search": "greedy", "learn": False})
    _succeeded_job(store, "c", 25.0, {"method": "dtw"})
    found = targets_in_use(store, limit=5)
    window = (("min_duration", None), ("max_duration", None))  # the library's own window
    greedy = (("method", "dmp"), ("search", "greedy"), ("learn", False), *window)
    assert found[0] == Target("b", 2, 1 / 50.0, greedy)
    assert {t.library for t in found[1:]} == {"a", "c"}
    defaults = (("method", "dmp"), ("search", "global"), ("learn", True), *window)
    assert all(t.dt == 0.02 and t.options == defaults for t in found[1:])
    assert len(targets_in_use(store)) == 2
    before = targets_in_use(store, limit=5)
    _succeeded_job(store, "a", 50.0, {"learn": True})  # a's own rate, default options
    assert {t for t in targets_in_use(store, limit=5) if t.library == "a"} == {
        t for t in before if t.library == "a"
    }


def test_a_job_without_learning_names_its_own_grid(
    store: Store, make_primitive: Callable[..., Primitive]
) -> None:
    """Learning widens a DMP run's window of durations, so the tables of a job with
    learning off are not those of the library's default target: it names its own, and
    the tables built for that target are the ones such a job looks up."""
    import engine
    from engine.matching import entries

    _library(store, "a", make_primitive, 2)
    _succeeded_job(store, "a", 50.0, {"learn": False})
    target = targets_in_use(store, limit=5)[0]
    assert dict(target.options)["learn"] is False
    library = [Primitive.from_dict(p.parameters) for p in store.primitives.all("a")]
    entries._entries.clear()
    engine.prepare_library(library, target.dt, engine.SegmentOptions(**dict(target.options)))
    assert len(entries._entries) == 2
    engine.prepare_library(library, target.dt, engine.SegmentOptions(learn=False))
    assert len(entries._entries) == 2  # found, not built again
    engine.prepare_library(library, target.dt, engine.SegmentOptions(learn=True))
    assert len(entries._entries) == 4  # another grid


class Collected:
    """A progress sender that keeps what it was sent."""

    def __init__(self) -> None:
        self.items: list[tuple[str, float]] = []

    def put(self, item: tuple[str, float]) -> None:
        self.items.append(item)


def test_progress_of_a_short_job_is_sent_twice_not_per_percent() -> None:
    """A hundred steps within 0.1 s send the first fraction and the end only."""
    sender = Collected()
    reporter = ProgressReporter(sender, "job")
    for i in range(101):
        reporter(i / 100)
    assert sender.items == [("job", 0.0), ("job", 1.0)]


def test_progress_of_a_long_job_is_sent_at_most_every_interval() -> None:
    """Steps 0.03 s apart with a 0.05 s interval: every other step goes out."""
    sender = Collected()
    reporter = ProgressReporter(sender, "job", interval=0.05)
    for i in range(6):
        reporter(i / 10)
        time.sleep(0.03)
    sent = [fraction for _, fraction in sender.items]
    assert sent[0] == 0.0 and 2 <= len(sent) <= 4 and sent == sorted(sent)


def report_twice(reporter: ProgressReporter) -> int:
    """Worker task: report a start and an end; how many queue proxies this process rebuilt."""
    from service.jobs import progress

    reporter(0.0)
    reporter(1.0)
    return len(progress._rebuilt)


async def test_a_worker_rebuilds_the_progress_queue_once_for_all_its_jobs() -> None:
    """Three jobs' reporters on one worker: every report arrives, and the worker rebuilt
    the manager queue's proxy once (not once per job, each time with new connections)."""
    pool = WorkerPool(1)
    hub = ProgressHub()
    hub.start(pool.progress_channel())
    try:
        rebuilt = [await pool.run(report_twice, hub.reporter(f"job-{i}")) for i in range(3)]
        assert rebuilt == [1, 1, 1]
        deadline = time.monotonic() + 10
        while any(hub.get(f"job-{i}") != 1.0 for i in range(3)):
            assert time.monotonic() < deadline
            await asyncio.sleep(0.02)
    finally:
        hub.stop()
        pool.shutdown()


def test_a_worker_builds_each_stored_primitive_once(
    store: Store, make_primitive: Callable[..., Primitive]
) -> None:
    """The payload of stored primitives (their JSON as stored) gives the same primitives
    as their parameters, built once per process and then shared; a rename is another
    primitive, with the new name."""
    from service.jobs.tasks import library_of, library_payload

    _library(store, "a", make_primitive, 2)
    records = store.primitives.all("a")
    payload = library_payload(records)
    assert all(set(item) == {"key", "name", "document"} for item in payload)
    first, again = library_of(payload), library_of(library_payload(store.primitives.all("a")))
    assert all(x is y for x, y in zip(first, again, strict=True))
    fresh = library_of([{"key": str(r.id), "parameters": r.parameters} for r in records])
    assert [p.to_dict() for p in fresh] == [p.to_dict() for p in first]
    assert [p.key for p in fresh] == [p.key for p in first] == [str(r.id) for r in records]
    store.primitives.rename("a", records[0].id, "renamed")
    renamed = library_of(library_payload(store.primitives.all("a")))
    assert renamed[0].name == "renamed" and renamed[0] is not first[0]
    assert renamed[1] is first[1]
