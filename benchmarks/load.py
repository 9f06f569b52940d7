"""Load on a `dmpseg serve` over loopback: many clients uploading and polling at once.

Usage::

    python -m benchmarks.load [--duration 60] [--clients 8] [--readers 2] [--workers 2]
                              [--samples drawing,kitchen] [--url http://127.0.0.1:8000]
                              [--api-key KEY] [--json PATH]

Without ``--url`` it starts ``dmpseg serve`` on a free loopback port with a fresh
temporary database (the seeded ``drawing-2d`` and ``kitchen-3d`` libraries). For
``--duration`` seconds each of ``--clients`` job clients loops: upload a bundled sample
(``fixtures/samples/drawing_sequence.csv`` against ``drawing-2d`` and/or
``kitchen_sequence.mcap`` against ``kitchen-3d`` in turn, ``--samples``) to ``POST
/segmentations`` with learning off (every job is the same work), then poll ``GET
/segmentations/{id}`` until it has finished. Meanwhile ``--readers`` clients read
``GET /libraries``, ``GET /segmentations`` and ``GET /segmentations/{id}`` in a loop.
After the window the job clients finish the job they hold (no new submissions).

It prints jobs submitted / succeeded / failed, jobs per minute, requests per second,
latency p50/p95/p99 per kind of request and the errors (transport errors, 5xx and
unexpected statuses). Then it checks against the API that every submitted job exists
exactly once and has finished, and (on its own server) that no other job exists. The
exit status is 1 if a job was lost, duplicated, unfinished or failed, or any request
erred. Only loopback addresses are accepted as ``--url``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import json
import os
import statistics
import subprocess
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import urlsplit

import httpx

from benchmarks import load_startup
from service.client.local_server import free_port, serve_command, stop, wait_healthy

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "fixtures" / "samples"
POLL_INTERVAL_S = 0.25
DRAIN_TIMEOUT_S = 300.0
SERVER_START_TIMEOUT_S = 300.0


class Sample(NamedTuple):
    """A bundled recording and the seeded library it belongs to."""

    path: Path
    library: str
    media_type: str


SAMPLE_CHOICES = {
    "drawing": Sample(SAMPLES / "drawing_sequence.csv", "drawing-2d", "text/csv"),
    "kitchen": Sample(SAMPLES / "kitchen_sequence.mcap", "kitchen-3d", "application/octet-stream"),
}


@dataclass
class Tally:
    """What the clients measured: latencies by kind, errors, the jobs they created."""

    latencies: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    errors: Counter[str] = field(default_factory=Counter)
    submitted: list[str] = field(default_factory=list)
    finished: dict[str, str] = field(default_factory=dict)
    first_submit: float | None = None
    last_finish: float | None = None

    def record(self, kind: str, seconds: float) -> None:
        """One request of ``kind`` took ``seconds``."""
        self.latencies[kind].append(seconds)


async def _request(
    http: httpx.AsyncClient, tally: Tally, kind: str, method: str, url: str, **kwargs: Any
) -> httpx.Response | None:
    """One timed request; transport errors and 5xx are counted, not raised."""
    started = time.perf_counter()
    try:
        response = await http.request(method, url, **kwargs)
    except httpx.HTTPError as exc:
        tally.errors[f"{kind}: {type(exc).__name__}"] += 1
        return None
    tally.record(kind, time.perf_counter() - started)
    if response.status_code >= 500:
        tally.errors[f"{kind}: HTTP {response.status_code}"] += 1
    return response


async def job_client(
    http: httpx.AsyncClient,
    tally: Tally,
    samples: tuple[Sample, ...],
    index: int,
    deadline: float,
    drain_by: float,
) -> None:
    """Submit a sample, poll it to the end, repeat until ``deadline``."""
    turn = index
    while time.monotonic() < deadline:
        sample = samples[turn % len(samples)]
        turn += 1
        files = {"file": (sample.path.name, sample.path.read_bytes(), sample.media_type)}
        data = {"library": sample.library, "learn": "false"}
        response = await _request(
            http, tally, "submit", "POST", "/segmentations", files=files, data=data
        )
        if response is None or response.status_code != 202:
            if response is not None:
                tally.errors[f"submit: HTTP {response.status_code} {response.text[:80]}"] += 1
            await asyncio.sleep(1.0)
            continue
        job_id = response.json()["id"]
        tally.submitted.append(job_id)
        tally.first_submit = tally.first_submit or time.monotonic()
        status = await _poll(http, tally, job_id, drain_by)
        if status is not None:
            tally.finished[job_id] = status
            tally.last_finish = time.monotonic()


async def _poll(http: httpx.AsyncClient, tally: Tally, job_id: str, drain_by: float) -> str | None:
    """The job's final status, or ``None`` if it has not finished by ``drain_by``."""
    while time.monotonic() < drain_by:
        response = await _request(http, tally, "poll", "GET", f"/segmentations/{job_id}")
        if response is not None and response.status_code == 200:
            status = response.json()["status"]
            if status in ("succeeded", "failed"):
                return status
        elif response is not None:
            tally.errors[f"poll: HTTP {response.status_code}"] += 1
        await asyncio.sleep(POLL_INTERVAL_S)
    return None


