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
class Block:
    """Data rows: cells as text (``rows``) or already parsed (``matrix``).

    Attributes
    ----------
    line_nos : sequence of int
        1-based physical line of each row.
    rows : list of list of str or None
        The stripped cells of each row (line-by-line reading).
    matrix : ndarray of float64, shape (n_rows, width), or None
        Every cell parsed, NaN where empty or past the end of a short row.
    decimal_comma : bool
        Cells use a decimal comma (line-by-line reading only).
    """

    line_nos: Sequence[int]
    rows: list[list[str]] | None = None
    matrix: NDArray[np.float64] | None = None
    decimal_comma: bool = False

    def __len__(self) -> int:
        return len(self.line_nos)

    @property
    def width(self) -> int:
        """Cells in the longest row."""
        if self.matrix is not None:
            return int(self.matrix.shape[1])
        return max((len(r) for r in self.rows or []), default=0)

    def values(
        self, columns: list[int], names: list[str], *, decimal_comma: bool | None = None
    ) -> NDArray[np.float64]:
        """The columns ``columns`` as float64, NaN where empty (errors name line and column)."""
        comma = self.decimal_comma if decimal_comma is None else decimal_comma
        if self.matrix is None:
            return parse_table(
                self.rows or [], list(self.line_nos), columns, names, decimal_comma=comma
            )
        run = list(range(columns[0], columns[0] + len(columns))) if columns else []
        if columns and columns == run and run[-1] < self.matrix.shape[1]:
            return self.matrix[:, run[0] : run[-1] + 1]  # a view: a big table is not copied
        out = np.full((self.matrix.shape[0], len(columns)), np.nan)
        for j, c in enumerate(columns):
            if c < self.matrix.shape[1]:
                out[:, j] = self.matrix[:, c]
        return out

    def has_cells(self, column: int) -> bool:
        """Whether any row has a non-empty cell in ``column``."""
        if self.matrix is None:
            return any(column < len(r) and r[column] for r in self.rows or [])
        return column < self.matrix.shape[1] and bool(np.any(~np.isnan(self.matrix[:, column])))

    def first_column(self) -> NDArray[np.float64] | None:
        """The first cell of every row as a number (decimal comma allowed), None if one is not."""
        if self.matrix is not None:
            return self.matrix[:, 0].copy()
        try:
            cells = [parse_number(r[0].replace(",", ".")) for r in self.rows or []]
        except ValueError:
            return None
        return np.array(cells, dtype=np.float64)

    def with_row_index(self) -> Block:
        """A copy with the row's index (0, 1, ...) prepended as column 0."""
        if self.matrix is None:
            rows = [[str(i), *r] for i, r in enumerate(self.rows or [])]
            return Block(self.line_nos, rows=rows, decimal_comma=self.decimal_comma)
        index = np.arange(self.matrix.shape[0], dtype=np.float64)[:, None]
        return Block(self.line_nos, matrix=np.hstack([index, self.matrix]))


def data_block(
    lines: Sequence[str],
    start: int,
    delimiter: str,
    *,
    skip: Skip = "empty",
    stop_at_blank: bool = False,
    decimal_comma: bool = False,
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
    """
    if isinstance(lines, TextLines) and not decimal_comma:
        fast = _parsed_block(lines, start, delimiter, skip, stop_at_blank)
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
    lines: TextLines, start: int, delimiter: str, skip: Skip, stop_at_blank: bool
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
    matrix = np.empty((chosen.size, width))
    hard = np.empty((max(1024, matrix.size // 64), 2), dtype=np.int64)
    status, _, n_hard = fastparse.parse_rows(
        lines.buffer, starts, ends, chosen, delim, False, matrix, hard
    )
    if status != fastparse.PARSED:
        return None
    for row, column in hard[:n_hard]:
        cell = split_cells(lines[start + int(chosen[row])], delimiter)[int(column)]
        matrix[row, column] = parse_number(cell)
    return Block(chosen + start + 1, matrix=matrix)
