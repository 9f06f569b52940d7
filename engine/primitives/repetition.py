"""Demonstrations that repeat a unit: find the unit and cut them into its repetitions.

A grating phase is many strokes of about a second, a wiping phase a few circles, with a
different count in every demonstration. A DMP fitted to whole phases of 3 circles
matches no phase of 5; a DMP of one circle matches every circle. So before training,
each demonstration is tested for a repeated unit and, when the demonstrations repeat
one, cut into its repetitions, and the primitive is trained on those.

* **Period** (:func:`repetition_period`): the velocity's autocorrelation (all DOF,
  corrected for the shrinking overlap) has a peak of at least :data:`MIN_CORRELATION`
  at a lag ``P`` after falling below zero (the movement reverses between repetitions),
  and the demonstration lasts at least :data:`MIN_REPETITIONS` periods.
* **Units** (:func:`unit_bounds`): from where the movement starts, each next boundary is
  the sample 0.7-1.3 periods later whose position and velocity come back closest to those
  at the previous boundary (so units follow a slow drift of the whole pattern), moved to
  the slowest sample within a quarter period (where one repetition hands over to the
  next). The rest before the first unit and what is left after the last whole unit are
  not used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import smoothed_velocity

FloatArray = NDArray[np.float64]

#: Smallest autocorrelation of the velocity at the period.
MIN_CORRELATION = 0.6
#: Fewest periods a demonstration must last to count as repeated.
MIN_REPETITIONS = 3.0
#: Shortest period looked for, in seconds.
MIN_PERIOD = 0.2
#: A unit lasts between these multiples of the period.
UNIT_RANGE = (0.7, 1.3)
#: Weight of the velocity against the position when a boundary is matched.
VELOCITY_WEIGHT = 0.5
#: Shortest unit kept, in samples (a DMP is fitted to at least 10).
MIN_UNIT_SAMPLES = 10
#: The movement starts where its speed first reaches this share of its 95th percentile.
ONSET_SHARE = 0.1


@dataclass(frozen=True)
class Units:
    """Demonstrations cut into the repetitions of their unit.

    Attributes
    ----------
    pieces : list of ndarray, each shape (n_i, n_dof)
        Every unit of every demonstration, in order.
    repetitions : list of int
        Units cut from each demonstration (0 if it held no whole unit).
    period : float
        Median period of the demonstrations, in seconds.
    """

    pieces: list[FloatArray]
    repetitions: list[int]
    period: float


def repetition_period(y: FloatArray, dt: float) -> float | None:
    """Period in seconds of the unit that ``y`` repeats, or ``None`` if it repeats none.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
        Positions sampled every ``dt`` seconds.
    """
    n = y.shape[0]
    if n < 8:
        return None
    v = smoothed_velocity(y, dt)
    v = v - v.mean(axis=0)
    spectrum = np.fft.rfft(v, 2 * n, axis=0)
    r = np.fft.irfft(np.sum(np.abs(spectrum) ** 2, axis=1), 2 * n)[:n]
    if r[0] <= 0:
        return None
    r = r / r[0] * n / np.maximum(n - np.arange(n), 1)
    lo = max(1, int(np.ceil(MIN_PERIOD / dt)))
    hi = int(n / MIN_REPETITIONS)
    if hi <= lo + 1:
        return None
    below = np.nonzero(r[:hi] < 0.0)[0]
    if below.size == 0:
        return None
    first = max(lo, int(below[0]))
    for k in range(first + 1, hi):
        if r[k] >= r[k - 1] and r[k] >= r[k + 1] and r[k] >= MIN_CORRELATION:
            return k * dt
    return None


def unit_bounds(y: FloatArray, dt: float, period: float) -> list[int]:
    """Sample indices where the units of ``y`` begin and the last one ends.

    The first unit begins where the movement starts (the speed first reaches
    :data:`ONSET_SHARE` of its 95th percentile, moved back to the slowest sample
    before it within a quarter period); each next boundary is the sample 0.7-1.3
    periods after the previous one whose position and velocity come back closest to
    those there, moved to the slowest sample within a quarter period.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
    period : float
        The unit's period in seconds.

    Returns
    -------
    list of int
        ``b[0] < b[1] < ...``; unit ``i`` is ``y[b[i] : b[i + 1] + 1]``.
    """
    n = y.shape[0]
    v = smoothed_velocity(y, dt)
    speed = np.sqrt(np.sum(v**2, axis=1))
    ext = max(float(np.max(np.ptp(y, axis=0))), 1e-300)
    top = max(float(np.percentile(speed, 95)), 1e-300)
    reach = int(round(0.25 * period / dt))

    def snap(i: int) -> int:
        a, b = max(0, i - reach), min(n, i + reach + 1)
        return a + int(np.argmin(speed[a:b]))

    onset = int(np.argmax(speed >= ONSET_SHARE * top))
    lo = max(0, onset - reach)
    bounds = [lo + int(np.argmin(speed[lo : onset + 1]))]
    while True:
        s = bounds[-1]
        lo = s + int(round(UNIT_RANGE[0] * period / dt))
        hi = min(s + int(round(UNIT_RANGE[1] * period / dt)), n - 1)
        if hi < lo:
            break
        seg = np.arange(lo, hi + 1)
        dist = (
            np.sum((y[seg] - y[s]) ** 2, axis=1) / ext**2
            + VELOCITY_WEIGHT * np.sum((v[seg] - v[s]) ** 2, axis=1) / top**2
        )
        nxt = snap(int(seg[np.argmin(dist)]))
        if nxt <= s:
            break
        bounds.append(nxt)
    return bounds


def split_repeated(demonstrations: Sequence[FloatArray], dt: float) -> Units | None:
    """The units of ``demonstrations`` if most of them repeat one, else ``None``.

    Each demonstration is cut at its own period when it shows one close to the median
    (within a factor of 2), else at the median period.

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
    dt : float
        Sample period in seconds.
    """
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    periods = [repetition_period(d, dt) for d in demos]
    found = [p for p in periods if p is not None]
    if not found or 2 * len(found) <= len(demos):
        return None
    median = float(np.median(found))
    pieces: list[FloatArray] = []
    counts: list[int] = []
    for d, p in zip(demos, periods, strict=True):
        period = p if p is not None and 0.5 * median <= p <= 2.0 * median else median
        bounds = unit_bounds(d, dt, period)
        units = [d[a : b + 1] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        units = [u for u in units if u.shape[0] >= MIN_UNIT_SAMPLES]
        pieces.extend(units)
        counts.append(len(units))
    if not pieces:
        return None
    return Units(pieces, counts, median)
