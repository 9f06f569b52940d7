"""Vicon Nexus CSV exports: the ``Trajectories`` block (marker positions, usually mm)."""

from __future__ import annotations

from collections.abc import Sequence

from service.ingest.block import data_block
from service.ingest.errors import MalformedFileError, NoPoseDataError
from service.ingest.lab_table import Column, marker_table, positive_rate
from service.ingest.options import ReadOptions
from service.ingest.table import Table
from service.ingest.text import split_cells
from service.ingest.units import normalize_unit

_AXES = {"X", "Y", "Z"}


def read_vicon(lines: Sequence[str], options: ReadOptions) -> Table:
    """Parse the ``Trajectories`` block of a Nexus CSV: one stream per marker.

    The block has five header rows: its name, the frame rate in Hz, the marker names
    (``Subject:Marker``, one per three columns), ``Frame,Sub Frame,X,Y,Z...`` and the units.
    It ends at a blank line or the end of the file.

    Parameters
    ----------
    lines : list of str
        Decoded lines of the file.
    options : ReadOptions
        Unused here; the marker is chosen on the returned table.

    Raises
    ------
    NoPoseDataError
        The file has no Trajectories block.
    MalformedFileError
        The block's header rows are missing or inconsistent.
    """
    start = _block_start(lines)
    if start + 4 >= len(lines):
        raise MalformedFileError(f"Trajectories block at line {start + 1} has no header rows")
    rate = positive_rate(split_cells(lines[start + 1], ",")[0], f"line {start + 2}")
    names = split_cells(lines[start + 2], ",")
    axes = split_cells(lines[start + 3], ",")
    units = [u for u in split_cells(lines[start + 4], ",")[2:] if u]
    if not axes or axes[0].lower() != "frame":
        raise MalformedFileError(f"line {start + 4} should start 'Frame,Sub Frame', got {axes[:2]}")
    columns = _columns(names, axes)
    block = data_block(lines, start + 5, ",", stop_at_blank=True, main=sorted(columns))
    return marker_table(
        block,
        columns,
        frame_col=0,
        time_col=None,
        rate=rate,
        units=normalize_unit(units[0]) if units else "",
    )


def _block_start(lines: list[str]) -> int:
    blocks = []
    for i, line in enumerate(lines):
        head = split_cells(line, ",")[0]
        if head.lower() == "trajectories":
            return i
        if head.lower() in {"devices", "model outputs", "joints", "segments"}:
            blocks.append(head)
    raise NoPoseDataError(
        f"Vicon CSV has no Trajectories block (found: {', '.join(blocks) or 'none'})"
    )


def _columns(names: list[str], axes: list[str]) -> dict[int, Column]:
    columns: dict[int, Column] = {}
    current = ""
    for c in range(2, len(axes)):
        if c < len(names) and names[c]:
            current = names[c]
        if current and axes[c].upper() in _AXES:
            columns[c] = (current, axes[c].upper())
    return columns
