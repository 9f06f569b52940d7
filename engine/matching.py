"""Step 2 of the paper: every (candidate end, primitive) pair from one start, scored.

:class:`LibraryMatcher` holds the response banks of a library for one recording and
answers, for a start sample and a set of end samples, the best-fitting primitive of each
piece with its score, ``tau`` and ``(g, p0, v0)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.candidates import smoothed_velocity
from engine.primitive import Primitive
from engine.response import ResponseBank, response_bank
from engine.scoring import fit_piece_ends, tau_grid

FloatArray = NDArray[np.float64]

#: Fractions of a movement that may already be done where a piece starts: a piece of a
#: co-articulated movement begins while the movement is under way (its first part
#: belongs to the previous piece).
PHASE_OFFSETS: tuple[float, ...] = (0.0, 0.07, 0.14, 0.21)


@dataclass(frozen=True)
class PieceMatches:
    """Scores of every primitive for pieces ``y[start : end + 1]``.

    Attributes
    ----------
    start : int
    ends : ndarray of int, shape (n_ends,)
        Last sample of each piece (inclusive).
    score : ndarray, shape (n_primitives, n_ends)
    tau : ndarray, shape (n_primitives, n_ends)
    theta : ndarray, shape (n_primitives, n_ends, n_dof, 3)
    misfit : ndarray, shape (n_primitives, n_ends)
        Reduced chi-square of each fit (see :class:`engine.scoring.PieceFits`).
    """

    start: int
    ends: NDArray[np.int64]
    score: FloatArray
    tau: FloatArray
    theta: FloatArray
    misfit: FloatArray
    phase0: FloatArray

    def best(self) -> tuple[NDArray[np.int64], FloatArray]:
        """Index of the best primitive per end and its score."""
        if self.score.shape[0] == 0:
            return (
                np.zeros(self.ends.shape[0], dtype=np.int64),
                np.full(self.ends.shape[0], -np.inf),
            )
        m = np.argmax(self.score, axis=0)
        return m, self.score[m, np.arange(self.ends.shape[0])]


@dataclass(frozen=True)
class FitsView:
    """Scores, ``tau`` and ``(g, p0, v0)`` of one primitive for several ends."""

    score: FloatArray
    tau: FloatArray
    theta: FloatArray
    misfit: FloatArray
    phase0: FloatArray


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
    ) -> None:
        self.learned_noise = learned_noise
        self.velocity = smoothed_velocity(y, dt)
        self.y = y
        self.dt = dt
        self.scale = scale
        self.taus = tau_grid(min_duration, max_duration)
        self.max_len = int(np.floor(max_duration / dt)) + 1
        self.primitives: list[Primitive] = []
        self.phase_offsets = tuple(phase_offsets)
        self._banks: list[ResponseBank] = []
        self._cache: dict[tuple[int, tuple[int, ...]], PieceMatches] = {}

    def add(self, primitive: Primitive) -> None:
        """Add a primitive (its responses are computed once, here).

        Cached matches stay valid: only the new primitive's rows are computed later.
        """
        self.primitives.append(primitive)
        n = self.taus.shape[0]
        self._banks.append(
            response_bank(
                primitive,
                np.tile(self.taus, len(self.phase_offsets)),
                self.max_len,
                self.dt,
                np.repeat(np.asarray(self.phase_offsets, dtype=float), n),
            )
        )

    def extend(self, primitives: Sequence[Primitive]) -> None:
        """Add several primitives."""
        for p in primitives:
            self.add(p)

    def _fit(self, index: int, start: int, lengths: NDArray[np.int64]) -> FitsView:
        prim = self.primitives[index]
        fits = fit_piece_ends(
            self._banks[index],
            self.y[start : start + int(lengths.max())],
            lengths,
            self.scale,
            noise=prim.noise if self.learned_noise else None,
            anchored=~prim.scaled,
            anchor=prim.delta_g,
            start_velocity=self.velocity[start],
        )
        return FitsView(fits.score, fits.tau, fits.theta, fits.misfit, fits.phase0)

    def match_one(self, index: int, start: int, ends: NDArray[np.int64]) -> FitsView:
        """Fit one primitive (by index) to ``y[start : e + 1]`` for each ``e`` in ``ends``."""
        ends = np.asarray(ends, dtype=np.int64)
        return self._fit(index, start, ends - start + 1)

    def match(self, start: int, ends: NDArray[np.int64]) -> PieceMatches:
        """Fit every primitive to ``y[start : e + 1]`` for each ``e`` in ``ends``."""
        ends = np.asarray(ends, dtype=np.int64)
        key = (start, tuple(ends.tolist()))
        n_p = len(self._banks)
        hit = self._cache.get(key)
        if hit is not None and hit.score.shape[0] == n_p:
            return hit
        done = 0 if hit is None else hit.score.shape[0]
        n_e = ends.shape[0]
        n_dof = self.y.shape[1]
        score = np.full((n_p, n_e), -np.inf)
        tau = np.zeros((n_p, n_e))
        theta = np.zeros((n_p, n_e, n_dof, 3))
        misfit = np.full((n_p, n_e), np.inf)
        phase0 = np.zeros((n_p, n_e))
        if hit is not None:
            score[:done], tau[:done], theta[:done], misfit[:done], phase0[:done] = (
                hit.score,
                hit.tau,
                hit.theta,
                hit.misfit,
                hit.phase0,
            )
        if n_e:
            lengths = ends - start + 1
            for i in range(done, n_p):
                f = self._fit(i, start, lengths)
                score[i], tau[i], theta[i], misfit[i] = f.score, f.tau, f.theta, f.misfit
                phase0[i] = f.phase0
        out = PieceMatches(start, ends, score, tau, theta, misfit, phase0)
        self._cache[key] = out
        return out
