"""Rests are not movements: still stretches join the neighbouring segment.

A recording often starts and ends at rest, and a person pauses between movements. The
search explains a still stretch as well as anything (any primitive fits a piece that
does not move), so it may come back as a segment of its own, labelled with whichever
primitive happened to fit it best. A segment that never moves faster than
:data:`REST_SHARE` of the recording's typical top speed (its 95th percentile) is a rest:
it joins the segment before it (the previous movement holding its goal), or the one
after it when it comes first. A movement then begins where the motion starts again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.segmentation.result import Segment

FloatArray = NDArray[np.float64]

#: A segment is a rest when its speed stays below this share of the recording's 95th
#: percentile speed.
REST_SHARE = 0.05


def rest_flags(segments: Sequence[Segment], velocity: FloatArray) -> list[bool]:
    """Whether each segment is a rest.

    Parameters
    ----------
    velocity : ndarray, shape (n_samples, n_dof)
        The recording's velocity (units per second).
    """
    return rests_among([(s.start, s.end) for s in segments], velocity)


def rests_among(spans: Sequence[tuple[int, int]], velocity: FloatArray) -> list[bool]:
    """Whether each span ``(start, end)`` of samples is a rest (see the module docstring)."""
    speed = np.sqrt(np.sum(velocity**2, axis=1))
    top = float(np.percentile(speed, 95)) if speed.size else 0.0
    if top <= 0:
        return [False] * len(spans)
    out = []
    for start, end in spans:
        part = speed[start : max(end, start + 1)]
        out.append(bool(part.size) and float(part.max()) < REST_SHARE * top)
    return out


def merge_rests(segments: Sequence[Segment], velocity: FloatArray, dt: float) -> list[Segment]:
    """``segments`` with every rest joined to its neighbour (see the module docstring).

    A recording that is all rest keeps its segments.
    """
    segs = list(segments)
    flags = rest_flags(segs, velocity)
    if len(segs) < 2 or all(flags):
        return segs
    out: list[Segment] = []
    pending: Segment | None = None  # leading rests, joined to the first movement
    for s, rest in zip(segs, flags, strict=True):
        if rest and out:
            last = out[-1]
            out[-1] = replace(last, end=s.end, t_end=s.t_end)
        elif rest:
            pending = s if pending is None else pending
        else:
            if pending is not None:
                s = replace(s, start=pending.start, t_start=pending.t_start)
                pending = None
            out.append(s)
    return out
