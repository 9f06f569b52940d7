"""Segmentation of real robot demonstrations, the way a lab would use the service (issue 15).

Usage::

    python -m benchmarks.real [--json PATH] [--service] [--tasks carrot,wiping]
                              [--rows complete,learn-off,removed,dtw] [--folds 0,1]
                              [--data DIR]

Reads the kinesthetic demonstrations in ``../shared/data/kinesthetic`` (see
:mod:`benchmarks.real_data`; copyleft, never copied into the repository) and exits 0 with
the reason when they are absent. Only the end-effector position (x, y, z) is used.

Protocol. Carrot grating holds out one session (4 near-copies) and trains on the other 8
demonstrations; wiping leaves one demonstration out. The library has one primitive per
phase label, trained from that phase's pieces in the training demonstrations
(:func:`train_library`); each held-out demonstration is segmented whole with the
service's defaults (:class:`engine.SegmentOptions`), nothing tuned per demonstration:

* ``complete``: the whole library, learning on (as the service runs it);
* ``learn-off``: the whole library, learning off;
* ``removed``: for each phase label in turn, that label's primitive removed, learning
  on; the removed phase must come back as one learned primitive (pooled over labels);
* ``dtw``: the DTW baseline on the whole library.

In process every recording is resampled to 100 Hz first (linear interpolation on its own
time axis) so that one ``dt`` serves training and segmentation. With ``--service`` the
same protocol also runs once through the HTTP API of a ``dmpseg serve`` started on a
free loopback port (:mod:`benchmarks.real_service`): CSV files at the recordings' own
timestamps, training by upload, ``POST /segmentations`` with the defaults.

Scoring (:mod:`benchmarks.real_metrics`): adjacent segments of one primitive merged,
each true phase labelled by the merged span overlapping it most, a true inner cut right
when a merged boundary lies within 0.2 s. It prints one table per task with issue 15's
targets beside, and ``--json`` writes every outcome (spans, truth, per-cut errors).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import engine
from benchmarks.real_data import (
    ENGINE_DT_S,
    ROWS,
    TASK_NAMES,
    Recording,
    Row,
    Task,
    data_dir,
    load_task,
    missing_reason,
    resample,
)
from benchmarks.real_metrics import Outcome, Span, Summary, check_targets, scored, summarise

FloatArray = NDArray[np.float64]
#: Errors a segmentation of one recording may raise; the outcome records them.
SEGMENT_ERRORS = (engine.EngineError, ArithmeticError, ValueError)


def train_library(pieces: Mapping[str, Sequence[FloatArray]], dt: float) -> list[engine.Primitive]:
    """One primitive per phase label, trained from that label's pieces.

    Parameters
    ----------
    pieces : mapping of str to sequence of ndarray, each shape (n_i, n_dof)
        Per label, the positions of its phases in the training demonstrations (metres),
        sampled every ``dt`` seconds.
    dt : float
        Sample period in seconds.

    Returns
    -------
    list of Primitive
        Named after their labels, in the mapping's order.
    """
    return [engine.train_primitive(list(p), dt, name=label) for label, p in pieces.items()]


def training_pieces(task: Task, recordings: Sequence[Recording], fold: int) -> dict[str, list]:
    """Per phase label, its pieces in the recordings that train ``fold``."""
    train = [recordings[i] for i in task.training(fold)]
    return {label: [p for r in train for p in r.pieces(label)] for label in task.phase_names}


def spans_of(segments: Sequence[engine.Segment], dt: float) -> list[Span]:
    """Engine segments as spans in seconds; learned primitives labelled by their key."""
    return [
        Span(
            s.start * dt,
            s.end * dt,
            s.primitive_key if s.learned else s.primitive_name,
            s.learned,
        )
        for s in segments
    ]


def variants(row: Row, library: Sequence[engine.Primitive]) -> list[tuple[str | None, list]]:
    """``(removed label, library)`` pairs the row segments with."""
    if not row.remove:
        return [(None, list(library))]
    return [(p.name, [q for q in library if q is not p]) for p in library]


def run_engine(task: Task, rows: Sequence[Row], folds: Sequence[int]) -> list[Outcome]:
    """The protocol in process at 100 Hz; one outcome per row, fold, variant, recording."""
    recordings = [resample(r, ENGINE_DT_S) for r in task.recordings]
    outcomes = []
    for fold in folds:
        library = train_library(training_pieces(task, recordings, fold), ENGINE_DT_S)
        for row in rows:
            for removed, lib in variants(row, library):
                for i in task.folds[fold]:
                    rec = recordings[i]
                    t0 = time.perf_counter()
                    try:
                        result = engine.segment(rec.positions, rec.dt, lib, row.options)
                        predicted, error = spans_of(result.segments, rec.dt), None
                    except SEGMENT_ERRORS as exc:
                        predicted, error = [], f"{type(exc).__name__}: {exc}"
                    seconds = time.perf_counter() - t0
                    outcomes.append(
                        scored(
                            rec.phases(),
                            predicted,
                            removed=removed,
                            task=task.name,
                            path="engine",
                            row=row.key,
                            fold=fold,
                            recording=rec.name,
                            seconds=seconds,
                            wall_seconds=None,
                            sample_rate=1.0 / rec.dt,
                            error=error,
                        )
                    )
    return outcomes


def summaries(outcomes: Sequence[Outcome]) -> dict[tuple[str, str], Summary]:
    """Per (path, row), the pooled summary, in the order the outcomes came."""
    keys = list(dict.fromkeys((o.path, o.row) for o in outcomes))
    return {k: summarise([o for o in outcomes if (o.path, o.row) == k]) for k in keys}


def _kn(k: int, n: int) -> str:
    return f"{k}/{n} {100 * k / n:3.0f} %" if n else f"{k}/{n}"


def _sec(v: float | None, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def format_table(task: Task, rows: Mapping[tuple[str, str], Summary]) -> str:
    """The task's table: one line per (path, row), then failures and the targets."""
    titles = {r.key: r.title for r in ROWS}
    n_phases = sum(len(r.labels) for r in task.recordings)
    lines = [
        f"{task.title}: {len(task.recordings)} demonstrations, {n_phases} phases, "
        f"{n_phases - len(task.recordings)} inner cuts",
        f"{'path':<8} {'row':<25} {'labels':>14} {'cuts <= 0.2 s':>13} {'|err| s':>8} "
        f"{'pieces/phases':>13} {'merged/phases':>13} {'s/demo':>7} {'wall s':>7}",
    ]
    for (path, key), s in rows.items():
        lines.append(
            f"{path:<8} {titles[key]:<25} {_kn(s.labels_correct, s.phases):>14} "
            f"{_kn(s.cuts_correct, s.cuts):>13} {_sec(s.median_abs_cut_error):>8} "
            f"{f'{s.raw_pieces}/{s.phases}':>13} {f'{s.merged_spans}/{s.phases}':>13} "
            f"{_sec(s.median_seconds, '{:.1f}'):>7} {_sec(s.median_wall_seconds, '{:.1f}'):>7}"
        )
    lines += [
        "  engine: resampled to 100 Hz, s/demo = time of engine.segment; service: each recording",
        "  at its own rate, s/demo = job time, wall = request to job seen finished (medians);",
        "  |err| s = median |nearest merged boundary - true cut|",
    ]
    for (path, key), s in rows.items():
        if s.removed_phases:
            lines.append(
                f"{path} {titles[key]}: the removed phase itself right in {s.removed_correct}/"
                f"{s.removed_phases} (pooled over the {len(task.phase_names)} labels)"
            )
        errors = dict.fromkeys(error for _, error in s.failures)
        for error in errors:
            what = [w for w, e in s.failures if e == error]
            lines.append(f"FAILED {path} {titles[key]}: {', '.join(what)}: {error}")
    return "\n".join([*lines, *format_targets(rows)])


