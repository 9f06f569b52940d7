"""Cuts where the demonstrations put a movement's start (start speeds, follow_starts)."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.errors import InvalidPrimitiveError
from engine.primitives.primitive import Demonstrations
from engine.primitives.training import start_speeds
from engine.segmentation.cut_prior import START_SPEED_MIN, follow_starts

DT = 0.01


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _min_jerk_speed(s: float) -> float:
    """Speed of the minimum-jerk law at phase ``s`` over its peak (1.875 at s = 0.5)."""
    return 30 * s**2 * (1 - s) ** 2 / 1.875


def _reach(n: int, direction: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    x = _min_jerk(n)[:, None] * np.asarray(direction)[None, :] * rng.uniform(0.9, 1.1)
    return x + rng.normal(0.0, 0.002 * 0.1, x.shape)


def test_a_demonstration_that_starts_at_rest_measures_below_the_floor():
    rng = np.random.default_rng(0)
    demos = [_reach(int(rng.integers(90, 130)), (0.1, 0.03), rng) for _ in range(10)]
    assert np.max(start_speeds(demos, DT)) < START_SPEED_MIN


@pytest.mark.parametrize("cut", [0.15, 0.2])
def test_a_demonstration_cut_under_way_measures_its_start_speed(cut):
    y = _reach(201, (0.1, 0.0), np.random.default_rng(1))
    piece = y[int(round(cut * 200)) :]
    measured = start_speeds([piece], DT)[0]
    # the share of the piece's own peak (the full movement's peak lies inside it)
    assert measured == pytest.approx(_min_jerk_speed(cut), abs=0.08)


def test_start_speeds_survive_the_document_round_trip():
    rng = np.random.default_rng(2)
    demos = [_reach(101, (0.1, 0.0), rng)[25:] for _ in range(4)]
    prim = engine.train_primitive(demos, DT, name="stroke")
    back = engine.Primitive.from_dict(prim.to_dict())
    np.testing.assert_array_equal(
        back.demonstrations.start_speeds, prim.demonstrations.start_speeds
    )
    assert prim.demonstrations.start_speed > START_SPEED_MIN


def test_a_document_without_start_speeds_loads_without_them():
    rng = np.random.default_rng(3)
    prim = engine.train_primitive([_reach(101, (0.1, 0.0), rng) for _ in range(3)], DT, name="a")
    doc = prim.to_dict()
    del doc["demonstrations"]["start_speeds"]
    back = engine.Primitive.from_dict(doc)
    assert back.demonstrations.start_speeds is None
    assert back.demonstrations.start_speed is None


def test_negative_start_speeds_are_refused():
    with pytest.raises(InvalidPrimitiveError, match="start_speeds"):
        Demonstrations(
            durations=np.array([1.0]),
            offsets=np.zeros((1, 2)),
            extents=np.array([1.0]),
            residual=np.zeros(2),
            repetitions=np.array([1]),
            start_speeds=np.array([-0.1]),
        )


def test_a_learned_primitive_keeps_no_start_speed():
    y = _reach(101, (0.1, 0.02), np.random.default_rng(4))[30:]
    prim = engine.learn_primitive(y, DT, name="new-1", key="new-1")
    assert prim.demonstrations.start_speeds is None


def _two_moves() -> np.ndarray:
    """A reach along x, 0.3 s still, a reach along y (positions, shape (n, 2))."""
    a = _min_jerk(101)
    x = np.concatenate([a, np.ones(30), np.ones(101)])
    y = np.concatenate([np.zeros(101), np.zeros(30), a])
    return np.column_stack([0.1 * x, 0.1 * y])


def _velocity(y: np.ndarray) -> np.ndarray:
    return np.gradient(y, DT, axis=0)


def test_a_cut_moves_forward_to_the_demonstrated_start_speed():
    y = _two_moves()
    cuts = [0, 120, y.shape[0] - 1]  # inside the still stretch
    out = follow_starts(cuts, [None, 0.3], [False, False], _velocity(y), DT)
    speed = np.linalg.norm(_velocity(y), axis=1)
    top = speed[120:].max()
    assert out[1] > 131  # past the start of the second reach
    assert speed[out[1]] >= 0.3 * top > speed[out[1] - 1]


@pytest.mark.parametrize(
    ("share", "same"),
    [(None, False), (START_SPEED_MIN / 2, False), (0.3, True)],
    ids=["unknown", "starts-at-rest", "same-primitive"],
)
def test_a_cut_stays(share, same):
    y = _two_moves()
    out = follow_starts([0, 120, y.shape[0] - 1], [None, share], [False, same], _velocity(y), DT)
    assert out[1] == 120


def test_a_cut_moves_at_most_the_reach():
    y = _two_moves()
    out = follow_starts(
        [0, 60, y.shape[0] - 1], [None, 0.9], [False, False], _velocity(y), DT, reach=0.2
    )
    assert 60 <= out[1] <= 80


def test_a_phase_labelled_under_way_is_cut_where_its_demonstrations_start():
    """The failure mode of the carrot task: the person labelling a phase starts it once
    the movement is under way (here at 25 % of its duration), not at the pause before
    it; the library's demonstrations are cut that way, and so should the recording be."""
    rng = np.random.default_rng(5)
    lead = 0.25

    def move_a(n):
        return _reach(n, (0.08, 0.02), rng)

    def move_b(n):
        return _reach(n, (-0.02, 0.08), rng)

    library = [
        engine.train_primitive(
            [move_a(int(rng.integers(90, 120))) for _ in range(8)], DT, name="A"
        ),
        engine.train_primitive(
            [
                m[int(round(lead * (m.shape[0] - 1))) :]
                for m in (move_b(int(rng.integers(90, 120))) for _ in range(8))
            ],
            DT,
            name="B",
        ),
    ]
    a, b = move_a(105), move_b(111)
    rest = np.repeat(a[-1:], 30, axis=0)
    y = np.vstack([a, rest, a[-1] + b[1:]])
    labelled = a.shape[0] + rest.shape[0] - 1 + int(round(lead * 110))
    result = engine.segment(y, DT, library, engine.SegmentOptions(learn=False))
    assert [s.primitive_name for s in result.segments] == ["A", "B"]
    assert abs(result.segments[1].start - labelled) * DT <= 0.1
