"""Step 2 of the paper: every (candidate end, primitive) pair from one start, scored.

:class:`LibraryMatcher` holds the response banks of a library for one recording and
answers, for a start sample and a set of end samples, the best-fitting primitive of each
piece with its score, ``tau`` and ``(g, p0, v0)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import smoothed_velocity
from engine.matching import library_memo
from engine.matching.bank_stack import BankStack, StackEntry
from engine.matching.entries import cached_entry
from engine.matching.matches import FitsView, PieceMatches
from engine.matching.prior_memo import cached_prior
from engine.matching.priors import MatchPrior, duration_costs
from engine.matching.rhythmic import PHASES, RhythmicStack, period_grid
from engine.matching.scoring import (
    StackFits,
    duration_grid,
    fit_stack_starts,
    model_constants,
    tau_grid,
)
from engine.matching.under_way import refuse_at_rest, under_way
from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]

#: Fractions of a movement that may already be done where a piece starts: a piece of a
#: co-articulated movement begins while the movement is under way (its first part
#: belongs to the previous piece).
PHASE_OFFSETS: tuple[float, ...] = (0.0, 0.07, 0.14, 0.21)

#: Most stacks of primitives learned in one run kept built (about 5-10 MB each); the
#: others are rebuilt from their primitive when a request needs them again.
LEARNED_STACKS_KEPT = 4


def _calibrated(
    score: FloatArray, misfit: FloatArray, prior: FloatArray, calibration: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Calibrated misfit and noise level of fits, shapes (n_primitives, n_ends).

    ``calibration`` holds one factor per primitive (rows).
    """
    cal = np.asarray(calibration, dtype=float).reshape(-1, *([1] * (misfit.ndim - 1)))
    with np.errstate(invalid="ignore"):
        level = np.where(np.isfinite(score), score + prior + 0.5 * misfit, -np.inf)
    return misfit / cal, level


