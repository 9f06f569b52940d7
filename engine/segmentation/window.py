"""The window of segment durations and the time scale of the candidate cuts.

The paper considers pieces of 0.3-3 s, "inspired by the fact that most human movement
durations are in the range of 0.3 to 3 seconds". A library says more: each primitive
keeps the durations it was demonstrated with (:class:`engine.Demonstrations`), and its
duration prior (:mod:`engine.matching.priors`) bounds the durations it may be fitted at.
The window of a run is the union of those bounds, so a library of 4 s movements is
segmented at its own scale and a long phase is not chopped into 3 s pieces; the search's
cost stays linear in the window (every start is scored against the ends inside it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from engine.errors import EngineError
from engine.matching.prior_memo import cached_prior
from engine.matching.rhythmic import MIN_CYCLES
from engine.matching.scoring import R_HI, R_LO
from engine.primitives.primitive import Primitive
from engine.segmentation.result import DEFAULT_WINDOW, SegmentOptions

#: Shortest piece, as a share of the shortest duration a primitive may be fitted at: a
#: co-articulated piece starts part-way into its movement and covers less of it.
SHORT_SHARE = 0.6
#: A rhythmic primitive explains pieces up to this multiple of its longest demonstration
#: ...
RHYTHMIC_SHOWN = 1.5
#: ... and of at most this many of its longest periods.
RHYTHMIC_CYCLES = 8.0
#: Time scale of the candidate filters: at least this many seconds ...
MIN_SMOOTHING = 0.07
#: ... and at least this share of the shortest mean primitive duration.
SMOOTHING_SHARE = 0.05


@dataclass(frozen=True)
class Window:
    """Segment durations of a run, in seconds.

    ``shortest .. longest`` bound every piece; discrete primitives explain pieces of at
    most ``discrete`` (their own duration ranges), rhythmic ones pieces up to ``longest``.
    ``durations`` is the union of the discrete primitives' duration ranges (the movement
    durations the matcher builds rows for; ``None``: every duration the window allows).
    """

    shortest: float
    longest: float
    discrete: float
    durations: tuple[float, float] | None = None


def _rhythmic_longest(primitive: Primitive) -> float:
    """Longest piece (s) a rhythmic primitive explains: its longest demonstration, widened."""
    _, period = cached_prior(primitive).duration_range()
    demos = primitive.demonstrations
    shown = (
        float(np.max(demos.durations * np.maximum(demos.repetitions[: demos.durations.size], 1)))
        if demos is not None and demos.repetitions.size >= demos.durations.size
        else RHYTHMIC_CYCLES * primitive.duration
    )
    return min(RHYTHMIC_SHOWN * shown, RHYTHMIC_CYCLES * period)


def segment_window(library: Sequence[Primitive], options: SegmentOptions) -> Window:
    """The segment durations of a run: the options' bounds, else the library's.

    Raises
    ------
    EngineError
        If the options' bounds leave no window.
    """
    lo, hi = DEFAULT_WINDOW
    discrete = [p for p in library if not p.rhythmic]
    rhythmic = [p for p in library if p.rhythmic]
    d_hi = hi
    durations = None
    if discrete:
        ranges = [cached_prior(p).duration_range() for p in discrete]
        durations = (min(r[0] for r in ranges), max(r[1] for r in ranges))
        lo = durations[0] * SHORT_SHARE
        d_hi = hi = durations[1] * R_HI
    if rhythmic:
        r_lo = min(cached_prior(p).duration_range()[0] for p in rhythmic) * MIN_CYCLES
        lo = min(lo, r_lo) if discrete else r_lo
        hi = max([hi if discrete else 0.0] + [_rhythmic_longest(p) for p in rhythmic])
    if options.learn and options.method == "dmp":
        # a new movement may last as long as the paper's longest, whatever the library,
        # and the primitive learned from it must be able to fit it
        hi = max(hi, DEFAULT_WINDOW[1])
        if durations is not None:
            durations = (durations[0], max(durations[1], hi / R_LO))
    if options.min_duration is not None:
        lo = options.min_duration
        durations = None
    if options.max_duration is not None:
        hi = options.max_duration
        durations = None
    if not lo < hi:
        bound = "max_duration" if options.max_duration is not None else "min_duration"
        given = options.max_duration if options.max_duration is not None else options.min_duration
        raise EngineError(
            f"{bound}={given} s leaves no window with the library's durations ({lo:.3g}-{hi:.3g} s)"
        )
    return Window(lo, hi, max(min(d_hi, hi), lo * 1.01), durations)


def candidate_smoothing(library: Sequence[Primitive], options: SegmentOptions) -> float:
    """Time scale (s) of the filters behind the candidate cuts of a run."""
    if options.smoothing is not None:
        return options.smoothing
    discrete = [p.duration for p in library if not p.rhythmic]
    if not discrete:
        return MIN_SMOOTHING
    return max(MIN_SMOOTHING, SMOOTHING_SHARE * min(discrete))
