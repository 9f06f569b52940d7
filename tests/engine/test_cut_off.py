"""A recording that ends inside a movement (:mod:`engine.segmentation.cut_off`)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.kinematics import smoothed_velocity
from engine.segmentation import cut_off as cut_off_module
from engine.segmentation.cut_off import cut_off
from engine.segmentation.pipeline import segment
from engine.segmentation.result import SegmentOptions
from engine.segmentation.search import NEW, Piece
from fixtures import drawing
from fixtures.sequences import make_sequence

DT = drawing.DT
#: Sequences of the library's own movements (Table 2's seed 0 recipe), none tuned on.
SEQUENCES = (0, 1, 2, 3, 5, 6)


def _sequence(held_out_instances, k: int):
    return make_sequence(held_out_instances, DT, np.random.default_rng([0, k, 7]))


def _cut_inside_last(seq, share: float) -> np.ndarray:
    """The recording up to ``share`` of its last movement."""
    b = seq.boundaries
    return seq.positions[: int(b[-2] + share * (b[-1] - b[-2]))]


def _piece(start: int, end: int) -> Piece:
    return Piece(start, end, NEW, 0.0, 0.0, np.zeros((2, 3)))


def test_a_piece_is_cut_off_only_when_the_recording_ends_while_it_moves():
    t = np.arange(0, 1.0 + DT / 2, DT)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5  # from rest to rest
    y = np.stack([s, 0.5 * s], axis=1)
    whole = smoothed_velocity(y, DT)
    n = y.shape[0]
    assert not cut_off(whole, _piece(0, n - 1))  # ends at rest
    half = smoothed_velocity(y[: n // 2], DT)
    assert cut_off(half, _piece(0, n // 2 - 1))  # ends at its top speed
    assert not cut_off(half, _piece(0, n // 2 - 10))  # ends before the recording does


def test_a_recording_cut_inside_a_library_movement_learns_nothing(
    drawing_library, held_out_instances, monkeypatch
):
    """Cut half-way into the last movement, no sequence adds a primitive; without the rule
    most of them learn the fragment."""
    recordings = [_cut_inside_last(_sequence(held_out_instances, k), 0.5) for k in SEQUENCES]

    def learned() -> list[int]:
        return [
            sum(s.learned for s in segment(y, DT, drawing_library, SegmentOptions()).segments)
            for y in recordings
        ]

    assert learned() == [0] * len(SEQUENCES)
    monkeypatch.setattr(cut_off_module, "CUT_OFF_RATIO", np.inf)
    assert sum(learned()) >= len(SEQUENCES) // 2


def test_the_cut_off_fragment_is_labelled_by_the_beginning_of_its_movement(
    drawing_library, held_out_instances
):
    """The fragment gets the label of the movement it begins: the library's fits of its
    beginning, not fits that must cover four fifths of a movement."""
    right = 0
    for k in SEQUENCES:
        seq = _sequence(held_out_instances, k)
        res = segment(_cut_inside_last(seq, 0.5), DT, drawing_library, SegmentOptions())
        last = res.segments[-1]
        assert not last.learned
        assert 0.0 <= last.confidence <= 1.0
        assert sum(p for *_, p in last.posterior) <= 1.0 + 1e-9
        right += last.primitive_name == seq.labels[-1]
    assert right >= len(SEQUENCES) // 2


@pytest.mark.parametrize("search", ["global", "greedy"])
def test_a_new_movement_that_ends_at_rest_is_still_learned(
    drawing_library, held_out_instances, search
):
    """The whole last movement, missing from the library, is learned as before."""
    seq = _sequence(held_out_instances, 0)
    library = [p for p in drawing_library if p.name != seq.labels[-1]]
    res = segment(seq.positions, DT, library, SegmentOptions(search=search))
    assert res.segments[-1].learned


def test_the_greedy_search_learns_no_fragment_either(drawing_library, held_out_instances):
    seq = _sequence(held_out_instances, 0)
    res = segment(_cut_inside_last(seq, 0.5), DT, drawing_library, SegmentOptions(search="greedy"))
    assert not any(s.learned for s in res.segments)
