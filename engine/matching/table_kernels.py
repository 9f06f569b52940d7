"""Compiled loops that build a primitive's data-independent tables (numba).

:func:`simulate_responses` simulates a primitive's unit responses on a ``tau`` grid
(used by :mod:`engine.matching.response`); :func:`bank_tables` and :func:`factor_tables` turn a
bank into the prefix sums and Cholesky factors the scoring pass reads (used by
:mod:`engine.matching.bank_stack`). Each is done once per primitive and grid and memoised.

Compiled functions are cached on disk (``cache=True``), so a process compiles them
once per machine; set ``NUMBA_CACHE_DIR`` where the package directory is read-only.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@njit(cache=True, nogil=True)
def simulate_responses(
    phis: FloatArray, gammas: FloatArray, f: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Free, step and forced responses of the discretised transformation system.

    The state is ``s = (z, p)`` with ``s_{k+1} = Phi s_k + gamma u_k``.

    Parameters
    ----------
    phis : ndarray, shape (n_tau, 2, 2)
        One-step transitions per ``tau``.
    gammas : ndarray, shape (n_tau, 2)
        Input responses per ``tau``.
    f : ndarray, shape (n_tau, n_steps, n_dof)
        Forcing input per step and DOF.

    Returns
    -------
    hom_p, hom_z : ndarray, shape (n_tau, n_steps)
        Position after ``k`` steps from a unit start position / a unit start ``z``.
    step_p : ndarray, shape (n_tau, n_steps)
        Position after ``k`` steps of a unit constant input from rest at 0.
    force_p : ndarray, shape (n_tau, n_steps, n_dof)
        Position after ``k`` steps of the input ``f`` from rest at 0.
    """
    n_tau, n_steps, n_dof = f.shape
    hom_p = np.zeros((n_tau, n_steps))
    hom_z = np.zeros((n_tau, n_steps))
    step_p = np.zeros((n_tau, n_steps))
    force_p = np.zeros((n_tau, n_steps, n_dof))
    fz = np.zeros(n_dof)
    fp = np.zeros(n_dof)
    for r in range(n_tau):
        a00, a01 = phis[r, 0, 0], phis[r, 0, 1]
        a10, a11 = phis[r, 1, 0], phis[r, 1, 1]
        g0, g1 = gammas[r, 0], gammas[r, 1]
        # Phi^k as columns: (hz_z, hz_p) from unit z; (hp_z, hp_p) from unit p
        zz, pz = 1.0, 0.0
        zp, pp = 0.0, 1.0
        sz, sp = 0.0, 0.0
        for d in range(n_dof):
            fz[d] = 0.0
            fp[d] = 0.0
        hom_p[r, 0] = 1.0
        for j in range(1, n_steps):
            zz, pz = a00 * zz + a01 * pz, a10 * zz + a11 * pz
            zp, pp = a00 * zp + a01 * pp, a10 * zp + a11 * pp
            sz, sp = a00 * sz + a01 * sp + g0, a10 * sz + a11 * sp + g1
            hom_p[r, j] = pp
            hom_z[r, j] = pz
            step_p[r, j] = sp
            for d in range(n_dof):
                u = f[r, j - 1, d]
                fz[d], fp[d] = (
                    a00 * fz[d] + a01 * fp[d] + g0 * u,
                    a10 * fz[d] + a11 * fp[d] + g1 * u,
                )
                force_p[r, j, d] = fp[d]
    return hom_p, hom_z, step_p, force_p


