"""The real-demonstration benchmark: its scoring rules, its data helpers, one small run.

The scoring tests use hand-built spans. The end-to-end test reads the kinesthetic files
from ``../shared/data/kinesthetic`` (never copied into the repository: copyleft) and is
skipped, saying why, when they are absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import engine
from benchmarks import real
from benchmarks.metrics import score_sequence
from benchmarks.real_data import (
    ENGINE_DT_S,
    Recording,
    data_dir,
    labelled_recording,
    load_task,
    missing_reason,
    resample,
)
from benchmarks.real_metrics import (
    Span,
    Summary,
    assign_labels,
    check_targets,
    match_cuts,
    merge_spans,
    score_recording,
)
from engine import Segment
from engine.matching import matcher
from engine.segmentation import explained, search


def _spans(*items: tuple[float, float, str]) -> list[Span]:
    return [Span(a, b, lab, lab.startswith("new")) for a, b, lab in items]


TRUTH = _spans((0, 2, "reach"), (2, 6, "grate"), (6, 8, "retract"))


def test_adjacent_spans_of_one_label_merge_and_others_stay() -> None:
    """Consecutive pieces of one primitive become one span; a later recurrence stays apart."""
    spans = _spans((0, 1, "a"), (1, 2, "a"), (2, 3, "b"), (3, 4, "a"))
    assert merge_spans(spans) == _spans((0, 2, "a"), (2, 3, "b"), (3, 4, "a"))


def test_a_phase_takes_the_label_of_the_span_overlapping_it_most() -> None:
    """A phase split 1.5 s / 2.5 s between two spans gets the larger one's label."""
    merged = _spans((0, 3.5, "reach"), (3.5, 8, "grate"))
    labels = [s.label for s in assign_labels(TRUTH, merged)]
    assert labels == ["reach", "grate", "grate"]


def test_merging_before_labelling_lets_many_pieces_label_one_phase() -> None:
    """A grate phase cut into four pieces of one primitive is one span and counts once."""
    predicted = _spans(
        (0, 2, "reach"), (2, 3, "grate"), (3, 4, "grate"), (4, 5, "grate"), (5, 6, "grate")
    )
    predicted += _spans((6, 8, "retract"))
    score = score_recording(TRUTH, predicted)
    assert score.raw_pieces == 6 and len(score.merged) == 3
    assert score.labels_correct == 3 and score.cuts_correct == 2


def test_a_cut_just_inside_the_tolerance_counts_and_just_outside_does_not() -> None:
    """0.19 s from the true cut is right, 0.21 s is not (tolerance 0.2 s)."""
    inside, outside = match_cuts([5.0], [5.19]), match_cuts([5.0], [4.79])
    assert inside[0].within and inside[0].error == pytest.approx(0.19)
    assert not outside[0].within and outside[0].error == pytest.approx(-0.21)


def test_one_predicted_boundary_is_not_counted_for_two_true_cuts() -> None:
    """A boundary 0.15 s from two true cuts makes only the nearer one right."""
    cuts = match_cuts([1.0, 1.3], [1.14])
    assert [c.within for c in cuts] == [True, False]
    assert cuts[1].nearest == pytest.approx(1.14)  # still its nearest, for the error


def test_cut_errors_are_signed_distances_to_the_nearest_boundary() -> None:
    """Each true cut reports the nearest predicted boundary even when it is far."""
    cuts = match_cuts([2.0, 6.0], [2.1, 7.0])
    assert [c.error for c in cuts] == pytest.approx([0.1, 1.0])
    assert [c.within for c in cuts] == [True, False]


def test_the_removed_phase_is_right_when_one_learned_primitive_covers_it_everywhere() -> None:
    """Both occurrences of the missing label carry new-1, which labels nothing else."""
    truth = _spans((0, 2, "a"), (2, 4, "m"), (4, 6, "b"), (6, 8, "m"))
    predicted = _spans((0, 2, "a"), (2, 4, "new-1"), (4, 6, "b"), (6, 8, "new-1"))
    assert score_recording(truth, predicted, missing="m").phase_correct == (True,) * 4


