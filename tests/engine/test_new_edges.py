"""Where a new piece meets its co-articulated library neighbours
(:mod:`engine.segmentation.new_edges`)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.table2 import build_sequences
from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import length_scale
from engine.segmentation import new_edges
from engine.segmentation.new_edges import widen_new_piece
from engine.segmentation.search import NEW, Piece, SearchParams
from fixtures import drawing
from tests.engine.table2_cases import run_missing

DT = drawing.DT


def _right(seed: int, k: int, missing: str) -> tuple[bool, int]:
    score, _, _ = run_missing(seed, k, missing)
    return score.sequence_correct, score.cuts_correct


@pytest.mark.parametrize(
    ("seed", "k", "missing"),
    [(25, 16, "squiggle-vi"), (27, 12, "squiggle-vi"), (31, 15, "squiggle-long")],
)
def test_a_learned_movement_keeps_the_overlaps_its_neighbours_took(seed, k, missing, monkeypatch):
    """Co-articulated Table 2 sequences of seeds no constant was chosen on: the novelty
    search hands the missing movement's overlaps to its library neighbours, and the
    primitive learned from the short piece is cut short wherever it recurs. With the
    boundaries moved before learning, every cut is right."""
    right, cuts = _right(seed, k, missing)
    assert right and cuts == 5
    monkeypatch.setattr(new_edges, "EDGE_LEVEL", None)
    right_off, cuts_off = _right(seed, k, missing)
    assert not right_off and cuts_off < 5


def _setting(drawing_library):
    seq = build_sequences(1, 0, "coarticulated")[0]
    y = seq.positions
    matcher = LibraryMatcher(y, DT, length_scale(y, DT), min_duration=0.3, max_duration=3.0)
    matcher.extend(drawing_library)
    nodes = np.arange(0, y.shape[0], 10, dtype=np.int64)
    return matcher, nodes, SearchParams(min_len=31, max_len=301, dt=DT)


def test_a_new_piece_without_library_neighbours_keeps_its_boundaries(drawing_library):
    matcher, nodes, params = _setting(drawing_library)
    theta = np.zeros((matcher.y.shape[1], 3))
    new = Piece(100, 200, NEW, 0.0, 0.0, theta)
    alone = [Piece(0, 100, NEW, 0.0, 0.0, theta), new, Piece(200, 300, NEW, 0.0, 0.0, theta)]
    assert widen_new_piece(matcher, nodes, alone, new, params) is new


def test_a_piece_not_among_the_search_pieces_is_returned_as_it_is(drawing_library):
    """The stretched proposal's new side is no piece of the search: nothing moves."""
    matcher, nodes, params = _setting(drawing_library)
    theta = np.zeros((matcher.y.shape[1], 3))
    new = Piece(100, 200, NEW, 0.0, 0.0, theta)
    library = Piece(0, 300, 0, 1.0, 1.0, theta, misfit=0.2)
    assert widen_new_piece(matcher, nodes, [library], new, params) is new