def format_targets(rows: Mapping[tuple[str, str], Summary]) -> list[str]:
    """Issue 15's targets, one line each, with each path's value and met / NOT met."""
    paths = list(dict.fromkeys(p for p, _ in rows))
    targets = {p: check_targets({k: s for (q, k), s in rows.items() if q == p}) for p in paths}
    if not any(targets.values()):
        return []
    lines = [f"{'issue 15 targets':<44}" + "".join(f"{p:>17} {'':<7}" for p in paths)]
    for i, t in enumerate(targets[paths[0]]):
        cells = [targets[p][i] for p in paths if i < len(targets[p])]
        status = "".join(f"{c.value:>17} {'met' if c.met else 'NOT met':<7}" for c in cells)
        lines.append(f"  {t.name:<42}{status}")
    return lines


def _summary_dict(s: Summary) -> dict[str, Any]:
    doc = dict(vars(s))
    doc["failures"] = [{"segmented": w, "error": e} for w, e in s.failures]
    return doc


def task_report(task: Task, outcomes: Sequence[Outcome]) -> dict[str, Any]:
    """JSON-ready results of one task: counts, pooled rows, targets, every outcome."""
    rows = summaries(outcomes)
    paths = list(dict.fromkeys(p for p, _ in rows))
    return {
        "title": task.title,
        "demonstrations": [r.name for r in task.recordings],
        "folds": [list(f) for f in task.folds],
        "phases": sum(len(r.labels) for r in task.recordings),
        "inner_cuts": sum(len(r.labels) - 1 for r in task.recordings),
        "sample_periods_s": [r.dt for r in task.recordings],
        "rows": [_summary_dict(s) for s in rows.values()],
        "targets": {
            p: [t._asdict() for t in check_targets({k: s for (q, k), s in rows.items() if q == p})]
            for p in paths
        },
        "outcomes": [o.to_dict() for o in outcomes],
    }


