"""Scoring pieces of a recording against a primitive: the engine's hot loop.

A piece ``y[a : a + h]`` is scored against a primitive by the likelihood of the
stochastic DMP in the limit of vanishing process noise (``Q -> 0``), with the
observation noise ``R`` at its maximum-likelihood value: for each ``tau`` of the
primitive's :class:`~engine.response.ResponseBank`, the goal, start and start velocity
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

import dataclasses
import hashlib
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.kernels import bank_tables, factor_tables, score_pieces, shared_sums
from engine.response import ResponseBank

FloatArray = NDArray[np.float64]

R_LO = 0.8
R_HI = 1.15
FLOOR_RATIO = 1e-3
#: Prior sd of ``g - p0`` of an unscaled DOF, relative to the piece's extent.
GOAL_PRIOR = 0.1
#: Weight of the prior of ``p0`` around the first sample, in observations.
START_WEIGHT = 10.0
#: Prior sd of the start velocity around the observed one, in extents per duration.
VELOCITY_PRIOR = 0.3
#: Cost of starting part-way into a movement, in score-seconds per unit of phase.
OFFSET_COST = 2.0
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
class PieceTables:
    """Data-independent prefix sums of a bank on each row's admissible lengths.

    Row ``r`` may explain pieces of ``h`` samples with ``lo[r] <= h - 1 <= hi[r]`` (the
    piece covers ``R_LO .. R_HI`` of the movement); entry ``start[r] + h - 1 - lo[r]``
    of the tables holds the sums over the first ``h`` samples.

    Attributes
    ----------
    lo, hi, start : ndarray of int, shape (n_rows,)
    xx : ndarray, shape (total, n_dof, 6)
        ``sum X X^T`` (upper triangle: 00 01 02 11 12 22).
    xf : ndarray, shape (total, n_dof, 3)
        ``sum X F``.
    ff : ndarray, shape (total, n_dof)
        ``sum F^2``.
    """

    lo: NDArray[np.int64]
    hi: NDArray[np.int64]
    start: NDArray[np.int64]
    xx: FloatArray
    xf: FloatArray
    ff: FloatArray


def admissible_windows(
    bank: ResponseBank, r_lo: float = R_LO, r_hi: float = R_HI
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """First and last admissible ``h - 1`` per row (``lo > hi`` where none is)."""
    k = np.arange(bank.n_steps)
    cover = bank.phase0[:, None] + bank.taus[:, None] * k[None, :] * bank.dt
    ok = (cover >= r_lo) & (cover <= r_hi)
    anyok = ok.any(axis=1)
    lo = np.where(anyok, np.argmax(ok, axis=1), 1).astype(np.int64)
    hi = np.where(anyok, bank.n_steps - 1 - np.argmax(ok[:, ::-1], axis=1), 0).astype(np.int64)
    return lo, hi


def piece_tables(bank: ResponseBank, r_lo: float = R_LO, r_hi: float = R_HI) -> PieceTables:
    """Prefix sums of ``X X^T``, ``X F`` and ``F^2`` of ``bank`` on the admissible rows."""
    lo, hi = admissible_windows(bank, r_lo, r_hi)
    count = np.maximum(hi - lo + 1, 0)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    xx, xf, ff = bank_tables(
        bank.design, np.ascontiguousarray(bank.offset), lo, hi, start, int(count.sum())
    )
    return PieceTables(lo, hi, start, xx, xf, ff)


@dataclass(frozen=True)
class StackEntry:
    """What a :class:`BankStack` keeps of one primitive's bank (no design matrix).

    ``taus``, ``phase0``, ``dt``, ``n_steps``, ``step``, ``hom_p`` and ``hom_v`` describe
    the grid and are shared by every primitive with the same gains; ``force`` (here of
    shape (n_tau, n_dof, n_steps): one contiguous series per row and DOF), the tables and
    ``az_bz``, ``scaled``, ``delta_g`` are the primitive's own (see
    :class:`~engine.response.ResponseBank` and :class:`PieceTables`). ``key`` identifies
    the content (empty: not to be cached), ``grid`` the grid and gains (empty: compare
    the arrays).
    """

    taus: FloatArray
    phase0: FloatArray
    dt: float
    n_steps: int
    step: FloatArray
    hom_p: FloatArray
    hom_v: FloatArray
    force: FloatArray
    tables: PieceTables
    az_bz: float
    scaled: NDArray[np.bool_]
    delta_g: FloatArray
    key: bytes = b""
    grid: bytes = b""

    @property
    def nbytes(self) -> int:
        t = self.tables
        arrays = (self.step, self.hom_p, self.hom_v, self.force, t.xx, t.xf, t.ff)
        return int(sum(a.nbytes for a in arrays))


def stack_entry(
    bank: ResponseBank,
    r_lo: float = R_LO,
    r_hi: float = R_HI,
    *,
    key: bytes = b"",
    grid: bytes = b"",
) -> StackEntry:
    """The tables and responses of ``bank`` a :class:`BankStack` needs."""
    return StackEntry(
        taus=bank.taus,
        phase0=bank.phase0,
        dt=bank.dt,
        n_steps=bank.n_steps,
        step=bank.step,
        hom_p=bank.hom_p,
        hom_v=bank.hom_v,
        force=np.ascontiguousarray(bank.force.transpose(0, 2, 1)),
        tables=piece_tables(bank, r_lo, r_hi),
        az_bz=bank.az_bz,
        scaled=bank.scaled,
        delta_g=bank.delta_g,
        key=key,
        grid=grid,
    )


class BankStack:
    """The banks of several primitives on one grid, stacked for one compiled pass.

    All entries must share ``taus``, ``phase0``, ``dt``, ``n_steps`` and the gains
    (``alpha_z``, ``beta_z``): their ``step``, ``hom_p`` and ``hom_v`` are then equal, so
    their products with the data are computed once per piece start for all of them.
    """

    #: Per-primitive arrays, stacked along a new first axis for the kernel.
    _FIELDS = (
        "force",
        "xx",
        "factors",
        "az_bz",
        "scaled",
        "dg",
        "noise",
        "anchored",
        "anchor",
    )

    def __init__(self, entry: StackEntry, *, learned: bool = True) -> None:
        #: Score with each primitive's learned noise and the start-state prior (else with
        #: the maximum-likelihood noise and no prior); every entry then needs its noise.
        self.learned = learned
        self.taus = entry.taus
        self.phase0 = entry.phase0
        self.dt = entry.dt
        self.n_steps = entry.n_steps
        _, first, base = np.unique(entry.taus, return_index=True, return_inverse=True)
        self.base = base.astype(np.int64)
        self.step = np.ascontiguousarray(entry.step[first])
        self.hom_p = np.ascontiguousarray(entry.hom_p[first])
        self.hom_v = np.ascontiguousarray(entry.hom_v[first])
        t = entry.tables
        self.lo, self.hi, self.start = t.lo, t.hi, t.start
        count = np.maximum(self.hi - self.lo + 1, 0)
        # samples any row of each base tau needs
        self.klim = np.zeros(self.step.shape[0], dtype=np.int64)
        np.maximum.at(self.klim, self.base, np.where(count > 0, self.hi + 1, 0))
        self.n_dof = entry.force.shape[1]
        self._parts: dict[str, list[np.ndarray]] = {name: [] for name in self._FIELDS}
        # stacked arrays already in _parts (their first element), by field
        self._base: dict[str, np.ndarray] = {}
        self._n = 0
        self._keys: list[bytes] = []
        self._stacked: dict[str, np.ndarray] | None = None
        # what compatible() compares, without the tables (the stack keeps its own copy)
        empty = np.empty(0)
        slim = {
            "force": empty,
            "tables": dataclasses.replace(entry.tables, xx=empty, xf=empty, ff=empty),
        }
        if entry.grid:  # compared by key: the shared responses need not be kept
            slim.update(step=empty, hom_p=empty, hom_v=empty)
        self._template = dataclasses.replace(entry, **slim)

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-primitive arrays stacked (computed once after each append).

        Stacks of content-keyed entries are memoised (:data:`STACK_CACHE_SIZE`), so a
        library segmenting many recordings is stacked once. The stack keeps one copy:
        after stacking, the stacked arrays replace the per-primitive parts.
        """
        if self._stacked is None:
            key = tuple(self._keys) if all(self._keys) else None
            hit = _cache_get(_stacks, key)
            if hit is None:
                hit = {k: _stack(v, self._base.get(k)) for k, v in self._parts.items()}
                for a in hit.values():
                    a.setflags(write=False)
                _cache_put(_stacks, key, hit, STACK_CACHE_SIZE)
            self._stacked = hit
            self._base = dict(hit)
            self._parts = {k: [v] for k, v in hit.items()}
        return self._stacked

    def __len__(self) -> int:
        return self._n

    def compatible(self, entry: StackEntry) -> bool:
        """Whether ``entry`` is on this stack's grid with the same shared responses."""
        t = self._template
        if entry.grid and t.grid:
            return entry.grid == t.grid
        return (
            entry.dt == t.dt
            and entry.n_steps == t.n_steps
            and np.array_equal(entry.taus, t.taus)
            and np.array_equal(entry.phase0, t.phase0)
            and np.array_equal(entry.tables.lo, t.tables.lo)
            and np.array_equal(entry.tables.hi, t.tables.hi)
            and np.array_equal(entry.step, t.step)
            and np.array_equal(entry.hom_p, t.hom_p)
            and np.array_equal(entry.hom_v, t.hom_v)
        )

    def append(
        self,
        entry: StackEntry,
        *,
        noise: FloatArray | None = None,
        anchored: NDArray[np.bool_] | None = None,
        anchor: FloatArray | None = None,
    ) -> None:
        """Add one primitive (with its learned noise and ``delta_g`` prior)."""
        if not self.compatible(entry):
            raise ValueError("the bank is not on this stack's grid")
        if self.learned and noise is None:
            raise ValueError("a stack scoring with learned noise needs each primitive's noise")
        n_dof = self.n_dof
        nz = np.ones(n_dof) if noise is None else np.maximum(noise, NOISE_FLOOR)
        anc = np.zeros(n_dof, dtype=bool) if anchored is None else np.asarray(anchored, bool)
        m = np.zeros(n_dof) if anchor is None else np.where(anc, anchor, 0.0)
        t = entry.tables
        key = b""
        if entry.key:
            h = hashlib.blake2b(entry.key, digest_size=20)
            for a in (nz, anc, m, np.array([self.learned]), _consts()):
                h.update(np.ascontiguousarray(a).tobytes())
            key = h.digest()
        factors = _cache_get(_factors, key)
        if factors is None:
            factors = factor_tables(
                t.xx, t.xf, t.ff, t.lo, t.hi, t.start, self.taus, nz, anc, self.learned, _consts()
            )
            factors.setflags(write=False)
            _cache_put(_factors, key, factors, FACTOR_CACHE_SIZE)
        values = {
            "force": entry.force,
            "xx": entry.tables.xx,
            "factors": factors,
            "az_bz": np.float64(entry.az_bz),
            "scaled": entry.scaled,
            "dg": entry.delta_g,
            "noise": nz,
            "anchored": anc,
            "anchor": m,
        }
        for k, v in values.items():
            self._parts[k].append(v)
        self._keys.append(key)
        self._n += 1
        self._stacked = None


