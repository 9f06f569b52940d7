"""Compiled helpers of :func:`engine.matching.kernels.score_pieces` for primitives whose
groups of DOF each keep their own phase (:attr:`engine.Primitive.dof_groups`).

A row of the response bank is one ``tau`` and phase offset. A primitive with one group
fits one row to all its DOF. With several groups (two arms moving at once, each with its
own timing), :func:`grouped_best` keeps, per piece, the best row of each group: its score
is the group's DOF mean of the per-DOF log-likelihood terms, less the row's duration and
phase-offset costs and the group's goal-offset prior. :func:`combine_groups` then gives
the piece the DOF-weighted means of its groups' scores, misfits and priors, each DOF the
theta of its group's row, and the row of the largest group (the first of equal ones).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def group_scratch(n_starts, n_prim, max_ends, n_group, p_from):
    """Whether any primitive from ``p_from`` on is grouped, and the arrays of the best
    row per (start, primitive, group, end): score, row, misfit, prior; then the per-group
    sums of one fit: log-likelihood terms, chi-square, DOF count, goal-offset z**2."""
    n_g = 1
    for p in range(p_from, n_prim):
        n_g = max(n_g, n_group[p])
    shape = (n_starts, n_prim, n_g, max_ends) if n_g > 1 else (1, 1, 1, 1)
    return (
        n_g > 1,
        np.full(shape, -np.inf),
        np.zeros(shape, dtype=np.int64),
        np.zeros(shape),
        np.zeros(shape),
        np.zeros(n_g),
        np.zeros(n_g),
        np.zeros(n_g),
        np.zeros(n_g),
    )


@njit(cache=True, nogil=True)
def grouped_best(
    p, s, e, r, h, dt, rc, pen, learned, n_dof, group, ng, th, ext, offset_weight,
    offset_mean, offset_inv, g_tot, g_chi, g_cnt, g_oc, g_score, g_row, g_misfit, g_prior,
    out_theta,
):  # fmt: skip
    """Row ``r`` (its ``theta`` of every DOF in ``th``) against the best row so far of
    each phase group of primitive ``p``."""
    for gg in range(ng):
        g_oc[gg] = 0.0
    if offset_weight > 0.0:
        for d in range(n_dof):
            if offset_inv[p, d] > 0.0:
                z = ((th[d, 0] - th[d, 1]) / ext[s, e] - offset_mean[p, d]) * offset_inv[p, d]
                g_oc[group[p, d]] += z * z
    span = (h - 1) * dt
    for gg in range(ng):
        oc = 0.5 * offset_weight * g_oc[gg] / g_cnt[gg] / span
        score = -0.5 * (g_tot[gg] / g_cnt[gg]) - pen - oc
        if score > g_score[s, p, gg, e]:
            g_score[s, p, gg, e] = score
            g_row[s, p, gg, e] = r
            g_misfit[s, p, gg, e] = g_chi[gg] / g_cnt[gg] if learned else np.nan
            g_prior[s, p, gg, e] = rc / span + oc
            for d in range(n_dof):
                if group[p, d] == gg:
                    for i in range(3):
                        out_theta[s, p, e, d, i] = th[d, i]


@njit(cache=True, nogil=True)
def combine_groups(
    p_from, n_prim, n_starts, n_ends, n_dof, learned, group, n_group, g_score, g_row,
    g_misfit, g_prior, out_score, out_row, out_misfit, out_prior, out_theta,
):  # fmt: skip
    """The fits of grouped primitives: DOF-weighted means of their groups' best rows."""
    for p in range(p_from, n_prim):
        ng = n_group[p]
        if ng <= 1:
            continue
        count = np.zeros(ng)
        for d in range(n_dof):
            count[group[p, d]] += 1.0
        big = 0
        for gg in range(ng):
            if count[gg] > count[big]:
                big = gg
        for s in range(n_starts):
            for e in range(n_ends[s]):
                score = 0.0
                misfit = 0.0
                prior = 0.0
                ok = True
                for gg in range(ng):
                    if g_score[s, p, gg, e] == -np.inf:
                        ok = False
                        break
                    w = count[gg] / n_dof
                    score += w * g_score[s, p, gg, e]
                    misfit += w * g_misfit[s, p, gg, e]
                    prior += w * g_prior[s, p, gg, e]
                if not ok:
                    for d in range(n_dof):
                        for i in range(3):
                            out_theta[s, p, e, d, i] = 0.0
                    continue
                out_score[s, p, e] = score
                out_row[s, p, e] = g_row[s, p, big, e]
                out_misfit[s, p, e] = misfit if learned else np.nan
                out_prior[s, p, e] = prior
