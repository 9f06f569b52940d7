"""Qualisys Track Manager TSV exports (3D marker data, mm)."""

from __future__ import annotations

import re
from collections.abc import Sequence

from service.ingest.block import data_block
from service.ingest.errors import MalformedFileError
from service.ingest.lab_table import Column, marker_table, positive_rate
from service.ingest.options import ReadOptions
from service.ingest.table import Table
from service.ingest.text import split_cells

_KEY = re.compile(r"^[A-Z][A-Z0-9_]*$")
_AXIS_NAME = re.compile(r"^(?P<marker>.+?)\s+(?P<axis>[XYZ])$")


def read_qualisys(lines: Sequence[str], options: ReadOptions) -> Table:
    """Parse a QTM 3D TSV: ``KEY<TAB>value`` lines, then an optional header, then data.

    Positions are in millimetres. Times come from ``Frame`` and ``FREQUENCY`` when both
    exist, else from the ``Time`` column, else from the row index and ``FREQUENCY``.

    Parameters
    ----------
    lines : list of str
        Decoded lines of the file.
    options : ReadOptions
        Unused here; the marker is chosen on the returned table.

    Raises
    ------
    MalformedFileError
        No marker names, or a header that does not match them.
    """
    keys, first = _keys(lines)
    rate = positive_rate(keys.get("FREQUENCY", [""])[0], "the FREQUENCY line")
    header = split_cells(lines[first], "\t") if first < len(lines) else []
    if header and header[0].lower() == "frame":
        columns = _named_columns(header)
        frame_col, time_col = 0, (1 if len(header) > 1 and header[1].lower() == "time" else None)
        start = first + 1
    else:
        columns = _columns_from_names(keys.get("MARKER_NAMES", []))
        frame_col, time_col, start = None, None, first
    block = data_block(lines, start, "\t", main=sorted(columns))
    if frame_col is None and time_col is None:
        block = block.with_row_index()
        columns = {c + 1: v for c, v in columns.items()}
        frame_col = 0
    warnings = _frame_count_warning(keys, len(block))
    return marker_table(
        block,
        columns,
        frame_col=frame_col,
        time_col=time_col,
        rate=rate,
        units="mm",
        warnings=warnings,
    )


def _keys(lines: list[str]) -> tuple[dict[str, list[str]], int]:
    keys: dict[str, list[str]] = {}
    i = 0
    for i, line in enumerate(lines):
        cells = split_cells(line, "\t")
        if not any(cells):
            continue
        if not _KEY.match(cells[0]):
            return keys, i
        keys[cells[0]] = [c for c in cells[1:] if c] or [""]
    return keys, i + 1


def _named_columns(header: list[str]) -> dict[int, Column]:
    columns: dict[int, Column] = {}
    for c, name in enumerate(header):
        match = _AXIS_NAME.match(name)
        if c >= 2 and match:
            columns[c] = (match.group("marker"), match.group("axis"))
    if not columns:
        raise MalformedFileError("QTM header row has no '<marker> X' columns")
    return columns


def _columns_from_names(names: list[str]) -> dict[int, Column]:
    if not names or names == [""]:
        raise MalformedFileError("QTM file has neither a column header nor MARKER_NAMES")
    return {3 * m + a: (name, "XYZ"[a]) for m, name in enumerate(names) for a in range(3)}


def _frame_count_warning(keys: dict[str, list[str]], n_rows: int) -> tuple[str, ...]:
    claimed = keys.get("NO_OF_FRAMES", [""])[0]
    if claimed.isdigit() and int(claimed) != n_rows:
        return (f"NO_OF_FRAMES says {claimed} but the file has {n_rows} data rows",)
    return ()
