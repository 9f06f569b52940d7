"""Step 1: candidate cut points, the local minima of ``h(t) = v(t)^2 + v'(t)^2``."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from engine.kinematics import smoothed_velocity, velocity_profile

FloatArray = NDArray[np.float64]


def cut_profile(y: FloatArray, dt: float, *, smoothing: float = 0.07) -> FloatArray:
    """The profile ``h(t)`` whose minima are candidate cuts.

    ``v`` is the speed ``|y'|`` and ``v'`` its rate of change ``d|y'|/dt`` (not the
    magnitude of the acceleration vector, which stays large where a movement turns), both
    from Savitzky-Golay filters over ``smoothing`` seconds. Each term is divided by its mean
    over the recording, so ``h`` is dimensionless and its minima do not depend on the
    unit of length or the sample rate.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
    dt : float
        Sample period in seconds.

    Returns
    -------
    ndarray, shape (n,)
    """
    return velocity_profile(smoothed_velocity(y, dt, smoothing=smoothing), dt, smoothing=smoothing)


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


def candidate_points(y: FloatArray, dt: float, *, smoothing: float = 0.07) -> NDArray[np.int64]:
    """Candidate cut points of a recording: the local minima of :func:`cut_profile`.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
    dt : float
        Sample period in seconds.

    Returns
    -------
    ndarray of int, shape (n_candidates,)
        Sorted sample indices, excluding the first and last sample.
    """
    return local_minima(cut_profile(y, dt, smoothing=smoothing))
