"""The public API of service.ingest is locked, and its errors behave as documented."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import pytest

import service.ingest as ingest
from service.ingest import errors

EXPECTED = {
    "DEFAULT_MAX_BYTES", "FORMATS", "MAX_SAMPLES", "MIN_SAMPLES",
    "AmbiguousStreamError", "EmptyFileError", "EmptyRecordingError", "EncodingError",
    "FileTooLargeError", "GapTooLongError", "IngestError", "InvalidOptionError",
    "MalformedFileError", "NoPoseDataError", "NonFiniteError", "NonMonotonicTimeError",
    "NonNumericError", "RateRequiredError", "ReadOptions", "RecordingInfo", "RepeatedTimeError",
    "StreamInfo", "StreamNotFoundError", "TimeRangeError", "TooLongError", "TooManyColumnsError",
    "TooShortError", "Trajectory", "TruncatedFileError", "UndecodableMessageError",
    "UnknownFormatError", "detect_format", "inspect_recording", "read_trajectories",
    "read_trajectory",
}  # fmt: skip


def test_all_lists_exactly_the_public_names() -> None:
    """__all__ is the agreed API and every name in it exists."""
    assert set(ingest.__all__) == EXPECTED
    for name in ingest.__all__:
        assert hasattr(ingest, name), name


def test_read_options_defaults_match_the_contract() -> None:
    """ReadOptions defaults: no choice, 0.1 s max gap, no split, 200 MiB."""
    options = ingest.ReadOptions()
    assert options.topic is None and options.body is None and options.columns is None
    assert options.rate is None and options.time_range is None
    assert options.max_gap == 0.1 and options.split is False
    assert options.max_bytes == 200 * 1024 * 1024


@pytest.mark.parametrize("name", errors.__all__)
def test_every_error_is_an_ingest_value_error(name: str) -> None:
    """Each error class subclasses IngestError, itself a ValueError."""
    cls = getattr(errors, name)
    assert issubclass(cls, ingest.IngestError)
    assert issubclass(cls, ValueError)


def test_errors_keep_their_attributes_across_pickling() -> None:
    """candidates and gaps survive a process boundary (the service uses a process pool)."""
    amb = pickle.loads(pickle.dumps(ingest.AmbiguousStreamError("two", ("a", "b"))))
    gap = pickle.loads(pickle.dumps(ingest.GapTooLongError("gap", [(1.0, 2.0)])))
    assert amb.candidates == ("a", "b") and str(amb) == "two"
    assert gap.gaps == [(1.0, 2.0)] and str(gap) == "gap"


def test_ingest_does_not_import_web_frameworks() -> None:
    """Importing service.ingest pulls in neither fastapi nor starlette."""
    root = Path(__file__).resolve().parents[2]
    code = (
        "import sys, service.ingest; print(any(m in sys.modules for m in ('fastapi','starlette')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"
