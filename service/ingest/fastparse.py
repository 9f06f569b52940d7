"""Compiled parsing of a numeric block of delimited ASCII lines (big files only).

:func:`scan_lines` classifies each line (cells, blank or not) and refuses any byte
that cannot be part of a number; :func:`parse_rows` turns the cells of the chosen lines
into float64. A cell is parsed exactly as Python's ``float`` parses it: decimal mantissas
of up to 19 significant digits below 2**53 times a power of ten of at most 22 are
converted with one correctly rounded operation (Clinger's fast path, the one
``strtod`` takes), and every other well-formed cell is marked *hard* and left to
``float`` by the caller. Any cell that is not a number stops the parse with its row, so
the caller can fall back to the per-cell reader, which names the line and column.

Compiled with numba (``cache=True``), imported only for files past
:data:`service.ingest.text.FAST_MIN_BYTES`, so small uploads never load it, unless the
process chose it for every size (:func:`service.ingest.text.use_compiled_reader`, as a
worker's warm-up does).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Status of :func:`parse_rows`.
PARSED, NOT_A_NUMBER, TOO_MANY_HARD = 0, 1, 2

_POW10 = np.array([10.0**k for k in range(23)])
_Q_MIN, _Q_MAX = -342, 308


def _powers_of_five() -> tuple[np.ndarray, np.ndarray]:
    """128-bit normalised approximations of 5**q, q in -342..308, as (high, low) words.

    Truncated for q >= 0; for q < 0 the quotient 2**b // 5**-q plus one (Lemire's
    tables, which make the product below exact enough for every 19-digit decimal).
    """
    values = []
    for q in range(_Q_MIN, 0):
        power5 = 5**-q
        z = power5.bit_length() if power5 & (power5 - 1) else power5.bit_length() - 1
        if q >= -27:
            c = 2 ** (z + 127) // power5 + 1
        else:
            c = 2 ** (2 * z + 128) // power5 + 1
            while c >= 1 << 128:
                c //= 2
        values.append(c)
    for q in range(0, _Q_MAX + 1):
        power5 = 5**q
        while power5 < 1 << 127:
            power5 *= 2
        while power5 >= 1 << 128:
            power5 //= 2
        values.append(power5)
    high = np.array([v >> 64 for v in values], dtype=np.uint64)
    low = np.array([v & (2**64 - 1) for v in values], dtype=np.uint64)
    return high, low


_FIVE_HIGH, _FIVE_LOW = _powers_of_five()
_SPACE, _TAB, _CR = 32, 9, 13
_PLUS, _MINUS, _DOT, _COMMA = 43, 45, 46, 44
_E_LOWER, _E_UPPER = 101, 69
_MAX_EXACT = 2**53


@njit(cache=True, nogil=True)
def _odd_bytes(buf):  # pragma: no cover - compiled
    """``(bytes >= 127 or control bytes other than tab, LF, CR; carriage returns)``."""
    bad = 0
    cr = 0
    for p in range(buf.shape[0]):
        b = buf[p]
        bad += (b >= 127) | ((b < 32) & (b != _TAB) & (b != 10) & (b != _CR))
        cr += b == _CR
    return bad, cr


def plain_ascii(data: bytes) -> bool:
    """Whether ``data`` is ASCII text without control bytes whose only line breaks are
    ``\\n`` and ``\\r\\n`` (tab, line feed and carriage return are the only controls)."""
    bad, cr = _odd_bytes(np.frombuffer(data, dtype=np.uint8))
    return bad == 0 and (cr == 0 or cr == data.count(b"\r\n"))


@njit(cache=True, nogil=True)
def _number_byte(b: int, comma: bool) -> bool:
    return (
        48 <= b <= 57 or b in (_DOT, _PLUS, _MINUS, _E_LOWER, _E_UPPER) or (comma and b == _COMMA)
    )


@njit(cache=True, nogil=True)
def scan_lines(buf, starts, ends, delim, comma, cells, kinds):  # pragma: no cover - compiled
    """Per line: number of cells and kind (0 numbers, 1 whitespace only, 2 empty cells).

    Returns the index of the first line holding a byte that is neither whitespace, the
    delimiter nor part of a number, or -1.
    """
    for i in range(starts.shape[0]):
        n = 1
        content = False
        other = False
        for p in range(starts[i], ends[i]):
            b = buf[p]
            if b == delim:
                n += 1
                other = True
            elif b in (_SPACE, _TAB, _CR):
                pass
            elif _number_byte(b, comma):
                content = True
            else:
                return i
        cells[i] = n
        kinds[i] = 0 if content else (2 if other else 1)
    return -1


@njit(cache=True, nogil=True)
def _mul128(a, b):  # pragma: no cover - compiled
    """The 128-bit product of two uint64 as (high, low)."""
    m32 = np.uint64(0xFFFFFFFF)
    s32 = np.uint64(32)
    a_lo, a_hi = a & m32, a >> s32
    b_lo, b_hi = b & m32, b >> s32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> s32) + (p1 & m32) + (p2 & m32)
    low = (p0 & m32) | (mid << s32)
    high = p3 + (p1 >> s32) + (p2 >> s32) + (mid >> s32)
    return high, low


@njit(cache=True, nogil=True)
def _eisel_lemire(w, q, five_high, five_low):  # pragma: no cover - compiled
    """The double nearest to ``w * 10**q`` (w: uint64 > 0 with at most 19 digits).

    Eisel and Lemire's algorithm (Lemire 2021, Mushtak and Lemire 2022: no fallback is
    needed when ``w`` is exact), rounding to nearest, ties to even.
    """
    if q < _Q_MIN:
        return 0.0
    if q > _Q_MAX:
        return np.inf
    one = np.uint64(1)
    lz = 0
    top = one << np.uint64(63)
    while w < top:
        w = w << one
        lz += 1
    index = q - _Q_MIN
    high, low = _mul128(w, five_high[index])
    mask = np.uint64(0x1FF)  # the bits below the 55 kept
    if (high & mask) == mask:
        high2, _ = _mul128(w, five_low[index])
        new_low = low + high2
        if high2 > new_low:
            high += one
        low = new_low
    upper = int(high >> np.uint64(63))
    shift = np.uint64(upper + 9)
    mantissa = high >> shift
    power2 = (((152170 + 65536) * q) >> 16) + 63 + upper - lz + 1023
    if power2 <= 0:  # subnormal
        if -power2 + 1 >= 64:
            return 0.0
        mantissa = mantissa >> np.uint64(-power2 + 1)
        mantissa += mantissa & one
        mantissa = mantissa >> one
        return math.ldexp(float(mantissa), -1074)
    halfway = low <= one and -4 <= q <= 23 and (mantissa & np.uint64(3)) == one
    if halfway and (mantissa << shift) == high:  # exactly halfway: round to even
        mantissa = mantissa & ~one
    mantissa += mantissa & one
    mantissa = mantissa >> one
    if mantissa >= (np.uint64(2) << np.uint64(52)):
        mantissa = one << np.uint64(52)
        power2 += 1
    if power2 >= 0x7FF:
        return np.inf
    return math.ldexp(float(mantissa), power2 - 1075)


@njit(cache=True, nogil=True)
def _parse_cell(buf, a, e, comma, pow10, five_high, five_low):  # pragma: no cover - compiled
    """``(status, value)``: 0 parsed, 1 not a number, 2 a number for ``float`` (hard)."""
    while a < e and (buf[a] == _SPACE or buf[a] == _TAB or buf[a] == _CR):
        a += 1
    while e > a and (buf[e - 1] == _SPACE or buf[e - 1] == _TAB or buf[e - 1] == _CR):
        e -= 1
    if a == e:
        return 0, np.nan
    p = a
    negative = False
    if buf[p] == _PLUS or buf[p] == _MINUS:
        negative = buf[p] == _MINUS
        p += 1
    mantissa = np.uint64(0)
    ten = np.uint64(10)
    significant = 0
    digits = 0
    scale = 0
    while p < e and 48 <= buf[p] <= 57:
        d = np.uint64(buf[p] - 48)
        if significant > 0 or d != 0:
            significant += 1
            if significant <= 19:
                mantissa = mantissa * ten + d
            else:
                scale += 1
        digits += 1
        p += 1
    if p < e and (buf[p] == _DOT or (comma and buf[p] == _COMMA)):
        p += 1
        while p < e and 48 <= buf[p] <= 57:
            d = np.uint64(buf[p] - 48)
            if significant > 0 or d != 0:
                significant += 1
                if significant <= 19:
                    mantissa = mantissa * ten + d
                    scale -= 1
            else:
                scale -= 1
            digits += 1
            p += 1
    if digits == 0:
        return 1, np.nan
    exponent = 0
    if p < e and (buf[p] == _E_LOWER or buf[p] == _E_UPPER):
        p += 1
        exp_negative = False
        if p < e and (buf[p] == _PLUS or buf[p] == _MINUS):
            exp_negative = buf[p] == _MINUS
            p += 1
        exp_digits = 0
        while p < e and 48 <= buf[p] <= 57:
            if exponent < 100_000:
                exponent = exponent * 10 + (buf[p] - 48)
            exp_digits += 1
            p += 1
        if exp_digits == 0:
            return 1, np.nan
        if exp_negative:
            exponent = -exponent
    if p != e:
        return 1, np.nan
    if mantissa == 0:
        return 0, -0.0 if negative else 0.0
    if significant > 19:  # digits past the 19th were dropped: let float round them
        return 2, np.nan
    power = exponent + scale
    if mantissa <= np.uint64(_MAX_EXACT) and -22 <= power <= 22:
        value = float(mantissa)  # exact, as is pow10[|power|]: one rounding (Clinger)
        value = value * pow10[power] if power >= 0 else value / pow10[-power]
    else:
        value = _eisel_lemire(mantissa, power, five_high, five_low)
    return 0, -value if negative else value


@njit(cache=True, nogil=True)
def _parse_rows(
    buf, starts, ends, rows, delim, comma, where, out, other, hard, pow10, five_high, five_low
):  # pragma: no cover - compiled
    n_hard = 0
    width = where.shape[0]
    for k in range(rows.shape[0]):
        line = rows[k]
        a = starts[line]
        end = ends[line]
        c = 0
        while True:
            e = a
            while e < end and buf[e] != delim:
                e += 1
            if c < width:
                status, value = _parse_cell(buf, a, e, comma, pow10, five_high, five_low)
                if status == 1:
                    return NOT_A_NUMBER, k, n_hard
                if status == 2:
                    if n_hard == hard.shape[0]:
                        return TOO_MANY_HARD, k, n_hard
                    hard[n_hard, 0] = k
                    hard[n_hard, 1] = c
                    n_hard += 1
                j = where[c]
                if j >= 0:
                    out[k, j] = value
                else:
                    other[k, -j - 1] = value
            c += 1
            if e >= end:
                break
            a = e + 1
        while c < width:  # a short row: the cells it lacks are empty
            j = where[c]
            if j >= 0:
                out[k, j] = np.nan
            else:
                other[k, -j - 1] = np.nan
            c += 1
    return PARSED, -1, n_hard


def parse_rows(
    buf: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    rows: np.ndarray,
    delim: int,
    comma: bool,
    out: np.ndarray,
    hard: np.ndarray,
    *,
    where: np.ndarray | None = None,
    other: np.ndarray | None = None,
) -> tuple[int, int, int]:
    """Parse the cells of lines ``rows`` (one output row per line, NaN where empty).

    Cell ``c`` of a line goes to ``out[:, where[c]]`` when ``where[c] >= 0``, else to
    ``other[:, -where[c] - 1]`` (default: every cell to ``out``, ``where = range(width)``);
    cells past ``len(where)`` are checked but not kept. Returns ``(status, row, n_hard)``:
    :data:`PARSED`, or :data:`NOT_A_NUMBER` / :data:`TOO_MANY_HARD` at ``row``;
    ``hard[:n_hard]`` holds ``(row, column)`` of each cell left to ``float``.
    """
    if where is None:
        where = np.arange(out.shape[1], dtype=np.int64)
    if other is None:
        other = np.empty((out.shape[0], 0))
    status, row, n_hard = _parse_rows(
        buf,
        starts,
        ends,
        rows,
        np.uint8(delim),
        comma,
        where,
        out,
        other,
        hard,
        _POW10,
        _FIVE_HIGH,
        _FIVE_LOW,
    )
    return int(status), int(row), int(n_hard)


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels now, before a big file needs them."""
    data = b"0,1.5\n2,3e-2\n"
    buffer = np.frombuffer(data, dtype=np.uint8)
    plain_ascii(data)
    starts, ends = np.array([0, 6], dtype=np.int64), np.array([5, 12], dtype=np.int64)
    cells, kinds = np.empty(2, dtype=np.int64), np.empty(2, dtype=np.int8)
    scan_lines(buffer, starts, ends, 44, False, cells, kinds)
    out, hard = np.empty((2, 2)), np.empty((4, 2), dtype=np.int64)
    parse_rows(buffer, starts, ends, np.arange(2), 44, False, out, hard)
