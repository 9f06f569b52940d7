"""Reproduce Table 2 of Meier, Theodorou, Schaal (2012) on the 2D drawing task, over seeds.

Usage::

    python -m benchmarks.table2 [--seeds 0-9 | --seed S] [--jobs N] [--sequences 20]
                                [--json PATH] [--variants paper,coarticulated]
                                [--searches greedy,global]
                                [--conditions dtw,complete,complete-learn,incomplete]
                                [--skip-dtw] [--verbose] [--refine]

For each seed (training demonstrations, held-out instances and sequences all drawn from
it) and each variant of the test data (``paper``: concatenated and smoothed as in the
paper; ``coarticulated``: overlapping, blended segments) it runs the rows

* ``DTW complete``: the DTW baseline, complete library (greedy);
* ``DMP complete (learn off)``: the complete library, learning off (the paper's row:
  "for segmentation with a complete library, the update step is not needed");
* ``DMP complete (learn on)``: the complete library with learning on, the service's
  default; every primitive it learns is false novelty;
* ``DMP incomplete``: one primitive of each sequence removed from the library, learning
  on;

each with the greedy and the global search. It prints every seed's rows, then the rows
pooled over the seeds (sequences k/N, cuts and labels in %) with the worst seed of each
row, and the paper's numbers beside the paper-style rows only. Rows that learn also show
the primitives learned, the false novelty per 100 sequences (learned primitives that
label no occurrence of the missing primitive) and the missed novelty (occurrences of the
missing primitive not labelled by a learned primitive). Seeds run in a process pool
(:mod:`benchmarks.seeds`); ``--json`` writes every seed's rows and the pooled ones.
How cuts, labels and novelty are counted: :mod:`benchmarks.metrics`.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from dataclasses import dataclass, field, fields

import numpy as np

import engine
from benchmarks.metrics import novelty_counts, score_sequence
from benchmarks.seeds import add_seed_arguments, format_seeds, map_seeds, seeds_of, worst_seed
from fixtures import drawing
from fixtures.sequences import LabelledSequence, make_sequence

#: The paper's Table 2 (sequences of 20, cuts of 100, labels of 100), paper-style data.
PAPER = {
    "DTW complete": (10, 80, 82),
    "DMP complete (learn off)": (19, 98, 98),
    "DMP incomplete": (17, 96, 96),
}
#: ``--conditions`` value -> (method, row name, learning on, one primitive removed).
CONDITIONS: dict[str, tuple[str, str, bool, bool]] = {
    "dtw": ("dtw", "DTW complete", False, False),
    "complete": ("dmp", "DMP complete (learn off)", False, False),
    "complete-learn": ("dmp", "DMP complete (learn on)", True, False),
    "incomplete": ("dmp", "DMP incomplete", True, True),
}
COUNTS = (
    "sequences_correct",
    "sequences",
    "cuts_correct",
    "cuts",
    "segments_correct",
    "segments",
    "learned",
    "false_novelty",
    "missing_occurrences",
    "missed_novelty",
)


@dataclass
class Row:
    """Counts of one benchmark row (one seed, or pooled over seeds)."""

    condition: str
    variant: str
    search: str
    sequences_correct: int = 0
    sequences: int = 0
    cuts_correct: int = 0
    cuts: int = 0
    segments_correct: int = 0
    segments: int = 0
    #: primitives learned, and of them those labelling no occurrence of the missing one
    learned: int = 0
    false_novelty: int = 0
    #: occurrences of the missing primitive, and of them those not labelled by a learned one
    missing_occurrences: int = 0
    missed_novelty: int = 0
    learns: bool = False
    seconds: float = 0.0
    samples: int = 0
    misses: list[str] = field(default_factory=list)

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.variant, self.condition, self.search)

    def add(self, other: Row) -> None:
        """Add the counts and time of ``other`` (the same row on another seed)."""
        for name in (*COUNTS, "seconds", "samples"):
            setattr(self, name, getattr(self, name) + getattr(other, name))

    def as_json(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "misses"}
        out["seconds_per_sequence"] = self.seconds / max(self.sequences, 1)
        out["false_novelty_per_100_sequences"] = 100 * self.false_novelty / max(self.sequences, 1)
        out["missed_novelty_rate"] = (
            self.missed_novelty / self.missing_occurrences if self.missing_occurrences else None
        )
        return out


def build_sequences(n: int, seed: int, variant: str) -> list[LabelledSequence]:
    tests = drawing.test_instances(seed + 1)
    return [
        make_sequence(tests, drawing.DT, np.random.default_rng([seed, k, 7]), variant=variant)
        for k in range(n)
    ]


def run_condition(
    library: list[engine.Primitive],
    sequences: list[LabelledSequence],
    *,
    method: str,
    search: str,
    incomplete: bool,
    seed: int,
    row: Row,
    verbose: bool = False,
    refine: bool = False,
    learn: bool | None = None,
) -> Row:
    """Segment ``sequences`` and add their counts to ``row``.

    With ``incomplete`` one primitive of each sequence, drawn from ``(seed, k, 11)``, is
    removed from the library. ``learn`` defaults to ``incomplete``.
    """
    learn = incomplete if learn is None else learn
    row.learns = row.learns or learn
    for k, seq in enumerate(sequences):
        missing = None
        lib = library
        if incomplete:
            rng = np.random.default_rng([seed, k, 11])
            missing = seq.labels[int(rng.integers(0, len(seq.labels)))]
            lib = [p for p in library if p.name != missing]
        opts = engine.SegmentOptions(method=method, search=search, learn=learn, refine=refine)
        t0 = time.perf_counter()
        result = engine.segment(seq.positions, seq.dt, lib, opts)
        row.seconds += time.perf_counter() - t0
        row.samples += seq.positions.shape[0]
        s = score_sequence(result.segments, seq.boundaries, seq.labels, seq.dt, missing=missing)
        nov = novelty_counts(
            result.segments,
            [p.key for p in result.learned],
            seq.boundaries,
            seq.labels,
            missing=missing,
        )
        row.sequences += 1
        row.sequences_correct += s.sequence_correct
        row.cuts += s.cuts
        row.cuts_correct += s.cuts_correct
        row.segments += s.segments
        row.segments_correct += s.segments_correct
        row.learned += nov.learned
        row.false_novelty += nov.false
        row.missing_occurrences += nov.occurrences
        row.missed_novelty += nov.missed
        if verbose and not s.sequence_correct:
            pred = [(x.end, x.primitive_name) for x in result.segments]
            row.misses.append(
                f"  miss seq {k}: true {list(zip(seq.boundaries[1:], seq.labels, strict=True))} "
                f"missing={missing} pred {pred}"
            )
    return row


def run_seed(seed: int, args: argparse.Namespace) -> list[Row]:
    """Every row of one seed: the library trained on its demonstrations, its sequences."""
    demos, dt = drawing.library_demonstrations(seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    rows: list[Row] = []
    for variant in args.variants:
        seqs = build_sequences(args.sequences, seed, variant)
        for cond in args.conditions:
            method, name, learn, incomplete = CONDITIONS[cond]
            for search in ("greedy",) if method == "dtw" else args.searches:
                row = Row(name, variant, search)
                run_condition(
                    library,
                    seqs,
                    method=method,
                    search=search,
                    incomplete=incomplete,
                    seed=seed,
                    row=row,
                    verbose=args.verbose,
                    refine=args.refine,
                    learn=learn,
                )
                rows.append(row)
    return rows


def pool_rows(per_seed: dict[int, list[Row]]) -> list[tuple[Row, int]]:
    """Each row summed over the seeds, with its worst seed (fewest sequences, labels, cuts)."""
    pooled: dict[tuple[str, str, str], Row] = {}
    by_seed: dict[tuple[str, str, str], dict[int, Row]] = {}
    for seed, rows in per_seed.items():
        for r in rows:
            if r.key not in pooled:
                pooled[r.key] = Row(r.condition, r.variant, r.search, learns=r.learns)
            pooled[r.key].add(r)
            by_seed.setdefault(r.key, {})[seed] = r
    return [
        (
            row,
            worst_seed(
                by_seed[key], lambda r: (r.sequences_correct, r.segments_correct, r.cuts_correct)
            ),
        )
        for key, row in pooled.items()
    ]


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:5.1f}" if n else f"{'-':>5s}"


def _fraction(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.0f} %)" if n else "-"


def _novelty(row: Row) -> str:
    """Learned, false novelty per 100 sequences, missed occurrences (rows that learn)."""
    if not row.learns:
        return f"{'':7s} {'':9s} {'':9s}"
    missed = f"{row.missed_novelty}/{row.missing_occurrences}" if row.missing_occurrences else "-"
    return f"{row.learned:7d} {100 * row.false_novelty / max(row.sequences, 1):9.1f} {missed:>9s}"


def _paper(row: Row) -> str:
    p = PAPER.get(row.condition) if row.variant == "paper" else None
    return f"{p[0]}/20 {p[1]}/100 {p[2]}/100" if p else ""


HEAD = (
    f"{'variant':14s} {'condition':24s} {'search':7s} {'sequences':>10s} {'cuts':>9s} "
    f"{'labels':>9s} {'learned':>7s} {'false/100':>9s} {'missed':>9s} {'s/seq':>6s}"
)


def print_seed(seed: int, rows: list[Row]) -> None:
    print(f"\nseed {seed}")
    print(f"{HEAD}   paper")
    for r in rows:
        print(
            f"{r.variant:14s} {r.condition:24s} {r.search:7s} "
            f"{r.sequences_correct:4d}/{r.sequences:<5d} "
            f"{r.cuts_correct:3d}/{r.cuts:<5d} {r.segments_correct:3d}/{r.segments:<5d} "
            f"{_novelty(r)} {r.seconds / max(r.sequences, 1):6.2f}   {_paper(r)}"
        )
        for line in r.misses:
            print(line)


def print_pooled(seeds: list[int], pooled: list[tuple[Row, int]], per_seed) -> None:
    n = pooled[0][0].sequences // len(seeds) if pooled else 0
    print(f"\npooled over seeds {format_seeds(seeds)} ({n} sequences per seed and row)")
    print(
        f"{'variant':14s} {'condition':24s} {'search':7s} {'sequences':>16s} {'cuts %':>6s} "
        f"{'labels %':>8s} {'learned':>7s} {'false/100':>9s} {'missed':>9s} {'s/seq':>6s} "
        f"{'worst seed':>14s}   paper"
    )
    for r, worst in pooled:
        w = next(x for x in per_seed[worst] if x.key == r.key)
        print(
            f"{r.variant:14s} {r.condition:24s} {r.search:7s} "
            f"{_fraction(r.sequences_correct, r.sequences):>16s}"
            f" {_pct(r.cuts_correct, r.cuts):>6s} {_pct(r.segments_correct, r.segments):>8s} "
            f"{_novelty(r)} {r.seconds / max(r.sequences, 1):6.2f} "
            f"{f'{worst}: {w.sequences_correct}/{w.sequences}':>14s}   {_paper(r)}"
        )


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    add_seed_arguments(ap)
    ap.add_argument("--sequences", type=int, default=20)
    ap.add_argument("--json", type=str, default=None)
    ap.add_argument("--variants", type=str, default="paper,coarticulated")
    ap.add_argument("--searches", type=str, default="greedy,global")
    ap.add_argument("--conditions", type=str, default=",".join(CONDITIONS))
    ap.add_argument("--skip-dtw", action="store_true", help="leave out the DTW rows")
    ap.add_argument("--verbose", action="store_true", help="print each wrong sequence")
    ap.add_argument("--refine", action="store_true", help="move cuts off the candidate grid")
    args = ap.parse_args(argv)
    try:
        args.seed_list = seeds_of(args)
    except ValueError as exc:
        ap.error(str(exc))
    args.variants = args.variants.split(",")
    args.searches = args.searches.split(",")
    args.conditions = [c for c in args.conditions.split(",") if not (args.skip_dtw and c == "dtw")]
    unknown = sorted(set(args.conditions) - set(CONDITIONS))
    if unknown:
        ap.error(f"--conditions takes {', '.join(CONDITIONS)}; got {', '.join(unknown)}")
    return args


def main(argv: list[str] | None = None) -> list[Row]:
    """Run, print and (with ``--json``) write the benchmark; return the pooled rows."""
    args = parse_args(argv)
    seeds = args.seed_list
    per_seed: dict[int, list[Row]] = {}
    for seed, rows in zip(
        seeds, map_seeds(functools.partial(run_seed, args=args), seeds, args.jobs), strict=True
    ):
        per_seed[seed] = rows
        print_seed(seed, rows)
    pooled = pool_rows(per_seed)
    if len(seeds) > 1:
        print_pooled(seeds, pooled, per_seed)
    if args.json:
        report = {
            "seeds": seeds,
            "sequences_per_seed": args.sequences,
            "per_seed": [{"seed": s, "rows": [r.as_json() for r in per_seed[s]]} for s in seeds],
            "pooled": [
                {
                    **r.as_json(),
                    "worst_seed": worst,
                    "worst_seed_row": next(x.as_json() for x in per_seed[worst] if x.key == r.key),
                    "paper": _paper(r) or None,
                }
                for r, worst in pooled
            ],
        }
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return [r for r, _ in pooled]


if __name__ == "__main__":
    main()