def _stack(parts: list[np.ndarray], base: np.ndarray | None) -> np.ndarray:
    """Stack per-primitive arrays; ``base``, if among them, is already stacked."""
    if len(parts) == 1:
        return base if parts[0] is base else np.asarray(parts[0])[None]  # a view, no copy
    return np.concatenate([p if p is base else np.asarray(p)[None] for p in parts])


#: Stacked libraries and factor tables kept between segmentations (content-keyed).
STACK_CACHE_SIZE = 2
FACTOR_CACHE_SIZE = 64
_stacks: OrderedDict[tuple[bytes, ...], dict[str, np.ndarray]] = OrderedDict()
_factors: OrderedDict[bytes, FloatArray] = OrderedDict()
_cache_lock = threading.Lock()


def _cache_get(cache: OrderedDict, key: object) -> Any:
    if key is None or key == b"":
        return None
    with _cache_lock:
        hit = cache.get(key)
        if hit is not None:
            cache.move_to_end(key)
        return hit


def _cache_put(cache: OrderedDict, key: object, value: object, size: int) -> None:
    if key is None or key == b"":
        return
    with _cache_lock:
        cache[key] = value
        while len(cache) > size:
            cache.popitem(last=False)


@dataclass(frozen=True)
class StackFits:
    """Best fits of every primitive of a stack; arrays of shape (n_prim, n_ends, ...)."""

    score: FloatArray
    row: NDArray[np.int64]
    theta: FloatArray
    misfit: FloatArray


