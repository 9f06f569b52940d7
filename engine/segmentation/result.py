"""Named results and options of a segmentation run."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from engine.errors import EngineError
from engine.primitives.primitive import Primitive

#: Window of segment durations (s) of a run on an empty library (Section 5.2 of the
#: paper: 30-300 samples at 100 Hz).
DEFAULT_WINDOW = (0.3, 3.0)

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
    min_duration, max_duration : float or None
        Window of segment durations in seconds. ``None`` (the default) takes it from the
        library: the durations its primitives were demonstrated with, widened by their
        duration priors (:func:`engine.segmentation.window.segment_window`); an empty
        library (a learning-only run) uses :data:`DEFAULT_WINDOW`, the paper's 0.3-3 s.
        Either bound may be given alone.
    smoothing : float or None
        Time scale in seconds of the filters behind the candidate cuts; ``None`` follows
        the library (:func:`engine.segmentation.window.candidate_smoothing`).
    min_confidence : float or None
        Segments whose label has a lower posterior probability are marked ``uncertain``.
    n_basis : int
        Basis functions of newly learned primitives.
    """

    method: Method = "dmp"
    search: Search = "global"
    learn: bool = True
    threshold: float | None = None
    min_duration: float | None = None
    max_duration: float | None = None
    n_basis: int = 20
    refine: bool = False
    smoothing: float | None = None
    min_confidence: float | None = None

    def __post_init__(self) -> None:
        if self.method not in ("dmp", "dtw"):
            raise EngineError(f"method must be 'dmp' or 'dtw', got {self.method!r}")
        if self.search not in ("greedy", "global"):
            raise EngineError(f"search must be 'greedy' or 'global', got {self.search!r}")
        if self.min_confidence is not None and not 0.0 <= self.min_confidence <= 1.0:
            raise EngineError(f"min_confidence must be in [0, 1], got {self.min_confidence}")
        for name in ("min_duration", "max_duration", "smoothing"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise EngineError(f"{name} must be a positive number of seconds, got {value}")
        if (
            self.min_duration is not None
            and self.max_duration is not None
            and not self.min_duration < self.max_duration
        ):
            raise EngineError(
                f"need min_duration < max_duration, got {self.min_duration}, {self.max_duration}"
            )
        if self.n_basis < 2:
            raise EngineError(f"n_basis must be at least 2, got {self.n_basis}")


def _finite(value: float | None) -> float | None:
    """``value`` for JSON: ``None`` where it is missing or not finite."""
    return None if value is None or not np.isfinite(value) else float(value)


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
    overlap of two co-articulated movements or to where the primitive's demonstrations
    start, and a few samples either side when it was moved to a stop or a speed dip (see
    :mod:`engine.segmentation.reported_cuts`). ``None`` means ``start``.
    ``fit_end`` is the last sample of the piece the primitive was fitted to (``None``:
    ``end - 1``); a segment reported to end later also holds a rest that followed it
    (:mod:`engine.segmentation.rests`).
    For a rhythmic primitive ``goal`` is the centre of the cycle, ``tau`` one over its
    period, ``phase0`` its phase at ``fit_start`` (cycles) and ``amplitude`` its fitted
    amplitude per DOF (empty for a discrete primitive).

    How sure the label is (:mod:`engine.segmentation.confidence`; ``None`` for the DTW
    baseline): ``confidence`` is the posterior probability of the primitive over the
    library's primitives and "a new primitive" (key ``"new"``), ``runner_up_key`` /
    ``runner_up_name`` the best alternative, ``margin`` and ``margin_new`` the per-sample
    log-likelihood ratios (per DOF) against it and against a new primitive,
    ``posterior`` the most probable hypotheses as ``(key, name, probability)``, and
    ``uncertain`` marks a confidence below ``SegmentOptions.min_confidence``.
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
    fit_end: int | None = None
    amplitude: tuple[float, ...] = ()
    confidence: float | None = None
    runner_up_key: str | None = None
    runner_up_name: str | None = None
    margin: float | None = None
    margin_new: float | None = None
    posterior: tuple[tuple[str, str, float], ...] = ()
    uncertain: bool = False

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
            "fit_end": self.end - 1 if self.fit_end is None else self.fit_end,
            **({"amplitude": list(self.amplitude)} if self.amplitude else {}),
            "confidence": self.confidence,
            "runner_up_key": self.runner_up_key,
            "runner_up_name": self.runner_up_name,
            "margin": _finite(self.margin),
            "margin_new": _finite(self.margin_new),
            "posterior": [{"key": k, "name": n, "probability": p} for k, n, p in self.posterior],
            "uncertain": self.uncertain,
        }


@dataclass(frozen=True)
class Run:
    """Consecutive segments of one primitive: a repeated movement, or one phase.

    ``first`` and ``count`` index :attr:`SegmentationResult.segments`; ``start`` / ``end``
    (samples, end exclusive) and ``t_start`` / ``t_end`` (s) span them all.
    """

    start: int
    end: int
    t_start: float
    t_end: float
    primitive_key: str
    primitive_name: str
    learned: bool
    first: int
    count: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (every field is a plain value)."""
        return asdict(self)


def runs_of(segments: Sequence[Segment]) -> tuple[Run, ...]:
    """Consecutive segments of the same primitive merged, with their count."""
    out: list[Run] = []
    for i, s in enumerate(segments):
        if out and out[-1].primitive_key == s.primitive_key:
            last = out[-1]
            out[-1] = Run(
                last.start,
                s.end,
                last.t_start,
                s.t_end,
                last.primitive_key,
                last.primitive_name,
                last.learned,
                last.first,
                last.count + 1,
            )
        else:
            out.append(
                Run(
                    s.start,
                    s.end,
                    s.t_start,
                    s.t_end,
                    s.primitive_key,
                    s.primitive_name,
                    s.learned,
                    i,
                    1,
                )
            )
    return tuple(out)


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
    info : dict
        What the run chose for itself: ``window`` (the shortest and longest segment, s)
        and ``smoothing`` (the candidate filters' time scale, s).

    :attr:`runs` merges consecutive segments of one primitive (the strokes of a
    repeated movement come back as one run with their count).
    """

    segments: tuple[Segment, ...]
    learned: tuple[Primitive, ...]
    candidates: NDArray[np.int64]
    candidate_scores: NDArray[np.float64]
    n_samples: int
    dt: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def runs(self) -> tuple[Run, ...]:
        """Consecutive segments of one primitive merged (:func:`runs_of`)."""
        return runs_of(self.segments)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (learned primitives as their keys)."""
        return {
            "segments": [s.to_dict() for s in self.segments],
            "runs": [r.to_dict() for r in self.runs],
            "learned_primitives": [p.key for p in self.learned],
            "candidates": self.candidates.tolist(),
            "candidate_scores": [
                None if not np.isfinite(v) else float(v) for v in self.candidate_scores
            ],
            "n_samples": self.n_samples,
            "sample_rate": 1.0 / self.dt,
            **({"window": list(self.info["window"])} if "window" in self.info else {}),
        }
