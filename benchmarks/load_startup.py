"""The cold path of `dmpseg serve`: 20 short recordings right after start, then again.

``python -m benchmarks.load --startup [--workers 2] [--cold-cache] [--json PATH]`` starts
``dmpseg serve`` with a fresh temporary database and, as soon as ``GET /health``
answers, sends 20 short 2D recordings at once (paper-style 5-segment drawing sequences of
:mod:`fixtures.drawing`, seeds 0-19, about 600-700 samples at 100 Hz, learning off)
against the seeded ``drawing-2d`` library: the *first pass*. When they have all ended it
sends the same 20 again (the *steady pass*) and then once more with ``method=dtw`` (the
DTW baseline through the service, for comparison). After the server has stopped, the
same recordings go through ``engine.segment`` in the benchmark's own process (library
trained there, warm), the reference on the same machine at the same time.

Each job is measured by its **job time**, from the server's timestamps: samples per
second = recording samples / (``finished_at`` - ``started_at``). Per pass it reports the
median and the slowest job's rate, the median job time, the median time a job waited in
the queue, the wall time from the first submission to the last end, and the slowest
``POST /segmentations`` (the upload is inspected on a worker before the 202). With
``--cold-cache`` the server gets an empty ``NUMBA_CACHE_DIR``, as on a machine where the
kernels were never compiled (a fresh clone without ``./scripts/setup``).
"""

from __future__ import annotations

import asyncio
import contextlib
import statistics
import tempfile
import time
from collections.abc import Iterator
from datetime import datetime
from typing import Any

import httpx
import numpy as np

N_RECORDINGS = 20
POLL_INTERVAL_S = 0.25
PASS_TIMEOUT_S = 300.0
LIBRARY = "drawing-2d"


def recordings(n: int = N_RECORDINGS) -> list[tuple[str, bytes, int]]:
    """``(file name, CSV bytes, samples)`` of ``n`` short paper-style drawing sequences."""
    from fixtures import drawing
    from fixtures.make_samples import csv_text
    from fixtures.sequences import make_sequence

    tests = drawing.test_instances()
    out = []
    for seed in range(n):
        seq = make_sequence(tests, drawing.DT, np.random.default_rng([seed, 2012]))
        text = csv_text(seq, ("x", "y"))
        out.append((f"drawing-{seed:02d}.csv", text.encode(), int(seq.positions.shape[0])))
    return out


