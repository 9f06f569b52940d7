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
    """

    start: int
    ends: NDArray[np.int64]
    score: FloatArray
    tau: FloatArray
    theta: FloatArray

    def best(self) -> tuple[NDArray[np.int64], FloatArray]:
        """Index of the best primitive per end and its score."""
        if self.score.shape[0] == 0:
            return (np.zeros(self.ends.shape[0], dtype=np.int64),
                    np.full(self.ends.shape[0], -np.inf))
        m = np.argmax(self.score, axis=0)
        return m, self.score[m, np.arange(self.ends.shape[0])]


@dataclass(frozen=True)
class FitsView:
    """Scores, ``tau`` and ``(g, p0, v0)`` of one primitive for several ends."""

    score: FloatArray
    tau: FloatArray
    theta: FloatArray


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
    ) -> None:
        self.learned_noise = learned_noise
        self.velocity = smoothed_velocity(y, dt)
        self.y = y
        self.dt = dt
        self.scale = scale
        self.taus = tau_grid(min_duration, max_duration)
        self.max_len = int(np.floor(max_duration / dt)) + 1
        self.primitives: list[Primitive] = []
        self._banks: list[ResponseBank] = []
        self._cache: dict[tuple[int, tuple[int, ...]], PieceMatches] = {}

    def add(self, primitive: Primitive) -> None:
        """Add a primitive (its responses are computed once, here)."""
        self.primitives.append(primitive)
        self._banks.append(response_bank(primitive, self.taus, self.max_len, self.dt))
        self._cache.clear()

    def extend(self, primitives: Sequence[Primitive]) -> None:
        for p in primitives:
            self.add(p)

    def match_one(self, index: int, start: int, ends: NDArray[np.int64]) -> FitsView:
        """Fit one primitive (by index) to ``y[start : e + 1]`` for each ``e`` in ``ends``."""
        ends = np.asarray(ends, dtype=np.int64)
        lengths = ends - start + 1
        prim = self.primitives[index]
        fits = fit_piece_ends(
            self._banks[index], self.y[start : start + int(lengths.max())], lengths,
            self.scale, noise=prim.noise if self.learned_noise else None,
            anchored=~prim.scaled, anchor=prim.delta_g, start_velocity=self.velocity[start],
        )
        return FitsView(fits.score, fits.tau, fits.theta)

    def match(self, start: int, ends: NDArray[np.int64]) -> PieceMatches:
        """Fit every primitive to ``y[start : e + 1]`` for each ``e`` in ``ends``."""
        ends = np.asarray(ends, dtype=np.int64)
        key = (start, tuple(ends.tolist()))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        lengths = ends - start + 1
        n_dof = self.y.shape[1]
        n_p = len(self._banks)
        score = np.full((n_p, ends.shape[0]), -np.inf)
        tau = np.zeros((n_p, ends.shape[0]))
        theta = np.zeros((n_p, ends.shape[0], n_dof, 3))
        if ends.shape[0]:
            seg = self.y[start : start + int(lengths.max())]
            for i, bank in enumerate(self._banks):
                noise = self.primitives[i].noise if self.learned_noise else None
                prim = self.primitives[i]
                fits = fit_piece_ends(
                    bank, seg, lengths, self.scale, noise=noise,
                    anchored=~prim.scaled, anchor=prim.delta_g,
                    start_velocity=self.velocity[start],
                )
                score[i], tau[i], theta[i] = fits.score, fits.tau, fits.theta
        out = PieceMatches(start, ends, score, tau, theta)
        self._cache[key] = out
        return out