def test_the_removed_phase_is_wrong_when_its_learned_label_also_covers_another_phase() -> None:
    """new-1 labelling phase b as well is a clash: the missing phases and b are wrong."""
    truth = _spans((0, 2, "a"), (2, 4, "m"), (4, 6, "b"))
    predicted = _spans((0, 2, "a"), (2, 6, "new-1"))
    correct = score_recording(truth, predicted, missing="m").phase_correct
    assert correct == (True, False, False)


def test_the_removed_phase_is_wrong_when_two_learned_primitives_share_it() -> None:
    """Learned twice (new-1, then new-2) is not learned once."""
    truth = _spans((0, 2, "m"), (2, 4, "a"), (4, 6, "m"))
    predicted = _spans((0, 2, "new-1"), (2, 4, "a"), (4, 6, "new-2"))
    assert score_recording(truth, predicted, missing="m").phase_correct == (False, True, False)


def test_the_removed_phase_is_wrong_when_a_library_primitive_explains_it() -> None:
    """A missing phase taken by another library primitive is wrong, however well cut."""
    truth = _spans((0, 2, "a"), (2, 4, "m"))
    predicted = _spans((0, 2, "a"), (2, 4, "a"))
    assert score_recording(truth, predicted, missing="m").phase_correct == (True, False)


def test_a_learned_primitive_is_never_right_for_a_phase_that_had_its_primitive() -> None:
    """With the complete library, a phase labelled by a learned primitive is wrong."""
    predicted = _spans((0, 2, "reach"), (2, 6, "new-1"), (6, 8, "retract"))
    assert score_recording(TRUTH, predicted).phase_correct == (True, False, True)


def test_a_failed_segmentation_scores_no_label_and_no_cut() -> None:
    """No segments: every phase and cut wrong, nothing merged, no error to take a median of."""
    score = score_recording(TRUTH, [])
    assert (score.labels_correct, score.cuts_correct, score.raw_pieces) == (0, 0, 0)
    assert all(c.error is None for c in score.cuts)


def _segment(start: int, end: int, name: str, learned: bool = False) -> Segment:
    key = name
    return Segment(start, end, start * 0.01, end * 0.01, key, name, learned, 0.0, 1.0, ())


@pytest.mark.parametrize("missing", [None, "b"])
def test_labels_agree_with_benchmarks_metrics_on_unmerged_segments(missing: str | None) -> None:
    """Without neighbours to merge, the label count equals :func:`score_sequence`'s."""
    boundaries, labels = [0, 100, 250, 400, 500], ["a", "b", "c", "b"]
    new = "new-1" if missing else "b"
    segs = [
        _segment(0, 120, "a"),
        _segment(120, 240, new, bool(missing)),
        _segment(240, 380, "a"),
        _segment(380, 500, new, bool(missing)),
    ]
    expected = score_sequence(segs, boundaries, labels, 0.01, missing=missing).segments_correct
    ends = zip(boundaries[:-1], boundaries[1:], labels, strict=True)
    truth = [Span(a * 0.01, b * 0.01, lab) for a, b, lab in ends]
    predicted = real.spans_of(segs, 0.01)
    assert score_recording(truth, predicted, missing=missing).labels_correct == expected == 3


def test_targets_are_met_or_not_by_their_thresholds() -> None:
    """35/36 labels meets >= 90 %, 7/24 cuts misses >= 80 %, DMP below DTW on labels fails."""

    def summary(row: str, labels: int, cuts: int, removed: tuple[int, int] = (0, 0)) -> Summary:
        return Summary(
            "engine", row, 12, labels, 36, cuts, 24, 100, 40, 1.0, None, 0.3, *removed, ()
        )

    rows = {
        "complete": summary("complete", 35, 7),
        "removed": summary("removed", 27, 7, (12, 12)),
        "dtw": summary("dtw", 36, 1),
    }
    met = {t.name: t.met for t in check_targets(rows)}
    assert met == {
        "DMP complete labels >= 90 %": True,
        "DMP complete cuts within 0.2 s >= 80 %": False,
        "DMP removed labels >= 75 %": True,
        "DMP removed: that phase learned, everywhere": True,
        "DMP labels no worse than DTW": False,
        "DMP cuts no worse than DTW": True,
    }


