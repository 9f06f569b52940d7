"""Step 1: candidate cut points, the local minima of ``h(t) = v(t)^2 + v'(t)^2``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import local_minima, smoothed_velocity, velocity_profile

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
