"""Rhythmic primitives seen only under way explain no piece that starts or ends at rest."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.matching.matcher import LibraryMatcher
from engine.matching.under_way import refused, under_way
from engine.primitives.primitive import UNDER_WAY
from engine.primitives.training import end_speeds
from engine.segmentation import pipeline
from engine.segmentation.cut_prior import stopped_at
from engine.segmentation.search import SearchParams, new_level

DT = 0.01
PERIOD = 1.0


def _circles(cycles: float, *, phase: float = 0.0, seed: int = 0) -> np.ndarray:
    """A tilted circle traced ``cycles`` times from ``phase``, moving from its first
    sample to its last, shape (n, 3)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(cycles * PERIOD / DT)) + 1) * DT
    w = 2 * np.pi * t / PERIOD + phase
    y = np.column_stack([0.08 * np.cos(w), 0.06 * np.sin(w), 0.04 * np.cos(w)])
    return y + rng.normal(0.0, 2e-4, y.shape)


def _from_rest(cycles: float, *, seed: int = 0) -> np.ndarray:
    """The same circle entered from rest and left to rest (speed ramps over a cycle)."""
    n = int(round(cycles * PERIOD / DT)) + 1
    s = np.linspace(0.0, 1.0, n)
    ramp = np.clip(np.minimum(s, 1 - s) * cycles, 0.0, 1.0)
    ramp = ramp**2 * (3 - 2 * ramp)  # smooth start and stop of the phase's advance
    phase = 2 * np.pi * np.cumsum(ramp) * DT / PERIOD
    rng = np.random.default_rng(seed)
    y = np.column_stack([0.08 * np.cos(phase), 0.06 * np.sin(phase), 0.04 * np.cos(phase)])
    return y + rng.normal(0.0, 2e-4, y.shape)


@pytest.fixture(scope="module")
def wiping():
    """A rhythmic primitive of circles cut under way (the demonstrations start and end
    at full speed), as a person labels wiping between an approach and a retract."""
    demos = [_circles(k, phase=p, seed=i) for i, (k, p) in enumerate([(3, 0), (4, 1), (5, 2)])]
    return engine.train_primitive(demos, DT, name="wipe")


#: A sample inside the still stretch before the circles, and one inside the one after.
STILL_BEFORE, STILL_AFTER = 25, -26


def _still_then_circles() -> tuple[np.ndarray, int, int]:
    """0.5 s held still, 4 circles that start and stop abruptly, 0.5 s held still; the
    first and last samples well inside the circling."""
    c = _circles(4.0, seed=7)
    y = np.vstack([np.repeat(c[:1], 50, axis=0), c, np.repeat(c[-1:], 50, axis=0)])
    return y, 50 + 30, 50 + c.shape[0] - 31


def _matcher(y: np.ndarray, library) -> LibraryMatcher:
    return pipeline.library_matcher(y, DT, library, engine.SegmentOptions())


def test_a_demonstration_that_ends_at_speed_measures_its_end_speed(wiping):
    assert wiping.kind == "rhythmic"
    assert np.min(wiping.demonstrations.end_speeds) >= UNDER_WAY
    assert wiping.demonstrations.starts_under_way and wiping.demonstrations.ends_under_way
    assert under_way(wiping) == (True, True)
    reach = np.column_stack([np.linspace(0, 1, 101) ** 2 * (3 - 2 * np.linspace(0, 1, 101))] * 2)
    assert end_speeds([reach], DT)[0] < UNDER_WAY


def test_a_piece_from_rest_is_refused_to_circles_seen_only_under_way(wiping):
    y, inside_first, inside_last = _still_then_circles()
    m = _matcher(y, [wiping])
    ends = np.array([inside_last - 100, inside_last])
    from_rest = m.match(STILL_BEFORE, ends)
    assert not np.any(np.isfinite(from_rest.score))
    under = m.match(inside_first, ends)
    assert np.all(np.isfinite(under.score))
    to_rest = m.match(inside_first, np.array([y.shape[0] + STILL_AFTER]))
    assert not np.isfinite(to_rest.score[0, 0])
    # one primitive at a time, the same
    assert not np.any(np.isfinite(m.match_one(0, STILL_BEFORE, ends).score))
    assert np.all(np.isfinite(m.match_one(0, inside_first, ends).score))


