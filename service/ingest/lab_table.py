"""Shared assembly of marker / rigid-body tables for the lab export formats."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from service.ingest.block import Block
from service.ingest.errors import MalformedFileError, NonNumericError, TooShortError
from service.ingest.table import Table
from service.ingest.timebase import to_int_ns

Column = tuple[str, str]  # (stream name, axis)


def marker_table(
    block: Block,
    columns: dict[int, Column],
    *,
    frame_col: int | None,
    time_col: int | None,
    rate: float | None,
    units: str,
    warnings: tuple[str, ...] = (),
) -> Table:
    """Build a :class:`Table` whose groups are bodies or markers.

    Parameters
    ----------
    block : Block
        The data rows (:func:`service.ingest.block.data_block`).
    columns : dict of int to (str, str)
        File column index to (stream name, axis) for each position column.
    frame_col, time_col : int or None
        Columns of the frame number and of the time in seconds. Times come from
        ``frame / rate`` when both exist (exact, and jumps become gaps), else from time.
    rate : float or None
        Rate the file states, in Hz.
    units : str
        Length unit the file states.

    Raises
    ------
    TooShortError, MalformedFileError, NonNumericError, NonFiniteError
    """
    if len(block) < 2:
        raise TooShortError(f"{len(block)} data row(s); a recording needs many more")
    if not columns:
        raise MalformedFileError("no position columns (X/Y/Z) in the header")
    order = sorted(columns)
    names = [f"{columns[c][0]}.{columns[c][1]}" for c in order]
    values = block.values(order, names)
    times = _times(block, frame_col, time_col, rate)
    groups: dict[str, list[int]] = {}
    for j, c in enumerate(order):
        groups.setdefault(columns[c][0], []).append(j)
    return Table(
        times_ns=times,
        values=values,
        columns=tuple(names),
        groups={name: tuple(idx) for name, idx in groups.items()},
        source_units=units,
        nominal_rate=rate,
        lines=np.asarray(block.line_nos, dtype=np.int64),
        warnings=warnings,
    )


def _times(
    block: Block, frame_col: int | None, time_col: int | None, rate: float | None
) -> NDArray[np.int64]:
    if frame_col is not None and rate:
        frames = _required(block, frame_col, "Frame")
        return to_int_ns(frames * (1e9 / rate), "Frame")
    if time_col is not None:
        return to_int_ns(_required(block, time_col, "Time") * 1e9, "Time")
    raise MalformedFileError("neither a time column nor a frame column with a frame rate")


def _required(block: Block, col: int, name: str) -> NDArray:
    values = block.values([col], [name])[:, 0]
    if np.any(np.isnan(values)):
        row = int(np.argmax(np.isnan(values)))
        raise NonNumericError(f"empty {name} cell at line {block.line_nos[row]}, column {col + 1}")
    return values


def positive_rate(text: str, where: str) -> float | None:
    """Parse a frame rate in Hz; None when empty, MalformedFileError when not positive."""
    text = text.strip().strip('"').strip()
    if not text:
        return None
    try:
        rate = float(text)
    except ValueError:
        raise MalformedFileError(f"frame rate {text!r} at {where} is not a number") from None
    if not (np.isfinite(rate) and rate > 0):
        raise MalformedFileError(f"frame rate {text!r} at {where} is not a positive number")
    return rate
