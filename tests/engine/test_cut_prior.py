"""The speed prior on cuts (engine.segmentation.cut_prior) and what it changes in a segmentation."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.segmentation import cut_prior
from engine.segmentation.cut_prior import (
    PAUSE_RATIO,
    cut_costs,
    movement_interior,
    pause_weight,
    snap_to_dips,
    speed_ratio,
)
from fixtures import kitchen

DT = 0.01


def _reaches(n_moves: int, pause: float) -> np.ndarray:
    """Minimum-jerk reaches of 1 s along x, ``pause`` seconds of rest between them."""
    s = np.linspace(0.0, 1.0, 101)
    step = 10 * s**3 - 15 * s**4 + 6 * s**5
    parts, at = [], 0.0
    for _ in range(n_moves):
        parts.append(at + step)
        at += 1.0
        parts.append(np.full(int(round(pause / DT)), at))
    x = np.concatenate(parts)
    return np.column_stack([x, np.zeros_like(x)])


def _velocity(y: np.ndarray) -> np.ndarray:
    return np.gradient(y, DT, axis=0)


def test_ratio_is_zero_at_a_stop_and_one_at_a_speed_peak():
    y = _reaches(2, 0.2)
    nodes = np.array([100, 50])  # the first reach's end (a stop), its middle (the peak)
    r = speed_ratio(_velocity(y), nodes, DT)
    assert r[0] < 0.01
    assert r[1] == pytest.approx(1.0)


def test_ratio_does_not_depend_on_the_unit():
    y = _reaches(3, 0.2)
    nodes = np.arange(0, y.shape[0], 7)
    r_m = speed_ratio(_velocity(y), nodes, DT)
    r_mm = speed_ratio(_velocity(1000.0 * y), nodes, DT)
    np.testing.assert_allclose(r_m, r_mm, rtol=1e-12)


def test_a_recording_that_never_moves_has_ratio_zero():
    y = np.zeros((200, 2))
    assert np.all(speed_ratio(_velocity(y), np.array([0, 50, 199]), DT) == 0.0)


def test_weight_is_stops_per_expected_movement_capped_at_one():
    ratio = np.array([0.01, 0.5, 0.02, 0.9])  # two stops
    assert pause_weight(ratio, 4.0) == pytest.approx(0.5)
    assert pause_weight(ratio, 1.0) == 1.0
    assert pause_weight(np.array([0.5, 0.9]), 3.0) == 0.0
    assert pause_weight(np.array([PAUSE_RATIO]), 1.0) == 0.0  # strictly below counts


def test_costs_are_zero_at_the_ends_and_grow_with_speed():
    y = _reaches(3, 0.2)  # reaches at samples 0-100, 121-221, 242-342, rest between
    nodes = np.array([0, 50, 110, 230, 292, y.shape[0] - 1])
    # two stops among the inner nodes, two movements expected: full weight
    c = cut_costs(_velocity(y), nodes, DT, mean_duration=(y.shape[0] - 1) * DT / 2)
    assert c[0] == 0.0 and c[-1] == 0.0
    assert c[1] > 0.9 * cut_prior.CUT_COST and c[4] > 0.9 * cut_prior.CUT_COST  # mid-reach
    assert c[2] < 0.01 * cut_prior.CUT_COST  # at rest between reaches
    # the same nodes where four movements are expected: half the weight
    half = cut_costs(_velocity(y), nodes, DT, mean_duration=(y.shape[0] - 1) * DT / 4)
    np.testing.assert_allclose(half, c / 2)


def test_a_recording_without_stops_pays_nothing():
    """Blended movements that never slow down: speed says nothing about the cuts."""
    t = np.arange(0, 4.0, DT)
    y = np.column_stack([t + 0.1 * np.sin(3 * t), 0.2 * np.cos(2 * t)])
    nodes = np.array([0, 80, 160, 240, t.shape[0] - 1])
    assert np.all(cut_costs(_velocity(y), nodes, DT, mean_duration=1.0) == 0.0)


def test_cost_zero_turns_the_prior_off():
    y = _reaches(3, 0.2)
    nodes = np.array([0, 50, 100, y.shape[0] - 1])
    assert np.all(cut_costs(_velocity(y), nodes, DT, 1.0, cost=0.0) == 0.0)


@pytest.fixture(scope="module")
def coffee():
    demos, dt = kitchen.library_demonstrations(0)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    return [p for p in library if p.name != "B"], kitchen.coffee_sequence(0, "paper")


def _labels_of_b(result, seq) -> list[str]:
    b = seq.boundaries
    out = []
    for i, lab in enumerate(seq.labels):
        if lab == "B":
            ov = [max(0, min(b[i + 1], s.end) - max(b[i], s.start)) for s in result.segments]
            out.append(result.segments[int(np.argmax(ov))].primitive_key)
    return out


def test_missing_primitive_is_learned_once_not_in_halves(coffee):
    """Coffee task (seed 0, paper-style) without B: B is learned whole, once.

    B's first half swings like E; without the prior the search cut B at its speed peak
    into E and a new piece, and learned B as two halves.
    """
    library, seq = coffee
    r = engine.segment(seq.positions, seq.dt, library, engine.SegmentOptions(learn=True))
    assert len(r.learned) == 1
    assert _labels_of_b(r, seq) == [r.learned[0].key] * 3
    assert len(r.segments) == len(seq.labels)


def test_cut_moves_to_a_speed_dip_near_its_node():
    y = _reaches(2, 0.0)  # two reaches end to end: the speed is 0 at sample 100
    v = _velocity(y)
    out = snap_to_dips([0, 108, y.shape[0] - 1], [0, 110, y.shape[0] - 1], v, DT)
    assert abs(out[1] - 100) <= 1
    assert out[0] == 0 and out[-1] == y.shape[0] - 1


def test_cut_stays_where_the_speed_does_not_dip():
    """Constant speed near the node: the slowest sample is no dip, the cut stays."""
    t = np.arange(0, 3.0, DT)
    y = np.column_stack([t, 0.05 * np.sin(2 * t)])
    v = _velocity(y)
    assert snap_to_dips([0, 150, 299], [0, 150, 299], v, DT) == [0, 150, 299]


def test_cut_moves_to_a_stop_beyond_the_dip_radius():
    """Two reaches end to end stop at sample 100: a node 0.25 s into the second reach,
    out of the dip radius, still has its cut moved to the stop."""
    y = _reaches(2, 0.0)
    v = _velocity(y)
    assert cut_prior.STOP_RADIUS is not None and cut_prior.STOP_RADIUS >= 0.25
    out = snap_to_dips([0, 125, y.shape[0] - 1], [0, 125, y.shape[0] - 1], v, DT)
    assert abs(out[1] - 100) <= 1


def test_without_the_stop_radius_a_stop_beyond_the_dip_radius_is_not_reached(monkeypatch):
    monkeypatch.setattr(cut_prior, "STOP_RADIUS", None)
    y = _reaches(2, 0.0)
    v = _velocity(y)
    out = snap_to_dips([0, 125, y.shape[0] - 1], [0, 125, y.shape[0] - 1], v, DT, radius=0.15)
    assert abs(out[1] - 100) > 5


def _there_and_back() -> np.ndarray:
    """One 2 s movement out and back along a line: it turns sharply at sample 100, where
    its speed touches 0 for an instant."""
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    x = 1.0 - np.abs(1.0 - t) ** 1.5
    return np.column_stack([x, 0.5 * x])


def test_a_momentary_stop_inside_a_fitted_movement_does_not_take_the_cut():
    """The turn of a there-and-back movement is a stop for a sample: where a fitted
    movement has its middle there, it is the movement's own reversal and the cut stays."""
    y = _there_and_back()
    v = _velocity(y)
    nodes = [0, 120, y.shape[0] - 1]
    assert abs(snap_to_dips(list(nodes), nodes, v, DT)[1] - 100) <= 1  # no fit: it moves
    interior = movement_interior([(0, y.shape[0] - 1, 0.0, 0.5)], y.shape[0], DT)
    assert snap_to_dips(list(nodes), nodes, v, DT, interior=interior)[1] == 120


