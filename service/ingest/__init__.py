"""Read motion-capture recordings (MCAP, CSV, TSV, TRC) into one :class:`Trajectory` model.

Public API::

    detect_format(data) -> str
    inspect_recording(data, options=ReadOptions()) -> RecordingInfo
    read_trajectory(data, options=ReadOptions()) -> Trajectory
    read_trajectories(data, options=ReadOptions()) -> tuple[Trajectory, ...]

Every failure raises a subclass of :class:`IngestError` (a :class:`ValueError`).
"""

from service.ingest.detect import FORMATS, detect_format
from service.ingest.errors import (
    AmbiguousStreamError,
    EmptyFileError,
    EmptyRecordingError,
    EncodingError,
    FileTooLargeError,
    GapTooLongError,
    IngestError,
    InvalidOptionError,
    MalformedFileError,
    NonFiniteError,
    NonMonotonicTimeError,
    NonNumericError,
    NoPoseDataError,
    RateRequiredError,
    RepeatedTimeError,
    StreamNotFoundError,
    TimeRangeError,
    TooLongError,
    TooManyColumnsError,
    TooShortError,
    TruncatedFileError,
    UndecodableMessageError,
    UnknownFormatError,
)
from service.ingest.limits import DEFAULT_MAX_BYTES, MAX_SAMPLES, MIN_SAMPLES
from service.ingest.model import Trajectory
from service.ingest.options import ReadOptions, RecordingInfo, StreamInfo
from service.ingest.reader import inspect_recording, read_trajectories, read_trajectory

__all__ = [
    "DEFAULT_MAX_BYTES",
    "FORMATS",
    "MAX_SAMPLES",
    "MIN_SAMPLES",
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
    "ReadOptions",
    "RecordingInfo",
    "RepeatedTimeError",
    "StreamInfo",
    "StreamNotFoundError",
    "TimeRangeError",
    "TooLongError",
    "TooManyColumnsError",
    "TooShortError",
    "Trajectory",
    "TruncatedFileError",
    "UndecodableMessageError",
    "UnknownFormatError",
    "detect_format",
    "inspect_recording",
    "read_trajectories",
    "read_trajectory",
]
