"""``benchmarks.tasks`` pooled over seeds: the coffee rows and the classification."""

from __future__ import annotations

from benchmarks.tasks import CoffeeRun, SeedReport, pool_classification, pool_coffee


def _run(cuts: int, labels: int, b_once: bool | None = None) -> CoffeeRun:
    condition = "DMP complete" if b_once is None else "DMP incomplete"
    right = cuts == labels == 12
    return CoffeeRun(
        "paper", condition, "global", [], [], cuts, 12, labels, 12, right, 0, b_once, 0.1, 700
    )


def test_coffee_rows_are_summed_over_seeds_with_the_worst_seed():
    """Two seeds: counts add up, B learned once is counted, the worse seed is named."""
    reports = [
        SeedReport(3, coffee=[_run(12, 12), _run(12, 11, True)]),
        SeedReport(4, coffee=[_run(11, 12), _run(12, 12, False)]),
    ]
    complete, incomplete = pool_coffee(reports)
    assert (complete["sequences_correct"], complete["cuts_correct"], complete["cuts"]) == (
        1,
        23,
        24,
    )
    assert complete["b_learned_once"] is None and complete["worst_seed"] == 4
    assert incomplete["segments_correct"] == 23 and incomplete["b_learned_once"] == 1
    assert incomplete["worst_seed"] == 3


def test_classification_is_summed_over_seeds():
    """Right and all instances add up per task."""
    reports = [
        SeedReport(0, classification={"kitchen": {"A": ["A", "B"], "B": ["B"]}}),
        SeedReport(1, classification={"kitchen": {"A": ["A", "A"], "B": ["A"]}}),
    ]
    assert pool_classification(reports) == {"kitchen": [4, 6]}
