"""Velocity and the speed profile of a recording, from Savitzky-Golay filters.

The candidate cuts (:mod:`engine.segmentation.candidates`), the completion of a piece
(:mod:`engine.primitives.completion`) and the matcher's start velocities
(:mod:`engine.matching.matcher`) all differentiate a recording the same way, so the
filters live here, below all of them.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.signal import savgol_filter

FloatArray = NDArray[np.float64]


def _window(n: int, dt: float, smoothing: float) -> tuple[int, int]:
    win = int(round(smoothing / dt)) | 1
    win = max(5, win)
    if win > n:
        win = n if n % 2 == 1 else n - 1
    return win, min(3, win - 1)


def smoothed_velocity(y: FloatArray, dt: float, *, smoothing: float = 0.07) -> FloatArray:
    """Velocity in units per second from a Savitzky-Golay filter, shape (n, n_dof)."""
    win, order = _window(y.shape[0], dt, smoothing)
    return savgol_filter(y, win, order, deriv=1, delta=dt, axis=0)


def velocity_profile(v: FloatArray, dt: float, *, smoothing: float = 0.07) -> FloatArray:
    """:func:`~engine.segmentation.candidates.cut_profile` from the velocity
    :func:`smoothed_velocity` returns.

    Parameters
    ----------
    v : ndarray, shape (n, n_dof)
        Velocity in units per second.
    dt : float
        Sample period in seconds.

    Returns
    -------
    ndarray, shape (n,)
    """
    win, order = _window(v.shape[0], dt, smoothing)
    speed = np.sqrt(np.sum(v**2, axis=1))
    accel = savgol_filter(speed, win, order, deriv=1, delta=dt)
    v2 = speed**2
    a2 = accel**2
    return v2 / max(float(v2.mean()), 1e-300) + a2 / max(float(a2.mean()), 1e-300)


def local_minima(h: FloatArray) -> NDArray[np.int64]:
    """Indices of the interior local minima of ``h`` (plateaus give their middle)."""
    return _local_minima(np.ascontiguousarray(h, dtype=np.float64))


@njit(cache=True, nogil=True)
def _local_minima(h: FloatArray) -> NDArray[np.int64]:
    n = h.shape[0]
    out = np.empty(max(n // 2, 1), dtype=np.int64)
    n_out = 0
    i = 1
    while i < n - 1:
        if h[i] < h[i - 1]:
            j = i
            while j + 1 < n and h[j + 1] == h[i]:
                j += 1
            if j + 1 < n and h[j + 1] > h[i]:
                out[n_out] = (i + j) // 2
                n_out += 1
            i = j + 1
        else:
            i += 1
    return out[:n_out].copy()
