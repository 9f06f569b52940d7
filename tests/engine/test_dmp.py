"""DMP basis, weight fitting, ZOH rollout, time invariance and spatial scaling.

Of :mod:`engine.primitives.dmp`.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from engine.errors import InvalidTrajectoryError
from engine.primitives import dmp

DT = 0.01


def _min_jerk(n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def _reaching(p0, g, n: int = 101) -> np.ndarray:
    """Minimum-jerk reach from ``p0`` to ``g`` in ``n`` samples, shape (n, n_dof)."""
    p0, g = np.asarray(p0, float), np.asarray(g, float)
    return p0 + np.outer(_min_jerk(n), g - p0)


def _extent(y: np.ndarray) -> float:
    return float(np.ptp(y, axis=0).max())


def _roll(fit: dmp.DMPFit, start, goal, duration: float, dt: float = DT, **kw) -> np.ndarray:
    return dmp.rollout(
        fit.weights,
        fit.delta_g,
        fit.scaled,
        start=np.asarray(start, float),
        goal=np.asarray(goal, float),
        duration=duration,
        dt=dt,
        **kw,
    )


@pytest.mark.parametrize("n_basis", [2, 7, 20])
def test_basis_activations_shape_and_sum_to_phase(n_basis):
    """Each row of the normalised basis is non-negative and sums to the phase value x."""
    x = dmp.phase(np.linspace(0.0, 1.0, 57))
    act = dmp.basis_activations(x, n_basis)
    assert act.shape == (57, n_basis)
    assert np.all(act >= 0)
    np.testing.assert_allclose(act.sum(axis=1), x, rtol=1e-12)


def test_basis_centres_equally_spaced_in_time_and_cross_at_half():
    """Centres sit at exp(-alpha_x t_i) for equally spaced t_i; neighbours cross at 0.5."""
    c = dmp.basis_centers(10)
    np.testing.assert_allclose(c, np.exp(-dmp.ALPHA_X * np.arange(10) / 9), rtol=1e-14)
    h = dmp.basis_widths(c)
    mid = 0.5 * (c[:-1] + c[1:])
    np.testing.assert_allclose(np.exp(-h[:-1] * (mid - c[:-1]) ** 2), 0.5, rtol=1e-12)
    np.testing.assert_allclose(np.exp(-h[:-1] * (mid - c[1:]) ** 2), 0.5, rtol=1e-12)


def test_phase_falls_to_one_percent_at_the_end():
    """The canonical system starts at 1 and reaches 0.01 at t = T."""
    np.testing.assert_allclose(dmp.phase(np.array([0.0, 1.0])), [1.0, 0.01], rtol=1e-12)


def test_fit_and_rollout_reproduce_min_jerk_demonstration():
    """A rollout of weights fitted to a 2-DOF minimum-jerk reach stays within 2 % of its extent."""
    y = _reaching([0.1, -0.2], [0.5, 0.3])
    fit = dmp.fit_weights([y], DT)
    assert fit.scaled.tolist() == [True, True]
    np.testing.assert_allclose(fit.delta_g, y[-1] - y[0], rtol=1e-14)
    assert fit.duration == pytest.approx(1.0)
    r = _roll(fit, y[0], y[-1], fit.duration)
    assert r.shape == y.shape
    assert np.abs(r - y).max() < 0.02 * _extent(y)


def test_rollout_at_twice_the_duration_keeps_the_shape_in_time():
    """At duration 2T (same dt) every second sample matches the rollout at T within 1 %."""
    y = _reaching([0.0, 0.0], [0.4, -0.1])
    fit = dmp.fit_weights([y], DT)
    r1 = _roll(fit, y[0], y[-1], 1.0)
    r2 = _roll(fit, y[0], y[-1], 2.0)
    assert r2.shape == (201, 2)
    assert np.abs(r2[::2] - r1).max() < 0.01 * _extent(y)


def test_rollout_depends_on_duration_only_through_tau_dt():
    """Duration 2T sampled at 2 dt is the rollout at T sampled at dt, to rounding."""
    y = _reaching([0.0, 0.0], [0.4, -0.1])
    fit = dmp.fit_weights([y], DT)
    np.testing.assert_allclose(
        _roll(fit, y[0], y[-1], 2.0, dt=2 * DT), _roll(fit, y[0], y[-1], 1.0), atol=1e-12
    )


def test_goal_twice_as_far_doubles_a_scaled_dof():
    """With s = (g - p0) / delta_g a goal twice as far scales the whole displacement by 2."""
    y = _reaching([0.1, -0.2], [0.5, 0.3])
    fit = dmp.fit_weights([y], DT)
    p0 = y[0]
    r1 = _roll(fit, p0, y[-1], 1.0)
    r2 = _roll(fit, p0, p0 + 2 * (y[-1] - p0), 1.0)
    np.testing.assert_allclose(r2 - p0, 2 * (r1 - p0), rtol=1e-10, atol=1e-12)


def _bump_demo() -> np.ndarray:
    """x reaches 0.3 m; y leaves 0.2 m by a 5 cm bump and comes back to where it started."""
    t = np.linspace(0.0, 1.0, 101)
    return np.stack([0.3 * _min_jerk(101), 0.2 + 0.05 * np.sin(np.pi * t) ** 2], axis=1)


def test_dof_that_returns_to_its_start_is_unscaled():
    """A DOF with g == p0 is marked unscaled, the travelling DOF stays scaled."""
    fit = dmp.fit_weights([_bump_demo()], DT)
    assert fit.scaled.tolist() == [True, False]
    np.testing.assert_array_equal(dmp.scaled_dofs(_bump_demo()), [True, False])


def test_unscaled_dof_keeps_its_shape_and_is_translated():
    """The rollout of an unscaled DOF reproduces the bump; a moved start and goal translate it."""
    y = _bump_demo()
    fit = dmp.fit_weights([y], DT)
    r = _roll(fit, y[0], y[-1], 1.0)
    assert np.abs(r[:, 1] - y[:, 1]).max() < 0.05 * np.ptp(y[:, 1])
    shift = np.array([0.0, -1.5])
    moved = _roll(fit, y[0] + shift, y[-1] + shift, 1.0)
    np.testing.assert_allclose(moved[:, 1], r[:, 1] + shift[1], atol=1e-12)
    np.testing.assert_allclose(moved[:, 0], r[:, 0], atol=1e-12)


def test_start_velocity_changes_only_the_beginning():
    """A start velocity moves the first samples; the rollout still ends at the goal."""
    y = _reaching([0.0, 0.0], [0.4, -0.1])
    fit = dmp.fit_weights([y], DT)
    r0 = _roll(fit, y[0], y[-1], 1.0, n_steps=301)
    rv = _roll(fit, y[0], y[-1], 1.0, n_steps=301, start_velocity=np.array([0.5, 0.5]))
    assert np.abs(rv[5] - r0[5]).max() > 1e-3
    np.testing.assert_allclose(rv[-1], y[-1], atol=1e-3 * _extent(y))


def _continuous(tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time (A, B) of the state (z, p): s' = A s + B u."""
    a = tau * np.array([[-dmp.ALPHA_Z, -dmp.ALPHA_Z * dmp.BETA_Z], [1.0, 0.0]])
    return a, np.array([tau, 0.0])


