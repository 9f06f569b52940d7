"""Errors raised when a recording cannot be read.

Every error subclasses :class:`IngestError`, itself a :class:`ValueError`, so a caller
can catch one type for "the upload is bad" and still tell the problems apart::

    IngestError (ValueError)
    ├── FileTooLargeError          the upload is over the byte limit
    ├── EmptyFileError             zero bytes, or only whitespace
    ├── UnknownFormatError         content matches no supported format
    ├── EncodingError              text that is not UTF-8 / UTF-16, or binary noise
    ├── TruncatedFileError         the file ends before anything usable was read
    ├── MalformedFileError         a header or structure that does not parse
    ├── NonNumericError            a cell that should be a number is not
    ├── NonFiniteError             NaN or infinity in a time or position
    ├── NonMonotonicTimeError      time goes backwards
    │   └── RepeatedTimeError      every sample has the same time
    ├── RateRequiredError          no time column and no rate given
    ├── TooShortError              fewer samples than can be segmented
    ├── TooLongError               more samples than the limit
    ├── TooManyColumnsError        a line with more cells than the limit
    ├── GapTooLongError            a gap longer than ``max_gap`` (``.gaps``)
    ├── TimeRangeError             the requested time range is invalid or empty
    ├── InvalidOptionError         a read option out of its domain (rate <= 0...)
    ├── NoPoseDataError            no stream carries positions
    │   └── EmptyRecordingError    the recording holds no messages at all
    ├── UndecodableMessageError    messages whose encoding or schema cannot be decoded
    ├── AmbiguousStreamError       several streams and no choice (``.candidates``)
    └── StreamNotFoundError        the chosen stream is not there (``.candidates``)
"""

from __future__ import annotations


class IngestError(ValueError):
    """Base of every error raised while reading a recording."""


class FileTooLargeError(IngestError):
    """The upload is larger than ``ReadOptions.max_bytes``."""


class EmptyFileError(IngestError):
    """The upload holds no bytes, or only whitespace."""


class UnknownFormatError(IngestError):
    """The content matches none of the supported formats."""


class EncodingError(IngestError):
    """The bytes are neither MCAP nor text in a supported encoding."""


class TruncatedFileError(IngestError):
    """The file ends before any usable data could be read."""


class MalformedFileError(IngestError):
    """A header row or record structure does not parse."""


class NonNumericError(IngestError):
    """A cell that must hold a number holds something else."""


class NonFiniteError(IngestError):
    """A time or position is NaN or infinite."""


class NonMonotonicTimeError(IngestError):
    """Sample times decrease."""


class RepeatedTimeError(NonMonotonicTimeError):
    """All sample times are equal, so there is no time axis."""


class RateRequiredError(IngestError):
    """The data has no time column and no ``rate`` was given."""


class TooShortError(IngestError):
    """Fewer samples than the minimum that can be segmented."""


class TooLongError(IngestError):
    """More samples than the maximum this service processes."""


class TooManyColumnsError(IngestError):
    """A line of a text recording has more cells than :data:`~service.ingest.limits.MAX_COLUMNS`."""


class TimeRangeError(IngestError):
    """The requested ``time_range`` is invalid or selects no samples."""


class InvalidOptionError(IngestError):
    """A :class:`ReadOptions` field is outside its domain."""


class NoPoseDataError(IngestError):
    """No stream in the recording carries positions."""


class EmptyRecordingError(NoPoseDataError):
    """The recording holds no messages."""


class UndecodableMessageError(IngestError):
    """Messages whose encoding or schema cannot be decoded."""


class _WithCandidates(IngestError):
    def __init__(self, message: str, candidates: tuple[str, ...]) -> None:
        super().__init__(message)
        self.candidates = candidates

    def __reduce__(self) -> tuple[object, ...]:
        # Keep the extra attribute when the error crosses a process boundary.
        return (type(self), (str(self), self.candidates))


class AmbiguousStreamError(_WithCandidates):
    """Several pose-like streams and no choice; ``candidates`` lists their names."""


class StreamNotFoundError(_WithCandidates):
    """The requested topic, body or column is absent; ``candidates`` lists what exists."""


class GapTooLongError(IngestError):
    """A gap in the data is longer than ``max_gap``.

    Attributes
    ----------
    gaps : list of tuple (float, float)
        ``(t_start, t_end)`` of each long gap, in seconds from the first sample.
    """

    def __init__(self, message: str, gaps: list[tuple[float, float]]) -> None:
        super().__init__(message)
        self.gaps = gaps

    def __reduce__(self) -> tuple[object, ...]:
        return (type(self), (str(self), self.gaps))


__all__ = [
    "AmbiguousStreamError",
    "EmptyFileError",
    "EmptyRecordingError",
    "EncodingError",
    "FileTooLargeError",
    "GapTooLongError",
    "IngestError",
    "InvalidOptionError",
    "MalformedFileError",
    "NoPoseDataError",
    "NonFiniteError",
    "NonMonotonicTimeError",
    "NonNumericError",
    "RateRequiredError",
    "RepeatedTimeError",
    "StreamNotFoundError",
    "TimeRangeError",
    "TooLongError",
    "TooManyColumnsError",
    "TooShortError",
    "TruncatedFileError",
    "UndecodableMessageError",
    "UnknownFormatError",
]
