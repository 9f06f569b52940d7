"""Cuts reported in the middle of co-articulation overlaps.

(:func:`engine.segmentation.reported_cuts.overlap_cuts`)
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from engine.segmentation.pipeline import segment
from engine.segmentation.replay import reproduce_segment
from engine.segmentation.reported_cuts import OVERLAP_SHARE, overlap_cuts
from engine.segmentation.search import Piece
from fixtures.sequences import make_sequence

DT = 0.01
THETA = np.zeros((2, 3))


def _piece(start: int, end: int, tau: float, phase0: float = 0.0) -> Piece:
    return Piece(start, end, 0, 1.0, tau, THETA, 0.2, phase0)


def test_cut_moves_to_the_middle_of_the_unfinished_tail():
    """Previous movement fitted 1 s long but cut at 0.8 s, next starting at its beginning:
    the movements overlap for 0.2 s (20 samples) after the node; the cut moves into it."""
    pieces = [_piece(0, 80, 1.0), _piece(80, 180, 1.0)]
    cuts = overlap_cuts(pieces, DT)
    assert cuts == [0, 80 + round(OVERLAP_SHARE * 20), 180]
    assert 80 < cuts[1] <= 90


def test_movements_joined_end_to_end_keep_their_node():
    """A previous piece that covers its whole movement (or more) leaves the node alone."""
    pieces = [_piece(0, 100, 1.0), _piece(100, 180, 1.25), _piece(180, 260, 1 / 0.7)]
    assert overlap_cuts(pieces, DT) == [0, 100, 180, 260]


def test_next_piece_already_under_way_keeps_the_node():
    """With phase0 > 0 the search put the cut inside the overlap itself: no move."""
    pieces = [_piece(0, 80, 1.0), _piece(80, 180, 1.0, phase0=0.14)]
    assert overlap_cuts(pieces, DT) == [0, 80, 180]


def test_a_stop_keeps_the_node():
    """Where the recording stops the movements cannot overlap, whatever the cover says."""
    pieces = [_piece(0, 80, 1.0), _piece(80, 160, 1.0), _piece(160, 260, 1.0)]
    cuts = overlap_cuts(pieces, DT, stopped=np.array([True, False]))
    assert cuts[1] == 80
    assert cuts[2] == 160 + round(OVERLAP_SHARE * 20)


def test_cut_never_passes_the_next_piece():
    """However long the previous movement's tail, the next segment keeps a sample."""
    pieces = [_piece(0, 20, 0.3), _piece(20, 30, 1.0)]
    cuts = overlap_cuts(pieces, DT)
    assert cuts[1] <= 29 and cuts[1] > 20


@pytest.fixture(scope="module")
def coarticulated_result(drawing_library, held_out_instances):
    seq = make_sequence(held_out_instances, DT, np.random.default_rng(9), variant="coarticulated")
    return seq, segment(seq.positions, seq.dt, drawing_library)


def test_moved_cuts_keep_segments_contiguous(coarticulated_result):
    """Segments still tile the recording after cuts move (into an overlap or to a dip)."""
    seq, result = coarticulated_result
    segs = result.segments
    assert segs[0].start == 0 and segs[-1].end == seq.positions.shape[0]
    assert all(a.end == b.start for a, b in zip(segs[:-1], segs[1:], strict=True))
    assert all(s.start < s.end and s.fit_start < s.end for s in segs)


def test_segments_starting_after_their_fit_are_reproduced(drawing_library, coarticulated_result):
    """reproduce_segment rolls out from fit_start and returns start..end (10 % RMS)."""
    seq, result = coarticulated_result
    by_key = {p.key: p for p in drawing_library}
    moved = [s for s in result.segments if s.fit_start < s.start]
    assert moved, "expected at least one cut moved into an overlap"
    aligned, naive = 0.0, 0.0
    for s in moved:
        r = reproduce_segment(by_key[s.primitive_key], s, DT)
        obs = seq.positions[s.start : s.end]
        assert r.shape == obs.shape
        rms = np.sqrt(np.mean((r - obs) ** 2))
        assert rms < 0.1 * np.ptp(obs, axis=0).max(), s
        # the same fit rolled out as if it applied at start (ignoring fit_start) fits worse
        as_if = reproduce_segment(by_key[s.primitive_key], replace(s, fit_start=s.start), DT)
        aligned += rms
        naive += np.sqrt(np.mean((as_if - obs) ** 2))
    assert aligned < naive


def test_segment_starting_before_its_fit_holds_the_start(drawing_library, coarticulated_result):
    """A cut moved back before the node: the samples up to fit_start hold the start."""
    seq, result = coarticulated_result
    by_key = {p.key: p for p in drawing_library}
    s = result.segments[2]
    early = replace(s, start=s.fit_start - 5)
    r = reproduce_segment(by_key[s.primitive_key], early, DT)
    assert r.shape == (early.end - early.start, seq.positions.shape[1])
    np.testing.assert_allclose(r[:5], np.repeat(r[5:6], 5, axis=0))
    fitted = reproduce_segment(by_key[s.primitive_key], replace(s, start=s.fit_start), DT)
    np.testing.assert_allclose(r[5:], fitted)
