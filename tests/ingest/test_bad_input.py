"""Uploads that cannot be read each raise their own IngestError subclass."""

from __future__ import annotations

import io
import struct
import warnings

import numpy as np
import pytest

from service.ingest import (
    EmptyFileError,
    EncodingError,
    FileTooLargeError,
    IngestError,
    InvalidOptionError,
    MalformedFileError,
    ReadOptions,
    TooManyColumnsError,
    TooShortError,
    TruncatedFileError,
    UnknownFormatError,
    detect_format,
    inspect_recording,
    read_trajectory,
)
from service.ingest.limits import MAX_COLUMNS, MAX_MCAP_CHUNK_BYTES
from tests.ingest.recordings import csv_text

MCAP_MAGIC = b"\x89MCAP0\r\n"


@pytest.mark.parametrize("data", [b"", b"   \n\r\n\t  "])
def test_empty_upload_is_refused(data: bytes) -> None:
    """Zero bytes or only whitespace: EmptyFileError."""
    with pytest.raises(EmptyFileError):
        read_trajectory(data)
    with pytest.raises(EmptyFileError):
        inspect_recording(data)


def test_binary_garbage_is_an_encoding_error(rng) -> None:
    """Random bytes are not text."""
    data = rng.integers(0, 256, size=4096, dtype=np.uint8).tobytes()
    with pytest.raises(EncodingError, match="binary"):
        read_trajectory(data)


def test_text_in_no_known_layout_is_an_unknown_format() -> None:
    """Prose is refused, naming the start of line 1."""
    with pytest.raises(UnknownFormatError, match="line 1"):
        detect_format(b"Dear lab,\nplease find attached our data.\n")


def test_upload_over_the_size_limit_is_refused() -> None:
    """More bytes than max_bytes: FileTooLargeError with both numbers."""
    data = csv_text(["t", "x"], np.zeros((20, 2))).encode()
    with pytest.raises(FileTooLargeError, match=f"{len(data)} bytes"):
        read_trajectory(data, ReadOptions(max_bytes=10))


def test_non_utf8_text_is_read_as_windows_1252_with_a_warning() -> None:
    """A Latin-1 header (é) still reads, and the trajectory says how it was decoded."""
    rows = np.column_stack([np.arange(20) / 10, np.arange(20.0)])
    data = csv_text(["t", "épaule"], rows).encode("latin-1")
    traj = read_trajectory(data)
    assert traj.channels == ("épaule",)
    assert any("Windows-1252" in w for w in traj.warnings)


def test_single_header_and_row_is_too_short() -> None:
    """A header plus one row cannot be segmented."""
    with pytest.raises(TooShortError):
        read_trajectory(b"t,x\n0,1\n")


def test_truncated_mcap_with_nothing_usable_is_refused() -> None:
    """The MCAP magic and a few bytes: TruncatedFileError."""
    with pytest.raises(TruncatedFileError):
        read_trajectory(b"\x89MCAP0\r\n\x01\x02")


def test_trc_with_too_few_header_lines_is_malformed() -> None:
    """A TRC header cut short is refused as malformed."""
    with pytest.raises(MalformedFileError):
        read_trajectory(b"PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\n")


@pytest.mark.parametrize(
    "options",
    [
        ReadOptions(rate=0.0),
        ReadOptions(rate=float("nan")),
        ReadOptions(rate=float("inf")),
        ReadOptions(max_gap=-1.0),
    ],
)
def test_options_out_of_their_domain_are_refused(options: ReadOptions) -> None:
    """rate <= 0, NaN rate or a negative max_gap: InvalidOptionError."""
    data = csv_text(["t", "x"], np.column_stack([np.arange(20) / 10, np.arange(20.0)])).encode()
    with pytest.raises(InvalidOptionError):
        read_trajectory(data, options)


def test_time_beyond_the_int64_range_is_refused() -> None:
    """A time of 1e12 s cannot be held in int64 nanoseconds: an IngestError, no overflow."""
    rows = np.column_stack([np.arange(20) * 1e11, np.arange(20.0)])
    with pytest.raises(MalformedFileError, match="out of range"):
        read_trajectory(csv_text(["t", "x"], rows).encode())