def _choice(text: str, allowed: Sequence[str], what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if not items or bad:
        raise argparse.ArgumentTypeError(
            f"{what} takes a comma-separated list of {', '.join(allowed)}, got {text!r}"
        )
    return items


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.real",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    keys = [r.key for r in ROWS]
    parser.add_argument("--json", type=Path, help="write every result here")
    parser.add_argument("--service", action="store_true", help="also run once through the HTTP API")
    parser.add_argument(
        "--tasks",
        type=lambda s: _choice(s, TASK_NAMES, "--tasks"),
        default=list(TASK_NAMES),
        help="carrot, wiping (default both)",
    )
    parser.add_argument(
        "--rows",
        type=lambda s: _choice(s, keys, "--rows"),
        default=keys,
        help=f"{', '.join(keys)} (default all)",
    )
    parser.add_argument(
        "--folds",
        type=lambda s: [int(v) for v in s.split(",") if v.strip()],
        help="run only these folds (0-based; default all)",
    )
    parser.add_argument(
        "--data", type=Path, help="folder of the .mat files (default ../shared/data/kinesthetic)"
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the tables, write ``--json``; 0 also when data is absent."""
    args = parse_args(argv)
    folder = data_dir(args.data)
    reason = missing_reason(folder, args.tasks)
    if reason:
        print(f"benchmarks.real skipped: {reason}")
        return 0
    rows = [r for r in ROWS if r.key in args.rows]
    tasks = [load_task(name, folder) for name in args.tasks]
    for task in tasks:
        bad = [f for f in args.folds or [] if not 0 <= f < len(task.folds)]
        if bad:
            raise SystemExit(f"--folds: {task.name} has folds 0..{len(task.folds) - 1}, got {bad}")
    t_start = time.perf_counter()
    engine.warm_up()
    report: dict[str, Any] = {
        "benchmark": "benchmarks.real",
        "engine_rate_hz": 1.0 / ENGINE_DT_S,
        "cut_tolerance_s": 0.2,
        "options": {r.key: vars(r.options) for r in rows},
        "tasks": {},
    }
    results = {}
    for task in tasks:
        folds = args.folds if args.folds is not None else list(range(len(task.folds)))
        t0 = time.perf_counter()
        results[task.name] = run_engine(task, rows, folds)
        print(f"[{task.name}: engine path {time.perf_counter() - t0:.0f} s]", file=sys.stderr)
    if args.service:
        from benchmarks.real_service import run_service_tasks

        t0 = time.perf_counter()
        served, notes = run_service_tasks(tasks, rows, args.folds)
        for name, outcomes in served.items():
            results[name].extend(outcomes)
        report["service"] = notes
        print(f"[service path {time.perf_counter() - t0:.0f} s]", file=sys.stderr)
    for task in tasks:
        print()
        print(format_table(task, summaries(results[task.name])))
        report["tasks"][task.name] = task_report(task, results[task.name])
    report["elapsed_s"] = time.perf_counter() - t_start
    print(f"\n{report['elapsed_s']:.0f} s in all")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
