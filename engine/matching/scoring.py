"""Scoring pieces of a recording against a primitive: the engine's hot loop.

A piece ``y[a : a + h]`` is scored against a primitive by the likelihood of the
stochastic DMP in the limit of vanishing process noise (``Q -> 0``), with the
observation noise ``R`` at its maximum-likelihood value: for each ``tau`` of the
primitive's :class:`~engine.matching.response.ResponseBank`, the goal, start and start velocity
of every DOF follow from least squares (the rollout is linear in them), and ``R_d`` is
the mean squared residual of DOF ``d``. Because all quantities are prefix sums over the
piece, one pass scores every candidate end at once.

Normalised score
----------------
The per-sample log-likelihood of a Gaussian carries ``-1/2 ln(2 pi R)`` per DOF, so it
shifts with the unit of length and grows with the number of DOF. The engine reports::

    score = mean over DOF of  -1/2 [ ln(2 pi e (R_d + floor) / A^2) ]

where ``A`` is the recording's length scale (:func:`length_scale`) and
``floor = (FLOOR_RATIO * A)^2`` a noise floor that keeps a DOF which does not move from
dominating. The score is dimensionless and per DOF, so one threshold serves any unit,
sample rate and number of DOF. It is the paper's per-sample log-likelihood ``l_k / h_k``
divided by the number of DOF, measured in units of ``A``.

Duration constraint
-------------------
A piece must cover between ``R_LO`` and ``R_HI`` of the primitive's fitted duration
``1 / tau``: a cut is a movement's end (Section 4.1 of the paper: the phase is small
there), not a point in its middle. Without it a partial stroke of a wrong primitive
scores as well as a whole right one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.matching import priors
from engine.matching.bank_stack import BankStack, stack_entry
from engine.matching.kernels import score_pieces, shared_sums
from engine.matching.response import ResponseBank

FloatArray = NDArray[np.float64]

R_LO = 0.8
R_HI = 1.15
FLOOR_RATIO = 1e-3
#: Prior sd of ``g - p0`` of an unscaled DOF, relative to the piece's extent.
GOAL_PRIOR = 0.03
#: Weight of the prior of ``p0`` around the first sample, in observations.
START_WEIGHT = 10.0
#: Prior sd of the start velocity around the observed one, in extents per duration.
VELOCITY_PRIOR = 0.3
#: Cost of starting part-way into a movement, in score-seconds per unit of phase.
OFFSET_COST = 2.0
#: Smallest extent of a piece, in length scales of the recording (the learned noise is
#: relative to the extent: a piece that does not move would have none).
EXTENT_FLOOR = 1e-3
#: Smallest relative noise variance used when scoring with a primitive's learned noise.
NOISE_FLOOR = 1e-4


@dataclass(frozen=True)
class PieceFits:
    """Best fit of one primitive to pieces that share a start and differ in end.

    Attributes
    ----------
    lengths : ndarray of int, shape (n_ends,)
        Piece lengths ``h`` in samples (start and end sample included).
    score : ndarray, shape (n_ends,)
        Normalised per-sample score (``-inf`` where no ``tau`` is admissible).
    tau : ndarray, shape (n_ends,)
        Fitted time scale in 1/s.
    theta : ndarray, shape (n_ends, n_dof, 3)
        Fitted ``(g, p0, v0)`` per DOF.
    misfit : ndarray, shape (n_ends,)
        Mean over DOF of the squared residual per sample divided by the expected noise
        variance (a reduced chi-square: about 1 for an instance of the primitive);
        NaN when the maximum-likelihood noise is used.
    phase0 : ndarray, shape (n_ends,)
        Fraction of the movement already done at the piece's first sample.
    """

    lengths: NDArray[np.int64]
    score: FloatArray
    tau: FloatArray
    theta: FloatArray
    misfit: FloatArray
    phase0: FloatArray


def length_scale(y: FloatArray, dt: float, lag: float = 1.0) -> float:
    """Typical displacement of the recording over ``lag`` seconds, per DOF (RMS).

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
    """
    k = max(1, min(int(round(lag / dt)), y.shape[0] - 1))
    d = y[k:] - y[:-k]
    a = float(np.sqrt(np.mean(d**2)))
    return a if a > 0 else 1.0


@dataclass(frozen=True)
class StackFits:
    """Best fits of every primitive of a stack; arrays of shape (n_prim, n_ends, ...)."""

    score: FloatArray
    row: NDArray[np.int64]
    theta: FloatArray
    misfit: FloatArray
    prior: FloatArray


def model_constants() -> FloatArray:
    """The model constants the kernels read, at their current values."""
    return np.array(
        [START_WEIGHT, VELOCITY_PRIOR, GOAL_PRIOR, OFFSET_COST, NOISE_FLOOR, priors.OFFSET_WEIGHT]
    )


#: Bytes of shared sums one kernel call may hold: starts are scored in batches of as many
#: as fit (at least 4, at most 32); more starts per call reuse each row of the banks more.
SHARED_BUDGET = 24 * 2**20


def shared_window(stack: BankStack, n_max: int) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """Lengths of the shared sums kept for pieces of up to ``n_max`` samples.

    Returns ``klim`` and ``kfirst`` per base row (sums ``kfirst .. klim - 1`` are kept)
    and the width of the kept window.
    """
    klim = np.minimum(stack.klim, n_max)
    kfirst = np.minimum(stack.kfirst, klim)
    return klim, kfirst, max(1, int(np.max(klim - kfirst, initial=0)))


def start_batch(stack: BankStack, n_max: int) -> int:
    """Starts per kernel call for pieces of up to ``n_max`` samples."""
    per_start = stack.step.shape[0] * shared_window(stack, n_max)[2] * stack.n_dof * 3 * 8
    return int(min(32, max(4, SHARED_BUDGET // max(per_start, 1))))


def fit_stack_starts(
    stack: BankStack,
    y: FloatArray,
    starts: Sequence[int],
    lengths: Sequence[NDArray[np.int64]],
    scale: float,
    *,
    velocities: FloatArray | None = None,
    p_from: int = 0,
    moving: NDArray[np.bool_] | None = None,
    still_offset: float = 0.0,
) -> list[StackFits]:
    """Fit every primitive of ``stack`` to ``y[a : a + h]`` for many starts ``a``.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
        The whole recording.
    starts : sequence of int
        First sample of each group of pieces.
    lengths : sequence of int arrays
        Piece lengths per start (any order, repeats allowed).
    velocities : ndarray, shape (n, n_dof), optional
        Observed velocity at every sample (the prior mean of ``v0``; zero if omitted).
    p_from : int
        Primitives before it are not scored (their rows stay at -inf).
    moving : ndarray of bool, shape (n,), optional
        Samples where the recording is under way. A piece whose first sample is not
        moving is fitted only from near the start of each movement: its rows with a
        phase offset (the share of a movement already done) above ``still_offset`` are
        not scored. Omitted: every row is.

    Returns
    -------
    list of StackFits
        One per start, arrays of shape (n_prim, n_ends_of_that_start, ...).
    """
    # starts at a stop are fitted with the rows beyond ``still_offset`` at infinite cost
    ruled = moving is not None and bool(np.any(stack.phase0 > still_offset))
    under_way = [bool(moving[a]) if ruled else True for a in starts]
    still_cost = (
        np.where(stack.phase0 > still_offset, np.inf, stack.arrays()["row_cost"])
        if ruled and not all(under_way)
        else None
    )
    out: list[StackFits] = [None] * len(starts)  # type: ignore[list-item]
    for group, row_cost in ((True, None), (False, still_cost)):
        members = [i for i, w in enumerate(under_way) if w is group]
        if not members:
            continue
        n_max = max((int(np.max(lengths[i])) for i in members if len(lengths[i])), default=1)
        batch = start_batch(stack, n_max)
        for c in range(0, len(members), batch):
            part = members[c : c + batch]
            fits = _fit_batch(
                stack,
                y,
                [starts[i] for i in part],
                [lengths[i] for i in part],
                scale,
                velocities,
                p_from,
                row_cost,
            )
            for i, f in zip(part, fits, strict=True):
                out[i] = f
    return out


def _fit_batch(
    stack, y, starts, lengths, scale, velocities, p_from, row_cost=None
) -> list[StackFits]:
    n_prim, n_dof = len(stack), y.shape[1]
    uniq, inverse = [], []
    for lens in lengths:
        lens = np.asarray(lens, dtype=np.int64)
        if lens.shape[0] < 2 or bool(np.all(lens[1:] > lens[:-1])):
            u, inv = lens, slice(0, lens.shape[0])  # already sorted and distinct
        else:
            u, inv = np.unique(lens, return_inverse=True)
        uniq.append(u)
        inverse.append(inv)
    n_s = len(starts)
    n_ends = np.array([u.shape[0] for u in uniq], dtype=np.int64)
    width = max(1, int(n_ends.max(initial=0)))
    n_max = max([int(u[-1]) for u in uniq if u.shape[0]], default=1)
    if n_max > stack.n_steps:
        raise ValueError(f"pieces of {n_max} samples exceed the bank's {stack.n_steps} steps")
    lens_arr = np.zeros((n_s, width), dtype=np.int64)
    ext = np.ones((n_s, width))
    yt = np.zeros((n_dof, n_max, n_s))
    y2 = np.zeros((n_s, n_max, n_dof))
    vm = np.zeros((n_s, n_dof))
    origins = np.zeros((n_s, n_dof))
    for i, (a, u) in enumerate(zip(starts, uniq, strict=True)):
        if u.shape[0] == 0:
            continue
        m = int(u[-1])
        if a < 0 or a + m > y.shape[0]:
            raise ValueError(f"pieces from sample {a} of {m} samples leave the recording")
        # Work relative to the first sample: G + P = 1, so shifting y shifts g and p0
        # only, and the small ridge then does not depend on where the piece sits.
        origins[i] = y[a]
        lens_arr[i, : u.shape[0]] = u
        yt[:, :m, i] = (np.asarray(y[a : a + m], dtype=float) - origins[i]).T
        if velocities is not None:
            vm[i] = velocities[a]
    # all starts at once (zero beyond each piece, which no read reaches): running sums
    # and extents along the samples, as per piece
    y2[:] = np.cumsum(yt * yt, axis=1).transpose(2, 1, 0)
    span = np.maximum.accumulate(yt, axis=1) - np.minimum.accumulate(yt, axis=1)
    # (n_max, n_s); a still stretch (a robot standing still) has no extent: floored so
    # that its noise is not 0
    extent = np.maximum(span.max(axis=0), EXTENT_FLOOR * scale)
    for i, u in enumerate(uniq):
        if u.shape[0]:
            ext[i, : u.shape[0]] = extent[u - 1, i]
    klim, kfirst, kept = shared_window(stack, n_max)
    shared = shared_sums(stack.step, stack.hom_p, stack.hom_v, yt, klim, kfirst, kept)
    score = np.full((n_s, n_prim, width), -np.inf)
    row = np.zeros((n_s, n_prim, width), dtype=np.int64)
    theta = np.zeros((n_s, n_prim, width, n_dof, 3))
    misfit = np.full((n_s, n_prim, width), np.inf)
    prior = np.zeros((n_s, n_prim, width))
    if n_prim > p_from:
        arr = stack.arrays()
        score_pieces(
            yt,
            y2,
            lens_arr,
            n_ends,
            ext,
            vm,
            float(scale),
            float((FLOOR_RATIO * scale) ** 2),
            bool(stack.learned),
            stack.taus,
            stack.phase0,
            float(stack.dt),
            stack.base,
            stack.lo,
            stack.hi,
            stack.start,
            shared,
            kfirst,
            arr["force"],
            arr["factors"],
            arr["az_bz"],
            arr["scaled"],
            arr["dg"],
            arr["noise"],
            arr["anchored"],
            arr["anchor"],
            arr["row_cost"] if row_cost is None else row_cost,
            arr["offset_mean"],
            arr["offset_inv"],
            arr["group"],
            arr["n_group"],
            stack.consts,
            int(p_from),
            score,
            row,
            theta,
            misfit,
            prior,
        )
    # back to absolute positions: the goal and start of every fit shift by the origin
    theta[:, p_from:, :, :, 0] += origins[:, None, None, :]
    theta[:, p_from:, :, :, 1] += origins[:, None, None, :]
    return [
        StackFits(
            score[i][:, inv], row[i][:, inv], theta[i][:, inv], misfit[i][:, inv], prior[i][:, inv]
        )
        for i, inv in enumerate(inverse)
    ]


def fit_piece_ends(
    bank: ResponseBank,
    y: FloatArray,
    lengths: NDArray[np.int64],
    scale: float,
    *,
    noise: FloatArray | None = None,
    anchored: NDArray[np.bool_] | None = None,
    anchor: FloatArray | None = None,
    start_velocity: FloatArray | None = None,
    r_lo: float = R_LO,
    r_hi: float = R_HI,
) -> PieceFits:
    """Fit the primitive behind ``bank`` to ``y[:h]`` for every ``h`` in ``lengths``.

    For each ``tau`` row the goal, start and start velocity of every DOF follow from
    least squares; the best admissible row per piece is returned. Ends where no row is
    admissible get score -inf, misfit inf and theta 0.

    Parameters
    ----------
    bank : ResponseBank
        Responses with ``n_steps >= max(lengths)``.
    y : ndarray, shape (n, n_dof)
        The recording from the piece's first sample on (``n >= max(lengths)``).
    lengths : ndarray of int, shape (n_ends,)
        Piece lengths in samples, each at least 4.
    scale : float
        Length scale ``A`` of the recording.
    noise : ndarray, shape (n_dof,), optional
        The primitive's relative noise variance; the residual variance of a piece of
        extent ``E`` is then ``noise * E^2`` (the learned ``R``), and the start state gets
        a Gaussian prior (the ``p(s_1)`` of the paper's complete-data likelihood):
        ``p0`` around the first sample, ``v0`` around the observed start velocity.
        Without it ``R`` takes its maximum-likelihood value per piece and no prior is used.
    anchored : ndarray of bool, shape (n_dof,), optional
        Unscaled DOF whose ``g - p0`` gets a prior around ``anchor``.
    anchor : ndarray, shape (n_dof,), optional
        The primitive's ``delta_g``.
    start_velocity : ndarray, shape (n_dof,), optional
        Observed velocity at the piece's first sample (units per second).
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    entry = stack_entry(bank, r_lo, r_hi)
    stack = BankStack(entry, model_constants(), learned=noise is not None)
    stack.append(entry, noise=noise, anchored=anchored, anchor=anchor)
    velocities = None if start_velocity is None else np.asarray(start_velocity, float)[None]
    fits = fit_stack_starts(stack, y, [0], [lengths], scale, velocities=velocities)[0]
    row = fits.row[0]
    return PieceFits(
        lengths=lengths,
        score=fits.score[0],
        tau=bank.taus[row],
        theta=fits.theta[0],
        misfit=fits.misfit[0],
        phase0=bank.phase0[row],
    )


def duration_grid(shortest: float, longest: float, *, step: float = 1.03) -> FloatArray:
    """Geometric grid of ``tau`` for movements of ``shortest`` .. ``longest`` seconds."""
    lo, hi = 1.0 / longest, 1.0 / shortest
    n = int(np.ceil(np.log(hi / lo) / np.log(step))) + 1
    return lo * step ** np.arange(n)


def tau_grid(min_duration: float, max_duration: float, *, step: float = 1.03) -> FloatArray:
    """Geometric grid of ``tau`` covering pieces of ``min_duration`` .. ``max_duration`` s."""
    lo = R_LO / max_duration
    hi = R_HI / min_duration
    n = int(np.ceil(np.log(hi / lo) / np.log(step))) + 1
    return lo * step ** np.arange(n)
