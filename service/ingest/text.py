"""Decode uploaded bytes to text and split delimited text into cells."""

from __future__ import annotations

import codecs
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import NDArray

from service.ingest.errors import (
    EmptyFileError,
    EncodingError,
    NonFiniteError,
    NonNumericError,
    TooManyColumnsError,
)
from service.ingest.limits import MAX_COLUMNS

_DELIMITERS = (",", "\t", ";")
_NON_FINITE = re.compile(r"^[+-]?(nan|inf|infinity)$", re.IGNORECASE)


@dataclass(frozen=True)
class DecodedText:
    """Text of an upload and how it was decoded.

    Attributes
    ----------
    lines : list of str or TextLines
        Physical lines without their line endings.
    encoding : str
        Encoding used.
    warnings : tuple of str
    """

    lines: Sequence[str]
    encoding: str
    warnings: tuple[str, ...] = ()


#: Files from this size on are split into lines lazily and their numeric blocks parsed
#: by the compiled reader (:mod:`service.ingest.fastparse`); smaller ones line by line,
#: unless this process chose the compiled reader for every size (:func:`use_compiled_reader`).
FAST_MIN_BYTES = 1_000_000
_compiled_for_all = False


def use_compiled_reader() -> float:
    """Load the compiled reader now and read files of any size with it in this process.

    For a process that reads many files and has numba loaded anyway (a worker): loading
    the kernels costs about 0.5 s once (from numba's cache), and a 20 KB CSV then reads
    in about 0.9 ms instead of 2.7 ms. The numbers, errors and warnings are the same
    either way: a file the compiled reader cannot take is read line by line. Returns
    the seconds the load took.
    """
    global _compiled_for_all
    from service.ingest import fastparse

    started = time.perf_counter()
    fastparse.warm_up()
    _compiled_for_all = True
    return time.perf_counter() - started


class TextLines(Sequence[str]):
    """The lines of clean ASCII bytes, found once and decoded only when read.

    Behaves like the list ``text.splitlines()`` would be (``\\n`` or ``\\r\\n`` endings),
    without holding a string per line: a big file's numeric block is parsed from the
    bytes (:func:`service.ingest.block.data_block`), and only header lines are decoded.

    Attributes
    ----------
    data : bytes
    buffer : ndarray of uint8
        ``data`` as an array (no copy).
    starts, ends : ndarray of int64
        Byte offsets of each line (``ends`` before its ``\\r\\n`` or ``\\n``).
    """

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.buffer = np.frombuffer(data, dtype=np.uint8)
        breaks = _find_bytes(self.buffer, 10)
        starts = np.empty(breaks.size + 1, dtype=np.int64)
        starts[0] = 0
        starts[1:] = breaks + 1
        ends = np.empty(breaks.size + 1, dtype=np.int64)
        ends[:-1] = breaks
        ends[-1] = len(data)
        if starts[-1] == len(data):  # a final line ending ends the last line
            starts, ends = starts[:-1], ends[:-1]
        if b"\r" in data:
            ends -= (ends > starts) & (self.buffer[np.maximum(ends - 1, 0)] == 13)
        self.starts, self.ends = starts, ends

    def __len__(self) -> int:
        return int(self.starts.size)

    @overload
    def __getitem__(self, index: int) -> str: ...
    @overload
    def __getitem__(self, index: slice) -> list[str]: ...
    def __getitem__(self, index: int | slice) -> str | list[str]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(index)
        return self.data[int(self.starts[index]) : int(self.ends[index])].decode("ascii")


def _find_bytes(buffer: NDArray[np.uint8], value: int, chunk: int = 1 << 24) -> NDArray[np.int64]:
    """Offsets of ``value`` in ``buffer``, in chunks so the temporary mask stays small."""
    found = [
        np.flatnonzero(buffer[i : i + chunk] == value) + i for i in range(0, buffer.size, chunk)
    ]
    return np.concatenate(found) if found else np.zeros(0, dtype=np.int64)


def _simple_ascii(data: bytes) -> bool:
    """ASCII text whose only line breaks are ``\\n`` and ``\\r\\n``, with no control bytes."""
    from service.ingest.fastparse import plain_ascii

    return data.isascii() and plain_ascii(data)


def decode_text(data: bytes) -> DecodedText:
    """Decode UTF-8 (with or without BOM) or UTF-16 (with BOM) text.

    Other bytes are decoded as Windows-1252 when they hold no control characters, with a
    warning; anything else is refused.

    Raises
    ------
    EmptyFileError
        No bytes, or only whitespace.
    EncodingError
        Binary content or an encoding that cannot be identified.
    TooManyColumnsError
        A line with more than :data:`~service.ingest.limits.MAX_COLUMNS` cells.
    """
    if (_compiled_for_all or len(data) >= FAST_MIN_BYTES) and _simple_ascii(data):
        if not data or data.isspace():
            raise EmptyFileError("the file is empty")
        lines = TextLines(bytes(data))
        check_width(lines)
        return DecodedText(lines, "utf-8")
    if not data.strip():
        raise EmptyFileError("the file is empty")
    text, encoding, warnings = _decode(data)
    if not text.strip():
        raise EmptyFileError("the file holds only whitespace")
    lines = text.splitlines()
    check_width(lines)
    return DecodedText(lines, encoding, warnings)


