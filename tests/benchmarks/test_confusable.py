"""``benchmarks.confusable`` and its explanation of a confused label."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json

import pytest

import engine
from benchmarks import confusable
from benchmarks.confusable_explain import explain, fit, matcher_for, piece_of
from fixtures import confusable as shapes

OPTIONS = engine.SegmentOptions(learn=False)


@pytest.fixture(scope="module")
def library() -> list[engine.Primitive]:
    demos, dt = shapes.library_demonstrations(0)
    return [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]


@pytest.fixture(scope="module")
def segmented(library):
    """Sequence 0 of seed 0 and its segmentation with the complete library."""
    seq = shapes.sequences(1, 0)[0]
    return seq, engine.segment(seq.positions, seq.dt, library, OPTIONS)


def test_a_refitted_piece_scores_what_the_search_reported(library, segmented):
    """Each segment's primitive refitted to its piece gives the segment's score, and the
    score splits into level, misfit and offset cost; the data part is at most the misfit."""
    seq, result = segmented
    matcher = matcher_for(seq.positions, seq.dt, library, OPTIONS)
    names = [p.name for p in library]
    segments = list(result.segments)
    for j, s in enumerate(segments):
        start, end = piece_of(segments, j, seq.positions.shape[0])
        f = fit(matcher, library, names.index(s.primitive_name), start, end)
        assert f.score == pytest.approx(s.score, abs=1e-9), j
        assert f.level - f.misfit / 2 - f.offset_cost == pytest.approx(f.score, abs=1e-9)
        assert 0 <= f.data <= f.misfit + 1e-9


def test_an_explanation_fits_the_truth_and_the_label_that_won(library, segmented):
    """A segment relabelled as its twin is explained by both fits on the same piece."""
    seq, result = segmented
    truth = seq.labels[0]
    twin = next(b if a == truth else a for a, b in shapes.PAIRS if truth in (a, b))
    first = dataclasses.replace(result.segments[0], primitive_name=twin, primitive_key=twin)
    wrong = dataclasses.replace(result, segments=(first, *result.segments[1:]))
    (e,) = explain(seq, wrong, library, OPTIONS, seed=0, index=0)
    assert (e.true, e.predicted) == (truth, twin)
    assert (e.true_fit.primitive, e.won_fit.primitive) == (truth, twin)
    assert (e.start, e.end) == piece_of(list(wrong.segments), 0, seq.positions.shape[0])


def test_every_label_is_right_confused_or_new_and_the_json_has_it_all(tmp_path):
    """Two sequences of seed 0: right + confused + new = labels, the matrix sums to them."""
    out = tmp_path / "confusable.json"
    argv = ["--seeds", "0", "--sequences", "2", "--jobs", "1", "--json", str(out)]
    with contextlib.redirect_stdout(io.StringIO()):
        rows = confusable.main(argv)
    report = json.loads(out.read_text())
    assert [r["condition"] for r in report["pooled"]] == [name for name, _ in confusable.ROWS]
    for row, pooled in zip(rows, report["pooled"], strict=True):
        assert row.labels == 10 == sum(m["count"] for m in pooled["matrix"])
        assert row.labels_correct + row.confused + row.labelled_new == row.labels
        off_diagonal = sum(
            m["count"]
            for m in pooled["matrix"]
            if m["true"] != m["predicted"] and m["predicted"] != "new"
        )
        assert pooled["confused"] == off_diagonal
        assert len(pooled["pairs"]) == 2 * len(shapes.PAIRS)
    assert report["per_seed"][0]["seed"] == 0
