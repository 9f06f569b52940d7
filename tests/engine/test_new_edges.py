"""Where a new piece meets its co-articulated library neighbours
(:mod:`engine.segmentation.new_edges`)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.table2 import build_sequences
from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import length_scale
from engine.segmentation import new_edges
from engine.segmentation.new_edges import shed_known_movement, widen_new_piece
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


@pytest.mark.parametrize(("seed", "k", "missing"), [(27, 14, "squiggle-v"), (33, 14, "squiggle-h")])
def test_a_neighbour_fitted_from_the_first_phase_offset_still_gives_up_its_overlap(
    seed, k, missing, monkeypatch
):
    """Seeds no constant was chosen on: the library movement after the missing one is
    fitted from the matcher's first phase offset, which the blend of the two movements
    explains. Its boundary still moves, and the sequence comes out right; where any
    part-way start keeps the boundary, the learned movement is cut short."""
    right, cuts = _right(seed, k, missing)
    assert right and cuts == 5
    monkeypatch.setattr(new_edges, "PART_WAY", 0.0)
    right_strict, cuts_strict = _right(seed, k, missing)
    assert not right_strict and cuts_strict < 5


def _setting(drawing_library, step: int = 10):
    """The first co-articulated sequence of seed 0 with the complete library: matcher,
    a node every ``step`` samples, search parameters and the true boundaries."""
    seq = build_sequences(1, 0, "coarticulated")[0]
    y = seq.positions
    matcher = LibraryMatcher(y, DT, length_scale(y, DT), min_duration=0.3, max_duration=3.0)
    matcher.extend(drawing_library)
    nodes = np.arange(0, y.shape[0], step, dtype=np.int64)
    return matcher, nodes, SearchParams(min_len=31, max_len=301, dt=DT), seq.boundaries


def test_a_new_piece_without_library_neighbours_keeps_its_boundaries(drawing_library):
    matcher, nodes, params, _ = _setting(drawing_library)
    theta = np.zeros((matcher.y.shape[1], 3))
    new = Piece(100, 200, NEW, 0.0, 0.0, theta)
    alone = [Piece(0, 100, NEW, 0.0, 0.0, theta), new, Piece(200, 300, NEW, 0.0, 0.0, theta)]
    assert widen_new_piece(matcher, nodes, alone, new, params) is new


def test_a_piece_not_among_the_search_pieces_is_returned_as_it_is(drawing_library):
    """The stretched proposal's new side is no piece of the search: nothing moves."""
    matcher, nodes, params, _ = _setting(drawing_library)
    theta = np.zeros((matcher.y.shape[1], 3))
    new = Piece(100, 200, NEW, 0.0, 0.0, theta)
    library = Piece(0, 300, 0, 1.0, 1.0, theta, misfit=0.2)
    assert widen_new_piece(matcher, nodes, [library], new, params) is new


@pytest.mark.parametrize(
    ("seed", "k", "missing"),
    [(20, 13, "squiggle-long"), (23, 1, "semicircle-lt"), (24, 4, "semicircle-dn")],
)
def test_a_new_piece_leaves_a_whole_known_movement_beside_it_to_the_library(
    seed, k, missing, monkeypatch
):
    """Co-articulated Table 2 sequences of seeds no constant was chosen on: the novelty
    search's new piece takes the missing movement and a whole library movement beside
    it (one piece saves a penalty and a cut). With the known movement split off before
    learning, every cut is right; without, one is not."""
    right, cuts = _right(seed, k, missing)
    assert right and cuts == 5
    monkeypatch.setattr(new_edges, "SHED_COST", None)
    right_off, cuts_off = _right(seed, k, missing)
    assert not right_off and cuts_off < 5


def _two_movements(drawing_library):
    """A new piece over the first two movements of ``_setting``'s sequence, and the
    true boundary between them."""
    matcher, nodes, params, b = _setting(drawing_library, step=5)
    new = Piece(int(b[0]), int(b[2]), NEW, 0.0, 0.0, np.zeros((matcher.y.shape[1], 3)))
    return matcher, nodes, params, new, int(b[1])


def test_a_new_piece_over_two_known_movements_sheds_one_at_their_boundary(drawing_library):
    """A piece over the first two movements of a sequence the library knows whole: one of
    them is split off within 0.1 s of the true boundary."""
    matcher, nodes, params, new, boundary = _two_movements(drawing_library)
    rest = shed_known_movement(matcher, nodes, new, params)
    assert (rest.start == new.start) != (rest.end == new.end)
    cut = rest.end if rest.start == new.start else rest.start
    assert abs(cut - boundary) <= 10


def test_no_known_movement_is_shed_where_every_cut_would_cost_too_much(drawing_library):
    """In a recording whose movements pause, a cut where it moves costs about its speed
    ratio: only nodes below ``SHED_COST`` may split a new piece."""
    matcher, nodes, params, new, _ = _two_movements(drawing_library)
    costly = np.full(nodes.shape[0], new_edges.SHED_COST)
    assert shed_known_movement(matcher, nodes, new, params, cut_cost=costly) is new
