"""How sure the engine is of each segment's label: runner-up, margins and a posterior.

For a segment (its piece ``fit_start .. end``) every primitive of the run has a score
(:class:`~engine.matching.matcher.PieceMatches`), and "a primitive not in the library"
has the value the search gives a new piece (:mod:`engine.segmentation.search`: the best
primitive's noise level with its calibrated misfit at the novelty threshold). In the
search's unit, score-seconds (the piece's log-likelihood per DOF, see
:mod:`engine.segmentation.search`), each hypothesis ``j`` is worth
``v_j = duration * score_j``; the posterior over the primitives and "new" is::

    p_j = exp(v_j / T) / sum_k exp(v_k / T)

with ``T`` = :data:`TEMPERATURE`, calibrated on the benchmarks so that among segments
reported at 90 % about 90 % are right (``python -m benchmarks.calibration``). The
margins are per-sample score differences (log-likelihood ratios per sample and DOF) of
the chosen primitive against the runner-up and against "new".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.matching.matcher import PieceMatches
from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]

#: Temperature of the posterior, in score-seconds.
TEMPERATURE = 0.2
#: Hypotheses kept in a segment's posterior (the most probable first).
POSTERIOR_SIZE = 4
#: Index standing for "a primitive not in the library".
NEW = -1


@dataclass(frozen=True)
class Confidence:
    """The label of one segment against its alternatives.

    Attributes
    ----------
    confidence : float
        Posterior probability of the chosen primitive.
    runner_up : int
        The best other hypothesis: a primitive's index, or :data:`NEW`.
    margin : float
        Chosen score minus the runner-up's (per sample and DOF; >= 0 unless the chosen
        primitive lost on score to a rule of the search).
    margin_new : float
        Chosen score minus the value of a new primitive, per sample and DOF.
    posterior : tuple of (int, float)
        The most probable hypotheses (index or :data:`NEW`) with their probabilities.
    """

    confidence: float
    runner_up: int
    margin: float
    margin_new: float
    posterior: tuple[tuple[int, float], ...]


def new_score(
    pm: PieceMatches,
    e: int,
    calibration: FloatArray,
    threshold: float,
    penalty_gap: float,
    dt: float,
) -> float:
    """Per-sample value of a new primitive for the piece ending at ``pm.ends[e]``.

    As the search values a new piece: the best primitive's noise level with its
    calibrated misfit at ``threshold``, less ``penalty_gap`` (the extra penalty of a new
    piece, score-seconds) spread over the piece.
    """
    m, _ = pm.best()
    j = int(m[e])
    if not np.isfinite(pm.level[j, e]):
        return -np.inf
    duration = max(float(pm.ends[e] - pm.start), 1.0) * dt
    level = float(pm.level[j, e]) + threshold * float(calibration[j])
    return level - penalty_gap / duration


def piece_confidence(
    pm: PieceMatches,
    e: int,
    chosen: int,
    dt: float,
    *,
    calibration: FloatArray,
    threshold: float,
    penalty_gap: float = 0.0,
    temperature: float | None = None,
) -> Confidence:
    """The :class:`Confidence` of primitive ``chosen`` for the piece at end index ``e``.

    ``chosen`` may be :data:`NEW` (a piece the search kept new).
    """
    scores = np.asarray(pm.score[:, e], dtype=float)
    s_new = new_score(pm, e, calibration, threshold, penalty_gap, dt)
    duration = (int(pm.ends[e]) - int(pm.start)) * dt
    values = np.append(scores, s_new) * duration
    ids = list(range(scores.shape[0])) + [NEW]
    t = TEMPERATURE if temperature is None else temperature
    finite = np.isfinite(values)
    prob = np.zeros_like(values)
    if np.any(finite):
        z = (values[finite] - values[finite].max()) / t
        w = np.exp(z)
        prob[finite] = w / w.sum()
    k = len(ids) - 1 if chosen == NEW else chosen
    own = scores[chosen] if chosen != NEW else s_new
    others = [i for i in range(len(ids)) if i != k and finite[i]]
    if others:
        r = max(others, key=lambda i: values[i])
        runner, r_score = ids[r], (scores[r] if ids[r] != NEW else s_new)
    else:
        runner, r_score = NEW, -np.inf
    order = np.argsort(-prob, kind="stable")[:POSTERIOR_SIZE]
    return Confidence(
        confidence=float(prob[k]),
        runner_up=int(runner),
        margin=float(own - r_score) if np.isfinite(r_score) else float("inf"),
        margin_new=float(own - s_new) if np.isfinite(s_new) else float("inf"),
        posterior=tuple((int(ids[i]), float(prob[i])) for i in order if prob[i] > 0),
    )


def confidence_fields(
    pm: PieceMatches,
    chosen: int,
    primitives: Sequence[Primitive],
    calibration: FloatArray,
    dt: float,
    *,
    threshold: float,
    penalty_gap: float,
    min_confidence: float | None,
) -> dict:
    """The confidence fields of a :class:`~engine.segmentation.result.Segment`.

    ``pm`` holds the fits of the segment's piece (one end) by the first primitives of
    ``primitives``; ``calibration`` has one factor per primitive.
    """
    n_p = pm.score.shape[0]
    conf = piece_confidence(
        pm,
        0,
        chosen,
        dt,
        calibration=np.asarray(calibration)[:n_p],
        threshold=threshold,
        penalty_gap=penalty_gap,
    )

    def named(i: int) -> tuple[str, str]:
        if i == NEW:
            return "new", "new"
        prim = primitives[i]
        return prim.key or prim.name, prim.name

    r_key, r_name = named(conf.runner_up)
    return {
        "confidence": conf.confidence,
        "runner_up_key": r_key,
        "runner_up_name": r_name,
        "margin": conf.margin,
        "margin_new": conf.margin_new,
        "posterior": tuple((*named(i), p) for i, p in conf.posterior),
        "uncertain": min_confidence is not None and conf.confidence < min_confidence,
    }
