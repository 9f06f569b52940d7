"""Accuracy regression check: a reduced multi-seed Table 2 run, global search, in process.

Seeds 10-15 (outside the 0-9 that ``python -m benchmarks.table2`` reports and that
constants are chosen on), 10 sequences per seed and variant, the rows complete (learning
off), complete with learning on and incomplete: 60 sequences per row, about 20 s on a
2-core machine. The run is deterministic, so this is a check, not a timing.

How the floors were set: each is the value the engine gave at the commit this test was
written on (``MEASURED``, from the command below), minus ``MARGIN_SEQUENCES`` sequences
and ``MARGIN_POINTS`` percentage points of cuts and labels; the learned count on the
complete library may exceed the measured one by ``MARGIN_LEARNED``. When the engine
changes on purpose, re-measure and set ``MEASURED`` again::

    python -m benchmarks.table2 --seeds 10-15 --sequences 10 --searches global \\
        --conditions complete,complete-learn,incomplete --jobs 1
"""

from __future__ import annotations

import contextlib
import io

import pytest

from benchmarks import table2

SEEDS = "10-15"
SEQUENCES = 10
#: (variant, row) -> (sequences correct of 60, cuts %, labels %), measured.
MEASURED: dict[tuple[str, str], tuple[int, float, float]] = {
    ("paper", "DMP complete (learn off)"): (60, 100.0, 100.0),
    ("paper", "DMP incomplete"): (57, 100.0, 99.3),
    ("coarticulated", "DMP complete (learn off)"): (54, 98.0, 98.7),
    ("coarticulated", "DMP incomplete"): (40, 93.7, 91.3),
}
#: Primitives learned on the complete library with learning on (false novelty), measured:
#: 1 paper-style + 1 co-articulated.
MEASURED_LEARNED = 2
MARGIN_SEQUENCES = 3
MARGIN_POINTS = 2.0
MARGIN_LEARNED = 2


@pytest.fixture(scope="module")
def pooled() -> dict[tuple[str, str], table2.Row]:
    """The pooled rows of the reduced run, by (variant, row)."""
    argv = [
        "--seeds", SEEDS, "--sequences", str(SEQUENCES), "--searches", "global",
        "--conditions", "complete,complete-learn,incomplete", "--jobs", "1",
    ]  # fmt: skip
    with contextlib.redirect_stdout(io.StringIO()):
        rows = table2.main(argv)
    return {(r.variant, r.condition): r for r in rows}


@pytest.mark.parametrize("key", list(MEASURED), ids=lambda k: f"{k[0]}-{k[1]}")
def test_accuracy_stays_above_its_floor(pooled, key: tuple[str, str]):
    """Sequences, cuts and labels of the row are at most a few points under the measured."""
    row = pooled[key]
    seqs, cuts, labels = MEASURED[key]
    got = (
        row.sequences_correct,
        100 * row.cuts_correct / row.cuts,
        100 * row.segments_correct / row.segments,
    )
    summary = f"{key}: {got[0]}/{row.sequences}, {got[1]:.1f} % cuts, {got[2]:.1f} % labels"
    assert row.sequences == 6 * SEQUENCES, summary
    assert got[0] >= seqs - MARGIN_SEQUENCES, summary
    assert got[1] >= cuts - MARGIN_POINTS, summary
    assert got[2] >= labels - MARGIN_POINTS, summary


def test_learning_on_a_complete_library_learns_almost_nothing(pooled):
    """Primitives learned with the complete library stay within the margin of the measured."""
    learned = sum(
        pooled[(variant, "DMP complete (learn on)")].learned
        for variant in ("paper", "coarticulated")
    )
    assert learned <= MEASURED_LEARNED + MARGIN_LEARNED, learned
