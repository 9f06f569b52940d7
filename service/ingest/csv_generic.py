"""Generic delimited tables: an optional header, an optional time column, numeric channels."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from service.ingest.block import Block, data_block
from service.ingest.errors import (
    EmptyFileError,
    MalformedFileError,
    NonNumericError,
    RateRequiredError,
    TooShortError,
)
from service.ingest.options import ReadOptions
from service.ingest.table import Table
from service.ingest.text import parse_number, sniff_delimiter, split_cells
from service.ingest.timebase import to_int_ns
from service.ingest.units import metres_per_unit, normalize_unit

_TIME_NAME = re.compile(
    r"^#?\s*(t|time|times|timestamp|timestamps|stamp|seconds|secs?|elapsed|time_?stamp)"
    r"\s*(?:[\(\[]\s*(?P<u1>s|sec|secs|seconds|ms|us|µs|ns)\s*[\)\]]|_(?P<u2>s|ms|us|ns))?$",
    re.IGNORECASE,
)
_FRAME_NAME = re.compile(r"^#?\s*(frame|frame#|frame number|frame_?id|index|sample)$", re.I)
_UNIT_SUFFIX = re.compile(r"[\(\[]\s*(?P<u>[A-Za-z]+)\s*[\)\]]\s*$")
_NS_PER = {"s": 1e9, "sec": 1e9, "secs": 1e9, "seconds": 1e9, "ms": 1e6, "us": 1e3, "µs": 1e3}
_NS_PER["ns"] = 1.0
_MIN_ROWS = 2


def read_generic_csv(lines: Sequence[str], options: ReadOptions) -> Table:
    """Parse a delimited table into a single-group :class:`Table` named ``"csv"``.

    Parameters
    ----------
    lines : list of str
        Decoded physical lines of the file.
    options : ReadOptions
        ``rate`` gives the sample rate when there is no time column.

    Raises
    ------
    RateRequiredError
        No time column and no ``rate``.
    NonNumericError, NonFiniteError, TooShortError, MalformedFileError
    """
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise EmptyFileError("the table has no non-empty line")
    head = _head_lines(lines, first)
    delimiter = sniff_delimiter(head)
    header = _header(split_cells(lines[first], delimiter))
    start = first + 1 if header is not None else first
    decimal_comma = delimiter == ";" and _uses_decimal_comma(
        [split_cells(ln, delimiter) for ln in head[1 if header is not None else 0 :]][:50]
    )
    clocks = _clock_columns(header) if header is not None else [0]
    block = data_block(
        lines, start, delimiter, skip="whitespace", decimal_comma=decimal_comma, others=clocks
    )
    if len(block) < _MIN_ROWS:
        raise TooShortError(f"{len(block)} data row(s); a recording needs many more")
    width = block.width
    names = _column_names(header, width)
    time_col, ns_per_unit = _time_column(names, block, header is not None, options)
    frame_col = _frame_column(names, block, time_col, header is not None, options)
    channel_cols = [c for c in range(width) if c not in (time_col, frame_col)]
    channel_cols = [c for c in channel_cols if block.has_cells(c) or header is not None]
    if not channel_cols:
        raise MalformedFileError("no channel columns besides time")
    values = block.values(channel_cols, [names[c] for c in channel_cols])
    times_ns = _times(block, names, time_col, frame_col, ns_per_unit, options)
    line_nos = block.line_nos
    values, units = _units(values, [names[c] for c in channel_cols])
    columns = tuple(_strip_unit(names[c]) for c in channel_cols)
    return Table(
        times_ns=times_ns,
        values=values,
        columns=columns,
        groups={"csv": tuple(range(len(columns)))},
        source_units=units,
        nominal_rate=options.rate if time_col is None else None,
        lines=np.asarray(line_nos, dtype=np.int64),
    )


def _clock_columns(header: list[str]) -> list[int]:
    """Columns the header names as time or frame (kept apart from the channels)."""
    names = _column_names(header, len(header))
    time = next((i for i, n in enumerate(names) if _TIME_NAME.match(n.strip())), None)
    frame = next((i for i, n in enumerate(names) if _FRAME_NAME.match(n.strip())), None)
    return [c for c in (time, frame) if c is not None]


def _head_lines(lines: Sequence[str], first: int, n: int = 51) -> list[str]:
    """The first ``n`` non-blank lines from ``first`` on (the header and 50 rows)."""
    head: list[str] = []
    for i in range(first, len(lines)):
        if lines[i].strip():
            head.append(lines[i])
            if len(head) == n:
                break
    return head


def _is_number(cell: str) -> bool:
    try:
        parse_number(cell.replace(",", "."))
    except ValueError:
        return False
    return True


def _header(cells: list[str]) -> list[str] | None:
    if any(c and not _is_number(c) for c in cells):
        return [c.lstrip("\ufeff") for c in cells]
    return None


def _column_names(header: list[str] | None, width: int) -> list[str]:
    if header is None:
        return [f"c{i}" for i in range(width)]
    names = [h if h else f"c{i}" for i, h in enumerate(header)]
    return names + [f"c{i}" for i in range(len(names), width)]


def _uses_decimal_comma(rows: list[list[str]]) -> bool:
    cells = [c for r in rows[:50] for c in r if c]
    return any("," in c for c in cells) and not any("." in c for c in cells)


def _time_column(
    names: list[str], block: Block, has_header: bool, options: ReadOptions
) -> tuple[int | None, float]:
    if has_header:
        for i, name in enumerate(names):
            match = _TIME_NAME.match(name.strip())
            if match:
                unit = (match.group("u1") or match.group("u2") or "s").lower()
                return i, _NS_PER[unit]
        return None, 1e9
    first = block.first_column()
    if first is None or not np.all(np.isfinite(first)) or not np.all(np.diff(first) > 0):
        return None, 1e9
    if np.all(first == np.round(first)) and options.rate is not None:
        return None, 1e9  # a frame counter, see _frame_column
    if np.all(first == np.round(first)):
        return None, 1e9
    return 0, 1e9


def _frame_column(
    names: list[str],
    block: Block,
    time_col: int | None,
    has_header: bool,
    options: ReadOptions,
) -> int | None:
    if time_col is not None:
        return next((i for i, n in enumerate(names) if _FRAME_NAME.match(n.strip())), None)
    if has_header:
        frame = next((i for i, n in enumerate(names) if _FRAME_NAME.match(n.strip())), None)
    else:
        first = block.first_column()
        counter = (
            first is not None
            and np.all(np.isfinite(first))
            and np.all(np.diff(first) > 0)
            and np.all(first == np.round(first))
        )
        frame = 0 if counter else None
    if options.rate is None:
        what = "a frame counter but" if frame is not None else ""
        raise RateRequiredError(
            f"the table has {what} no time column (looked for a header named t, time, "
            "timestamp, time (s)...); give the sample rate in Hz (rate=...)"
        )
    return frame


def _times(
    block: Block,
    names: list[str],
    time_col: int | None,
    frame_col: int | None,
    ns_per_unit: float,
    options: ReadOptions,
) -> NDArray[np.int64]:
    line_nos = block.line_nos
    if time_col is not None:
        t = block.values([time_col], [names[time_col]])
        _require_cells(t[:, 0], line_nos, names[time_col], time_col)
        return to_int_ns(t[:, 0] * ns_per_unit, f"time column {names[time_col]!r}")
    rate = float(options.rate)  # set: _frame_column refuses a table without time and rate
    period_ns = 1e9 / rate if rate > 0 else np.inf
    if not np.isfinite(period_ns):
        raise MalformedFileError(f"rate={rate:g} Hz gives a sample period out of the time range")
    if frame_col is not None:
        f = block.values([frame_col], [names[frame_col]], decimal_comma=False)
        _require_cells(f[:, 0], line_nos, names[frame_col], frame_col)
        return to_int_ns((f[:, 0] - f[0, 0]) * period_ns, f"frame column {names[frame_col]!r}")
    return to_int_ns(np.arange(len(block)) * period_ns, "row index")


def _require_cells(col: NDArray[np.float64], line_nos: Sequence[int], name: str, idx: int) -> None:
    if np.any(np.isnan(col)):
        row = int(np.argmax(np.isnan(col)))
        raise NonNumericError(f"empty {name!r} cell at line {line_nos[row]}, column {idx + 1}")


def _strip_unit(name: str) -> str:
    return _UNIT_SUFFIX.sub("", name).strip() or name


def _units(values: NDArray[np.float64], names: list[str]) -> tuple[NDArray[np.float64], str]:
    """Return values and the one unit all channels state; mixed length units become metres."""
    units = []
    for name in names:
        match = _UNIT_SUFFIX.search(name)
        units.append(match.group("u") if match else "")
    stated = {normalize_unit(u) for u in units}
    if len(stated) == 1:
        return values, stated.pop()
    factors = [metres_per_unit(u) for u in units]
    if all(f is not None for f in factors):
        return values * np.asarray(factors, dtype=np.float64), "m"
    return values, ""
