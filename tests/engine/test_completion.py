"""Section 4: completing an unmatched piece to rest, learning it, and its evidence."""

from __future__ import annotations

import numpy as np
import pytest

from engine.kinematics import smoothed_velocity
from engine.primitives.completion import (
    COVERAGE,
    DEFAULT_NOISE,
    complete_trajectory,
    learn_primitive,
    piece_evidence,
)
from engine.primitives.rollout import rollout
from fixtures import drawing

DT = drawing.DT
NAMES = ("semicircle-up", "line", "squiggle-h")


def _piece(held_out_instances, name: str) -> np.ndarray:
    """The first 95 % of a held-out instance: a movement cut shortly before its end."""
    full = held_out_instances[name][0]
    h = int(0.95 * (full.shape[0] - 1)) + 1
    return full[:h]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("coverage", [0.8, COVERAGE])
def test_completion_keeps_the_observed_part_and_its_duration(held_out_instances, name, coverage):
    """The observed samples are unchanged; the duration is (h - 1) dt / coverage (+- dt/2)."""
    y = _piece(held_out_instances, name)
    c = complete_trajectory(y, DT, coverage=coverage)
    h = y.shape[0]
    assert c.n_observed == h
    np.testing.assert_array_equal(c.positions[:h], y)
    assert c.duration == pytest.approx((h - 1) * DT / coverage, abs=DT / 2)
    assert c.positions.shape[0] == int(round(c.duration / DT)) + 1


@pytest.mark.parametrize("name", NAMES)
def test_completion_comes_to_rest(held_out_instances, name):
    """With coverage 0.8 (20-25 tail samples) the last finite-difference velocity is below
    0.5 % of the peak speed and the last acceleration below 3 % of the peak acceleration."""
    y = _piece(held_out_instances, name)
    p = complete_trajectory(y, DT, coverage=0.8).positions
    v = np.diff(p, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    assert np.abs(v[-1]).max() < 5e-3 * np.abs(v).max()
    assert np.abs(a[-1]).max() < 3e-2 * np.abs(a).max()


def test_completion_continues_the_velocity_at_the_cut(held_out_instances):
    """The first tail step moves at the piece's smoothed end velocity (2 % of peak speed)."""
    y = _piece(held_out_instances, "line")
    p = complete_trajectory(y, DT, coverage=0.8).positions
    h = y.shape[0]
    v_obs = smoothed_velocity(y, DT)[-1]
    v_tail = (p[h] - p[h - 1]) / DT
    peak = np.abs(np.diff(y, axis=0) / DT).max()
    assert np.abs(v_tail - v_obs).max() < 0.02 * peak


def test_full_coverage_returns_the_piece_unchanged(held_out_instances):
    """coverage = 1 adds no tail."""
    y = _piece(held_out_instances, "line")
    c = complete_trajectory(y, DT, coverage=1.0)
    np.testing.assert_array_equal(c.positions, y)
    assert c.duration == pytest.approx((y.shape[0] - 1) * DT)


@pytest.mark.parametrize("name", NAMES)
def test_learned_primitive_reproduces_the_observed_piece(held_out_instances, name):
    """Its rollout from its start to its goal stays within 3 % RMS of the piece's extent."""
    y = _piece(held_out_instances, name)
    prim = learn_primitive(y, DT, name="new-1", key="new-1")
    assert prim.origin == "learned" and prim.key == "new-1"
    np.testing.assert_array_equal(prim.template, y)
    np.testing.assert_allclose(prim.noise, DEFAULT_NOISE)
    r = rollout(prim, start=prim.start, goal=prim.goal, duration=prim.duration, dt=DT)
    h = y.shape[0]
    rms = np.sqrt(np.mean((r[:h] - y) ** 2))
    assert rms < 0.03 * np.ptp(y, axis=0).max()


def test_learned_primitive_borrows_the_given_noise(held_out_instances):
    """The noise passed in (the library's median) becomes the primitive's noise."""
    y = _piece(held_out_instances, "line")
    prim = learn_primitive(y, DT, name="n", key="n", noise=np.array([2e-3, 4e-3]))
    np.testing.assert_array_equal(prim.noise, [2e-3, 4e-3])


@pytest.mark.parametrize("name", NAMES)
def test_piece_evidence_is_finite_and_unit_invariant(held_out_instances, name):
    """The per-sample evidence is finite and the same in metres and millimetres (rtol 1e-9)."""
    y = _piece(held_out_instances, name)
    ev_m = piece_evidence(y, DT)
    assert np.isfinite(ev_m)
    assert piece_evidence(1000 * y, DT) == pytest.approx(ev_m, rel=1e-9)
    assert piece_evidence(y + np.array([0.5, -2.0]), DT) == pytest.approx(ev_m, rel=1e-9)


def test_piece_evidence_prefers_a_whole_movement_to_half_of_two(held_out_instances):
    """A cut at a movement's end has higher evidence than one in the middle of the next."""
    a = held_out_instances["semicircle-up"][0]
    b = held_out_instances["squiggle-v"][0]
    joined = np.vstack([a, a[-1] + b[1:] - b[0]])
    at_end = piece_evidence(joined[: a.shape[0]], DT)
    past_end = piece_evidence(joined[: a.shape[0] + b.shape[0] // 2], DT)
    assert at_end > past_end
