"""Section 5.1: the DTW baseline.

Each primitive keeps one demonstration as its template. A piece and a template are both
translated to start at the origin and divided by their extent (largest range over DOF),
then compared by dynamic time warping with Euclidean local cost; the distance is the
warping cost divided by the length of the warping path (the normalised warping
distance). As in the paper, the search is sequential: from the current start, the
(candidate end, primitive) pair with the smallest distance is chosen.

The distance is a plain double loop compiled by numba (cached on disk like the kernels
of :mod:`engine.matching.kernels`); ``tests/engine/test_dtw.py`` holds the naive reference it is
tested against. ``dtaidistance`` is not used here: its C ``distance`` returns the square
root of the summed *squared* local costs, with no path length, which is another
quantity; ``benchmarks.speed`` times it beside this baseline.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DTWPiece:
    """A piece chosen by the baseline; ``score`` is minus the normalised distance."""

    start: int
    end: int
    primitive: int
    score: float


def normalise(y: FloatArray) -> FloatArray:
    """Translate to start at the origin and divide by the extent."""
    y = np.asarray(y, dtype=float)
    ext = float(np.max(np.ptp(y, axis=0)))
    return (y - y[0]) / (ext if ext > 0 else 1.0)


def dtw_distance(a: FloatArray, b: FloatArray) -> float:
    """Normalised DTW distance: accumulated Euclidean cost / warping-path length.

    The warping path is the one of least accumulated cost; among equal costs the step
    from the diagonal is preferred, then the one from ``(i - 1, j)``, then ``(i, j - 1)``.

    Parameters
    ----------
    a : ndarray, shape (n, n_dof)
    b : ndarray, shape (m, n_dof)

    Raises
    ------
    ValueError
        When ``a`` and ``b`` are not 2-D with the same number of DOF, or one is empty.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(
            f"a and b must have shapes (n, n_dof) and (m, n_dof), got {a.shape} and {b.shape}"
        )
    if a.shape[0] == 0 or b.shape[0] == 0:
        raise ValueError(f"a and b must have samples, got shapes {a.shape} and {b.shape}")
    return float(_normalised_dtw(a, b))


@njit(cache=True, nogil=True)
def _normalised_dtw(a: FloatArray, b: FloatArray) -> float:  # pragma: no cover - compiled
    """Compiled double loop behind :func:`dtw_distance` (two rows of cost and length)."""
    n, m, n_dof = a.shape[0], b.shape[0], a.shape[1]
    prev = np.full(m + 1, np.inf)
    prev_steps = np.zeros(m + 1)
    row = np.empty(m + 1)
    row_steps = np.empty(m + 1)
    prev[0] = 0.0
    for i in range(n):
        row[0] = np.inf
        row_steps[0] = 0.0
        for j in range(m):
            sq = 0.0
            for d in range(n_dof):
                diff = a[i, d] - b[j, d]
                sq += diff * diff
            diag = prev[j]
            up = prev[j + 1]
            left = row[j]
            if diag <= up and diag <= left:
                best, steps = diag, prev_steps[j]
            elif up <= left:
                best, steps = up, prev_steps[j + 1]
            else:
                best, steps = left, row_steps[j]
            row[j + 1] = best + np.sqrt(sq)
            row_steps[j + 1] = steps + 1.0
        prev, row = row, prev
        prev_steps, row_steps = row_steps, prev_steps
    return prev[m] / prev_steps[m]


def best_match(
    y: FloatArray,
    start: int,
    ends: NDArray[np.int64],
    templates: Sequence[FloatArray],
    distance: Callable[[FloatArray, FloatArray], float] | None = None,
) -> tuple[float, int, int]:
    """The piece ``y[start : e + 1]`` (``e`` in ``ends``) and template closest by DTW.

    ``templates`` are normalised (:func:`normalise`) and C-contiguous; ``distance``
    defaults to the compiled normalised warping distance (the benchmark passes others).

    Returns
    -------
    (distance, end, template index); ``(inf, -1, -1)`` when ``ends`` is empty.
    """
    distance = _normalised_dtw if distance is None else distance
    best = (np.inf, -1, -1)
    for e in ends:
        piece = np.ascontiguousarray(normalise(y[start : e + 1]))
        for m, tpl in enumerate(templates):
            d = distance(piece, tpl)
            if d < best[0]:
                best = (d, int(e), m)
    return best


def dtw_segment(
    y: FloatArray,
    dt: float,
    library: list[Primitive],
    nodes: NDArray[np.int64],
    min_len: int,
    max_len: int,
) -> list[DTWPiece]:
    """Sequential DTW segmentation over the candidate nodes (complete library only)."""
    templates = [np.ascontiguousarray(normalise(p.template)) for p in library]
    pieces: list[DTWPiece] = []
    start = 0
    while True:
        span = nodes - start
        ends = nodes[(span >= min_len - 1) & (span <= max_len - 1)]
        if ends.shape[0] == 0:
            break
        best = best_match(y, start, ends, templates)
        pieces.append(DTWPiece(start, best[1], best[2], -best[0]))
        start = best[1]
    return pieces
