"""Where one library movement hands over to the next: each finishes its movement.

A piece may start part-way into its primitive's movement (co-articulation), at a cost of
:data:`engine.matching.scoring.OFFSET_COST` score-seconds per unit of phase, and it may
end with its movement up to a fifth unfinished (``R_LO``) at no cost at all. Where two
movements blend, the fits on either side of a candidate node explain the overlap about
equally well wherever it is cut, so that asymmetry decides: the global search cuts at the
start of the overlap, 13-30 samples before its middle (the boundary the fixtures and a
person mark).

:func:`finish_movements` moves each boundary between two pieces of discrete primitives
to the candidate node within :data:`HANDOVER_RADIUS` seconds whose two fits score best
once ending early costs as much as starting late (:data:`END_COST` per unit of phase
left, the same price as ``OFFSET_COST``), with the search's cut cost (which keeps a
boundary at a stop, where movements pause, in place). Primitives and labels stay. A
learned primitive (``origin == "learned"``, in this run or an earlier one) pays nothing
for ending early: its completed trajectory runs past the piece it was learned from, so
its own instances end "unfinished". Rhythmic primitives are left alone (a cycle has no
end).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import OFFSET_COST
from engine.segmentation.search import Piece, SearchParams

FloatArray = NDArray[np.float64]

#: Cost of ending a piece before its movement is finished, in score-seconds per unit of
#: phase left; ``None`` turns :func:`finish_movements` off.
END_COST: float | None = OFFSET_COST
#: Farthest a boundary moves, in seconds.
HANDOVER_RADIUS = 0.3


def finish_movements(
    matcher: LibraryMatcher,
    pieces: Sequence[Piece],
    nodes: NDArray[np.int64],
    params: SearchParams,
    *,
    cut_cost: FloatArray | None = None,
) -> list[Piece]:
    """``pieces`` with each boundary between two library movements moved where both finish.

    Parameters
    ----------
    pieces : sequence of Piece
        The global search's pieces, in order, each ending where the next starts.
    nodes : ndarray of int, shape (n_nodes,)
        The candidate nodes the search cut at (sorted).
    cut_cost : ndarray, shape (n_nodes,), optional
        The search's cost of cutting at each node, in score-seconds.

    Returns
    -------
    list of Piece
        Boundaries are moved left to right, each with its neighbours as already moved.
    """
    out = list(pieces)
    if END_COST is None:
        return out
    radius = int(round(HANDOVER_RADIUS / params.dt))
    for i in range(len(out) - 1):
        prev, nxt = out[i], out[i + 1]
        if not (is_movement(matcher, prev) and is_movement(matcher, nxt)):
            continue
        node = int(prev.end)
        near = nodes[
            (np.abs(nodes - node) <= radius)
            & (nodes - prev.start >= params.min_len - 1)
            & (nxt.end - nodes >= params.min_len - 1)
        ]
        if near.shape[0] < 2:
            continue
        value = _values(matcher, prev, nxt, near, params.dt)
        if cut_cost is not None:
            value = value - np.asarray(cut_cost)[np.searchsorted(nodes, near)]
        if not np.any(np.isfinite(value)):
            continue
        best = int(near[int(np.argmax(value))])
        if best == node:
            continue
        out[i], out[i + 1] = (
            _refit(matcher, prev, prev.start, best),
            _refit(matcher, nxt, best, nxt.end),
        )
    return out


def is_movement(matcher: LibraryMatcher, piece: Piece) -> bool:
    """Whether ``piece`` is explained by a discrete primitive."""
    return piece.primitive >= 0 and not matcher.primitives[piece.primitive].rhythmic


def end_cost(matcher: LibraryMatcher, piece: Piece) -> float:
    """What ending ``piece``'s movement early costs per unit of phase (none if learned)."""
    return 0.0 if matcher.primitives[piece.primitive].origin == "learned" else float(END_COST)


def phase_left(phase0: FloatArray, tau: FloatArray, samples: FloatArray, dt: float) -> FloatArray:
    """Phase left of a fitted movement after ``samples`` samples (0 once it is finished)."""
    return np.maximum(0.0, 1.0 - phase0 - tau * samples * dt)


def _values(
    matcher: LibraryMatcher, prev: Piece, nxt: Piece, near: NDArray[np.int64], dt: float
) -> FloatArray:
    """Score-seconds of the two pieces cut at each of ``near``, ending early priced."""
    value = head_values(matcher, prev, near, dt) + tail_values(matcher, nxt, near, dt)
    return np.where(np.isfinite(value), value, -np.inf)


def head_values(
    matcher: LibraryMatcher, prev: Piece, ends: NDArray[np.int64], dt: float
) -> FloatArray:
    """Score-seconds of ``prev``'s primitive from its start to each of ``ends``, ending
    its movement early priced (:func:`end_cost`)."""
    fit, p = matcher.match(int(prev.start), ends), prev.primitive
    left = phase_left(fit.phase0[p], fit.tau[p], ends - prev.start, dt)
    return (ends - prev.start) * dt * fit.score[p] - end_cost(matcher, prev) * left


def tail_values(
    matcher: LibraryMatcher, nxt: Piece, starts: NDArray[np.int64], dt: float
) -> FloatArray:
    """Score-seconds of ``nxt``'s primitive from each of ``starts`` to its end, ending
    its movement early priced (:func:`end_cost`)."""
    fits = matcher.match_many([(int(s), np.array([int(nxt.end)])) for s in starts])
    q, cost = nxt.primitive, end_cost(matcher, nxt)
    return np.array(
        [
            (nxt.end - s) * dt * f.score[q, 0]
            - cost * float(phase_left(f.phase0[q, 0], f.tau[q, 0], nxt.end - s, dt))
            for s, f in zip(starts, fits, strict=True)
        ]
    )


def _refit(matcher: LibraryMatcher, piece: Piece, start: int, end: int) -> Piece:
    """``piece``'s primitive fitted to ``y[start : end + 1]``.

    The search has matched every candidate piece already; its fit is reused when the
    primitive is the best there (the matches keep the parameters of the best only).
    """
    p = piece.primitive
    pm = matcher.match(int(start), np.array([int(end)]))
    if int(np.argmax(pm.score[:, 0])) == p:
        score, tau, theta = pm.score[p, 0], pm.tau[p, 0], pm.best_theta[0]
        misfit, phase0 = pm.misfit[p, 0], pm.phase0[p, 0]
    else:
        fit = matcher.match_one(p, int(start), np.array([int(end)]))
        score, tau, theta = fit.score[0], fit.tau[0], fit.theta[0]
        misfit, phase0 = fit.misfit[0], fit.phase0[0]
    return replace(
        piece,
        start=int(start),
        end=int(end),
        score=float(score),
        tau=float(tau),
        theta=theta,
        misfit=float(misfit),
        phase0=float(phase0),
    )
