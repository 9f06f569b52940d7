"""The options of a job as plain data: reader fields and the segment window, validated.

The API, the command line and the stored job share these: a field given by a client is
checked here and named in the error (:class:`OptionError`), and a field not given is
left out, so the defaults of the readers and of the engine apply and a request that does
not use a field keeps the idempotency fingerprint it had before the field existed.
"""

from __future__ import annotations

import math
from typing import Any

#: Reader fields that choose what is read (a stored choice is re-checked when they change).
READER_CHOICES = ("topic", "body", "columns", "max_gap", "split", "time_range")
#: Every reader field a job stores.
READER_FIELDS = ("topic", "body", "columns", "rate", *READER_CHOICES[3:])
#: Longest ``max_gap`` or window bound accepted, in seconds (a day).
MAX_SECONDS = 86_400.0


class OptionError(ValueError):
    """A field outside its domain.

    Attributes
    ----------
    field : str
        The field's name as the client sent it (``time_range``, ``max_duration``...).
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def parse_columns(columns: str | None) -> list[str] | None:
    """``"x, y"`` -> ``["x", "y"]``; ``None`` or blank -> ``None``."""
    if columns is None or not columns.strip():
        return None
    return [c.strip() for c in columns.split(",") if c.strip()]


def parse_time_range(text: str | None) -> list[float] | None:
    """``"2.5,10"`` -> ``[2.5, 10.0]`` (seconds from the first sample); blank -> ``None``.

    Raises
    ------
    OptionError
        Not two finite numbers ``start,end`` with ``0 <= start < end``.
    """
    if text is None or not text.strip():
        return None
    cells = [c.strip() for c in text.split(",")]
    try:
        start, end = (float(c) for c in cells)
    except ValueError:
        raise OptionError(
            "time_range", f"give two numbers of seconds 'start,end', got {text[:40]!r}"
        ) from None
    if not (math.isfinite(start) and math.isfinite(end) and 0 <= start < end):
        raise OptionError(
            "time_range", f"need finite seconds with 0 <= start < end, got {start:g},{end:g}"
        )
    return [start, end]


def check_seconds(field: str, value: float | None, *, allow_zero: bool) -> float | None:
    """``value`` if it is a finite number of seconds in range (``None`` passes)."""
    if value is None:
        return None
    low_ok = value >= 0 if allow_zero else value > 0
    if not (math.isfinite(value) and low_ok and value <= MAX_SECONDS):
        bound = ">= 0" if allow_zero else "> 0"
        raise OptionError(field, f"must be a number of seconds {bound} and <= {MAX_SECONDS:g}")
    return float(value)


def reader_options(
    *,
    topic: str | None = None,
    body: str | None = None,
    columns: str | None = None,
    rate: float | None = None,
    max_gap: float | None = None,
    split: bool | None = None,
    time_range: str | None = None,
) -> dict[str, Any]:
    """The reader fields as stored with a job: only the gap and range fields given.

    Raises
    ------
    OptionError
        Naming the first bad field.
    """
    if rate is not None and not (math.isfinite(rate) and 0 < rate <= 100_000):
        raise OptionError("rate", "must be a number of Hz > 0 and <= 100000")
    fields: dict[str, Any] = {
        "topic": topic or None,
        "body": body or None,
        "columns": parse_columns(columns),
        "rate": rate,
    }
    gap = check_seconds("max_gap", max_gap, allow_zero=True)
    if gap is not None:
        fields["max_gap"] = gap
    if split:
        fields["split"] = True
    window = parse_time_range(time_range)
    if window is not None:
        fields["time_range"] = window
    return fields


def segment_window(min_duration: float | None, max_duration: float | None) -> dict[str, float]:
    """``min_duration`` / ``max_duration`` as given (seconds, > 0, min < max); absent ones left out.

    Raises
    ------
    OptionError
        Naming the bad field.
    """
    low = check_seconds("min_duration", min_duration, allow_zero=False)
    high = check_seconds("max_duration", max_duration, allow_zero=False)
    if low is not None and high is not None and not low < high:
        raise OptionError(
            "max_duration", f"must be greater than min_duration ({low:g} s), got {high:g} s"
        )
    window = {}
    if low is not None:
        window["min_duration"] = low
    if high is not None:
        window["max_duration"] = high
    return window


def confidence_option(min_confidence: float | None) -> dict[str, float]:
    """``{"min_confidence": value}`` for a value in [0, 1]; ``{}`` when not given.

    Raises
    ------
    OptionError
        Naming ``min_confidence``.
    """
    if min_confidence is None:
        return {}
    if not (math.isfinite(min_confidence) and 0.0 <= min_confidence <= 1.0):
        raise OptionError(
            "min_confidence", f"must be a probability in [0, 1], got {min_confidence:g}"
        )
    return {"min_confidence": float(min_confidence)}


def stored_reader(reader: dict[str, Any], stored: dict[str, Any]) -> dict[str, Any]:
    """The reader fields of a job on a stored recording: the request's, else the upload's."""
    keys = [k for k in READER_FIELDS if k in reader or k in stored]
    merged = {k: reader.get(k) if reader.get(k) is not None else stored.get(k) for k in keys}
    return {k: v for k, v in merged.items() if v is not None or k in READER_FIELDS[:4]}
