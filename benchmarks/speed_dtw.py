"""DTW template matching as the speed benchmark times it (:mod:`benchmarks.speed`).

The sequential search of the baseline (:func:`engine.segmentation.dtw.dtw_segment`) reduced to its
inner loop (:func:`engine.segmentation.dtw.best_match`, the same function), so any DTW distance
(ours or dtaidistance's C one) can be timed on exactly the (start, end, template) pairs
the baseline visits.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

import engine
from engine.segmentation.dtw import best_match


def nodes_of(y: np.ndarray, dt: float) -> np.ndarray:
    """The candidate nodes :func:`engine.segment` searches: candidates, first and last sample."""
    cands = engine.candidate_points(y, dt)
    return np.unique(np.concatenate([[0], cands, [y.shape[0] - 1]])).astype(np.int64)


def _window(window: Sequence[float], dt: float) -> tuple[int, int]:
    """Shortest and longest piece in samples of a run's window (seconds)."""
    return int(np.ceil(window[0] / dt)) + 1, int(np.floor(window[1] / dt)) + 1


def dtw_pairs(
    y: np.ndarray, dt: float, starts: Sequence[int], window: Sequence[float]
) -> list[tuple[int, np.ndarray]]:
    """(start, admissible ends) for each start, over the candidate nodes of ``y``.

    ``window`` is the run's shortest and longest segment in seconds
    (``SegmentationResult.info["window"]``).
    """
    nodes = nodes_of(y, dt)
    min_len, max_len = _window(window, dt)
    out = []
    for s in starts:
        span = nodes - s
        ends = nodes[(span >= min_len - 1) & (span <= max_len - 1)]
        if ends.shape[0]:
            out.append((int(s), ends))
    return out


def sequential_match(
    y: np.ndarray,
    pairs: Sequence[tuple[int, np.ndarray]],
    templates: Sequence[np.ndarray],
    distance: Callable[[np.ndarray, np.ndarray], float],
) -> list[tuple[int, int]]:
    """The baseline's inner loop with ``distance``: the best (end, template) per start."""
    return [best_match(y, start, ends, templates, distance)[1:] for start, ends in pairs]


def dtaidistance_backend() -> tuple[Callable[[np.ndarray, np.ndarray], float] | None, str]:
    """dtaidistance's C multi-DOF DTW, or ``None`` with the reason it is unavailable."""
    try:
        from dtaidistance import dtw, dtw_ndim
    except ImportError as exc:
        return None, f"dtaidistance is not installed ({exc})"
    if not dtw.try_import_c():
        return None, "dtaidistance is installed without its C library"
    import dtaidistance

    return dtw_ndim.distance_fast, f"dtaidistance {dtaidistance.__version__} (C)"
