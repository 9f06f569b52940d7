"""Bring demonstrations to a common phase before their weights are averaged.

Demonstrations of one movement differ in timing: the same feature (a turning point, the
bottom of a stroke) comes at different fractions of each. Fitted at their own
durations and averaged unaligned, their forcing terms partly cancel and the primitive
comes out blurred, with a smaller amplitude than any of them. So each demonstration is
first warped in time onto a reference:

1. every demonstration is resampled to :data:`GRID` points of normalised time, relative
   to its first sample and divided by its extent;
2. the reference is their mean; each demonstration is aligned to it by dynamic time
   warping inside a band of :data:`BAND` of the grid, and its warp (reference time to
   own time) is smoothed and made strictly increasing, so the warped demonstration
   keeps a smooth velocity;
3. the reference becomes the mean of the warped demonstrations, and step 2 is repeated
   (:data:`ITERATIONS` times in all).

A warped demonstration keeps its duration, start and end; only what happens when
inside it moves.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Points of normalised time the demonstrations are compared on.
GRID = 100
#: Half-width of the warping band, as a share of the grid.
BAND = 0.2
#: Rounds of warping onto the mean.
ITERATIONS = 2
#: Width of the moving average that smooths a warp, as a share of the grid.
SMOOTHING = 0.15


@njit(cache=True, nogil=True)
def _dtw_path(a: FloatArray, b: FloatArray, band: int) -> NDArray[np.int64]:
    """Warping path of ``a`` (m, d) onto ``b`` (m, d) in a band: pairs (i, j), shape (k, 2)."""
    m = a.shape[0]
    inf = np.inf
    cost = np.full((m, m), inf)
    for i in range(m):
        lo = max(0, i - band)
        hi = min(m, i + band + 1)
        for j in range(lo, hi):
            c = 0.0
            for k in range(a.shape[1]):
                diff = a[i, k] - b[j, k]
                c += diff * diff
            if i == 0 and j == 0:
                cost[i, j] = c
                continue
            best = inf
            if i > 0 and cost[i - 1, j] < best:
                best = cost[i - 1, j]
            if j > 0 and cost[i, j - 1] < best:
                best = cost[i, j - 1]
            if i > 0 and j > 0 and cost[i - 1, j - 1] < best:
                best = cost[i - 1, j - 1]
            cost[i, j] = c + best
    path = np.empty((2 * m, 2), dtype=np.int64)
    i, j, k = m - 1, m - 1, 0
    while True:
        path[k, 0] = i
        path[k, 1] = j
        k += 1
        if i == 0 and j == 0:
            break
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            d = cost[i - 1, j - 1]
            u = cost[i - 1, j]
            left = cost[i, j - 1]
            if d <= u and d <= left:
                i -= 1
                j -= 1
            elif u <= left:
                i -= 1
            else:
                j -= 1
    return path[:k][::-1].copy()


def _normalised(d: FloatArray, grid: FloatArray) -> FloatArray:
    """``d`` on the normalised-time grid, relative to its start and over its extent."""
    t = np.linspace(0.0, 1.0, d.shape[0])
    ext = max(float(np.max(np.ptp(d, axis=0))), 1e-300)
    rel = (d - d[0]) / ext
    return np.column_stack([np.interp(grid, t, rel[:, k]) for k in range(d.shape[1])])


def _warp(own: FloatArray, ref: FloatArray, band: int) -> FloatArray:
    """Smooth, strictly increasing map from reference time to own time on the grid."""
    path = _dtw_path(ref, own, band)
    m = ref.shape[0]
    w = np.zeros(m)
    np.maximum.at(w, path[:, 0], path[:, 1].astype(float))
    width = max(3, int(round(SMOOTHING * m)) | 1)
    # odd reflection keeps the warp's slope at both ends
    padded = np.pad(w, width // 2, mode="reflect", reflect_type="odd")
    w = np.convolve(padded, np.ones(width) / width, mode="valid")
    w = (w - w[0]) / max(w[-1] - w[0], 1e-12) * (m - 1)
    # strictly increasing: at least a fifth of the reference's pace everywhere
    w = np.maximum.accumulate(w + 0.2 * np.arange(m)) - 0.2 * np.arange(m)
    w = (w - w[0]) / max(w[-1] - w[0], 1e-12)
    return w


def align_demonstrations(demonstrations: Sequence[FloatArray]) -> list[FloatArray]:
    """The demonstrations warped in time onto their common phase.

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)

    Returns
    -------
    list of ndarray
        Same shapes, starts and ends; fewer than 3 demonstrations come back unchanged.
    """
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    if len(demos) < 3:
        return demos
    grid = np.linspace(0.0, 1.0, GRID)
    band = max(1, int(round(BAND * GRID)))
    norm = [_normalised(d, grid) for d in demos]
    warps = [grid.copy() for _ in demos]
    for _ in range(ITERATIONS):
        warped = [
            np.column_stack([np.interp(w, grid, x[:, k]) for k in range(x.shape[1])])
            for x, w in zip(norm, warps, strict=True)
        ]
        ref = np.mean(warped, axis=0)
        warps = [_warp(x, ref, band) for x in norm]
    out = []
    for d, w in zip(demos, warps, strict=True):
        n = d.shape[0]
        t = np.linspace(0.0, 1.0, n)
        own_t = np.interp(t, grid, w)  # for each output sample, the time it comes from
        out.append(np.column_stack([np.interp(own_t, t, d[:, k]) for k in range(d.shape[1])]))
    return out
