"""A library's response banks stacked for the compiled scoring pass.

A :class:`StackEntry` is what scoring needs of one primitive's
:class:`~engine.matching.response.ResponseBank`: the primitive-independent responses of the grid,
its forcing response and the data-independent tables of :func:`piece_tables`. A
:class:`BankStack` holds the entries of the primitives on one grid, with their Cholesky
factors, as arrays with a leading primitive axis (see :mod:`engine.matching.kernels`).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.matching.memo import Memo
from engine.matching.response import ResponseBank
from engine.matching.table_kernels import bank_tables, factor_tables

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PieceTables:
    """Data-independent prefix sums of a bank on each row's admissible lengths.

    Row ``r`` may explain pieces of ``h`` samples with ``lo[r] <= h - 1 <= hi[r]`` (see
    :func:`admissible_windows`); entry ``start[r] + h - 1 - lo[r]`` of the tables holds
    the sums over the first ``h`` samples.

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
    bank: ResponseBank, r_lo: float, r_hi: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """First and last admissible ``h - 1`` per row (``lo > hi`` where none is).

    A piece of ``h`` samples is admissible for a row when it covers ``r_lo .. r_hi`` of
    the row's movement: ``r_lo <= phase0 + tau (h - 1) dt <= r_hi``.
    """
    k = np.arange(bank.n_steps)
    cover = bank.phase0[:, None] + bank.taus[:, None] * k[None, :] * bank.dt
    ok = (cover >= r_lo) & (cover <= r_hi)
    anyok = ok.any(axis=1)
    lo = np.where(anyok, np.argmax(ok, axis=1), 1).astype(np.int64)
    hi = np.where(anyok, bank.n_steps - 1 - np.argmax(ok[:, ::-1], axis=1), 0).astype(np.int64)
    return lo, hi


def piece_tables(bank: ResponseBank, r_lo: float, r_hi: float) -> PieceTables:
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
    :class:`~engine.matching.response.ResponseBank` and :class:`PieceTables`). ``key`` identifies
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


def stack_entry(
    bank: ResponseBank,
    r_lo: float,
    r_hi: float,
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
        "factors",
        "az_bz",
        "scaled",
        "dg",
        "noise",
        "anchored",
        "anchor",
        "row_cost",
        "offset_mean",
        "offset_inv",
        "group",
        "n_group",
    )

    def __init__(self, entry: StackEntry, consts: FloatArray, *, learned: bool = True) -> None:
        #: Score with each primitive's learned noise and the start-state prior (else with
        #: the maximum-likelihood noise and no prior); every entry then needs its noise.
        self.learned = learned
        #: The model constants in force (``engine.matching.scoring.model_constants()``), read
        #: by the kernels: START_WEIGHT, VELOCITY_PRIOR, GOAL_PRIOR, OFFSET_COST, NOISE_FLOOR.
        self.consts = consts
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
        # first sample any row of each base tau reads (the shared sums keep klim - kfirst)
        self.kfirst = np.full(self.step.shape[0], np.iinfo(np.int64).max, dtype=np.int64)
        np.minimum.at(self.kfirst, self.base[count > 0], self.lo[count > 0])
        self.kfirst = np.minimum(self.kfirst, self.klim)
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
            hit = _stacks.get(key)
            if hit is None:
                hit = {k: _stack(v, self._base.get(k)) for k, v in self._parts.items()}
                for a in hit.values():
                    a.setflags(write=False)
                _stacks.put(key, hit)
            self._stacked = hit
            self._base = dict(hit)
            self._parts = {k: [v] for k, v in hit.items()}
        return self._stacked

    def __len__(self) -> int:
        return self._n

    def copy(self) -> BankStack:
        """A stack with the same entries that can grow and be stacked apart from this one
        (the arrays are shared, the lists of parts are not)."""
        out = copy.copy(self)
        out._parts = {k: list(v) for k, v in self._parts.items()}
        out._base = dict(self._base)
        out._keys = list(self._keys)
        return out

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
        row_cost: FloatArray | None = None,
        offset_mean: FloatArray | None = None,
        offset_inv: FloatArray | None = None,
        group: NDArray[np.int64] | None = None,
    ) -> None:
        """Add one primitive (with its learned noise, ``delta_g`` prior and priors).

        ``row_cost`` (one per row, score-seconds; ``inf`` skips the row) is the
        primitive's duration prior on the grid; ``offset_mean`` and ``offset_inv`` (per
        DOF) its goal-offset prior (:mod:`engine.matching.priors`; default: none).
        ``group`` (per DOF, ``0 .. k - 1``) gives each of ``k`` groups of DOF its own
        phase (:attr:`engine.Primitive.dof_groups`; default: one phase for all).
        """
        if not self.compatible(entry):
            raise ValueError("the bank is not on this stack's grid")
        if self.learned and noise is None:
            raise ValueError("a stack scoring with learned noise needs each primitive's noise")
        n_dof = self.n_dof
        nz = np.ones(n_dof) if noise is None else np.maximum(noise, self.consts[4])
        anc = np.zeros(n_dof, dtype=bool) if anchored is None else np.asarray(anchored, bool)
        m = np.zeros(n_dof) if anchor is None else np.where(anc, anchor, 0.0)
        n_rows = self.taus.shape[0]
        rc = np.zeros(n_rows) if row_cost is None else np.asarray(row_cost, dtype=float)
        if rc.shape != (n_rows,):
            raise ValueError(f"row_cost must have shape ({n_rows},), got {rc.shape}")
        om = np.zeros(n_dof) if offset_mean is None else np.asarray(offset_mean, dtype=float)
        oi = np.zeros(n_dof) if offset_inv is None else np.asarray(offset_inv, dtype=float)
        grp = np.zeros(n_dof, dtype=np.int64) if group is None else np.asarray(group, np.int64)
        if grp.shape != (n_dof,) or set(grp.tolist()) != set(range(int(grp.max()) + 1)):
            raise ValueError(f"group must number the {n_dof} DOF 0 .. k - 1, got {grp}")
        t = entry.tables
        key = b""
        if entry.key:
            h = hashlib.blake2b(entry.key, digest_size=20)
            for a in (nz, anc, m, np.array([self.learned]), self.consts):
                h.update(np.ascontiguousarray(a).tobytes())
            key = h.digest()
        factors = _factors.get(key)
        if factors is None:
            factors = factor_tables(
                t.xx, t.xf, t.ff, t.lo, t.hi, t.start, self.taus, nz, anc, self.learned, self.consts
            )
            factors.setflags(write=False)
            _factors.put(key, factors)
        values = {
            "force": entry.force,
            "factors": factors,
            "az_bz": np.float64(entry.az_bz),
            "scaled": entry.scaled,
            "dg": entry.delta_g,
            "noise": nz,
            "anchored": anc,
            "anchor": m,
            "row_cost": rc,
            "offset_mean": om,
            "offset_inv": oi,
            "group": grp,
            "n_group": np.int64(grp.max() + 1),
        }
        for k, v in values.items():
            self._parts[k].append(v)
        if key:  # the stacked arrays hold the row costs too
            key = hashlib.blake2b(
                key + rc.tobytes() + om.tobytes() + oi.tobytes() + grp.tobytes(), digest_size=20
            )
            key = key.digest()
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
_stacks: Memo[dict[str, np.ndarray]] = Memo(STACK_CACHE_SIZE)
_factors: Memo[FloatArray] = Memo(FACTOR_CACHE_SIZE)
