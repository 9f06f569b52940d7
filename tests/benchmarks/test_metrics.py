"""``benchmarks.metrics`` on hand-built segmentations: the counts behind every accuracy row."""

from __future__ import annotations

import pytest

from benchmarks.metrics import (
    NEW_LABEL,
    Novelty,
    Score,
    assign_segments,
    confusions,
    novelty_counts,
    score_sequence,
)
from engine import Segment

DT = 0.01
#: Three true segments a, b, c of 100 samples each.
BOUNDARIES = (0, 100, 200, 300)
LABELS = ("a", "b", "c")


def _seg(start: int, end: int, name: str, *, learned: bool = False) -> Segment:
    """A predicted segment; a learned one carries its name as its key, as the engine does."""
    return Segment(start, end, start * DT, end * DT, name, name, learned, -0.5, 1.0, (0.0, 0.0))


def _segments(*spans: tuple[int, int, str] | tuple[int, int, str, bool]) -> list[Segment]:
    return [_seg(s[0], s[1], s[2], learned=len(s) > 3 and s[3]) for s in spans]


def _score(segments, labels=LABELS, boundaries=BOUNDARIES, **kw) -> Score:
    return score_sequence(segments, boundaries, labels, DT, **kw)


def test_a_perfect_segmentation_scores_every_cut_and_label():
    """Segments on the true cuts with the true labels: the sequence is correct."""
    segs = _segments((0, 100, "a"), (100, 200, "b"), (200, 300, "c"))
    assert _score(segs) == Score(True, 3, 3, 3, 3)


def test_an_extra_cut_keeps_cuts_and_labels_but_fails_the_sequence():
    """Splitting b in two leaves every true cut and label found, yet 4 segments are not 3."""
    segs = _segments((0, 100, "a"), (100, 150, "b"), (150, 200, "b"), (200, 300, "c"))
    assert _score(segs) == Score(False, 3, 3, 3, 3)


def test_a_missed_cut_loses_the_cut_and_the_swallowed_label():
    """a and b merged into one segment labelled a: cut 100 and b's label are wrong."""
    segs = _segments((0, 200, "a"), (200, 300, "c"))
    assert _score(segs) == Score(False, 2, 3, 2, 3)


@pytest.mark.parametrize(
    ("cut", "found"),
    [(110, True), (111, False), (90, True), (89, False)],
)
def test_a_cut_counts_up_to_exactly_the_tolerance(cut: int, found: bool):
    """With 0.1 s at 100 Hz a cut 10 samples off is found, 11 samples off is not."""
    segs = _segments((0, cut, "a"), (cut, 200, "b"), (200, 300, "c"))
    score = _score(segs)
    assert score.cuts_correct == 2 + found
    assert score.segments_correct == 3
    assert score.sequence_correct is found


def test_the_tolerance_is_rounded_to_samples_at_60_hz():
    """At 60 Hz, 0.1 s is 6 samples: 6 off is found, 7 off is not."""
    boundaries, labels = (0, 60, 120), ("a", "b")
    for cut, found in ((66, True), (67, False)):
        segs = _segments((0, cut, "a"), (cut, 120, "b"))
        score = score_sequence(segs, boundaries, labels, 1 / 60)
        assert score.cuts_correct == 1 + found, cut


def test_right_cuts_with_a_wrong_label_fail_the_sequence():
    """Every cut right but b labelled c: 3 cuts, 2 labels, sequence wrong."""
    segs = _segments((0, 100, "a"), (100, 200, "c"), (200, 300, "c"))
    assert _score(segs) == Score(False, 3, 3, 2, 3)


def test_a_learned_label_is_wrong_when_nothing_is_missing():
    """With a complete library a segment labelled by a learned primitive is wrong."""
    segs = _segments((0, 100, "a"), (100, 200, "new-1", True), (200, 300, "c"))
    assert _score(segs) == Score(False, 3, 3, 2, 3)


def test_a_library_label_named_like_the_truth_but_learned_is_wrong():
    """A learned primitive is never right for a library truth, even if its name matches."""
    segs = _segments((0, 100, "a"), (100, 200, "b", True), (200, 300, "c"))
    assert _score(segs).segments_correct == 2


def test_the_missing_primitive_is_right_when_one_learned_label_carries_every_occurrence():
    """b missing, both its occurrences labelled new-1: all labels right."""
    labels = ("b", "a", "b")
    segs = _segments((0, 100, "new-1", True), (100, 200, "a"), (200, 300, "new-1", True))
    assert _score(segs, labels, missing="b") == Score(True, 3, 3, 3, 3)