def _seconds(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def pass_summary(jobs: list[dict[str, Any]], wall_s: float) -> dict[str, Any]:
    """Rates by job time of finished jobs (``result.n_samples`` / run time) and waits."""
    ok = [j for j in jobs if j["status"] == "succeeded"]
    rates, runs, waits = [], [], []
    for job in ok:
        run = _seconds(job["finished_at"]) - _seconds(job["started_at"])
        runs.append(run)
        waits.append(_seconds(job["started_at"]) - _seconds(job["created_at"]))
        rates.append(job["result"]["n_samples"] / max(run, 1e-6))
    samples = sum(j["result"]["n_samples"] for j in ok)
    submits = [j["submit_s"] for j in jobs if "submit_s" in j]
    return {
        "slowest_submit_s": max(submits) if submits else 0.0,
        "jobs": len(jobs),
        "succeeded": len(ok),
        "median_samples_per_s": statistics.median(rates) if rates else 0.0,
        "slowest_samples_per_s": min(rates) if rates else 0.0,
        "median_job_s": statistics.median(runs) if runs else 0.0,
        "slowest_job_s": max(runs) if runs else 0.0,
        "median_queued_s": statistics.median(waits) if waits else 0.0,
        "wall_s": wall_s,
        "samples_per_wall_s": samples / wall_s if wall_s > 0 else 0.0,
    }


async def _one(
    http: httpx.AsyncClient, name: str, data: bytes, method: str, by: float
) -> dict[str, Any]:
    """Submit one recording and poll its job until it has ended."""
    files = {"file": (name, data, "text/csv")}
    form = {"library": LIBRARY, "learn": "false", "method": method}
    sent = time.monotonic()
    response = await http.post("/segmentations", files=files, data=form)
    submit_s = time.monotonic() - sent
    if response.status_code != 202:
        raise RuntimeError(f"submit {name}: HTTP {response.status_code} {response.text[:200]}")
    url = f"/segmentations/{response.json()['id']}"
    while time.monotonic() < by:
        job = (await http.get(url)).json()
        if job["status"] in ("succeeded", "failed"):
            return {**job, "submit_s": submit_s}
        await asyncio.sleep(POLL_INTERVAL_S)
    raise RuntimeError(f"{name}: the job did not end within {PASS_TIMEOUT_S:.0f} s")


async def one_pass(
    http: httpx.AsyncClient, items: list[tuple[str, bytes, int]], method: str
) -> dict[str, Any]:
    """All recordings submitted at once; the summary of their jobs."""
    started = time.monotonic()
    by = started + PASS_TIMEOUT_S
    jobs = await asyncio.gather(*(_one(http, n, d, method, by) for n, d, _ in items))
    return pass_summary(list(jobs), time.monotonic() - started)


async def drive(base: str) -> dict[str, Any]:
    """First pass, steady pass (DMP) and a DTW pass against a server that just started."""
    items = recordings()
    async with httpx.AsyncClient(base_url=base, timeout=60.0) as http:
        first = await one_pass(http, items, "dmp")
        steady = await one_pass(http, items, "dmp")
        dtw = await one_pass(http, items, "dtw")
        ready = (await http.get("/ready")).json()
    return {
        "recordings": len(items),
        "samples": [n for _, _, n in items],
        "first": first,
        "steady": steady,
        "steady_dtw": dtw,
        "ready_after": ready,
    }


def engine_in_process(items: list[tuple[str, bytes, int]]) -> dict[str, float]:
    """The same recordings through ``engine.segment`` in this process (the seeded
    library trained here, kernels and tables warm): the reference for the service."""
    import engine
    from fixtures import drawing
    from service.ingest import ReadOptions, read_trajectory

    demos, dt = drawing.library_demonstrations(0)
    library = [engine.train_primitive(d, dt, name=k) for k, d in demos.items()]
    trajectories = [read_trajectory(data, ReadOptions()) for _, data, _ in items]
    out = {}
    for method in ("dmp", "dtw"):
        options = engine.SegmentOptions(method=method, learn=False)
        rates = []
        for rep in range(2):  # the first pass warms the kernels and the tables
            for t in trajectories:
                started = time.perf_counter()
                engine.segment(t.positions, t.dt, library, options)
                if rep:
                    rates.append(t.n_samples / (time.perf_counter() - started))
        out[f"median_samples_per_s_{method}"] = statistics.median(rates)
    return out


@contextlib.contextmanager
def numba_cache(cold: bool) -> Iterator[dict[str, str]]:
    """Extra environment for the server: an empty ``NUMBA_CACHE_DIR`` when ``cold``."""
    if not cold:
        yield {}
        return
    with tempfile.TemporaryDirectory(prefix="dmpseg-numba-") as directory:
        yield {"NUMBA_CACHE_DIR": directory}


def print_startup(report: dict[str, Any]) -> None:
    """The three passes as a few lines."""
    samples = report["samples"]
    print(
        f"{report['recordings']} drawing recordings of {min(samples)}-{max(samples)} samples, "
        f"{report.get('workers', '?')} workers, numba cache "
        f"{'empty' if report.get('cold_cache') else 'as installed'}; "
        f"health after {report.get('health_after_s', 0.0):.1f} s"
    )
    for key, title in (("first", "first"), ("steady", "steady"), ("steady_dtw", "steady DTW")):
        p = report[key]
        print(
            f"  {title:10s} {p['succeeded']}/{p['jobs']} ok  median "
            f"{p['median_samples_per_s']:8.0f} samples/s "
            f"(slowest {p['slowest_samples_per_s']:7.0f})  job median "
            f"{1000 * p['median_job_s']:6.1f} ms (max {1000 * p['slowest_job_s']:6.1f})  queued "
            f"median {p['median_queued_s']:5.2f} s  wall {p['wall_s']:5.2f} s  "
            f"slowest submit {1000 * p['slowest_submit_s']:6.0f} ms"
        )
    if "engine" in report:
        e = report["engine"]
        print(
            f"  engine in this process, same recordings: DMP {e['median_samples_per_s_dmp']:.0f}"
            f" samples/s, DTW {e['median_samples_per_s_dtw']:.0f} (median)"
        )


def startup_problems(report: dict[str, Any]) -> list[str]:
    """Jobs that did not succeed fail the run."""
    return [
        f"{key}: {p['jobs'] - p['succeeded']} of {p['jobs']} jobs did not succeed"
        for key in ("first", "steady", "steady_dtw")
        if (p := report[key])["succeeded"] != p["jobs"]
    ]