@pytest.mark.parametrize(("tau", "dt"), [(1.0, 0.01), (0.4, 0.005), (2.5, 0.02)])
def test_zoh_transition_against_expm(tau, dt):
    """Phi = expm(A dt) and gamma = A^-1 (Phi - I) B for the continuous system."""
    phi, gamma = dmp.zoh_transition(tau, dt)
    a, b = _continuous(tau)
    ref_phi = expm(a * dt)
    np.testing.assert_allclose(phi, ref_phi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(gamma, np.linalg.solve(a, (ref_phi - np.eye(2)) @ b), rtol=1e-10)


@pytest.mark.parametrize(("tau", "dt"), [(1.0, 0.01), (2.5, 0.02)])
def test_zoh_transition_against_fine_integration(tau, dt):
    """Phi and gamma match a tight-tolerance ODE integration over one step (rtol 1e-8)."""
    phi, gamma = dmp.zoh_transition(tau, dt)
    a, b = _continuous(tau)

    def free(_t, s):
        return a @ s

    def forced(_t, s):
        return a @ s + b

    for j in range(2):
        e = np.eye(2)[j]
        sol = solve_ivp(free, (0.0, dt), e, method="DOP853", rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(phi[:, j], sol.y[:, -1], rtol=1e-8, atol=1e-12)
    sol = solve_ivp(forced, (0.0, dt), np.zeros(2), method="DOP853", rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(gamma, sol.y[:, -1], rtol=1e-8, atol=1e-14)


def test_rollout_matches_an_exact_integration_of_the_held_input():
    """The rollout equals integrating eq. 1 between samples with the input held (ZOH)."""
    y = _reaching([0.0, 0.0], [0.4, -0.1], n=41)
    fit = dmp.fit_weights([y], DT)
    duration = 0.4
    r = _roll(fit, y[0], y[-1], duration)
    tau = 1.0 / duration
    a, b = _continuous(tau)
    x = dmp.phase(np.arange(41) * DT * tau)
    f = dmp.forcing(x, fit.weights)
    for d in range(2):
        s = np.array([0.0, y[0, d]])
        u = dmp.ALPHA_Z * dmp.BETA_Z * y[-1, d] + f[:, d]  # s = 1: goal equals demo goal
        for k in range(1, 41):
            uk = u[k - 1]
            sol = solve_ivp(
                lambda _t, st, uk=uk: a @ st + b * uk,
                (0.0, DT),
                s,
                method="DOP853",
                rtol=1e-12,
                atol=1e-14,
            )
            s = sol.y[:, -1]
            assert s[1] == pytest.approx(r[k, d], abs=1e-9)


def test_fit_weights_rejects_bad_demonstrations():
    """Empty lists, mixed DOF, too few samples and NaN raise InvalidTrajectoryError."""
    good = _reaching([0.0, 0.0], [1.0, 1.0], n=20)
    with pytest.raises(InvalidTrajectoryError):
        dmp.fit_weights([], DT)
    with pytest.raises(InvalidTrajectoryError):
        dmp.fit_weights([good, good[:, :1]], DT)
    with pytest.raises(InvalidTrajectoryError):
        dmp.fit_weights([good[:5]], DT)
    bad = good.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InvalidTrajectoryError):
        dmp.fit_weights([bad], DT)
