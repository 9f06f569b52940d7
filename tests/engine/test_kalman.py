"""Kalman filter and RTS smoother against dense joint-Gaussian computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from engine.errors import InvalidTrajectoryError
from engine.stochastic.kalman import (
    LinearGaussianModel,
    kalman_filter,
    log_likelihood,
    rts_smoother,
)


def _random_model(rng: np.random.Generator, n: int = 2, m: int = 1) -> LinearGaussianModel:
    F = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    H = rng.standard_normal((m, n))
    a = rng.standard_normal((n, n))
    Q = 0.2 * a @ a.T + 0.05 * np.eye(n)
    c = rng.standard_normal((m, m))
    R = 0.3 * c @ c.T + 0.1 * np.eye(m)
    p = rng.standard_normal((n, n))
    return LinearGaussianModel(
        transition=F,
        observation=H,
        process_cov=Q,
        obs_cov=R,
        initial_mean=rng.standard_normal(n),
        initial_cov=p @ p.T + 0.5 * np.eye(n),
    )


def _joint(model: LinearGaussianModel, inputs: np.ndarray, T: int):
    """Mean and covariance of the stacked states ``S`` and observations ``Y``."""
    F, H = model.transition, model.observation
    n, m = F.shape[0], H.shape[0]
    mean_s = np.empty((T, n))
    mean_s[0] = model.initial_mean
    for t in range(1, T):
        mean_s[t] = F @ mean_s[t - 1] + inputs[t - 1]
    # S - mean_S = L w with w = (s_0 - m0, eps_1, .., eps_{T-1}).
    L = np.zeros((T * n, T * n))
    for t in range(T):
        for k in range(t + 1):
            L[t * n : (t + 1) * n, k * n : (k + 1) * n] = np.linalg.matrix_power(F, t - k)
    W = np.zeros((T * n, T * n))
    W[:n, :n] = model.initial_cov
    for k in range(1, T):
        W[k * n : (k + 1) * n, k * n : (k + 1) * n] = model.process_cov
    cov_s = L @ W @ L.T
    Hb = np.kron(np.eye(T), H)
    cov_y = Hb @ cov_s @ Hb.T + np.kron(np.eye(T), model.obs_cov)
    cov_sy = cov_s @ Hb.T
    return mean_s.reshape(-1), cov_s, (Hb @ mean_s.reshape(-1)), cov_y, cov_sy, n, m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_smoother_matches_dense_posterior(seed: int) -> None:
    """Smoothed means, covariances and lag-one cross-covariances equal p(S | Y) computed densely."""
    rng = np.random.default_rng(seed)
    T = 6
    model = _random_model(rng, n=2, m=1)
    inputs = rng.standard_normal((T - 1, 2))
    y = rng.standard_normal((T, 1))
    mu_s, cov_s, mu_y, cov_y, cov_sy, n, _ = _joint(model, inputs, T)
    gain = cov_sy @ np.linalg.inv(cov_y)
    post_mean = (mu_s + gain @ (y.reshape(-1) - mu_y)).reshape(T, n)
    post_cov = cov_s - gain @ cov_sy.T

    sm = rts_smoother(model, kalman_filter(model, y, inputs))
    np.testing.assert_allclose(sm.means, post_mean, rtol=1e-9, atol=1e-9)
    for t in range(T):
        block = post_cov[t * n : (t + 1) * n, t * n : (t + 1) * n]
        np.testing.assert_allclose(sm.covs[t], block, rtol=1e-8, atol=1e-10)
    for t in range(1, T):
        block = post_cov[t * n : (t + 1) * n, (t - 1) * n : t * n]
        np.testing.assert_allclose(sm.cross_covs[t - 1], block, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize(("n", "m"), [(2, 1), (3, 2)])
def test_filter_log_likelihood_matches_dense_logpdf(n: int, m: int) -> None:
    """The innovations log-likelihood equals the multivariate normal log-pdf of stacked Y."""
    rng = np.random.default_rng(10 + n)
    T = 7
    model = _random_model(rng, n=n, m=m)
    inputs = rng.standard_normal((T - 1, n))
    y = rng.standard_normal((T, m))
    _, _, mu_y, cov_y, _, _, _ = _joint(model, inputs, T)
    expected = multivariate_normal(mu_y, cov_y).logpdf(y.reshape(-1))
    assert float(log_likelihood(model, y, inputs)) == pytest.approx(expected, rel=1e-10)


def test_filtered_moments_match_dense_conditioning_on_the_past() -> None:
    """The filtered mean and covariance at t equal p(s_t | y_0..y_t) computed densely."""
    rng = np.random.default_rng(3)
    T = 5
    model = _random_model(rng)
    inputs = rng.standard_normal((T - 1, 2))
    y = rng.standard_normal((T, 1))
    mu_s, cov_s, mu_y, cov_y, cov_sy, n, m = _joint(model, inputs, T)
    res = kalman_filter(model, y, inputs)
    for t in range(T):
        k = (t + 1) * m
        sl = slice(t * n, (t + 1) * n)
        gain = cov_sy[sl, :k] @ np.linalg.inv(cov_y[:k, :k])
        np.testing.assert_allclose(
            res.means[t], mu_s[sl] + gain @ (y.reshape(-1)[:k] - mu_y[:k]), atol=1e-10
        )
        np.testing.assert_allclose(res.covs[t], cov_s[sl, sl] - gain @ cov_sy[sl, :k].T, atol=1e-10)


def test_missing_observation_is_marginalised() -> None:
    """A NaN observation is skipped: the likelihood and posterior equal those of Y without it."""
    rng = np.random.default_rng(4)
    T = 6
    model = _random_model(rng)
    inputs = rng.standard_normal((T - 1, 2))
    y = rng.standard_normal((T, 1))
    y[2] = np.nan
    mu_s, cov_s, mu_y, cov_y, cov_sy, n, _ = _joint(model, inputs, T)
    keep = np.isfinite(y.reshape(-1))
    expected = multivariate_normal(mu_y[keep], cov_y[np.ix_(keep, keep)]).logpdf(y[keep, 0])
    res = kalman_filter(model, y, inputs)
    assert float(res.log_likelihood) == pytest.approx(expected, rel=1e-10)
    gain = cov_sy[:, keep] @ np.linalg.inv(cov_y[np.ix_(keep, keep)])
    post_mean = (mu_s + gain @ (y[keep, 0] - mu_y[keep])).reshape(T, n)
    np.testing.assert_allclose(rts_smoother(model, res).means, post_mean, atol=1e-9)


def test_batched_systems_equal_separate_runs() -> None:
    """Leading batch dimensions filter independent systems exactly as one at a time."""
    rng = np.random.default_rng(5)
    T = 8
    models = [_random_model(rng) for _ in range(3)]
    inputs = rng.standard_normal((T - 1, 3, 2))
    y = rng.standard_normal((T, 3, 1))
    batched = LinearGaussianModel(
        *(
            np.stack([getattr(md, f) for md in models])
            for f in LinearGaussianModel.__dataclass_fields__
        )
    )
    res = kalman_filter(batched, y, inputs)
    sm = rts_smoother(batched, res)
    for i, md in enumerate(models):
        one = kalman_filter(md, y[:, i], inputs[:, i])
        assert res.log_likelihood[i] == pytest.approx(float(one.log_likelihood), rel=1e-12)
        np.testing.assert_allclose(sm.means[:, i], rts_smoother(md, one).means, atol=1e-12)


def test_wrong_input_shape_is_rejected() -> None:
    """Inputs that do not have one row per transition raise InvalidTrajectoryError."""
    model = _random_model(np.random.default_rng(6))
    with pytest.raises(InvalidTrajectoryError):
        kalman_filter(model, np.zeros((5, 1)), np.zeros((5, 2)))