def test_a_pause_inside_a_fitted_movement_still_takes_the_cut():
    """Two reaches with 0.1 s of rest between them: even where a fit calls the rest the
    middle of one movement, a pause that lasts is a boundary."""
    y = _reaches(2, 0.1)
    v = _velocity(y)
    nodes = [0, 130, y.shape[0] - 1]
    interior = np.ones(y.shape[0], dtype=bool)
    out = snap_to_dips(list(nodes), nodes, v, DT, interior=interior)
    assert 100 <= out[1] <= 111


def test_interior_is_the_middle_half_of_each_fitted_movement():
    """A 1 s movement fitted from its start over samples 0-100: phase 0.25-0.75 is its
    middle (samples 26-74); a piece without a duration marks nothing."""
    inside = movement_interior([(0, 100, 0.0, 1.0), (101, 150, 0.0, 0.0)], 151, DT)
    assert cut_prior.INTERIOR_EDGE == 0.25
    assert np.flatnonzero(inside).tolist() == list(range(26, 75))


def test_cut_stays_out_of_reach_of_a_far_dip():
    """A stop 0.5 s away from the node is beyond both radii: the cut does not jump."""
    y = _reaches(2, 0.0)
    v = _velocity(y)
    out = snap_to_dips([0, 150, y.shape[0] - 1], [0, 150, y.shape[0] - 1], v, DT, radius=0.15)
    assert out[1] != 100 and abs(out[1] - 150) <= 15
