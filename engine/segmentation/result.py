"""Named results and options of a segmentation run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from engine.errors import EngineError
from engine.primitives.primitive import Primitive

Method = Literal["dmp", "dtw"]
Search = Literal["greedy", "global"]


@dataclass(frozen=True)
class SegmentOptions:
    """How to segment.

    Attributes
    ----------
    method : {"dmp", "dtw"}
        Stochastic-DMP matching (the paper's method) or the DTW template baseline.
    search : {"greedy", "global"}
        The paper's sequential search (Table 1) or dynamic programming over all cuts.
    learn : bool
        Turn pieces that match no primitive into new primitives (Step 3). DTW cannot learn.
    threshold : float or None
        Per-sample, per-DOF normalised log-likelihood below which a piece is not a match
        (the paper's ``l_min``); ``None`` uses the engine's calibrated default.
    min_duration, max_duration : float
        Window of segment durations in seconds (the paper's 30-300 samples at 100 Hz).
    n_basis : int
        Basis functions of newly learned primitives.
    """

    method: Method = "dmp"
    search: Search = "global"
    learn: bool = True
    threshold: float | None = None
    min_duration: float = 0.3
    max_duration: float = 3.0
    n_basis: int = 20
    refine: bool = False

    def __post_init__(self) -> None:
        if self.method not in ("dmp", "dtw"):
            raise EngineError(f"method must be 'dmp' or 'dtw', got {self.method!r}")
        if self.search not in ("greedy", "global"):
            raise EngineError(f"search must be 'greedy' or 'global', got {self.search!r}")
        if not (0 < self.min_duration < self.max_duration):
            raise EngineError(
                "need 0 < min_duration < max_duration, got "
                f"{self.min_duration}, {self.max_duration}"
            )
        if self.n_basis < 2:
            raise EngineError(f"n_basis must be at least 2, got {self.n_basis}")


@dataclass(frozen=True)
class Segment:
    """One recognised piece of the recording.

    ``start`` is its first sample and ``end`` one past its last; times in seconds from
    the first sample. ``tau`` is the fitted time scale (1/s; the fitted duration is
    ``1/tau``), ``goal`` the fitted goal per DOF, ``score`` the normalised per-sample
    log-likelihood (DMP) or the negated normalised warping distance (DTW). ``p0`` and
    ``v0`` are the fitted start position and velocity (units, units/s), ``phase0`` the
    fraction of the movement already done at ``fit_start`` (co-articulation).
    ``fit_start`` is the sample where the fitted start state applies: the piece the search
    chose begins there; ``start`` lies later when the cut was moved to the middle of the
    overlap of two co-articulated movements (see :func:`engine.segmentation.pipeline.overlap_cuts`),
    and a few samples either side when it was moved to a speed dip
    (:func:`engine.segmentation.cut_prior.snap_to_dips`). ``None`` means ``start``.
    """

    start: int
    end: int
    t_start: float
    t_end: float
    primitive_key: str
    primitive_name: str
    learned: bool
    score: float
    tau: float
    goal: tuple[float, ...]
    p0: tuple[float, ...] = ()
    v0: tuple[float, ...] = ()
    phase0: float = 0.0
    fit_start: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "start": self.start,
            "end": self.end,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "primitive_key": self.primitive_key,
            "primitive_name": self.primitive_name,
            "learned": self.learned,
            "score": self.score,
            "tau": self.tau,
            "goal": list(self.goal),
            "phase0": self.phase0,
            "fit_start": self.start if self.fit_start is None else self.fit_start,
        }


@dataclass(frozen=True)
class SegmentationResult:
    """Outcome of :func:`engine.segment`.

    Attributes
    ----------
    segments : tuple of Segment
        Sorted, contiguous, covering samples ``0 .. n_samples``.
    learned : tuple of Primitive
        Primitives created during the run (``origin="learned"``), in creation order;
        segments refer to them by their ``key``.
    candidates : ndarray of int, shape (n_candidates,)
        Candidate cut points (sample indices), minima of ``v^2 + v'^2``.
    candidate_scores : ndarray, shape (n_candidates,)
        Best score of any primitive for a piece ending at each candidate, from the
        start of the segment that contains it (NaN where none was computed).
    n_samples : int
    dt : float
        Sample period in seconds.
    """

    segments: tuple[Segment, ...]
    learned: tuple[Primitive, ...]
    candidates: NDArray[np.int64]
    candidate_scores: NDArray[np.float64]
    n_samples: int
    dt: float
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (learned primitives as their keys)."""
        return {
            "segments": [s.to_dict() for s in self.segments],
            "learned_primitives": [p.key for p in self.learned],
            "candidates": self.candidates.tolist(),
            "candidate_scores": [
                None if not np.isfinite(v) else float(v) for v in self.candidate_scores
            ],
            "n_samples": self.n_samples,
            "sample_rate": 1.0 / self.dt,
        }