def test_the_missing_primitive_learned_twice_is_wrong_at_both_occurrences():
    """b learned as new-1 and again as new-2: neither occurrence is right."""
    labels = ("b", "a", "b")
    segs = _segments((0, 100, "new-1", True), (100, 200, "a"), (200, 300, "new-2", True))
    assert _score(segs, labels, missing="b") == Score(False, 3, 3, 1, 3)


def test_the_missing_primitive_labelled_by_a_library_primitive_is_wrong():
    """b missing and labelled a: wrong, and so is its other occurrence's learned label."""
    labels = ("b", "a", "b")
    segs = _segments((0, 100, "a"), (100, 200, "a"), (200, 300, "new-1", True))
    assert _score(segs, labels, missing="b") == Score(False, 3, 3, 1, 3)


def test_a_learned_label_reused_for_another_truth_is_wrong_for_both():
    """new-1 labels the missing b and also the library truth a: both are wrong."""
    segs = _segments((0, 100, "new-1", True), (100, 200, "new-1", True), (200, 300, "c"))
    assert _score(segs, ("a", "b", "c"), missing="b") == Score(False, 3, 3, 1, 3)


def test_a_true_segment_takes_the_label_of_the_segment_overlapping_it_most():
    """b's truth is covered 40 by a and 60 by c: it is labelled c; a tie goes to the first."""
    segs = _segments((0, 140, "a"), (140, 300, "c"))
    assert [s.primitive_name for s in assign_segments(segs, BOUNDARIES)] == ["a", "c", "c"]
    tie = _segments((0, 150, "a"), (150, 300, "c"))
    assert [s.primitive_name for s in assign_segments(tie, BOUNDARIES)] == ["a", "a", "c"]


def test_every_learned_primitive_is_false_novelty_when_nothing_is_missing():
    """Complete library, two primitives learned: both false, nothing to miss."""
    segs = _segments((0, 100, "a"), (100, 200, "new-1", True), (200, 300, "new-2", True))
    got = novelty_counts(segs, ["new-1", "new-2"], BOUNDARIES, LABELS)
    assert got == Novelty(learned=2, false=2, occurrences=0, missed=0)


def test_a_primitive_learned_for_the_missing_one_is_neither_false_nor_missed():
    """b missing, learned once and carrying both occurrences: no false, no missed novelty."""
    labels = ("b", "a", "b")
    segs = _segments((0, 100, "new-1", True), (100, 200, "a"), (200, 300, "new-1", True))
    got = novelty_counts(segs, ["new-1"], BOUNDARIES, labels, missing="b")
    assert got == Novelty(learned=1, false=0, occurrences=2, missed=0)


def test_a_missing_occurrence_taken_by_the_library_is_missed():
    """b missing, one occurrence labelled a: one of two occurrences missed."""
    labels = ("b", "a", "b")
    segs = _segments((0, 100, "a"), (100, 200, "a"), (200, 300, "new-1", True))
    got = novelty_counts(segs, ["new-1"], BOUNDARIES, labels, missing="b")
    assert got == Novelty(learned=1, false=0, occurrences=2, missed=1)


def test_a_primitive_learned_elsewhere_is_false_and_the_occurrence_missed():
    """b missing but labelled a, while new-1 labels the truth c: one false, one missed."""
    segs = _segments((0, 100, "a"), (100, 200, "a"), (200, 300, "new-1", True))
    got = novelty_counts(segs, ["new-1"], BOUNDARIES, LABELS, missing="b")
    assert got == Novelty(learned=1, false=1, occurrences=1, missed=1)


def test_a_learned_primitive_that_labels_no_true_segment_is_false_novelty():
    """new-2 covers a 20-sample sliver inside c, so it labels nothing: it is false."""
    segs = _segments(
        (0, 100, "a"), (100, 200, "new-1", True), (200, 220, "new-2", True), (220, 300, "c")
    )
    got = novelty_counts(segs, ["new-1", "new-2"], BOUNDARIES, LABELS, missing="b")
    assert got == Novelty(learned=2, false=1, occurrences=1, missed=0)


def test_confusions_pair_each_truth_with_its_segments_label():
    """True and predicted label per true segment, learned ones as NEW_LABEL."""
    segs = _segments((0, 100, "a"), (100, 200, "c"), (200, 300, "new-1", True))
    assert confusions(segs, BOUNDARIES, LABELS) == [("a", "a"), ("b", "c"), ("c", NEW_LABEL)]
