"""How long a 2-minute, 6-DOF recording at 100 Hz takes to segment (in process and served).

Usage::

    python -m benchmarks.long_recording [--json PATH] [--seconds 120] [--service] [--repeats 3]
        [--phases arms|one]

Data, from :mod:`fixtures.kitchen` at 100 Hz. A 6-DOF primitive is two kitchen movements
at once, one per arm: kitchen primitive ``i`` (names A-G sorted) with primitive ``i + 3``
(mod 7), resampled to the first one's number of samples (linear in normalised time), the
second arm shifted by :data:`ARM_OFFSET`. The library: the 7 of them, each trained by
``engine.train_primitive`` from 10 demonstrations (seed 0), each arm's DOF a group that
keeps its own phase in a match (``dof_groups``; ``--phases one``: one phase for all six
DOF; through the service, the ``dof_groups`` form field). The recording chains held-out
instances (seed 2000) of randomly drawn 6-DOF primitives with
:func:`fixtures.sequences.make_sequence` (paper variant; the idea of
:func:`benchmarks.speed_memory.memory_recording`), cut to exactly ``seconds * 100``
samples; the truth is its labels and cuts up to there.

In process: ``engine.warm_up()`` and one segmentation of a 10 s recording (seed 2001)
with the library first (kernels loaded, tables built), then ``--repeats`` timed runs of
``engine.segment`` with ``engine.SegmentOptions()`` (learning on, the service's default).

``--service``: ``dmpseg serve`` with a fresh temporary database on a free loopback port
(:func:`benchmarks.real_service.local_server`, one worker per core as by default),
``/ready`` awaited, then as a user: ``POST /libraries`` (6 DOF), per primitive
``POST /libraries/{lib}/primitives`` with its 10 demonstrations as CSV files,
``POST /recordings``, one untimed job (the warmer builds the new library's tables
meanwhile), then ``--repeats`` default ``POST /segmentations``, each polled to its end and
its learned primitives deleted (:func:`benchmarks.real_service.segment_once`). Job time:
``started_at`` to ``finished_at``; wall time: request to finished job seen (50 ms polls).

Reported: median and min seconds, samples/s, segments, primitives learned, and the score
of :func:`benchmarks.metrics.score_sequence` (cut tolerance 0.1 s) of the last run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from numpy.typing import NDArray

import benchmarks  # noqa: F401  (BLAS threads to 1 before numpy works)
import engine
from benchmarks.metrics import score_sequence
from benchmarks.real_data import ROWS
from benchmarks.real_service import csv_text, local_server, segment_once, upload_primitive
from fixtures import kitchen
from fixtures.sequences import LabelledSequence, make_sequence
from service.client.api_client import Client

FloatArray = NDArray[np.float64]
DT = 0.01
#: The second arm's DOF are the partner movement shifted by this (metres).
ARM_OFFSET = np.array([0.0, -0.4, 0.0])
PARTNER_SHIFT = 3
COLUMNS = ("left_x", "left_y", "left_z", "right_x", "right_y", "right_z")
#: A phase per arm (``--phases arms``, the default): ``engine.Primitive.dof_groups``.
ARM_GROUPS = ((0, 1, 2), (3, 4, 5))
TRAIN_SEED, N_TRAIN = 0, 10
TEST_SEED, N_TEST = 2000, 5
WARM_SECONDS, WARM_SEED = 10.0, 1
CUT_TOLERANCE_S = 0.1
OPTIONS = engine.SegmentOptions()
LIBRARY = "two-arms-6d"
SEGMENT_FIELDS = ("start", "end", "t_start", "t_end", "primitive_name", "learned", "score", "tau")


def stretch(y: FloatArray, n: int) -> FloatArray:
    """``y`` (shape (m, d)) resampled to ``n`` samples over the same normalised time."""
    s_in, s_out = np.linspace(0.0, 1.0, y.shape[0]), np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(s_out, s_in, y[:, k]) for k in range(y.shape[1])])


def two_arm_instances(seed: int, n: int, dt: float = DT) -> dict[str, list[FloatArray]]:
    """``n`` instances of each 6-DOF primitive (``"A+D"``...), each shape (n_i, 6)."""
    insts = kitchen.instances(seed, n, dt=dt)
    names = sorted(insts)
    out = {}
    for i, left in enumerate(names):
        right = names[(i + PARTNER_SHIFT) % len(names)]
        out[f"{left}+{right}"] = [
            np.hstack([a, stretch(b, a.shape[0]) + ARM_OFFSET])
            for a, b in zip(insts[left], insts[right], strict=True)
        ]
    return out


def recording(seconds: float, seed: int = 0) -> LabelledSequence:
    """``seconds`` of chained held-out 6-DOF movements, cut to ``seconds / DT`` samples."""
    n = int(round(seconds / DT))
    insts = two_arm_instances(TEST_SEED + seed, N_TEST)
    rng = np.random.default_rng([seed, 67])
    names = sorted(insts)
    n_seg = int(seconds / 0.6) + 2  # movements last 0.9-1.7 s, drawn at 0.75-1.3 times that
    labels = [names[i] for i in rng.integers(0, len(names), n_seg)]
    seq = make_sequence(insts, DT, rng, labels=labels)
    if seq.positions.shape[0] < n:  # pragma: no cover - n_seg is chosen to be enough
        raise RuntimeError(f"chained {seq.positions.shape[0]} samples, wanted {n}")
    cuts = tuple(c for c in seq.cuts if c < n)
    positions = seq.positions[:n] + np.concatenate([np.zeros(3), ARM_OFFSET])
    return LabelledSequence(positions, DT, seq.labels[: len(cuts) + 1], cuts, seq.variant)


def accuracy(segments: Sequence[engine.Segment], seq: LabelledSequence) -> dict[str, Any]:
    """:func:`benchmarks.metrics.score_sequence` of ``segments`` against the truth."""
    return asdict(
        score_sequence(segments, seq.boundaries, seq.labels, seq.dt, tolerance=CUT_TOLERANCE_S)
    )


def in_process(library: list[engine.Primitive], seq: LabelledSequence, repeats: int) -> dict:
    """Warm up, then ``repeats`` timed runs of ``engine.segment``; the last run's outcome."""
    engine.warm_up()
    warm = recording(WARM_SECONDS, WARM_SEED)
    engine.segment(warm.positions, warm.dt, library, OPTIONS)
    seconds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = engine.segment(seq.positions, seq.dt, library, OPTIONS)
        seconds.append(time.perf_counter() - t0)
    median = statistics.median(seconds)
    return {
        "seconds": seconds,
        "median_s": median,
        "min_s": min(seconds),
        "samples_per_s": seq.positions.shape[0] / median,
        "segments": len(result.segments),
        "primitives_learned": len(result.learned),
        "accuracy": accuracy(result.segments, seq),
    }


