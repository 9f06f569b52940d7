"""The data rows of a table, read line by line or, in a big file, parsed in one pass.

:func:`data_block` returns a :class:`Block`. A big clean ASCII file
(:class:`~service.ingest.text.TextLines`) has its rows parsed at once by the compiled
reader into a matrix of float64 (NaN for an empty cell or a short row); any other file,
or a big one holding a cell that is not a number, keeps the cells of each row as text
and parses the chosen columns with :func:`~service.ingest.text.parse_table`, which names
the line and column of the first bad cell. Both give the same numbers: the compiled
reader parses as ``float`` does and leaves to ``float`` every cell it cannot convert
exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from service.ingest.text import TextLines, parse_number, parse_table, split_cells

#: Which lines are not rows: ``"whitespace"`` (only blanks: generic CSV) or ``"empty"``
#: (only empty cells: the lab exports).
Skip = Literal["whitespace", "empty"]

_KIND_NUMBERS, _KIND_WHITESPACE, _KIND_EMPTY_CELLS = 0, 1, 2


@dataclass(frozen=True)
class Parsed:
    """Every cell of the rows as float64, in two C-ordered arrays.

    Attributes
    ----------
    main : ndarray, shape (n_rows, len(main_cols))
        The file columns ``main_cols`` (the channels, given to the trajectory uncopied).
    main_cols : list of int
    other : ndarray, shape (n_rows, len(other_cols))
        The other columns (time, frame...).
    other_cols : list of int
    width : int
        Cells in the longest row; columns past it are empty.
    """

    main: NDArray[np.float64]
    main_cols: list[int]
    other: NDArray[np.float64]
    other_cols: list[int]
    width: int

    def column(self, c: int) -> NDArray[np.float64] | None:
        """A view of file column ``c`` (None past the widest row)."""
        if c in self.main_cols:
            return self.main[:, self.main_cols.index(c)]
        if c in self.other_cols:
            return self.other[:, self.other_cols.index(c)]
        return None


@dataclass(frozen=True)
class Block:
    """Data rows: cells as text (``rows``) or already parsed (``parsed``).

    Attributes
    ----------
    line_nos : sequence of int
        1-based physical line of each row.
    rows : list of list of str or None
        The stripped cells of each row (line-by-line reading).
    parsed : Parsed or None
        Every cell parsed, NaN where empty or past the end of a short row.
    decimal_comma : bool
        Cells use a decimal comma (line-by-line reading only).
    """

    line_nos: Sequence[int]
    rows: list[list[str]] | None = None
    parsed: Parsed | None = None
    decimal_comma: bool = False

    def __len__(self) -> int:
        return len(self.line_nos)

    @property
    def width(self) -> int:
        """Cells in the longest row."""
        if self.parsed is not None:
            return self.parsed.width
        return max((len(r) for r in self.rows or []), default=0)

    def values(
        self, columns: list[int], names: list[str], *, decimal_comma: bool | None = None
    ) -> NDArray[np.float64]:
        """The columns ``columns`` as float64, NaN where empty (errors name line and column).

        Parsed, the block's main columns come back as they are (a big table is not copied).
        """
        comma = self.decimal_comma if decimal_comma is None else decimal_comma
        parsed = self.parsed
        if parsed is None:
            return parse_table(
                self.rows or [], list(self.line_nos), columns, names, decimal_comma=comma
            )
        if columns == parsed.main_cols:
            return parsed.main
        out = np.full((len(self), len(columns)), np.nan)
        for j, c in enumerate(columns):
            view = parsed.column(c)
            if view is not None:
                out[:, j] = view
        return out

    def has_cells(self, column: int) -> bool:
        """Whether any row has a non-empty cell in ``column``."""
        if self.parsed is None:
            return any(column < len(r) and r[column] for r in self.rows or [])
        view = self.parsed.column(column)
        return view is not None and bool(np.any(~np.isnan(view)))

    def first_column(self) -> NDArray[np.float64] | None:
        """The first cell of every row as a number (decimal comma allowed), None if one is not."""
        if self.parsed is not None:
            view = self.parsed.column(0)
            return np.full(len(self), np.nan) if view is None else view.copy()
        try:
            cells = [parse_number(r[0].replace(",", ".")) for r in self.rows or []]
        except ValueError:
            return None
        return np.array(cells, dtype=np.float64)

    def with_row_index(self) -> Block:
        """A copy with the row's index (0, 1, ...) prepended as column 0."""
        parsed = self.parsed
        if parsed is None:
            rows = [[str(i), *r] for i, r in enumerate(self.rows or [])]
            return Block(self.line_nos, rows=rows, decimal_comma=self.decimal_comma)
        index = np.arange(len(self), dtype=np.float64)[:, None]
        shifted = Parsed(
            parsed.main,
            [c + 1 for c in parsed.main_cols],
            np.hstack([index, parsed.other]),
            [0, *(c + 1 for c in parsed.other_cols)],
            parsed.width + 1,
        )
        return Block(self.line_nos, parsed=shifted)


