"""Velocity and the speed profile of a recording, from Savitzky-Golay filters.

The candidate cuts (:mod:`engine.segmentation.candidates`), the completion of a piece
(:mod:`engine.primitives.completion`) and the matcher's start velocities
(:mod:`engine.matching.matcher`) all differentiate a recording the same way, so the
filters live here, below all of them.

The filter is :func:`scipy.signal.savgol_filter` (``mode="interp"``) computed the same
way, call for call, with its coefficients and edge design kept per window
(:func:`savgol_derivative`): equal to scipy's bit for bit, without recomputing them for
every recording (scipy's own call took ~1 ms on a short recording, mostly that).

What a stop is lives here too, for the same reason: the speed ratio (:func:`speed_ratio`,
the speed over the largest speed nearby) that the cut prior of the search reads, and the
pauses of a demonstration (:func:`inner_stops`) that training records; and the running
extent of a piece (:func:`piece_extent`) that the scoring's noise and the pauses use.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.linalg import lstsq
from scipy.ndimage import convolve1d, maximum_filter1d
from scipy.signal import savgol_coeffs

FloatArray = NDArray[np.float64]

#: Half-width, in seconds, of the window whose largest speed a sample's speed is
#: compared with (:func:`speed_ratio`).
STOP_WINDOW = 0.3
#: A sample whose speed ratio is below this is at a full stop.
STOP_RATIO = 0.1
#: A stop is inside a movement when the path on each side of it spans at least this
#: share of the movement's extent (:func:`inner_stops`).
INNER_SHARE = 0.1


@functools.lru_cache(maxsize=32)
def _coefficients(window: int, order: int, delta: float) -> FloatArray:
    """Convolution coefficients of the first derivative, shape (window,) (read-only)."""
    c = savgol_coeffs(window, order, deriv=1, delta=delta)
    c.setflags(write=False)
    return c


@functools.lru_cache(maxsize=32)
def _edge_design(window: int, order: int) -> tuple[FloatArray, FloatArray]:
    """The column-scaled Vandermonde matrix of an edge fit, shape (window, order + 1),
    and its column scales, as scipy's ``polyfit`` builds them (read-only)."""
    x = np.arange(0, window, dtype=np.float64)
    powers = np.flip(np.arange(order + 1, dtype=np.float64))
    lhs = x[:, None] ** powers[None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    lhs.setflags(write=False)
    scale.setflags(write=False)
    return lhs, scale


def _edge_slopes(x: FloatArray, at: FloatArray, order: int, delta: float) -> FloatArray:
    """First derivative at window positions ``at`` of the polynomial fitted to ``x``.

    ``x`` has shape (window, n_columns); returns (len(at), n_columns). scipy's
    ``_fit_edge`` with ``deriv=1``: least squares on the scaled design, coefficients
    unscaled, differentiated, evaluated by Horner's rule, divided by ``delta``.
    """
    lhs, scale = _edge_design(x.shape[0], order)
    rcond = np.finfo(np.float64).eps * max(lhs.shape)
    c = lstsq(lhs, x, cond=rcond, check_finite=False)[0]
    c = (c.T / scale).T
    n = c.shape[0]
    if n <= 1:
        c = np.zeros_like(c[:1])
    else:
        c = np.array(c[:-1], copy=True)
        c *= np.arange(n - 1, 0, -1, dtype=c.dtype).reshape((n - 1,) + (1,) * (c.ndim - 1))
    i = at.reshape(-1, 1)
    out = np.zeros_like(i)
    for j in range(c.shape[0]):
        out = out * i + c[j, ...]
    return out / delta


def savgol_derivative(x: FloatArray, window: int, order: int, delta: float) -> FloatArray:
    """First derivative of ``x`` along axis 0 by a Savitzky-Golay filter.

    ``scipy.signal.savgol_filter(x, window, order, deriv=1, delta=delta, axis=0)`` (mode
    ``interp``: the first and last ``window // 2`` samples from a polynomial fitted to
    the first and last ``window`` samples), bit for bit.

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, n_columns)
        ``n >= window``.
    window : int
        Odd window length in samples.
    order : int
        Polynomial order, below ``window``.
    delta : float
        Sample spacing (s).

    Returns
    -------
    ndarray, same shape as ``x``: units of ``x`` per unit of ``delta``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = convolve1d(x, _coefficients(window, order, float(delta)), axis=0, mode="constant")
    x2 = x.reshape(x.shape[0], -1)
    y2 = y.reshape(y.shape[0], -1)
    n, half = x2.shape[0], window // 2
    y2[:half] = _edge_slopes(x2[:window], np.arange(0, half, dtype=np.float64), order, delta)
    tail = np.arange(window - half, window, dtype=np.float64)
    y2[n - half :] = _edge_slopes(x2[n - window :], tail, order, delta)
    return y


def _window(n: int, dt: float, smoothing: float) -> tuple[int, int]:
    win = int(round(smoothing / dt)) | 1
    win = max(5, win)
    if win > n:
        win = n if n % 2 == 1 else n - 1
    return win, min(3, win - 1)


def smoothed_velocity(y: FloatArray, dt: float, *, smoothing: float = 0.07) -> FloatArray:
    """Velocity in units per second from a Savitzky-Golay filter, shape (n, n_dof)."""
    win, order = _window(y.shape[0], dt, smoothing)
    return savgol_derivative(y, win, order, dt)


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
    accel = savgol_derivative(speed, win, order, dt)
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


def speed_and_peak(
    velocity: FloatArray, dt: float, window: float = STOP_WINDOW
) -> tuple[FloatArray, FloatArray]:
    """Speed per sample and the largest speed within ``window`` seconds of each sample.

    Parameters
    ----------
    velocity : ndarray, shape (n_samples, n_dof)

    Returns
    -------
    (ndarray, ndarray), each shape (n_samples,)
    """
    speed = np.linalg.norm(np.asarray(velocity, dtype=float), axis=1)
    half = max(1, int(round(window / dt)))
    return speed, maximum_filter1d(speed, size=2 * half + 1, mode="nearest")


def speed_ratio(
    velocity: FloatArray, samples: NDArray[np.int64], dt: float, window: float = STOP_WINDOW
) -> FloatArray:
    """Speed at each of ``samples`` over the largest speed within ``window`` s of it.

    Returns
    -------
    ndarray, shape (n_samples_asked,)
        In [0, 1]; 0 where the window does not move at all.
    """
    speed, top = speed_and_peak(velocity, dt, window)
    return ratio_at(speed, top, np.asarray(samples, dtype=np.int64))


def ratio_at(speed: FloatArray, top: FloatArray, idx: NDArray[np.int64]) -> FloatArray:
    """``speed[idx] / top[idx]`` (0 where ``top`` is 0)."""
    at, peak = speed[idx], top[idx]
    return np.divide(at, peak, out=np.zeros_like(at), where=peak > 0)


def inner_stops(y: FloatArray, dt: float) -> int:
    """Pauses of a movement on its way: full stops with movement before and after.

    A stop is a local minimum of :func:`velocity_profile` whose :func:`speed_ratio` is
    below :data:`STOP_RATIO`. It is inside the movement when the path before it and the
    path after it each span at least :data:`INNER_SHARE` of the movement's extent (a
    movement that starts or ends at rest stops there too); stops less than
    ``2 * STOP_WINDOW`` seconds apart are one pause.

    Parameters
    ----------
    y : ndarray, shape (n_samples, n_dof)
        Positions sampled every ``dt`` seconds.
    """
    y = np.asarray(y, dtype=float)
    if y.shape[0] == 0:
        return 0
    v = smoothed_velocity(y, dt)
    mins = local_minima(velocity_profile(v, dt))
    mins = mins[speed_ratio(v, mins, dt) < STOP_RATIO] if mins.shape[0] else mins
    before = piece_extent(y)  # of y[: m + 1], for every m
    after = piece_extent(y[::-1])[::-1]  # of y[m:]
    extent = float(before[-1])
    pauses, last = 0, None
    for m in mins:
        if min(before[m], after[m]) < INNER_SHARE * extent:
            continue
        if last is None or (m - last) * dt >= 2 * STOP_WINDOW:
            pauses += 1
        last = int(m)
    return pauses


def piece_extent(y: FloatArray) -> FloatArray:
    """Extent (largest range over DOF) of ``y[:h]`` for every ``h``, shape (n,)."""
    hi = np.maximum.accumulate(y, axis=0)
    lo = np.minimum.accumulate(y, axis=0)
    return np.maximum((hi - lo).max(axis=1), 1e-300)
