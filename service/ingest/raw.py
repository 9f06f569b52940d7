"""A stream as a reader found it: times and positions before cleaning and resampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RawStream:
    """Samples of one stream exactly as the source holds them.

    Attributes
    ----------
    name : str
        Topic, ``topic:child_frame``, body or marker name.
    times_ns : ndarray of int64, shape (n_samples,)
        Sample times in nanoseconds, possibly unsorted or repeated.
    positions : ndarray of float64, shape (n_samples, n_dof)
        Positions in the source unit; NaN where the source had an empty cell.
    channels : tuple of str, length n_dof
        Channel names.
    source_units : str
        Length unit the source states (``"mm"``, ``"m"``...), ``""`` when none.
    nominal_rate : float or None
        Hz, the rate the file states, if any.
    ordered : bool
        True when the source promises time order (a table): a decrease is an error.
        False for message logs, which are sorted instead.
    lines : ndarray of int64, shape (n_samples,), or None
        1-based line of each sample in a text file, to name it in errors.
    warnings : tuple of str
        Problems met while reading the stream.
    """

    name: str
    times_ns: NDArray[np.int64]
    positions: NDArray[np.float64]
    channels: tuple[str, ...]
    source_units: str = ""
    nominal_rate: float | None = None
    ordered: bool = True
    lines: NDArray[np.int64] | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n_samples(self) -> int:
        return int(self.times_ns.shape[0])

    @property
    def dof(self) -> int:
        return int(self.positions.shape[1])

    def median_rate(self) -> float:
        """Return the nominal rate, else the median rate of distinct times, in Hz (0 if unknown)."""
        if self.nominal_rate:
            return float(self.nominal_rate)
        steps = np.diff(np.unique(self.times_ns))
        if steps.size == 0:
            return 0.0
        return float(1e9 / np.median(steps))
