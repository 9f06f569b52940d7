"""Kalman filter, Rauch-Tung-Striebel smoother and marginal likelihood.

The model is a time-invariant linear-Gaussian system with a known additive input::

    s_0 ~ N(m0, P0)
    s_t = F s_{t-1} + b_t + eps_t,   eps_t ~ N(0, Q)      t = 1 .. T-1
    y_t = H s_t + v_t,               v_t ~ N(0, R)        t = 0 .. T-1

with state dimension ``n`` and observation dimension ``m``. Every array may carry
leading *batch* dimensions ``...`` (broadcast against each other), so that independent
systems -- the degrees of freedom of a DMP -- are filtered together in one pass. A
NaN anywhere in ``y_t`` of a batch element skips that element's update at step ``t``
(the observation is treated as missing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError

FloatArray = NDArray[np.float64]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class LinearGaussianModel:
    """Parameters of the time-invariant system (``...`` are batch dimensions).

    Attributes
    ----------
    transition : ndarray, shape (..., n, n)
        ``F``.
    observation : ndarray, shape (..., m, n)
        ``H``.
    process_cov : ndarray, shape (..., n, n)
        ``Q``.
    obs_cov : ndarray, shape (..., m, m)
        ``R``.
    initial_mean : ndarray, shape (..., n)
        ``m0``, the prior mean of the state at the first observation.
    initial_cov : ndarray, shape (..., n, n)
        ``P0``.
    """

    transition: FloatArray
    observation: FloatArray
    process_cov: FloatArray
    obs_cov: FloatArray
    initial_mean: FloatArray
    initial_cov: FloatArray


@dataclass(frozen=True)
class FilterResult:
    """Output of :func:`kalman_filter`.

    Attributes
    ----------
    means, covs : ndarray, shapes (T, ..., n) and (T, ..., n, n)
        Filtered moments of ``s_t`` given ``y_0 .. y_t``.
    predicted_means, predicted_covs : ndarray, shapes (T, ..., n) and (T, ..., n, n)
        One-step predictions of ``s_t`` given ``y_0 .. y_{t-1}`` (the prior at ``t = 0``).
    log_likelihood : ndarray, shape (...)
        ``ln p(y_0 .. y_{T-1})`` per batch element, from the innovations (nats).
    """

    means: FloatArray
    covs: FloatArray
    predicted_means: FloatArray
    predicted_covs: FloatArray
    log_likelihood: FloatArray


@dataclass(frozen=True)
class SmootherResult:
    """Output of :func:`rts_smoother`.

    Attributes
    ----------
    means, covs : ndarray, shapes (T, ..., n) and (T, ..., n, n)
        Smoothed moments of ``s_t`` given all observations.
    cross_covs : ndarray, shape (T - 1, ..., n, n)
        ``cross_covs[t - 1] = Cov(s_t, s_{t-1} | Y)`` for ``t = 1 .. T-1``.
    """

    means: FloatArray
    covs: FloatArray
    cross_covs: FloatArray


def _sym(a: FloatArray) -> FloatArray:
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def _tr(a: FloatArray) -> FloatArray:
    return np.swapaxes(a, -1, -2)


def _check(model: LinearGaussianModel, y: FloatArray, inputs: FloatArray | None) -> None:
    n = model.transition.shape[-1]
    m = model.observation.shape[-2]
    if model.transition.shape[-2:] != (n, n) or model.observation.shape[-1] != n:
        raise InvalidTrajectoryError(
            f"transition {model.transition.shape} and observation {model.observation.shape}"
            " do not describe one state space"
        )
    if y.ndim < 2 or y.shape[-1] != m:
        raise InvalidTrajectoryError(f"y must have shape (T, ..., {m}), got {y.shape}")
    if inputs is not None and (inputs.shape[0] != y.shape[0] - 1 or inputs.shape[-1] != n):
        raise InvalidTrajectoryError(
            f"inputs must have shape ({y.shape[0] - 1}, ..., {n}), got {inputs.shape}"
        )


def kalman_filter(
    model: LinearGaussianModel, y: FloatArray, inputs: FloatArray | None = None
) -> FilterResult:
    """Filter ``y`` through ``model``.

    Parameters
    ----------
    model : LinearGaussianModel
    y : ndarray, shape (T, ..., m)
        Observations; NaN marks a missing one.
    inputs : ndarray, shape (T - 1, ..., n), optional
        Known additive inputs ``b_t`` of the transitions ``t = 1 .. T-1`` (default zero).

    Returns
    -------
    FilterResult
    """
    y = np.asarray(y, dtype=float)
    _check(model, y, inputs)
    F, H = model.transition, model.observation
    Q, R = model.process_cov, model.obs_cov
    T = y.shape[0]
    mean = np.asarray(model.initial_mean, dtype=float)
    cov = np.asarray(model.initial_cov, dtype=float)
    batch = np.broadcast_shapes(
        mean.shape[:-1],
        cov.shape[:-2],
        F.shape[:-2],
        H.shape[:-2],
        Q.shape[:-2],
        R.shape[:-2],
        y.shape[1:-1],
        () if inputs is None else inputs.shape[1:-1],
    )
    n, m = F.shape[-1], H.shape[-2]
    F = np.broadcast_to(F, (*batch, n, n))
    Ft = _tr(F)
    H = np.broadcast_to(H, (*batch, m, n))
    Ht = _tr(H)
    Q = np.broadcast_to(Q, (*batch, n, n))
    R = np.broadcast_to(R, (*batch, m, m))
    y = np.broadcast_to(y, (T, *batch, m))
    seen_all = np.all(np.isfinite(y), axis=-1)  # (T, ...)
    y = np.where(seen_all[..., None], y, 0.0)
    mean = np.broadcast_to(mean, (*batch, n))
    cov = np.broadcast_to(cov, (*batch, n, n))
    means = np.empty((T, *batch, n))
    covs = np.empty((T, *batch, n, n))
    pmeans = np.empty((T, *batch, n))
    pcovs = np.empty((T, *batch, n, n))
    ll = np.zeros(batch)
    eye_n = np.eye(n)
    for t in range(T):
        if t > 0:
            mean = (F @ mean[..., None])[..., 0]
            if inputs is not None:
                mean = mean + inputs[t - 1]
            cov = _sym(F @ cov @ Ft + Q)
        pmeans[t], pcovs[t] = mean, cov
        seen = seen_all[t]
        if np.any(seen):
            innov = y[t] - (H @ mean[..., None])[..., 0]
            PHt = cov @ Ht
            S = _sym(H @ PHt + R)
            if m == 1:  # scalar innovation: no factorisation needed
                s = S[..., 0, 0]
                K = PHt / s[..., None, None]
                quad = innov[..., 0] ** 2 / s
                logdet = np.log(s)
            else:
                S = np.where(seen[..., None, None], S, np.eye(m))
                Sinv = np.linalg.inv(S)
                K = PHt @ Sinv
                quad = np.einsum("...i,...ij,...j->...", innov, Sinv, innov)
                logdet = np.linalg.slogdet(S)[1]
            ll = ll + np.where(seen, -0.5 * (quad + logdet + m * _LOG_2PI), 0.0)
            new_mean = mean + (K @ innov[..., None])[..., 0]
            IKH = eye_n - K @ H
            # Joseph form: stays symmetric positive semi-definite.
            new_cov = _sym(IKH @ cov @ _tr(IKH) + K @ R @ _tr(K))
            if np.all(seen):
                mean, cov = new_mean, new_cov
            else:
                mean = np.where(seen[..., None], new_mean, mean)
                cov = np.where(seen[..., None, None], new_cov, cov)
        means[t], covs[t] = mean, cov
    return FilterResult(means, covs, pmeans, pcovs, ll)


def rts_smoother(model: LinearGaussianModel, filtered: FilterResult) -> SmootherResult:
    """Rauch-Tung-Striebel smoothing of a :func:`kalman_filter` result.

    Parameters
    ----------
    model : LinearGaussianModel
        The model the filter ran with.
    filtered : FilterResult

    Returns
    -------
    SmootherResult
        Smoothed means and covariances, and the lag-one cross-covariances EM needs.
    """
    F = model.transition
    T = filtered.means.shape[0]
    means = filtered.means.copy()
    covs = filtered.covs.copy()
    if T < 2:
        return SmootherResult(means, covs, np.empty((0, *covs.shape[1:])))
    # Gains J_t = P_t F^T P_{t+1|t}^{-1} for all t at once (they need only the filter).
    pc = filtered.predicted_covs[1:]
    gains = _tr(np.linalg.solve(pc, F @ filtered.covs[:-1]))  # (T-1, ..., n, n)
    gains_t = _tr(gains)
    for t in range(T - 2, -1, -1):
        J = gains[t]
        diff = means[t + 1] - filtered.predicted_means[t + 1]
        means[t] = filtered.means[t] + (J @ diff[..., None])[..., 0]
        covs[t] = _sym(filtered.covs[t] + J @ (covs[t + 1] - pc[t]) @ gains_t[t])
    cross = covs[1:] @ gains_t
    return SmootherResult(means, covs, cross)


def log_likelihood(
    model: LinearGaussianModel, y: FloatArray, inputs: FloatArray | None = None
) -> FloatArray:
    """``ln p(Y | model)`` per batch element (nats), shape (...)."""
    return kalman_filter(model, y, inputs).log_likelihood
