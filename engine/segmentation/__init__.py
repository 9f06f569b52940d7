"""The segmentation itself: Steps 1 to 3 of Meier, Theodorou and Schaal 2012.

Candidate cuts at the minima of the speed profile (Step 1,
:mod:`~engine.segmentation.candidates`, with the speed prior on cuts of
:mod:`~engine.segmentation.cut_prior`), the greedy (the paper's) or global search over
the matcher's piece scores (:mod:`~engine.segmentation.search`), whether a whole movement
is already a primitive (:mod:`~engine.segmentation.recognition`), the learning of pieces
that match nothing (Step 3) in :func:`segment` (:mod:`~engine.segmentation.pipeline`; a
library's tables built ahead of a run: :func:`prepare_library`,
:mod:`~engine.segmentation.prepare`),
its results (:mod:`~engine.segmentation.result`), the replay of a recognised segment
(:mod:`~engine.segmentation.replay`) and the DTW baseline of Section 5.1
(:mod:`~engine.segmentation.dtw`).
"""

from engine.segmentation.candidates import candidate_points, cut_profile
from engine.segmentation.dtw import dtw_distance
from engine.segmentation.pipeline import segment
from engine.segmentation.prepare import prepare_library
from engine.segmentation.recognition import Recognition, recognise
from engine.segmentation.replay import reproduce_segment
from engine.segmentation.result import Run, Segment, SegmentationResult, SegmentOptions
from engine.segmentation.window import Window, segment_window

__all__ = [
    "Recognition",
    "Run",
    "Segment",
    "SegmentOptions",
    "SegmentationResult",
    "Window",
    "candidate_points",
    "cut_profile",
    "dtw_distance",
    "prepare_library",
    "recognise",
    "reproduce_segment",
    "segment",
    "segment_window",
]