def _consts() -> FloatArray:
    """The model constants the kernels read, at their current values."""
    return np.array([START_WEIGHT, VELOCITY_PRIOR, GOAL_PRIOR, OFFSET_COST, NOISE_FLOOR])


#: Bytes of shared sums one kernel call may hold: starts are scored in batches of as many
#: as fit (at least 4, at most 32); more starts per call reuse each row of the banks more.
SHARED_BUDGET = 24 * 2**20


def start_batch(stack: BankStack, n_max: int) -> int:
    """Starts per kernel call for pieces of up to ``n_max`` samples."""
    per_start = stack.step.shape[0] * n_max * stack.n_dof * 3 * 8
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

    Returns
    -------
    list of StackFits
        One per start, arrays of shape (n_prim, n_ends_of_that_start, ...).
    """
    out: list[StackFits] = []
    n_max = max((int(np.max(lens)) for lens in lengths if len(lens)), default=1)
    batch = start_batch(stack, n_max)
    for c in range(0, len(starts), batch):
        out.extend(
            _fit_batch(
                stack,
                y,
                list(starts[c : c + batch]),
                list(lengths[c : c + batch]),
                scale,
                velocities,
                p_from,
            )
        )
    return out


def _fit_batch(stack, y, starts, lengths, scale, velocities, p_from) -> list[StackFits]:
    n_prim, n_dof = len(stack), y.shape[1]
    uniq, inverse = [], []
    for lens in lengths:
        u, inv = np.unique(np.asarray(lens, dtype=np.int64), return_inverse=True)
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
        rel = np.asarray(y[a : a + m], dtype=float) - origins[i]
        lens_arr[i, : u.shape[0]] = u
        ext[i, : u.shape[0]] = piece_extent(rel)[u - 1]
        yt[:, :m, i] = rel.T
        y2[i, :m] = np.cumsum(rel * rel, axis=0)
        if velocities is not None:
            vm[i] = velocities[a]
    shared = shared_sums(stack.step, stack.hom_p, stack.hom_v, yt, np.minimum(stack.klim, n_max))
    score = np.full((n_s, n_prim, width), -np.inf)
    row = np.zeros((n_s, n_prim, width), dtype=np.int64)
    theta = np.zeros((n_s, n_prim, width, n_dof, 3))
    misfit = np.full((n_s, n_prim, width), np.inf)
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
            arr["force"],
            arr["xx"],
            arr["factors"],
            arr["az_bz"],
            arr["scaled"],
            arr["dg"],
            arr["noise"],
            arr["anchored"],
            arr["anchor"],
            _consts(),
            int(p_from),
            score,
            row,
            theta,
            misfit,
        )
    fits = []
    for i, inv in enumerate(inverse):
        th = theta[i][:, inv]
        th[p_from:, :, :, 0] += origins[i]
        th[p_from:, :, :, 1] += origins[i]
        fits.append(StackFits(score[i][:, inv], row[i][:, inv], th, misfit[i][:, inv]))
    return fits


def fit_stack_ends(
    stack: BankStack,
    y: FloatArray,
    lengths: NDArray[np.int64],
    scale: float,
    *,
    start_velocity: FloatArray | None = None,
    p_from: int = 0,
) -> StackFits:
    """Fit every primitive of ``stack`` (from ``p_from`` on) to ``y[:h]`` per ``h``.

    See :func:`fit_piece_ends` for the model and :func:`fit_stack_starts` for many
    starts at once.
    """
    velocities = None if start_velocity is None else np.asarray(start_velocity, float)[None]
    return fit_stack_starts(
        stack,
        y,
        [0],
        [np.asarray(lengths, dtype=np.int64)],
        scale,
        velocities=velocities,
        p_from=p_from,
    )[0]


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
    stack = BankStack(entry, learned=noise is not None)
    stack.append(entry, noise=noise, anchored=anchored, anchor=anchor)
    fits = fit_stack_ends(stack, y, lengths, scale, start_velocity=start_velocity)
    row = fits.row[0]
    return PieceFits(
        lengths=lengths,
        score=fits.score[0],
        tau=bank.taus[row],
        theta=fits.theta[0],
        misfit=fits.misfit[0],
        phase0=bank.phase0[row],
    )


def piece_extent(y: FloatArray) -> FloatArray:
    """Extent (largest range over DOF) of ``y[:h]`` for every ``h``, shape (n,)."""
    hi = np.maximum.accumulate(y, axis=0)
    lo = np.minimum.accumulate(y, axis=0)
    return np.maximum((hi - lo).max(axis=1), 1e-300)


def tau_grid(min_duration: float, max_duration: float, *, step: float = 1.03) -> FloatArray:
    """Geometric grid of ``tau`` covering pieces of ``min_duration`` .. ``max_duration`` s."""
    lo = R_LO / max_duration
    hi = R_HI / min_duration
    n = int(np.ceil(np.log(hi / lo) / np.log(step))) + 1
    return lo * step ** np.arange(n)
