"""``benchmarks.seeds``: the ``--seeds`` syntax, the process pool of seeds, the worst seed."""

from __future__ import annotations

import argparse
import os

import pytest

from benchmarks.seeds import (
    BLAS_VARIABLES,
    add_seed_arguments,
    format_seeds,
    map_seeds,
    parse_seeds,
    seeds_of,
    worst_seed,
)


@pytest.mark.parametrize(
    ("text", "seeds"),
    [("0-9", list(range(10))), ("3", [3]), ("0-4,7", [0, 1, 2, 3, 4, 7]), ("7, 2-3,2", [2, 3, 7])],
)
def test_seeds_are_read_from_ranges_and_lists(text: str, seeds: list[int]):
    """Ranges and lists give the sorted seeds, each once."""
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "3-", "-2", "5-3", "1,,2", "1.5"])
def test_malformed_seeds_are_refused(text: str):
    """Anything but non-negative integers and ascending ranges raises ValueError naming it."""
    with pytest.raises(ValueError, match="seed"):
        parse_seeds(text)


def test_seeds_are_written_back_as_ranges():
    """format_seeds inverts parse_seeds on a mixed list."""
    assert format_seeds([7, 0, 1, 2, 3, 10, 11]) == "0-3,7,10-11"
    assert parse_seeds(format_seeds([7, 0, 1, 2, 3, 10, 11])) == [0, 1, 2, 3, 7, 10, 11]


def _parse(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser()
    add_seed_arguments(ap, default="0-2")
    return ap.parse_args(argv)


def test_one_seed_is_the_same_as_a_list_of_one():
    """``--seed 4`` asks for what ``--seeds 4`` asks for; no option gives the default."""
    assert seeds_of(_parse(["--seed", "4"])) == seeds_of(_parse(["--seeds", "4"])) == [4]
    assert seeds_of(_parse([])) == [0, 1, 2]


def test_seed_and_seeds_together_are_refused():
    """``--seed`` and ``--seeds`` exclude each other."""
    with pytest.raises(SystemExit):
        _parse(["--seed", "1", "--seeds", "0-3"])


def _worker_view(seed: int) -> tuple[int, dict[str, str | None], int]:
    """The seed, the BLAS variables and the process id a worker sees."""
    return seed, {v: os.environ.get(v) for v in BLAS_VARIABLES}, os.getpid()


def test_seeds_run_in_single_threaded_workers_and_come_back_in_order(monkeypatch):
    """Two workers: results in seed order, BLAS variables 1 there, the caller's restored."""
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    out = list(map_seeds(_worker_view, [5, 1, 3], jobs=2))
    assert [seed for seed, _, _ in out] == [5, 1, 3]
    assert all(env == dict.fromkeys(BLAS_VARIABLES, "1") for _, env, _ in out)
    assert {pid for _, _, pid in out} != {os.getpid()}
    assert os.environ["OPENBLAS_NUM_THREADS"] == "4"


def test_one_job_runs_in_the_calling_process():
    """With ``jobs=1`` every seed runs here (so patched constants apply)."""
    assert {pid for _, _, pid in map_seeds(_worker_view, [0, 1], jobs=1)} == {os.getpid()}


def test_the_worst_seed_has_the_smallest_key_and_ties_go_to_the_lowest():
    """Fewest sequences first, then labels; equal keys pick the lowest seed."""
    rows = {0: (18, 95), 1: (15, 97), 2: (15, 93), 3: (15, 93)}
    assert worst_seed(rows, lambda r: r) == 2
