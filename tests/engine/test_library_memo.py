"""The kept library part of a matcher: the same state as adding the library afresh."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.matching import library_memo
from engine.segmentation.pipeline import library_matcher
from fixtures import drawing
from fixtures.sequences import make_sequence


@pytest.fixture(scope="module")
def library() -> list[engine.Primitive]:
    demos, dt = drawing.library_demonstrations(0)
    return [engine.train_primitive(d, dt, name=k) for k, d in list(demos.items())[:4]]


@pytest.fixture(scope="module")
def recording() -> np.ndarray:
    seq = make_sequence(drawing.test_instances(), drawing.DT, np.random.default_rng([3, 2012]))
    return seq.positions


def _state(matcher) -> tuple:
    return (
        [(len(s), list(s._keys)) for s in matcher._stacks],
        list(matcher._where),
        matcher._calibration.tolist(),
        [c.tolist() for c in matcher._row_costs],
    )


def test_a_library_met_before_is_restored_with_the_same_state(library, recording):
    options = engine.SegmentOptions(learn=False)
    library_memo.clear()
    first = library_matcher(recording, drawing.DT, library, options)
    assert len(library_memo._records) == 1
    second = library_matcher(recording, drawing.DT, library, options)
    assert second._stacks[0] is not first._stacks[0]  # a copy of its own
    assert second._priors[0] is first._priors[0]  # restored, not recomputed
    assert _state(second) == _state(first)
    library_memo.clear()
    afresh = library_matcher(recording, drawing.DT, library, options)
    assert afresh._priors[0] is first._priors[0]  # the prior memo, not the library's
    assert _state(afresh) == _state(first)


def test_the_same_content_in_another_object_is_not_taken_for_it(library, recording):
    options = engine.SegmentOptions(learn=False)
    library_matcher(recording, drawing.DT, library, options)
    copies = [p.with_() for p in library]
    matcher = library_matcher(recording, drawing.DT, copies, options)
    assert matcher.primitives == copies


def test_adding_to_a_restored_matcher_leaves_the_kept_state_alone(library, recording):
    options = engine.SegmentOptions(learn=False)
    first = library_matcher(recording, drawing.DT, library[:3], options)
    first.add(library[3])
    restored = library_matcher(recording, drawing.DT, library[:3], options)
    restored.add(library[3])
    assert len(restored._stacks[0]) == 4 and len(restored.primitives) == 4
    again = library_matcher(recording, drawing.DT, library[:3], options)
    assert len(again._stacks[0]) == 3 and len(again.primitives) == 3
    assert len(again._row_costs) == 3 and again._calibration.shape == (3,)


def test_segmentations_repeated_are_identical(library, recording):
    options = engine.SegmentOptions(learn=True)
    library_memo.clear()
    runs = [engine.segment(recording, drawing.DT, library, options).to_dict() for _ in range(3)]
    assert runs[0] == runs[1] == runs[2]
    # a record keeps the primitives' tables, never a stacked library of its own
    records = list(library_memo._records._items.values())
    assert records and all(st._stacked is None for r in records for st in r.stacks)