def check_width(lines: Sequence[str], limit: int = MAX_COLUMNS) -> None:
    """Refuse a line with more than ``limit`` cells under any delimiter, before splitting.

    Only lines of at least ``limit`` characters can hold that many cells, so a normal
    file costs one ``len`` per line.

    Raises
    ------
    TooManyColumnsError
        Naming the first such line and its number of cells.
    """
    if isinstance(lines, TextLines):
        long_lines = np.flatnonzero(lines.ends - lines.starts >= limit)
        numbered = ((int(i) + 1, lines[int(i)]) for i in long_lines)
    else:
        numbered = ((n, line) for n, line in enumerate(lines, start=1) if len(line) >= limit)
    for number, line in numbered:
        cells = 1 + max(line.count(d) for d in _DELIMITERS)
        if cells > limit:
            raise TooManyColumnsError(
                f"line {number} has {cells} cells; a recording may have at most {limit} columns"
            )


def _decode(data: bytes) -> tuple[str, str, tuple[str, ...]]:
    for bom, name in ((codecs.BOM_UTF16_LE, "utf-16"), (codecs.BOM_UTF16_BE, "utf-16")):
        if data.startswith(bom):
            try:
                return _checked(data.decode(name), name), name, ()
            except UnicodeDecodeError as exc:
                raise EncodingError(f"invalid UTF-16 at byte {exc.start}") from None
    try:
        return _checked(data.decode("utf-8-sig"), "utf-8"), "utf-8", ()
    except UnicodeDecodeError as exc:
        first_bad = exc.start
    text = data.decode("cp1252", errors="replace")
    _checked(text, "cp1252")
    line = data.count(b"\n", 0, first_bad) + 1
    return (
        text,
        "cp1252",
        (f"not UTF-8 (first bad byte at offset {first_bad}, line {line}); read as Windows-1252",),
    )


def _checked(text: str, encoding: str) -> str:
    bad = re.search(r"[\x00-\x08\x0b\x0e-\x1f\x7f\ufffd]", text)
    if bad is not None:
        line = text.count("\n", 0, bad.start()) + 1
        raise EncodingError(
            f"binary content, not {encoding} text: control character {bad.group()!r} at line {line}"
        )
    return text


def sniff_delimiter(lines: list[str]) -> str:
    """Return the delimiter among comma, tab and semicolon used most consistently.

    Parameters
    ----------
    lines : list of str
        Lines of the file; the first 50 non-empty ones are looked at.
    """
    sample = [ln for ln in lines if ln.strip()][:50]
    best, best_score = ",", -1.0
    for delim in _DELIMITERS:
        counts = [ln.count(delim) for ln in sample]
        if not counts or max(counts) == 0:
            continue
        common = max(set(counts), key=counts.count)
        score = counts.count(common) / len(counts) + (0.01 if common > 0 else 0) + common * 1e-6
        if score > best_score:
            best, best_score = delim, score
    return best


def split_cells(line: str, delimiter: str) -> list[str]:
    """Split one line into stripped cells, removing surrounding double quotes."""
    return [cell.strip().strip('"').strip() for cell in line.split(delimiter)]


def parse_number(cell: str, *, decimal_comma: bool = False) -> float:
    """Parse one numeric cell; an empty cell is NaN (missing).

    Raises
    ------
    NonNumericError
        The cell is not a number.
    NonFiniteError
        The cell spells NaN or infinity.
    """
    text = cell.replace(",", ".") if decimal_comma else cell
    if not text:
        return float("nan")
    if _NON_FINITE.match(text):
        raise NonFiniteError(f"non-finite value {cell!r}")
    try:
        return float(text)
    except ValueError:
        raise NonNumericError(f"not a number: {cell[:40]!r}") from None


def parse_table(
    rows: list[list[str]],
    first_line: list[int],
    columns: list[int],
    names: list[str],
    *,
    decimal_comma: bool = False,
) -> NDArray[np.float64]:
    """Parse the chosen columns of rows of cells into floats.

    Parameters
    ----------
    rows : list of list of str
        Cells of each data row.
    first_line : list of int
        1-based physical line of each row, named in errors.
    columns : list of int
        0-based indices of the columns to parse.
    names : list of str
        Name of each parsed column, named in errors.

    Returns
    -------
    ndarray of float64, shape (n_rows, len(columns))
        NaN where a cell is empty or the row is short.

    Raises
    ------
    NonNumericError, NonFiniteError
        With the line and column of the first bad cell.
    """
    out = np.full((len(rows), len(columns)), np.nan, dtype=np.float64)
    for r, cells in enumerate(rows):
        for j, c in enumerate(columns):
            if c >= len(cells):
                continue
            try:
                out[r, j] = parse_number(cells[c], decimal_comma=decimal_comma)
            except (NonNumericError, NonFiniteError) as exc:
                raise type(exc)(
                    f"{exc} at line {first_line[r]}, column {c + 1} ({names[j]!r})"
                ) from None
    return out
