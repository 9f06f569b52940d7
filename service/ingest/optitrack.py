"""OptiTrack Motive CSV exports (format versions 1.2x): rigid bodies and markers."""

from __future__ import annotations

from collections.abc import Sequence

from service.ingest.block import data_block
from service.ingest.errors import MalformedFileError
from service.ingest.lab_table import Column, marker_table, positive_rate
from service.ingest.options import ReadOptions
from service.ingest.table import Table
from service.ingest.text import split_cells
from service.ingest.units import normalize_unit

_LABELS = ("type", "name", "id", "parent")
_AXES = {"X", "Y", "Z"}


def read_optitrack(lines: Sequence[str], options: ReadOptions) -> Table:
    """Parse a Motive CSV: one stream per rigid body, rigid-body marker or marker.

    Only ``Position`` X/Y/Z columns are kept (rotations are ignored). Frame numbers and
    the export frame rate give the times, so jumps in frame numbers become gaps.

    Parameters
    ----------
    lines : list of str
        Decoded lines; line 1 holds the ``Format Version,...`` metadata.
    options : ReadOptions
        Unused here; the choice of body is made on the returned table.

    Raises
    ------
    MalformedFileError
        No ``Frame`` header row, or no position columns.
    """
    if not lines:
        raise MalformedFileError("Motive CSV without lines")
    meta = _metadata(split_cells(lines[0], ","))
    axis_index = _axis_row(lines)
    header = _header_rows(lines[1:axis_index])
    axes = split_cells(lines[axis_index], ",")
    columns = _position_columns(header, axes)
    block = data_block(lines, axis_index + 1, ",", main=sorted(columns))
    rate = positive_rate(meta.get("Export Frame Rate", ""), "line 1 (Export Frame Rate)")
    rate = rate or positive_rate(meta.get("Capture Frame Rate", ""), "line 1")
    time_col = 1 if len(axes) > 1 and axes[1].lower().startswith("time") else None
    return marker_table(
        block,
        columns,
        frame_col=0 if axes[0].lower() == "frame" else None,
        time_col=time_col,
        rate=rate,
        units=normalize_unit(meta.get("Length Units", "")),
    )


def _metadata(cells: list[str]) -> dict[str, str]:
    return {cells[i]: cells[i + 1] for i in range(0, len(cells) - 1, 2) if cells[i]}


def _axis_row(lines: list[str]) -> int:
    for i, line in enumerate(lines[:20]):
        if split_cells(line, ",")[0].lower() == "frame":
            return i
    raise MalformedFileError("Motive CSV without a 'Frame,Time,...' header row in lines 1-20")


def _header_rows(lines: list[str]) -> dict[str, list[str]]:
    """Map type / name / id / quantity to their header rows (labelled in v1.23, not in v1.21)."""
    labelled: dict[str, list[str]] = {}
    unlabelled: list[list[str]] = []
    for line in lines:
        cells = split_cells(line, ",")
        if not any(cells):
            continue
        label = cells[1].lower() if len(cells) > 1 else ""
        if not cells[0] and label in _LABELS:
            labelled[label] = cells
        else:
            unlabelled.append(cells)
    free = [k for k in ("type", "name", "id", "quantity") if k not in labelled]
    for key, cells in zip(free, unlabelled, strict=False):
        labelled[key] = cells
    if "name" not in labelled:
        raise MalformedFileError("Motive CSV header has no Name row")
    return labelled


def _position_columns(header: dict[str, list[str]], axes: list[str]) -> dict[int, Column]:
    names, quantities = header["name"], header.get("quantity", [])
    columns: dict[int, Column] = {}
    for c in range(2, len(axes)):
        quantity = quantities[c] if c < len(quantities) else "Position"
        name = names[c] if c < len(names) else ""
        if axes[c].upper() in _AXES and quantity.lower() == "position" and name:
            columns[c] = (name, axes[c].upper())
    return columns
