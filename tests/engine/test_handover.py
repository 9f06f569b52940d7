"""Boundaries between two library movements where both finish.

(:func:`engine.segmentation.handover.finish_movements`)
"""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.segmentation import handover
from engine.segmentation.search import Piece
from fixtures import drawing
from fixtures.sequences import make_sequence

#: Seeds no engine constant was chosen on (the benchmarks use 0-19).
SEED = 31


@pytest.fixture(scope="module")
def drawing_library() -> list[engine.Primitive]:
    demos, dt = drawing.library_demonstrations(SEED)
    return [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]


@pytest.fixture(scope="module")
def blended() -> list:
    tests = drawing.test_instances(SEED + 1)
    return [
        make_sequence(tests, drawing.DT, np.random.default_rng([SEED, k]), variant="coarticulated")
        for k in range(40)
    ]


def _cut_errors(library, sequences, *, one_missing: bool = False) -> list[float]:
    """Samples from each true cut to the nearest cut found (learning off); with
    ``one_missing``, primitive ``k % 5`` of sequence ``k`` removed and learning on."""
    errors = []
    for k, seq in enumerate(sequences):
        lib, options = library, engine.SegmentOptions(search="global", learn=False)
        if one_missing:
            missing = seq.labels[k % len(seq.labels)]
            lib, options = [p for p in library if p.name != missing], engine.SegmentOptions()
        result = engine.segment(seq.positions, seq.dt, lib, options)
        cuts = np.array([s.start for s in result.segments[1:]])
        for truth in seq.boundaries[1:-1]:
            errors.append(float(np.min(np.abs(cuts - truth))) if cuts.size else np.inf)
    return errors


def _assert_nearer(with_rule: list[float], without: list[float]) -> None:
    """At least 2 more cuts within 0.1 s, and a lower mean error where both found one."""
    tolerance = 0.1 / drawing.DT
    hits_with = sum(e <= tolerance for e in with_rule)
    hits_without = sum(e <= tolerance for e in without)
    assert hits_with >= hits_without + 2, (hits_with, hits_without)
    finite = np.isfinite(with_rule) & np.isfinite(without)
    assert np.mean(np.array(with_rule)[finite]) < np.mean(np.array(without)[finite])


def test_co_articulated_cuts_land_nearer_the_middle_of_the_overlap(
    drawing_library, blended, monkeypatch
):
    """Blended drawing movements (160 cuts): with ending early priced, more cuts fall within
    0.1 s of the overlap's middle (the true boundary) than without (153 against 150 when
    written), and the mean cut error falls."""
    with_rule = _cut_errors(drawing_library, blended)
    monkeypatch.setattr(handover, "END_COST", None)
    _assert_nearer(with_rule, _cut_errors(drawing_library, blended))


def test_boundaries_of_learned_pieces_move_too(drawing_library, blended, monkeypatch):
    """With one primitive missing, a learned primitive's boundaries move where both fits
    finish (it pays nothing for ending early): more of the 160 cuts fall within 0.1 s than
    when learned pieces keep theirs (120 against 118 when written), and the mean error
    falls."""
    with_learned = _cut_errors(drawing_library, blended, one_missing=True)

    def library_only(matcher, piece):
        prim = matcher.primitives[piece.primitive] if piece.primitive >= 0 else None
        return prim is not None and prim.origin != "learned" and not prim.rhythmic

    monkeypatch.setattr(handover, "is_movement", library_only)
    _assert_nearer(with_learned, _cut_errors(drawing_library, blended, one_missing=True))


def test_a_learned_piece_pays_nothing_for_ending_early(drawing_library, blended):
    """Its completion runs past its piece: its own instances end "unfinished"."""
    seq = blended[0]
    learned = engine.learn_primitive(seq.positions[:120], seq.dt, name="new-1", key="new-1")
    matcher = engine.segmentation.pipeline.library_matcher(
        seq.positions, seq.dt, [learned, *drawing_library], engine.SegmentOptions()
    )
    theta = np.zeros((2, 3))
    assert handover.end_cost(matcher, Piece(0, 100, 0, 0.0, 1.0, theta)) == 0.0
    assert handover.end_cost(matcher, Piece(0, 100, 1, 0.0, 1.0, theta)) == handover.END_COST


def test_a_boundary_next_to_a_rhythmic_piece_stays(drawing_library, blended):
    """A cycle has no end to finish."""
    t = np.arange(0, 4.0, drawing.DT)
    circle = [
        np.column_stack([0.05 * np.cos(2 * np.pi * t / p), 0.05 * np.sin(2 * np.pi * t / p)])
        for p in (0.9, 1.0, 1.1)
    ]
    rhythmic = engine.train_primitive(circle, drawing.DT, name="circle")
    assert rhythmic.rhythmic
    seq = blended[0]
    matcher = engine.segmentation.pipeline.library_matcher(
        seq.positions, seq.dt, [rhythmic, *drawing_library], engine.SegmentOptions()
    )
    nodes = np.arange(0, seq.positions.shape[0], 5, dtype=np.int64)
    theta = np.zeros((2, 3))
    node = int(nodes[len(nodes) // 2])
    pieces = [
        Piece(0, node, 0, 0.0, 1.0, theta),
        Piece(node, int(nodes[-1]), 1, 0.0, 1.0, theta),
    ]
    params = engine.segmentation.search.SearchParams(min_len=31, max_len=400, dt=seq.dt)
    assert handover.finish_movements(matcher, pieces, nodes, params) == pieces


def test_off_returns_the_pieces_as_they_are(monkeypatch):
    monkeypatch.setattr(handover, "END_COST", None)
    pieces = [Piece(0, 50, 0, 0.0, 1.0, np.zeros((2, 3)))]
    assert handover.finish_movements(None, pieces, np.array([0, 50]), None) == pieces
