"""Pure functions that put samples in order, find gaps and resample to a uniform grid.

Times are int64 nanoseconds, positions float64 arrays of shape (n_samples, n_dof) with
NaN where a sample is missing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from service.ingest.errors import NonMonotonicTimeError, RepeatedTimeError, TooLongError
from service.ingest.limits import MAX_SAMPLES


@dataclass(frozen=True)
class OrderedSamples:
    """Samples sorted by strictly increasing time.

    Attributes
    ----------
    times_ns : ndarray of int64, shape (n_samples,)
    positions : ndarray of float64, shape (n_samples, n_dof)
    warnings : tuple of str
    """

    times_ns: NDArray[np.int64]
    positions: NDArray[np.float64]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class UniformSamples:
    """Samples on a uniform grid.

    Attributes
    ----------
    times_ns : ndarray of int64, shape (n_grid,)
    positions : ndarray of float64, shape (n_grid, n_dof), all finite
    missing : ndarray of bool, shape (n_grid,)
        True where no complete source sample lies near the grid point.
    """

    times_ns: NDArray[np.int64]
    positions: NDArray[np.float64]
    missing: NDArray[np.bool_]


def _where(lines: NDArray[np.int64] | None, index: int) -> str:
    return f"line {int(lines[index])}" if lines is not None else f"sample {index + 1}"


def order_samples(
    times_ns: NDArray[np.int64],
    positions: NDArray[np.float64],
    *,
    strict: bool,
    lines: NDArray[np.int64] | None = None,
) -> OrderedSamples:
    """Sort samples by time and keep the last of each repeated time.

    Parameters
    ----------
    times_ns : ndarray of int64, shape (n_samples,)
    positions : ndarray of float64, shape (n_samples, n_dof)
    strict : bool
        When True a decrease in time raises instead of being sorted.
    lines : ndarray of int64, shape (n_samples,), optional
        Source line of each sample, named in errors.

    Raises
    ------
    NonMonotonicTimeError
        ``strict`` and time decreases somewhere.
    RepeatedTimeError
        More than one sample and all at the same time.
    """
    warnings: list[str] = []
    steps = np.diff(times_ns)
    if times_ns.size > 1 and np.all(steps == 0):
        raise RepeatedTimeError(
            f"all {times_ns.size} samples have the same time {times_ns[0] / 1e9:g} s"
        )
    if np.any(steps < 0):
        first = int(np.argmax(steps < 0)) + 1
        if strict:
            raise NonMonotonicTimeError(
                f"time decreases at {_where(lines, first)}: {times_ns[first] / 1e9:g} s "
                f"after {times_ns[first - 1] / 1e9:g} s"
            )
        order = np.argsort(times_ns, kind="stable")
        times_ns, positions = times_ns[order], positions[order]
        warnings.append(f"{int(np.sum(steps < 0))} samples were out of time order and were sorted")
    keep = np.ones(times_ns.size, dtype=bool)
    keep[:-1] = times_ns[1:] != times_ns[:-1]
    n_repeated = int(times_ns.size - np.count_nonzero(keep))
    if not n_repeated:  # nothing to drop: no copy of a big recording
        return OrderedSamples(times_ns, positions, tuple(warnings))
    warnings.append(f"{n_repeated} samples repeated an earlier time; the last of each was kept")
    return OrderedSamples(times_ns[keep], positions[keep], tuple(warnings))


def find_gaps(times_ns: NDArray[np.int64], max_gap_ns: int) -> list[tuple[int, int]]:
    """Return ``(start_ns, end_ns)`` of each step between samples longer than ``max_gap_ns``.

    Parameters
    ----------
    times_ns : ndarray of int64, shape (n_samples,), strictly increasing
    max_gap_ns : int
    """
    steps = np.diff(times_ns)
    idx = np.flatnonzero(steps > max_gap_ns)
    return [(int(times_ns[i]), int(times_ns[i + 1])) for i in idx]


def grid_size(span_ns: int, rate: float) -> int:
    """Return how many uniform samples at ``rate`` Hz cover ``span_ns`` nanoseconds.

    Raises
    ------
    TooLongError
        More than :data:`~service.ingest.limits.MAX_SAMPLES`.
    """
    n = int(np.floor(span_ns * rate / 1e9 + 1e-6)) + 1
    if n > MAX_SAMPLES:
        raise TooLongError(
            f"{span_ns / 1e9:g} s at {rate:g} Hz gives {n} samples; the limit is {MAX_SAMPLES}"
        )
    return n


def resample_uniform(
    times_ns: NDArray[np.int64], positions: NDArray[np.float64], rate: float, *, reuse: bool = False
) -> UniformSamples:
    """Linearly interpolate every channel onto a uniform grid from the first to the last time.

    Parameters
    ----------
    times_ns : ndarray of int64, shape (n_samples,), strictly increasing
    positions : ndarray of float64, shape (n_samples, n_dof)
        NaN marks a missing value; each channel needs a finite first and last value.
    rate : float
        Grid rate in Hz.
    reuse : bool
        When the samples already lie on the grid, return ``positions`` itself (if
        C-contiguous float64) rather than a copy: the caller gives the array up.
    """
    t0 = int(times_ns[0])
    n = grid_size(int(times_ns[-1]) - t0, rate)
    offsets = np.rint(np.arange(n, dtype=np.float64) * (1e9 / rate)).astype(np.int64)
    grid = t0 + offsets
    rel = (times_ns - t0).astype(np.float64)
    grid_rel = offsets.astype(np.float64)
    complete = np.all(np.isfinite(positions), axis=1)
    if n == rel.size and np.array_equal(rel, grid_rel) and bool(np.all(complete)):
        # already on the grid with every value: interpolation would return the samples,
        # and every grid point has its sample (a big recording is copied once, no more)
        del rel, grid_rel, offsets, complete
        kept = reuse and positions.dtype == np.float64 and positions.flags.c_contiguous
        out = positions if kept else np.array(positions, dtype=np.float64, order="C")
        return UniformSamples(grid, out, np.zeros(n, dtype=bool))
    else:
        out = np.empty((n, positions.shape[1]), dtype=np.float64)
        for c in range(positions.shape[1]):
            valid = np.isfinite(positions[:, c])
            out[:, c] = np.interp(grid_rel, rel[valid], positions[valid, c])
    missing = _far_from(grid_rel, rel[complete], _tolerance(rel, rate))
    return UniformSamples(grid, out, missing)


def _tolerance(rel: NDArray[np.float64], rate: float) -> float:
    source_step = float(np.median(np.diff(rel))) if rel.size > 1 else 0.0
    return 0.75 * max(1e9 / rate, source_step)


def _far_from(
    grid: NDArray[np.float64], samples: NDArray[np.float64], tol: float
) -> NDArray[np.bool_]:
    """True where the nearest of ``samples`` is farther than ``tol`` from a grid point."""
    if samples.size == 0:
        return np.ones(grid.shape, dtype=bool)
    right = np.clip(np.searchsorted(samples, grid), 0, samples.size - 1)
    left = np.clip(right - 1, 0, samples.size - 1)
    dist = np.minimum(np.abs(samples[right] - grid), np.abs(grid - samples[left]))
    return dist > tol
