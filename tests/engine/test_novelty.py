"""Learning only what the library cannot explain.

(:mod:`engine.segmentation.pipeline`, :mod:`engine.segmentation.search`)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import length_scale
from engine.segmentation import explained
from engine.segmentation import pipeline as segmentation
from engine.segmentation.explained import explained_samples, sample_misfits
from engine.segmentation.pipeline import segment
from engine.segmentation.result import SegmentOptions
from engine.segmentation.search import (
    EXPLAINED_SHARE,
    NEW,
    Piece,
    SearchParams,
    best_piece,
    global_search,
)
from fixtures import drawing
from fixtures.sequences import make_sequence

DT = drawing.DT


def _table2_sequence(held_out_instances, k: int, variant: str = "paper"):
    """Sequence ``k`` of Table 2's seed 0 (``benchmarks.table2.build_sequences``)."""
    rng = np.random.default_rng([0, k, 7])
    return make_sequence(held_out_instances, DT, rng, variant=variant)


def _matcher_and_nodes(seq, library):
    from engine.segmentation.candidates import candidate_points

    y = seq.positions
    matcher = LibraryMatcher(y, DT, length_scale(y, DT), min_duration=0.3, max_duration=3.0)
    matcher.extend(library)
    nodes = np.unique(np.concatenate([[0], candidate_points(y, DT), [y.shape[0] - 1]]))
    params = SearchParams(min_len=31, max_len=301, dt=DT)
    return matcher, nodes.astype(np.int64), params


def test_no_new_piece_inside_explained_samples(drawing_library, held_out_instances):
    """With ``explained`` set around a new piece, no new piece lies wholly inside it."""
    seq = _table2_sequence(held_out_instances, 2)
    lib = [p for p in drawing_library if p.name != "squiggle-long"]
    matcher, nodes, params = _matcher_and_nodes(seq, lib)
    pieces = global_search(matcher, nodes, params, allow_new=True)
    new = [p for p in pieces if p.primitive == NEW]
    assert new
    explained = np.zeros(seq.positions.shape[0], dtype=bool)
    a, b = new[0].start - 20, new[0].end + 20
    explained[a:b] = True
    again = global_search(matcher, nodes, params, allow_new=True, explained=explained)
    assert not [p for p in again if p.primitive == NEW and a <= p.start and p.end <= b]
    # nothing explained: the same answer as without the mask
    free = global_search(matcher, nodes, params, allow_new=True, explained=np.zeros_like(explained))
    assert [(p.start, p.end, p.primitive) for p in free] == [
        (p.start, p.end, p.primitive) for p in pieces
    ]


def test_explained_marks_the_samples_of_well_fitting_pieces(monkeypatch):
    """Samples start .. end - 1 of each piece carry its verdict; the last sample the last's
    (each piece's mean alone, ``LOCAL_WINDOW = None``; no prior check, no matcher)."""
    monkeypatch.setattr(explained, "LOCAL_WINDOW", None)
    monkeypatch.setattr(explained, "PRIOR_LIMIT", None)
    pieces = [
        Piece(0, 4, 0, 0.0, 1.0, np.zeros((1, 3)), misfit=0.2),
        Piece(4, 7, 1, 0.0, 1.0, np.zeros((1, 3)), misfit=0.9),
        Piece(7, 9, 0, 0.0, 1.0, np.zeros((1, 3)), misfit=0.1),
    ]
    out = explained_samples(None, pieces, 10, 0.5)
    assert out.tolist() == [True] * 4 + [False] * 3 + [True] * 3


def _one_piece(drawing_library, name: str, reverse: bool):
    """A demonstration of ``name`` (reversed in time if ``reverse``), the matcher of it
    with that primitive alone, and its one piece."""
    primitive = next(p for p in drawing_library if p.name == name)
    demos, _ = drawing.library_demonstrations(0)
    y = demos[name][0][::-1].copy() if reverse else demos[name][0]
    matcher = LibraryMatcher(y, DT, length_scale(y, DT), min_duration=0.3, max_duration=3.0)
    matcher.extend([primitive])
    return matcher, best_piece(matcher.match(0, np.array([y.shape[0] - 1])), 0)


def test_a_mirrored_fit_explains_nothing_however_small_its_misfit(drawing_library, monkeypatch):
    """``line`` drawn backwards: per-DOF goal scaling fits it within the noise (the goal
    offsets flip sign), but no demonstration of ``line`` went that way, so the priors
    cost far more than ``PRIOR_LIMIT`` and none of its samples is explained; the line
    drawn forwards is."""
    matcher, mirrored = _one_piece(drawing_library, "line", reverse=True)
    n = matcher.y.shape[0]
    assert mirrored.misfit < 0.5
    assert explained.prior_cost(matcher, mirrored) > 3 * explained.PRIOR_LIMIT
    assert not np.any(explained_samples(matcher, [mirrored], n, 1.0))
    matcher_fwd, forward = _one_piece(drawing_library, "line", reverse=False)
    assert explained.prior_cost(matcher_fwd, forward) < explained.PRIOR_LIMIT
    assert np.all(explained_samples(matcher_fwd, [forward], matcher_fwd.y.shape[0], 1.0))
    monkeypatch.setattr(explained, "PRIOR_LIMIT", None)
    assert np.all(explained_samples(matcher, [mirrored], n, 1.0))


