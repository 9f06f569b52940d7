"""The 3D coffee task (Section 5.3) and real handwriting (LASA) through the engine, over seeds.

Usage::

    python -m benchmarks.tasks [--seeds 0-9 | --seed S] [--jobs N] [--json PATH]
                               [--variants paper,coarticulated] [--searches greedy,global]
                               [--lasa-sequences 20] [--skip-coffee] [--skip-lasa]
                               [--skip-dtw] [--classify]

(a) Coffee: the 12-segment sequence ``A B C A B D E F F F G B`` of
:mod:`fixtures.kitchen`, segmented with the complete library (learning off), with B
removed (learning on) and with the DTW baseline; per seed and run the predicted labels
(learned primitives as ``N1``, ``N2``...), the true ones, boundaries within 0.1 s (of 12:
the 11 cuts and the end), segments correct (of 12), and whether B was learned once and
recognised as that learned primitive at all three of its occurrences.

(b) LASA: 5-segment sequences of held-out handwriting demos (:mod:`fixtures.lasa`,
trained on 4 demos per shape, the split drawn from the seed), rows DTW complete / DMP
complete / DMP incomplete (one primitive of each sequence removed,
:func:`benchmarks.table2.run_condition`), columns as in Table 2. Skipped with a reason
when the data is absent.

(c) Timings: median seconds per sequence and samples per second.

After the seeds, each row pooled over them (coffee: runs fully right, cuts and labels
in %, B learned once; LASA: as :mod:`benchmarks.table2`) with its worst seed. Seeds run
in a process pool (:mod:`benchmarks.seeds`).

``--classify`` adds the isolation check: every held-out instance (kitchen: 5 per
primitive; LASA: 3 per shape) segmented alone with learning off, labelled by its
longest segment.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from dataclasses import asdict, dataclass, field

import numpy as np

import engine
from benchmarks.metrics import assign_segments, score_sequence
from benchmarks.seeds import add_seed_arguments, format_seeds, map_seeds, seeds_of, worst_seed
from benchmarks.table2 import Row, pool_rows, run_condition
from fixtures import kitchen, lasa
from fixtures.sequences import LabelledSequence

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

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.variant, self.condition, self.search)


def labels_of(result: engine.SegmentationResult) -> list[str]:
    """Primitive names, learned primitives as ``N1``, ``N2``... in order of creation."""
    names = {p.key: f"N{i + 1}" for i, p in enumerate(result.learned)}
    return [
        names.get(s.primitive_key, s.primitive_key) if s.learned else s.primitive_name
        for s in result.segments
    ]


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
        occurrences = [
            a
            for a, lab in zip(
                assign_segments(result.segments, seq.boundaries), seq.labels, strict=True
            )
            if lab == missing
        ]
        keys = {a.primitive_key for a in occurrences if a.learned}
        b_once = len(keys) == 1 and all(a.learned for a in occurrences)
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


def _classified(conf: dict[str, list[str]]) -> tuple[int, int]:
    """Instances classified right, and in all."""
    return sum(p == k for k, v in conf.items() for p in v), sum(len(v) for v in conf.values())


def _print_classification(title: str, conf: dict[str, list[str]]) -> None:
    n_ok, n = _classified(conf)
    print(f"{title}: {n_ok}/{n} held-out instances classified correctly in isolation")
    for k, v in conf.items():
        wrong = [p for p in v if p != k]
        if wrong:
            print(f"  {k} -> {wrong}")


@dataclass
class SeedReport:
    """Everything one seed produced."""

    seed: int
    coffee: list[CoffeeRun] = field(default_factory=list)
    coffee_truth: dict[str, list[str]] = field(default_factory=dict)
    lasa: list[tuple[Row, list[float]]] = field(default_factory=list)
    lasa_skipped: str | None = None
    classification: dict[str, dict[str, list[str]]] = field(default_factory=dict)


def run_coffee(seed: int, args: argparse.Namespace, out: SeedReport) -> None:
    demos, dt = kitchen.library_demonstrations(seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    if args.classify:
        out.classification["kitchen"] = classify(library, kitchen.test_instances(seed + 1), dt)
    for variant in args.variants:
        seq = kitchen.coffee_sequence(seed, variant)
        out.coffee_truth[variant] = list(seq.labels)
        plan = [("dtw", "greedy")] if not args.skip_dtw else []
        plan += [(c, s) for c in ("complete", "incomplete") for s in args.searches]
        for cond, search in plan:
            out.coffee.append(coffee_run(library, seq, condition=cond, search=search))


def run_lasa(seed: int, args: argparse.Namespace, out: SeedReport) -> None:
    try:
        train, test = lasa.split(seed)
    except FileNotFoundError as exc:
        out.lasa_skipped = str(exc)
        return
    library = [engine.train_primitive(v, lasa.DT, name=k) for k, v in train.items()]
    if args.classify:
        out.classification["LASA"] = classify(library, test, lasa.DT)
    for variant in args.variants:
        seqs = lasa.sequences(args.lasa_sequences, seed, variant, test=test)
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
                    seed=1000 * seed + k,
                    row=row,
                )
                per_seq.append(row.seconds - before)
            out.lasa.append((row, per_seq))


def run_seed(seed: int, args: argparse.Namespace) -> SeedReport:
    out = SeedReport(seed)
    if not args.skip_coffee:
        run_coffee(seed, args, out)
    if not args.skip_lasa:
        run_lasa(seed, args, out)
    return out


COFFEE_HEAD = (
    f"{'variant':14s} {'condition':16s} {'search':7s} {'cuts':>6s} {'labels':>7s} "
    f"{'B once':>6s} {'s':>6s}  predicted"
)
LASA_HEAD = (
    f"{'variant':14s} {'condition':16s} {'search':7s} {'sequences':>10s} {'cuts':>9s} "
    f"{'labels':>9s} {'med s/seq':>9s} {'samples/s':>9s}"
)


def _b_once(run: CoffeeRun) -> str:
    return "" if run.b_learned_once is None else ("yes" if run.b_learned_once else "no")


def print_seed(rep: SeedReport) -> None:
    print(f"\n===== seed {rep.seed}")
    for title, conf in rep.classification.items():
        _print_classification(title, conf)
    if rep.coffee:
        print("\n(a) coffee task A B C A B D E F F F G B, 60 Hz")
        print(COFFEE_HEAD)
        for variant, truth in rep.coffee_truth.items():
            for run in (r for r in rep.coffee if r.variant == variant):
                print(
                    f"{variant:14s} {run.condition:16s} {run.search:7s} "
                    f"{run.cuts_correct:2d}/{run.cuts:<3d} "
                    f"{run.segments_correct:2d}/{run.segments:<4d} {_b_once(run):>6s} "
                    f"{run.seconds:6.2f}  {' '.join(run.predicted)}"
                )
            print(f"{variant:14s} {'truth':16s} {'':7s} {'':6s} {'':7s} {'':6s} {'':6s}  ", end="")
            print(" ".join(truth))
    if rep.lasa_skipped:
        print(f"\n(b) LASA handwriting skipped: {rep.lasa_skipped}")
    elif rep.lasa:
        print("\n(b) LASA handwriting, 5-segment sequences of held-out demos, 100 Hz")
        print(LASA_HEAD)
        for row, per_seq in rep.lasa:
            print(
                f"{row.variant:14s} {row.condition:16s} {row.search:7s} "
                f"{row.sequences_correct:4d}/{row.sequences:<5d} "
                f"{row.cuts_correct:3d}/{row.cuts:<5d} {row.segments_correct:3d}/{row.segments:<5d}"
                f" {np.median(per_seq):9.2f} {row.samples / max(row.seconds, 1e-9):9.0f}"
            )


def pool_coffee(reports: list[SeedReport]) -> list[dict]:
    """Per coffee row: runs fully right, cuts, labels, B learned once, pooled; worst seed."""
    by_key: dict[tuple[str, str, str], dict[int, CoffeeRun]] = {}
    for rep in reports:
        for run in rep.coffee:
            by_key.setdefault(run.key, {})[rep.seed] = run
    out = []
    for (variant, condition, search), runs in by_key.items():
        vals = list(runs.values())
        b = [r.b_learned_once for r in vals if r.b_learned_once is not None]
        worst = worst_seed(runs, lambda r: (r.sequence_correct, r.segments_correct, r.cuts_correct))
        out.append(
            {
                "variant": variant,
                "condition": condition,
                "search": search,
                "seeds": len(vals),
                "sequences_correct": sum(r.sequence_correct for r in vals),
                "cuts_correct": sum(r.cuts_correct for r in vals),
                "cuts": sum(r.cuts for r in vals),
                "segments_correct": sum(r.segments_correct for r in vals),
                "segments": sum(r.segments for r in vals),
                "learned": sum(r.learned for r in vals),
                "b_learned_once": sum(b) if b else None,
                "median_seconds": float(np.median([r.seconds for r in vals])),
                "worst_seed": worst,
                "worst_seed_cuts_labels": [runs[worst].cuts_correct, runs[worst].segments_correct],
            }
        )
    return out


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:5.1f}" if n else f"{'-':>5s}"


def print_pooled(
    reports: list[SeedReport], coffee: list[dict], lasa_rows: list[tuple[Row, int]]
) -> None:
    print(f"\n===== pooled over seeds {format_seeds([rep.seed for rep in reports])}")
    for title, (ok, n) in pool_classification(reports).items():
        print(f"{title}: {ok}/{n} held-out instances classified correctly in isolation")
    if coffee:
        print("\n(a) coffee task, one sequence per seed and variant")
        print(
            f"{'variant':14s} {'condition':16s} {'search':7s} {'all right':>9s} {'cuts %':>6s} "
            f"{'labels %':>8s} {'B once':>6s} {'learned':>7s} {'med s':>6s} "
            f"{'worst: cuts, labels':>20s}"
        )
        for r in coffee:
            b = "" if r["b_learned_once"] is None else f"{r['b_learned_once']}/{r['seeds']}"
            wc, wl = r["worst_seed_cuts_labels"]
            worst = f"{r['worst_seed']}: {wc}/12, {wl}/12"
            print(
                f"{r['variant']:14s} {r['condition']:16s} {r['search']:7s} "
                f"{r['sequences_correct']:>5d}/{r['seeds']:<3d} "
                f"{_pct(r['cuts_correct'], r['cuts']):>6s} "
                f"{_pct(r['segments_correct'], r['segments']):>8s} {b:>6s} {r['learned']:7d} "
                f"{r['median_seconds']:6.2f} {worst:>20s}"
            )
    if lasa_rows:
        print("\n(b) LASA handwriting")
        print(
            f"{'variant':14s} {'condition':16s} {'search':7s} {'sequences':>14s} {'cuts %':>6s} "
            f"{'labels %':>8s} {'s/seq':>6s} {'worst seed':>10s}"
        )
        by_seed = {rep.seed: {r.key: r for r, _ in rep.lasa} for rep in reports}
        for r, worst in lasa_rows:
            w = by_seed[worst][r.key]
            print(
                f"{r.variant:14s} {r.condition:16s} {r.search:7s} "
                f"{f'{r.sequences_correct}/{r.sequences}':>14s} "
                f"{_pct(r.cuts_correct, r.cuts):>6s} {_pct(r.segments_correct, r.segments):>8s} "
                f"{r.seconds / max(r.sequences, 1):6.2f} "
                f"{f'{worst}: {w.sequences_correct}/{w.sequences}':>10s}"
            )


def pool_classification(reports: list[SeedReport]) -> dict[str, list[int]]:
    """Per task: held-out instances classified right and in all, summed over the seeds."""
    out: dict[str, list[int]] = {}
    for rep in reports:
        for title, conf in rep.classification.items():
            ok, n = _classified(conf)
            total = out.setdefault(title, [0, 0])
            total[0] += ok
            total[1] += n
    return out


def _timings(reports: list[SeedReport]) -> dict:
    secs = [r.seconds for rep in reports for r in rep.coffee if r.condition != "DTW complete"]
    samples = [r.samples for rep in reports for r in rep.coffee if r.condition != "DTW complete"]
    out: dict = {}
    if secs:
        out["coffee"] = {
            "median_seconds_per_sequence": float(np.median(secs)),
            "samples_per_second": float(np.sum(samples) / np.sum(secs)),
        }
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    add_seed_arguments(ap)
    ap.add_argument("--json", type=str, default=None)
    ap.add_argument("--variants", type=str, default="paper,coarticulated")
    ap.add_argument("--searches", type=str, default="greedy,global")
    ap.add_argument("--lasa-sequences", type=int, default=20)
    ap.add_argument("--skip-coffee", action="store_true")
    ap.add_argument("--skip-lasa", action="store_true")
    ap.add_argument("--skip-dtw", action="store_true")
    ap.add_argument("--classify", action="store_true")
    args = ap.parse_args(argv)
    try:
        seeds = seeds_of(args)
    except ValueError as exc:
        ap.error(str(exc))
    args.variants = args.variants.split(",")
    args.searches = args.searches.split(",")
    reports = []
    for rep in map_seeds(functools.partial(run_seed, args=args), seeds, args.jobs):
        reports.append(rep)
        print_seed(rep)
    coffee = pool_coffee(reports)
    lasa_rows = pool_rows({rep.seed: [r for r, _ in rep.lasa] for rep in reports if rep.lasa})
    if len(seeds) > 1:
        print_pooled(reports, coffee, lasa_rows)
    timings = _timings(reports)
    if "coffee" in timings:
        t = timings["coffee"]
        print(
            f"\n(c) coffee DMP runs: median {t['median_seconds_per_sequence']:.2f} s per "
            f"sequence, {t['samples_per_second']:.0f} samples/s"
        )
    report = {
        "seeds": seeds,
        "per_seed": [
            {
                "seed": rep.seed,
                "coffee": [asdict(r) for r in rep.coffee],
                "lasa": (
                    {"skipped": rep.lasa_skipped}
                    if rep.lasa_skipped
                    else [
                        {
                            **r.as_json(),
                            "median_seconds_per_sequence": float(np.median(p)),
                            "samples_per_second": r.samples / max(r.seconds, 1e-9),
                        }
                        for r, p in rep.lasa
                    ]
                ),
                "classification": rep.classification,
            }
            for rep in reports
        ],
        "pooled": {
            "coffee": coffee,
            "lasa": [{**r.as_json(), "worst_seed": w} for r, w in lasa_rows],
            "classification": pool_classification(reports),
        },
        "timings": timings,
    }
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


if __name__ == "__main__":
    main()