def test_a_final_phase_shorter_than_0_3_s_is_dropped_from_recording_and_truth() -> None:
    """Seven samples of a next repetition at 100 Hz are cut off, label and positions."""
    states = np.array([1] * 50 + [2] * 60 + [3] * 40 + [1] * 7)
    rec = labelled_recording("r", np.zeros((157, 3)), 0.01, states, ("p", "q", "s"))
    assert rec.boundaries == (0, 50, 110, 150) and rec.labels == ("p", "q", "s")
    assert rec.n_samples == 150


def test_resampling_interpolates_on_the_recording_time_axis_and_moves_boundaries() -> None:
    """A ramp at 80 Hz resampled to 100 Hz stays a ramp; a cut at 1.0 s lands on sample 100."""
    n = 161  # 2 s at 0.0125 s
    t = np.arange(n) * 0.0125
    rec = Recording("r", np.column_stack([t, 2 * t, -t]), 0.0125, (0, 80, n), ("a", "b"))
    out = resample(rec, 0.01)
    assert out.n_samples == 201 and out.boundaries == (0, 100, 201)
    np.testing.assert_allclose(out.positions[:, 1], 2 * np.arange(201) * 0.01, atol=1e-12)
    assert out.phases()[1].t_start == pytest.approx(1.0)


def test_the_csv_sent_to_the_service_reads_back_at_the_recording_rate() -> None:
    """t,x,y,z at 80 Hz from t = 5 s: the service reader finds 80 Hz and the same positions."""
    from benchmarks.real_service import csv_text
    from service.ingest import read_trajectory

    t = 5.0 + np.arange(200) * 0.0125
    positions = np.column_stack([np.sin(t), np.cos(t), 0.1 * t])
    read = read_trajectory(csv_text(t, positions).encode())
    assert read.sample_rate == pytest.approx(80.0)
    np.testing.assert_allclose(read.positions, positions, atol=1e-9)


