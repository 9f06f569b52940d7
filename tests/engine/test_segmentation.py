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
from fixtures.sequences import make_sequence

from .conftest import SEQUENCE_SEEDS

DT = drawing.DT
#: A cut is right when within 0.1 s of the true one (Table 2's tolerance).
TOLERANCE = int(round(0.1 / DT))
#: Seed of the held-out library, instances and sequences of the accuracy tests below: not
#: one of the seeds 0-9 the benchmarks report and the engine's constants are chosen on
#: (nor 10-15 of tests/benchmarks/test_accuracy.py).
HELD_OUT = 20
#: Sequences ``make_sequence(..., default_rng([HELD_OUT, k]))`` for these ``k``; all ten
#: are tested, none chosen for passing.
HELD_OUT_CASES = tuple(range(10))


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


@pytest.fixture(scope="module")
def held_out_library():
    """The ten drawing primitives trained on the demonstrations of seed HELD_OUT."""
    demos, dt = drawing.library_demonstrations(HELD_OUT)
    return [train_primitive(v, dt, name=k) for k, v in demos.items()]


@pytest.fixture(scope="module")
def held_out_sequence():
    """``held_out_sequence(k)``: paper-style sequence k of held-out instances of HELD_OUT."""
    instances = drawing.test_instances(HELD_OUT)
    return lambda k: make_sequence(instances, DT, np.random.default_rng([HELD_OUT, k]))


@pytest.mark.parametrize("k", HELD_OUT_CASES)
def test_global_search_gets_every_held_out_sequence_right(held_out_library, held_out_sequence, k):
    """Default options, complete library: every label and cut right, nothing learned."""
    seq = held_out_sequence(k)
    r = segment(seq.positions, DT, held_out_library)
    _check_partition(r, seq.positions.shape[0])
    assert _fully_correct(r, seq), (_cuts(r), _labels(r), seq.cuts, seq.labels)
    assert r.learned == () and not any(s.learned for s in r.segments)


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


#: Held-out cases the engine gets wrong today, with what goes wrong; strict, so a fix
#: shows up as an XPASS failure and the mark is removed.
LEARN_FAILS: dict[int, str] = {}


@pytest.mark.parametrize(
    "k",
    [
        pytest.param(k, marks=pytest.mark.xfail(strict=True, reason=LEARN_FAILS[k]))
        if k in LEARN_FAILS
        else k
        for k in HELD_OUT_CASES
    ],
)
def test_missing_primitive_is_learned_once_and_recognised_again(
    held_out_library, held_out_sequence, k
):
    """One primitive removed (drawn as the benchmark draws it): the run learns exactly one,
    it labels every occurrence of the missing one and nothing else, and every cut is right."""
    seq = held_out_sequence(k)
    rng = np.random.default_rng([HELD_OUT, k, 11])
    missing = seq.labels[int(rng.integers(0, len(seq.labels)))]
    lib = [p for p in held_out_library if p.name != missing]
    r = segment(seq.positions, DT, lib, SegmentOptions(learn=True))
    _check_partition(r, seq.positions.shape[0])
    assert len(r.learned) == 1 and r.learned[0].origin == "learned", r.learned
    new = r.learned[0].key
    expected = [new if lab == missing else lab for lab in seq.labels]
    got = [s.primitive_key if s.learned else s.primitive_name for s in r.segments]
    assert got == expected, (missing, got)
    assert all(abs(p - t) <= TOLERANCE for p, t in zip(_cuts(r), seq.cuts, strict=True)), (
        _cuts(r),
        seq.cuts,
    )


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
