"""A recording that ends inside a movement.

A capture may be stopped, or a recording cut at a gap, before its last movement ends. A
library piece must cover at least ``R_LO`` of its movement
(:mod:`engine.matching.scoring`), so the search cannot explain the fragment with the
primitive it belongs to and calls it new; the primitive learned from it would be the
spline that completes a fragment.

The paper's model estimates a movement's duration and goal from a partial trajectory. So
a new piece that the recording's end cuts off (:func:`cut_off`) is not learned: it is
fitted as the beginning of every primitive of the run (the library and those learned so
far), covering :data:`CUT_OFF_COVER` to ``R_HI`` of its movement, and the best of them
labels it. Its confidence (:mod:`engine.segmentation.confidence`) comes from these fits,
"new" among them, so a fragment that begins like no primitive says so. A new movement
the recording cuts off is learned where it recurs whole.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.matching.matcher import LibraryMatcher
from engine.matching.matches import PieceMatches
from engine.matching.scoring import R_HI
from engine.primitives.primitive import Primitive
from engine.segmentation.search import Piece, best_piece
from engine.segmentation.window import Window

FloatArray = NDArray[np.float64]

#: The recording ends inside a piece's movement when its speed at the last sample is at
#: least this share of the piece's top speed (demonstrations end below 0.42: drawing,
#: kitchen; real handwriting stops recording on the move in 5 of 70 LASA demonstrations).
CUT_OFF_RATIO = 0.5
#: Smallest share of a movement a piece that the recording cuts off may cover.
CUT_OFF_COVER = 0.2


def cut_off(velocity: FloatArray, piece: Piece) -> bool:
    """Whether the recording ends inside ``piece``'s movement, before it came to rest.

    True when the piece runs to the recording's last sample and the speed there is at
    least :data:`CUT_OFF_RATIO` of the piece's top speed.

    Parameters
    ----------
    velocity : ndarray, shape (n_samples, n_dof)
        The recording's velocity (units per second).
    """
    if piece.end < velocity.shape[0] - 1:
        return False
    speed = np.linalg.norm(velocity[piece.start :], axis=1)
    top = float(np.max(speed)) if speed.shape[0] else 0.0
    return top > 0.0 and float(speed[-1]) >= CUT_OFF_RATIO * top


def partial_fit(
    matcher: LibraryMatcher,
    library: Sequence[Primitive],
    learned: Sequence[Primitive],
    piece: Piece,
    window: Window,
) -> tuple[Piece, PieceMatches] | None:
    """``piece`` fitted as the beginning of each primitive, the best first.

    A one-off matcher on the piece alone: rows for the movement durations the piece may
    cover :data:`CUT_OFF_COVER` to ``R_HI`` of (within the run's), a movement's start only
    (no phase offsets), tables no longer than the piece and kept out of the memo. The
    primitives learned in the run so far (``learned``) are added as the run adds them.

    Returns
    -------
    (Piece, PieceMatches) or None
        The best fit, and every primitive's (``start`` and ``ends`` in the recording);
        ``None`` if no primitive can cover the piece at all.
    """
    a = int(piece.start)
    span = (int(piece.end) - a + 1) * matcher.dt
    lo, hi = span / R_HI, span / CUT_OFF_COVER
    if window.durations is not None:
        lo, hi = max(lo, window.durations[0]), max(min(hi, window.durations[1]), lo * 1.01)
    tail = LibraryMatcher(
        matcher.y[a:],
        matcher.dt,
        matcher.scale,
        min_duration=window.shortest,
        max_duration=span,
        rhythmic_max_duration=span,
        durations=(lo, hi),
        phase_offsets=(0.0,),
        velocity=matcher.velocity[a:],
        lock_misfit=matcher.lock_misfit,
        cover=(CUT_OFF_COVER, R_HI),
        memo=False,
    )
    tail.extend(library)
    for prim in learned:
        tail.add(prim, cache=False)
    pm = tail.match(0, np.array([int(piece.end) - a]))
    pm = replace(pm, start=a, ends=pm.ends + a)
    best = best_piece(pm, 0)
    return (best, pm) if np.isfinite(best.score) else None
