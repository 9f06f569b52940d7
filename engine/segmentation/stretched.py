"""A new movement hidden under a library piece stretched over it, proposed as new.

A library piece long for its primitive (:func:`engine.segmentation.explained.is_long`)
whose samples the verification mask mostly leaves unexplained is likely two movements:
one the library knows, fitted well by itself over part of the piece, and one it lacks.
The search may still keep the stretched piece (one piece saves a penalty and a cut
against a new piece valued at the novelty threshold). :func:`stretched_novelty` splits
such a piece at the candidate node where one side is explained well by a library
primitive at an ordinary duration, and proposes the other side as a new piece. The
pipeline learns it like any other (unless the recording's end cuts it off, see
:mod:`engine.segmentation.cut_off`); a learned primitive that then explains nothing is
dropped from the result.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from engine.matching.matcher import LibraryMatcher
from engine.segmentation.cut_off import cut_off
from engine.segmentation.explained import is_long
from engine.segmentation.search import NEW, Piece, SearchParams, best_piece, new_piece

#: A stretched piece is proposed only where the mask explains less than this share of
#: its samples; ``None`` turns the proposal off. Chosen on seeds 0-9 of Table 2, checked
#: on 10-35, LASA, coffee and the real demonstrations (docs/decisions.md, stretched.py).
STRETCHED_SHARE: float | None = 0.5
#: The side kept by the library must fit with a calibrated misfit below this.
KEPT_MISFIT = 0.5


def stretched_novelty(
    matcher: LibraryMatcher,
    nodes: NDArray[np.int64],
    pieces: Sequence[Piece],
    explained: NDArray[np.bool_],
    params: SearchParams,
) -> Piece | None:
    """The first new piece to propose inside a stretched library piece, or ``None``.

    Parameters
    ----------
    pieces : sequence of Piece
        The search's pieces (library pieces only are examined).
    explained : ndarray of bool, shape (n_samples,)
        The verification mask (:func:`engine.segmentation.explained.explained_samples`).

    Returns
    -------
    Piece or None
        A piece with ``primitive == NEW`` spanning the side of the best split that the
        library does not keep; ``None`` also where that side is cut off by the
        recording's end (:func:`engine.segmentation.cut_off.cut_off`).
    """
    if STRETCHED_SHARE is None:
        return None
    for p in pieces:
        if p.primitive == NEW or not is_long(matcher.primitives[p.primitive], p):
            continue
        if np.mean(explained[p.start : p.end]) >= STRETCHED_SHARE:
            continue
        split = best_split(matcher, nodes, p, params, lambda kept: well_fitted(matcher, kept))
        if split is not None:
            # a side the recording's end cuts off stays in its piece: nothing to learn
            return None if cut_off(matcher.velocity, split) else split
    return None


def best_split(
    matcher: LibraryMatcher,
    nodes: NDArray[np.int64],
    piece: Piece,
    params: SearchParams,
    keeps: Callable[[Piece], bool],
) -> Piece | None:
    """The side of ``piece``'s best split that a library primitive does not keep.

    ``piece`` is split at each of ``nodes`` inside it that leaves both sides at least
    the search's shortest piece; the library's best fit of either side is kept where
    ``keeps`` accepts it, and the split whose kept side is worth most (its score-seconds)
    wins.

    Returns
    -------
    Piece or None
        A piece with ``primitive == NEW`` spanning the other side; ``None`` if no side of
        any split is kept.
    """
    inner = nodes[
        (nodes - piece.start >= params.min_len - 1) & (piece.end - nodes >= params.min_len - 1)
    ]
    if inner.shape[0] == 0:
        return None
    best_value, best_new = -np.inf, None
    heads = matcher.match(int(piece.start), inner)
    tails = matcher.match_many([(int(c), np.array([int(piece.end)])) for c in inner])
    for j, (c, tail) in enumerate(zip(inner, tails, strict=True)):
        kept_head, kept_tail = best_piece(heads, j), best_piece(tail, 0)
        for kept, new in (
            (kept_head, (int(c), int(piece.end))),
            (kept_tail, (int(piece.start), int(c))),
        ):
            if not keeps(kept):
                continue
            value = (kept.end - kept.start) * params.dt * kept.score
            if value > best_value:
                best_value, best_new = value, new
    if best_new is None:
        return None
    return new_piece(best_new[0], best_new[1], matcher.y.shape[1])


def well_fitted(matcher: LibraryMatcher, piece: Piece) -> bool:
    """Whether a library primitive explains ``piece`` well at an ordinary duration."""
    return bool(piece.misfit < KEPT_MISFIT) and not is_long(
        matcher.primitives[piece.primitive], piece
    )
