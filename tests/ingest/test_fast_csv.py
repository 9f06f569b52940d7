"""Big CSV/TSV/TRC files are parsed in one compiled pass, with the same numbers and errors."""

from __future__ import annotations

import numpy as np
import pytest

import service.ingest.text as text
from service.ingest import NonNumericError, ReadOptions, read_trajectory
from service.ingest.block import data_block
from service.ingest.reader import _read_table
from service.ingest.text import decode_text

AWKWARD = [
    "0",
    "-0.0",
    "+1.5",
    "1.",
    ".5",
    "1e5",
    "1E-5",
    "-2.5e+3",
    "123456789012345678901234",
    "0.1000000000000000055511151231257827",
    "9007199254740993",
    "1e23",
    "4.9e-324",
    "1e-400",
    "1e500",
    "00012.5000",
    " 7.25 ",
]


def tables_equal(a, b) -> bool:
    """Times, values (bit for bit, signs of zero included), columns, groups and lines."""
    return (
        np.array_equal(a.times_ns, b.times_ns)
        and a.values.shape == b.values.shape
        and np.array_equal(a.values, b.values, equal_nan=True)
        and np.array_equal(np.signbit(a.values), np.signbit(b.values))
        and a.columns == b.columns
        and a.groups == b.groups
        and np.array_equal(a.lines, b.lines)
        and a.warnings == b.warnings
    )


def both_tables(data: bytes, fmt: str, monkeypatch: pytest.MonkeyPatch, **options):
    """The table read line by line, and read with the compiled parser forced on."""
    slow = _read_table(decode_text(data), fmt, ReadOptions(**options))
    monkeypatch.setattr(text, "FAST_MIN_BYTES", 0)
    decoded = decode_text(data)
    assert isinstance(decoded.lines, text.TextLines)
    fast = _read_table(decoded, fmt, ReadOptions(**options))
    return slow, fast


