"""Stops inside a movement: measured in training, and where a new piece is cut."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import engine
from engine.errors import InvalidPrimitiveError
from engine.kinematics import inner_stops
from engine.segmentation.pipeline import library_matcher
from engine.segmentation.repeats import novel_part, stops_end_movements
from engine.segmentation.search import NEW, Piece, SearchParams

DT = 0.01


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _reach(n: int, direction, rng: np.random.Generator) -> np.ndarray:
    x = _min_jerk(n)[:, None] * np.asarray(direction, dtype=float)[None, :]
    x = x * rng.uniform(0.9, 1.1)
    return x + rng.normal(0.0, 2e-4, x.shape)


def _hold(y: np.ndarray, n: int) -> np.ndarray:
    return np.vstack([y, np.repeat(y[-1:], n, axis=0)])


def _pausing(rng: np.random.Generator) -> np.ndarray:
    """A reach that stops for 0.4 s half-way."""
    first = _reach(60, (0.05, 0.0), rng)
    second = first[-1] + _reach(60, (0.05, 0.02), rng)
    return np.vstack([_hold(first, 40), second])


def test_a_movement_from_rest_to_rest_has_no_inner_stop():
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert inner_stops(_reach(int(rng.integers(80, 140)), (0.1, 0.03), rng), DT) == 0


def test_a_movement_that_pauses_on_its_way_counts_the_pause():
    assert inner_stops(_pausing(np.random.default_rng(1)), DT) == 1


def test_training_keeps_the_stops_of_each_demonstration():
    rng = np.random.default_rng(2)
    smooth = engine.train_primitive([_reach(100, (0.1, 0.0), rng) for _ in range(4)], DT, name="s")
    pausing = engine.train_primitive([_pausing(rng) for _ in range(4)], DT, name="p")
    np.testing.assert_array_equal(smooth.demonstrations.inner_stops, [0, 0, 0, 0])
    np.testing.assert_array_equal(pausing.demonstrations.inner_stops, [1, 1, 1, 1])
    assert smooth.demonstrations.pauses_inside is False
    assert pausing.demonstrations.pauses_inside is True


def test_inner_stops_survive_the_document_round_trip_and_old_documents_load():
    prim = engine.train_primitive(
        [_pausing(np.random.default_rng(3)) for _ in range(3)], DT, name="p"
    )
    back = engine.Primitive.from_dict(prim.to_dict())
    np.testing.assert_array_equal(back.demonstrations.inner_stops, prim.demonstrations.inner_stops)
    doc = prim.to_dict()
    del doc["demonstrations"]["inner_stops"]
    old = engine.Primitive.from_dict(doc)
    assert old.demonstrations.inner_stops is None
    assert old.demonstrations.pauses_inside is None


@pytest.mark.parametrize("bad", [[-1], [0.5], ["x"], []])
def test_inner_stops_that_are_not_counts_are_refused(bad):
    prim = engine.train_primitive([_pausing(np.random.default_rng(4))], DT, name="p")
    doc = prim.to_dict()
    doc["demonstrations"]["inner_stops"] = bad
    with pytest.raises(InvalidPrimitiveError, match="inner_stops"):
        engine.Primitive.from_dict(doc)
    with pytest.raises(InvalidPrimitiveError, match="inner_stops"):
        replace(prim.demonstrations, inner_stops=np.array([-1]))


def test_a_learned_primitive_says_nothing_of_stops():
    y = _reach(100, (0.1, 0.0), np.random.default_rng(5))
    learned = engine.learn_primitive(y, DT, name="new-1", key="new-1")
    assert learned.demonstrations is None or learned.demonstrations.inner_stops is None


def test_stops_end_movements_only_where_no_library_movement_pauses():
    rng = np.random.default_rng(6)
    smooth = engine.train_primitive([_reach(100, (0.1, 0.0), rng) for _ in range(3)], DT, name="s")
    pausing = engine.train_primitive([_pausing(rng) for _ in range(3)], DT, name="p")
    learned = engine.learn_primitive(_reach(100, (0.0, 0.1), rng), DT, name="new-1", key="new-1")
    assert stops_end_movements([smooth, learned])
    assert not stops_end_movements([smooth, pausing])
    assert not stops_end_movements([learned])
    assert not stops_end_movements([])


def _curve(n: int, rng: np.random.Generator) -> np.ndarray:
    """A movement no straight reach explains: a quarter circle."""
    s = _min_jerk(n) * np.pi / 2
    y = 0.08 * np.column_stack([np.sin(s), 1.0 - np.cos(s)]) * rng.uniform(0.9, 1.1)
    return y + rng.normal(0.0, 2e-4, y.shape)


def test_a_new_piece_through_a_stop_keeps_the_part_the_library_does_not_know():
    """The new movement and a known neighbour in one new piece: the new one is learned."""
    rng = np.random.default_rng(7)
    library = [
        engine.train_primitive([_reach(100, (0.1, 0.0), rng) for _ in range(6)], DT, name="x"),
        engine.train_primitive([_reach(100, (0.0, 0.1), rng) for _ in range(6)], DT, name="y"),
    ]
    new = _hold(_curve(110, rng), 30)
    known = new[-1] + _hold(_reach(100, (0.1, 0.0), rng), 30)
    y = np.vstack([new, known])
    cut = new.shape[0]
    matcher = library_matcher(y, DT, library, engine.SegmentOptions())
    nodes = np.array([0, cut - 20, y.shape[0] - 1], dtype=np.int64)
    params = SearchParams(min_len=31, max_len=400, dt=DT)
    piece = Piece(0, y.shape[0] - 1, NEW, 0.0, 0.0, np.zeros((2, 3)))
    part = novel_part(matcher, nodes, piece, params)
    assert (part.start, part.end) == (0, cut - 20)
    # the same piece cut at its other end when the new movement comes second
    y2 = np.vstack([known - known[0], (known[-1] - known[0]) + new])
    matcher2 = library_matcher(y2, DT, library, engine.SegmentOptions())
    nodes2 = np.array([0, known.shape[0] - 20, y2.shape[0] - 1], dtype=np.int64)
    part2 = novel_part(
        matcher2, nodes2, Piece(0, y2.shape[0] - 1, NEW, 0.0, 0.0, piece.theta), params
    )
    assert (part2.start, part2.end) == (known.shape[0] - 20, y2.shape[0] - 1)


def test_a_new_piece_without_a_stop_stays_whole():
    rng = np.random.default_rng(8)
    library = [
        engine.train_primitive([_reach(100, (0.1, 0.0), rng) for _ in range(4)], DT, name="x")
    ]
    y = _curve(150, rng)
    matcher = library_matcher(y, DT, library, engine.SegmentOptions())
    nodes = np.array([0, 75, y.shape[0] - 1], dtype=np.int64)  # 75: full speed
    piece = Piece(0, y.shape[0] - 1, NEW, 0.0, 0.0, np.zeros((2, 3)))
    part = novel_part(matcher, nodes, piece, SearchParams(min_len=31, max_len=400, dt=DT))
    assert (part.start, part.end) == (0, y.shape[0] - 1)


def test_a_rest_is_never_the_part_learned():
    """A still stretch fits no primitive, yet it is no movement to learn."""
    rng = np.random.default_rng(9)
    library = [
        engine.train_primitive([_reach(100, (0.1, 0.0), rng) for _ in range(4)], DT, name="x")
    ]
    curve = _curve(110, rng)
    y = np.vstack([np.repeat(curve[:1], 80, axis=0), _hold(curve, 30)])
    matcher = library_matcher(y, DT, library, engine.SegmentOptions())
    nodes = np.array([0, 60, y.shape[0] - 1], dtype=np.int64)
    piece = Piece(0, y.shape[0] - 1, NEW, 0.0, 0.0, np.zeros((2, 3)))
    part = novel_part(matcher, nodes, piece, SearchParams(min_len=31, max_len=400, dt=DT))
    assert (part.start, part.end) == (60, y.shape[0] - 1)
