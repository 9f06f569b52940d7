"""Priors of a match from the demonstrations, and the window of a run."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.matching import priors
from engine.matching.priors import duration_costs, match_prior, offset_costs
from engine.segmentation.result import DEFAULT_WINDOW
from engine.segmentation.window import candidate_smoothing, segment_window
from fixtures import drawing

DT = 0.01


def _reaches(sign: float, durations=(0.9, 1.0, 1.1)) -> list[np.ndarray]:
    """Minimum-jerk reaches along x (and a little y), of the given sign and durations."""
    out = []
    for d in durations:
        s = np.linspace(0.0, 1.0, int(round(d / DT)) + 1)[:, None]
        p = s**3 * (10 - 15 * s + 6 * s**2)
        out.append(np.hstack([sign * 0.2 * p, 0.05 * p]))
    return out


def test_a_mirrored_movement_is_taken_for_its_own_primitive():
    """Reach and return are mirror images: each is recognised as its own primitive."""
    lib = [
        engine.train_primitive(_reaches(+1.0), DT, name="out"),
        engine.train_primitive(_reaches(-1.0), DT, name="back"),
    ]
    for sign, name in ((+1.0, "out"), (-1.0, "back")):
        y = _reaches(sign, (1.05,))[0]
        found = engine.recognise(y, DT, lib)
        assert found is not None and lib[found.index].name == name


def test_mirroring_costs_more_than_a_demonstrated_offset():
    """The goal-offset prior charges a sign flip, not an offset like the demonstrated ones."""
    prim = engine.train_primitive(_reaches(+1.0), DT, name="out")
    prior = match_prior(prim)
    theta = np.zeros((2, 2, 3))
    theta[0, :, 0] = [0.2, 0.05]  # as demonstrated
    theta[1, :, 0] = [-0.2, 0.05]  # x mirrored
    cost = offset_costs(prior, theta, np.array([0.2, 0.2]))
    assert cost[0] < 0.1 * priors.OFFSET_WEIGHT < cost[1]


def test_durations_beyond_the_limit_are_not_fitted():
    """The duration prior is infinite beyond DURATION_LIMIT spreads, finite inside."""
    prim = engine.train_primitive(_reaches(+1.0), DT, name="out")
    prior = match_prior(prim)
    lo, hi = prior.duration_range()
    cost = duration_costs(prior, 1.0 / np.array([lo * 0.9, 1.0, hi * 1.1]))
    assert np.isinf(cost[0]) and np.isfinite(cost[1]) and np.isinf(cost[2])
    assert lo < 1.0 < hi


def test_a_primitive_without_demonstrations_gets_the_single_spread():
    """An old document (no demonstrations) still has priors, around its nominal values."""
    prim = engine.train_primitive(_reaches(+1.0), DT, name="out")
    doc = prim.to_dict()
    del doc["demonstrations"]
    old = engine.Primitive.from_dict(doc)
    assert old.demonstrations is None
    prior = match_prior(old)
    assert prior.duration_spread == priors.DURATION_SPREAD_SINGLE
    assert prior.log_duration == pytest.approx(np.log(old.duration))
    assert engine.recognise(_reaches(+1.0, (1.0,))[0], DT, [old]) is not None


def test_the_window_follows_the_library():
    """A library of slow movements widens the window, one of quick ones narrows it (to the
    paper's 3 s at most when learning); an empty one keeps the default."""
    slow = engine.train_primitive(_reaches(+1.0, (3.6, 4.0, 4.4)), DT, name="slow")
    fast = engine.train_primitive(_reaches(+1.0, (0.45, 0.5, 0.55)), DT, name="fast")
    opts = engine.SegmentOptions(learn=False)
    w_slow, w_fast = segment_window([slow], opts), segment_window([fast], opts)
    assert w_slow.longest > 6.0 and w_fast.longest < 1.5
    assert w_fast.shortest < 0.3
    # with learning on a new movement may still last as long as the paper's 3 s
    assert segment_window([fast], engine.SegmentOptions()).longest == DEFAULT_WINDOW[1]
    empty = segment_window([], opts)
    assert (empty.shortest, empty.longest) == DEFAULT_WINDOW
    assert candidate_smoothing([slow], opts) > candidate_smoothing([fast], opts)


def test_given_bounds_override_the_library_window():
    """min_duration and max_duration replace the library's bounds; a crossed pair fails."""
    prim = engine.train_primitive(_reaches(+1.0), DT, name="out")
    w = segment_window([prim], engine.SegmentOptions(min_duration=0.5, max_duration=2.5))
    assert (w.shortest, w.longest) == (0.5, 2.5)
    with pytest.raises(engine.EngineError, match="max_duration"):
        segment_window([prim], engine.SegmentOptions(max_duration=0.01))


def test_a_long_movement_is_one_segment_at_its_own_scale():
    """A library of 4 s movements segments a chain of them whole (beyond the paper's 3 s)."""
    slow = [np.repeat(d, 1, axis=0) for d in _reaches(+1.0, (3.6, 4.0, 4.4))]
    lib = [engine.train_primitive(slow, DT, name="slow")]
    y = np.vstack([slow[1], slow[1][-1] + slow[0][1:]])
    r = engine.segment(y, DT, lib, engine.SegmentOptions(learn=False))
    assert [s.primitive_name for s in r.segments] == ["slow", "slow"]
    assert abs(r.segments[0].end - slow[1].shape[0]) < 0.2 / DT


def test_table2_window_stays_near_the_papers():
    """For the drawing library the window stays about the paper's 0.3-3 s."""
    demos, dt = drawing.library_demonstrations(0)
    lib = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    w = segment_window(lib, engine.SegmentOptions())
    assert 0.2 < w.shortest < 0.35 and 2.8 < w.longest < 4.0
