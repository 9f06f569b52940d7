"""The DTW baseline's normalised warping distance (engine.segmentation.dtw) against a naive loop.

``_naive_dtw`` is the oracle: the compiled double loop of
:func:`engine.segmentation.dtw.dtw_distance` must give the same accumulated cost and path
length, tie-breaks included.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from engine.segmentation.dtw import dtw_distance, normalise


def _naive_dtw(a: np.ndarray, b: np.ndarray) -> float:
    """Triple loop: Euclidean cost, accumulated cost, path length; ties prefer diag, up, left."""
    n, m = a.shape[0], b.shape[0]
    cost = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            cost[i][j] = float(np.sqrt(sum((a[i, d] - b[j, d]) ** 2 for d in range(a.shape[1]))))
    inf = float("inf")
    acc = [[inf] * (m + 1) for _ in range(n + 1)]
    steps = [[0] * (m + 1) for _ in range(n + 1)]
    acc[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            # predecessors in tie-break order: diagonal, vertical (i-1, j), horizontal (i, j-1)
            preds = [(i - 1, j - 1), (i - 1, j), (i, j - 1)]
            best = min(preds, key=lambda p: acc[p[0]][p[1]])  # min keeps the first of ties
            acc[i][j] = acc[best[0]][best[1]] + cost[i - 1][j - 1]
            steps[i][j] = steps[best[0]][best[1]] + 1
    return acc[n][m] / steps[n][m]


@pytest.mark.parametrize("seed", range(4))
def test_dtw_distance_against_naive_reference(seed):
    """Random seeded 2-D sequences of different lengths: equal to the triple loop (1e-12)."""
    rng = np.random.default_rng(seed)
    a = np.cumsum(rng.standard_normal((int(rng.integers(5, 30)), 2)), axis=0)
    b = np.cumsum(rng.standard_normal((int(rng.integers(5, 30)), 2)), axis=0)
    assert dtw_distance(a, b) == pytest.approx(_naive_dtw(a, b), rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_dtw_distance_tie_break_against_naive_reference(seed):
    """Small-integer 1-D sequences (many equal accumulated costs) follow the same tie-break."""
    rng = np.random.default_rng(100 + seed)
    a = rng.integers(0, 3, (12, 1)).astype(float)
    b = rng.integers(0, 3, (15, 1)).astype(float)
    assert dtw_distance(a, b) == pytest.approx(_naive_dtw(a, b), rel=1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_dtw_distance_against_naive_reference_at_benchmark_sizes(seed):
    """3-DOF pieces of the benchmark's sizes (a window of up to 300 samples, a template of
    ~150), normalised as the baseline does: equal to the triple loop (1e-12)."""
    rng = np.random.default_rng(200 + seed)
    a = normalise(np.cumsum(rng.standard_normal((int(rng.integers(200, 300)), 3)), axis=0))
    b = normalise(np.cumsum(rng.standard_normal((int(rng.integers(90, 160)), 3)), axis=0))
    assert dtw_distance(a, b) == pytest.approx(_naive_dtw(a, b), rel=1e-12)


def test_dtw_distance_rejects_mismatched_shapes():
    """Different numbers of DOF, 1-D input or an empty sequence raise ValueError."""
    a = np.zeros((5, 2))
    with pytest.raises(ValueError, match="n_dof"):
        dtw_distance(a, np.zeros((5, 3)))
    with pytest.raises(ValueError, match="n_dof"):
        dtw_distance(a, np.zeros(5))
    with pytest.raises(ValueError, match="samples"):
        dtw_distance(a, np.zeros((0, 2)))


def test_dtw_exact_small_case():
    """a = (0, 1, 2), b = (0, 2): the best path has 3 cells and cost 0 + 1 + 0."""
    a = np.array([[0.0], [1.0], [2.0]])
    b = np.array([[0.0], [2.0]])
    assert dtw_distance(a, b) == pytest.approx(1.0 / 3.0)
    assert _naive_dtw(a, b) == pytest.approx(1.0 / 3.0)


def test_dtw_identity_is_zero():
    """A sequence has distance 0 to itself."""
    a = np.cumsum(np.random.default_rng(7).standard_normal((40, 3)), axis=0)
    assert dtw_distance(a, a) == 0.0


@pytest.mark.parametrize("seed", range(3))
def test_dtw_is_symmetric(seed):
    """d(a, b) == d(b, a) for continuous random inputs (no ties), to 1e-12."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((17, 2))
    b = rng.standard_normal((23, 2))
    assert dtw_distance(a, b) == pytest.approx(dtw_distance(b, a), rel=1e-12)


def test_dtw_of_a_time_stretched_copy_is_zero():
    """Repeating every sample twice costs nothing to warp away."""
    a = np.random.default_rng(8).standard_normal((20, 2))
    assert dtw_distance(np.repeat(a, 2, axis=0), a) == 0.0


def test_normalise_translates_to_origin_and_divides_by_extent():
    """normalise starts at 0 and has largest range 1 over the DOF, whatever the unit."""
    y = np.array([[1.0, 2.0], [3.0, 2.5], [2.0, 6.0]])
    z = normalise(y)
    np.testing.assert_allclose(z[0], 0.0)
    assert np.ptp(z, axis=0).max() == pytest.approx(1.0)
    np.testing.assert_allclose(normalise(1000 * y + 5), z, atol=1e-12)


def test_warm_up_compiles_the_dtw_kernel():
    """engine.warm_up compiles the baseline's distance too (a DTW job pays no compile);
    checked in a fresh interpreter, where nothing else has called it yet."""
    code = (
        "from engine.segmentation.dtw import _normalised_dtw\n"
        "from engine.warmup import warm_up\n"
        "assert not _normalised_dtw.signatures\n"
        "warm_up()\n"
        "assert _normalised_dtw.signatures\n"
    )
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True)
