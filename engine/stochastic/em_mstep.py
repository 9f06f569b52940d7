"""The M-step of :mod:`engine.stochastic.em`: conditional maximisation of ``Q(theta)``.

From the smoothed moments (:class:`_Moments`) of the E-step, :func:`_m_step` updates
``(tau, g)`` at the old noise -- jointly or the paper's ``tau`` then ``g``
(:func:`_quadratic`, :func:`_tau_goal_step`) -- and then ``Q`` and ``R`` at the new
``(tau, g)`` (:func:`_noise_step`). See :mod:`engine.stochastic.em` for the derivation and
the choice between the joint and the sequential update.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.stochastic.em_problem import _model, _Params, _Problem
from engine.stochastic.lds import a2_matrix, b_vector, input_coefficients

FloatArray = NDArray[np.float64]

#: Smallest standard deviation of ``R`` and of each ``Q`` diagonal, relative to the extent.
MIN_SD_RATIO = 1e-6


@dataclass(frozen=True)
class _Moments:
    """Smoothed sufficient statistics; index ``t`` runs over transitions ``1 .. T-1``."""

    m0: FloatArray  # (T-1, D, 2) E[s_{t-1}]
    m1: FloatArray  # (T-1, D, 2) E[s_t]
    s00: FloatArray  # (T-1, D, 2, 2) E[s_{t-1} s_{t-1}^T]
    s11: FloatArray  # (T-1, D, 2, 2) E[s_t s_t^T]
    s10: FloatArray  # (T-1, D, 2, 2) E[s_t s_{t-1}^T]
    p_mean: FloatArray  # (T, D) E[p_t]
    p_var: FloatArray  # (T, D) Var[p_t]


def _quadratic(prob: _Problem, par: _Params, mom: _Moments) -> tuple[FloatArray, FloatArray]:
    """``-2 Q(theta) = sum_d theta_d^T G_d theta_d - 2 h_d^T theta_d + const``.

    ``theta_d = (tau, tau g_d)``, phase at ``par.tau``. Returns ``G`` (D, 2, 2), ``h`` (D, 2).
    """
    pr = prob.primitive
    T = prob.y.shape[0]
    co = input_coefficients(pr, par.tau, prob.start, prob.dt, T)
    c, k = co.c[:-1], co.k[:-1]  # (T-1, D), the input u_{t-1}
    A2 = a2_matrix(prob.dt, pr.alpha_z, pr.beta_z)
    b = b_vector(prob.dt)
    Qi = np.linalg.inv(par.q)  # (D, 2, 2)
    QA = Qi @ A2  # (D, 2, 2)
    AQA = A2.T @ QA  # (D, 2, 2)
    bQ = np.einsum("i,dij->dj", b, Qi)  # (D, 2)
    bQb = bQ @ b  # (D,)
    bQA = np.einsum("i,dij->dj", b, QA)  # (D, 2)
    s00 = mom.s00.sum(axis=0)
    s10 = mom.s10.sum(axis=0)
    dm = mom.m1 - mom.m0
    G = np.empty((prob.y.shape[1], 2, 2))
    G[:, 0, 0] = (
        np.einsum("dij,dij->d", AQA, s00)
        + 2.0 * np.einsum("dj,dj->d", bQA, np.einsum("td,tdj->dj", k, mom.m0))
        + bQb * np.sum(k * k, axis=0)
    )
    G[:, 0, 1] = np.einsum("dj,dj->d", bQA, np.einsum("td,tdj->dj", c, mom.m0)) + bQb * np.sum(
        c * k, axis=0
    )
    G[:, 1, 0] = G[:, 0, 1]
    G[:, 1, 1] = bQb * np.sum(c * c, axis=0)
    h = np.empty((prob.y.shape[1], 2))
    h[:, 0] = np.einsum("dij,dij->d", QA, s10 - s00) + np.einsum(
        "dj,dj->d", bQ, np.einsum("td,tdj->dj", k, dm)
    )
    h[:, 1] = np.einsum("dj,dj->d", bQ, np.einsum("td,tdj->dj", c, dm))
    return G, h


def _tau_goal_step(
    G: FloatArray, h: FloatArray, par: _Params, *, fit_tau: bool, fit_goal: bool, joint: bool
) -> tuple[float, FloatArray]:
    """Maximise the quadratic over ``(tau, g)`` (jointly, or tau then g)."""
    tau, goal = par.tau, par.goal
    if fit_tau and fit_goal and joint:
        d = G.shape[0]
        A = np.zeros((d + 1, d + 1))
        A[0, 0] = G[:, 0, 0].sum()
        A[0, 1:] = A[1:, 0] = G[:, 0, 1]
        A[1:, 1:] = np.diag(G[:, 1, 1])
        rhs = np.concatenate([[h[:, 0].sum()], h[:, 1]])
        theta = np.linalg.solve(A, rhs)
        return float(theta[0]), theta[1:] / theta[0]
    if fit_tau:  # g fixed: tau = Sigma1 / Sigma2
        num = np.sum(h[:, 0] + goal * h[:, 1])
        den = np.sum(G[:, 0, 0] + 2.0 * goal * G[:, 0, 1] + goal**2 * G[:, 1, 1])
        tau = float(num / den)
    if fit_goal:  # tau fixed: w = tau g
        goal = (h[:, 1] - G[:, 0, 1] * tau) / (G[:, 1, 1] * tau)
    return tau, goal


def _noise_step(
    prob: _Problem, par: _Params, mom: _Moments, *, fit_q: bool, fit_r: bool
) -> tuple[FloatArray, FloatArray]:
    floor = (MIN_SD_RATIO * prob.extent) ** 2
    q, r = par.q, par.r
    if fit_q:
        model, inputs = _model(prob, par)
        F = model.transition[0]
        Fs01 = np.einsum("ij,tdkj->tdik", F, mom.s10)  # F E[s_{t-1} s_t^T]
        e_rr = (
            mom.s11
            - Fs01
            - np.swapaxes(Fs01, -1, -2)
            + np.einsum("ij,tdjk,lk->tdil", F, mom.s00, F)
        )
        mres = mom.m1 - np.einsum("ij,tdj->tdi", F, mom.m0)
        e_rr = e_rr - np.einsum("tdi,tdj->tdij", mres, inputs)
        e_rr = e_rr - np.einsum("tdi,tdj->tdij", inputs, mres)
        e_rr = e_rr + np.einsum("tdi,tdj->tdij", inputs, inputs)
        q = e_rr.mean(axis=0)
        q = 0.5 * (q + np.swapaxes(q, -1, -2))
        if prob.q_form == "diag":
            q = np.einsum("dii->di", q)[:, :, None] * np.eye(2)
        q = q + floor * np.eye(2)
    if fit_r:
        seen = np.isfinite(prob.y)
        res = np.where(seen, (prob.y - mom.p_mean) ** 2 + mom.p_var, 0.0)
        r = np.maximum(res.sum(axis=0) / np.maximum(seen.sum(axis=0), 1), floor)
    return q, r


def _m_step(
    prob: _Problem,
    par: _Params,
    mom: _Moments,
    *,
    joint: bool,
    fit_tau: bool,
    fit_goal: bool,
    fit_q: bool,
    fit_r: bool,
) -> _Params:
    """One ECM step: ``(tau, g)`` at the old noise, then ``Q, R`` at the new ``(tau, g)``."""
    tau, goal = par.tau, par.goal
    if fit_tau or fit_goal:
        G, h = _quadratic(prob, par, mom)
        tau, goal = _tau_goal_step(G, h, par, fit_tau=fit_tau, fit_goal=fit_goal, joint=joint)
        if not (np.isfinite(tau) and tau > 0 and np.all(np.isfinite(goal))):
            tau, goal = par.tau, par.goal
    q, r = _noise_step(prob, _Params(tau, goal, par.q, par.r), mom, fit_q=fit_q, fit_r=fit_r)
    return _Params(tau, goal, q, r)
