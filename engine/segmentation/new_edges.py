"""Where a new piece meets the library movements it is co-articulated with.

Where two movements blend, each library fit explains the overlap about as well as it
explains its own samples, while a new piece is valued at the novelty threshold
(:func:`engine.segmentation.search.new_level`), below any good fit. So the novelty search
hands a new movement's overlaps to its library neighbours: on the co-articulated Table 2
sequences the nodes of most badly cut learned boundaries lay 15-30 samples inside the
new movement, though a candidate near the true boundary existed. The primitive learned
from that piece is then short, and so are its later occurrences.

Before a new piece is learned, :func:`widen_new_piece` moves each of its boundaries
with a library neighbour to the candidate node within :data:`EDGE_RADIUS` seconds where
the neighbour's fit (with the handover's price on a movement that ends unfinished,
:mod:`engine.segmentation.handover`) plus the new piece valued as a learned primitive
fits its own piece, :data:`EDGE_LEVEL` above the level, scores best, less the search's
cut costs. A boundary stays where the neighbour is not a discrete library movement
fitted within :data:`NEIGHBOUR_MISFIT`, where the recording slows to a dip there
(:data:`engine.segmentation.cut_prior.DIP_RATIO`: movements that slow down hand over
there, and paused ones are cut at the pause), and before a neighbour whose fit starts
more than :data:`PART_WAY` into its movement (its movement began before the node
already); a fit at the first phase offset says too little for that, because the blend
of two co-articulated movements hides the first few percent of the later one.

The opposite happens too: a new piece that takes a whole library movement beside the
missing one (one piece saves a penalty and a cut, and a new piece's samples all count at
its level). :func:`shed_known_movement` then splits off the side of the piece that a
library primitive fits well, whole (from its start to its end, within
:data:`WHOLE_PHASE`) and at an ordinary duration, and learns the rest only. It cuts only
at a node that costs less than :data:`SHED_COST`: in a recording whose movements pause,
only at a pause (a part of a new movement may look like a whole known one there, but it
does not stop).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import speed_ratio
from engine.matching.matcher import PHASE_OFFSETS, LibraryMatcher
from engine.segmentation.cut_prior import DIP_RATIO
from engine.segmentation.handover import (
    HANDOVER_RADIUS,
    head_values,
    is_movement,
    phase_left,
    tail_values,
)
from engine.segmentation.search import NEW, Piece, SearchParams, new_level
from engine.segmentation.stretched import best_split, well_fitted

FloatArray = NDArray[np.float64]

#: Per second, a new piece is valued this far above its level (``None``: boundaries
#: stay). Chosen on seeds 0-9 of Table 2, checked on 10-19, 20-35 and the real
#: demonstrations, see docs/decisions.md (new_edges.py).
EDGE_LEVEL: float | None = 1.0
#: Farthest a boundary moves, in seconds.
EDGE_RADIUS = HANDOVER_RADIUS
#: A neighbour whose calibrated misfit is not below this keeps its boundary.
NEIGHBOUR_MISFIT = 1.0
#: A next neighbour whose fit starts further than this into its movement (a fraction of
#: its phase) keeps its boundary: the matcher's first phase offset is still taken as a
#: start at the node. See docs/decisions.md (new_edges.py, PART_WAY).
PART_WAY = PHASE_OFFSETS[1]
#: A known movement is split off a new piece only at a node whose cut cost
#: (:func:`engine.segmentation.cut_prior.cut_costs`, score-seconds) is below this
#: (``None``: never). Chosen on seeds 0-9 of Table 2, see docs/decisions.md.
SHED_COST: float | None = 0.2
#: The known movement must be fitted whole: it starts at most, and has at most left at
#: its end, this much of its phase.
WHOLE_PHASE = 0.1
#: ... and span at least this share of the new piece.
SHED_SHARE = 0.25


def widen_new_piece(
    matcher: LibraryMatcher,
    nodes: NDArray[np.int64],
    pieces: Sequence[Piece],
    new: Piece,
    params: SearchParams,
    *,
    cut_cost: FloatArray | None = None,
) -> Piece:
    """``new`` (a new piece of ``pieces``) with its boundaries moved into co-articulated
    library neighbours; ``new`` itself where nothing moves.

    Parameters
    ----------
    nodes : ndarray of int, shape (n_nodes,)
        The candidate nodes the search cut at (sorted).
    cut_cost : ndarray, shape (n_nodes,), optional
        The search's cost of cutting at each node, in score-seconds.
    """
    key = (new.start, new.end, NEW)
    at = next((i for i, p in enumerate(pieces) if (p.start, p.end, p.primitive) == key), None)
    if EDGE_LEVEL is None or at is None:
        return new
    prev = pieces[at - 1] if at > 0 else None
    nxt = pieces[at + 1] if at + 1 < len(pieces) else None
    dipped = speed_ratio(matcher.velocity, np.array([new.start, new.end]), params.dt) < DIP_RATIO
    prev = None if dipped[0] or not _neighbour(matcher, prev) else prev
    nxt = None if dipped[1] or not _neighbour(matcher, nxt) or nxt.phase0 > PART_WAY else nxt
    if prev is None and nxt is None:
        return new
    radius, shortest = int(round(EDGE_RADIUS / params.dt)), params.min_len - 1
    starts, ends = np.array([new.start]), np.array([new.end])
    if prev is not None:
        near = np.abs(nodes - new.start) <= radius
        starts = nodes[near & (nodes - prev.start >= shortest) & (new.end - nodes >= shortest)]
    if nxt is not None:
        near = np.abs(nodes - new.end) <= radius
        ends = nodes[near & (nxt.end - nodes >= shortest) & (nodes - new.start >= shortest)]
    if starts.shape[0] == 0 or ends.shape[0] == 0:
        return new
    costs = np.zeros(nodes.shape[0]) if cut_cost is None else np.asarray(cut_cost)
    head = np.zeros(starts.shape[0])
    if prev is not None:
        head = head_values(matcher, prev, starts, params.dt) - costs[np.searchsorted(nodes, starts)]
    tail = np.zeros(ends.shape[0])
    if nxt is not None:
        tail = tail_values(matcher, nxt, ends, params.dt) - costs[np.searchsorted(nodes, ends)]
    best, span = -np.inf, (int(new.start), int(new.end))
    for s, value in zip(starts, head, strict=True):
        ok = ends - s >= shortest
        if not np.any(ok):
            continue
        own = matcher.match(int(s), ends[ok])
        level = new_level(matcher, own, int(s), ends[ok], params)
        mid = (ends[ok] - s) * params.dt * (level + EDGE_LEVEL)
        total = value + mid + tail[ok]
        j = int(np.argmax(np.where(np.isfinite(total), total, -np.inf)))
        if np.isfinite(total[j]) and total[j] > best:
            best, span = float(total[j]), (int(s), int(ends[ok][j]))
    return replace(new, start=span[0], end=span[1])


def _neighbour(matcher: LibraryMatcher, piece: Piece | None) -> bool:
    """Whether ``piece`` is a discrete library movement fitted well enough to trade."""
    return piece is not None and is_movement(matcher, piece) and piece.misfit < NEIGHBOUR_MISFIT


def shed_known_movement(
    matcher: LibraryMatcher,
    nodes: NDArray[np.int64],
    new: Piece,
    params: SearchParams,
    *,
    cut_cost: FloatArray | None = None,
) -> Piece:
    """``new`` without a whole library movement at one of its ends; ``new`` itself where
    it has none.

    The side split off is the best that a discrete library primitive fits well at an
    ordinary duration (:func:`engine.segmentation.stretched.well_fitted`), from the start
    of its movement to its end (within :data:`WHOLE_PHASE`), over at least
    :data:`SHED_SHARE` of ``new``; it is left to the next search, which the library and
    the primitive learned from the rest explain.

    Parameters
    ----------
    nodes : ndarray of int, shape (n_nodes,)
        The candidate nodes the search cut at (sorted).
    cut_cost : ndarray, shape (n_nodes,), optional
        The search's cost of cutting at each node, in score-seconds; only nodes below
        :data:`SHED_COST` may cut (all, without it).
    """
    if SHED_COST is None:
        return new
    inside = (nodes > new.start) & (nodes < new.end)
    if cut_cost is not None:
        inside &= np.asarray(cut_cost) < SHED_COST
    shortest = SHED_SHARE * (new.end - new.start)

    def whole(kept: Piece) -> bool:
        samples = np.array([kept.end - kept.start], dtype=np.float64)
        left = phase_left(np.array([kept.phase0]), np.array([kept.tau]), samples, params.dt)
        return (
            is_movement(matcher, kept)
            and well_fitted(matcher, kept)
            and kept.phase0 <= WHOLE_PHASE
            and float(left[0]) <= WHOLE_PHASE
            and kept.end - kept.start >= shortest
        )

    rest = best_split(matcher, nodes[inside], new, params, whole)
    return new if rest is None else replace(new, start=rest.start, end=rest.end)
