"""The compiled scoring pass (numba): the engine's hot loop.

The running least-squares fit of ``(g, p0, v0)`` behind every piece score
(:func:`shared_sums` and :func:`score_pieces`, used by :mod:`engine.matching.scoring`) on the
data-independent tables of :mod:`engine.matching.table_kernels`. Each computes what its docstring
states, equal to the numpy formulation up to rounding; the tests compare both with
numpy references (``tests/engine/reference_scoring.py``).

Compiled functions are cached on disk (``cache=True``), so a process compiles them
once per machine; set ``NUMBA_CACHE_DIR`` where the package directory is read-only.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from engine.matching.phase_groups import combine_groups, group_scratch, grouped_best

FloatArray = NDArray[np.float64]


@njit(cache=True, nogil=True)
def _solve3(a: FloatArray, b: FloatArray, x: FloatArray) -> None:
    """Solve the 3x3 system ``a x = b`` in place by LU with partial pivoting."""
    for c in range(3):
        p = c
        big = abs(a[c, c])
        for i in range(c + 1, 3):
            if abs(a[i, c]) > big:
                big = abs(a[i, c])
                p = i
        if p != c:
            for j in range(3):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            b[c], b[p] = b[p], b[c]
        for i in range(c + 1, 3):
            m = a[i, c] / a[c, c]
            for j in range(c + 1, 3):
                a[i, j] -= m * a[c, j]
            b[i] -= m * b[c]
    for i in range(2, -1, -1):
        s = b[i]
        for j in range(i + 1, 3):
            s -= a[i, j] * x[j]
        x[i] = s / a[i, i]


@njit(cache=True, nogil=True)
def shared_sums(
    step: FloatArray,
    hom_p: FloatArray,
    hom_v: FloatArray,
    yt: FloatArray,
    klim: NDArray[np.int64],
    kfirst: NDArray[np.int64],
    width: int,
) -> FloatArray:
    """Prefix sums of ``step * y``, ``hom_p * y`` and ``hom_v * y`` per ``tau`` and start.

    Only the sums some row can read are kept: those of row ``t`` at ``kfirst[t] ..
    klim[t] - 1``.

    Parameters
    ----------
    step, hom_p, hom_v : ndarray, shape (n_base, n_steps)
    yt : ndarray, shape (n_dof, L, n_starts)
        The pieces (zero beyond each piece's end).
    klim : ndarray of int, shape (n_base,)
        Number of samples to sum per row (at most ``L``).
    kfirst : ndarray of int, shape (n_base,)
        First sum kept per row.
    width : int
        At least ``max(klim - kfirst)``.

    Returns
    -------
    ndarray, shape (n_base, width, n_starts, n_dof, 3)
        ``out[t, k - kfirst[t], s, d]`` sums samples ``0 .. k`` of start ``s``; the rest
        is left unset. Laid out so that one ``tau``'s sums for every start and length are
        close in memory.
    """
    n_base = step.shape[0]
    n_dof, n, n_starts = yt.shape
    out = np.empty((n_base, width, n_starts, n_dof, 3))
    acc = np.zeros((n_starts, 3))
    for t in range(n_base):
        k0 = kfirst[t]
        for d in range(n_dof):
            for s in range(n_starts):
                acc[s, 0] = 0.0
                acc[s, 1] = 0.0
                acc[s, 2] = 0.0
            for k in range(klim[t]):
                st = step[t, k]
                hp = hom_p[t, k]
                hv = hom_v[t, k]
                for s in range(n_starts):
                    yk = yt[d, k, s]
                    acc[s, 0] += st * yk
                    acc[s, 1] += hp * yk
                    acc[s, 2] += hv * yk
                if k >= k0:
                    for s in range(n_starts):
                        out[t, k - k0, s, d, 0] = acc[s, 0]
                        out[t, k - k0, s, d, 1] = acc[s, 1]
                        out[t, k - k0, s, d, 2] = acc[s, 2]
    return out


@njit(cache=True, nogil=True)
def score_pieces(
    yt: FloatArray,
    y2: FloatArray,
    lengths: NDArray[np.int64],
    n_ends: NDArray[np.int64],
    ext: FloatArray,
    vm: FloatArray,
    scale: float,
    floor: float,
    learned: bool,
    taus: FloatArray,
    phase0: FloatArray,
    dt: float,
    base: NDArray[np.int64],
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    start: NDArray[np.int64],
    shared: FloatArray,
    kfirst: NDArray[np.int64],
    force: FloatArray,
    factors: FloatArray,
    az_bz: FloatArray,
    scaled: NDArray[np.bool_],
    dg: FloatArray,
    noise: FloatArray,
    anchored: NDArray[np.bool_],
    anchor: FloatArray,
    row_cost: FloatArray,
    offset_mean: FloatArray,
    offset_inv: FloatArray,
    group: NDArray[np.int64],
    n_group: NDArray[np.int64],
    consts: FloatArray,
    p_from: int,
    out_score: FloatArray,
    out_row: NDArray[np.int64],
    out_theta: FloatArray,
    out_misfit: FloatArray,
    out_prior: FloatArray,
) -> None:
    """Best ``tau`` row of every primitive for every piece end, for several starts.

    For row ``r`` and length ``h`` the normal equations of DOF ``d`` are
    ``(Sxx + ridge + lam) theta = Sxy + b`` with ``Sxx = sum_k X_k X_k^T``,
    ``Sxy = sum_k X_k (y_k - F_k)`` over the first ``h`` samples and
    ``ridge = 1e-9 trace(Sxx) I``; the residual is ``Syy + q - (Sxy + b) . theta`` with
    ``Syy = sum_k (y_k - F_k)^2``. The data-independent sums (``Sxx``, ``sum X F``,
    ``sum F^2``) come from tables; ``sum X y`` is assembled from the primitive-independent
    ``shared`` sums and one running sum of ``force * y`` per row. Rows are the outer
    loop and primitives the next, so a row's window of ``shared`` is read from memory
    once for every primitive; starts are the inner loop of the running sums, so each
    row of ``force`` is read once for all of them. Where a normal matrix was refused a
    factor, the entry holds the matrix and the system is solved by pivoted elimination.

    Parameters
    ----------
    yt : ndarray, shape (n_dof, L, n_starts)
        The pieces relative to their first samples (zero beyond each piece's end).
    y2 : ndarray, shape (n_starts, L, n_dof)
        Prefix sums of the pieces' squares.
    lengths : ndarray of int, shape (n_starts, max_ends)
        Ascending piece lengths per start (the first ``n_ends[s]`` are used).
    n_ends : ndarray of int, shape (n_starts,)
    ext : ndarray, shape (n_starts, max_ends)
        Extent of each piece.
    vm : ndarray, shape (n_starts, n_dof)
        Observed start velocity (the prior mean of ``v0``).
    taus, phase0 : ndarray, shape (n_rows,)
    base : ndarray of int, shape (n_rows,)
        Row of ``shared`` per row.
    lo, hi, start : ndarray of int, shape (n_rows,)
        Admissible ``h - 1`` per row and the row's offset into the tables.
    shared : ndarray, shape (n_base, width, n_starts, n_dof, 3)
        From :func:`shared_sums`: sample ``k`` of base row ``t`` at ``k - kfirst[t]``.
    kfirst : ndarray of int, shape (n_base,)
        First length index kept in ``shared`` per base row.
    force : ndarray, shape (n_prim, n_rows, n_dof, n_steps)
    factors : ndarray, shape (n_prim, total, n_dof, 12)
        From :func:`engine.matching.table_kernels.factor_tables`: the factor (or the matrix), ``sum
        X F`` and ``sum F^2`` of each entry, side by side so that one entry is a few
        adjacent cache lines.
    az_bz : ndarray, shape (n_prim,)
    scaled, dg, noise, anchored, anchor : ndarray, shape (n_prim, n_dof)
    row_cost : ndarray, shape (n_prim, n_rows)
        Cost of each primitive's rows in score-seconds (its duration prior, see
        :mod:`engine.matching.priors`); ``inf``: the row is not scored for it.
    offset_mean, offset_inv : ndarray, shape (n_prim, n_dof)
        Goal-offset prior per DOF: mean of ``(g - p0) / extent`` and one over its spread
        (0: no prior on that DOF); its cost ``consts[5] * mean_d z**2 / 2`` score-seconds
        is taken off each fit's score before rows are compared.
    group : ndarray of int, shape (n_prim, n_dof)
        Phase group of each DOF (``0 .. n_group[p] - 1``). A primitive with one group
        fits one row to all its DOF; with several, each group takes its own best row
        (its own ``tau`` and phase offset: two arms that keep their own timing), and the
        piece's score, misfit and prior are the DOF-weighted means of the groups'. Its
        ``out_row`` is the row of its largest group (the first of equal ones).
    n_group : ndarray of int, shape (n_prim,)
    consts : ndarray, shape (6,)
        ``START_WEIGHT, VELOCITY_PRIOR, GOAL_PRIOR, OFFSET_COST, NOISE_FLOOR,
        OFFSET_WEIGHT`` (see :func:`engine.matching.scoring.model_constants`).
    p_from : int
        First primitive to score.
    out_score, out_row, out_misfit, out_prior : ndarray, shape (n_starts, n_prim, max_ends)
        ``out_prior`` is the part of the score the priors took (row cost and goal-offset
        cost, per sample).
    out_theta : ndarray, shape (n_starts, n_prim, max_ends, n_dof, 3)
        Where no row is admissible: score -inf, row 0, misfit inf, theta 0.
    """
    n_prim = force.shape[0]
    n_rows = taus.shape[0]
    n_starts = yt.shape[2]
    n_dof = yt.shape[0]
    max_ends = lengths.shape[1]
    velocity_prior = consts[1]
    goal_prior = consts[2]
    offset_cost = consts[3]
    offset_weight = consts[5]
    log_2pie = np.log(2.0 * np.pi * np.e)
    a = np.zeros((3, 3))
    rhs = np.zeros(3)
    th = np.zeros((n_dof, 3))
    zs = np.zeros((n_dof, 3))
    sf = np.zeros(n_dof)
    log_var = np.zeros((n_prim, n_starts, max_ends))
    e_lo = np.zeros(n_starts, dtype=np.int64)
    e_hi = np.zeros(n_starts, dtype=np.int64)
    acc_s = np.zeros(n_starts)
    cum = np.zeros((n_dof, yt.shape[1], n_starts))
    need = np.zeros(yt.shape[1], dtype=np.bool_)
    stops = np.zeros(yt.shape[1], dtype=np.int64)
    # the best row per phase group of grouped primitives (unused for one group)
    grouped, g_score, g_row, g_misfit, g_prior, g_tot, g_chi, g_cnt, g_oc = group_scratch(
        n_starts, n_prim, max_ends, n_group, p_from
    )
    for p in range(p_from, n_prim):
        for s in range(n_starts):
            for e in range(n_ends[s]):
                if learned:
                    acc = 0.0
                    for d in range(n_dof):
                        v = noise[p, d] * ext[s, e] * ext[s, e]
                        acc += np.log(2.0 * np.pi * v / (scale * scale))
                    log_var[p, s, e] = acc
                out_score[s, p, e] = -np.inf
                out_row[s, p, e] = 0
                out_misfit[s, p, e] = np.inf
                out_prior[s, p, e] = 0.0
                for d in range(n_dof):
                    for i in range(3):
                        out_theta[s, p, e, d, i] = 0.0
    # Rows outermost, primitives inside: a row's window of the shared sums is read from
    # memory once for every primitive. Each (start, primitive, end) still sees the rows
    # in ascending order, so the pruning and the ties resolve as in any other order.
    for r in range(n_rows):
        t = base[r]
        tau = taus[r]
        # admissible ends of this row per start: lengths[s, e_lo[s] : e_hi[s]]
        h_all = 0
        for s in range(n_starts):
            e0 = 0
            while e0 < n_ends[s] and lengths[s, e0] - 1 < lo[r]:
                e0 += 1
            e1 = e0
            while e1 < n_ends[s] and lengths[s, e1] - 1 <= hi[r]:
                e1 += 1
            e_lo[s] = e0
            e_hi[s] = e1
            if e1 > e0 and lengths[s, e1 - 1] > h_all:
                h_all = lengths[s, e1 - 1]
        if h_all == 0:
            continue
        # the samples at which some start has an admissible end: the running sums below
        # are stored only there
        for j in range(h_all):
            need[j] = False
        for s in range(n_starts):
            for e in range(e_lo[s], e_hi[s]):
                need[lengths[s, e] - 1] = True
        n_stops = 0
        for j in range(h_all):
            if need[j]:
                stops[n_stops] = j
                n_stops += 1
        # The entries this row reads are scattered over its window of the tables and of
        # the shared sums; one sequential sweep first brings them into cache (the
        # scattered reads were bound by memory latency).
        k0 = kfirst[t]
        touch = 0.0
        for k in range(lo[r], min(hi[r] + 1, yt.shape[1])):
            for s in range(n_starts):
                touch += shared[t, k - k0, s, 0, 0]
        for p in range(p_from, n_prim):
            rc = row_cost[p, r]
            if rc == np.inf:
                continue
            # running sums of force * y for all starts at once (starts innermost: the
            # loop vectorises, and each start's sum is still taken in sample order)
            # Four samples per pass over the starts (the sum is still taken in sample
            # order, so it is bit for bit the plain running sum); stored at the stops.
            for d in range(n_dof):
                for s in range(n_starts):
                    acc_s[s] = 0.0
                j = 0
                for q in range(n_stops):
                    j1 = stops[q] + 1
                    while j + 4 <= j1:
                        f0 = force[p, r, d, j]
                        f1 = force[p, r, d, j + 1]
                        f2 = force[p, r, d, j + 2]
                        f3 = force[p, r, d, j + 3]
                        for s in range(n_starts):
                            acc_s[s] = (
                                acc_s[s]
                                + f0 * yt[d, j, s]
                                + f1 * yt[d, j + 1, s]
                                + f2 * yt[d, j + 2, s]
                                + f3 * yt[d, j + 3, s]
                            )
                        j += 4
                    while j < j1:
                        fj = force[p, r, d, j]
                        for s in range(n_starts):
                            acc_s[s] += fj * yt[d, j, s]
                        j += 1
                    for s in range(n_starts):
                        cum[d, j1 - 1, s] = acc_s[s]
            for j in range(start[r], start[r] + hi[r] - lo[r] + 1):
                for d in range(n_dof):
                    touch += factors[p, j, d, 0] + factors[p, j, d, 8]
            if touch != touch:  # NaN: never true for finite tables; keeps the sweeps
                out_row[0, p, 0] = 0
            for s in range(n_starts):
                for e in range(e_lo[s], e_hi[s]):
                    h = lengths[s, e]
                    for d in range(n_dof):
                        sf[d] = cum[d, h - 1, s]
                    k = h - 1
                    idx = start[r] + (k - lo[r])
                    total = 0.0
                    chi_sum = 0.0
                    pen = (offset_cost * phase0[r] + rc) / ((h - 1) * dt)
                    pruned = False
                    multi = n_group[p] > 1
                    if multi:
                        for gg in range(n_group[p]):
                            g_tot[gg] = 0.0
                            g_chi[gg] = 0.0
                            g_cnt[gg] = 0.0
                    for d in range(n_dof):
                        if scaled[p, d]:
                            fg = sf[d] / dg[p, d]
                            sfy = 0.0
                        else:
                            fg = 0.0
                            sfy = sf[d]
                        b0 = az_bz[p] * shared[t, k - k0, s, d, 0] + fg - factors[p, idx, d, 7]
                        b1 = shared[t, k - k0, s, d, 1] - fg - factors[p, idx, d, 8]
                        b2 = shared[t, k - k0, s, d, 2] - factors[p, idx, d, 9]
                        yy = y2[s, k, d] - 2.0 * sfy + factors[p, idx, d, 10]
                        var = 1.0
                        if learned:
                            nz = noise[p, d]
                            var = nz * ext[s, e] * ext[s, e]
                            duration = 1.0 / tau
                            wv = nz * duration * duration / (velocity_prior * velocity_prior)
                            b2 += wv * vm[s, d]
                            yy += wv * vm[s, d] * vm[s, d]
                            if anchored[p, d]:
                                w = nz / (goal_prior * goal_prior)
                                m = anchor[p, d]
                                b0 += w * m
                                b1 -= w * m
                                yy += w * m * m
                        if factors[p, idx, d, 0] == 1.0:
                            # A = L L^T (factored once per primitive): b . theta = |L^-1 b|^2;
                            # theta itself is back-substituted only for a row that wins.
                            z0 = b0 * factors[p, idx, d, 4]
                            z1 = (b1 - factors[p, idx, d, 1] * z0) * factors[p, idx, d, 5]
                            z2 = (
                                b2 - factors[p, idx, d, 2] * z0 - factors[p, idx, d, 3] * z1
                            ) * factors[p, idx, d, 6]
                            sse = yy - (z0 * z0 + z1 * z1 + z2 * z2)
                            zs[d, 0] = z0
                            zs[d, 1] = z1
                            zs[d, 2] = z2
                        else:  # nearly singular: pivoted elimination
                            a00 = factors[p, idx, d, 1]
                            a01 = factors[p, idx, d, 2]
                            a02 = factors[p, idx, d, 3]
                            a11 = factors[p, idx, d, 4]
                            a12 = factors[p, idx, d, 5]
                            a22 = factors[p, idx, d, 6]
                            a[0, 0] = a00
                            a[0, 1] = a01
                            a[0, 2] = a02
                            a[1, 0] = a01
                            a[1, 1] = a11
                            a[1, 2] = a12
                            a[2, 0] = a02
                            a[2, 1] = a12
                            a[2, 2] = a22
                            rhs[0] = b0
                            rhs[1] = b1
                            rhs[2] = b2
                            _solve3(a, rhs, th[d])
                            sse = yy - (b0 * th[d, 0] + b1 * th[d, 1] + b2 * th[d, 2])
                        if sse < 0.0:
                            sse = 0.0
                        if multi:  # per phase group, no pruning
                            gg = group[p, d]
                            g_cnt[gg] += 1.0
                            if learned:
                                c = sse / (h * var)
                                g_chi[gg] += c
                                g_tot[gg] += np.log(2.0 * np.pi * var / (scale * scale)) + c
                            else:
                                g_tot[gg] += np.log((sse / h + floor) / (scale * scale)) + log_2pie
                            continue
                        if learned:
                            chi_sum += sse / (h * var)
                            # chi >= 0 for the DOF still to come: stop once this row
                            # cannot beat the best row so far (the result is unchanged)
                            bound = -0.5 * ((log_var[p, s, e] + chi_sum) / n_dof) - pen
                            if d < n_dof - 1 and bound <= out_score[s, p, e]:
                                pruned = True
                                break
                        else:
                            total += np.log((sse / h + floor) / (scale * scale)) + log_2pie
                    if pruned:
                        continue
                    score = -np.inf  # a grouped primitive's groups are compared below
                    if not multi:
                        if learned:
                            total = log_var[p, s, e] + chi_sum
                        score = -0.5 * (total / n_dof) - pen
                        if score <= out_score[s, p, e]:
                            continue  # the goal-offset prior only lowers it further
                    for d in range(n_dof):
                        if factors[p, idx, d, 0] == 1.0:
                            t2 = zs[d, 2] * factors[p, idx, d, 6]
                            t1 = (zs[d, 1] - factors[p, idx, d, 3] * t2) * factors[p, idx, d, 5]
                            t0 = (
                                zs[d, 0] - factors[p, idx, d, 1] * t1 - factors[p, idx, d, 2] * t2
                            ) * factors[p, idx, d, 4]
                            th[d, 0] = t0
                            th[d, 1] = t1
                            th[d, 2] = t2
                    if multi:
                        grouped_best(
                            p, s, e, r, h, dt, rc, pen, learned, n_dof, group, n_group[p], th,
                            ext, offset_weight, offset_mean, offset_inv, g_tot, g_chi, g_cnt,
                            g_oc, g_score, g_row, g_misfit, g_prior, out_theta,
                        )  # fmt: skip
                        continue
                    oc = 0.0
                    if offset_weight > 0.0:
                        for d in range(n_dof):
                            if offset_inv[p, d] > 0.0:
                                z = ((th[d, 0] - th[d, 1]) / ext[s, e] - offset_mean[p, d]) * (
                                    offset_inv[p, d]
                                )
                                oc += z * z
                        oc = 0.5 * offset_weight * oc / n_dof / ((h - 1) * dt)
                        score -= oc
                    if score > out_score[s, p, e]:
                        out_score[s, p, e] = score
                        out_row[s, p, e] = r
                        out_misfit[s, p, e] = chi_sum / n_dof if learned else np.nan
                        out_prior[s, p, e] = rc / ((h - 1) * dt) + oc
                        for d in range(n_dof):
                            for i in range(3):
                                out_theta[s, p, e, d, i] = th[d, i]
    if grouped:
        combine_groups(
            p_from, n_prim, n_starts, n_ends, n_dof, learned, group, n_group,
            g_score, g_row, g_misfit, g_prior, out_score, out_row, out_misfit, out_prior,
            out_theta,
        )  # fmt: skip
