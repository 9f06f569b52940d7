"""What a caller asks of a reader, and what an inspection reports."""

from __future__ import annotations

from dataclasses import dataclass

from service.ingest.limits import DEFAULT_MAX_BYTES, DEFAULT_MAX_GAP_S


@dataclass(frozen=True)
class ReadOptions:
    """Choices a client makes when reading a recording.

    Attributes
    ----------
    topic : str or None
        MCAP topic (or JSON / ROS stream name such as ``"/tf:base_link"``) to read.
    body : str or None
        Rigid body, marker or TF child frame name.
    columns : tuple of str or None
        Explicit channel columns of a CSV (header names, or 0-based indices as text).
    rate : float or None
        Hz. Resample to this rate; also the sample rate of a CSV without time column.
    time_range : tuple (float, float) or None
        Seconds from the first sample, inclusive at both ends.
    max_gap : float
        Seconds. Gaps up to this long are filled by linear interpolation; longer
        ones raise :class:`~service.ingest.errors.GapTooLongError` unless ``split``.
    split : bool
        Split at long gaps instead of refusing them.
    max_bytes : int
        Largest upload accepted, in bytes.
    """

    topic: str | None = None
    body: str | None = None
    columns: tuple[str, ...] | None = None
    rate: float | None = None
    time_range: tuple[float, float] | None = None
    max_gap: float = DEFAULT_MAX_GAP_S
    split: bool = False
    max_bytes: int = DEFAULT_MAX_BYTES


@dataclass(frozen=True)
class StreamInfo:
    """One pose-like stream found in a recording (before resampling).

    Attributes
    ----------
    name : str
        Name to pass as ``ReadOptions.topic`` (MCAP) or ``ReadOptions.body`` (CSV).
    dof : int
        Number of position channels.
    n_samples : int
        Samples in the source.
    sample_rate : float
        Source rate in Hz (stated by the file, else the median rate; 0 if unknown).
    units : str
        Unit the source states for positions (``""`` when none).
    channels : tuple of str
        Channel names, length ``dof``.
    """

    name: str
    dof: int
    n_samples: int
    sample_rate: float
    units: str
    channels: tuple[str, ...]


@dataclass(frozen=True)
class RecordingInfo:
    """Everything :func:`~service.ingest.inspect_recording` found.

    Attributes
    ----------
    format : str
        One of ``"mcap"``, ``"csv"``, ``"optitrack"``, ``"vicon"``, ``"qualisys"``, ``"trc"``.
    streams : tuple of StreamInfo
        Every pose-like stream.
    warnings : tuple of str
        Problems noticed while reading (truncation, undecodable topics...).
    """

    format: str
    streams: tuple[StreamInfo, ...]
    warnings: tuple[str, ...] = ()
