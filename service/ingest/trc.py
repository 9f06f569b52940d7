"""TRC (Track Row Column) marker files, tab- or comma-separated."""

from __future__ import annotations

import re
from collections.abc import Sequence

from service.ingest.block import data_block
from service.ingest.errors import MalformedFileError
from service.ingest.lab_table import Column, marker_table, positive_rate
from service.ingest.options import ReadOptions
from service.ingest.table import Table
from service.ingest.text import split_cells
from service.ingest.units import normalize_unit

_AXIS = re.compile(r"^([XYZ])\d*$", re.IGNORECASE)


def read_trc(lines: Sequence[str], options: ReadOptions) -> Table:
    """Parse a TRC file: one stream per marker, units from the header.

    Rows 2-3 hold ``DataRate ... Units ...`` names and values (padded, possibly with
    doubled separators), row 4 the marker names (one per three columns), row 5 the
    axis names. ``NumFrames`` is not trusted: a mismatch only warns.

    Parameters
    ----------
    lines : list of str
        Decoded lines of the file.
    options : ReadOptions
        Unused here; the marker is chosen on the returned table.

    Raises
    ------
    MalformedFileError
        Fewer than five header rows, or no marker names.
    """
    if len(lines) < 5:
        raise MalformedFileError(f"TRC file has {len(lines)} lines; its header alone needs 5")
    delimiter = "\t" if "\t" in lines[3] else ","
    meta = _metadata(lines[1], lines[2], delimiter)
    names = split_cells(lines[3], delimiter)
    axes = split_cells(lines[4], delimiter)
    if not names or names[0].lower().rstrip("#") != "frame":
        raise MalformedFileError(f"TRC line 4 should start 'Frame#', got {names[:1]}")
    columns = _columns(names, axes)
    block = data_block(lines, 5, delimiter, main=sorted(columns))
    rate = positive_rate(meta.get("DataRate", ""), "line 3 (DataRate)")
    return marker_table(
        block,
        columns,
        frame_col=0,
        time_col=1,
        rate=rate,
        units=normalize_unit(meta.get("Units", "")),
        warnings=_frame_count_warning(meta, len(block)),
    )


def _metadata(names_line: str, values_line: str, delimiter: str) -> dict[str, str]:
    names = [c for c in split_cells(names_line, delimiter) if c]
    values = [c for c in split_cells(values_line, delimiter) if c]
    return dict(zip(names, values, strict=False))


def _columns(names: list[str], axes: list[str]) -> dict[int, Column]:
    columns: dict[int, Column] = {}
    current = ""
    for c in range(2, max(len(names), len(axes))):
        if c < len(names) and names[c]:
            current = names[c]
        axis = _AXIS.match(axes[c]) if c < len(axes) else None
        if current and axis:
            columns[c] = (current, axis.group(1).upper())
    if not columns:
        raise MalformedFileError("TRC header (lines 4-5) names no marker X/Y/Z columns")
    return columns


def _frame_count_warning(meta: dict[str, str], n_rows: int) -> tuple[str, ...]:
    claimed = meta.get("NumFrames", "").strip()
    if claimed.isdigit() and int(claimed) != n_rows:
        return (f"the header claims {claimed} frames but the file has {n_rows}",)
    return ()
