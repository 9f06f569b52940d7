"""Speed of the engine against the targets of the "fast engine" issue.

Usage::

    python -m benchmarks.speed [--quick] [--json PATH] [--repeats N] [--sequences N]
                               [--sections throughput,dtw,scaling,memory]

It prints numbers, medians over ``--repeats`` runs, with the target beside each and
whether it is met; it asserts nothing. One process, one core (BLAS threads are set to 1
by :mod:`benchmarks`), kernels compiled first by :func:`engine.warm_up`.

Sections:

``throughput``
    DMP global search (``SegmentOptions(learn=False)``) on the paper-style 2D sequences
    of :mod:`benchmarks.table2` (seed 0, 10 drawing primitives) and on the 3D coffee
    sequences of :mod:`fixtures.kitchen` (60 Hz, 7 primitives): samples per second =
    samples / seconds over all sequences. *Steady* keeps the engine's memos warm (stack
    entries of :func:`engine.matching.entries.cached_entry`, factor tables and stacked
    libraries of :mod:`engine.matching.bank_stack`, the shared transitions and basis
    activations of :mod:`engine.matching.response`), as a service worker with a fixed
    library sees them; *cold* clears all of them before every sequence
    (:func:`clear_engine_memos`), as a fresh worker has none (its compiled kernels are
    loaded by :func:`engine.warm_up` either way).
``dtw``
    On the same 2D sequences and candidate nodes: (a) DMP global search, (b) our DTW
    baseline (``method="dtw"``, compiled double loop), (c) the same sequential DTW
    template matching with ``dtaidistance``'s C ``dtw_ndim.distance_fast``, timed on
    exactly the (start, end, template) pairs the baseline visits (the starts are the
    baseline's cuts; every admissible end and every template from each), including the
    normalisation of each piece, and (d) dtaidistance on every pair the global search
    scores (every node as a start). Printed: the ratio DMP / (c), target at most 1.
``scaling``
    Steady seconds per sequence against the library size (1, 5, 10, 20, 40 primitives:
    beyond the 10 drawing primitives, primitives trained on fresh demonstrations of the
    same shapes, other seeds), the recording length (1, 2, 4, 8 benchmark sequences
    joined end to end) and the window (``max_duration`` 1.5, 3, 6 s), each with its ratio
    to the first row, the slope of ``log t`` against ``log x`` and the largest slope
    between consecutive rows (1 is linear; linear means no step above 1.15).
``memory``
    In a child process, so the peak is its own: segment a 10-minute, 100 Hz, 3-DOF
    recording (kitchen movements chained, :func:`fixtures.sequences.make_sequence`) with
    the kitchen library (:mod:`benchmarks.speed_memory`), learning off and then on (the
    service's default; the recording holds library movements only, so what is learned
    is false novelty); peak resident memory (``VmHWM``), wall time, primitives learned.

``--quick`` runs 2 sequences, 1 repeat and a 1-minute recording for the memory section
(well under a minute in all).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

import engine
import engine.matching.bank_stack
import engine.matching.entries
import engine.matching.response
from benchmarks.speed_dtw import dtaidistance_backend, dtw_pairs, nodes_of, sequential_match
from benchmarks.speed_memory import MEMORY_DT, kitchen_library
from benchmarks.table2 import build_sequences
from engine.segmentation.dtw import normalise
from fixtures import drawing, kitchen

TARGETS = {
    "samples_per_second_2d": 20_000.0,
    "samples_per_second_3d": 5_000.0,
    "dmp_over_dtaidistance": 1.0,
    "growth_exponent": 1.15,
    "peak_rss_mb": 500.0,
}
LIBRARY_SIZES = (1, 5, 10, 20, 40)
LENGTH_FACTORS = (1, 2, 4, 8)
WINDOWS = (1.5, 3.0, 6.0)
MEMORY_SECONDS = 600.0


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _time(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _segment(y: np.ndarray, dt: float, library: Sequence[engine.Primitive], **options) -> object:
    return engine.segment(y, dt, list(library), engine.SegmentOptions(learn=False, **options))


def engine_memos() -> list:
    """The engine's memos that outlive a segmentation: what a fresh worker has not built.

    The stack entries of the matcher, the factor tables and stacked libraries of the
    bank stacks (:class:`engine.matching.memo.Memo`), the match priors of the
    primitives and the libraries kept by the matcher, and the ``lru_cache`` of the
    shared transitions and basis activations and of the velocity filters' coefficients.
    """
    return [
        engine.matching.entries._entries,
        engine.matching.prior_memo._memo,
        engine.matching.library_memo._records,
        engine.kinematics._coefficients,
        engine.kinematics._edge_design,
        engine.matching.bank_stack._factors,
        engine.matching.bank_stack._stacks,
        engine.matching.response._transitions,
        engine.matching.response._activations,
    ]


def clear_engine_memos() -> None:
    """Empty every memo of :func:`engine_memos` (``clear`` or ``cache_clear``)."""
    for memo in engine_memos():
        if hasattr(memo, "cache_clear"):
            memo.cache_clear()
        else:
            memo.clear()


def time_sequences(
    library: Sequence[engine.Primitive],
    recordings: Sequence[np.ndarray],
    dt: float,
    *,
    repeats: int,
    cold: bool,
    **options,
) -> dict:
    """Median total seconds over ``repeats`` passes over ``recordings`` (one warm-up pass first).

    ``cold`` clears every engine memo before every recording (:func:`clear_engine_memos`).
    """
    if not cold:
        for y in recordings:
            _segment(y, dt, library, **options)
    totals = []
    for _ in range(repeats):
        total = 0.0
        for y in recordings:
            if cold:
                clear_engine_memos()
            total += _time(lambda y=y: _segment(y, dt, library, **options))
        totals.append(total)
    samples = int(sum(y.shape[0] for y in recordings))
    seconds = float(np.median(totals))
    return {
        "samples": samples,
        "recordings": len(recordings),
        "seconds": seconds,
        "seconds_per_recording": seconds / len(recordings),
        "samples_per_second": samples / seconds,
        "runs": totals,
    }


def drawing_library(size: int = 10) -> list[engine.Primitive]:
    """``size`` distinct 2-DOF primitives: the 10 of Table 2, then retrained copies.

    The first 10 are trained as :mod:`benchmarks.table2` trains them (demonstrations of
    seed 0); each further ten on fresh demonstrations of the drawing shapes (seeds 101,
    102, ...): distinct parameters, the same kind of movement.
    """
    out: list[engine.Primitive] = []
    for seed in (0, *range(101, 101 + size // 10)):
        for name, demo in drawing.instances(seed, 10).items():
            if len(out) == size:
                return out
            label = name if seed == 0 else f"{name}#{seed}"
            out.append(engine.train_primitive(demo, drawing.DT, name=label))
    return out


def join(recordings: Sequence[np.ndarray]) -> np.ndarray:
    """Recordings end to end, each translated to start where the previous one ended."""
    parts = [recordings[0]]
    for y in recordings[1:]:
        parts.append(y[1:] - y[0] + parts[-1][-1])
    return np.vstack(parts)


def run_throughput(args, lib2d, seqs, lib3d, coffee, report) -> None:
    print("\n== Throughput: DMP global search, learning off, one core ==")
    rec2d = [s.positions for s in seqs]
    rec3d = [s.positions for s in coffee]
    rows = []
    for key, lib, recs, dt, target in (
        ("2d", lib2d, rec2d, drawing.DT, TARGETS["samples_per_second_2d"]),
        ("3d", lib3d, rec3d, kitchen.DT, TARGETS["samples_per_second_3d"]),
    ):
        steady = time_sequences(lib, recs, dt, repeats=args.repeats, cold=False)
        cold = time_sequences(lib, recs, dt, repeats=args.repeats, cold=True)
        report[f"throughput_{key}"] = {"steady": steady, "cold": cold, "target": target}
        rows.append((key, len(lib), steady, cold, target))
    print(
        f"{'task':4s} {'lib':>3s} {'recs':>4s} {'samples':>7s} {'steady s/rec':>12s} "
        f"{'steady samples/s':>16s} {'cold s/rec':>10s} {'cold samples/s':>14s} "
        f"{'target':>8s}  steady"
    )
    for key, n_lib, st, co, target in rows:
        print(
            f"{key:4s} {n_lib:3d} {st['recordings']:4d} {st['samples']:7d} "
            f"{st['seconds_per_recording']:12.3f} {st['samples_per_second']:16.0f} "
            f"{co['seconds_per_recording']:10.3f} {co['samples_per_second']:14.0f} "
            f"{target:8.0f}  {_met(st['samples_per_second'] >= target)}"
        )


def run_dtw(args, lib2d, seqs, report) -> None:
    print("\n== DMP against DTW template matching, same sequences and candidate nodes ==")

    dt = drawing.DT
    templates = [np.ascontiguousarray(normalise(p.template)) for p in lib2d]
    dtai, dtai_name = dtaidistance_backend()
    recs = [s.positions for s in seqs]
    seq_pairs, all_pairs = [], []
    for y in recs:
        result = _segment(y, dt, lib2d, method="dtw", search="greedy")
        window = result.info["window"]
        seq_pairs.append(dtw_pairs(y, dt, [s.start for s in result.segments], window))
        all_pairs.append(dtw_pairs(y, dt, nodes_of(y, dt)[:-1].tolist(), window))

    def timed(fn) -> tuple[float, list[float]]:
        runs = [_time(fn) for _ in range(args.repeats)]
        return float(np.median(runs)), runs

    def match_all(pairs, distance) -> None:
        for y, p in zip(recs, pairs, strict=True):
            sequential_match(y, p, templates, distance)

    n_seq = len(templates) * sum(len(e) for p in seq_pairs for _, e in p)
    n_all = len(templates) * sum(len(e) for p in all_pairs for _, e in p)
    dmp, dmp_runs = timed(lambda: [_segment(y, dt, lib2d) for y in recs])
    base, base_runs = timed(
        lambda: [_segment(y, dt, lib2d, method="dtw", search="greedy") for y in recs]
    )
    ours_pairs, _ = timed(lambda: match_all(seq_pairs, engine.dtw_distance))
    out = {
        "sequences": len(recs),
        "pairs_sequential": n_seq,
        "pairs_global": n_all,
        "dmp_seconds": dmp,
        "dmp_runs": dmp_runs,
        "baseline_seconds": base,
        "baseline_runs": base_runs,
        "baseline_kernel_on_pairs_seconds": ours_pairs,
        "dtaidistance": dtai_name,
    }
    rows = [
        ("DMP global search (engine.segment)", dmp, None),
        ("DTW baseline, method='dtw' (engine.segment)", base, n_seq),
        ("  engine.dtw_distance alone, the baseline's pairs", ours_pairs, n_seq),
    ]
    if dtai is not None:
        dtai_seq, dtai_seq_runs = timed(lambda: match_all(seq_pairs, dtai))
        dtai_all, _ = timed(lambda: match_all(all_pairs, dtai))
        out.update(
            dtaidistance_sequential_seconds=dtai_seq,
            dtaidistance_sequential_runs=dtai_seq_runs,
            dtaidistance_global_pairs_seconds=dtai_all,
            ratio_dmp_over_dtaidistance=dmp / dtai_seq,
            ratio_dmp_over_dtaidistance_global_pairs=dmp / dtai_all,
            ratio_baseline_over_dtaidistance=ours_pairs / dtai_seq,
        )
        rows += [
            ("dtaidistance, the baseline's pairs (sequential)", dtai_seq, n_seq),
            ("dtaidistance, every pair of the global search", dtai_all, n_all),
        ]
    report["dtw"] = out
    print(f"{len(recs)} sequences, {len(lib2d)} templates; {dtai_name}")
    print(f"{'what':50s} {'seconds':>8s} {'s/seq':>7s} {'pairs':>7s} {'us/pair':>8s}")
    for name, sec, n in rows:
        per_pair = f"{1e6 * sec / n:8.1f}" if n else f"{'':8s}"
        print(f"{name:50s} {sec:8.3f} {sec / len(recs):7.3f} {n or '':>7} {per_pair}")
    if dtai is None:
        print("ratio DMP / dtaidistance: not measured")
        return
    r = out["ratio_dmp_over_dtaidistance"]
    print(
        f"ratio DMP / dtaidistance (sequential): {r:.2f}  target <= "
        f"{TARGETS['dmp_over_dtaidistance']:.0f}: {_met(r <= TARGETS['dmp_over_dtaidistance'])}"
    )
    print(
        f"ratio DMP / dtaidistance (global pairs): "
        f"{out['ratio_dmp_over_dtaidistance_global_pairs']:.2f}; our DTW kernel / dtaidistance "
        f"on the same pairs: {out['ratio_baseline_over_dtaidistance']:.2f}"
    )


def growth_exponents(xs: Sequence[float], seconds: Sequence[float]) -> tuple[float, float]:
    """Slope of ``log t`` against ``log x`` (least squares) and the largest step's slope.

    1 is linear growth; a fixed overhead makes both smaller.
    """
    lx, lt = np.log(np.asarray(xs, float)), np.log(np.asarray(seconds, float))
    slope = float(np.polyfit(lx, lt, 1)[0])
    return slope, float(np.max(np.diff(lt) / np.diff(lx)))


def _scaling_table(title: str, unit: str, xs: Sequence[float], columns: dict) -> dict:
    """Print seconds and ratios to the first row for each column; the growth exponents.

    Linear means no step between consecutive rows grows faster than
    ``x ** TARGETS["growth_exponent"]``.
    """
    print(f"\n{title}")
    head = f"{unit:>12s} {'size ratio':>10s}"
    for name in columns:
        head += f" {name + ' s/rec':>14s} {'ratio':>6s}"
    print(head)
    for i, x in enumerate(xs):
        line = f"{x:12g} {x / xs[0]:10.2f}"
        for sec in columns.values():
            line += f" {sec[i]:14.3f} {sec[i] / sec[0]:6.2f}"
        print(line)
    out: dict = {unit: list(xs)}
    target = TARGETS["growth_exponent"]
    for name, sec in columns.items():
        slope, step = growth_exponents(xs, sec)
        print(
            f"{name}: log-log slope {slope:.2f}, largest step {step:.2f} (1 = linear; "
            f"linear if no step > {target}): {_met(step <= target)}"
        )
        out[name] = {
            "seconds_per_recording": list(sec),
            "time_ratio": [t / sec[0] for t in sec],
            "loglog_slope": slope,
            "largest_step_exponent": step,
        }
    return out


def _per_recording(library, recs, dt, args, *, cold: bool = False, **options) -> float:
    timing = time_sequences(library, recs, dt, repeats=args.repeats, cold=cold, **options)
    return timing["seconds_per_recording"]


def run_scaling(args, seqs, report) -> None:
    print("\n== Scaling: seconds per recording, DMP global search ==")
    dt = drawing.DT
    recs = [s.positions for s in seqs[: args.scaling_sequences]]
    full = drawing_library(max(LIBRARY_SIZES))
    out = {}
    steady = [_per_recording(full[:k], recs, dt, args) for k in LIBRARY_SIZES]
    cold = [_per_recording(full[:k], recs, dt, args, cold=True) for k in LIBRARY_SIZES]
    out["library"] = _scaling_table(
        f"library size ({len(recs)} recordings; the stack-entry memo holds "
        f"{engine.matching.entries.ENTRY_CACHE_SIZE} primitives, so larger libraries run cold)",
        "primitives",
        LIBRARY_SIZES,
        {"steady": steady, "cold": cold},
    )
    lib10 = full[:10]
    base = [s.positions for s in seqs[: args.length_sequences]]
    length = []
    for k in LENGTH_FACTORS:
        groups = max(1, len(base) // k)
        joined = [join([base[(g * k + i) % len(base)] for i in range(k)]) for g in range(groups)]
        length.append(_per_recording(lib10, joined, dt, args))
    out["length"] = _scaling_table(
        f"recording length (multiples of ~{np.mean([b.shape[0] for b in base]):.0f} samples: "
        "benchmark sequences joined end to end)",
        "times",
        LENGTH_FACTORS,
        {"steady": length},
    )
    window = [_per_recording(lib10, recs, dt, args, max_duration=w) for w in WINDOWS]
    out["window"] = _scaling_table(
        f"window (SegmentOptions.max_duration; {len(recs)} recordings)",
        "seconds",
        WINDOWS,
        {"steady": window},
    )
    report["scaling"] = out


def _memory_child(seconds: float, learn: bool) -> dict:
    root = Path(__file__).resolve().parent.parent
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")])),
    )
    argv = [sys.executable, "-m", "benchmarks.speed_memory", str(seconds)]
    proc = subprocess.run(
        argv + (["--learn"] if learn else []),
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        print(f"child failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
        return {"error": proc.stderr.strip()[-2000:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_memory(args, report) -> None:
    seconds = args.memory_seconds
    print(
        f"\n== Memory: {seconds / 60:g}-minute, {1 / MEMORY_DT:.0f} Hz, 3-DOF recording, "
        "kitchen library, in a child process =="
    )
    full = seconds >= MEMORY_SECONDS
    for learn, key in ((False, "memory"), (True, "memory_learning")):
        out = _memory_child(seconds, learn)
        report[key] = out
        if "error" in out:
            continue
        verdict = _met(out["peak_rss_mb"] < TARGETS["peak_rss_mb"])
        if not full:
            verdict += f" at {seconds:g} s (the target is for {MEMORY_SECONDS:g} s)"
        print(
            f"learning {'on ' if learn else 'off'}: {out['samples']} samples, "
            f"peak RSS {out['peak_rss_mb']:.0f} MB "
            f"({out['peak_rss_mb_before_segment']:.0f} MB before segmenting), "
            f"{out['wall_seconds']:.1f} s wall ({out['samples_per_second']:.0f} samples/s), "
            f"{out['primitives_learned']} primitives learned; "
            f"target < {TARGETS['peak_rss_mb']:.0f} MB: {verdict}"
        )


SECTIONS = ("throughput", "dtw", "scaling", "memory")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="reduced run, well under a minute")
    ap.add_argument("--json", type=str, default=None, help="write the numbers here")
    ap.add_argument("--repeats", type=int, default=None, help="runs per median (3; quick 1)")
    ap.add_argument("--sequences", type=int, default=None, help="2D sequences (20; quick 2)")
    ap.add_argument("--sections", type=str, default=",".join(SECTIONS))
    ap.add_argument("--memory-seconds", type=float, default=None, help="(600; quick 60)")
    args = ap.parse_args(argv)
    sections = args.sections.split(",")
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        ap.error(f"--sections takes {', '.join(SECTIONS)}; got {', '.join(unknown)}")
    args.repeats = args.repeats or (1 if args.quick else 3)
    args.sequences = args.sequences or (2 if args.quick else 20)
    args.memory_seconds = args.memory_seconds or (60.0 if args.quick else MEMORY_SECONDS)
    args.scaling_sequences = min(args.sequences, 2 if args.quick else 10)
    args.length_sequences = min(args.sequences, 2 if args.quick else 8)

    report: dict = {
        "quick": args.quick,
        "repeats": args.repeats,
        "targets": TARGETS,
        "python": sys.version.split()[0],
        "cpu_count": os.cpu_count(),
    }
    t0 = time.perf_counter()
    report["warm_up_seconds"] = engine.warm_up()
    print(
        f"benchmarks.speed: {'quick, ' if args.quick else ''}medians of {args.repeats} run(s); "
        f"kernels warmed up in {report['warm_up_seconds']:.1f} s"
    )
    if args.quick:
        print("quick: too few runs and recordings for the verdicts to be more than a hint")
    lib2d = drawing_library(10)
    seqs = build_sequences(args.sequences, 0, "paper")
    if "throughput" in sections:
        coffee = [
            kitchen.coffee_sequence(0, v)
            for v in ("paper", "coarticulated")[: 1 if args.quick else 2]
        ]
        run_throughput(args, lib2d, seqs, kitchen_library(), coffee, report)
    if "dtw" in sections:
        run_dtw(args, lib2d, seqs, report)
    if "scaling" in sections:
        run_scaling(args, seqs, report)
    if "memory" in sections:
        run_memory(args, report)
    report["total_seconds"] = time.perf_counter() - t0
    print(f"\ntotal {report['total_seconds']:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return report


if __name__ == "__main__":
    main()
