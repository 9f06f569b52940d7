"""Ordering, gap finding and uniform resampling, checked against naive references."""

from __future__ import annotations

import numpy as np
import pytest

from service.ingest.errors import NonMonotonicTimeError, RepeatedTimeError, TooLongError
from service.ingest.resample import find_gaps, grid_size, order_samples, resample_uniform


def _naive_interp(t: np.ndarray, y: np.ndarray, q: float) -> float:
    """Linear interpolation by an explicit search (the slow, obvious reference)."""
    for i in range(len(t) - 1):
        if t[i] <= q <= t[i + 1]:
            w = (q - t[i]) / (t[i + 1] - t[i])
            return float((1 - w) * y[i] + w * y[i + 1])
    raise AssertionError("query outside the samples")


def test_resampling_irregular_samples_matches_naive_interpolation(rng) -> None:
    """Every grid value equals linear interpolation computed by a plain loop."""
    steps = rng.uniform(5e6, 15e6, size=60).astype(np.int64)
    times = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    pos = rng.normal(size=(times.size, 2))
    out = resample_uniform(times, pos, rate=100.0)
    for i in range(0, out.times_ns.size, 7):
        for c in range(2):
            expected = _naive_interp(times.astype(float), pos[:, c], float(out.times_ns[i]))
            assert out.positions[i, c] == pytest.approx(expected, abs=1e-9)


def test_resampling_uniform_data_at_its_own_rate_is_exact(rng) -> None:
    """At the source rate the grid hits every sample and nothing is marked missing."""
    times = np.arange(50, dtype=np.int64) * 10_000_000 + 123
    pos = rng.normal(size=(50, 3))
    out = resample_uniform(times, pos, rate=100.0)
    np.testing.assert_array_equal(out.times_ns, times)
    np.testing.assert_allclose(out.positions, pos)
    assert not out.missing.any()


def test_dropped_sample_is_filled_and_marked_missing() -> None:
    """A missing frame is interpolated and flagged in the mask."""
    times = np.delete(np.arange(20, dtype=np.int64) * 10_000_000, 7)
    pos = np.arange(20, dtype=float).reshape(-1, 1)[np.arange(20) != 7]
    out = resample_uniform(times, pos, rate=100.0)
    assert out.times_ns.size == 20
    assert out.positions[7, 0] == pytest.approx(7.0)
    assert np.flatnonzero(out.missing).tolist() == [7]


def test_nan_cells_are_interpolated_per_channel_and_marked_missing() -> None:
    """A NaN in one channel is filled from that channel's neighbours only."""
    times = np.arange(10, dtype=np.int64) * 10_000_000
    pos = np.column_stack([np.arange(10.0), np.arange(10.0) * 2])
    pos[4, 1] = np.nan
    out = resample_uniform(times, pos, rate=100.0)
    assert out.positions[4, 1] == pytest.approx(8.0)
    assert out.missing.tolist() == [i == 4 for i in range(10)]


def test_unsorted_samples_are_sorted_with_a_warning() -> None:
    """Non-strict ordering sorts and says so."""
    times = np.array([0, 20, 10, 30], dtype=np.int64)
    pos = np.array([[0.0], [2.0], [1.0], [3.0]])
    out = order_samples(times, pos, strict=False)
    assert out.times_ns.tolist() == [0, 10, 20, 30]
    assert out.positions[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert any("sorted" in w for w in out.warnings)


def test_strict_ordering_names_the_line_where_time_decreases() -> None:
    """A table whose time goes back is refused with the line number."""
    times = np.array([0, 20, 10], dtype=np.int64)
    with pytest.raises(NonMonotonicTimeError, match="line 12"):
        order_samples(times, np.zeros((3, 1)), strict=True, lines=np.array([10, 11, 12]))


def test_repeated_times_keep_the_last_sample() -> None:
    """Duplicate stamps: the last sample of each time wins, with a warning."""
    times = np.array([0, 10, 10, 20], dtype=np.int64)
    pos = np.array([[0.0], [1.0], [5.0], [2.0]])
    out = order_samples(times, pos, strict=True)
    assert out.positions[:, 0].tolist() == [0.0, 5.0, 2.0]
    assert any("repeated" in w for w in out.warnings)


def test_all_equal_times_are_refused() -> None:
    """A constant time column is not a time axis."""
    with pytest.raises(RepeatedTimeError):
        order_samples(np.zeros(5, dtype=np.int64), np.zeros((5, 1)), strict=True)


def test_find_gaps_reports_each_long_step() -> None:
    """Gaps are the steps longer than the limit, as (start, end) times."""
    times = np.array([0, 10, 100, 110, 300], dtype=np.int64)
    assert find_gaps(times, 50) == [(10, 100), (110, 300)]


def test_grid_size_refuses_more_than_the_limit() -> None:
    """A grid past MAX_SAMPLES raises TooLongError before allocating."""
    with pytest.raises(TooLongError):
        grid_size(10**12, 1e9)
