"""Conversion of times to int64 nanoseconds without overflow."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from service.ingest.errors import MalformedFileError

#: Largest absolute time accepted, in ns (about 146 years), so that differences fit int64.
MAX_ABS_NS: int = 2**62


def to_int_ns(values_ns: NDArray[np.float64], what: str) -> NDArray[np.int64]:
    """Round float nanoseconds to int64, refusing values that do not fit.

    Parameters
    ----------
    values_ns : ndarray of float64, shape (n,)
        Times in nanoseconds, finite.
    what : str
        Name of the source column, used in the error.

    Raises
    ------
    MalformedFileError
        A time beyond :data:`MAX_ABS_NS`.
    """
    bad = ~(np.abs(values_ns) < MAX_ABS_NS)
    if np.any(bad):
        value = values_ns[int(np.argmax(bad))]
        raise MalformedFileError(f"{what} value {value / 1e9:g} s is out of range")
    return np.rint(values_ns).astype(np.int64)
