"""Benchmarks over many seeds: the ``--seeds`` option, a process pool of seeds, the worst seed.

A seed fixes everything a benchmark draws (training demonstrations, test instances,
sequences, the primitive left out), so seeds are independent runs and go to a process
pool, one seed per task. Workers are spawned (never forked, so no thread or cache state
of the caller is copied) with ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
``MKL_NUM_THREADS`` set to 1 in the environment they start from: numpy reads them when
it is first imported in the worker, and the engine's many small matrices run about 4x
slower with BLAS threads on two cores. With one seed or ``--jobs 1`` everything runs in
the calling process, which is the way to run a sweep that patches engine constants
(patches made in the caller do not reach spawned workers).
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

T = TypeVar("T")

BLAS_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-9"``, ``"3"`` or ``"0-4,7,10-11"``: sorted, each once.

    Raises
    ------
    ValueError
        Naming the part that is not a non-negative integer or an ascending range.
    """
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f"seeds must be like 0-9 or 0-4,7; got {part!r} in {text!r}")
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise ValueError(f"a seed range must ascend; got {part!r} in {text!r}")
        seeds.update(range(a, b + 1))
    return sorted(seeds)


def add_seed_arguments(ap: argparse.ArgumentParser, default: str = "0-9") -> None:
    """``--seeds`` (ranges and lists), ``--seed S`` (the same as ``--seeds S``), ``--jobs``."""
    group = ap.add_mutually_exclusive_group()
    group.add_argument(
        "--seeds", type=str, default=None, help=f"seeds, e.g. 0-9 or 0-4,7 (default {default})"
    )
    group.add_argument("--seed", type=int, default=None, help="one seed (= --seeds SEED)")
    ap.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="seeds run at once in worker processes (default: number of cores; 1: in process)",
    )
    ap.set_defaults(seeds_default=default)


def seeds_of(args: argparse.Namespace) -> list[int]:
    """The seeds the parsed ``args`` ask for."""
    if args.seed is not None:
        if args.seed < 0:
            raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
        return [args.seed]
    return parse_seeds(args.seeds if args.seeds is not None else args.seeds_default)


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """The BLAS variables set to 1 while workers are started; restored afterwards."""
    saved = {v: os.environ.get(v) for v in BLAS_VARIABLES}
    os.environ.update({v: "1" for v in BLAS_VARIABLES})
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def map_seeds(fn: Callable[[int], T], seeds: Sequence[int], jobs: int) -> Iterator[T]:
    """``fn(seed)`` for every seed, yielded in the order of ``seeds`` as they finish.

    ``fn`` must be picklable (a module-level function or a ``functools.partial`` of one)
    when ``jobs > 1`` and there is more than one seed; otherwise it runs here, in order.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    if jobs == 1 or len(seeds) == 1:
        for seed in seeds:
            yield fn(seed)
        return
    context = multiprocessing.get_context("spawn")
    with single_threaded_blas():
        pool = ProcessPoolExecutor(max_workers=min(jobs, len(seeds)), mp_context=context)
        try:
            futures = [pool.submit(fn, seed) for seed in seeds]
            for future in futures:
                yield future.result()
        finally:
            pool.shutdown(cancel_futures=True)


def format_seeds(seeds: Sequence[int]) -> str:
    """``[0, 1, 2, 3, 7]`` as ``"0-3,7"``."""
    parts: list[str] = []
    run: list[int] = []
    for s in sorted(seeds):
        if run and s == run[-1] + 1:
            run.append(s)
            continue
        if run:
            parts.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [s]
    if run:
        parts.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(parts)


def worst_seed(by_seed: Mapping[int, T], key: Callable[[T], tuple[float, ...]]) -> int:
    """The seed whose value has the smallest ``key`` (the lowest seed on a tie)."""
    if not by_seed:
        raise ValueError("no seeds to choose the worst from")
    return min(sorted(by_seed), key=lambda s: key(by_seed[s]))