class LibraryMatcher:
    """Scores pieces of one recording against a growing list of primitives."""

    def __init__(
        self,
        y: FloatArray,
        dt: float,
        scale: float,
        *,
        min_duration: float,
        max_duration: float,
        learned_noise: bool = True,
        phase_offsets: Sequence[float] = PHASE_OFFSETS,
        velocity: FloatArray | None = None,
        priors: bool = True,
        lock_misfit: float | None = None,
        rhythmic_max_duration: float | None = None,
        durations: tuple[float, float] | None = None,
        moving: NDArray[np.bool_] | None = None,
        still_offset: float = 0.0,
        cover: tuple[float, float] | None = None,
        memo: bool = True,
    ) -> None:
        #: share of a movement a discrete piece covers, ``(r_lo, r_hi)`` (``None``: the
        #: scoring's ``R_LO``, ``R_HI``)
        self.cover = cover
        #: keep tables in the memo shared between runs (off for a one-off matcher)
        self.memo = memo
        self.learned_noise = learned_noise
        #: per sample, whether the recording is under way: only a piece starting there may
        #: start more than ``still_offset`` into a movement (``None``: every piece may)
        self.moving = None if moving is None else np.asarray(moving, dtype=bool)
        self.still_offset = float(still_offset)
        #: score matches with the duration and goal-offset priors of each primitive
        self.use_priors = priors
        #: a primitive learned in this run may not explain a piece that a primitive of
        #: the given library fits with a misfit below this (``None``: no lock). A learned
        #: primitive borrows its noise and has seen one piece; where the library already
        #: explains a piece well, a copy of one of its instances must not take it over.
        self.lock_misfit = lock_misfit
        self._priors: list[MatchPrior | None] = []
        self._row_costs: list[FloatArray] = []
        self._offsets: list[tuple[FloatArray, FloatArray]] = []
        #: each primitive's calibration (see :class:`PieceMatches`)
        self._calibration = np.zeros(0)
        #: observed velocity per sample (the prior mean of a piece's start velocity):
        #: ``velocity`` if given, else :func:`engine.kinematics.smoothed_velocity` of ``y``
        self.velocity = smoothed_velocity(y, dt) if velocity is None else velocity
        self.speed = np.linalg.norm(self.velocity, axis=1)  # per sample (under_way.py)
        self.y = y
        self.dt = dt
        self.scale = scale
        #: the time scales rows are built for: the movement durations ``durations`` (s)
        #: may have, else every duration a piece of the window could cover
        self.taus = (
            tau_grid(min_duration, max_duration) if durations is None else duration_grid(*durations)
        )
        self.max_len = int(np.floor(max_duration / dt)) + 1
        #: longest piece a rhythmic primitive may explain (samples)
        self.rhythmic_len = (
            self.max_len
            if rhythmic_max_duration is None
            else max(self.max_len, int(np.floor(rhythmic_max_duration / dt)) + 1)
        )
        self._rhythmic: set[int] = set()
        self.primitives: list[Primitive] = []
        self._under_way: list[tuple[bool, bool]] = []  # per primitive: under_way()
        self.phase_offsets = tuple(phase_offsets)
        # the rows of every primitive's bank: each tau at each phase offset
        self._row_taus = np.tile(self.taus, len(self.phase_offsets))
        self._row_phase0 = np.repeat(np.asarray(self.phase_offsets, dtype=float), len(self.taus))
        # primitives grouped by grid and gains: (stack, position in it) per primitive
        self._stacks: list[BankStack | None] = []
        self._where: list[tuple[int, int]] = []
        # stacks of primitives learned in this run, by stack index: their primitive (to
        # rebuild an evicted stack) and the most recently used ones still built
        self._learned: dict[int, Primitive] = {}
        self._built: list[int] = []
        self._cache: dict[tuple[int, tuple[int, ...]], PieceMatches] = {}
        # cached matches per start, to answer a request for a subset of their ends
        self._by_start: dict[int, set[tuple[int, tuple[int, ...]]]] = {}

    def add(self, primitive: Primitive, *, cache: bool = True) -> None:
        """Add a primitive (its responses are computed once, here).

        Cached matches stay valid: only the new primitive's rows are computed later.
        ``cache=False`` keeps its tables out of the memo shared between runs (for
        primitives learned in this run).
        """
        prior = cached_prior(primitive) if self.use_priors else None
        self._priors.append(prior)
        self._under_way.append(under_way(primitive))
        self._calibration = np.append(self._calibration, self._calibration_of(primitive))
        n_dof = primitive.n_dof
        if prior is None:
            self._row_costs.append(np.zeros(self._row_taus.shape[0]))
            self._offsets.append((np.zeros(n_dof), np.zeros(n_dof)))
        else:
            self._row_costs.append(duration_costs(prior, self._row_taus))
            inv = np.where(prior.scaled, 1.0 / prior.offset_spread, 0.0)
            self._offsets.append((prior.offset_mean, inv))
        if primitive.rhythmic:
            self._add_rhythmic(primitive, prior)
            return
        if not cache:
            # A primitive learned in this run gets a stack of its own (growing a shared
            # one would copy every primitive's tables again for each primitive learned),
            # kept built only while among the LEARNED_STACKS_KEPT most recently used: the
            # searches fit it once for every piece start and then read their cache.
            s_i = len(self._stacks)
            self._stacks.append(None)
            self._learned[s_i] = primitive
            self._where.append((s_i, 0))
            self.primitives.append(primitive)
            self._stack(s_i)
            return
        entry = self._entry(primitive, cache=cache)
        s_i = next(
            (
                i
                for i, st in enumerate(self._stacks)
                if i not in self._learned
                and i not in self._rhythmic
                and st is not None
                and st.compatible(entry)
            ),
            None,
        )
        if s_i is None:
            self._stacks.append(BankStack(entry, model_constants(), learned=self.learned_noise))
            s_i = len(self._stacks) - 1
        stack = self._stacks[s_i]
        self._append(stack, entry, primitive, len(self.primitives))
        self._where.append((s_i, len(stack) - 1))
        self.primitives.append(primitive)

    def _add_rhythmic(self, primitive: Primitive, prior: MatchPrior | None) -> None:
        """A rhythmic primitive gets a stack of its own (its rows are its own)."""
        prior = prior or cached_prior(primitive)
        shortest, longest = prior.duration_range()
        periods = period_grid(shortest, longest)
        per_row = np.repeat(periods, PHASES)
        cost = duration_costs(prior, 1.0 / per_row) if self.use_priors else np.zeros(len(per_row))
        self._row_costs[-1] = cost
        stack = RhythmicStack(
            primitive,
            periods,
            self.rhythmic_len,
            self.dt,
            row_cost=cost,
            start_weight=model_constants()[0],
        )
        self._rhythmic.add(len(self._stacks))
        self._where.append((len(self._stacks), 0))
        self._stacks.append(stack)
        self.primitives.append(primitive)

    def _entry(self, primitive: Primitive, *, cache: bool) -> StackEntry:
        """``primitive``'s tables on this matcher's grid (:func:`cached_entry`)."""
        grid = (self._row_taus, self.max_len, self.dt, self._row_phase0)
        return cached_entry(primitive, *grid, cache=cache and self.memo, cover=self.cover)

    def _append(self, stack: BankStack, entry: StackEntry, prim: Primitive, index: int) -> None:
        """Append the primitive at ``index`` of :attr:`primitives` to ``stack``."""
        stack.append(
            entry,
            noise=prim.noise if self.learned_noise else None,
            anchored=~prim.scaled,
            anchor=prim.delta_g,
            row_cost=self._row_costs[index],
            offset_mean=self._offsets[index][0],
            offset_inv=self._offsets[index][1],
            group=prim.phase_group,  # each group of DOF its own phase
        )

    def _stack(self, s_i: int) -> BankStack:
        """Stack ``s_i``, rebuilt first if it is a learned primitive's and was evicted."""
        stack = self._stacks[s_i]
        if s_i in self._learned:
            if stack is None:
                prim = self._learned[s_i]
                entry = self._entry(prim, cache=False)
                stack = BankStack(entry, model_constants(), learned=self.learned_noise)
                self._append(stack, entry, prim, self._where.index((s_i, 0)))
                self._stacks[s_i] = stack
            if s_i in self._built:
                self._built.remove(s_i)
            self._built.append(s_i)
            while len(self._built) > LEARNED_STACKS_KEPT:
                self._stacks[self._built.pop(0)] = None
        assert stack is not None
        return stack

    def extend(self, primitives: Sequence[Primitive]) -> None:
        """Add several primitives (to an empty matcher: as kept, if they were before)."""
        fresh = not self.primitives and self.memo
        if fresh and library_memo.restore(self, primitives):
            return
        for p in primitives:
            self.add(p)
        if fresh:
            library_memo.keep(self, primitives)

    def prepare(self) -> None:
        """Stack the discrete primitives' tables now (else at the first match; memoised)."""
        for s_i in range(len(self._stacks)):
            if s_i not in self._learned and s_i not in self._rhythmic:
                self._stack(s_i).arrays()

    def _fit_many(
        self, starts: list[int], lengths: list[NDArray[np.int64]], done: int
    ) -> list[tuple[FloatArray, ...]]:
        """Fits of primitives ``done ..`` (library order) to ``y[a : a + h]`` per start ``a``.

        Per start: score, tau, theta, misfit (calibrated), phase0, prior and level, each
        with the primitives first, shape (n_primitives - done, n_ends[, n_dof, 3]).
        Lengths beyond what a primitive can explain score ``-inf``.
        """
        parts: list[list[tuple]] = [[] for _ in starts]
        order: list[int] = []
        for s_i in range(len(self._stacks)):
            todo = [i for i, (s, _) in enumerate(self._where) if s == s_i and i >= done]
            if not todo:
                continue
            stack = self._stack(s_i)
            order.extend(todo)
            if s_i in self._rhythmic:
                fits = stack.fit(self.y, starts, lengths, self.scale)
                pos = slice(0, 1)
            else:
                pos = np.array([self._where[i][1] for i in todo], dtype=np.int64)
                fits = self._fit_discrete(stack, starts, lengths, int(pos[0]))
                if pos[-1] - pos[0] == pos.shape[0] - 1:  # consecutive: views, not copies
                    pos = slice(int(pos[0]), int(pos[-1]) + 1)
            for slot, f in zip(parts, fits, strict=True):
                row = f.row[pos]
                misfit, level = _calibrated(
                    f.score[pos], f.misfit[pos], f.prior[pos], self._calibration[todo]
                )
                slot.append(
                    (
                        f.score[pos],
                        stack.taus[row],
                        f.theta[pos],
                        misfit,
                        stack.phase0[row],
                        f.prior[pos],
                        level,
                    )
                )
        # primitives in library order (stacks hold them grouped by grid)
        if len(self._stacks) == 1:
            out = [sl[0] for sl in parts]  # one stack: already in library order
        else:
            rank = np.argsort(np.asarray(order, dtype=np.int64), kind="stable")
            out = [
                tuple(np.concatenate([piece[k] for piece in slot])[rank] for k in range(7))
                for slot in parts
            ]
        return refuse_at_rest(out, starts, lengths, self._under_way[done:], self.speed)

    def _fit_discrete(
        self, stack: BankStack, starts: list[int], lengths: list[NDArray[np.int64]], p_from: int
    ) -> list[StackFits]:
        """:func:`fit_stack_starts` on the lengths the discrete grid holds; ``-inf`` beyond."""
        short = [np.asarray(lens)[np.asarray(lens) <= self.max_len] for lens in lengths]
        kw = {
            "velocities": self.velocity,
            "p_from": p_from,
            "moving": self.moving,
            "still_offset": self.still_offset,
        }
        if all(a.shape[0] == np.shape(b)[0] for a, b in zip(short, lengths, strict=True)):
            return fit_stack_starts(stack, self.y, starts, lengths, self.scale, **kw)
        fits = fit_stack_starts(stack, self.y, starts, short, self.scale, **kw)
        out = []
        for f, lens in zip(fits, lengths, strict=True):
            lens = np.asarray(lens)
            keep = np.nonzero(lens <= self.max_len)[0]
            n_p, n_e = f.score.shape[0], lens.shape[0]
            score = np.full((n_p, n_e), -np.inf)
            row = np.zeros((n_p, n_e), dtype=np.int64)
            theta = np.zeros((n_p, n_e) + f.theta.shape[2:])
            misfit = np.full((n_p, n_e), np.inf)
            prior = np.zeros((n_p, n_e))
            score[:, keep], row[:, keep], theta[:, keep] = f.score, f.row, f.theta
            misfit[:, keep], prior[:, keep] = f.misfit, f.prior
            out.append(StackFits(score, row, theta, misfit, prior))
        return out

    def match_one(self, index: int, start: int, ends: NDArray[np.int64]) -> FitsView:
        """Fit one primitive (by index) to ``y[start : e + 1]`` for each ``e`` in ``ends``."""
        s_i, pos = self._where[index]
        stack = self._stack(s_i)
        lengths = np.asarray(ends, dtype=np.int64) - start + 1
        if s_i in self._rhythmic:
            f = stack.fit(self.y, [start], [lengths], self.scale)[0]
            pos = 0
        else:
            f = self._fit_discrete(stack, [start], [lengths], pos)[0]
        row = f.row[pos]
        misfit, level = _calibrated(
            f.score[pos : pos + 1],
            f.misfit[pos : pos + 1],
            f.prior[pos : pos + 1],
            self._calibration[[index]],
        )
        fits = (f.score[pos : pos + 1], None, None, misfit, None, None, level)
        score, _, _, misfit, _, _, level = refuse_at_rest(
            [fits], [start], [lengths], self._under_way[index : index + 1], self.speed
        )[0]
        return FitsView(
            score[0],
            stack.taus[row],
            f.theta[pos],
            misfit[0],
            stack.phase0[row],
            f.prior[pos],
            level[0],
        )

    def match(self, start: int, ends: NDArray[np.int64]) -> PieceMatches:
        """Fit every primitive to ``y[start : e + 1]`` for each ``e`` in ``ends``."""
        return self.match_many([(start, ends)])[0]

    def match_many(self, requests: Sequence[tuple[int, NDArray[np.int64]]]) -> list[PieceMatches]:
        """:meth:`match` for many ``(start, ends)`` at once (one compiled pass per batch).

        Results are cached; a request seen before is only extended by the primitives
        added since.
        """
        n_p = len(self.primitives)
        n_dof = self.y.shape[1]
        results: list[PieceMatches | None] = [None] * len(requests)
        pending: dict[int, list[int]] = {}
        keys = []
        for r_i, (start, ends) in enumerate(requests):
            ends = np.asarray(ends, dtype=np.int64)
            key = (int(start), tuple(ends.tolist()))
            keys.append((key, ends))
            hit = self._cache.get(key)
            if hit is not None and hit.score.shape[0] == n_p:
                results[r_i] = hit
                continue
            if hit is None:
                part = self._subset(key[0], ends, n_p)
                if part is not None:
                    results[r_i] = part
                    continue
            done = 0 if hit is None else hit.score.shape[0]
            pending.setdefault(done, []).append(r_i)
        for done, idxs in pending.items():
            todo = [i for i in idxs if keys[i][1].shape[0]]
            fits = self._fit_many(
                [keys[i][0][0] for i in todo], [keys[i][1] - keys[i][0][0] + 1 for i in todo], done
            )
            by_request = dict(zip(todo, fits, strict=True))
            for r_i in idxs:
                (start, _), ends = keys[r_i]
                n_e = ends.shape[0]
                fresh = by_request.get(r_i)
                if done == 0 and fresh is not None:
                    # nothing cached before: the fits as they come
                    score, tau, theta_all, misfit, phase0, _, level = fresh
                    self._lock(score, misfit)
                    m = np.argmax(score, axis=0)
                    best_theta = theta_all[m, np.arange(n_e)]
                    out = PieceMatches(start, ends, score, tau, best_theta, misfit, phase0, level)
                    self._remember(keys[r_i][0], out)
                    results[r_i] = out
                    continue
                score = np.full((n_p, n_e), -np.inf)
                tau = np.zeros((n_p, n_e))
                misfit = np.full((n_p, n_e), np.inf)
                phase0 = np.zeros((n_p, n_e))
                level = np.full((n_p, n_e), -np.inf)
                theta = np.zeros((n_e, n_dof, 3))
                hit = self._cache.get(keys[r_i][0])
                if hit is not None:
                    score[:done], tau[:done] = hit.score, hit.tau
                    misfit[:done], phase0[:done] = hit.misfit, hit.phase0
                    level[:done] = hit.level
                    theta[:] = hit.best_theta
                fresh = by_request.get(r_i)
                if fresh is not None:
                    score[done:], tau[done:], _, misfit[done:], phase0[done:] = fresh[:5]
                    level[done:] = fresh[6]
                    self._lock(score, misfit)
                    # the first best of all: a primitive added since wins only if better
                    m = np.argmax(score, axis=0)
                    won = np.nonzero(m >= done)[0]
                    theta[won] = fresh[2][m[won] - done, won]
                out = PieceMatches(start, ends, score, tau, theta, misfit, phase0, level)
                self._remember(keys[r_i][0], out)
                results[r_i] = out
        return [r for r in results if r is not None]

    def _calibration_of(self, primitive: Primitive) -> float:
        """A primitive's own calibration; one that has none (a learned primitive, one
        demonstration) gets the median of the primitives that have one."""
        demos = primitive.demonstrations
        if demos is not None and demos.held_out is not None:
            return demos.calibration
        own = [
            p.demonstrations.calibration
            for p in self.primitives
            if p.demonstrations is not None and p.demonstrations.held_out is not None
        ]
        return float(np.median(own)) if own else 1.0

    @property
    def calibration(self) -> FloatArray:
        """Each primitive's calibration, shape (n_primitives,) (see :class:`PieceMatches`)."""
        return self._calibration

    def _lock(self, score: FloatArray, misfit: FloatArray) -> None:
        """Mask (in place) learned primitives where a given one fits well (``lock_misfit``)."""
        if self.lock_misfit is None or not self._learned:
            return
        learned = [i for i, (s_i, _) in enumerate(self._where) if s_i in self._learned]
        base = [i for i in range(score.shape[0]) if i not in set(learned)]
        learned = [i for i in learned if i < score.shape[0]]
        if not learned or not base:
            return
        held = np.min(misfit[base], axis=0) < self.lock_misfit
        if np.any(held):
            score[np.ix_(learned, np.nonzero(held)[0])] = -np.inf

    def _remember(self, key: tuple[int, tuple[int, ...]], matches: PieceMatches) -> None:
        self._cache[key] = matches
        ends = matches.ends
        if ends.shape[0] < 2 or bool(np.all(ends[1:] > ends[:-1])):
            self._by_start.setdefault(matches.start, set()).add(key)

    def _subset(self, start: int, ends: NDArray[np.int64], n_p: int) -> PieceMatches | None:
        """Cached matches from ``start`` cut down to ``ends``, if some hold them all."""
        for key in self._by_start.get(start, ()):
            pm = self._cache[key]
            part = pm.at_ends(ends) if pm.score.shape[0] == n_p else None
            if part is not None:
                return part
        return None
