"""dmpseg engine: movement segmentation and recognition with stochastic DMPs.

A plain numpy/scipy library (no web or I/O code) implementing Meier, Theodorou and
Schaal (AISTATS 2012): primitives are Dynamic Movement Primitives, pieces of a recording
are scored by the likelihood of a primitive's linear-dynamical-system form, cuts are
chosen by a greedy (the paper's) or global search, and pieces that match nothing become
new primitives.
"""

from engine.errors import (
    EngineError,
    InvalidPrimitiveError,
    InvalidTrajectoryError,
    LibraryMismatchError,
)
from engine.primitives import (
    Demonstrations,
    Primitive,
    complete_trajectory,
    learn_primitive,
    log_evidence,
    piece_evidence,
    rollout,
    train_primitive,
)
from engine.segmentation import (
    Recognition,
    Run,
    Segment,
    SegmentationResult,
    SegmentOptions,
    Window,
    candidate_points,
    cut_profile,
    dtw_distance,
    prepare_library,
    recognise,
    reproduce_segment,
    segment,
    segment_window,
)
from engine.stochastic import (
    EMResult,
    FilterResult,
    LinearGaussianModel,
    SmootherResult,
    em_fit,
    kalman_filter,
    learn_noise,
    rts_smoother,
)
from engine.warmup import warm_up

__all__ = [
    "Demonstrations",
    "EMResult",
    "EngineError",
    "FilterResult",
    "InvalidPrimitiveError",
    "InvalidTrajectoryError",
    "LibraryMismatchError",
    "LinearGaussianModel",
    "Primitive",
    "Recognition",
    "Run",
    "Segment",
    "SegmentOptions",
    "SegmentationResult",
    "Window",
    "SmootherResult",
    "candidate_points",
    "complete_trajectory",
    "cut_profile",
    "dtw_distance",
    "em_fit",
    "kalman_filter",
    "learn_noise",
    "learn_primitive",
    "log_evidence",
    "piece_evidence",
    "prepare_library",
    "recognise",
    "reproduce_segment",
    "rollout",
    "rts_smoother",
    "segment",
    "segment_window",
    "train_primitive",
    "warm_up",
]
