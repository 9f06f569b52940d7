"""What the matcher answers: the scores of every primitive for pieces from one start.

:class:`PieceMatches` is the answer of :meth:`engine.matching.LibraryMatcher.match` for a
start and several ends; :class:`FitsView` is one primitive's part of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
    best_theta : ndarray, shape (n_ends, n_dof, 3)
        ``(g, p0, v0)`` of the best primitive of each end (the one :meth:`best` names):
        the only fits the searches use, so the matcher keeps no other (its cache holds
        every piece start of a recording).
    misfit : ndarray, shape (n_primitives, n_ends)
        Reduced chi-square of each fit (see :class:`engine.matching.scoring.PieceFits`).
    phase0 : ndarray, shape (n_primitives, n_ends)
    level : ndarray, shape (n_primitives, n_ends)
        The noise level of each fit: ``score`` without its misfit and without what the
        duration and goal-offset priors (:mod:`engine.matching.priors`) took off it (the
        score a perfect fit would get).

    ``misfit`` is calibrated: the reduced chi-square divided by the primitive's
    calibration (:attr:`engine.Demonstrations.calibration`, how much worse it fits held-out
    demonstrations than its own), so that one novelty threshold serves every primitive.
    """

    start: int
    ends: NDArray[np.int64]
    score: FloatArray
    tau: FloatArray
    best_theta: FloatArray
    misfit: FloatArray
    phase0: FloatArray
    level: FloatArray

    def prior(self, calibration: FloatArray) -> FloatArray:
        """What the duration and goal-offset priors took off each fit, in score-seconds
        per second, shape (n_primitives, n_ends): ``level`` less ``score`` less half the
        uncalibrated misfit (``misfit`` times the primitive's ``calibration``, one
        factor per primitive, as the level counts it)."""
        cal = np.asarray(calibration, dtype=float).reshape(-1, 1)
        with np.errstate(invalid="ignore"):
            return self.level - self.score - 0.5 * self.misfit * cal

    def best(self) -> tuple[NDArray[np.int64], FloatArray]:
        """Index of the best primitive per end and its score."""
        if self.score.shape[0] == 0:
            return (
                np.zeros(self.ends.shape[0], dtype=np.int64),
                np.full(self.ends.shape[0], -np.inf),
            )
        m = np.argmax(self.score, axis=0)
        return m, self.score[m, np.arange(self.ends.shape[0])]

    def at_ends(self, ends: NDArray[np.int64]) -> PieceMatches | None:
        """These matches cut down to ``ends`` (increasing), or ``None`` if one is missing.

        Each end's fit depends on its own piece only, so the slice is what a fresh
        request for ``ends`` would compute.
        """
        if self.ends.shape[0] < ends.shape[0]:
            return None
        at = np.searchsorted(self.ends, ends)
        if np.any(at >= self.ends.shape[0]) or not np.array_equal(self.ends[at], ends):
            return None
        return PieceMatches(
            self.start,
            ends,
            self.score[:, at],
            self.tau[:, at],
            self.best_theta[at],
            self.misfit[:, at],
            self.phase0[:, at],
            self.level[:, at],
        )


@dataclass(frozen=True)
class FitsView:
    """Scores, ``tau`` and ``(g, p0, v0)`` of one primitive for several ends."""

    score: FloatArray
    tau: FloatArray
    theta: FloatArray
    misfit: FloatArray
    phase0: FloatArray
    prior: FloatArray
    level: FloatArray