@pytest.mark.parametrize("rate", [1e-300, 1e-308])
def test_a_rate_too_low_for_the_timebase_is_refused_without_overflow(rate: float) -> None:
    """No time column and a rate whose sample period overflows: an IngestError naming the
    time range, and no RuntimeWarning on the way."""
    data = csv_text(["x", "y"], np.column_stack([np.arange(20.0), np.arange(20.0)])).encode()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MalformedFileError, match="out of the time range"):
            read_trajectory(data, ReadOptions(rate=rate))


def test_every_refusal_is_a_value_error() -> None:
    """Callers may catch ValueError for any bad upload."""
    with pytest.raises(ValueError):
        read_trajectory(b"\x00\x01\x02")
    assert issubclass(EncodingError, IngestError)


def _record(opcode: int, body: bytes) -> bytes:
    """One MCAP record: opcode, little-endian length, body."""
    return bytes([opcode]) + struct.pack("<Q", len(body)) + body


def _first_record(data: bytes, opcode: int) -> int:
    """Offset of the first top-level record with ``opcode``, walking the record lengths."""
    at = len(MCAP_MAGIC)
    while data[at] != opcode:
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    return at


def _chunked_mcap(compression: str) -> bytes:
    """An MCAP of 50 JSON x/y/z messages in one chunk compressed with ``compression``."""
    from mcap.writer import CompressionType, Writer

    buffer = io.BytesIO()
    writer = Writer(buffer, compression=CompressionType[compression.upper() or "NONE"])
    writer.start("", "dmpseg tests")
    schema = writer.register_schema("Hand", "jsonschema", b"{}")
    channel = writer.register_channel("hand", "json", schema)
    for i in range(50):
        stamp = i * 10_000_000
        writer.add_message(channel, stamp, b'{"x": 0, "y": 0, "z": 0}', stamp)
    writer.finish()
    return buffer.getvalue()


def test_a_line_with_a_million_cells_is_refused_before_splitting() -> None:
    """A million columns: TooManyColumnsError naming the line, without parsing the cells."""
    row = ",".join(["0"] * 1_000_000)
    data = ("\n".join(f"{k / 100}," + row for k in range(5)) + "\n").encode()
    with pytest.raises(TooManyColumnsError, match=f"line 1 has 1000001 cells.*{MAX_COLUMNS}"):
        inspect_recording(data)


def test_a_table_at_the_column_limit_still_reads() -> None:
    """MAX_COLUMNS cells per line are accepted."""
    rows = np.column_stack([np.arange(20) / 100, np.zeros((20, MAX_COLUMNS - 1))])
    data = csv_text(["t", *[f"m{i}" for i in range(MAX_COLUMNS - 1)]], rows).encode()
    assert inspect_recording(data).streams[0].dof == MAX_COLUMNS - 1


def test_mcap_record_declaring_more_than_the_file_is_refused() -> None:
    """A record length of 2**62 bytes is refused from its header, never allocated."""
    header = _record(0x01, struct.pack("<I", 0) + struct.pack("<I", 1) + b"x")
    data = MCAP_MAGIC + header + bytes([0x05]) + struct.pack("<Q", 2**62) + bytes(64)
    with pytest.raises(TruncatedFileError, match="RecordLengthLimitExceeded"):
        inspect_recording(data)


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_mcap_chunk_declaring_a_huge_uncompressed_size_is_malformed(compression: str) -> None:
    """A chunk claiming 1 TiB uncompressed is refused before it is decompressed."""
    data = bytearray(_chunked_mcap(compression))
    assert inspect_recording(bytes(data)).streams[0].n_samples == 50
    size_field = _first_record(bytes(data), 0x06) + 9 + 16  # opcode, length, start, end
    data[size_field : size_field + 8] = struct.pack("<Q", 2**40)
    with pytest.raises(
        MalformedFileError, match=f"chunk declares .* limit is {MAX_MCAP_CHUNK_BYTES}"
    ):
        inspect_recording(bytes(data))
