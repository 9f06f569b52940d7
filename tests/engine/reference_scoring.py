"""The numpy formulation of :func:`engine.matching.scoring.fit_piece_ends`: the test oracle.

This is the engine's scoring as it was before the loop moved into the compiled kernel
(:mod:`engine.matching.kernels`): every (tau, end) pair by cumulative sums over whole arrays and
one batched ``numpy.linalg.solve``. It is slow and memory-hungry but plainly correct.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import piece_extent
from engine.matching.response import ResponseBank
from engine.matching.scoring import (
    FLOOR_RATIO,
    GOAL_PRIOR,
    NOISE_FLOOR,
    OFFSET_COST,
    R_HI,
    R_LO,
    START_WEIGHT,
    VELOCITY_PRIOR,
    PieceFits,
)

FloatArray = NDArray[np.float64]
_LOG_2PIE = float(np.log(2 * np.pi * np.e))


def reference_fit_piece_ends(
    bank: ResponseBank,
    y: FloatArray,
    lengths: NDArray[np.int64],
    scale: float,
    *,
    noise: FloatArray | None = None,
    anchored: NDArray[np.bool_] | None = None,
    anchor: FloatArray | None = None,
    start_velocity: FloatArray | None = None,
    r_lo: float = R_LO,
    r_hi: float = R_HI,
) -> PieceFits:
    """Fit the primitive behind ``bank`` to ``y[:h]`` for every ``h`` in ``lengths``.

    Parameters
    ----------
    bank : ResponseBank
        Responses with ``n_steps >= max(lengths)``.
    y : ndarray, shape (n, n_dof)
        The recording from the piece's first sample on (``n >= max(lengths)``).
    lengths : ndarray of int, shape (n_ends,)
        Piece lengths in samples, each at least 4.
    scale : float
        Length scale ``A`` of the recording.
    noise : ndarray, shape (n_dof,), optional
        The primitive's relative noise variance; the residual variance of a piece of
        extent ``E`` is then ``noise * E^2`` (the learned ``R``), and the start state gets
        a Gaussian prior (the ``p(s_1)`` of the paper's complete-data likelihood):
        ``p0`` around the first sample, ``v0`` around the observed start velocity.
        Without it ``R`` takes its maximum-likelihood value per piece and no prior is used.
    anchored : ndarray of bool, shape (n_dof,), optional
        Unscaled DOF whose ``g - p0`` gets a prior around ``anchor``.
    anchor : ndarray, shape (n_dof,), optional
        The primitive's ``delta_g``.
    start_velocity : ndarray, shape (n_dof,), optional
        Observed velocity at the piece's first sample (units per second).
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    n_ends = lengths.shape[0]
    n_dof = y.shape[1]
    if n_ends == 0:
        return PieceFits(
            lengths, np.empty(0), np.empty(0), np.empty((0, n_dof, 3)), np.empty(0), np.empty(0)
        )
    L = int(lengths.max())
    # Work relative to the first sample: G + P = 1, so shifting y shifts g and p0 only,
    # and the small ridge below then does not depend on where the piece sits in space.
    origin = np.asarray(y[0], dtype=float)
    y = y - origin
    X = bank.design[:, :L]  # (n_tau, L, dof, 3)
    t = y[None, :L, :] - bank.offset[:, :L]  # (n_tau, L, dof)
    idx = lengths - 1
    sxx = np.cumsum(X[..., :, None] * X[..., None, :], axis=1)[:, idx]  # (n_tau, n_ends, dof, 3, 3)
    sxy = np.cumsum(X * t[..., None], axis=1)[:, idx]  # (n_tau, n_ends, dof, 3)
    syy = np.cumsum(t * t, axis=1)[:, idx]  # (n_tau, n_ends, dof)
    sxx = sxx + 1e-9 * np.trace(sxx, axis1=-2, axis2=-1)[..., None, None] * np.eye(3)
    # fraction of the movement covered by the end of the piece (n_tau, n_ends)
    cover = bank.phase0[:, None] + bank.taus[:, None] * (lengths[None, :] - 1) * bank.dt
    if noise is None:
        theta = np.linalg.solve(sxx, sxy[..., None])[..., 0]
        sse = np.maximum(syy - np.einsum("...i,...i->...", sxy, theta), 0.0)
        r = sse / lengths[None, :, None]
        floor = (FLOOR_RATIO * scale) ** 2
        score = -0.5 * (np.log((r + floor) / scale**2) + _LOG_2PIE).mean(axis=-1)
        misfit = np.full(score.shape, np.nan)
    else:
        noise = np.maximum(noise, NOISE_FLOOR)
        ext = piece_extent(y[:L])[idx]  # (n_ends,)
        var = noise[None, :] * ext[:, None] ** 2  # (n_ends, dof)
        lam, b, q = _start_prior(
            y[0], start_velocity, noise, anchored, anchor, cover, bank.taus, lengths, bank.dt
        )
        sxx = sxx + lam
        sxy = sxy + b
        syy = syy + q
        theta = np.linalg.solve(sxx, sxy[..., None])[..., 0]
        sse = np.maximum(syy - np.einsum("...i,...i->...", sxy, theta), 0.0)
        chi = sse / (lengths[None, :, None] * var[None])
        misfit = chi.mean(axis=-1)
        score = -0.5 * (np.log(2 * np.pi * var / scale**2)[None] + chi).mean(axis=-1)
    admissible = (cover >= r_lo) & (cover <= r_hi)
    if np.any(bank.phase0 > 0):
        # Starting part-way into a movement costs OFFSET_COST * phase0 score-seconds, so a
        # primitive cannot cheaply explain the tail of some other movement.
        score = score - OFFSET_COST * bank.phase0[:, None] / ((lengths[None, :] - 1) * bank.dt)
    score = np.where(admissible, score, -np.inf)
    best = np.argmax(score, axis=0)
    cols = np.arange(n_ends)
    theta = theta[best, cols]
    theta[..., 0] += origin
    theta[..., 1] += origin
    return PieceFits(
        lengths=lengths,
        score=score[best, cols],
        tau=bank.taus[best],
        theta=theta,
        misfit=misfit[best, cols],
        phase0=bank.phase0[best],
    )


def _start_prior(
    y0: FloatArray,
    v0: FloatArray | None,
    noise: FloatArray,
    anchored: NDArray[np.bool_] | None,
    anchor: FloatArray | None,
    cover: FloatArray,
    taus: FloatArray,
    lengths: NDArray[np.int64],
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Prior precision, precision-weighted mean and quadratic term, in residual units.

    Each term ``w (c . theta - m)^2`` is the negative log prior times twice the noise
    variance, so it adds to the sum of squared residuals. Returns arrays broadcastable
    to (n_tau, n_ends, n_dof, 3, 3), (..., 3) and (...).
    """
    n_dof = y0.shape[0]
    n_tau, n_ends = cover.shape
    lam = np.zeros((n_tau, n_ends, n_dof, 3, 3))
    b = np.zeros((n_tau, n_ends, n_dof, 3))
    q = np.zeros((n_tau, n_ends, n_dof))
    # p0 close to the first sample: as strong as START_WEIGHT observations of it.
    lam[..., 1, 1] += START_WEIGHT
    b[..., 1] += START_WEIGHT * y0
    q += START_WEIGHT * y0**2
    # v0 close to the observed start velocity, sd VELOCITY_PRIOR * extent / duration;
    # in residual units the weight is noise * duration^2 / VELOCITY_PRIOR^2.
    vm = np.zeros(n_dof) if v0 is None else np.asarray(v0, dtype=float)
    duration = (1.0 / taus)[:, None, None]
    wv = noise[None, None, :] * duration**2 / VELOCITY_PRIOR**2
    wv = np.broadcast_to(wv, (n_tau, n_ends, n_dof))
    lam[..., 2, 2] += wv
    b[..., 2] += wv * vm
    q += wv * vm**2
    if anchored is not None and np.any(anchored):
        c = np.array([1.0, -1.0, 0.0])
        w = np.where(anchored, noise / GOAL_PRIOR**2, 0.0)
        m = np.zeros(n_dof) if anchor is None else np.where(anchored, anchor, 0.0)
        lam += w[:, None, None] * np.outer(c, c)
        b += (w * m)[:, None] * c
        q += w * m**2
    return lam, b, q