async def reader(http: httpx.AsyncClient, tally: Tally, deadline: float) -> None:
    """Read the library list, the job list and one job, in a loop until ``deadline``."""
    while time.monotonic() < deadline:
        for url in ("/libraries", "/segmentations?limit=20"):
            response = await _request(http, tally, "read", "GET", url)
            if response is not None and response.status_code != 200:
                tally.errors[f"read: HTTP {response.status_code}"] += 1
        if tally.submitted:
            job = tally.submitted[len(tally.submitted) // 2]
            response = await _request(http, tally, "read", "GET", f"/segmentations/{job}")
            if response is not None and response.status_code != 200:
                tally.errors[f"read: HTTP {response.status_code}"] += 1
        await asyncio.sleep(0.05)


async def all_jobs(http: httpx.AsyncClient) -> list[dict[str, Any]]:
    """Every job the server lists, page by page."""
    jobs: list[dict[str, Any]] = []
    offset = 0
    while True:
        response = await http.get("/segmentations", params={"limit": 500, "offset": offset})
        response.raise_for_status()
        page = response.json()
        jobs.extend(page["items"])
        offset += len(page["items"])
        if not page["items"] or offset >= page["total"]:
            return jobs


class Audit(NamedTuple):
    """How the jobs the clients created compare with what the server holds."""

    lost: list[str]
    duplicated: list[str]
    unfinished: list[str]
    failed: list[str]
    others: int


def audit(submitted: list[str], listed: list[dict[str, Any]]) -> Audit:
    """Lost (submitted, not listed), duplicated (listed or submitted twice), unfinished."""
    counts = Counter(job["id"] for job in listed)
    status = {job["id"]: job["status"] for job in listed}
    mine = Counter(submitted)
    duplicated = sorted(
        {i for i, n in counts.items() if n > 1} | {i for i, n in mine.items() if n > 1}
    )
    return Audit(
        lost=sorted(i for i in mine if i not in counts),
        duplicated=duplicated,
        unfinished=sorted(i for i in mine if status.get(i) in ("queued", "running")),
        failed=sorted(i for i in mine if status.get(i) == "failed"),
        others=sum(1 for i in counts if i not in mine),
    )


def _seconds(stamp: str) -> float:
    """``2025-01-01T12:00:00.000000Z`` as seconds since the epoch."""
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def job_times(submitted: list[str], listed: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per library: jobs finished, mean seconds queued and running (server timestamps)."""
    mine = set(submitted)
    queued: dict[str, list[float]] = defaultdict(list)
    running: dict[str, list[float]] = defaultdict(list)
    for job in listed:
        if job["id"] in mine and job["started_at"] and job["finished_at"]:
            started = _seconds(job["started_at"])
            queued[job["library"]].append(started - _seconds(job["created_at"]))
            running[job["library"]].append(_seconds(job["finished_at"]) - started)
    return {
        library: {
            "jobs": len(running[library]),
            "mean_queued_s": statistics.fmean(queued[library]),
            "mean_running_s": statistics.fmean(running[library]),
        }
        for library in sorted(running)
    }


def percentiles(values: list[float]) -> dict[str, float]:
    """p50, p95, p99 and max of ``values`` in milliseconds."""
    if not values:
        return {}
    ordered = sorted(values)
    if len(ordered) == 1:
        cuts = [ordered[0]] * 99
    else:
        cuts = statistics.quantiles(ordered, n=100, method="inclusive")
    return {
        "p50_ms": 1000 * cuts[49],
        "p95_ms": 1000 * cuts[94],
        "p99_ms": 1000 * cuts[98],
        "max_ms": 1000 * ordered[-1],
        "n": len(ordered),
    }


async def run(
    url: str,
    *,
    duration: float,
    clients: int,
    readers: int,
    api_key: str | None,
    samples: tuple[Sample, ...] = tuple(SAMPLE_CHOICES.values()),
) -> dict[str, Any]:
    """Drive the load against ``url`` and return the report (see :func:`print_report`)."""
    headers = {"authorization": f"Bearer {api_key}"} if api_key else {}
    limits = httpx.Limits(max_connections=clients + readers + 2)
    tally = Tally()
    async with httpx.AsyncClient(
        base_url=url, headers=headers, timeout=60.0, limits=limits
    ) as http:
        started = time.monotonic()
        deadline = started + duration
        drain_by = deadline + DRAIN_TIMEOUT_S
        tasks = [job_client(http, tally, samples, i, deadline, drain_by) for i in range(clients)]
        tasks += [reader(http, tally, deadline) for _ in range(readers)]
        await asyncio.gather(*tasks)
        elapsed = time.monotonic() - started
        listed = await all_jobs(http)
        result = audit(tally.submitted, listed)
    window = (tally.last_finish or 0.0) - (tally.first_submit or 0.0)
    completed = sum(1 for s in tally.finished.values() if s == "succeeded")
    n_requests = sum(len(v) for v in tally.latencies.values())
    return {
        "url": url,
        "duration_s": duration,
        "elapsed_s": elapsed,
        "clients": clients,
        "readers": readers,
        "samples": [sample.path.name for sample in samples],
        "by_library": job_times(tally.submitted, listed),
        "jobs": {
            "submitted": len(tally.submitted),
            "succeeded": completed,
            "failed": sum(1 for s in tally.finished.values() if s == "failed"),
            "per_minute": 60.0 * completed / window if window > 0 else 0.0,
        },
        "requests_per_s": n_requests / elapsed if elapsed else 0.0,
        "latency": {kind: percentiles(v) for kind, v in sorted(tally.latencies.items())},
        "errors": dict(tally.errors),
        "audit": result._asdict(),
    }


def problems(report: dict[str, Any], own_server: bool) -> list[str]:
    """What makes the run fail: lost, duplicated, unfinished or failed jobs, errors."""
    found = [f"{k}: {len(v)}" for k, v in report["audit"].items() if k != "others" and v]
    if own_server and report["audit"]["others"]:
        found.append(f"jobs nobody submitted: {report['audit']['others']}")
    if report["errors"]:
        found.append(f"request errors: {sum(report['errors'].values())}")
    if not report["jobs"]["submitted"]:
        found.append("no job was submitted")
    return found


def print_report(report: dict[str, Any], failures: list[str]) -> None:
    """The report as a few human-readable lines."""
    jobs = report["jobs"]
    print(
        f"{report['clients']} job clients + {report['readers']} readers for "
        f"{report['duration_s']:.0f} s against {report['url']} (ran {report['elapsed_s']:.1f} s)"
    )
    print(
        f"jobs: {jobs['submitted']} submitted, {jobs['succeeded']} succeeded, "
        f"{jobs['failed']} failed; {jobs['per_minute']:.1f} jobs/min; "
        f"{report['requests_per_s']:.1f} requests/s"
    )
    for kind, p in report["latency"].items():
        print(
            f"  {kind:6s} n={p['n']:5d}  p50 {p['p50_ms']:7.1f} ms  p95 {p['p95_ms']:7.1f} ms  "
            f"p99 {p['p99_ms']:7.1f} ms  max {p['max_ms']:7.1f} ms"
        )
    for library, t in report["by_library"].items():
        print(
            f"  {library}: {t['jobs']} jobs, on average {t['mean_queued_s']:.1f} s queued, "
            f"{t['mean_running_s']:.1f} s running"
        )
    print(f"errors: {sum(report['errors'].values())}", report["errors"] or "")
    a = report["audit"]
    print(
        f"audit: lost {len(a['lost'])}, duplicated {len(a['duplicated'])}, "
        f"unfinished {len(a['unfinished'])}, failed {len(a['failed'])}, other jobs {a['others']}"
    )
    print("FAIL: " + "; ".join(failures) if failures else "OK: every job exactly once, finished")


def require_loopback(url: str) -> None:
    """Refuse any target that is not on this machine's loopback."""
    host = urlsplit(url).hostname or ""
    if host == "localhost":
        return
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise SystemExit(f"--url must be a loopback address (127.0.0.0/8, ::1), got {host!r}")


@contextlib.contextmanager
def local_server(
    workers: int, api_key: str | None, extra_env: dict[str, str] | None = None
) -> Iterator[str]:
    """`dmpseg serve` on a free loopback port with a fresh temporary database."""
    with tempfile.TemporaryDirectory(prefix="dmpseg-load-") as directory:
        port = free_port()
        env = {**os.environ, "PYTHONPATH": str(ROOT), "DMPSEG_SEED_LIBRARIES": "true"}
        env["DMPSEG_API_KEYS"] = api_key or ""
        env.update(extra_env or {})
        command = serve_command(port, Path(directory) / "db.sqlite3", workers)
        with (Path(directory) / "server.log").open("wb") as log:
            process = subprocess.Popen(command, cwd=ROOT, env=env, stderr=log)
            base = f"http://127.0.0.1:{port}"
            try:
                try:
                    wait_healthy(base, process, timeout=SERVER_START_TIMEOUT_S, poll=0.5)
                except (RuntimeError, TimeoutError) as exc:
                    raise SystemExit(str(exc)) from exc
                yield base
            finally:
                stop(process, timeout=30)


def main(argv: list[str] | None = None) -> int:
    """Run the load, print the report, return 0 only if every job is there exactly once."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of submissions")
    parser.add_argument("--clients", type=int, default=8, help="concurrent job clients")
    parser.add_argument("--readers", type=int, default=2, help="concurrent read-only clients")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (own server)")
    parser.add_argument("--url", help="a running server on loopback instead of starting one")
    parser.add_argument("--api-key", help="bearer key (own server: started with it)")
    parser.add_argument(
        "--samples",
        default="drawing,kitchen",
        help="bundled samples to upload, in turn: drawing (CSV), kitchen (MCAP)",
    )
    parser.add_argument("--json", type=Path, help="also write the report here")
    parser.add_argument(
        "--startup",
        action="store_true",
        help="instead: 20 short recordings right after start, then again (first/steady pass)",
    )
    parser.add_argument(
        "--cold-cache", action="store_true", help="--startup with an empty NUMBA_CACHE_DIR"
    )
    args = parser.parse_args(argv)
    if args.startup:
        return startup_main(args)
    if args.duration <= 0 or args.clients < 1 or args.readers < 0:
        parser.error("--duration must be > 0, --clients >= 1, --readers >= 0")
    names = [name.strip() for name in args.samples.split(",") if name.strip()]
    if not names or any(name not in SAMPLE_CHOICES for name in names):
        parser.error(f"--samples takes a list of {', '.join(SAMPLE_CHOICES)}")
    options: dict[str, Any] = {
        "samples": tuple(SAMPLE_CHOICES[name] for name in names),
        "duration": args.duration,
        "clients": args.clients,
        "readers": args.readers,
        "api_key": args.api_key,
    }
    if args.url:
        require_loopback(args.url)
        report = asyncio.run(run(args.url.rstrip("/"), **options))
    else:
        with local_server(args.workers, args.api_key) as base:
            report = asyncio.run(run(base, **options))
        report["workers"] = args.workers
    failures = problems(report, own_server=not args.url)
    print_report(report, failures)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 1 if failures else 0


def startup_main(args: argparse.Namespace) -> int:
    """``--startup``: the first and the steady pass on a server started here."""
    with load_startup.numba_cache(args.cold_cache) as extra:
        started = time.monotonic()
        with local_server(args.workers, None, extra) as base:
            health_after = time.monotonic() - started
            report = asyncio.run(load_startup.drive(base))
    report.update(workers=args.workers, cold_cache=args.cold_cache, health_after_s=health_after)
    report["engine"] = load_startup.engine_in_process(load_startup.recordings())
    load_startup.print_startup(report)
    failures = load_startup.startup_problems(report)
    print("FAIL: " + "; ".join(failures) if failures else "OK: every job succeeded")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
