"""A recording read in gap-free parts (``split``), in the time base of the whole recording.

The readers resample each part on its own grid at one rate. Here each part gets its
place on one grid for the whole recording: sample 0 is the first sample of the first
part, and a part that starts ``t`` seconds later starts at sample ``round(t * rate)``.
Segments found in a part are moved onto that grid, so indices and times of every
segment, part and gap are those of the whole recording, and no segment spans a gap.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Parts:
    """Where each part lies on the whole recording's grid.

    Attributes
    ----------
    offsets : list of int
        Sample index of each part's first sample.
    lengths : list of int
        Samples in each part.
    dt : float
        Sample period in seconds (the same for every part).
    """

    offsets: list[int]
    lengths: list[int]
    dt: float

    @property
    def n_samples(self) -> int:
        """Samples of the whole grid, from the first part's start to the last part's end."""
        return self.offsets[-1] + self.lengths[-1]

    def documents(self) -> tuple[list[dict[str, Any]], list[dict[str, float]]]:
        """``parts: [{start, end, t_start, t_end}]`` and ``gaps: [{t_start, t_end}]``."""
        parts = [
            {
                "start": o,
                "end": o + n,
                "t_start": o * self.dt,
                "t_end": (o + n - 1) * self.dt,
            }
            for o, n in zip(self.offsets, self.lengths, strict=True)
        ]
        gaps = [
            {"t_start": a["t_end"], "t_end": b["t_start"]}
            for a, b in zip(parts, parts[1:], strict=False)
        ]
        return parts, gaps


def place(trajectories: Sequence[Any]) -> Parts:
    """The grid positions of ``trajectories`` (``service.ingest.Trajectory``, in time order)."""
    rate = float(trajectories[0].sample_rate)
    t0 = int(trajectories[0].timestamps_ns[0])
    offsets, lengths, end = [], [], 0
    for trajectory in trajectories:
        offset = round((int(trajectory.timestamps_ns[0]) - t0) * rate / 1e9)
        offset = max(offset, end)  # never overlap the previous part after rounding
        offsets.append(offset)
        lengths.append(trajectory.n_samples)
        end = offset + trajectory.n_samples
    return Parts(offsets, lengths, 1.0 / rate)


def joined_positions(trajectories: Sequence[Any], parts: Parts) -> NDArray[np.float64]:
    """The positions on the whole grid, NaN in the gaps (for plots)."""
    n_dof = trajectories[0].n_dof
    out = np.full((parts.n_samples, n_dof), np.nan)
    for trajectory, offset in zip(trajectories, parts.offsets, strict=True):
        out[offset : offset + trajectory.n_samples] = trajectory.positions
    return out


def shifted_segment(segment: dict[str, Any], offset: int, dt: float) -> dict[str, Any]:
    """A segment of a part (``Segment.to_dict()``) moved ``offset`` samples on."""
    moved = dict(segment)
    for key in ("start", "end", "fit_start", "fit_end"):
        if moved.get(key) is not None:
            moved[key] = int(moved[key]) + offset
    for key in ("t_start", "t_end"):
        moved[key] = float(moved[key]) + offset * dt
    return moved


def shifted_run(run: dict[str, Any], offset: int, dt: float, before: int) -> dict[str, Any]:
    """A run of a part (``Run.to_dict()``) moved ``offset`` samples on; its ``first``
    segment counted after the ``before`` segments of the earlier parts."""
    moved = shifted_segment(run, offset, dt)
    moved["first"] = int(run["first"]) + before
    return moved


def part_progress(
    progress: Callable[[float], None] | None, done: int, size: int, total: int
) -> Callable[[float], None] | None:
    """``progress`` of the whole job from the fraction done of one part."""
    if progress is None:
        return None
    return lambda fraction: progress((done + fraction * size) / total)
