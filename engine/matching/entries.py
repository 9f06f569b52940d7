"""The memo of stack entries: a library's simulated responses kept between recordings.

A primitive's :class:`~engine.matching.bank_stack.StackEntry` on a grid depends only on
its content and the grid, so a library used for many recordings is simulated once.
"""

from __future__ import annotations

import hashlib

import numpy as np
from numpy.typing import NDArray

from engine.matching import scoring
from engine.matching.bank_stack import StackEntry, stack_entry
from engine.matching.memo import Memo
from engine.matching.response import response_bank
from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]

#: Most primitives whose stack entries are kept between segmentations (about 4-10 MB each
#: on the default 2D grid): a library used for many recordings is simulated once.
ENTRY_CACHE_SIZE = 64
_entries: Memo[StackEntry] = Memo(ENTRY_CACHE_SIZE)


def _entry_key(primitive: Primitive) -> bytes:
    """Digest of what a primitive's responses depend on besides the grid."""
    h = hashlib.blake2b(digest_size=20)
    for a in (primitive.weights, primitive.delta_g, primitive.scaled):
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    params = (primitive.alpha_x, primitive.alpha_z, primitive.beta_z, primitive.n_basis)
    h.update(repr(params).encode())
    return h.digest()


def cached_entry(
    primitive: Primitive,
    taus: FloatArray,
    n_steps: int,
    dt: float,
    phase0: FloatArray,
    *,
    cache: bool = True,
    cover: tuple[float, float] | None = None,
) -> StackEntry:
    """The :class:`~engine.matching.bank_stack.StackEntry` of ``primitive`` on a grid, memoised.

    Keyed by the primitive's content (weights, ``delta_g``, scaling, gains) and the grid,
    so an edited primitive never reuses a stale entry. With ``cache=False`` (a primitive
    learned in this run, unlikely to recur) nothing is kept and the entry has no key, so
    neither its factor tables nor stacks holding it are memoised either. ``cover`` is the
    share of a movement a piece may cover, ``(r_lo, r_hi)`` (default: the scoring's
    ``R_LO``, ``R_HI``).
    """
    # the admissible windows follow the coverage limits (at their current values)
    r_lo, r_hi = (scoring.R_LO, scoring.R_HI) if cover is None else cover
    grid = hashlib.blake2b(digest_size=20)
    for a in (taus, phase0):
        grid.update(np.ascontiguousarray(a, dtype=float).tobytes())
    grid.update(repr((n_steps, float(dt), primitive.alpha_z, primitive.beta_z)).encode())
    grid.update(repr((r_lo, r_hi)).encode())
    key = hashlib.blake2b(_entry_key(primitive) + grid.digest(), digest_size=20).digest()
    if not cache:
        bank = response_bank(primitive, taus, n_steps, dt, phase0)
        return stack_entry(bank, r_lo, r_hi, grid=grid.digest())
    hit = _entries.get(key)
    if hit is not None:
        return hit
    bank = response_bank(primitive, taus, n_steps, dt, phase0)
    entry = stack_entry(bank, r_lo, r_hi, key=key, grid=grid.digest())
    _entries.put(key, entry)
    return entry
