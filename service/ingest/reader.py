"""Entry points: detect the format, read every stream, choose one, build trajectories."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from service.ingest.build import build_trajectories
from service.ingest.csv_generic import read_generic_csv
from service.ingest.detect import MCAP_MAGIC, detect_decoded, detect_format, detect_text_format
from service.ingest.errors import (
    EmptyFileError,
    FileTooLargeError,
    InvalidOptionError,
    RateRequiredError,
)
from service.ingest.mcap_reader import read_mcap
from service.ingest.mcap_select import select_mcap_stream
from service.ingest.model import Trajectory
from service.ingest.options import ReadOptions, RecordingInfo
from service.ingest.optitrack import read_optitrack
from service.ingest.qualisys import read_qualisys
from service.ingest.table import Table, select_from_table
from service.ingest.text import DecodedText, decode_text
from service.ingest.trc import read_trc
from service.ingest.vicon import read_vicon

TableReader = Callable[[list[str], ReadOptions], Table]

#: The options used when a caller passes none (frozen, so safe to share).
DEFAULT_OPTIONS = ReadOptions()

TABLE_READERS: dict[str, TableReader] = {
    "csv": read_generic_csv,
    "optitrack": read_optitrack,
    "vicon": read_vicon,
    "qualisys": read_qualisys,
    "trc": read_trc,
}


def read_trajectories(
    data: bytes, options: ReadOptions = DEFAULT_OPTIONS
) -> tuple[Trajectory, ...]:
    """Read one stream of ``data`` as uniformly sampled trajectories.

    Parameters
    ----------
    data : bytes
        The whole upload (MCAP, CSV, TSV or TRC; detected from content).
    options : ReadOptions
        Stream choice, rate, time range and gap handling.

    Returns
    -------
    tuple of Trajectory
        One trajectory, or one per gap-free piece when ``options.split``.

    Raises
    ------
    IngestError
        A subclass naming the problem and where it is.
    """
    _check_options(data, options)
    fmt, decoded = _detect(data)
    if decoded is None:
        contents = read_mcap(data)
        raw = select_mcap_stream(contents, options)
        raw = dataclasses.replace(raw, warnings=contents.warnings + raw.warnings)
    else:
        raw = select_from_table(_read_table(decoded, fmt, options), options)
        del decoded  # the lines of a big file are not needed past here
    # the table (and its stream) are dropped here: a trajectory may keep their array
    return tuple(build_trajectories(raw, options, owned=True))


def read_trajectory(data: bytes, options: ReadOptions = DEFAULT_OPTIONS) -> Trajectory:
    """Read one stream of ``data`` as one uniformly sampled trajectory.

    With ``options.split`` and several pieces, the longest piece is returned and a
    warning names the others; use :func:`read_trajectories` to get them all.

    Raises
    ------
    IngestError
        A subclass naming the problem and where it is; :class:`AmbiguousStreamError`
        when several streams qualify and ``options`` chooses none.
    """
    pieces = read_trajectories(data, options)
    if len(pieces) == 1:
        return pieces[0]
    longest = max(pieces, key=lambda t: t.n_samples)
    note = f"split into {len(pieces)} pieces at long gaps; returned the longest"
    return dataclasses.replace(longest, warnings=(*longest.warnings, note))


def inspect_recording(data: bytes, options: ReadOptions = DEFAULT_OPTIONS) -> RecordingInfo:
    """List every pose-like stream of ``data`` without choosing one.

    Raises
    ------
    IngestError
        The file cannot be read at all.
    """
    _check_options(data, options)
    fmt, decoded = _detect(data)
    if decoded is None:
        contents = read_mcap(data)
        return RecordingInfo(fmt, contents.stream_infos(), contents.warnings)
    try:
        table = _read_table(decoded, fmt, options)
    except RateRequiredError as exc:
        table = _read_table(decoded, fmt, dataclasses.replace(options, rate=1.0))
        infos = tuple(dataclasses.replace(s, sample_rate=0.0) for s in table.stream_infos())
        return RecordingInfo(fmt, infos, (*table.warnings, str(exc)))
    return RecordingInfo(fmt, table.stream_infos(), table.warnings)


def _check_options(data: bytes, options: ReadOptions) -> None:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise InvalidOptionError(f"data must be bytes, got {type(data).__name__}")
    if len(data) > options.max_bytes:
        raise FileTooLargeError(
            f"the file is {len(data)} bytes; the limit is {options.max_bytes} bytes"
        )
    if len(data) == 0:
        raise EmptyFileError("the file is empty (0 bytes)")
    if not options.max_gap >= 0:
        raise InvalidOptionError(f"max_gap must be >= 0 seconds, got {options.max_gap}")
    if options.rate is not None and not (0 < options.rate < float("inf")):
        raise InvalidOptionError(f"rate must be a positive number of Hz, got {options.rate}")


def _detect(data: bytes) -> tuple[str, DecodedText | None]:
    """The format, and the decoded text unless it is MCAP (text is decoded once)."""
    if data.startswith(MCAP_MAGIC[:5]):  # as detect_format tells MCAP
        return "mcap", None
    decoded = decode_text(bytes(data))
    return detect_decoded(decoded), decoded


def _read_table(decoded: DecodedText, fmt: str, options: ReadOptions) -> Table:
    lines = decoded.lines
    if lines and lines[0].startswith("\ufeff"):  # only in text decoded line by line
        lines = [lines[0].lstrip("\ufeff"), *lines[1:]]
    table = TABLE_READERS[fmt](lines, options)
    if decoded.warnings:
        table = dataclasses.replace(table, warnings=decoded.warnings + table.warnings)
    return table


__all__ = [
    "detect_format",
    "detect_text_format",
    "inspect_recording",
    "read_trajectories",
    "read_trajectory",
]
