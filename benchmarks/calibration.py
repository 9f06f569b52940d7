"""Is a segment's confidence a probability? Reliability of the engine's posteriors.

Usage::

    python -m benchmarks.calibration [--seeds 0-4] [--json PATH] [--skip-lasa]

Segments the Table 2 sequences (both variants; complete library with learning off and
on, one primitive missing), the coffee task and the LASA sequences, and compares each
segment's reported ``confidence`` with whether its label is right: the label of the
true segment it overlaps most (a learned label is right on the missing primitive). It
prints a reliability table (confidence bins against the share right), the share right
among segments reported at 90 % or more (target: at least 90 %), and the expected
calibration error.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402

import engine  # noqa: E402
from benchmarks.table2 import build_sequences  # noqa: E402
from fixtures import drawing, kitchen, lasa  # noqa: E402
from fixtures.sequences import LabelledSequence  # noqa: E402

#: Upper edges of the reliability bins.
BINS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0)


@dataclass(frozen=True)
class Judged:
    """One segment: its reported confidence and whether its label is right."""

    source: str
    confidence: float
    correct: bool


def judge(
    segments: Sequence[engine.Segment], truth: LabelledSequence, missing: str | None
) -> list[tuple[float, bool]]:
    """``(confidence, right)`` per segment with a confidence."""
    b = truth.boundaries
    out = []
    for s in segments:
        if s.confidence is None:
            continue
        overlap = [
            max(0, min(b[i + 1], s.end) - max(b[i], s.start)) for i in range(len(truth.labels))
        ]
        label = truth.labels[int(np.argmax(overlap))]
        right = (s.learned and label == missing) or (not s.learned and s.primitive_name == label)
        out.append((float(s.confidence), bool(right)))
    return out


def _run(
    library: list[engine.Primitive],
    seqs: list[LabelledSequence],
    seed: int,
    tag: str,
    *,
    learn: bool,
    incomplete: bool,
) -> list[Judged]:
    out = []
    for k, seq in enumerate(seqs):
        lib, missing = library, None
        if incomplete:
            rng = np.random.default_rng([seed, k, 11])
            missing = seq.labels[int(rng.integers(0, len(seq.labels)))]
            lib = [p for p in library if p.name != missing]
        result = engine.segment(seq.positions, seq.dt, lib, engine.SegmentOptions(learn=learn))
        out.extend(Judged(tag, c, r) for c, r in judge(result.segments, seq, missing))
    return out


def seed_segments(seed: int, with_lasa: bool = True) -> list[Judged]:
    """Every judged segment of one seed's benchmarks."""
    demos, dt = drawing.library_demonstrations(seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    out: list[Judged] = []
    for variant in ("paper", "coarticulated"):
        seqs = build_sequences(20, seed, variant)
        out += _run(
            library, seqs, seed, f"table2-{variant}-complete", learn=False, incomplete=False
        )
        out += _run(library, seqs, seed, f"table2-{variant}-learn", learn=True, incomplete=False)
        out += _run(library, seqs, seed, f"table2-{variant}-missing", learn=True, incomplete=True)
    kdemos, kdt = kitchen.library_demonstrations(seed)
    klib = [engine.train_primitive(v, kdt, name=k) for k, v in kdemos.items()]
    for variant in ("paper", "coarticulated"):
        seq = kitchen.coffee_sequence(seed, variant)
        out += _run(klib, [seq], seed, f"coffee-{variant}", learn=False, incomplete=False)
    if with_lasa and lasa.available():
        train, test = lasa.split(seed)
        llib = [engine.train_primitive(v, lasa.DT, name=k) for k, v in train.items()]
        seqs = lasa.sequences(20, seed, "paper", test=test)
        out += _run(llib, seqs, seed, "lasa-paper", learn=False, incomplete=False)
    return out


def reliability(judged: Sequence[Judged]) -> list[dict]:
    """Per confidence bin: the segments in it, their mean confidence and share right."""
    conf = np.array([j.confidence for j in judged])
    right = np.array([j.correct for j in judged])
    rows, lo = [], 0.0
    for hi in BINS:
        sel = (conf > lo) & (conf <= hi) if lo > 0 else conf <= hi
        n = int(np.count_nonzero(sel))
        rows.append(
            {
                "bin": [lo, hi],
                "segments": n,
                "confidence": float(conf[sel].mean()) if n else None,
                "right": float(right[sel].mean()) if n else None,
            }
        )
        lo = hi
    return rows


def expected_calibration_error(judged: Sequence[Judged]) -> float:
    """Mean over segments of |bin's share right - bin's mean confidence|."""
    rows = reliability(judged)
    total = sum(r["segments"] for r in rows)
    return float(
        sum(r["segments"] * abs(r["right"] - r["confidence"]) for r in rows if r["segments"])
        / max(total, 1)
    )


def _parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-lasa", action="store_true")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    seeds = _parse_seeds(args.seeds)
    with ProcessPoolExecutor(max(1, args.jobs)) as pool:
        parts = list(pool.map(seed_segments, seeds, [not args.skip_lasa] * len(seeds)))
    judged = [j for p in parts for j in p]
    rows = reliability(judged)
    print(f"{'confidence':>14s} {'segments':>9s} {'mean conf':>10s} {'right':>7s}")
    for r in rows:
        if r["segments"]:
            print(
                f"{r['bin'][0]:5.2f} - {r['bin'][1]:4.2f} {r['segments']:9d} "
                f"{r['confidence']:10.3f} {r['right']:7.3f}"
            )
    sure = [j for j in judged if j.confidence >= 0.9]
    share = float(np.mean([j.correct for j in sure])) if sure else float("nan")
    ece = expected_calibration_error(judged)
    print(f"reported >= 0.90: {len(sure)} segments, {share:.3f} right (target >= 0.90)")
    print(f"expected calibration error: {ece:.3f}; segments in all: {len(judged)}")
    by_source: dict[str, list[Judged]] = {}
    for j in judged:
        by_source.setdefault(j.source, []).append(j)
    for src, js in sorted(by_source.items()):
        s90 = [j for j in js if j.confidence >= 0.9]
        s90_right = np.mean([j.correct for j in s90]) if s90 else float("nan")
        print(
            f"  {src:32s} {len(js):5d} segments, right {np.mean([j.correct for j in js]):.3f},"
            f" >= 0.9: {len(s90):4d} right {s90_right:.3f}"
        )
    report = {
        "seeds": seeds,
        "reliability": rows,
        "at_90": {"segments": len(sure), "right": share},
        "ece": ece,
    }
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


if __name__ == "__main__":
    main()
