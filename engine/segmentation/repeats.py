"""Which part of a new piece to learn: the first of two repetitions, the part between stops.

A new movement performed twice in a row is cheaper as one new piece than as two (the
second would pay a new piece's price again), and so is a new movement and the known one
beside it, so the search may return both as one. Before it learns a piece the pipeline
asks :func:`first_repetition` for the first occurrence and then, where the library's
movements never pause on their way (:func:`stops_end_movements`), :func:`novel_part`
for the part between the piece's stops that the library does not know.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.matching.matcher import LibraryMatcher
from engine.primitives.completion import learn_primitive
from engine.primitives.primitive import Primitive
from engine.segmentation.cut_prior import stopped_at
from engine.segmentation.recognition import recognise
from engine.segmentation.rests import rests_among
from engine.segmentation.search import Piece, SearchParams

#: Split a new piece at its inner stops before learning it (:func:`novel_part`), where
#: the library's movements do not stop on their way (:func:`stops_end_movements`).
SPLIT_AT_STOPS = True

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


def stops_end_movements(library: Sequence[Primitive]) -> bool:
    """Whether a full stop in a recording ends a movement, going by ``library``.

    True when at least one primitive says how its demonstrations paused
    (:attr:`engine.Demonstrations.inner_stops`) and none of them pauses on its way
    (:attr:`engine.Demonstrations.pauses_inside`). Kinesthetic demonstrations of a
    robot arm stop mid-phase; drawn and reaching movements do not.
    """
    said = [p.demonstrations.pauses_inside for p in library if p.demonstrations is not None]
    known = [s for s in said if s is not None]
    return bool(known) and not any(known)


def novel_part(
    matcher: LibraryMatcher, nodes: NDArray[np.int64], piece: Piece, params: SearchParams
) -> Piece:
    """The part of a new piece, between its inner stops, that the library explains worst.

    A DMP starts and ends at rest, and a new piece has no fit to say whether a full stop
    inside it (a node at a speed ratio below
    :data:`~engine.segmentation.cut_prior.PAUSE_RATIO`) ends a movement. A new piece
    running through stops may hold the new movement and a neighbour the library knows
    (one piece instead of two saves a penalty), or the new movement twice. The piece is
    cut at its inner stops (parts at least ``params.min_len`` samples long); the part
    whose best calibrated misfit over the matcher's primitives is largest is the one to
    learn, and the next search places the rest. Parts that are rests
    (:func:`engine.segmentation.rests.rests_among`) are no movement to learn.
    """
    a, b = int(piece.start), int(piece.end)
    inner = nodes[(nodes - a >= params.min_len - 1) & (b - nodes >= params.min_len - 1)]
    if inner.shape[0] == 0:
        return piece
    bounds = [a]
    for m in inner[stopped_at(matcher.velocity, inner, params.dt)]:
        if m - bounds[-1] >= params.min_len - 1:
            bounds.append(int(m))
    if len(bounds) == 1:
        return piece
    bounds.append(b)
    parts = list(zip(bounds[:-1], bounds[1:], strict=True))
    parts = [
        p for p, rest in zip(parts, rests_among(parts, matcher.velocity), strict=True) if not rest
    ]
    if not parts:
        return piece
    found = matcher.match_many([(s, np.array([e])) for s, e in parts])
    worst = [float(np.min(f.misfit[:, 0])) if f.misfit.shape[0] else np.inf for f in found]
    s, e = parts[int(np.argmax(worst))]
    return replace(piece, start=s, end=e)
