"""Section 5.1: the DTW baseline.

Each primitive keeps one demonstration as its template. A piece and a template are both
translated to start at the origin and divided by their extent (largest range over DOF),
then compared by dynamic time warping with Euclidean local cost; the distance is the
warping cost divided by the length of the warping path (the normalised warping
distance). As in the paper, the search is sequential: from the current start, the
(candidate end, primitive) pair with the smallest distance is chosen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.primitive import Primitive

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

    Parameters
    ----------
    a : ndarray, shape (n, n_dof)
    b : ndarray, shape (m, n_dof)
    """
    n, m = a.shape[0], b.shape[0]
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    acc = np.full((n + 1, m + 1), np.inf)
    steps = np.zeros((n + 1, m + 1))
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        prev = acc[i - 1]
        prev_steps = steps[i - 1]
        row = acc[i]
        row_steps = steps[i]
        ci = cost[i - 1]
        # diagonal and vertical moves vectorised; horizontal moves need the running row
        diag = prev[:-1]
        up = prev[1:]
        best = np.minimum(diag, up)
        best_steps = np.where(diag <= up, prev_steps[:-1], prev_steps[1:])
        for j in range(1, m + 1):
            left = row[j - 1]
            if left < best[j - 1]:
                row[j] = left + ci[j - 1]
                row_steps[j] = row_steps[j - 1] + 1
            else:
                row[j] = best[j - 1] + ci[j - 1]
                row_steps[j] = best_steps[j - 1] + 1
    return float(acc[n, m] / steps[n, m])


def dtw_segment(
    y: FloatArray,
    dt: float,
    library: list[Primitive],
    nodes: NDArray[np.int64],
    min_len: int,
    max_len: int,
) -> list[DTWPiece]:
    """Sequential DTW segmentation over the candidate nodes (complete library only)."""
    templates = [normalise(p.template) for p in library]
    pieces: list[DTWPiece] = []
    start = 0
    while True:
        span = nodes - start
        ends = nodes[(span >= min_len - 1) & (span <= max_len - 1)]
        if ends.shape[0] == 0:
            break
        best = (np.inf, -1, -1)
        for e in ends:
            piece = normalise(y[start : e + 1])
            for m, tpl in enumerate(templates):
                d = dtw_distance(piece, tpl)
                if d < best[0]:
                    best = (d, int(e), m)
        pieces.append(DTWPiece(start, best[1], best[2], -best[0]))
        start = best[1]
    return pieces
