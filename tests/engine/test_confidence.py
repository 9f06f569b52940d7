"""A confidence for every segment: posterior, runner-up, margins; runs; rests."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from benchmarks.table2 import build_sequences
from engine.segmentation.rests import merge_rests
from fixtures import drawing


@pytest.fixture(scope="module")
def setting():
    demos, dt = drawing.library_demonstrations(0)
    lib = [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]
    return lib, dt, build_sequences(6, 0, "paper")


def test_every_segment_has_a_posterior_that_sums_to_at_most_one(setting):
    """Confidence is the chosen label's probability; the runner-up is another hypothesis."""
    lib, dt, seqs = setting
    for seq in seqs:
        r = engine.segment(seq.positions, dt, lib, engine.SegmentOptions(learn=False))
        for s in r.segments:
            probs = [p for _, _, p in s.posterior]
            assert 0.0 < s.confidence <= 1.0 and sum(probs) <= 1.0 + 1e-9
            assert s.posterior[0][2] == max(probs)
            assert s.runner_up_key != s.primitive_key and s.margin >= -1e-9


def test_right_labels_are_confident(setting):
    """On sequences the engine gets right, every segment is reported above 0.9."""
    lib, dt, seqs = setting
    r = engine.segment(seqs[1].positions, dt, lib, engine.SegmentOptions(learn=False))
    assert [s.primitive_name for s in r.segments] == list(seqs[1].labels)
    assert min(s.confidence for s in r.segments) > 0.9


def test_a_missing_primitive_is_not_confidently_labelled(setting):
    """With its primitive removed (learning off) a segment's confidence drops, or the
    runner-up is "new"."""
    lib, dt, seqs = setting
    seq = seqs[1]
    missing = seq.labels[2]
    r = engine.segment(
        seq.positions, dt, [p for p in lib if p.name != missing], engine.SegmentOptions(learn=False)
    )
    b = seq.boundaries
    ov = [max(0, min(b[3], s.end) - max(b[2], s.start)) for s in r.segments]
    s = r.segments[int(np.argmax(ov))]
    assert s.confidence < 0.9 or s.runner_up_key == "new"


def test_min_confidence_marks_uncertain_segments(setting):
    """Segments below min_confidence are marked uncertain, the others are not."""
    lib, dt, seqs = setting
    r = engine.segment(seqs[0].positions, dt, lib, engine.SegmentOptions(min_confidence=0.999999))
    assert all(s.uncertain == (s.confidence < 0.999999) for s in r.segments)
    with pytest.raises(engine.EngineError, match="min_confidence"):
        engine.SegmentOptions(min_confidence=1.5)


def test_runs_merge_consecutive_segments_of_one_primitive(setting):
    """Runs cover the segments in order; a run's count is its number of segments."""
    lib, dt, seqs = setting
    r = engine.segment(seqs[0].positions, dt, lib, engine.SegmentOptions(learn=False))
    assert sum(run.count for run in r.runs) == len(r.segments)
    for run in r.runs:
        members = r.segments[run.first : run.first + run.count]
        assert {s.primitive_key for s in members} == {run.primitive_key}
        assert (run.start, run.end) == (members[0].start, members[-1].end)
    for a, b in zip(r.runs[:-1], r.runs[1:], strict=True):
        assert a.primitive_key != b.primitive_key
    assert r.to_dict()["runs"][0]["count"] == r.runs[0].count


def test_a_rest_joins_the_segment_before_it():
    """A still segment after a movement joins it; a leading one joins the next."""
    seg = engine.Segment
    v = np.zeros((300, 2))
    v[50:150] = 1.0
    v[250:300] = 1.0

    def s(a, b, name):
        return seg(a, b, a * 0.01, b * 0.01, name, name, False, 1.0, 1.0, (0.0, 0.0))

    merged = merge_rests(
        [s(0, 50, "x"), s(50, 150, "a"), s(150, 250, "y"), s(250, 300, "b")], v, 0.01
    )
    assert [(m.start, m.end, m.primitive_name) for m in merged] == [(0, 250, "a"), (250, 300, "b")]
