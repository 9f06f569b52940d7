"""Rhythmic primitives: training a limit cycle and scoring pieces against it."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.errors import InvalidTrajectoryError
from engine.matching import priors
from engine.matching.rhythmic import (
    AMPLITUDE_SPREAD,
    PHASES,
    fit_rhythmic_starts,
    period_grid,
    recording_sums,
    rhythmic_bank,
)
from engine.matching.scoring import EXTENT_FLOOR, START_WEIGHT, length_scale
from engine.primitives.rhythmic import demonstration_phases, fit_shape, shape

DT = 0.01


def _circles(period: float, cycles: float, *, phase: float = 0.0, radius: float = 0.1, seed=0):
    """A horizontal circle traced ``cycles`` times, with a little noise, shape (n, 3)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(cycles * period / DT)) + 1) * DT
    w = 2 * np.pi * t / period + phase
    y = np.column_stack([radius * np.cos(w), 0.6 * radius * np.sin(w), 0.01 * np.cos(2 * w)])
    return y + rng.normal(0.0, 1e-4, y.shape)


def test_circles_train_a_rhythmic_primitive_with_their_period():
    """Demonstrations of several cycles train a rhythmic primitive at their mean period."""
    demos = [
        _circles(1.0, 4.0, seed=0),
        _circles(1.1, 5.0, phase=1.0, seed=1),
        _circles(0.9, 6.0, seed=2),
    ]
    prim = engine.train_primitive(demos, DT, name="circle")
    assert prim.kind == "rhythmic"
    assert prim.duration == pytest.approx(1.0, rel=0.05)
    assert list(prim.demonstrations.repetitions) == [4, 5, 6]
    assert np.all(prim.demonstrations.residual < 0.05)


def test_a_single_movement_stays_discrete():
    """A reach that does not repeat trains a discrete primitive."""
    t = np.linspace(0, 1, 101)[:, None]
    demos = [np.hstack([t**2 * (3 - 2 * t) * s, 0.5 * t * s]) for s in (1.0, 1.1, 0.9)]
    assert engine.train_primitive(demos, DT, name="reach").kind == "discrete"


def test_forcing_rhythmic_on_a_single_movement_is_refused():
    """kind="rhythmic" on demonstrations that repeat nothing raises InvalidTrajectoryError."""
    t = np.linspace(0, 1, 101)[:, None]
    with pytest.raises(InvalidTrajectoryError):
        engine.train_primitive([np.hstack([t, t])] * 3, DT, name="x", kind="rhythmic")


def test_phases_advance_by_a_cycle_per_period():
    """The analytic-signal phase of a circle advances by 2 pi per period."""
    y = _circles(0.8, 5.0)
    (phi,) = demonstration_phases([y])
    cycles = (phi[-1] - phi[0]) / (2 * np.pi)
    assert cycles == pytest.approx(5.0, abs=0.15)


def test_the_fitted_shape_reproduces_the_cycle():
    """The limit cycle fitted to a circle traces it (to a small fraction of its size)."""
    y = _circles(1.0, 6.0)
    fit = fit_shape([y], DT)
    phi = fit.phases[0]
    model = fit.centres[0] + shape(fit.weights, np.mod(phi, 2 * np.pi))
    inner = slice(60, -60)
    assert np.sqrt(np.mean((model[inner] - y[inner]) ** 2)) < 0.01


def _reference_scores(prim, bank, y, a, lengths, scale, cost):
    """Best score per length by brute force: every row, least squares in numpy."""
    n_dof = y.shape[1]
    out = []
    for h in lengths:
        piece = y[a : a + h] - y[a]
        best = -np.inf
        for r in range(bank.cum_s.shape[0]):
            if cost[r] == np.inf or h - 1 < bank.lo[r]:
                continue
            s_r = np.diff(np.concatenate([np.zeros((1, n_dof)), bank.cum_s[r, :h]]), axis=0)
            ext = max(np.ptp(y[a : a + h], axis=0).max(), EXTENT_FLOOR * scale)
            total = chi = za = 0.0
            for d in range(n_dof):
                x = np.column_stack([np.ones(h), s_r[:, d]])
                x = np.vstack([x, np.sqrt(START_WEIGHT) * np.array([1.0, bank.s0[r, d]])])
                t = np.concatenate([piece[:, d], [0.0]])
                theta, *_ = np.linalg.lstsq(x, t, rcond=None)
                sse = float(np.sum((x @ theta - t) ** 2))
                var = prim.noise[d] * ext**2
                chi += sse / (h * var)
                total += np.log(2 * np.pi * var / scale**2)
                za += ((theta[1] - 1.0) / AMPLITUDE_SPREAD) ** 2
            pen = (cost[r] + 0.5 * priors.OFFSET_WEIGHT * za / n_dof) / ((h - 1) * DT)
            best = max(best, -0.5 * (total + chi) / n_dof - pen)
        out.append(best)
    return np.array(out)


def test_compiled_scores_equal_a_brute_force_least_squares():
    """The harmonic-sum kernel gives the score of a plain per-row least-squares fit."""
    demos = [_circles(1.0, 5.0, seed=s) for s in range(3)]
    prim = engine.train_primitive(demos, DT, name="circle")
    y = np.vstack([np.zeros((30, 3)), _circles(1.05, 3.0, phase=0.7, seed=5)])
    periods = period_grid(0.9, 1.2)
    bank = rhythmic_bank(prim, periods, 400, DT)
    cost = np.zeros(periods.shape[0] * PHASES)
    scale = length_scale(y, DT)
    lengths = np.array([120, 200, 280])
    (fits,) = fit_rhythmic_starts(
        bank,
        y,
        recording_sums(y, periods, DT),
        [30],
        [lengths],
        scale,
        noise=prim.noise,
        row_cost=cost,
        start_weight=START_WEIGHT,
    )
    want = _reference_scores(prim, bank, y, 30, lengths, scale, cost)
    np.testing.assert_allclose(fits.score[0], want, rtol=1e-7, atol=1e-9)


def test_a_circle_of_any_length_is_one_piece_of_the_rhythmic_primitive():
    """A recording of rest, a reach and 7 circles comes back as one run of the circle."""
    t = np.linspace(0, 1, 121)[:, None]
    reach = [
        np.hstack([0.2 * (t**2 * (3 - 2 * t)) * s, 0.1 * t * s, -0.1 * t * s])
        for s in (1, 1.1, 0.95)
    ]
    circles = [_circles(1.0, k, seed=int(k)) for k in (3.0, 4.0, 5.0)]
    lib = [
        engine.train_primitive(reach, DT, name="reach"),
        engine.train_primitive(circles, DT, name="circle"),
    ]
    y = np.vstack(
        [reach[0], reach[0][-1] + _circles(1.0, 7.0, seed=9) - _circles(1.0, 7.0, seed=9)[0]]
    )
    r = engine.segment(y, DT, lib, engine.SegmentOptions(learn=False))
    names = [run.primitive_name for run in r.runs]
    assert names == ["reach", "circle"], [(s.primitive_name, s.t_end) for s in r.segments]
    assert r.runs[1].t_end - r.runs[1].t_start > 6.0
