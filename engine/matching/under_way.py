"""Rhythmic movements their demonstrations show only under way: no piece from or to rest.

A primitive records how fast each of its demonstrations still moved at its first and
last sample, as shares of its peak speed (:attr:`engine.Demonstrations.start_speeds`,
:attr:`~engine.Demonstrations.end_speeds`). A rhythmic primitive is a limit cycle, which
never stops. Where every demonstration of one starts at
:data:`engine.primitives.primitive.UNDER_WAY` of its peak speed or faster
(:attr:`~engine.Demonstrations.starts_under_way`), the cycles were entered at speed (the
wiping circles begin as the approach reaches the surface), and a piece of the recording
that starts at rest, slower than :data:`REST_SHARE` of the piece's own peak speed (the
measure of the demonstrations' speeds), is not a piece of them; likewise at the end.
Without the rule the circles took the approach from rest at the start of a recording,
or the retract to rest at its end, once that phase's own primitive was removed from the
library. (A full stop by the recording's local speed ratio misses a slow end: a retract
that decelerates over more than the ratio's window is never below it.)

A rhythmic primitive whose demonstrations start from rest (grating strokes that begin at
a pause) keeps every piece; so do discrete primitives, whose demonstrations a person may
cut once under way while the recording pauses before them (the piece then starts at the
pause, and its reported cut moves forward, :func:`engine.segmentation.cut_prior.follow_starts`),
learned primitives and documents exported before the end speeds were kept.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import STOP_RATIO
from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]

#: A piece starts (ends) at rest where its speed there is below this share of its peak
#: speed (the share a full stop has of the speed around it, :data:`STOP_RATIO`).
REST_SHARE = STOP_RATIO


def under_way(primitive: Primitive) -> tuple[bool, bool]:
    """Whether ``primitive`` is rhythmic and its demonstrations all start, and all end,
    under way (the rule of this module applies at its starts, at its ends)."""
    demos = primitive.demonstrations
    if demos is None or not primitive.rhythmic:
        return False, False
    return demos.starts_under_way, demos.ends_under_way


def refused(
    starts_under_way: bool,
    ends_under_way: bool,
    speed: FloatArray,
    start: int,
    ends: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """Which pieces ``speed[start : e + 1]`` (one per ``e`` of ``ends``) a primitive may
    not explain, shape (n_ends,).

    A piece starts (ends) at rest where its speed there is below :data:`REST_SHARE` of
    its own peak speed, the measure its demonstrations' start and end speeds use.
    """
    ends = np.asarray(ends, dtype=np.int64)
    out = np.zeros(ends.shape[0], dtype=bool)
    if not (starts_under_way or ends_under_way) or ends.shape[0] == 0:
        return out
    peak = np.maximum.accumulate(speed[start : int(ends.max()) + 1])[ends - start]
    if starts_under_way:
        out |= speed[start] < REST_SHARE * peak
    if ends_under_way:
        out |= speed[ends] < REST_SHARE * peak
    return out


def refuse_at_rest(
    fits: list[tuple[FloatArray, ...]],
    starts: Sequence[int],
    lengths: Sequence[NDArray[np.int64]],
    under: Sequence[tuple[bool, bool]],
    speed: FloatArray,
) -> list[tuple[FloatArray, ...]]:
    """The fits of pieces ``y[a : a + h]`` per start ``a`` without the refused ones.

    Parameters
    ----------
    fits : list of tuple of ndarray
        Per start: score, tau, theta, misfit, phase0, prior and level, each with the
        primitives first, shape (n_primitives, n_ends[, ...]).
    under : sequence of (bool, bool)
        :func:`under_way` of the primitive of each row of the fits.
    speed : ndarray, shape (n_samples,)
        The recording's speed.

    Returns
    -------
    list of tuple of ndarray
        Each fit itself where nothing is refused; else with score ``-inf`` and misfit
        ``inf`` at the refused pieces (copies: the input is not changed). The level, the
        noise the primitive's model has on the piece, stays: a new piece there is still
        valued at it (:func:`engine.segmentation.search.new_level`).
    """
    flags = [(row, s, e) for row, (s, e) in enumerate(under) if s or e]
    if not flags:
        return fits
    out = []
    for a, h, f in zip(starts, lengths, fits, strict=True):
        ends = a + np.asarray(h, dtype=np.int64) - 1
        masks = [(row, refused(s, e, speed, a, ends)) for row, s, e in flags]
        masks = [(row, m) for row, m in masks if np.any(m)]
        if masks:
            score, misfit = f[0].copy(), f[3].copy()
            for row, m in masks:
                score[row, m] = -np.inf
                misfit[row, m] = np.inf
            f = (score, f[1], f[2], misfit, *f[4:])
        out.append(f)
    return out
