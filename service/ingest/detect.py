"""Tell the format of an upload from its content."""

from __future__ import annotations

import itertools
import re

from service.ingest.errors import UnknownFormatError
from service.ingest.text import DecodedText, decode_text, sniff_delimiter, split_cells

MCAP_MAGIC = b"\x89MCAP0\r\n"

FORMATS = ("mcap", "csv", "optitrack", "vicon", "qualisys", "trc")

_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_VICON_BLOCKS = {"trajectories", "devices", "model outputs", "joints", "segments"}
_QTM_KEYS = {"NO_OF_FRAMES", "NO_OF_MARKERS", "FREQUENCY", "MARKER_NAMES", "FILE_VERSION"}


def detect_format(data: bytes) -> str:
    """Return the format of ``data``: one of :data:`FORMATS`.

    Parameters
    ----------
    data : bytes
        The whole upload. The file name is never used.

    Raises
    ------
    EmptyFileError, EncodingError
        No content, or bytes that are not text.
    UnknownFormatError
        Text that matches no supported layout.
    """
    if data.startswith(MCAP_MAGIC[:5]):
        return "mcap"
    return detect_decoded(decode_text(data))


def detect_decoded(decoded: DecodedText) -> str:
    """The format of decoded text (not MCAP), from its first non-empty lines."""
    # the layouts are told apart by their first lines (at most 50 are looked at)
    lines = list(itertools.islice((ln for ln in decoded.lines if ln.strip()), 60))
    return detect_text_format(lines)


def detect_text_format(lines: list[str]) -> str:
    """Return the format of decoded, non-empty text ``lines``.

    Raises
    ------
    UnknownFormatError
        No layout matches.
    """
    first = lines[0].lstrip("\ufeff")
    head = re.split(r"[,\t;]| {2,}|\s", first.strip(), maxsplit=1)[0].strip('"')
    if head == "Format Version":
        return "optitrack"
    if first.startswith("Format Version,"):
        return "optitrack"
    if head.lower() == "pathfiletype":
        return "trc"
    if head in _QTM_KEYS or any(ln.split("\t", 1)[0] in _QTM_KEYS for ln in lines[:15]):
        return "qualisys"
    if split_cells(first, ",")[0].lower() in _VICON_BLOCKS and len(lines) > 1:
        second = split_cells(lines[1], ",")[0]
        if _NUMBER.match(second):
            return "vicon"
    if _has_numeric_row(lines):
        return "csv"
    raise UnknownFormatError(
        f"unrecognised content: line 1 starts {first[:60]!r}; expected MCAP, CSV/TSV with "
        "numeric rows, OptiTrack Motive CSV, Vicon Nexus CSV, Qualisys TSV or TRC"
    )


def _has_numeric_row(lines: list[str]) -> bool:
    delimiter = sniff_delimiter(lines)
    for line in lines[:50]:
        cells = split_cells(line, delimiter)
        numbers = [c for c in cells if c]
        if numbers and all(_NUMBER.match(c) or _NUMBER.match(c.replace(",", ".")) for c in numbers):
            return True
    return False