def wait_ready(base: str, timeout: float = 300.0) -> float:
    """Poll ``GET /ready`` until it answers 200; the seconds waited."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            if httpx.get(f"{base}/ready", timeout=5.0).status_code == 200:
                return time.monotonic() - t0
        except httpx.TransportError:
            pass
        time.sleep(0.25)
    raise TimeoutError(f"/ready did not answer 200 within {timeout:.0f} s")


def job_segments(job: dict[str, Any]) -> list[engine.Segment]:
    """A finished job's segments as engine segments (learned ones keyed by their name)."""
    return [
        engine.Segment(
            **{k: s[k] for k in SEGMENT_FIELDS},
            primitive_key=s["primitive_name"],
            goal=tuple(s["goal"]),
        )
        for s in job["result"]["segments"]
    ]


def write_csv(path: Path, positions: FloatArray) -> Path:
    """``positions`` sampled every :data:`DT` s from t = 0 as a CSV file at ``path``."""
    path.write_text(csv_text(np.arange(positions.shape[0]) * DT, positions, COLUMNS))
    return path


def job_seconds(job: dict[str, Any]) -> float:
    """``started_at`` to ``finished_at`` of a finished job."""
    start, end = (datetime.fromisoformat(job[k]) for k in ("started_at", "finished_at"))
    return (end - start).total_seconds()


def through_service(
    demos: Mapping[str, Sequence[FloatArray]],
    seq: LabelledSequence,
    repeats: int,
    groups: tuple[tuple[int, ...], ...] | None = None,
) -> dict:
    """The library trained by upload (with ``groups`` as its ``dof_groups``) and
    ``repeats`` default jobs on the recording."""
    fields = (
        {} if groups is None else {"dof_groups": ";".join(",".join(map(str, g)) for g in groups)}
    )
    workers = max(1, os.cpu_count() or 1)
    complete = next(r for r in ROWS if r.key == "complete")  # the defaults, learning on
    with tempfile.TemporaryDirectory(prefix="dmpseg-long-") as tmp:
        folder = Path(tmp)
        with local_server(folder, workers) as base, Client(base, timeout=120.0) as client:
            ready_s = wait_ready(base)
            client.request("POST", "/libraries", json={"name": LIBRARY, "dof": len(COLUMNS)})
            for name, pieces in demos.items():
                paths = [write_csv(folder / f"{name}-{k}.csv", y) for k, y in enumerate(pieces)]
                upload_primitive(client, LIBRARY, name, paths, **fields)
            path = write_csv(folder / "long-recording.csv", seq.positions)
            recording_id = client.upload_recording(path)["id"]
            first, first_wall = segment_once(client, recording_id, LIBRARY, complete)
            runs = [segment_once(client, recording_id, LIBRARY, complete) for _ in range(repeats)]
    failed = [j["status"] for j, _ in [(first, 0.0), *runs] if j["status"] != "succeeded"]
    if failed:
        raise SystemExit(f"a segmentation job did not succeed: {failed}")
    job, _ = runs[-1]
    job_s, wall_s = [job_seconds(j) for j, _ in runs], [w for _, w in runs]
    return {
        "workers": workers,
        "ready_after_s": ready_s,
        "first_job_s": job_seconds(first),
        "first_wall_s": first_wall,
        "job_seconds": job_s,
        "wall_seconds": wall_s,
        "median_s": statistics.median(job_s),
        "min_s": min(job_s),
        "median_wall_s": statistics.median(wall_s),
        "samples": int(job["result"]["n_samples"]),
        "samples_per_s": job["result"]["n_samples"] / statistics.median(job_s),
        "segments": len(job["result"]["segments"]),
        "primitives_learned": len(job["result"]["learned_primitives"]),
        "accuracy": accuracy(job_segments(job), seq),
    }


