"""Reproduce Table 2 of Meier, Theodorou, Schaal (2012) on the 2D drawing task.

Usage::

    python -m benchmarks.table2 [--sequences 20] [--seed 0] [--json PATH]
                                [--variants paper,coarticulated] [--skip-dtw]

For each variant of the test data (``paper``: concatenated and smoothed as in the paper;
``coarticulated``: overlapping, blended segments) it prints the rows DTW (complete
library), DMP complete and DMP incomplete (one primitive of each sequence removed from
the library), each with the greedy and the global search, beside the paper's numbers.
How cuts and labels are counted: :mod:`benchmarks.metrics`.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

import engine
from benchmarks.metrics import score_sequence
from fixtures import drawing
from fixtures.sequences import LabelledSequence, make_sequence

PAPER = {
    ("dtw", "complete"): (10, 80, 82),
    ("dmp", "complete"): (19, 98, 98),
    ("dmp", "incomplete"): (17, 96, 96),
}


@dataclass
class Row:
    condition: str
    variant: str
    search: str
    sequences_correct: int = 0
    sequences: int = 0
    cuts_correct: int = 0
    cuts: int = 0
    segments_correct: int = 0
    segments: int = 0
    seconds: float = 0.0
    samples: int = 0

    def as_json(self) -> dict:
        return {
            "condition": self.condition,
            "variant": self.variant,
            "search": self.search,
            "sequences_correct": self.sequences_correct,
            "sequences": self.sequences,
            "cuts_correct": self.cuts_correct,
            "cuts": self.cuts,
            "segments_correct": self.segments_correct,
            "segments": self.segments,
            "seconds_per_sequence": self.seconds / max(self.sequences, 1),
        }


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
) -> Row:
    for k, seq in enumerate(sequences):
        missing = None
        lib = library
        if incomplete:
            rng = np.random.default_rng([seed, k, 11])
            missing = seq.labels[int(rng.integers(0, len(seq.labels)))]
            lib = [p for p in library if p.name != missing]
        opts = engine.SegmentOptions(method=method, search=search, learn=incomplete, refine=refine)
        t0 = time.perf_counter()
        result = engine.segment(seq.positions, seq.dt, lib, opts)
        row.seconds += time.perf_counter() - t0
        row.samples += seq.positions.shape[0]
        s = score_sequence(result.segments, seq.boundaries, seq.labels, seq.dt, missing=missing)
        row.sequences += 1
        row.sequences_correct += s.sequence_correct
        row.cuts += s.cuts
        row.cuts_correct += s.cuts_correct
        row.segments += s.segments
        row.segments_correct += s.segments_correct
        if verbose and not s.sequence_correct:
            pred = [(x.end, x.primitive_name) for x in result.segments]
            print(
                f"  miss seq {k}: true {list(zip(seq.boundaries[1:], seq.labels, strict=True))} "
                f"missing={missing} pred {pred}"
            )
    return row


def main(argv: list[str] | None = None) -> list[Row]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sequences", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=str, default=None)
    ap.add_argument("--variants", type=str, default="paper,coarticulated")
    ap.add_argument("--searches", type=str, default="greedy,global")
    ap.add_argument("--conditions", type=str, default="dtw,complete,incomplete")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--refine", action="store_true", help="move cuts off the candidate grid")
    args = ap.parse_args(argv)
    demos, dt = drawing.library_demonstrations(args.seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    rows: list[Row] = []
    conditions = args.conditions.split(",")
    print(
        f"{'variant':14s} {'condition':22s} {'search':7s} {'sequences':>10s} {'cuts':>9s} "
        f"{'labels':>9s} {'s/seq':>6s}   paper"
    )
    for variant in args.variants.split(","):
        seqs = build_sequences(args.sequences, args.seed, variant)
        plan = []
        if "dtw" in conditions:
            plan.append(("dtw", "complete", "greedy"))
        for cond in ("complete", "incomplete"):
            if cond in conditions:
                plan += [("dmp", cond, s) for s in args.searches.split(",")]
        for method, cond, search in plan:
            row = Row(f"{method.upper()} {cond}", variant, search)
            run_condition(
                library,
                seqs,
                method=method,
                search=search,
                incomplete=cond == "incomplete",
                seed=args.seed,
                row=row,
                verbose=args.verbose,
                refine=args.refine,
            )
            rows.append(row)
            p = PAPER.get((method, cond))
            paper = f"{p[0]}/20 {p[1]}/100 {p[2]}/100" if p else ""
            print(
                f"{variant:14s} {row.condition:22s} {search:7s} "
                f"{row.sequences_correct:4d}/{row.sequences:<5d} "
                f"{row.cuts_correct:3d}/{row.cuts:<5d} {row.segments_correct:3d}/{row.segments:<5d}"
                f" {row.seconds / row.sequences:6.2f}   {paper}",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.as_json() for r in rows], fh, indent=2)
    return rows


if __name__ == "__main__":
    main()
