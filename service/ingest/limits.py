"""Limits every reader enforces."""

from __future__ import annotations

#: Fewest samples a stream must have (after resampling) to be segmented.
MIN_SAMPLES: int = 10

#: Most samples a stream may have, before or after resampling.
MAX_SAMPLES: int = 10_000_000

#: Default upper bound on the upload size, in bytes.
DEFAULT_MAX_BYTES: int = 200 * 1024 * 1024

#: Default longest gap, in seconds, that is filled by interpolation.
DEFAULT_MAX_GAP_S: float = 0.1

#: Most messages read from one MCAP file.
MAX_MESSAGES: int = 10_000_000

#: Most cells in one line of a text recording (a wide marker table has a few hundred).
MAX_COLUMNS: int = 10_000

#: Most bytes one MCAP chunk may decompress to (recorders write chunks of 1-8 MiB).
MAX_MCAP_CHUNK_BYTES: int = 64 * 1024 * 1024