def format_table(report: dict[str, Any]) -> str:
    """One line per path: seconds, samples/s, segments, learned, cuts and labels right."""
    d = report["data"]
    lines = [
        f"{d['seconds']:g} s, {d['samples']} samples x {d['n_dof']} DOF at {d['rate_hz']:g} Hz, "
        f"{d['true_segments']} true segments, library of {d['primitives']} primitives "
        f"({'a phase per arm' if d.get('phases', 'one') == 'arms' else 'one phase'})",
        f"{'path':<9} {'median s':>9} {'min s':>7} {'wall s':>7} {'samples/s':>10} "
        f"{'segments':>8} {'learned':>7} {'cuts <= 0.1 s':>13} {'labels':>9}",
    ]
    for path in ("in_process", "service"):
        if path not in report:
            continue
        r, a = report[path], report[path]["accuracy"]
        walls = f"{r['median_wall_s']:.2f}" if "median_wall_s" in r else "-"
        lines.append(
            f"{path:<10} {r['median_s']:>8.2f} {r['min_s']:>7.2f} {walls:>7} "
            f"{r['samples_per_s']:>10.0f} "
            f"{r['segments']:>8} {r['primitives_learned']:>7} {a['cuts_correct']:>6}/"
            f"{a['cuts']:<6} {a['segments_correct']:>4}/{a['segments']:<4}"
        )
    lines.append("  medians; service: job = started_at to finished_at, wall = request to job seen")
    if "service" in report:
        s = report["service"]
        met = "met" if s["median_wall_s"] < 2.0 else "NOT met"
        lines.append(f"  under 2 s through the service: {met}; first job {s['first_job_s']:.2f} s")
    return "\n".join(line.rstrip() for line in lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.long_recording",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--json", type=Path, help="write every result here")
    parser.add_argument("--seconds", type=float, default=120.0, help="length of the recording")
    parser.add_argument("--service", action="store_true", help="also through the HTTP API")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per path")
    parser.add_argument(
        "--phases",
        choices=["arms", "one"],
        default="arms",
        help="arms: each arm keeps its own phase (dof_groups, the default); one: one phase "
        "for all six DOF",
    )
    args = parser.parse_args(argv)
    if args.seconds < 2.0 or args.repeats < 1:
        parser.error("--seconds must be at least 2 and --repeats at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    """Build the data, time both paths, print the table, write ``--json``; 0."""
    args = parse_args(argv)
    demos = two_arm_instances(TRAIN_SEED, N_TRAIN)
    t0 = time.perf_counter()
    groups = ARM_GROUPS if args.phases == "arms" else None
    library = [
        engine.train_primitive(list(d), DT, name=k, dof_groups=groups) for k, d in demos.items()
    ]
    train_s = time.perf_counter() - t0
    seq = recording(args.seconds)
    report: dict[str, Any] = {
        "benchmark": "benchmarks.long_recording",
        "data": {
            "seconds": args.seconds,
            "samples": int(seq.positions.shape[0]),
            "n_dof": int(seq.positions.shape[1]),
            "rate_hz": 1.0 / DT,
            "primitives": len(library),
            "true_segments": len(seq.labels),
            "labels": list(seq.labels),
            "cuts": list(seq.cuts),
            "train_s": train_s,
            "phases": args.phases,
        },
        "options": vars(OPTIONS),
        "repeats": args.repeats,
        "cut_tolerance_s": CUT_TOLERANCE_S,
        "in_process": in_process(library, seq, args.repeats),
    }
    if args.service:
        report["service"] = through_service(demos, seq, args.repeats, groups)
    print(format_table(report))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
