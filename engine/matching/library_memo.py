"""The library part of a :class:`~engine.matching.matcher.LibraryMatcher`, kept between runs.

Adding a library to a matcher (its priors, row costs, calibrations, stack entries and
the stack with its factor tables) depends on the primitives and the matcher's grid, not
on the recording; the tables themselves are memoised by content
(:mod:`engine.matching.entries`, :mod:`engine.matching.bank_stack`), but finding them
again (digests of every primitive and grid, one append per primitive) took ~3 ms of a
~35 ms 2D segmentation with the ten drawing primitives. :func:`restore` gives a fresh
matcher the state that :func:`keep` recorded after the same primitive objects were
added on the same grid, under the same constants.

Primitives are matched by identity (held weakly: a library no longer used is forgotten
with it); a :class:`~engine.primitives.primitive.Primitive` is a frozen record. Each
matcher gets its own copy of the kept stacks (:meth:`BankStack.copy`: the lists of
parts copied, the arrays shared), taken before any was stacked, so a record holds the
primitives' tables as the entry and factor memos do, never a stacked library of its own
(those stay in :data:`engine.matching.bank_stack.STACK_CACHE_SIZE`). Libraries with a
rhythmic primitive are not kept (a rhythmic stack holds the sums of the recording it
last fitted).
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine.matching import prior_memo, scoring
from engine.matching.memo import Memo
from engine.primitives.primitive import Primitive

#: A :class:`~engine.matching.matcher.LibraryMatcher` (not imported: the matcher imports
#: this module).
Matcher = Any

#: Libraries (on a grid) kept, as many as the stacked libraries of
#: :data:`engine.matching.bank_stack.STACK_CACHE_SIZE`.
LIBRARY_CACHE_SIZE = 2


@dataclass(frozen=True)
class _Record:
    """A matcher's library state right after its library was added."""

    primitives: tuple[weakref.ref[Primitive], ...]
    priors: tuple[Any, ...]
    row_costs: tuple[np.ndarray, ...]
    offsets: tuple[tuple[np.ndarray, np.ndarray], ...]
    calibration: np.ndarray
    stacks: tuple[Any, ...]
    where: tuple[tuple[int, int], ...]


_records: Memo[_Record] = Memo(LIBRARY_CACHE_SIZE)
_lock = threading.Lock()


def _key(matcher: Matcher, primitives: Sequence[Primitive]) -> bytes:
    """Digest of the primitives' identities, the matcher's grid and the constants in force."""
    h = hashlib.blake2b(digest_size=20)
    h.update(np.array([id(p) for p in primitives], dtype=np.uint64).tobytes())
    h.update(np.ascontiguousarray(matcher._row_taus, dtype=float).tobytes())
    h.update(np.ascontiguousarray(matcher._row_phase0, dtype=float).tobytes())
    h.update(scoring.model_constants().tobytes())
    grid = (matcher.max_len, matcher.rhythmic_len, float(matcher.dt), matcher.learned_noise)
    h.update(repr((grid, matcher.use_priors, scoring.R_LO, scoring.R_HI, matcher.cover)).encode())
    h.update(repr(prior_memo.constants_now()).encode())
    return h.digest()


def _keepable(primitives: Sequence[Primitive]) -> bool:
    """Whether a library may be kept: not empty, no rhythmic primitive."""
    return bool(primitives) and not any(p.rhythmic for p in primitives)


def restore(matcher: Matcher, primitives: Sequence[Primitive]) -> bool:
    """Give the empty ``matcher`` the kept state of ``primitives`` on its grid, if any.

    Returns whether it did (else nothing changed).
    """
    if matcher.primitives or not _keepable(primitives):
        return False
    record = _records.get(_key(matcher, primitives))
    if record is None:
        return False
    if any(r() is not p for r, p in zip(record.primitives, primitives, strict=True)):
        return False  # an id reused by another object
    matcher._priors = list(record.priors)
    matcher._row_costs = list(record.row_costs)
    matcher._offsets = list(record.offsets)
    matcher._calibration = record.calibration
    matcher._stacks = [stack.copy() for stack in record.stacks]
    matcher._where = list(record.where)
    matcher.primitives = list(primitives)
    return True


def keep(matcher: Matcher, primitives: Sequence[Primitive]) -> None:
    """Record ``matcher``'s state, just after ``primitives`` were added to it empty."""
    if not _keepable(primitives) or matcher._learned or matcher._rhythmic:
        return
    record = _Record(
        primitives=tuple(weakref.ref(p) for p in primitives),
        priors=tuple(matcher._priors),
        row_costs=tuple(matcher._row_costs),
        offsets=tuple(matcher._offsets),
        calibration=matcher._calibration,
        stacks=tuple(stack.copy() for stack in matcher._stacks),
        where=tuple(matcher._where),
    )
    with _lock:
        _records.put(_key(matcher, primitives), record)


def clear() -> None:
    """Forget every kept library (for benchmarks of a cold engine)."""
    _records.clear()
