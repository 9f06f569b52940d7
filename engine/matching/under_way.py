"""Rhythmic movements their demonstrations show only under way: no piece at a full stop.

A primitive records how fast each of its demonstrations still moved at its first and
last sample, as shares of its peak speed (:attr:`engine.Demonstrations.start_speeds`,
:attr:`~engine.Demonstrations.end_speeds`). A rhythmic primitive is a limit cycle, which
never stops. Where every demonstration of one starts at
:data:`engine.primitives.primitive.UNDER_WAY` of its peak speed or faster
(:attr:`~engine.Demonstrations.starts_under_way`), the cycles were entered at speed (the
wiping circles begin as the approach reaches the surface), and a piece of the recording
that starts at a full stop is not a piece of them; likewise at the end. Without the
rule the circles took the approach from rest at the start of a recording, or the retract
to rest at its end, once that phase's own primitive was removed from the library.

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

from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]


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
    start_moving: bool,
    ends_moving: NDArray[np.bool_],
) -> NDArray[np.bool_]:
    """Which pieces from one start a primitive may not explain, shape (n_ends,).

    ``start_moving``: whether the recording moves at the pieces' first sample;
    ``ends_moving``: at each piece's last sample.
    """
    out = np.zeros(np.shape(ends_moving), dtype=bool)
    if starts_under_way and not start_moving:
        out[:] = True
    if ends_under_way:
        out |= ~np.asarray(ends_moving, dtype=bool)
    return out


def refuse_stops(
    fits: tuple[FloatArray, ...],
    flags: Sequence[tuple[int, bool, bool]],
    start_moving: bool,
    ends_moving: NDArray[np.bool_],
) -> tuple[FloatArray, ...]:
    """``fits`` of pieces from one start with the refused ones scored ``-inf``.

    Parameters
    ----------
    fits : tuple of ndarray
        Score, tau, theta, misfit, phase0, prior and level, each with the primitives
        first, shape (n_primitives, n_ends[, ...]) (the matcher's fits of one start).
    flags : sequence of (row, starts_under_way, ends_under_way)
        The rows of ``fits`` whose primitives are only seen under way.

    Returns
    -------
    tuple of ndarray
        ``fits`` itself where nothing is refused; else with score ``-inf`` and misfit
        ``inf`` at the refused pieces (copies: the input is not changed). The level,
        the noise the primitive's model has on the piece, stays: a new piece there is
        still valued at it (:func:`engine.segmentation.search.new_level`).
    """
    masks = [(row, refused(s, e, start_moving, ends_moving)) for row, s, e in flags]
    masks = [(row, m) for row, m in masks if np.any(m)]
    if not masks:
        return fits
    score, misfit = fits[0].copy(), fits[3].copy()
    for row, m in masks:
        score[row, m] = -np.inf
        misfit[row, m] = np.inf
    return (score, fits[1], fits[2], misfit, *fits[4:])


def refuse_at_stops(
    fits: list[tuple[FloatArray, ...]],
    starts: Sequence[int],
    lengths: Sequence[NDArray[np.int64]],
    under: Sequence[tuple[bool, bool]],
    moving: NDArray[np.bool_] | None,
) -> list[tuple[FloatArray, ...]]:
    """:func:`refuse_stops` for the fits of pieces ``y[a : a + h]`` per start ``a``.

    ``under`` holds :func:`under_way` of the primitive of each row of the fits;
    ``moving``, per sample, whether the recording moves (``None``: nothing refused).
    """
    flags = [(row, s, e) for row, (s, e) in enumerate(under) if s or e]
    if moving is None or not flags:
        return fits
    return [
        refuse_stops(f, flags, bool(moving[a]), moving[a + np.asarray(h, dtype=np.int64) - 1])
        for a, h, f in zip(starts, lengths, fits, strict=True)
    ]
