"""Which part of the model decides a confusion: the confusable benchmark under changes.

Usage::

    python -m benchmarks.confusable_sweep [--seeds 0-9] [--jobs N] [--sequences 20]
                                          [--experiments default,equal-noise,...]

Each experiment changes one thing while it runs (in the process running it, restored
afterwards): an engine constant patched before the library is trained (the engine's
files are not touched), or the trained library's learned noise replaced. Then the
complete library segments the sequences of :mod:`benchmarks.confusable` (global search,
learning off), and the labels confused are counted per direction of each pair.
Experiments (:data:`EXPERIMENTS`):

``default``
    The engine as it is.
``goal-prior-0.03`` / ``goal-prior-0.3``
    ``engine.matching.scoring.GOAL_PRIOR`` (the prior sd of an unscaled DOF's
    ``g - p0`` around ``delta_g``, relative to the extent; default 0.1).
``start-weight-1`` / ``start-weight-100``
    ``engine.matching.scoring.START_WEIGHT`` (the weight of the prior of ``p0`` around
    the first sample, in observations; default 10).
``degenerate-0.1`` / ``degenerate-0.5``
    ``engine.primitives.dmp.DEGENERATE_RATIO`` (a DOF is unscaled when its ``|delta_g|``
    is below this share of its extent; default 0.2).
``equal-noise``
    Every primitive's learned noise ``R`` replaced by the library's geometric mean per
    DOF: the level term ``-1/2 ln R`` of the score is then the same for all primitives.
``noise-x0.2``
    Every primitive's ``R`` times 0.2 (ratios kept): the misfit weighs 5 times more
    against the level term.
``goal-prior-0.03+equal-noise``
    ``GOAL_PRIOR`` 0.03 and equal noise together.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
from collections import Counter
from collections.abc import Callable, Iterator

import numpy as np

import engine
import engine.matching.scoring
import engine.primitives.dmp
from benchmarks.metrics import confusions, score_sequence
from benchmarks.seeds import add_seed_arguments, format_seeds, map_seeds, seeds_of
from fixtures import confusable

Library = list[engine.Primitive]


def _equal_noise(library: Library) -> Library:
    mean = np.exp(np.mean([np.log(p.noise) for p in library], axis=0))
    return [p.with_(noise=mean.copy()) for p in library]


def _noise_times(factor: float) -> Callable[[Library], Library]:
    return lambda library: [p.with_(noise=p.noise * factor) for p in library]


scoring, dmp = engine.matching.scoring, engine.primitives.dmp
Patch = tuple[object, str, float]
#: name -> (module constant set while it runs, transform of the trained library)
EXPERIMENTS: dict[str, tuple[Patch | None, Callable[[Library], Library] | None]] = {
    "default": (None, None),
    "goal-prior-0.03": ((scoring, "GOAL_PRIOR", 0.03), None),
    "goal-prior-0.3": ((scoring, "GOAL_PRIOR", 0.3), None),
    "start-weight-1": ((scoring, "START_WEIGHT", 1.0), None),
    "start-weight-100": ((scoring, "START_WEIGHT", 100.0), None),
    "degenerate-0.1": ((dmp, "DEGENERATE_RATIO", 0.1), None),
    "degenerate-0.5": ((dmp, "DEGENERATE_RATIO", 0.5), None),
    "equal-noise": (None, _equal_noise),
    "noise-x0.2": (None, _noise_times(0.2)),
    "goal-prior-0.03+equal-noise": ((scoring, "GOAL_PRIOR", 0.03), _equal_noise),
}


@contextlib.contextmanager
def patched(patch: Patch | None) -> Iterator[None]:
    """The module constant of ``patch`` set while the block runs, then restored."""
    if patch is None:
        yield
        return
    module, name, value = patch
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def run(seed: int, experiment: str, sequences: int) -> dict:
    """Counts of one seed under one experiment (in this process; constants restored after)."""
    patch, transform = EXPERIMENTS[experiment]
    with patched(patch):
        return _counts(seed, sequences, transform)


def _counts(seed: int, sequences: int, transform: Callable[[Library], Library] | None) -> dict:
    demos, dt = confusable.library_demonstrations(seed)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    if transform is not None:
        library = transform(library)
    out = {"labels": 0, "cuts": 0, "cuts_correct": 0, "sequences_correct": 0, "wrong": Counter()}
    for seq in confusable.sequences(sequences, seed):
        r = engine.segment(seq.positions, dt, library, engine.SegmentOptions(learn=False))
        s = score_sequence(r.segments, seq.boundaries, seq.labels, dt)
        out["labels"] += s.segments
        out["cuts"] += s.cuts
        out["cuts_correct"] += s.cuts_correct
        out["sequences_correct"] += s.sequence_correct
        out["wrong"].update(
            (t, p) for t, p in confusions(r.segments, seq.boundaries, seq.labels) if t != p
        )
    return out


def _job(task: int, plan: list[tuple[int, str]], sequences: int) -> dict:
    seed, experiment = plan[task]
    return run(seed, experiment, sequences)


def main(argv: list[str] | None = None) -> dict[str, dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    add_seed_arguments(ap)
    ap.add_argument("--sequences", type=int, default=20)
    ap.add_argument("--experiments", type=str, default=",".join(EXPERIMENTS))
    args = ap.parse_args(argv)
    seeds = seeds_of(args)
    names = args.experiments.split(",")
    unknown = sorted(set(names) - set(EXPERIMENTS))
    if unknown:
        ap.error(f"--experiments takes {', '.join(EXPERIMENTS)}; got {', '.join(unknown)}")
    # one task per (seed, experiment), each restoring what it patched
    plan = [(seed, name) for name in names for seed in seeds]
    job = functools.partial(_job, plan=plan, sequences=args.sequences)
    results = list(map_seeds(job, list(range(len(plan))), args.jobs))
    print(f"seeds {format_seeds(seeds)}, {args.sequences} sequences per seed, learning off")
    print(f"{'experiment':28s} {'confused':>14s} {'cuts %':>6s} {'sequences':>10s}  wrong labels")
    summary = {}
    for name in names:
        parts = [res for (seed, n), res in zip(plan, results, strict=True) if n == name]
        wrong: Counter = sum((p["wrong"] for p in parts), Counter())
        labels = sum(p["labels"] for p in parts)
        confused = sum(wrong.values())
        cuts = 100 * sum(p["cuts_correct"] for p in parts) / max(sum(p["cuts"] for p in parts), 1)
        seqs = sum(p["sequences_correct"] for p in parts)
        pairs = ", ".join(f"{t}->{p} {k}" for (t, p), k in wrong.most_common())
        print(
            f"{name:28s} {f'{confused} ({100 * confused / labels:.1f} %)':>14s} {cuts:6.1f} "
            f"{f'{seqs}/{len(parts) * args.sequences}':>10s}  {pairs}"
        )
        summary[name] = {"confused": confused, "labels": labels, "wrong": dict(wrong)}
    return summary


if __name__ == "__main__":
    main()