def test_the_benchmark_skips_with_its_reason_when_the_data_is_absent(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An empty --data folder: exit 0 and a message naming the missing file."""
    assert real.main(["--data", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "skipped" in out and "CarrotGrating_robot.mat" in out


_REASON = missing_reason(data_dir(), ["wiping"])


@pytest.mark.skipif(_REASON is not None, reason=f"real demonstrations absent: {_REASON}")
def test_one_wiping_fold_with_learning_off_reports_every_field(tmp_path: Path) -> None:
    """Fold 0 of wiping, learning off: the JSON holds the row, the truth and per-cut errors."""
    path = tmp_path / "real.json"
    assert (
        real.main(["--tasks", "wiping", "--rows", "learn-off", "--folds", "0", "--json", str(path)])
        == 0
    )
    report = json.loads(path.read_text())["tasks"]["wiping"]
    assert (report["phases"], report["inner_cuts"]) == (12, 8)
    (row,) = report["rows"]
    assert (row["path"], row["row"], row["outcomes"]) == ("engine", "learn-off", 1)
    assert row["phases"] == 3 and row["cuts"] == 2
    assert 0 <= row["labels_correct"] <= 3 and 0 <= row["cuts_correct"] <= 2
    assert row["raw_pieces"] >= row["merged_spans"] >= 1 and row["failures"] == []
    (outcome,) = report["outcomes"]
    assert outcome["recording"] == "wiping-0" and outcome["error"] is None
    assert [p["label"] for p in outcome["truth"]] == ["approach", "wipe", "retract"]
    assert outcome["truth"][-1]["t_end"] == pytest.approx(1231 * 0.0101814, abs=0.01)
    assert len(outcome["cuts"]) == 2 and all(c["error"] is not None for c in outcome["cuts"])
    assert outcome["predicted"][0]["t_start"] == 0.0
    assert outcome["predicted"][-1]["t_end"] == pytest.approx(outcome["truth"][-1]["t_end"])


_CARROT = missing_reason(data_dir(), ["carrot"])
_WIPING = missing_reason(data_dir(), ["wiping"])
#: Floors of the carrot task with learning off, measured at 36/36 labels and 19/24 cuts
#: within 0.2 s (``python -m benchmarks.real --tasks carrot --rows learn-off``): set a
#: cut under so that only a real loss fails. Cuts sat at 14/24 before they followed the
#: demonstrations' start speeds (``engine.segmentation.cut_prior.follow_starts``).
CARROT_LABELS_MIN = 36
CARROT_CUTS_MIN = 18


@pytest.mark.skipif(_CARROT is not None, reason=f"real demonstrations absent: {_CARROT}")
def test_carrot_with_learning_off_keeps_its_labels_and_cuts(tmp_path: Path) -> None:
    """Every session held out in turn: the phases' labels, and the cuts where the
    labeller put them (after the pause that ends the reach)."""
    path = tmp_path / "real.json"
    assert real.main(["--tasks", "carrot", "--rows", "learn-off", "--json", str(path)]) == 0
    (row,) = json.loads(path.read_text())["tasks"]["carrot"]["rows"]
    assert (row["phases"], row["cuts"]) == (36, 24)
    assert row["labels_correct"] >= CARROT_LABELS_MIN
    assert row["cuts_correct"] >= CARROT_CUTS_MIN


def _at_default(task_name: str, name: str, removed: str | None = None) -> list[str]:
    """Labels of the merged spans of recording ``name`` of a task, segmented with the
    library of its fold (trained on the other recordings; without the primitive
    ``removed``) and learning on."""
    task = load_task(task_name, data_dir())
    recs = [resample(r, ENGINE_DT_S) for r in task.recordings]
    idx = [r.name for r in recs].index(name)
    fold = next(f for f, ids in enumerate(task.folds) if idx in ids)
    library = real.train_library(real.training_pieces(task, recs, fold), ENGINE_DT_S)
    library = [p for p in library if p.name != removed]
    result = engine.segment(recs[idx].positions, recs[idx].dt, library, engine.SegmentOptions())
    return [s.label for s in merge_spans(real.spans_of(result.segments, recs[idx].dt))]


def _carrot_at_default(name: str, removed: str | None = None) -> list[str]:
    return _at_default("carrot", name, removed)


@pytest.mark.skipif(_CARROT is not None, reason=f"real demonstrations absent: {_CARROT}")
def test_a_retract_beside_the_rest_learned_after_it_is_not_learned_too(monkeypatch) -> None:
    """carrot-02 ends with a retract the library fits loosely and a rest it lacks. Once
    the rest is learned, the retract beside it would come back as new (the other half
    of one new movement) unless a new piece beside a piece of a primitive learned in the
    run pays as a new piece after a new one does."""
    assert _carrot_at_default("carrot-02")[-1] == "retract"
    monkeypatch.setattr(search, "NEW_BESIDE_SOURCE", None)
    assert _carrot_at_default("carrot-02")[-1].startswith("new")


@pytest.mark.skipif(_CARROT is not None, reason=f"real demonstrations absent: {_CARROT}")
def test_a_new_piece_that_cannot_be_learned_does_not_stop_the_next_from_being_learned() -> None:
    """carrot-08 without the retract primitive: the first new piece of the novelty
    search, the 0.9 s before the reach, comes back as new after its primitive is learned
    (that primitive does not take it); the retract, a later new piece of the same
    search, is still learned instead of being left to the grate."""
    assert _carrot_at_default("carrot-08", removed="retract")[-1].startswith("new")


@pytest.mark.skipif(_CARROT is not None, reason=f"real demonstrations absent: {_CARROT}")
def test_a_retract_is_not_explained_by_the_reach_mirrored(monkeypatch) -> None:
    """carrot-05 without the retract primitive: the reach fits the retract within the
    noise with its goal offsets reversed; the priors make such a fit explain nothing, so
    the retract is learned."""
    assert _carrot_at_default("carrot-05", removed="retract")[-1].startswith("new")
    monkeypatch.setattr(explained, "PRIOR_LIMIT", None)
    assert _carrot_at_default("carrot-05", removed="retract")[-1] == "reach"


@pytest.mark.skipif(_WIPING is not None, reason=f"real demonstrations absent: {_WIPING}")
def test_an_approach_from_rest_is_not_taken_by_circles_seen_only_under_way(monkeypatch) -> None:
    """wiping-2 without the approach primitive: the wiping circles, a limit cycle whose
    demonstrations all start and end at speed, fitted the approach from the rest at the
    recording's start; refused there, the approach is learned."""
    assert _at_default("wiping", "wiping-2", removed="approach")[0].startswith("new")
    monkeypatch.setattr(matcher, "under_way", lambda primitive: (False, False))
    assert _at_default("wiping", "wiping-2", removed="approach")[0] == "wipe"
