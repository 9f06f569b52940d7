"""The Euler LDS of a DMP, EM for tau/g/Q/R (Section 3.2) and noise learning (Section 5)."""

from __future__ import annotations

import numpy as np
import pytest

import engine.stochastic.em as em
from engine.errors import InvalidTrajectoryError
from engine.primitives.dmp import forcing
from engine.primitives.primitive import Primitive
from engine.primitives.training import train_primitive
from engine.stochastic.em import em_fit, learn_noise
from engine.stochastic.lds import a2_matrix, b_vector, dmp_inputs, simulate

DT = 0.01


def _min_jerk(a: np.ndarray, b: np.ndarray, n: int, bump: np.ndarray) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5) + bump * np.sin(np.pi * s)


def _arc() -> Primitive:
    """Both DOF scaled: an arc from the origin to (1, 0.5)."""
    demos = [
        _min_jerk(
            np.zeros(2), np.array([1.0, 0.5]) * (1 + 0.1 * k), 80 + 10 * k, np.array([-0.15, 0.3])
        )
        for k in range(3)
    ]
    return train_primitive(demos, DT, name="arc")


def _hump() -> Primitive:
    """DOF 0 scaled, DOF 1 out and back (unscaled: s = 1)."""
    demos = [
        _min_jerk(np.zeros(2), np.array([1.0 + 0.1 * k, 0.0]), 90 + 5 * k, np.array([0.0, 0.4]))
        for k in range(3)
    ]
    return train_primitive(demos, DT, name="hump")


ARC = _arc()
HUMP = _hump()
EXTENT = 1.2
Q_TRUE = np.diag([(1e-3 * EXTENT) ** 2, (1e-4 * EXTENT) ** 2])
R_TRUE = np.full(2, (2e-3 * EXTENT) ** 2)


def _noisy_rollout(prim: Primitive, seed: int, goal: np.ndarray, n: int = 101) -> np.ndarray:
    rng = np.random.default_rng(seed)
    _, y = simulate(
        prim,
        tau=1.0 / ((n - 1) * DT),
        goal=goal,
        start=np.array([0.1, -0.1]),
        dt=DT,
        n=n,
        process_cov=Q_TRUE,
        obs_var=R_TRUE,
        rng=rng,
    )
    return y