def data_block(
    lines: Sequence[str],
    start: int,
    delimiter: str,
    *,
    skip: Skip = "empty",
    stop_at_blank: bool = False,
    decimal_comma: bool = False,
    main: Sequence[int] | None = None,
    others: Sequence[int] = (),
) -> Block:
    """The rows of ``lines[start:]`` split at ``delimiter``.

    Parameters
    ----------
    skip : ``"empty"`` or ``"whitespace"``
        Lines left out: those whose cells are all empty, or those holding only blanks
        (a line of delimiters is then a row of empty cells).
    stop_at_blank : bool
        With ``skip="empty"``: end at the first skipped line after a row (the end of a
        Vicon block).
    decimal_comma : bool
        Cells write decimals with a comma (then read line by line).
    main, others : sequence of int
        For a parsed block: the columns to keep together, in this order (default: every
        column not in ``others``), so that :meth:`Block.values` of exactly them is not a
        copy.
    """
    if isinstance(lines, TextLines) and not decimal_comma:
        fast = _parsed_block(lines, start, delimiter, skip, stop_at_blank, main, others)
        if fast is not None:
            return fast
    rows: list[list[str]] = []
    numbers: list[int] = []
    for i in range(start, len(lines)):
        line = lines[i]
        if skip == "whitespace" and not line.strip():
            continue
        cells = split_cells(line, delimiter)
        if skip == "empty" and not any(cells):
            if stop_at_blank and rows:
                break
            continue
        rows.append(cells)
        numbers.append(i + 1)
    return Block(numbers, rows=rows, decimal_comma=decimal_comma)


def _parsed_block(
    lines: TextLines,
    start: int,
    delimiter: str,
    skip: Skip,
    stop_at_blank: bool,
    main: Sequence[int] | None,
    others: Sequence[int],
) -> Block | None:
    """The compiled parse of ``lines[start:]``, or None where a cell is not a number."""
    from service.ingest import fastparse

    starts, ends = lines.starts[start:], lines.ends[start:]
    delim = ord(delimiter)
    cells = np.empty(starts.size, dtype=np.int64)
    kinds = np.empty(starts.size, dtype=np.int8)
    if fastparse.scan_lines(lines.buffer, starts, ends, delim, False, cells, kinds) >= 0:
        return None
    dropped = kinds == _KIND_WHITESPACE
    if skip == "empty":
        dropped |= kinds == _KIND_EMPTY_CELLS
    chosen = np.flatnonzero(~dropped)
    if stop_at_blank and chosen.size:
        after = np.flatnonzero(dropped[chosen[0] :])
        if after.size:
            chosen = chosen[chosen < chosen[0] + after[0]]
    width = int(cells[chosen].max()) if chosen.size else 0
    del cells, kinds, dropped
    main_cols = list(main) if main is not None else [c for c in range(width) if c not in others]
    other_cols = [c for c in range(width) if c not in main_cols]
    where = np.empty(width, dtype=np.int64)
    for j, c in enumerate(main_cols):
        if c < width:
            where[c] = j
    for j, c in enumerate(other_cols):
        where[c] = -j - 1
    matrix = np.empty((chosen.size, len(main_cols)))
    for j, c in enumerate(main_cols):
        if c >= width:  # a column the header names but no row reaches
            matrix[:, j] = np.nan
    rest = np.empty((chosen.size, len(other_cols)))
    hard = np.empty((max(1024, (matrix.size + rest.size) // 64), 2), dtype=np.int64)
    status, _, n_hard = fastparse.parse_rows(
        lines.buffer, starts, ends, chosen, delim, False, matrix, hard, where=where, other=rest
    )
    if status != fastparse.PARSED:
        return None
    for row, column in hard[:n_hard]:
        cell = split_cells(lines[start + int(chosen[row])], delimiter)[int(column)]
        j = int(where[column])
        target, index = (matrix, j) if j >= 0 else (rest, -j - 1)
        target[row, index] = parse_number(cell)
    parsed = Parsed(matrix, main_cols, rest, other_cols, width)
    return Block(chosen + start + 1, parsed=parsed)