def test_circles_demonstrated_from_rest_keep_pieces_that_start_at_rest():
    demos = [_from_rest(k, seed=i) for i, k in enumerate((3.0, 4.0, 5.0))]
    grating = engine.train_primitive(demos, DT, name="grate", kind="rhythmic")
    assert not grating.demonstrations.starts_under_way
    assert under_way(grating) == (False, False)
    circling = _from_rest(4.0, seed=9)
    y = np.vstack([np.repeat(circling[:1], 50, axis=0), circling])
    m = _matcher(y, [grating])
    assert np.isfinite(m.match(STILL_BEFORE, np.array([y.shape[0] - 1])).score[0, 0])


def test_a_discrete_primitive_cut_under_way_is_not_ruled():
    t = np.linspace(0.0, 1.0, 121)[:, None]
    reach = [np.hstack([0.2 * t**2 * (3 - 2 * t), 0.1 * t]) * s for s in (1.0, 1.1, 0.9)]
    cut = engine.train_primitive([r[30:] for r in reach], DT, name="B")
    assert cut.demonstrations.starts_under_way
    assert under_way(cut) == (False, False)


def test_a_piece_is_refused_where_it_is_slower_than_a_tenth_of_its_own_peak():
    speed = np.array([0.05, 1.0, 2.0, 0.1, 0.3, 1.0])
    ends = np.array([2, 3, 4])
    # from sample 0: 0.05 against a peak of 1 or 2, at rest; a start that is not ruled
    assert refused(True, False, speed, 0, ends).tolist() == [True, True, True]
    assert refused(False, False, speed, 0, ends).tolist() == [False, False, False]
    # from sample 1 (under way): the end at 0.1 of a peak of 2 is at rest, 0.3 is not
    assert refused(True, True, speed, 1, ends).tolist() == [False, True, False]
    assert refused(True, False, speed, 1, ends).tolist() == [False, False, False]


def test_a_new_piece_where_every_fit_is_refused_is_valued_at_the_refused_level(wiping):
    y, _, inside_last = _still_then_circles()
    m = _matcher(y, [wiping])
    ends = np.array([inside_last])
    pm = m.match(STILL_BEFORE, ends)
    assert not np.isfinite(pm.score[0, 0])
    params = SearchParams(dt=DT, min_len=30, max_len=y.shape[0])
    level = new_level(m, pm, STILL_BEFORE, ends, params)
    assert np.isfinite(pm.level[0, 0])
    assert level[0] == pytest.approx(pm.level[0, 0] + params.threshold * (m.calibration[0] - 1))


def test_end_speeds_survive_the_document_round_trip_and_older_documents_load(wiping):
    back = engine.Primitive.from_dict(wiping.to_dict())
    np.testing.assert_array_equal(back.demonstrations.end_speeds, wiping.demonstrations.end_speeds)
    doc = wiping.to_dict()
    del doc["demonstrations"]["end_speeds"]
    old = engine.Primitive.from_dict(doc)
    assert old.demonstrations.end_speeds is None and old.demonstrations.end_speed is None
    assert under_way(old) == (True, False)


def test_a_learned_primitive_keeps_no_end_speed():
    y = _circles(1.0)[10:]
    prim = engine.learn_primitive(y, DT, name="new-1", key="new-1")
    assert prim.demonstrations.end_speeds is None


def test_the_scale_of_the_recording_does_not_change_the_rule(wiping):
    y, inside_first, inside_last = _still_then_circles()
    m = _matcher(10.0 * y, [wiping])
    assert not np.isfinite(m.match(STILL_BEFORE, np.array([inside_last])).score[0, 0])
    assert np.isfinite(m.match(inside_first, np.array([inside_last])).score[0, 0])


def test_a_slow_end_is_at_rest_though_the_local_speed_ratio_calls_it_moving(wiping):
    """Circles that slow down to 3 % of their speed over 1.5 s, as a retract decelerates:
    the last sample moves at more than a tenth of the speed within 0.3 s of it (no
    full stop by the local ratio), but at far less than a tenth of the piece's peak."""
    n = 601
    rate = np.concatenate([np.ones(n - 150), np.linspace(1.0, 0.03, 150)])
    phase = 2 * np.pi * np.cumsum(rate) * DT / PERIOD
    y = np.column_stack([0.08 * np.cos(phase), 0.06 * np.sin(phase), 0.04 * np.cos(phase)])
    m = _matcher(y, [wiping])
    last = np.array([n - 1])
    assert not stopped_at(m.velocity, last, DT)[0]
    assert not np.isfinite(m.match(100, last).score[0, 0])
    assert np.isfinite(m.match(100, np.array([n - 200])).score[0, 0])
