"""``segment`` end to end on the 2D drawing fixtures (engine.segmentation.pipeline)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import InvalidTrajectoryError, LibraryMismatchError
from engine.primitives.training import train_primitive
from engine.segmentation.pipeline import segment
from engine.segmentation.replay import reproduce_segment
from engine.segmentation.result import SegmentOptions
from fixtures import drawing

from .conftest import SEQUENCE_SEEDS

DT = drawing.DT
#: A cut is right when within 0.1 s of the true one (Table 2's tolerance).
TOLERANCE = int(round(0.1 / DT))


def _check_partition(result, n: int) -> None:
    segs = result.segments
    assert segs[0].start == 0 and segs[-1].end == n == result.n_samples
    for a, b in zip(segs[:-1], segs[1:], strict=True):
        assert a.end == b.start
    for s in segs:
        assert s.start < s.end
        assert s.t_start == pytest.approx(s.start * DT) and s.t_end == pytest.approx(s.end * DT)


def _labels(result) -> list[str]:
    return [s.primitive_name for s in result.segments]


def _cuts(result) -> list[int]:
    return [s.end for s in result.segments[:-1]]


def _fully_correct(result, seq) -> bool:
    return (
        _labels(result) == list(seq.labels)
        and len(seq.cuts) == len(_cuts(result))
        and all(abs(p - t) <= TOLERANCE for p, t in zip(_cuts(result), seq.cuts, strict=True))
    )


@pytest.mark.parametrize("seed", SEQUENCE_SEEDS)
def test_segments_are_sorted_contiguous_and_cover_the_recording(
    global_results, paper_sequence, seed
):
    """Segments run 0 .. n_samples, each starting where the previous one ended."""
    _check_partition(global_results[seed], paper_sequence(seed).positions.shape[0])


def test_global_search_recovers_labels_and_cuts(global_results, paper_sequence):
    """On 3 fixed paper-style sequences: all labels right; >= 2 of 3 with every cut in 0.1 s."""
    correct = [_fully_correct(global_results[s], paper_sequence(s)) for s in SEQUENCE_SEEDS]
    for s in SEQUENCE_SEEDS:
        assert _labels(global_results[s]) == list(paper_sequence(s).labels), s
        assert not any(seg.learned for seg in global_results[s].segments)
    assert sum(correct) >= 2, correct


def test_result_reports_candidates_and_their_scores(global_results, paper_sequence):
    """Candidates are sorted interior samples with one score slot each; the dict is JSON-ready."""
    r = global_results[SEQUENCE_SEEDS[0]]
    n = paper_sequence(SEQUENCE_SEEDS[0]).positions.shape[0]
    assert np.all(np.diff(r.candidates) > 0) and r.candidates[0] > 0 and r.candidates[-1] < n - 1
    assert r.candidate_scores.shape == r.candidates.shape
    doc = r.to_dict()
    assert doc["n_samples"] == n and doc["sample_rate"] == pytest.approx(100.0)
    assert len(doc["segments"]) == len(r.segments)


def test_recognised_segments_are_reproduced(drawing_library, global_results, paper_sequence):
    """reproduce_segment regenerates each segment within 10 % RMS of its extent."""
    seed = SEQUENCE_SEEDS[0]
    y = paper_sequence(seed).positions
    by_key = {p.key: p for p in drawing_library}
    for s in global_results[seed].segments:
        r = reproduce_segment(by_key[s.primitive_key], s, DT)
        obs = y[s.start : s.end]
        assert r.shape == obs.shape
        rms = np.sqrt(np.mean((r - obs) ** 2))
        assert rms < 0.1 * np.ptp(obs, axis=0).max(), s


@pytest.fixture(scope="module")
def base(global_results, paper_sequence):
    """The sequence of seed 0 and its global-search segmentation in metres."""
    seed = SEQUENCE_SEEDS[0]
    return paper_sequence(seed), global_results[seed]


def test_invariant_to_a_unit_change(drawing_demonstrations, base):
    """Recording and library in millimetres give the same labels and cuts as in metres."""
    seq, ref = base
    lib_mm = [
        train_primitive([1000 * d for d in v], DT, name=k)
        for k, v in drawing_demonstrations.items()
    ]
    r = segment(1000 * seq.positions, DT, lib_mm)
    assert _labels(r) == _labels(ref)
    assert _cuts(r) == _cuts(ref)


def test_invariant_to_a_constant_position_offset(drawing_library, base):
    """Adding (0.5, -0.3) m to every sample leaves labels and cuts unchanged."""
    seq, ref = base
    r = segment(seq.positions + np.array([0.5, -0.3]), DT, drawing_library)
    assert _labels(r) == _labels(ref)
    assert _cuts(r) == _cuts(ref)


def test_greedy_search_runs_and_covers(drawing_library, paper_sequence):
    """The paper's sequential search partitions a 2-segment sequence and labels it right."""
    seq = paper_sequence(0, n_segments=2)
    r = segment(seq.positions, DT, drawing_library, SegmentOptions(search="greedy"))
    _check_partition(r, seq.positions.shape[0])
    assert _labels(r) == list(seq.labels)


