"""The one in-memory model every reader produces and the engine consumes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Trajectory:
    """A uniformly sampled multi-DOF position stream.

    Attributes
    ----------
    timestamps_ns : ndarray of int64, shape (n_samples,)
        Sample times in nanoseconds (uniform step after resampling).
    positions : ndarray of float64, shape (n_samples, n_dof)
        Positions, in metres where the source states a length unit, else in the source unit.
    channels : tuple of str, length n_dof
        Channel names (``"x"``, ``"y"``, ``"RASI.X"``...).
    source : str
        The topic, body or marker the stream came from.
    units : str
        Unit of ``positions`` after conversion (``"m"`` or the source's own unit, or ``""``).
    source_units : str
        The unit the source stated (``"mm"``, ``"m"``, ``""`` when it stated none).
    sample_rate : float
        Samples per second after resampling.
    missing : ndarray of bool, shape (n_samples,)
        True where the source had no sample (filled by interpolation).
    warnings : tuple of str
        Gaps filled, frames dropped, file truncated, ...
    """

    timestamps_ns: NDArray[np.int64]
    positions: NDArray[np.float64]
    channels: tuple[str, ...]
    source: str
    units: str
    source_units: str
    sample_rate: float
    missing: NDArray[np.bool_]
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n_samples(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_dof(self) -> int:
        return int(self.positions.shape[1])

    @property
    def dt(self) -> float:
        """Sample period in seconds."""
        return 1.0 / self.sample_rate
