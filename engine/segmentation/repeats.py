"""A new movement performed twice in a row: find where its first occurrence ends.

A new movement performed twice in a row is cheaper as one new piece than as two (the
second would pay a new piece's price again), so the search may return both as one. The
pipeline asks :func:`first_repetition` for the first occurrence before it learns a piece.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.matching.matcher import LibraryMatcher
from engine.primitives.completion import learn_primitive
from engine.segmentation.recognition import recognise
from engine.segmentation.search import Piece, SearchParams

#: Two repetitions last within this ratio of each other ...
REPEAT_RATIO = 1.6
#: ... and the second fits the primitive learned from the first with at most this misfit.
REPEAT_MISFIT = 0.6


def first_repetition(
    matcher: LibraryMatcher,
    nodes: NDArray[np.int64],
    piece: Piece,
    params: SearchParams,
    *,
    n_basis: int,
) -> Piece:
    """The first occurrence, when a new piece holds the same new movement twice.

    A new movement performed twice in a row is cheaper as one new piece than as two (the
    second would pay a new piece's price again), so the search may return both as one.
    For every inner node splitting the piece into two parts of similar duration (within
    :data:`REPEAT_RATIO`), a primitive is learned from the first part; if it recognises
    the second with a misfit of at most :data:`REPEAT_MISFIT`
    (:func:`engine.segmentation.recognition.recognise`), the first part is the piece to
    learn. Of several such nodes the one whose
    second part is recognised with the smallest misfit wins.
    """
    a, b = int(piece.start), int(piece.end)
    inner = nodes[(nodes - a >= params.min_len - 1) & (b - nodes >= params.min_len - 1)]
    y, dt = matcher.y, params.dt
    noise = params.new_noise
    best: tuple[float, int] | None = None
    for m in inner:
        m = int(m)
        first_len, second_len = m - a, b - m
        if max(first_len, second_len) > REPEAT_RATIO * min(first_len, second_len):
            continue
        cand = learn_primitive(
            y[a : m + 1],
            dt,
            name="candidate",
            key="candidate",
            noise=noise,
            n_basis=n_basis,
        )
        found = recognise(y[m : b + 1], dt, [cand], threshold=-0.5 * REPEAT_MISFIT)
        if found is not None and (best is None or found.misfit < best[0]):
            best = (found.misfit, m)
    if best is None:
        return piece
    return replace(piece, end=best[1])