def test_dtw_method_runs_and_covers(drawing_library, paper_sequence):
    """The DTW baseline partitions the sequence; scores are negated distances (<= 0)."""
    seq = paper_sequence(0, n_segments=2)
    r = segment(seq.positions, DT, drawing_library, SegmentOptions(method="dtw", learn=False))
    _check_partition(r, seq.positions.shape[0])
    assert all(s.score <= 0 and not s.learned for s in r.segments)
    assert r.learned == ()


def _occurrence_segments(result, seq, name):
    """The predicted segment that overlaps each true occurrence of ``name`` most."""
    b = seq.boundaries
    out = []
    for i, lab in enumerate(seq.labels):
        if lab == name:
            ov = [max(0, min(b[i + 1], s.end) - max(b[i], s.start)) for s in result.segments]
            out.append(result.segments[int(np.argmax(ov))])
    return out


def _learn_run(drawing_library, seq, missing, search):
    lib = [p for p in drawing_library if p.name != missing]
    return segment(seq.positions, DT, lib, SegmentOptions(learn=True, search=search))


#: (sequence seed, primitive left out of the library) where learning works now.
LEARN_CASE = (1, "line")


def test_missing_primitive_gets_a_learned_label(drawing_library, paper_sequence):
    """Seed 1 without "line": its occurrence carries a learned label, the others do not."""
    seed, missing = LEARN_CASE
    seq = paper_sequence(seed)
    lib = [p for p in drawing_library if p.name != missing]
    r = segment(seq.positions, DT, lib, SegmentOptions(learn=True))
    _check_partition(r, seq.positions.shape[0])
    occ = _occurrence_segments(r, seq, missing)
    assert occ and all(s.learned for s in occ)
    assert len({s.primitive_key for s in occ}) == 1
    learned = {p.key: p for p in r.learned}
    assert occ[0].primitive_key in learned and learned[occ[0].primitive_key].origin == "learned"
    for name in set(seq.labels) - {missing}:
        for s in _occurrence_segments(r, seq, name):
            assert not s.learned and s.primitive_name == name


# --- bad input ---------------------------------------------------------------------


def test_nan_in_recording_raises(drawing_library):
    """A NaN sample raises InvalidTrajectoryError."""
    y = np.zeros((200, 2))
    y[17, 1] = np.nan
    with pytest.raises(InvalidTrajectoryError, match="17"):
        segment(y, DT, drawing_library)


def test_wrong_number_of_dof_raises(drawing_library):
    """A 3-DOF recording against a 2-DOF library raises LibraryMismatchError."""
    with pytest.raises(LibraryMismatchError):
        segment(np.zeros((200, 3)), DT, drawing_library)


def test_too_short_recording_raises(drawing_library):
    """A recording shorter than the shortest segment (0.3 s) raises InvalidTrajectoryError."""
    with pytest.raises(InvalidTrajectoryError):
        segment(np.zeros((20, 2)), DT, drawing_library)


@pytest.mark.parametrize("bad_dt", [0.0, -0.01, np.nan])
def test_bad_sample_period_raises(drawing_library, bad_dt):
    """dt must be a positive number of seconds."""
    with pytest.raises(InvalidTrajectoryError):
        segment(np.zeros((200, 2)), bad_dt, drawing_library)


def test_empty_library_without_learning_raises():
    """No primitives and learning off raises LibraryMismatchError."""
    with pytest.raises(LibraryMismatchError):
        segment(np.zeros((200, 2)), DT, [], SegmentOptions(learn=False))


def test_empty_library_with_dtw_raises():
    """The DTW baseline cannot learn, so an empty library raises LibraryMismatchError."""
    with pytest.raises(LibraryMismatchError):
        segment(np.zeros((200, 2)), DT, [], SegmentOptions(method="dtw"))


def test_engine_errors_are_value_errors():
    """Callers catching ValueError also catch bad-input errors."""
    assert issubclass(InvalidTrajectoryError, ValueError)
    assert issubclass(LibraryMismatchError, ValueError)
