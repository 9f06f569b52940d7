"""Candidate cut points: local minima of h(t) = v^2 + v'^2 (engine.segmentation.candidates)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.kinematics import smoothed_velocity
from engine.segmentation.candidates import candidate_points, cut_profile, local_minima

DT = 0.01


def _naive_minima(h: np.ndarray) -> list[int]:
    """Runs of equal values strictly lower than both neighbours, by their middle index."""
    out, i, n = [], 0, len(h)
    while i < n:
        j = i
        while j + 1 < n and h[j + 1] == h[i]:
            j += 1
        if i > 0 and j < n - 1 and h[i - 1] > h[i] < h[j + 1]:
            out.append((i + j) // 2)
        i = j + 1
    return out


@pytest.mark.parametrize(
    ("h", "expected"),
    [
        ([3, 1, 2], [1]),
        ([3, 1, 2, 0, 5], [1, 3]),
        ([3, 1, 1, 1, 2], [2]),
        ([3, 1, 1, 2], [1]),
        ([1, 2, 3, 4], []),
        ([4, 3, 2, 1], []),
        ([0, 1, 0], []),
        ([2, 2, 2, 2], []),
        ([3, 1, 1, 0], []),
        ([5, 2, 2, 3, 3, 1, 4], [1, 5]),
        ([1, 2], []),
        ([], []),
    ],
)
def test_local_minima_exact_cases(h, expected):
    """Interior minima by index; plateaus give their middle; ends and shelves are not minima."""
    got = local_minima(np.asarray(h, dtype=float))
    assert got.dtype == np.int64
    assert got.tolist() == expected


@pytest.mark.parametrize("seed", range(5))
def test_local_minima_against_run_length_reference(seed):
    """On random small-integer profiles (many ties) the minima equal a run-length reference."""
    h = np.random.default_rng(seed).integers(0, 4, 300).astype(float)
    assert local_minima(h).tolist() == _naive_minima(h)


def _strokes() -> tuple[np.ndarray, list[int], list[int]]:
    """Four minimum-jerk strokes end to end: positions, junctions and stroke middles."""
    spec = [(61, (0.05, 0.02)), (81, (-0.03, 0.06)), (101, (0.04, -0.05)), (71, (0.02, 0.03))]
    parts, junctions, middles, n = [np.zeros((1, 2))], [], [], 0
    for k, d in spec:
        t = np.linspace(0.0, 1.0, k)
        seg = parts[-1][-1] + np.outer(10 * t**3 - 15 * t**4 + 6 * t**5, d)
        parts.append(seg[1:])
        middles.append(n + (k - 1) // 2)
        n += k - 1
        junctions.append(n)
    return np.vstack(parts), junctions[:-1], middles


def test_candidates_find_the_junctions_of_bell_shaped_speed_profiles():
    """Every junction of four strokes has a candidate within 0.02 s; others sit mid-stroke."""
    y, junctions, middles = _strokes()
    c = candidate_points(y, DT)
    assert np.all(np.diff(c) > 0) and c[0] > 0 and c[-1] < y.shape[0] - 1
    for j in junctions:
        assert np.min(np.abs(c - j)) <= 2, (j, c)
    # Where speed peaks the acceleration vanishes: the only other minima of h.
    known = np.array(junctions + middles)
    assert all(np.min(np.abs(known - k)) <= 2 for k in c), c


def test_cut_profile_is_dimensionless():
    """h(t) and its minima are the same in metres and in millimetres (rtol 1e-8)."""
    y, _, _ = _strokes()
    np.testing.assert_allclose(cut_profile(1000 * y, DT), cut_profile(y, DT), rtol=1e-8)
    np.testing.assert_array_equal(candidate_points(1000 * y, DT), candidate_points(y, DT))


def test_cut_profile_has_mean_two():
    """Each of the two terms is divided by its mean, so h averages to exactly 2."""
    y, _, _ = _strokes()
    assert cut_profile(y, DT).mean() == pytest.approx(2.0, rel=1e-12)


def test_smoothed_velocity_of_a_cubic_is_exact():
    """A cubic Savitzky-Golay filter differentiates a cubic exactly (units per second)."""
    t = np.arange(200) * DT
    y = np.stack([t**3 - 2 * t, 0.5 * t**2], axis=1)
    v = smoothed_velocity(y, DT)
    np.testing.assert_allclose(v, np.stack([3 * t**2 - 2, t], axis=1), atol=1e-9)
