"""Turn a :class:`RawStream` into uniformly sampled :class:`Trajectory` objects."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from service.ingest.errors import (
    GapTooLongError,
    InvalidOptionError,
    NonFiniteError,
    NoPoseDataError,
    TimeRangeError,
    TooLongError,
    TooShortError,
)
from service.ingest.limits import MAX_SAMPLES, MIN_SAMPLES
from service.ingest.model import Trajectory
from service.ingest.options import ReadOptions
from service.ingest.raw import RawStream
from service.ingest.resample import find_gaps, order_samples, resample_uniform
from service.ingest.units import metres_per_unit, normalize_unit

Segment = tuple[NDArray[np.int64], NDArray[np.float64]]


def build_trajectories(
    raw: RawStream, options: ReadOptions, *, owned: bool = False
) -> list[Trajectory]:
    """Clean, check and resample one stream.

    ``owned``: the caller drops ``raw`` afterwards, so a trajectory may keep (and scale
    in place) its positions array instead of a copy when no resampling is needed.

    Parameters
    ----------
    raw : RawStream
        Samples as read.
    options : ReadOptions
        ``rate``, ``time_range``, ``max_gap`` and ``split`` are used.

    Returns
    -------
    list of Trajectory
        One trajectory, or one per gap-free piece when ``options.split``.

    Raises
    ------
    TooShortError, TooLongError, NonFiniteError, NonMonotonicTimeError, GapTooLongError,
    TimeRangeError, NoPoseDataError
    """
    _check_sizes(raw)
    _check_finite(raw)
    ordered = order_samples(raw.times_ns, raw.positions, strict=raw.ordered, lines=raw.lines)
    times, pos = _apply_time_range(ordered.times_ns, ordered.positions, options, raw.name)
    warnings = list(raw.warnings) + list(ordered.warnings)
    rate = _choose_rate(raw, times, pos, options)
    times, pos = _trim_to_common_span(times, pos, raw, warnings)
    gaps = _long_gaps(times, pos, options.max_gap)
    if gaps and not options.split:
        raise _gap_error(raw.name, gaps, int(times[0]), options.max_gap)
    pieces = _split(times, pos, gaps)
    trajectories = []
    for i, (t, p) in enumerate(pieces):
        piece_warnings = list(warnings)
        if len(pieces) > 1:
            piece_warnings.append(f"piece {i + 1} of {len(pieces)} after splitting at long gaps")
        try:
            trajectories.append(_to_trajectory(raw, t, p, rate, piece_warnings, owned=owned))
        except TooShortError as exc:
            if len(pieces) == 1:
                raise
            warnings.append(f"dropped piece {i + 1}: {exc}")
    if not trajectories:
        raise TooShortError(f"{raw.name}: every piece between long gaps is too short")
    return trajectories


def _check_sizes(raw: RawStream) -> None:
    if raw.n_samples > MAX_SAMPLES:
        raise TooLongError(f"{raw.name}: {raw.n_samples} samples; the limit is {MAX_SAMPLES}")
    if raw.dof == 0:
        raise NoPoseDataError(f"{raw.name}: no position channels")
    if raw.n_samples < MIN_SAMPLES:
        raise TooShortError(
            f"{raw.name}: {raw.n_samples} samples; at least {MIN_SAMPLES} are needed"
        )


def _check_finite(raw: RawStream) -> None:
    bad = np.isinf(raw.positions)
    if np.any(bad):
        row, col = (int(v) for v in np.argwhere(bad)[0])
        where = f"line {int(raw.lines[row])}" if raw.lines is not None else f"sample {row + 1}"
        raise NonFiniteError(
            f"{raw.name}: infinite value in channel {raw.channels[col]!r} at {where}"
        )


def _apply_time_range(
    times: NDArray[np.int64], pos: NDArray[np.float64], options: ReadOptions, name: str
) -> Segment:
    if options.time_range is None:
        return times, pos
    start_s, end_s = options.time_range
    if not (np.isfinite(start_s) and np.isfinite(end_s)) or start_s > end_s or end_s < 0:
        raise TimeRangeError(f"time_range {options.time_range} is not a range of seconds >= 0")
    rel = times - times[0]
    keep = (rel >= round(start_s * 1e9)) & (rel <= round(end_s * 1e9))
    if np.count_nonzero(keep) < MIN_SAMPLES:
        raise TimeRangeError(
            f"{name}: time_range {start_s:g}..{end_s:g} s holds {np.count_nonzero(keep)} "
            f"samples (recording spans 0..{rel[-1] / 1e9:g} s); at least {MIN_SAMPLES} needed"
        )
    return times[keep], pos[keep]


def _choose_rate(
    raw: RawStream, times: NDArray[np.int64], pos: NDArray[np.float64], options: ReadOptions
) -> float:
    if options.rate is not None:
        if not (np.isfinite(options.rate) and options.rate > 0):
            raise InvalidOptionError(f"rate must be a positive number of Hz, got {options.rate}")
        return float(options.rate)
    if raw.nominal_rate:
        return float(raw.nominal_rate)
    present = times[np.any(np.isfinite(pos), axis=1)]
    steps = np.diff(present)
    if steps.size == 0:
        raise TooShortError(f"{raw.name}: fewer than two samples with data")
    return snap_rate(float(1e9 / np.median(steps)))


def snap_rate(rate: float) -> float:
    """Round a median rate to a whole number of Hz when within 0.05% (times printed rounded)."""
    nearest = round(rate)
    if nearest > 0 and abs(rate - nearest) <= 5e-4 * rate:
        return float(nearest)
    return rate


def _trim_to_common_span(
    times: NDArray[np.int64], pos: NDArray[np.float64], raw: RawStream, warnings: list[str]
) -> Segment:
    valid = np.isfinite(pos)
    for c in range(pos.shape[1]):
        if not np.any(valid[:, c]):
            raise NoPoseDataError(f"{raw.name}: channel {raw.channels[c]!r} has no values")
    first = max(int(np.argmax(valid[:, c])) for c in range(pos.shape[1]))
    last = min(int(valid.shape[0] - 1 - np.argmax(valid[::-1, c])) for c in range(pos.shape[1]))
    if last - first + 1 < MIN_SAMPLES:
        raise TooShortError(
            f"{raw.name}: all channels have values in only {max(last - first + 1, 0)} samples; "
            f"at least {MIN_SAMPLES} are needed"
        )
    if first > 0 or last < times.size - 1:
        warnings.append(
            f"trimmed to {(times[first] - times[0]) / 1e9:g}..{(times[last] - times[0]) / 1e9:g} s"
            " where every channel has values"
        )
    return times[first : last + 1], pos[first : last + 1]


def _long_gaps(
    times: NDArray[np.int64], pos: NDArray[np.float64], max_gap_s: float
) -> list[tuple[int, int]]:
    if not np.isfinite(max_gap_s):
        return []
    max_gap_ns = int(round(max_gap_s * 1e9))
    gaps: list[tuple[int, int]] = []
    for c in range(pos.shape[1]):
        gaps.extend(find_gaps(times[np.isfinite(pos[:, c])], max_gap_ns))
    return _merge(gaps)


def _merge(gaps: list[tuple[int, int]]) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for start, end in sorted(gaps):
        if merged and start <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(end, merged[-1][1]))
        else:
            merged.append((start, end))
    return merged


def _gap_error(name: str, gaps: list[tuple[int, int]], t0: int, max_gap: float) -> GapTooLongError:
    rel = [((a - t0) / 1e9, (b - t0) / 1e9) for a, b in gaps]
    shown = ", ".join(f"{a:.3f}..{b:.3f} s" for a, b in rel[:10])
    more = f" and {len(rel) - 10} more" if len(rel) > 10 else ""
    longest = max(b - a for a, b in rel)
    return GapTooLongError(
        f"{name}: {len(rel)} gap(s) longer than max_gap={max_gap:g} s at {shown}{more} "
        f"(seconds from the first sample); set max_gap (seconds) above {longest:.3f} "
        "or split=true",
        rel,
    )


def _split(
    times: NDArray[np.int64], pos: NDArray[np.float64], gaps: list[tuple[int, int]]
) -> list[Segment]:
    if not gaps:
        return [(times, pos)]
    pieces: list[Segment] = []
    start = int(times[0])
    for gap_start, gap_end in [*gaps, (int(times[-1]), int(times[-1]) + 1)]:
        keep = (times >= start) & (times <= gap_start)
        t, p = times[keep], pos[keep]
        valid = np.all(np.isfinite(p), axis=1) if t.size else np.zeros(0, dtype=bool)
        if np.any(valid):
            lo, hi = int(np.argmax(valid)), int(valid.size - 1 - np.argmax(valid[::-1]))
            pieces.append((t[lo : hi + 1], p[lo : hi + 1]))
        start = gap_end
    return pieces


def _to_trajectory(
    raw: RawStream,
    times: NDArray[np.int64],
    pos: NDArray[np.float64],
    rate: float,
    warnings: list[str],
    *,
    owned: bool = False,
) -> Trajectory:
    if times.size < 2:
        raise TooShortError(f"{raw.name}: {times.size} samples; at least {MIN_SAMPLES} needed")
    uniform = resample_uniform(times, pos, rate, reuse=owned)
    if uniform.times_ns.size < MIN_SAMPLES:
        raise TooShortError(
            f"{raw.name}: {(times[-1] - times[0]) / 1e9:g} s at {rate:g} Hz gives "
            f"{uniform.times_ns.size} samples; at least {MIN_SAMPLES} are needed"
        )
    n_filled = int(np.count_nonzero(np.diff(uniform.missing.astype(np.int8)) == 1))
    n_filled += int(uniform.missing[0])
    if n_filled:
        warnings.append(
            f"filled {n_filled} short gap(s), {int(uniform.missing.sum())} samples, "
            "by linear interpolation"
        )
    factor = metres_per_unit(raw.source_units) if raw.source_units else None
    positions = uniform.positions  # ours (new, or owned): scaled in place, no second copy
    if factor is not None:
        positions *= factor
    return Trajectory(
        timestamps_ns=uniform.times_ns,
        positions=positions,
        channels=raw.channels,
        source=raw.name,
        units="m" if factor is not None else raw.source_units,
        source_units=normalize_unit(raw.source_units),
        sample_rate=rate,
        missing=uniform.missing,
        warnings=tuple(warnings),
    )
