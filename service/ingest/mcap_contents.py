"""Streams gathered from an MCAP file, before resampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from service.ingest.options import StreamInfo
from service.ingest.raw import RawStream


@dataclass
class StreamSamples:
    """Growing lists of the samples of one stream (``topic`` or ``topic:child_frame``)."""

    name: str
    channels: tuple[str, ...]
    units: str
    stamps: list[int | None] = field(default_factory=list)
    log_times: list[int] = field(default_factory=list)
    values: list[tuple[float, ...]] = field(default_factory=list)

    def add(self, stamp_ns: int | None, log_time_ns: int, values: tuple[float, ...]) -> None:
        """Append one sample (position in the message unit)."""
        self.stamps.append(stamp_ns)
        self.log_times.append(log_time_ns)
        self.values.append(values)

    def times(self) -> tuple[np.ndarray, str | None]:
        """Return int64 times (ns): the message stamps when all have one, else log times."""
        missing = sum(1 for s in self.stamps if s is None)
        if missing == 0:
            return np.asarray(self.stamps, dtype=np.int64), None
        note = None
        if missing < len(self.stamps):
            note = (
                f"{self.name}: {missing} of {len(self.stamps)} messages have no stamp; "
                "log time used for all"
            )
        return np.asarray(self.log_times, dtype=np.int64), note

    def to_raw(self, warnings: tuple[str, ...] = ()) -> RawStream:
        """Return the samples as an unordered :class:`RawStream`."""
        times, note = self.times()
        positions = np.asarray(self.values, dtype=np.float64).reshape(len(self.values), -1)
        return RawStream(
            name=self.name,
            times_ns=times,
            positions=positions,
            channels=self.channels,
            source_units=self.units,
            ordered=False,
            warnings=warnings + ((note,) if note else ()),
        )

    def info(self) -> StreamInfo:
        """Describe the stream as a :class:`StreamInfo` (rate from the median step)."""
        times, _ = self.times()
        steps = np.diff(np.unique(times))
        rate = float(1e9 / np.median(steps)) if steps.size else 0.0
        return StreamInfo(
            name=self.name,
            dof=len(self.channels),
            n_samples=len(self.values),
            sample_rate=rate,
            units=self.units,
            channels=self.channels,
        )


@dataclass(frozen=True)
class McapContents:
    """Every pose-like stream of an MCAP file.

    Attributes
    ----------
    streams : tuple of StreamSamples
    warnings : tuple of str
        Truncation, undecodable topics...
    """

    streams: tuple[StreamSamples, ...]
    warnings: tuple[str, ...]

    def stream_infos(self) -> tuple[StreamInfo, ...]:
        """Describe every stream."""
        return tuple(s.info() for s in self.streams)
