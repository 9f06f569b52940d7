"""The 3D coffee task (Section 5.3) and real handwriting (LASA) through the engine.

Usage::

    python -m benchmarks.tasks [--seed 0] [--json PATH] [--variants paper,coarticulated]
                               [--searches greedy,global] [--lasa-sequences 20]
                               [--skip-coffee] [--skip-lasa] [--classify]

(a) Coffee: the 12-segment sequence ``A B C A B D E F F F G B`` of
:mod:`fixtures.kitchen`, segmented with the complete library (learning off), with B
removed (learning on) and with the DTW baseline; per run the predicted labels (learned
primitives as ``N1``, ``N2``...), the true ones, boundaries within 0.1 s (of 12: the 11
cuts and the end), segments correct (of 12), and whether B was learned once and
recognised as that learned primitive at all three of its occurrences.

(b) LASA: 5-segment sequences of held-out handwriting demos (:mod:`fixtures.lasa`,
trained on 4 demos per shape), rows DTW complete / DMP complete / DMP incomplete (one
primitive of each sequence removed, :func:`benchmarks.table2.run_condition`), columns as
in Table 2. Skipped with a reason when the data is absent.

(c) Timings: median seconds per sequence and samples per second.

``--classify`` adds the isolation check: every held-out instance (kitchen: 5 per
primitive; LASA: 3 per shape) segmented alone with learning off, labelled by its
longest segment.

BLAS and OpenMP run single-threaded here unless the environment says otherwise: the
engine works on many small matrices, for which extra threads only cost time.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402

import numpy as np  # noqa: E402

import engine  # noqa: E402
from benchmarks.metrics import score_sequence  # noqa: E402
from benchmarks.table2 import Row, run_condition  # noqa: E402
from fixtures import kitchen, lasa  # noqa: E402
from fixtures.sequences import LabelledSequence  # noqa: E402

MISSING = "B"


@dataclass
class CoffeeRun:
    variant: str
    condition: str
    search: str
    true: list[str]
    predicted: list[str]
    cuts_correct: int
    cuts: int
    segments_correct: int
    segments: int
    sequence_correct: bool
    learned: int
    b_learned_once: bool | None
    seconds: float
    samples: int
    cut_errors: list[float] = field(default_factory=list)


def labels_of(result: engine.SegmentationResult) -> list[str]:
    """Primitive names, learned primitives as ``N1``, ``N2``... in order of creation."""
    names = {p.key: f"N{i + 1}" for i, p in enumerate(result.learned)}
    return [
        names.get(s.primitive_key, s.primitive_key) if s.learned else s.primitive_name
        for s in result.segments
    ]


def assigned(result: engine.SegmentationResult, seq: LabelledSequence) -> list[engine.Segment]:
    """The predicted segment overlapping each true segment most (as the metrics do)."""
    b = seq.boundaries
    out = []
    for i in range(len(seq.labels)):
        ov = [max(0, min(b[i + 1], s.end) - max(b[i], s.start)) for s in result.segments]
        out.append(result.segments[int(np.argmax(ov))])
    return out


def coffee_run(
    library: list[engine.Primitive], seq: LabelledSequence, *, condition: str, search: str
) -> CoffeeRun:
    method = "dtw" if condition == "dtw" else "dmp"
    missing = MISSING if condition == "incomplete" else None
    lib = [p for p in library if p.name != missing]
    opts = engine.SegmentOptions(method=method, search=search, learn=missing is not None)
    t0 = time.perf_counter()
    result = engine.segment(seq.positions, seq.dt, lib, opts)
    seconds = time.perf_counter() - t0
    s = score_sequence(result.segments, seq.boundaries, seq.labels, seq.dt, missing=missing)
    b_once = None
    if missing is not None:
        keys = {
            a.primitive_key
            for a, lab in zip(assigned(result, seq), seq.labels, strict=True)
            if lab == missing and a.learned
        }
        n_b = sum(lab == missing for lab in seq.labels)
        hits = sum(
            a.learned and a.primitive_key in keys
            for a, lab in zip(assigned(result, seq), seq.labels, strict=True)
            if lab == missing
        )
        b_once = len(keys) == 1 and hits == n_b
    ends = np.array([x.end for x in result.segments])
    errs = [float(np.min(np.abs(ends - c)) * seq.dt) for c in seq.boundaries[1:]]
    return CoffeeRun(
        seq.variant,
        "DTW complete" if method == "dtw" else f"DMP {condition}",
        search,
        list(seq.labels),
        labels_of(result),
        s.cuts_correct,
        s.cuts,
        s.segments_correct,
        s.segments,
        s.sequence_correct,
        len(result.learned),
        b_once,
        seconds,
        int(seq.positions.shape[0]),
        [round(e, 3) for e in errs],
    )


def classify(
    library: list[engine.Primitive], tests: dict[str, list[np.ndarray]], dt: float
) -> dict[str, list[str]]:
    """Label of the longest segment of each held-out instance segmented alone."""
    out: dict[str, list[str]] = {}
    for name, insts in tests.items():
        for y in insts:
            r = engine.segment(y, dt, library, engine.SegmentOptions(learn=False))
            longest = max(r.segments, key=lambda s: s.end - s.start)
            out.setdefault(name, []).append(longest.primitive_name)
    return out


def _print_classification(title: str, conf: dict[str, list[str]]) -> int:
    n_ok = sum(p == k for k, v in conf.items() for p in v)
    n = sum(len(v) for v in conf.values())
    print(f"{title}: {n_ok}/{n} held-out instances classified correctly in isolation")
    for k, v in conf.items():
        wrong = [p for p in v if p != k]
        if wrong:
            print(f"  {k} -> {wrong}")
    return n_ok


def run_coffee(args: argparse.Namespace, report: dict) -> None:
    demos, dt = kitchen.library_demonstrations(args.seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    if args.classify:
        conf = classify(library, kitchen.test_instances(args.seed + 1), dt)
        report["kitchen_classification"] = conf
        _print_classification("kitchen", conf)
    print("\n(a) coffee task A B C A B D E F F F G B, 60 Hz")
    print(
        f"{'variant':14s} {'condition':16s} {'search':7s} {'cuts':>6s} {'labels':>7s} "
        f"{'B once':>6s} {'s':>6s}  predicted"
    )
    runs = []
    for variant in args.variants:
        seq = kitchen.coffee_sequence(args.seed, variant)
        plan = [("dtw", "greedy")] if not args.skip_dtw else []
        plan += [(c, s) for c in ("complete", "incomplete") for s in args.searches]
        for cond, search in plan:
            run = coffee_run(library, seq, condition=cond, search=search)
            runs.append(run)
            b = "" if run.b_learned_once is None else ("yes" if run.b_learned_once else "no")
            print(
                f"{variant:14s} {run.condition:16s} {search:7s} "
                f"{run.cuts_correct:2d}/{run.cuts:<3d} {run.segments_correct:2d}/{run.segments:<4d}"
                f" {b:>6s} {run.seconds:6.2f}  {' '.join(run.predicted)}",
                flush=True,
            )
        print(
            f"{variant:14s} {'truth':16s} {'':7s} {'':6s} {'':7s} {'':6s} {'':6s}  "
            f"{' '.join(seq.labels)}"
        )
    report["coffee"] = [asdict(r) for r in runs]
    secs = [r.seconds for r in runs if r.condition != "DTW complete"]
    samples = [r.samples for r in runs if r.condition != "DTW complete"]
    if secs:
        report["coffee_timing"] = {
            "median_seconds_per_sequence": float(np.median(secs)),
            "samples_per_second": float(np.sum(samples) / np.sum(secs)),
        }


def run_lasa(args: argparse.Namespace, report: dict) -> None:
    print("\n(b) LASA handwriting, 5-segment sequences of held-out demos, 100 Hz")
    try:
        train, test = lasa.split(args.seed)
    except FileNotFoundError as exc:
        print(f"skipped: {exc}")
        report["lasa"] = {"skipped": str(exc)}
        return
    library = [engine.train_primitive(v, lasa.DT, name=k) for k, v in train.items()]
    if args.classify:
        conf = classify(library, test, lasa.DT)
        report["lasa_classification"] = conf
        _print_classification("LASA", conf)
    print(
        f"{'variant':14s} {'condition':16s} {'search':7s} {'sequences':>10s} {'cuts':>9s} "
        f"{'labels':>9s} {'med s/seq':>9s} {'samples/s':>9s}"
    )
    rows = []
    for variant in args.variants:
        seqs = lasa.sequences(args.lasa_sequences, args.seed, variant, test=test)
        plan = [("dtw", "complete", "greedy")] if not args.skip_dtw else []
        plan += [("dmp", c, s) for c in ("complete", "incomplete") for s in args.searches]
        for method, cond, search in plan:
            per_seq = []
            row = Row(f"{method.upper()} {cond}", variant, search)
            for k, seq in enumerate(seqs):
                # one sequence per call to time each; run_condition draws the missing
                # primitive from (seed, 0, 11) then, so the seed carries the index k
                before = row.seconds
                run_condition(
                    library,
                    [seq],
                    method=method,
                    search=search,
                    incomplete=cond == "incomplete",
                    seed=1000 * args.seed + k,
                    row=row,
                )
                per_seq.append(row.seconds - before)
            rows.append((row, per_seq))
            print(
                f"{variant:14s} {row.condition:16s} {search:7s} "
                f"{row.sequences_correct:4d}/{row.sequences:<5d} "
                f"{row.cuts_correct:3d}/{row.cuts:<5d} {row.segments_correct:3d}/{row.segments:<5d}"
                f" {np.median(per_seq):9.2f} {row.samples / max(row.seconds, 1e-9):9.0f}",
                flush=True,
            )
    report["lasa"] = [
        {
            **r.as_json(),
            "median_seconds_per_sequence": float(np.median(p)),
            "samples_per_second": r.samples / max(r.seconds, 1e-9),
        }
        for r, p in rows
    ]


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=str, default=None)
    ap.add_argument("--variants", type=str, default="paper,coarticulated")
    ap.add_argument("--searches", type=str, default="greedy,global")
    ap.add_argument("--lasa-sequences", type=int, default=20)
    ap.add_argument("--skip-coffee", action="store_true")
    ap.add_argument("--skip-lasa", action="store_true")
    ap.add_argument("--skip-dtw", action="store_true")
    ap.add_argument("--classify", action="store_true")
    args = ap.parse_args(argv)
    args.variants = args.variants.split(",")
    args.searches = args.searches.split(",")
    report: dict = {"seed": args.seed}
    if not args.skip_coffee:
        run_coffee(args, report)
    if not args.skip_lasa:
        run_lasa(args, report)
    print("\n(c) timings (DMP runs)")
    if "coffee_timing" in report:
        t = report["coffee_timing"]
        print(
            f"coffee: median {t['median_seconds_per_sequence']:.2f} s per sequence, "
            f"{t['samples_per_second']:.0f} samples/s"
        )
    if isinstance(report.get("lasa"), list):
        for r in report["lasa"]:
            print(
                f"LASA {r['variant']:14s} {r['condition']:16s} {r['search']:7s} median "
                f"{r['median_seconds_per_sequence']:.2f} s per sequence, "
                f"{r['samples_per_second']:.0f} samples/s"
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


if __name__ == "__main__":
    main()
