"""Where a recording is cut, from its speed alone (global search only).

Two uses: a prior on the search's cuts (:func:`cut_costs`) and the place a cut is
reported (:func:`snap_to_dips`).

A DMP starts and ends at rest, so when the movements of a recording pause between each
other, a candidate point where the hand moves at full speed is an unlikely boundary,
however well two library primitives happen to fit the pieces on either side of it. The
global search therefore charges every cut::

    cost = CUT_COST * weight * speed_ratio

``speed_ratio`` is the speed at the node over the largest speed within ``WINDOW``
seconds of it (0 at a full stop, 1 at a speed peak). ``CUT_COST`` is in the search's
score-seconds: a cut at full speed costs as much as one extra segment
(:data:`engine.segmentation.search.PENALTY`).

Not every recording pauses: co-articulated movements blend, and at their true boundary
the speed may not dip at all. ``weight`` says how far speed is evidence here: the number
of near-stops (``speed_ratio < PAUSE_RATIO``) per expected movement (the recording's
duration over the library's mean primitive duration), at most 1. A recording that stops
between its movements gets the full cost; one that never stops gets none.

Measured on the benchmarks (seeds 0-2, global search; see the issue-6 notes): without
this prior, mid-movement candidates split a missing primitive into a part a library
primitive fits and a new part (the coffee task's B as E + new, LASA and the drawing
shapes alike).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import STOP_RATIO, STOP_WINDOW, ratio_at, speed_and_peak, speed_ratio
from engine.primitives.primitive import UNDER_WAY

FloatArray = NDArray[np.float64]

#: Cost of a cut at full speed, in score-seconds.
CUT_COST = 1.0
#: Half-width of the window whose largest speed a node's speed is compared with, in s.
WINDOW = STOP_WINDOW
#: A node whose speed ratio is below this counts as a stop.
PAUSE_RATIO = STOP_RATIO
#: Reported cuts move to the slowest sample within this many seconds of their node ...
DIP_RADIUS = 0.15
#: ... if its speed ratio is below this (a dip; higher ratios: no dip, no move).
DIP_RATIO = 0.2
#: A full stop (speed ratio below :data:`PAUSE_RATIO`) within this many seconds of a
#: node takes the cut before any dip nearer by: where movements pause, the boundary is
#: the pause, and the candidate the search chose can sit a little off it. 0.3 s chosen
#: on seeds 0-9, checked on 10-19 and on the real demonstrations, see docs/decisions.md
#: (cut_prior.py, cuts to a stop); ``None`` turns it off.
STOP_RADIUS: float | None = 0.3
#: Inside a fitted movement (see :func:`snap_to_dips`), a stop takes the cut only if the
#: recording stays at it for at least this many seconds: a pause. A reversal on a
#: movement's path (a squiggle's turn) touches a stop for a sample or two and is no
#: boundary; 0 accepts any stop. Chosen on seeds 0-9, see docs/decisions.md
#: (cut_prior.py, momentary stops).
STOP_LENGTH = 0.03
#: The middle of a fitted movement: its phase between this and one minus this.
INTERIOR_EDGE = 0.25
#: A primitive whose demonstrations start at a median speed below this share of their
#: peak starts at rest: cuts before it stay (:func:`follow_starts`).
START_SPEED_MIN = UNDER_WAY
#: Farthest a cut moves forward to a primitive's demonstrated start speed, in seconds.
START_REACH = 1.0


def is_stop(ratio: FloatArray) -> NDArray[np.bool_]:
    """Whether each speed ratio (:func:`speed_ratio`) is a stop (below ``PAUSE_RATIO``)."""
    return np.asarray(ratio) < PAUSE_RATIO


def stopped_at(velocity: FloatArray, samples: NDArray[np.int64], dt: float) -> NDArray[np.bool_]:
    """Whether the recording is at a stop at each of ``samples``."""
    return is_stop(speed_ratio(velocity, samples, dt))


def pause_weight(ratio: FloatArray, expected_movements: float) -> float:
    """How far speed is evidence of a cut: stops per expected movement, at most 1.

    ``ratio`` are the speed ratios of the recording's inner nodes (not its ends).
    """
    stops = float(np.sum(is_stop(ratio)))
    return min(1.0, stops / max(1.0, expected_movements))


def cut_costs(
    velocity: FloatArray,
    nodes: NDArray[np.int64],
    dt: float,
    mean_duration: float,
    *,
    cost: float | None = None,
) -> FloatArray:
    """Cost of cutting the recording at each node, in score-seconds.

    ``nodes`` start with the first sample and end with the last (neither is a cut: both
    cost 0). ``mean_duration`` is the library's mean primitive duration in seconds;
    ``cost`` defaults to :data:`CUT_COST` (read at call time; 0 turns the prior off).

    Returns
    -------
    ndarray, shape (n_nodes,)
    """
    nodes = np.asarray(nodes, dtype=np.int64)
    cost = CUT_COST if cost is None else cost
    out = np.zeros(nodes.shape[0])
    if cost == 0.0 or nodes.shape[0] < 3:
        return out
    ratio = speed_ratio(velocity, nodes, dt)
    expected = (nodes[-1] - nodes[0]) * dt / mean_duration
    out[1:-1] = cost * pause_weight(ratio[1:-1], expected) * ratio[1:-1]
    return out


def snap_to_dips(
    cuts: list[int],
    nodes: list[int],
    velocity: FloatArray,
    dt: float,
    *,
    radius: float | None = None,
    dip: float | None = None,
    interior: NDArray[np.bool_] | None = None,
) -> list[int]:
    """Move each inner cut to a stop near its node, or else to a speed dip nearer by.

    Two movements blended by adding their velocities slow down where one hands over to
    the other; when they are alike that is the middle of their overlap, where the
    boundary lies. So the cut reported for node ``nodes[i]`` becomes the slowest sample
    within ``radius`` seconds of it (and strictly between the neighbouring cuts) if the
    speed there is a dip (:func:`speed_ratio` below ``dip``). Where it is not, movements
    blend without slowing and the cut stays. Before that, if the slowest sample within
    :data:`STOP_RADIUS` seconds is a full stop (:func:`is_stop`), the cut goes there:
    movements that pause between each other are cut at the pause. Where ``interior``
    marks the sample as the middle of a fitted movement, the stop must last at least
    :data:`STOP_LENGTH` seconds: there a momentary stop is the movement's own reversal.

    Parameters
    ----------
    cuts : list of int, length n_pieces + 1
        Reported boundaries (the first and last are the recording's ends and stay).
    nodes : list of int, length n_pieces + 1
        The search's nodes the cuts belong to.
    velocity : ndarray, shape (n_samples, n_dof)
    interior : ndarray of bool, shape (n_samples,), optional
        Samples in the middle of a fitted movement (:func:`movement_interior`); default:
        none.

    Returns
    -------
    list of int
    """
    radius = DIP_RADIUS if radius is None else radius
    dip = DIP_RATIO if dip is None else dip
    out = list(cuts)
    speed, top = speed_and_peak(velocity, dt, WINDOW)
    ratio = ratio_at(speed, top, np.arange(speed.shape[0]))
    paused = is_stop(ratio)
    if interior is not None:
        paused &= ~interior | _lasting(paused, int(round(STOP_LENGTH / dt)))
    reaches = [(int(round(radius / dt)), lambda m: ratio[m] < dip)]
    if STOP_RADIUS is not None:
        reaches.insert(0, (int(round(STOP_RADIUS / dt)), lambda m: paused[m]))
    for i in range(1, len(out) - 1):
        for r, accept in reaches:
            lo = max(out[i - 1] + 1, int(nodes[i]) - r)
            hi = min(out[i + 1] - 1, int(nodes[i]) + r)
            if hi < lo:
                continue
            m = lo + int(np.argmin(speed[lo : hi + 1]))
            if accept(m):
                out[i] = m
                break
    return out


def movement_interior(
    spans: Sequence[tuple[int, int, float, float]], n: int, dt: float
) -> NDArray[np.bool_]:
    """Samples in the middle of a fitted movement, shape (n,).

    ``spans`` are ``(start, end, phase0, tau)`` of the fitted pieces: a sample ``i`` of
    one is in its middle when its phase ``phase0 + tau * (i - start) * dt`` lies between
    :data:`INTERIOR_EDGE` and ``1 - INTERIOR_EDGE``. Pieces with ``tau <= 0`` mark none.
    """
    out = np.zeros(n, dtype=bool)
    for start, end, phase0, tau in spans:
        if not tau > 0:
            continue
        i = np.arange(int(start), int(end) + 1)
        phase = phase0 + tau * (i - start) * dt
        out[i] = (phase > INTERIOR_EDGE) & (phase < 1.0 - INTERIOR_EDGE)
    return out


def _lasting(stop: NDArray[np.bool_], length: int) -> NDArray[np.bool_]:
    """Whether each sample lies in a run of at least ``length`` consecutive stops."""
    out = np.zeros_like(stop)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], stop.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        out[a:b] = b - a >= length
    return out


def follow_starts(
    cuts: list[int],
    starts: Sequence[float | None],
    same: Sequence[bool],
    velocity: FloatArray,
    dt: float,
    *,
    reach: float | None = None,
) -> list[int]:
    """Move each inner cut forward to where its next movement was demonstrated to start.

    A primitive records how fast its demonstrations were already moving at their first
    sample (:attr:`engine.Demonstrations.start_speed`, a share of each one's peak
    speed): 0 for movements cut at rest, more when the person who cut them starts a
    phase at tool contact or once a movement is under way. A cut before a piece of such
    a primitive moves forward to the first sample whose speed reaches that share of the
    next segment's peak speed, at most ``reach`` seconds (default :data:`START_REACH`)
    and before the next cut; it stays where the speed never gets there. Cuts between two
    pieces of one primitive (``same[i]``: a run of repetitions) and before primitives
    that start at rest (below :data:`START_SPEED_MIN`, or unknown) stay.

    Parameters
    ----------
    cuts : list of int, length n_pieces + 1
        Reported boundaries; ``cuts[i]`` starts piece ``i``.
    starts : sequence of float or None, length n_pieces
        The start speed of each piece's primitive.
    same : sequence of bool, length n_pieces
        Whether piece ``i`` has the primitive of piece ``i - 1``.
    velocity : ndarray, shape (n_samples, n_dof)

    Returns
    -------
    list of int
    """
    reach_n = int(round((START_REACH if reach is None else reach) / dt))
    speed = np.linalg.norm(velocity, axis=1)
    out = list(cuts)
    for i in range(1, len(out) - 1):
        share = starts[i]
        if share is None or not share >= START_SPEED_MIN or same[i]:
            continue
        a, b = out[i], out[i + 1]
        if b - a < 2:
            continue
        top = float(np.max(speed[a : b + 1]))
        hi = min(b - 1, a + reach_n)
        above = np.nonzero(speed[a : hi + 1] >= share * top)[0]
        if above.size:
            out[i] = a + int(above[0])
    return out
