"""A new movement hidden under a stretched library piece (:mod:`engine.segmentation.stretched`)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.metrics import assign_segments
from benchmarks.table2 import build_sequences
from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import length_scale
from engine.segmentation import stretched
from engine.segmentation.search import NEW, Piece, SearchParams
from fixtures import drawing
from tests.engine.table2_cases import run_missing

DT = drawing.DT


def _run(seed: int, k: int, missing: str) -> tuple[bool, int]:
    score, r, seq = run_missing(seed, k, missing)
    owners = assign_segments(r.segments, seq.boundaries)
    found = sum(s.learned for s, lab in zip(owners, seq.labels, strict=True) if lab == missing)
    return score.sequence_correct, found


@pytest.mark.parametrize(
    ("seed", "k", "missing"), [(22, 11, "semicircle-lt"), (26, 11, "squiggle-hi")]
)
def test_a_movement_under_a_stretched_piece_is_learned(seed, k, missing, monkeypatch):
    """Co-articulated Table 2 sequences of seeds no constant was chosen on: without the
    proposal the search keeps a library piece stretched over the missing movement and
    learns nothing; with it the movement is learned wherever it occurs and the sequence
    comes out right."""
    right, found = _run(seed, k, missing)
    assert right and found >= 1
    monkeypatch.setattr(stretched, "STRETCHED_SHARE", None)
    assert _run(seed, k, missing) == (False, 0)


def test_a_stretched_piece_with_a_third_explained_is_split(monkeypatch):
    """Seed 25, sequence 8 (no constant was chosen on it): ``squiggle-h`` stretched over
    the missing ``line`` and the ``squiggle-long`` after it has 30 % of its samples
    explained. At a share of 0.25 it is kept and nothing is learned; at 0.5 the line is
    learned and the sequence comes out right."""
    assert _run(25, 8, "line") == (True, 1)
    monkeypatch.setattr(stretched, "STRETCHED_SHARE", 0.25)
    assert _run(25, 8, "line") == (False, 0)


def test_nothing_is_proposed_without_a_long_unexplained_piece(drawing_library):
    """Pieces of ordinary length, or long ones the mask explains, propose nothing."""
    seq = build_sequences(1, 0, "coarticulated")[0]
    y = seq.positions
    matcher = LibraryMatcher(y, DT, length_scale(y, DT), min_duration=0.3, max_duration=3.0)
    matcher.extend(drawing_library)
    prim = drawing_library[0]
    median = float(np.median(prim.demonstrations.durations))
    n = y.shape[0]
    nodes = np.arange(0, n, 20, dtype=np.int64)
    params = SearchParams(min_len=31, max_len=301, dt=DT)
    theta = np.zeros((prim.n_dof, 3))
    ordinary = Piece(0, 100, 0, 1.0, 1.0 / median, theta, misfit=0.5)
    long_ = Piece(0, 300, 0, 1.0, 1.0 / (3.0 * median), theta, misfit=0.5)
    new = Piece(100, 300, NEW, 0.0, 0.0, theta)
    unexplained = np.zeros(n, dtype=bool)
    explained = np.ones(n, dtype=bool)
    propose = stretched.stretched_novelty
    assert propose(matcher, nodes, [ordinary, new], unexplained, params) is None
    assert propose(matcher, nodes, [long_], explained, params) is None
