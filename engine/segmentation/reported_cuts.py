"""Where the boundaries between the chosen pieces are reported.

The search cuts a recording at candidate points (nodes). The boundary a person would
mark is not always the node: co-articulated movements overlap, movements that pause
are cut at the pause, and a phase that its demonstrations start once under way starts
there. :func:`reported_cuts` applies, in order, :func:`overlap_cuts`,
:func:`~engine.segmentation.cut_prior.snap_to_dips` (global search only: the greedy
search ends pieces early by design, so its covers say nothing about an overlap) and
:func:`~engine.segmentation.cut_prior.follow_starts`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from engine.primitives.primitive import Primitive
from engine.segmentation.cut_prior import (
    follow_starts,
    movement_interior,
    snap_to_dips,
    stopped_at,
)
from engine.segmentation.search import Piece

FloatArray = NDArray[np.float64]

#: Where in the fitted overlap of two co-articulated movements the cut is reported, as
#: a fraction of the previous movement's unfinished tail. The true cut is the overlap's
#: middle; 0.4 rather than 0.5 because the fitted tail overestimates the overlap: on the
#: Table 2 sequences of seed 0 it gives co-articulated 15/20, 94 cuts (0.5: 13/20, 92),
#: and it is as good or better on seed 1 (9/20, 82 both) and on LASA (80 -> 82 cuts).
OVERLAP_SHARE = 0.4


def reported_cuts(
    pieces: Sequence[Piece],
    primitives: Sequence[Primitive],
    velocity: FloatArray,
    dt: float,
    *,
    overlaps: bool,
) -> list[int]:
    """The boundaries to report for ``pieces`` (indexes into ``primitives``).

    Parameters
    ----------
    velocity : ndarray, shape (n_samples, n_dof)
        Smoothed velocity of the recording.
    overlaps : bool
        Move cuts into co-articulation overlaps and to stops and dips (the global
        search's pieces).

    Returns
    -------
    list of int, length ``len(pieces) + 1``
        ``cuts[i]`` is where piece ``i`` is reported to start, ``cuts[-1]`` the last end.
    """
    nodes = [int(p.start) for p in pieces] + [int(pieces[-1].end)]
    cuts = nodes
    if overlaps:
        inner = np.array(nodes[1:-1], dtype=np.int64)
        cuts = overlap_cuts(pieces, dt, stopped=stopped_at(velocity, inner, dt))
        spans = [
            (p.start, p.end, p.phase0, p.tau)
            for p in pieces
            if p.primitive >= 0 and not primitives[p.primitive].rhythmic
        ]
        interior = movement_interior(spans, velocity.shape[0], dt)
        cuts = snap_to_dips(cuts, nodes, velocity, dt, interior=interior)
    starts = [_start_speed(primitives[p.primitive]) if p.primitive >= 0 else None for p in pieces]
    same = [i > 0 and p.primitive == pieces[i - 1].primitive for i, p in enumerate(pieces)]
    return follow_starts(cuts, starts, same, velocity, dt)


def _start_speed(primitive: Primitive) -> float | None:
    demos = primitive.demonstrations
    return None if demos is None else demos.start_speed


def overlap_cuts(
    pieces: Sequence[Piece], dt: float, *, stopped: NDArray[np.bool_] | None = None
) -> list[int]:
    """Boundaries to report: the search's nodes, moved into co-articulation overlaps.

    When a piece starts at the very beginning of its movement (``phase0 = 0``) while the
    previous piece's fitted movement is not finished at that node (it covers less than
    all of its duration), the two movements overlap from the node to the previous
    movement's fitted end, ``(1 - cover) / tau`` later. The cut is reported at the
    middle of that overlap, which is where the fixtures (and a person marking the
    recording) put the boundary of co-articulated movements; with movements joined end
    to end the cover is about 1 and the node stays. Where the recording is at a stop
    (``stopped[i]`` for the end of piece ``i``; see :mod:`engine.segmentation.cut_prior`) the two
    movements do not overlap and the node stays too: a learned primitive's completed
    trajectory runs past the end of the piece it was learned from, so its cover there
    is below 1 without any overlap.

    Returns
    -------
    list of int, length ``len(pieces) + 1``
        ``cuts[i]`` is where piece ``i`` is reported to start, ``cuts[-1]`` the last end.
    """
    cuts = [int(p.start) for p in pieces] + [int(pieces[-1].end)] if pieces else [0]
    for i in range(len(pieces) - 1):
        prev, nxt = pieces[i], pieces[i + 1]
        if prev.tau <= 0 or nxt.tau <= 0 or nxt.phase0 != 0.0:
            continue
        if stopped is not None and stopped[i]:
            continue
        node = int(prev.end)
        cover = prev.phase0 + prev.tau * (node - prev.start) * dt
        tail = max(0.0, (1.0 - cover) / prev.tau / dt)  # samples to the previous end
        cuts[i + 1] = min(int(round(node + OVERLAP_SHARE * tail)), int(nxt.end) - 1)
    return cuts