def test_a_piece_explains_only_the_samples_it_fits(
    drawing_library, held_out_instances, monkeypatch
):
    """Library pieces stretched over a movement the library lacks keep mean misfits below
    the limit, yet most of the missing movement's samples are not explained: a new piece
    may lie there (the local criterion on every piece, ``LONG_RATIO = 0``)."""
    monkeypatch.setattr(explained, "LOCAL_WINDOW", 0.4)
    monkeypatch.setattr(explained, "LONG_RATIO", 0.0)
    seq = _table2_sequence(held_out_instances, 1)
    lib = [p for p in drawing_library if p.name != "squiggle-long"]
    matcher, nodes, params = _matcher_and_nodes(seq, lib)
    pieces = global_search(matcher, nodes, params, allow_new=False)
    n = seq.positions.shape[0]
    whole = np.zeros(n, dtype=bool)
    for p in pieces:
        whole[p.start : p.end] = p.misfit < 1.0
    whole[-1] = pieces[-1].misfit < 1.0
    local = explained_samples(matcher, pieces, n, 1.0)
    assert not np.any(local & ~whole)  # never more than the pieces' means allow
    for p in pieces:
        chi = sample_misfits(matcher, p)
        assert np.mean(chi) == pytest.approx(p.misfit, rel=0.35)
    b = seq.boundaries
    k = seq.labels.index("squiggle-long")
    missing = slice(b[k], b[k + 1])
    assert np.mean(whole[missing]) == 1.0  # the pieces' means hide it
    assert np.mean(local[missing]) < EXPLAINED_SHARE


def test_only_a_piece_long_for_its_primitive_is_judged_locally(drawing_library):
    """A fitted movement over ``LONG_RATIO`` times the primitive's median demonstrated
    duration is long; one of ordinary length, or with no record of its demonstrations,
    is not."""
    prim = drawing_library[0]
    median = float(np.median(prim.demonstrations.durations))

    def piece(duration: float) -> Piece:
        return Piece(0, 100, 0, 0.0, 1.0 / duration, np.zeros((prim.n_dof, 3)), misfit=0.5)

    assert explained.is_long(prim, piece(1.05 * explained.LONG_RATIO * median))
    assert not explained.is_long(prim, piece(0.95 * explained.LONG_RATIO * median))
    assert not explained.is_long(prim, piece(median))
    bare = dataclasses.replace(prim, demonstrations=None)
    assert not explained.is_long(bare, piece(3.0 * explained.LONG_RATIO * median))


@pytest.mark.parametrize(("seed", "k"), [(25, 17), (28, 0)])
def test_a_movement_hidden_under_a_long_library_piece_is_learned(seed, k, monkeypatch):
    """Co-articulated Table 2 sequences of seeds no constant was chosen on, semicircle-lt
    missing. Judged by its mean alone, a library piece stretched over it hides it and
    nothing is learned there; judged locally, as a piece long for its primitive is, it is
    learned and the whole sequence comes out right."""
    from benchmarks.metrics import assign_segments, score_sequence
    from benchmarks.table2 import build_sequences
    from engine.primitives.training import train_primitive

    demos, dt = drawing.library_demonstrations(seed)
    lib = [train_primitive(v, dt, name=n) for n, v in demos.items() if n != "semicircle-lt"]
    seq = build_sequences(20, seed, "coarticulated")[k]
    assert "semicircle-lt" in seq.labels

    def run():
        r = segment(seq.positions, DT, lib, SegmentOptions(learn=True))
        owners = assign_segments(r.segments, seq.boundaries)
        hidden = [s for s, lab in zip(owners, seq.labels, strict=True) if lab == "semicircle-lt"]
        score = score_sequence(r.segments, seq.boundaries, seq.labels, DT, missing="semicircle-lt")
        return all(s.learned for s in hidden), score.sequence_correct

    assert run() == (True, True)
    monkeypatch.setattr(explained, "LOCAL_WINDOW", None)
    assert run() == (False, False)


def test_a_window_extent_is_at_most_the_pieces(drawing_library, held_out_instances):
    """Per-sample misfits with the noise at the extent within a window are never below
    those at the piece's extent, and equal them once the window spans the piece from
    every sample."""
    seq = _table2_sequence(held_out_instances, 1)
    matcher, nodes, params = _matcher_and_nodes(seq, drawing_library)
    for p in global_search(matcher, nodes, params, allow_new=False):
        whole = sample_misfits(matcher, p)
        span = (p.end - p.start + 1) * DT
        assert np.all(sample_misfits(matcher, p, window=0.5 * span) >= whole * (1 - 1e-12))
        np.testing.assert_allclose(sample_misfits(matcher, p, window=2.0 * span), whole)