@njit(cache=True, nogil=True)
def bank_tables(
    design: FloatArray,
    offset: FloatArray,
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    start: NDArray[np.int64],
    total: int,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Prefix sums of ``X X^T``, ``X F`` and ``F^2`` on each row's window ``lo .. hi``.

    Parameters
    ----------
    design : ndarray, shape (n_rows, n_steps, n_dof, 3)
    offset : ndarray, shape (n_rows, n_steps, n_dof)
    lo, hi, start : ndarray of int, shape (n_rows,)
    total : int
        Sum of the window sizes.

    Returns
    -------
    xx : ndarray, shape (total, n_dof, 6)
    xf : ndarray, shape (total, n_dof, 3)
    ff : ndarray, shape (total, n_dof)
    """
    n_rows = design.shape[0]
    n_dof = design.shape[2]
    xx = np.empty((total, n_dof, 6))
    xf = np.empty((total, n_dof, 3))
    ff = np.empty((total, n_dof))
    acc = np.zeros(10)
    for r in range(n_rows):
        if hi[r] < lo[r]:
            continue
        for d in range(n_dof):
            for i in range(10):
                acc[i] = 0.0
            for k in range(hi[r] + 1):
                x0 = design[r, k, d, 0]
                x1 = design[r, k, d, 1]
                x2 = design[r, k, d, 2]
                f = offset[r, k, d]
                acc[0] += x0 * x0
                acc[1] += x0 * x1
                acc[2] += x0 * x2
                acc[3] += x1 * x1
                acc[4] += x1 * x2
                acc[5] += x2 * x2
                acc[6] += x0 * f
                acc[7] += x1 * f
                acc[8] += x2 * f
                acc[9] += f * f
                if k >= lo[r]:
                    j = start[r] + k - lo[r]
                    for i in range(6):
                        xx[j, d, i] = acc[i]
                    for i in range(3):
                        xf[j, d, i] = acc[6 + i]
                    ff[j, d] = acc[9]
    return xx, xf, ff


@njit(cache=True, nogil=True)
def factor_tables(
    xx: FloatArray,
    xf: FloatArray,
    ff: FloatArray,
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    start: NDArray[np.int64],
    taus: FloatArray,
    noise: FloatArray,
    anchored: NDArray[np.bool_],
    learned: bool,
    consts: FloatArray,
) -> FloatArray:
    """Cholesky factors of the normal matrices ``Sxx + ridge (+ prior)`` of every entry.

    The matrices do not depend on the data (the start-state prior's precision depends
    on ``tau`` and the primitive's noise only), so they are factored once per primitive.

    Parameters
    ----------
    xx, xf, ff : ndarray, shapes (total, n_dof, 6 | 3) and (total, n_dof)
        From :func:`bank_tables`.
    lo, hi, start : ndarray of int, shape (n_rows,)
    taus : ndarray, shape (n_rows,)
    noise : ndarray, shape (n_dof,)
    anchored : ndarray of bool, shape (n_dof,)
    learned : bool
        Include the prior's precision (scoring with the learned noise).
    consts : ndarray, shape (4,)
        ``START_WEIGHT, VELOCITY_PRIOR, GOAL_PRIOR, OFFSET_COST``.

    Returns
    -------
    ndarray, shape (total, n_dof, 12)
        ``ok, l10, l20, l21, 1/l00, 1/l11, 1/l22`` of ``A = L L^T``, or ``0`` and the
        upper triangle ``a00, a01, a02, a11, a12, a22`` of ``A`` where the matrix is too
        close to singular for the factor (the caller then eliminates), then
        ``sum X F`` (3), ``sum F^2`` and a pad: everything the scoring reads of one entry,
        adjacent in memory.
    """
    total, n_dof = xx.shape[0], xx.shape[1]
    out = np.zeros((total, n_dof, 12))
    for j in range(total):
        for d in range(n_dof):
            out[j, d, 7] = xf[j, d, 0]
            out[j, d, 8] = xf[j, d, 1]
            out[j, d, 9] = xf[j, d, 2]
            out[j, d, 10] = ff[j, d]
    start_weight, velocity_prior, goal_prior = consts[0], consts[1], consts[2]
    for r in range(lo.shape[0]):
        duration = 1.0 / taus[r]
        for k in range(lo[r], hi[r] + 1):
            j = start[r] + k - lo[r]
            for d in range(n_dof):
                a00, a01, a02, a11, a12, a22 = normal_matrix(
                    xx,
                    j,
                    d,
                    duration,
                    noise[d],
                    anchored[d],
                    learned,
                    start_weight,
                    velocity_prior,
                    goal_prior,
                )
                # where the factor is rejected the entry keeps the matrix itself
                out[j, d, 1] = a00
                out[j, d, 2] = a01
                out[j, d, 3] = a02
                out[j, d, 4] = a11
                out[j, d, 5] = a12
                out[j, d, 6] = a22
                l00 = np.sqrt(a00) if a00 > 0.0 else 0.0
                if l00 == 0.0:
                    continue
                l10 = a01 / l00
                l20 = a02 / l00
                q11 = a11 - l10 * l10
                l11 = np.sqrt(q11) if q11 > 0.0 else 0.0
                if not l11 > 1e-8 * l00:
                    continue
                l21 = (a12 - l20 * l10) / l11
                q22 = a22 - l20 * l20 - l21 * l21
                l22 = np.sqrt(q22) if q22 > 0.0 else 0.0
                if not l22 > 1e-8 * l00:
                    continue
                out[j, d, 0] = 1.0
                out[j, d, 1] = l10
                out[j, d, 2] = l20
                out[j, d, 3] = l21
                out[j, d, 4] = 1.0 / l00
                out[j, d, 5] = 1.0 / l11
                out[j, d, 6] = 1.0 / l22
    return out


@njit(cache=True, nogil=True, inline="always")
def normal_matrix(
    xx, j, d, duration, nz, anchored, learned, start_weight, velocity_prior, goal_prior
):
    """Upper triangle of ``Sxx + 1e-9 trace(Sxx) I (+ prior precision)`` of one entry."""
    a00 = xx[j, d, 0]
    a01 = xx[j, d, 1]
    a02 = xx[j, d, 2]
    a11 = xx[j, d, 3]
    a12 = xx[j, d, 4]
    a22 = xx[j, d, 5]
    ridge = 1e-9 * (a00 + a11 + a22)
    a00 += ridge
    a11 += ridge
    a22 += ridge
    if learned:
        a11 += start_weight
        a22 += nz * duration * duration / (velocity_prior * velocity_prior)
        if anchored:
            w = nz / (goal_prior * goal_prior)
            a00 += w
            a01 -= w
            a11 += w
    return a00, a01, a02, a11, a12, a22
