"""A piece that starts at a stop is fitted from the start of a movement, never mid-way.

Phase offsets let a piece begin part-way into a movement (co-articulation: the first part
belongs to the previous piece). Where the recording stands still at the piece's first
sample, no movement is under way, so only offsets up to the slow start of a movement
(``engine.segmentation.pipeline.STILL_OFFSET``) may be fitted.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.matching.matcher import PHASE_OFFSETS, LibraryMatcher
from engine.matching.scoring import length_scale
from engine.segmentation import pipeline
from engine.segmentation.cut_prior import stopped_at
from engine.segmentation.result import SegmentOptions
from fixtures import drawing

DT = drawing.DT


@pytest.fixture(scope="module")
def wave_after_rest(held_out_instances) -> np.ndarray:
    """A held-out squiggle-hi (a line with a wave -) between two rests of 0.3 s."""
    inst = held_out_instances["squiggle-hi"][0]
    return np.vstack([np.repeat(inst[:1], 30, 0), inst, np.repeat(inst[-1:], 30, 0)])


def _matcher(y, library, moving, still_offset=0.0) -> LibraryMatcher:
    m = LibraryMatcher(
        y,
        DT,
        length_scale(y, DT),
        min_duration=0.3,
        max_duration=3.0,
        phase_offsets=PHASE_OFFSETS,
        moving=moving,
        still_offset=still_offset,
    )
    m.extend(library)
    return m


def test_rest_start_fits_no_phase_offset_beyond_the_slow_start(drawing_library, wave_after_rest):
    y = wave_after_rest
    ends = np.arange(120, y.shape[0], 5)
    still = np.zeros(y.shape[0], dtype=bool)
    free = _matcher(y, drawing_library, None).match(0, ends)
    ruled = _matcher(y, drawing_library, still, still_offset=0.07).match(0, ends)
    finite = np.isfinite(ruled.score)
    assert finite.any()
    assert np.all(ruled.phase0[finite] <= 0.07)
    # without the rule the same pieces do use the larger offsets somewhere
    assert np.any(free.phase0[np.isfinite(free.score)] > 0.07)
    # the rule removes options, it never adds one
    assert np.all(ruled.score[finite] <= free.score[finite] + 1e-9)


def test_moving_start_keeps_every_phase_offset(drawing_library, wave_after_rest):
    y = wave_after_rest
    ends = np.arange(120, y.shape[0], 5)
    moving = np.ones(y.shape[0], dtype=bool)
    free = _matcher(y, drawing_library, None).match(0, ends)
    kept = _matcher(y, drawing_library, moving).match(0, ends)
    np.testing.assert_array_equal(kept.score, free.score)
    np.testing.assert_array_equal(kept.phase0, free.phase0)


def test_segment_marks_the_rests_of_a_recording_as_not_moving(drawing_library, wave_after_rest):
    y = wave_after_rest
    m = pipeline.library_matcher(y, DT, drawing_library, SegmentOptions(search="global"))
    assert m.moving is not None and m.still_offset == pipeline.STILL_OFFSET
    np.testing.assert_array_equal(m.moving, ~stopped_at(m.velocity, np.arange(y.shape[0]), DT))
    assert not m.moving[0] and m.moving[90]


def test_greedy_search_has_no_offsets_to_rule(drawing_library, wave_after_rest):
    m = pipeline.library_matcher(
        wave_after_rest, DT, drawing_library, SegmentOptions(search="greedy")
    )
    assert m.moving is None and m.phase_offsets == (0.0,)
