"""Priors of a match over the duration and the goal offsets, from the demonstrations.

The paper's complete-data likelihood carries a prior over the start state, ``p(s_1)``;
the scoring here (:mod:`engine.matching.scoring`) has one too. A primitive's training
demonstrations also show which durations and which goal offsets it has, and a match far
outside them is unlikely: a retract explained by its approach played backwards (a goal
offset of the opposite sign), or one stroke explained by a primitive stretched over two.
Each match therefore pays, in score-seconds (the unit of the search's objective, see
:mod:`engine.segmentation.search`), the negative log of two priors:

* **Duration.** ``ln D`` of the fitted movement (``D = 1 / tau``; a rhythmic
  primitive's period) is normal around the mean log duration of the demonstrations,
  with their spread, at least :data:`DURATION_SPREAD` (one demonstration:
  :data:`DURATION_SPREAD_SINGLE`; a rhythmic primitive: :data:`PERIOD_SPREAD`). The cost
  is ``DURATION_WEIGHT * z**2 / 2``; durations beyond :data:`DURATION_LIMIT` spreads are
  not fitted at all, which also bounds the rows each primitive is scored on.
* **Goal offsets.** For each scaled DOF (one whose goal moves with the match, see
  :mod:`engine.primitives.dmp`) the offset relative to the piece's extent,
  ``rho = (g - p0) / E``, is normal around the demonstrations' mean, sign included, with
  their spread, at least :data:`OFFSET_SPREAD` (:data:`OFFSET_SPREAD_SINGLE`). Relative
  offsets do not change when a whole movement is scaled, so the prior leaves a primitive
  free to explain a larger or smaller instance, but not a mirrored one nor one stretched
  along a single DOF far beyond what was shown. The cost is ``OFFSET_WEIGHT`` times the
  mean over all DOF of ``z**2 / 2`` (unscaled DOF keep their own prior inside the fit).

A primitive stored without its demonstrations (a document exported before they were
kept) gets the single-demonstration spreads around its nominal duration and
``delta_g`` relative to its template's extent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]

#: Weight of the duration prior, in score-seconds per unit of ``z**2 / 2``.
DURATION_WEIGHT = 0.0
#: Smallest spread of the log duration (several demonstrations; ~ x/ 1.35).
DURATION_SPREAD = 0.3
#: Spread of the log duration of a primitive with one demonstration (a learned one).
DURATION_SPREAD_SINGLE = 0.4
#: Durations beyond this many spreads from the mean are not fitted.
DURATION_LIMIT = 2.0
#: Smallest spread of the log period of a rhythmic primitive (its frequency is sharper
#: than a discrete movement's duration).
PERIOD_SPREAD = 0.15
#: Weight of the goal-offset prior, in score-seconds per unit of ``z**2 / 2``.
OFFSET_WEIGHT = 1.0
#: Smallest spread of a relative goal offset ``(g - p0) / E``.
OFFSET_SPREAD = 0.3
#: Spread of a relative goal offset of a primitive with one demonstration.
OFFSET_SPREAD_SINGLE = 0.4


@dataclass(frozen=True)
class MatchPrior:
    """The priors of one primitive's matches.

    Attributes
    ----------
    log_duration : float
        Mean log duration (ln seconds) of the demonstrations.
    duration_spread : float
        Spread of the log duration.
    offset_mean, offset_spread : ndarray, shape (n_dof,)
        Mean and spread of the relative goal offset ``(g - p0) / E`` per DOF.
    scaled : ndarray of bool, shape (n_dof,)
        DOF the offset prior applies to.
    """

    log_duration: float
    duration_spread: float
    offset_mean: FloatArray
    offset_spread: FloatArray
    scaled: NDArray[np.bool_]

    def duration_range(self) -> tuple[float, float]:
        """Shortest and longest duration (s) the primitive may be fitted at."""
        half = DURATION_LIMIT * self.duration_spread
        return float(np.exp(self.log_duration - half)), float(np.exp(self.log_duration + half))


def match_prior(primitive: Primitive) -> MatchPrior:
    """The :class:`MatchPrior` of ``primitive`` (from its demonstrations, if kept)."""
    demos = primitive.demonstrations
    if demos is None:
        extent = max(float(np.max(np.ptp(primitive.template, axis=0))), 1e-300)
        log_d = np.array([np.log(primitive.duration)])
        rel = (primitive.delta_g / extent)[None, :]
    else:
        log_d = np.log(demos.durations)
        rel = demos.offsets / np.maximum(demos.extents, 1e-300)[:, None]
    single = log_d.shape[0] < 2
    d_floor = DURATION_SPREAD_SINGLE if single else DURATION_SPREAD
    if primitive.rhythmic:
        d_floor = PERIOD_SPREAD
    o_floor = OFFSET_SPREAD_SINGLE if single else OFFSET_SPREAD
    return MatchPrior(
        log_duration=float(np.mean(log_d)),
        duration_spread=max(float(np.std(log_d)), d_floor),
        offset_mean=rel.mean(axis=0),
        offset_spread=np.maximum(rel.std(axis=0), o_floor),
        scaled=np.asarray(primitive.scaled, dtype=bool),
    )


def duration_costs(prior: MatchPrior, taus: FloatArray) -> FloatArray:
    """Cost in score-seconds of fitting at each ``tau`` (1/s); ``inf`` beyond the limit.

    Returns
    -------
    ndarray, shape (n_taus,)
    """
    z = (np.log(1.0 / np.asarray(taus, dtype=float)) - prior.log_duration) / prior.duration_spread
    cost = DURATION_WEIGHT * 0.5 * z * z
    return np.where(np.abs(z) <= DURATION_LIMIT, cost, np.inf)


def offset_costs(prior: MatchPrior, theta: FloatArray, extent: FloatArray) -> FloatArray:
    """Cost in score-seconds of the fitted goal offsets of pieces.

    Parameters
    ----------
    theta : ndarray, shape (..., n_dof, 3)
        Fitted ``(g, p0, v0)`` per DOF.
    extent : ndarray, shape (...)
        Extent of each piece (length unit).

    Returns
    -------
    ndarray, shape (...)
    """
    if not np.any(prior.scaled):
        return np.zeros(np.shape(extent))
    rel = (theta[..., 0] - theta[..., 1]) / np.maximum(extent, 1e-300)[..., None]
    z = (rel - prior.offset_mean) / prior.offset_spread
    return OFFSET_WEIGHT * 0.5 * np.sum(np.where(prior.scaled, z * z, 0.0), axis=-1) / z.shape[-1]


def library_window(
    library: list[Primitive] | tuple[Primitive, ...], *, margin: float = 1.0
) -> tuple[float, float] | None:
    """Shortest and longest piece (s) any primitive of ``library`` may explain.

    The union of the primitives' duration ranges (:meth:`MatchPrior.duration_range`),
    times ``margin``; ``None`` for an empty library.
    """
    if not library:
        return None
    ranges = np.array([match_prior(p).duration_range() for p in library])
    return float(ranges[:, 0].min() / margin), float(ranges[:, 1].max() * margin)
