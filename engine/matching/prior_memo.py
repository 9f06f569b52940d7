"""The match priors of the primitives in use, each computed once.

:func:`engine.matching.priors.match_prior` takes ~0.2 ms (a dozen numpy reductions over a
few demonstrations), and a segmentation asks for it twice per primitive (the window of
the run, the matcher), for every recording, though it depends on the primitive and the
priors' constants only. :func:`cached_prior` keeps it per primitive object (weakly: a
primitive no longer used is forgotten with it) together with the constants it was
computed under, so a changed constant is never served a stale prior. A
:class:`~engine.primitives.primitive.Primitive` is a frozen record: the engine never
changes its arrays in place, and a changed primitive is a new object.
"""

from __future__ import annotations

import threading
import weakref

from engine.matching import priors
from engine.matching.priors import MatchPrior
from engine.primitives.primitive import Primitive

_memo: weakref.WeakKeyDictionary[Primitive, tuple[tuple, MatchPrior]] = weakref.WeakKeyDictionary()
_lock = threading.Lock()


#: The numeric module constants of :mod:`engine.matching.priors` (their names, upper case).
_CONSTANTS = tuple(
    name
    for name, value in vars(priors).items()
    if name.isupper() and isinstance(value, int | float)
)


def constants_now() -> tuple:
    """The current values of the priors' constants."""
    return tuple(getattr(priors, name) for name in _CONSTANTS)


def cached_prior(primitive: Primitive) -> MatchPrior:
    """:func:`~engine.matching.priors.match_prior` of ``primitive``, computed once per
    primitive object and value of the priors' constants."""
    constants = constants_now()
    with _lock:
        hit = _memo.get(primitive)
    if hit is not None and hit[0] == constants:
        return hit[1]
    prior = priors.match_prior(primitive)
    with _lock:
        _memo[primitive] = (constants, prior)
    return prior


def clear() -> None:
    """Forget every prior (for benchmarks of a cold engine)."""
    with _lock:
        _memo.clear()