def test_simulate_is_the_papers_euler_recursion() -> None:
    """A noiseless rollout follows Section 3.1's z and p steps, phase x_t = exp(-a_x tau dt t)."""
    tau, goal, start = 1.3, np.array([0.8, -0.4]), np.array([0.2, 0.1])
    states, y = simulate(ARC, tau=tau, goal=goal, start=start, dt=DT, n=60)
    az, bz, ax = ARC.alpha_z, ARC.beta_z, ARC.alpha_x
    s = (goal - start) / ARC.delta_g
    z, p = np.zeros(2), start.copy()
    for t in range(1, 60):
        x = np.exp(-ax * tau * DT * (t - 1))
        f = forcing(np.array([x]), ARC.weights, ax)[0]
        z, p = (az * (bz * (goal - p) - z) + s * f) * tau * DT + z, z * tau * DT + p
        np.testing.assert_allclose(states[t, :, 0], z, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(y[t], p, rtol=1e-12, atol=1e-12)


def test_unscaled_dof_input_is_only_translated() -> None:
    """For an unscaled DOF, u = alpha_z beta_z g + f(x) regardless of the start position."""
    assert not HUMP.scaled[1] and HUMP.scaled[0]
    u1 = dmp_inputs(HUMP, 1.0, np.array([1.0, 0.5]), np.array([0.0, 0.0]), DT, 50)
    u2 = dmp_inputs(HUMP, 1.0, np.array([1.0, 0.5]), np.array([0.3, 0.7]), DT, 50)
    np.testing.assert_allclose(u1[:, 1], u2[:, 1])
    assert not np.allclose(u1[:, 0], u2[:, 0])


def test_sequential_tau_step_is_the_papers_sigma1_over_sigma2() -> None:
    """With Q = I and g fixed, the tau update equals Sigma1 / Sigma2 of Section 3.2 (summed)."""
    y = _noisy_rollout(ARC, 0, np.array([1.2, 0.3]))[:86]
    prob, par = em._setup(ARC, y, DT, None, None, np.eye(2), None, None, "diag")
    _, mom = em._e_step(prob, par)
    G, h = em._quadratic(prob, par, mom)
    tau, _ = em._tau_goal_step(G, h, par, fit_tau=True, fit_goal=False, joint=False)
    A2, B = a2_matrix(DT, ARC.alpha_z, ARC.beta_z), b_vector(DT)
    u = dmp_inputs(ARC, par.tau, par.goal, prob.start, DT, y.shape[0])[:-1]  # u_{t-1}
    sig1 = sig2 = 0.0
    for t in range(y.shape[0] - 1):
        for d in range(2):
            bu = B * u[t, d]
            m0, m1 = mom.m0[t, d], mom.m1[t, d]
            sig1 += (
                np.trace(A2.T @ mom.s10[t, d]) + m1 @ bu - np.trace(mom.s00[t, d] @ A2) - m0 @ bu
            )
            sig2 += np.trace(mom.s00[t, d] @ A2.T @ A2) + 2 * m0 @ A2.T @ bu + bu @ bu
    assert tau == pytest.approx(sig1 / sig2, rel=1e-10)


def test_joint_step_maximises_the_expected_log_likelihood() -> None:
    """The joint (tau, tau g) solve has zero gradient and beats one sequential sweep."""
    y = _noisy_rollout(ARC, 1, np.array([1.2, 0.3]))[:61]
    prob, par = em._setup(ARC, y, DT, None, None, None, None, None, "diag")
    _, mom = em._e_step(prob, par)
    G, h = em._quadratic(prob, par, mom)

    def objective(tau: float, goal: np.ndarray) -> float:  # -2 Q(theta) + const
        th = np.stack([np.full_like(goal, tau), tau * goal], axis=1)
        return float(np.einsum("di,dij,dj->", th, G, th) - 2 * np.sum(h * th))

    tj, gj = em._tau_goal_step(G, h, par, fit_tau=True, fit_goal=True, joint=True)
    ts, gs = em._tau_goal_step(G, h, par, fit_tau=True, fit_goal=True, joint=False)
    th = np.stack([np.full(2, tj), tj * gj], axis=1)
    grad = np.einsum("dij,dj->di", G, th) - h
    scale = np.abs(h).max()
    assert abs(grad[:, 0].sum()) < 1e-8 * scale and np.all(np.abs(grad[:, 1]) < 1e-8 * scale)
    assert objective(tj, gj) <= objective(ts, gs)
    assert objective(tj, gj) < objective(par.tau, par.goal)


@pytest.mark.parametrize("joint", [True, False], ids=["joint", "sequential"])
def test_em_log_likelihood_never_decreases(joint: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Plain EM steps (no step halving allowed) raise ln p(Y) every iteration, by a lot overall."""
    monkeypatch.setattr(em, "MAX_HALVINGS", 0)  # a decrease would stop the run early
    y = _noisy_rollout(ARC, 2, np.array([1.2, 0.3]))[:86]
    res = em_fit(ARC, y, DT, n_iter=25, tol=0.0, joint=joint)
    assert res.n_iter == 25 and not res.converged
    assert np.all(np.diff(res.history) >= -1e-9 * np.abs(res.history[1:]))
    assert res.history[-1] > res.history[0] + 1000.0


@pytest.mark.parametrize("joint", [True, False], ids=["joint", "sequential"])
def test_em_recovers_tau_and_goal_from_first_85_percent(joint: bool) -> None:
    """From the piece's own duration (18 % off), EM finds tau within 5 % and g within 2 %."""
    goal = np.array([1.2, 0.3])
    y = _noisy_rollout(ARC, 3, goal)
    extent = float(np.max(np.ptp(y, axis=0)))
    res = em_fit(ARC, y[:86], DT, n_iter=60, joint=joint)
    assert abs(res.tau - 1.0) < 0.05
    assert np.all(np.abs(res.goal - goal) < 0.02 * extent)
    assert np.all((res.r > R_TRUE / 2) & (res.r < R_TRUE * 2))
    assert res.log_likelihood == res.history[-1]


@pytest.mark.parametrize("joint", [True, False], ids=["joint", "sequential"])
def test_em_recovers_goal_of_an_unscaled_dof(joint: bool) -> None:
    """An out-and-back DOF (s = 1) on a 95 % piece: tau within 5 %, g within 2 % of extent.

    On the 85 % piece the unscaled DOF's last sample (mid-return, 26 % of the extent from
    its goal) starts EM in the basin of a worse local optimum (ln p 631 against 785).
    """
    goal = np.array([0.9, 0.2])
    y = _noisy_rollout(HUMP, 3, goal)
    extent = float(np.max(np.ptp(y, axis=0)))
    res = em_fit(HUMP, y[:96], DT, n_iter=150, joint=joint)
    assert abs(res.tau - 1.0) < 0.05
    assert np.all(np.abs(res.goal - goal) < 0.02 * extent)
    assert np.all((res.r > R_TRUE / 2) & (res.r < R_TRUE * 2))


def test_em_tolerates_missing_samples() -> None:
    """NaN samples are skipped; tau and g are still recovered within 5 % / 2 %."""
    y = _noisy_rollout(ARC, 4, np.array([1.2, 0.3]))[:86].copy()
    y[np.random.default_rng(0).choice(np.arange(5, 80), 10, replace=False)] = np.nan
    res = em_fit(ARC, y, DT, n_iter=60)
    assert abs(res.tau - 1.0) < 0.05
    assert np.all(np.abs(res.goal - np.array([1.2, 0.3])) < 0.02 * EXTENT)


def test_learn_noise_recovers_the_relative_observation_noise() -> None:
    """Section 5 training returns R / extent^2 within a factor 1.5 of the true value."""
    rng = np.random.default_rng(5)
    rel = np.array([4e-5, 1e-5])  # sd 0.63 % and 0.32 % of the extent
    demos = []
    for k in range(4):
        n = 90 + 10 * k
        goal = np.array([1.0 + 0.1 * k, 0.5 - 0.05 * k])
        kw = dict(tau=1.0 / ((n - 1) * DT), goal=goal, start=np.zeros(2), dt=DT, n=n)
        _, clean = simulate(ARC, **kw)
        ext = float(np.max(np.ptp(clean, axis=0)))
        _, y = simulate(
            ARC, **kw, process_cov=np.diag([1e-10, 1e-12]), obs_var=rel * ext**2, rng=rng
        )
        demos.append(y)
    got = learn_noise(ARC, demos, DT, n_iter=15)
    assert got.shape == (2,)
    assert np.all((got > rel / 1.5) & (got < rel * 1.5))


@pytest.mark.parametrize(
    ("y", "kwargs"),
    [
        (np.zeros((10, 3)), {}),
        (np.zeros((3, 2)), {}),
        (np.full((10, 2), np.nan), {}),
        (np.zeros((10, 2)), {"tau0": -1.0}),
        (np.zeros((10, 2)), {"r0": np.array([0.0, 1.0])}),
    ],
    ids=["dof", "short", "nan-start", "tau", "r0"],
)
def test_em_rejects_bad_input(y: np.ndarray, kwargs: dict) -> None:
    """Unusable trajectories or parameters raise InvalidTrajectoryError (a ValueError)."""
    with pytest.raises(InvalidTrajectoryError):
        em_fit(ARC, y, DT, **kwargs)