def test_a_long_piece_is_judged_at_the_extent_of_one_movement(monkeypatch):
    """Co-articulated Table 2 seed 35 (no constant was chosen on it), sequence 12,
    squiggle-hi missing: a library piece stretched over it fits it within the noise at
    the whole piece's extent, not within the noise at the extent one demonstrated
    movement spans, and only the latter learns it and gets the sequence right."""
    from benchmarks.metrics import score_sequence
    from benchmarks.table2 import build_sequences
    from engine.primitives.training import train_primitive

    demos, dt = drawing.library_demonstrations(35)
    lib = [train_primitive(v, dt, name=n) for n, v in demos.items() if n != "squiggle-hi"]
    seq = build_sequences(20, 35, "coarticulated")[12]

    def right() -> bool:
        r = segment(seq.positions, DT, lib, SegmentOptions(learn=True))
        score = score_sequence(r.segments, seq.boundaries, seq.labels, DT, missing="squiggle-hi")
        return score.sequence_correct

    assert right()
    monkeypatch.setattr(explained, "EXTENT_WINDOW", None)
    assert not right()


def test_library_movements_teach_nothing(drawing_library, held_out_instances):
    """Table 2 seed 0, co-articulated sequence 10, complete library, learning on.

    Nothing is learned and every segment carries its primitive. Without the check the
    search took the blend of semicircle-dn and squiggle-v (library pieces of misfit
    below 0.5 cover it) for one new piece and learned it.
    """
    seq = _table2_sequence(held_out_instances, 10, "coarticulated")
    r = segment(seq.positions, DT, drawing_library, SegmentOptions(learn=True))
    assert r.learned == ()
    assert [s.primitive_name for s in r.segments] == list(seq.labels)


def test_check_can_be_turned_off(drawing_library, held_out_instances, monkeypatch):
    """With ``VERIFY_MISFIT = None`` the complete library learns spurious primitives on
    the co-articulated sequences of seed 0 that the check keeps out."""
    import engine
    from benchmarks.table2 import build_sequences

    seqs = build_sequences(20, 0, "coarticulated")

    def learned() -> int:
        opts = SegmentOptions(learn=True)
        return sum(
            len(engine.segment(q.positions, DT, drawing_library, opts).learned) for q in seqs
        )

    with_check = learned()
    monkeypatch.setattr(segmentation, "VERIFY_MISFIT", None)
    assert learned() > with_check


def test_missing_primitive_is_still_learned(drawing_library, held_out_instances):
    """The same sequence without squiggle-long: its occurrence is learned and labelled."""
    seq = _table2_sequence(held_out_instances, 2)
    lib = [p for p in drawing_library if p.name != "squiggle-long"]
    r = segment(seq.positions, DT, lib, SegmentOptions(learn=True))
    assert len(r.learned) >= 1
    b = seq.boundaries
    i = seq.labels.index("squiggle-long")
    ov = [max(0, min(b[i + 1], s.end) - max(b[i], s.start)) for s in r.segments]
    assert r.segments[int(np.argmax(ov))].learned


def test_new_piece_mostly_on_explained_samples_is_refused(drawing_library, held_out_instances):
    """More than EXPLAINED_SHARE of a new piece explained: refused; less: allowed."""
    from engine.segmentation.search import EXPLAINED_SHARE

    seq = _table2_sequence(held_out_instances, 2)
    lib = [p for p in drawing_library if p.name != "squiggle-long"]
    matcher, nodes, params = _matcher_and_nodes(seq, lib)
    new = [p for p in global_search(matcher, nodes, params, allow_new=True) if p.primitive == NEW]
    a, b = new[0].start, new[0].end
    n = seq.positions.shape[0]

    def with_share(share: float):
        explained = np.zeros(n, dtype=bool)
        explained[a : a + int(np.ceil(share * (b - a)))] = True
        pieces = global_search(matcher, nodes, params, allow_new=True, explained=explained)
        return [(p.start, p.end) for p in pieces if p.primitive == NEW]

    assert (a, b) not in with_share(min(1.0, EXPLAINED_SHARE + 0.1))
    assert (a, b) in with_share(EXPLAINED_SHARE - 0.25)


def test_a_slow_start_is_not_a_new_movement():
    """Coffee task (seed 0, co-articulated) without B: the recording's slow first 0.3 s
    stay part of A (a near-still stretch once looked precise enough to be learned as a
    primitive of its own; new pieces are valued at an extent of at least
    ``NEW_MIN_EXTENT`` length scales and rests join their neighbour)."""
    import engine
    from fixtures import kitchen

    demos, dt = kitchen.library_demonstrations(0)
    library = [engine.train_primitive(v, dt, name=k) for k, v in demos.items() if k != "B"]
    seq = kitchen.coffee_sequence(0, "coarticulated")
    r = segment(seq.positions, dt, library, SegmentOptions(learn=True))
    assert r.segments[0].primitive_name == "A" and not r.segments[0].learned
    assert r.segments[0].end > 0.5 / dt
