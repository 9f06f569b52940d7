"""Confusable primitives: how often a complete library mixes up shapes that differ slightly.

Usage::

    python -m benchmarks.confusable [--seeds 0-9 | --seed S] [--jobs N] [--sequences 20]
                                    [--json PATH] [--explain]

Per seed, the six arcs of :mod:`fixtures.confusable` (three pairs: a chord turned by 15
degrees, a 120-degree arc against a semicircle, a 40 % lower bulge) are trained from 10
demonstrations each, and ``--sequences`` paper-style sequences of 5 held-out instances
(durations scaled 0.6-1.6, goals of travelling DOF 0.7-1.4) are segmented with the
complete library by the global search, learning off and on. Printed per seed and pooled
over the seeds (with the worst seed): sequences fully right, cuts within 0.1 s, labels
right, labels *confused* (a true segment labelled by another library primitive; in % of
labels; target <= 2 %), labels taken by a learned primitive and primitives learned
(false novelty, learning on), and the confusion matrix (true shape per row, predicted per
column, ``new`` for learned primitives). ``--explain`` adds, for every confused segment
with learning off, why the wrong primitive won (:mod:`benchmarks.confusable_explain`).
How labels and cuts are counted: :mod:`benchmarks.metrics`.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from collections import Counter
from dataclasses import dataclass, field

import engine
from benchmarks.confusable_explain import Explanation, explain, print_explanations
from benchmarks.metrics import NEW_LABEL, confusions, score_sequence
from benchmarks.seeds import add_seed_arguments, format_seeds, map_seeds, seeds_of, worst_seed
from fixtures import confusable

#: Target of issue 16: labels confused, in % of labels, pooled over seeds 0-9.
TARGET_CONFUSED_PERCENT = 2.0
ROWS = (("DMP complete (learn off)", False), ("DMP complete (learn on)", True))


@dataclass
class Row:
    """Counts of one row (one seed, or pooled)."""

    condition: str
    learn: bool
    sequences: int = 0
    sequences_correct: int = 0
    cuts: int = 0
    cuts_correct: int = 0
    labels: int = 0
    labels_correct: int = 0
    #: true segments labelled by another library primitive
    confused: int = 0
    #: true segments labelled by a learned primitive
    labelled_new: int = 0
    learned: int = 0
    seconds: float = 0.0
    #: (true, predicted) -> count
    matrix: Counter = field(default_factory=Counter)

    def add(self, other: Row) -> None:
        for name in (
            "sequences",
            "sequences_correct",
            "cuts",
            "cuts_correct",
            "labels",
            "labels_correct",
            "confused",
            "labelled_new",
            "learned",
            "seconds",
        ):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.matrix.update(other.matrix)

    @property
    def confused_percent(self) -> float:
        return 100 * self.confused / max(self.labels, 1)

    def as_json(self) -> dict:
        out = {k: v for k, v in vars(self).items() if k != "matrix"}
        out["confused_percent"] = self.confused_percent
        out["seconds_per_sequence"] = self.seconds / max(self.sequences, 1)
        out["matrix"] = [
            {"true": t, "predicted": p, "count": n} for (t, p), n in sorted(self.matrix.items())
        ]
        return out


@dataclass
class SeedResult:
    seed: int
    rows: list[Row]
    explanations: list[Explanation]


def run_seed(seed: int, args: argparse.Namespace) -> SeedResult:
    """Both rows of one seed, and the explanation of each confusion with learning off."""
    demos, dt = confusable.library_demonstrations(seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    seqs = confusable.sequences(args.sequences, seed)
    rows, explanations = [], []
    for name, learn in ROWS:
        row = Row(name, learn)
        options = engine.SegmentOptions(learn=learn)
        for k, seq in enumerate(seqs):
            t0 = time.perf_counter()
            result = engine.segment(seq.positions, dt, library, options)
            row.seconds += time.perf_counter() - t0
            s = score_sequence(result.segments, seq.boundaries, seq.labels, dt)
            pairs = confusions(result.segments, seq.boundaries, seq.labels)
            row.sequences += 1
            row.sequences_correct += s.sequence_correct
            row.cuts += s.cuts
            row.cuts_correct += s.cuts_correct
            row.labels += s.segments
            row.labels_correct += s.segments_correct
            row.confused += sum(p not in (t, NEW_LABEL) for t, p in pairs)
            row.labelled_new += sum(p == NEW_LABEL for _, p in pairs)
            row.learned += len(result.learned)
            row.matrix.update(pairs)
            if args.explain and not learn:
                explanations += explain(seq, result, library, options, seed=seed, index=k)
        rows.append(row)
    return SeedResult(seed, rows, explanations)


HEAD = (
    f"{'condition':24s} {'sequences':>10s} {'cuts':>9s} {'labels':>9s} {'confused':>14s} "
    f"{'as new':>6s} {'learned':>7s} {'s/seq':>6s}"
)


def _line(r: Row) -> str:
    learned = f"{r.learned:7d}" if r.learn else f"{'':7s}"
    as_new = f"{r.labelled_new:6d}" if r.learn else f"{'':6s}"
    return (
        f"{r.condition:24s} {r.sequences_correct:4d}/{r.sequences:<5d} "
        f"{r.cuts_correct:3d}/{r.cuts:<5d} {r.labels_correct:3d}/{r.labels:<5d} "
        f"{f'{r.confused} ({r.confused_percent:.1f} %)':>14s} {as_new} {learned} "
        f"{r.seconds / max(r.sequences, 1):6.2f}"
    )


def _pairs(r: Row) -> str:
    wrong = sorted(((n, t, p) for (t, p), n in r.matrix.items() if t != p), reverse=True)
    return ", ".join(f"{t} -> {p} {n}" for n, t, p in wrong) or "none"


def print_seed(res: SeedResult) -> None:
    print(f"\nseed {res.seed}")
    print(HEAD)
    for r in res.rows:
        print(_line(r))
        print(f"  {'':22s} wrong: {_pairs(r)}")


def print_matrix(r: Row) -> None:
    """The confusion matrix of ``r``: true shapes down, predicted across."""
    names = list(confusable.SHAPES)
    cols = names + ([NEW_LABEL] if any(p == NEW_LABEL for _, p in r.matrix) else [])
    width = max(len(c) for c in cols) + 1
    print(f"{'true/predicted':14s}" + "".join(f"{c:>{width}s}" for c in cols))
    for t in names:
        print(f"{t:14s}" + "".join(f"{r.matrix.get((t, c), 0):>{width}d}" for c in cols))


def pair_rates(r: Row) -> list[dict]:
    """Per pair and direction: labels of the first shape taken for the second, of all its."""
    out = []
    for a, b in confusable.PAIRS:
        for t, p in ((a, b), (b, a)):
            n = sum(k for (tt, _), k in r.matrix.items() if tt == t)
            out.append({"true": t, "predicted": p, "count": r.matrix.get((t, p), 0), "of": n})
    return out


def print_pairs(r: Row) -> None:
    print(f"\nwithin each pair, {r.condition} (labels of a shape taken for its twin)")
    for d in pair_rates(r):
        pct = 100 * d["count"] / max(d["of"], 1)
        share = f"{d['count']:4d} of {d['of']:<5d} ({pct:.1f} %)"
        print(f"  {d['true']:12s} -> {d['predicted']:12s} {share}")


def pool(results: list[SeedResult]) -> list[tuple[Row, int]]:
    """Each row summed over the seeds, with its worst seed (most labels confused)."""
    out = []
    for i, (name, learn) in enumerate(ROWS):
        total = Row(name, learn)
        by_seed = {res.seed: res.rows[i] for res in results}
        for r in by_seed.values():
            total.add(r)
        worst = worst_seed(by_seed, lambda r: (-r.confused, r.sequences_correct, r.cuts_correct))
        out.append((total, worst))
    return out


def main(argv: list[str] | None = None) -> list[Row]:
    """Run, print and (with ``--json``) write the benchmark; return the pooled rows."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    add_seed_arguments(ap)
    ap.add_argument("--sequences", type=int, default=20)
    ap.add_argument("--json", type=str, default=None)
    ap.add_argument("--explain", action="store_true", help="why each confused label won")
    args = ap.parse_args(argv)
    try:
        seeds = seeds_of(args)
    except ValueError as exc:
        ap.error(str(exc))
    results = []
    for res in map_seeds(functools.partial(run_seed, args=args), seeds, args.jobs):
        results.append(res)
        print_seed(res)
        print_explanations(res.explanations)
    pooled = pool(results)
    print(
        f"\npooled over seeds {format_seeds(seeds)} ({args.sequences} sequences per seed); "
        f"target: at most {TARGET_CONFUSED_PERCENT:g} % of labels confused"
    )
    print(f"{HEAD} {'worst seed':>18s}")
    by_seed = {res.seed: res for res in results}
    for i, (r, worst) in enumerate(pooled):
        print(f"{_line(r)} {f'{worst}: {by_seed[worst].rows[i].confused} confused':>18s}")
    for r, _ in pooled:
        print(f"\nconfusion matrix, {r.condition}")
        print_matrix(r)
        print_pairs(r)
    if args.json:
        report = {
            "seeds": seeds,
            "sequences_per_seed": args.sequences,
            "target_confused_percent": TARGET_CONFUSED_PERCENT,
            "per_seed": [
                {"seed": res.seed, "rows": [r.as_json() for r in res.rows]} for res in results
            ],
            "pooled": [{**r.as_json(), "worst_seed": w, "pairs": pair_rates(r)} for r, w in pooled],
            "explanations": [e.as_json() for res in results for e in res.explanations],
        }
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return [r for r, _ in pooled]


if __name__ == "__main__":
    main()
