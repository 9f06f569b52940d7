"""Whether a whole movement is already a primitive of a library.

Used where two runs may each have learned the same new movement: before a learned
primitive joins a library that changed meanwhile, the movement it was learned from
(its template) is matched, whole, against the primitives added in between, with the
test the search applies to a piece: the best primitive's fit ``-misfit / 2`` must reach
the novelty threshold (:data:`engine.segmentation.search.THRESHOLD`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError, LibraryMismatchError
from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import length_scale
from engine.primitives.primitive import Primitive
from engine.segmentation import search

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Recognition:
    """The primitive that explains a whole movement.

    Attributes
    ----------
    index : int
        Position of the primitive in the library given.
    score : float
        Its normalised per-sample score on the movement.
    misfit : float
        Its reduced chi-square against the primitive's learned noise.
    """

    index: int
    score: float
    misfit: float


def recognise(
    positions: FloatArray,
    dt: float,
    library: Sequence[Primitive],
    *,
    threshold: float | None = None,
) -> Recognition | None:
    """The primitive of ``library`` that explains the whole of ``positions``, if any.

    Parameters
    ----------
    positions : ndarray, shape (n_samples, n_dof)
        One movement, sampled every ``dt`` seconds.
    library : sequence of Primitive
        Candidates with the movement's number of DOF.
    threshold : float, optional
        Novelty threshold on ``-misfit / 2`` (default: the search's).

    Returns
    -------
    Recognition or None
        The best-scoring primitive whose fit reaches the threshold; ``None`` if none does.
    """
    y = np.asarray(positions, dtype=float)
    if y.ndim != 2 or y.shape[0] < 5 or not np.all(np.isfinite(y)):
        raise InvalidTrajectoryError(
            f"positions must be a finite (n >= 5, n_dof) array, got shape {y.shape}"
        )
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")
    if not library:
        return None
    for p in library:
        if p.n_dof != y.shape[1]:
            raise LibraryMismatchError(
                f"primitive {p.name!r} has {p.n_dof} DOF, the movement has {y.shape[1]}"
            )
    limit = search.THRESHOLD if threshold is None else threshold
    duration = (y.shape[0] - 1) * dt
    matcher = LibraryMatcher(
        y,
        dt,
        length_scale(y, dt),
        min_duration=duration * 0.5,
        max_duration=duration + dt,
    )
    matcher.extend(library)
    pm = matcher.match(0, np.array([y.shape[0] - 1]))
    order = np.argsort(-pm.score[:, 0], kind="stable")
    for i in order:
        if not np.isfinite(pm.score[i, 0]):
            break
        if -0.5 * pm.misfit[i, 0] >= limit:
            return Recognition(int(i), float(pm.score[i, 0]), float(pm.misfit[i, 0]))
    return None