def awkward_csv(seed: int = 0, rows: int = 400) -> bytes:
    """A t,x,y,z table whose cells are random awkward numbers, empties and short rows."""
    rng = np.random.default_rng(seed)
    lines = ["t,x,y,z"]
    for i in range(rows):
        cells = [f"{i / 100:.2f}"] + [AWKWARD[k] for k in rng.integers(0, len(AWKWARD), 3)]
        if rng.random() < 0.05:
            cells[rng.integers(1, 4)] = ""
        if rng.random() < 0.03:
            cells = cells[:3]
        lines.append(",".join(cells))
        if rng.random() < 0.02:
            lines.append("   ")
    return ("\r\n".join(lines) + "\r\n").encode()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_parse_equals_float_on_awkward_numbers(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Exponents, signed zeros, 24-digit mantissas, subnormals, overflow, blanks, CRLF."""
    slow, fast = both_tables(awkward_csv(seed), "csv", monkeypatch)
    assert tables_equal(slow, fast)


def test_compiled_parse_equals_float_on_a_lab_export(monkeypatch: pytest.MonkeyPatch) -> None:
    """A TRC table (frame, time, markers, blank line at the end) reads identically."""
    header = [
        "PathFileType\t4\t(X/Y/Z)\tx.trc",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits",
        "100\t100\t300\t2\tmm",
        "Frame#\tTime\tA\t\t\tB",
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2",
    ]
    rng = np.random.default_rng(3)
    rows = [
        "\t".join([str(i + 1), f"{i / 100:.2f}", *(f"{v:.5f}" for v in rng.normal(size=6))])
        for i in range(300)
    ]
    data = ("\n".join([*header, *rows, ""]) + "\n").encode()
    slow, fast = both_tables(data, "trc", monkeypatch)
    assert tables_equal(slow, fast)


def test_a_bad_cell_deep_in_a_big_file_names_its_line_and_column() -> None:
    """A 2 MB file (the compiled path) with 'x1' at line 30001, column 3 names that cell."""
    lines = ["t,a,b,c"] + [f"{i / 100:.2f},{i},{i * 2},{i * 3}" for i in range(60_000)]
    lines[30_000] = lines[30_000].split(",", 2)[0] + ",1,x1,2"
    data = ("\n".join(lines) + "\n").encode()
    assert len(data) >= text.FAST_MIN_BYTES
    with pytest.raises(NonNumericError, match=r"not a number: 'x1' at line 30001, column 3"):
        read_trajectory(data)


def test_a_big_clean_file_is_parsed_in_one_pass() -> None:
    """A 2 MB clean table goes through the compiled parser and reads every sample."""
    lines = ["t,a,b"] + [f"{i / 100:.2f},{np.sin(i / 50):.6f},{i % 7}" for i in range(80_000)]
    data = ("\n".join(lines) + "\n").encode()
    decoded = decode_text(data)
    block = data_block(decoded.lines, 1, ",", skip="whitespace")
    assert block.parsed is not None and block.parsed.main.shape == (80_000, 3)
    trajectory = read_trajectory(data)
    assert trajectory.n_samples == 80_000
    assert trajectory.positions[123, 0] == float(f"{np.sin(123 / 50):.6f}")


def test_compiled_parse_equals_float_on_random_doubles_and_halfway_cases() -> None:
    """30,000 reprs, %.18e, fixed and integer forms, and exact ties, bit for bit as float."""
    import random
    import struct
    from decimal import Decimal

    from service.ingest import fastparse

    rng = random.Random(7)
    cells = []
    for _ in range(10_000):
        bits = rng.getrandbits(63)
        x = struct.unpack("<d", struct.pack("<Q", bits))[0]
        x = x if np.isfinite(x) else 1.0
        cells += [repr(x), f"{x:.18e}", f"{rng.uniform(-1e4, 1e4):.{rng.randint(0, 12)}f}"]
        m = rng.getrandbits(60) | (1 << 59) | 1  # odd with 60 bits: a tie between two doubles
        cells.append(format(Decimal(m) * Decimal(2) ** rng.randint(-6, 0), "f"))
    data = ("\n".join(cells) + "\n").encode()
    buffer = np.frombuffer(data, dtype=np.uint8)
    breaks = np.flatnonzero(buffer == 10)
    starts = np.concatenate([[0], breaks[:-1] + 1]).astype(np.int64)
    out = np.empty((len(cells), 1))
    hard = np.empty((len(cells), 2), dtype=np.int64)
    rows = np.arange(len(cells))
    status, _, n_hard = fastparse.parse_rows(buffer, starts, breaks, rows, 44, False, out, hard)
    assert status == fastparse.PARSED
    left = set(hard[:n_hard, 0].tolist())
    wrong = [
        c
        for i, c in enumerate(cells)
        if i not in left and struct.pack("<d", float(c)) != struct.pack("<d", out[i, 0])
    ]
    long = {
        i for i, c in enumerate(cells) if len(c.split("e")[0].strip("-0").replace(".", "")) > 19
    }
    assert wrong == [] and left <= long


def test_a_process_that_chose_the_compiled_reader_reads_small_files_with_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """After use_compiled_reader (as a worker's warm-up calls it) a small upload goes
    through the compiled parser and reads to the same trajectory, and a small file it
    cannot take still reads line by line with the same error."""
    from pathlib import Path

    sample = (Path(__file__).parents[2] / "fixtures/samples/drawing_sequence.csv").read_bytes()
    bad = b"t,x\n0,1\n0.01,oops\n"
    assert len(sample) < text.FAST_MIN_BYTES
    slow = read_trajectory(sample)
    with pytest.raises(NonNumericError) as slow_error:
        read_trajectory(bad)
    monkeypatch.setattr(text, "_compiled_for_all", False)  # restored after the test
    assert text.use_compiled_reader() >= 0.0
    assert isinstance(decode_text(sample).lines, text.TextLines)
    fast = read_trajectory(sample)
    assert np.array_equal(slow.positions, fast.positions)
    assert np.array_equal(slow.timestamps_ns, fast.timestamps_ns)
    assert slow.warnings == fast.warnings and slow.sample_rate == fast.sample_rate
    with pytest.raises(NonNumericError) as fast_error:
        read_trajectory(bad)
    assert str(fast_error.value) == str(slow_error.value)
