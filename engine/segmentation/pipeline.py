"""``segment``: the whole method of the paper on one recording.

Step 1 finds candidate cuts (:mod:`engine.segmentation.candidates`), Step 2 scores pieces
against the library (:mod:`engine.matching.matcher`), the search
(:mod:`engine.segmentation.search`) picks the cuts, and Step 3 learns pieces that match
nothing (:mod:`engine.primitives.completion`), after which the search continues with the
grown library, so later occurrences of the new movement are recognised as the learned
primitive.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError, LibraryMismatchError
from engine.kinematics import smoothed_velocity, velocity_profile
from engine.matching.matcher import PHASE_OFFSETS, LibraryMatcher
from engine.matching.matches import PieceMatches
from engine.matching.scoring import length_scale
from engine.primitives.completion import learn_primitive, piece_evidence
from engine.primitives.primitive import Primitive
from engine.segmentation import repeats, search
from engine.segmentation.candidates import local_minima
from engine.segmentation.confidence import confidence_fields
from engine.segmentation.cut_off import cut_off, partial_fit
from engine.segmentation.cut_prior import cut_costs, stopped_at
from engine.segmentation.dtw import dtw_segment
from engine.segmentation.explained import explained_samples
from engine.segmentation.handover import finish_movements
from engine.segmentation.new_edges import shed_known_movement, widen_new_piece
from engine.segmentation.repeats import first_repetition, novel_part, stops_end_movements
from engine.segmentation.reported_cuts import reported_cuts
from engine.segmentation.rests import merge_rests
from engine.segmentation.result import Segment, SegmentationResult, SegmentOptions
from engine.segmentation.search import (
    NEW,
    Piece,
    SearchParams,
    global_search,
    greedy_step,
    new_piece,
    refine_cuts,
)
from engine.segmentation.stretched import stretched_novelty
from engine.segmentation.window import (
    MIN_SMOOTHING,
    Window,
    candidate_smoothing,
    segment_window,
)

FloatArray = NDArray[np.float64]
Progress = Callable[[float], None]
#: A cut-off piece's partial fit: the piece and the library's matches of it, or ``None``.
Partial = Callable[[Piece], tuple[Piece, PieceMatches] | None]

#: Most primitives one run may learn.
MAX_LEARNED = 20
#: A new piece may not lie wholly in samples that the search without new pieces explains
#: with library pieces of misfit (reduced chi-square) below this
#: (:mod:`engine.segmentation.explained`). Such a "new" piece only
#: won because one piece across a blend of two library movements is cheaper than a cut
#: there (the extent-relative noise model favours long pieces), not because nothing
#: explains it. ``None`` turns the check off. Complete-library true matches have misfit
#: median ~0.2; on Table 2 (seeds 0-2, 120 sequences per variant) 0.4 and 0.5 act alike,
#: 0.6 starts to refuse real new movements.
VERIFY_MISFIT: float | None = 1.0
#: Look for a new movement done twice in a row inside a new piece (`repeats.py`).
SPLIT_REPEATS = True
#: Still stretches join the neighbouring segment (:mod:`engine.segmentation.rests`).
MERGE_RESTS = True
#: A primitive learned in the run may not take a piece that the given library fits with
#: a misfit below this (see :class:`engine.matching.matcher.LibraryMatcher`).
LOCK_MISFIT: float | None = 0.5
#: A piece that starts at a stop (:func:`~engine.segmentation.cut_prior.stopped_at`) is
#: fitted at most ``STILL_OFFSET`` (a movement's slow start) into a movement: one under
#: way has not stopped (docs/decisions.md: squiggle-hi was the middle of squiggle-long).
OFFSETS_ONLY_MOVING = True
STILL_OFFSET = 0.07


def validate_recording(y: FloatArray, dt: float, min_duration: float) -> FloatArray:
    """Check shape, finiteness and length (at least ``min_duration`` s) of a recording.

    Returns it as float64, shape (n_samples, n_dof).
    """
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[1] < 1:
        raise InvalidTrajectoryError(f"positions must have shape (n_samples, n_dof), got {y.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")
    if not np.all(np.isfinite(y)):
        bad = int(np.argwhere(~np.isfinite(y))[0, 0])
        raise InvalidTrajectoryError(f"positions contain NaN or infinity (first at sample {bad})")
    min_len = int(np.ceil(min_duration / dt)) + 1
    if y.shape[0] < min_len:
        raise InvalidTrajectoryError(
            f"recording has {y.shape[0]} samples ({(y.shape[0] - 1) * dt:.3f} s); the shortest "
            f"segment is {min_duration:.3g} s"
        )
    return y


def segment(
    positions: FloatArray,
    dt: float,
    library: Sequence[Primitive],
    options: SegmentOptions | None = None,
    *,
    progress: Progress | None = None,
) -> SegmentationResult:
    """Segment a recording into primitives of ``library`` and new ones.

    Parameters
    ----------
    positions : ndarray, shape (n_samples, n_dof)
        Uniformly sampled positions in any length unit.
    dt : float
        Sample period in seconds.
    library : sequence of Primitive
        Primitives with ``n_dof`` degrees of freedom; may be empty if ``options.learn``.
    options : SegmentOptions, optional
    progress : callable, optional
        Called with the fraction done, in [0, 1].

    Returns
    -------
    SegmentationResult
    """
    options = options or SegmentOptions()
    window = segment_window(library, options)
    min_duration, max_duration = window.shortest, window.longest
    y = validate_recording(positions, dt, min_duration)
    for p in library:
        if p.n_dof != y.shape[1]:
            raise LibraryMismatchError(
                f"primitive {p.name!r} has {p.n_dof} DOF, the recording has {y.shape[1]}"
            )
    if not library and not (options.learn and options.method == "dmp"):
        raise LibraryMismatchError("the library is empty and learning is off")
    velocity = smoothed_velocity(y, dt)
    smoothing = candidate_smoothing(library, options)
    if smoothing == MIN_SMOOTHING:
        cands = local_minima(velocity_profile(velocity, dt))
    else:  # slower movements: candidates at their own time scale
        slow = smoothed_velocity(y, dt, smoothing=smoothing)
        cands = local_minima(velocity_profile(slow, dt, smoothing=smoothing))
    n = y.shape[0]
    nodes = np.unique(np.concatenate([[0], cands, [n - 1]])).astype(np.int64)
    params = SearchParams(
        min_len=int(np.ceil(min_duration / dt)) + 1,
        max_len=int(np.floor(max_duration / dt)) + 1,
        dt=dt,
        threshold=search.THRESHOLD if options.threshold is None else options.threshold,
        new_noise=_borrowed_noise(library),
    )
    if options.method == "dtw":
        pieces_dtw = dtw_segment(y, dt, list(library), nodes, params.min_len, params.max_len)
        segs = tuple(
            _segment_of(
                p.start,
                p.end,
                n,
                dt,
                library[p.primitive],
                False,
                p.score,
                0.0,
                np.zeros((y.shape[1], 3)),
                last=i == len(pieces_dtw) - 1,
            )
            for i, p in enumerate(pieces_dtw)
        )
        if progress:
            progress(1.0)
        return SegmentationResult(
            segs, (), cands, np.full(cands.shape[0], np.nan), n, dt, info=_info(window, smoothing)
        )

    matcher = library_matcher(y, dt, library, options, window=window, velocity=velocity)
    n_lib = len(library)
    noise = _borrowed_noise(library)
    learned: list[Primitive] = []

    def learn(piece: Piece) -> int:
        key = f"new-{len(learned) + 1}"
        prim = learn_primitive(
            y[piece.start : piece.end + 1],
            dt,
            name=key,
            key=key,
            noise=noise,
            n_basis=options.n_basis,
        )
        learned.append(prim)
        matcher.add(prim, cache=False)
        return len(matcher.primitives) - 1

    def partial(piece: Piece) -> tuple[Piece, PieceMatches] | None:
        """A new piece the recording's end cuts off, as the beginning of a movement."""
        if not matcher.primitives or not cut_off(matcher.velocity, piece):
            return None
        return partial_fit(matcher, library, learned, piece, window)

    if options.search == "global":
        pieces, costs, tail = _global(matcher, nodes, params, options, learn, partial, progress)
        # a cut-off last piece keeps its start: its partial fit is not the matcher's
        body = pieces[:-1] if tail is not None else pieces
        moved = finish_movements(matcher, body, nodes, params, cut_cost=costs)
        pieces = moved + pieces[len(body) :]
    else:
        pieces, tail = _greedy(matcher, nodes, params, options, learn, partial, progress, n)
    if options.refine:
        pieces = refine_cuts(matcher, pieces, params)
    cuts = reported_cuts(
        pieces, matcher.primitives, matcher.velocity, dt, overlaps=options.search == "global"
    )
    segs = []
    for i, p in enumerate(pieces):
        prim = matcher.primitives[p.primitive]
        seg = _segment_of(
            cuts[i],
            cuts[i + 1],
            n,
            dt,
            prim,
            p.primitive >= n_lib,
            p.score,
            p.tau,
            p.theta,
            last=i == len(pieces) - 1,
            phase0=p.phase0,
        )
        fit = {"fit_start": int(p.start), "fit_end": int(p.end)}
        matches = tail if tail is not None and i == len(pieces) - 1 else None
        segs.append(replace(seg, **fit, **_labelled(matcher, p, params, options, matches)))
    if MERGE_RESTS:
        segs = merge_rests(segs, matcher.velocity, dt)
    scores = _candidate_scores(matcher, cands, pieces, params)
    if progress:
        progress(1.0)
    used = {p.primitive for p in pieces}
    kept = tuple(pr for j, pr in enumerate(learned) if n_lib + j in used)
    return SegmentationResult(
        tuple(segs), kept, cands, scores, n, dt, info=_info(window, smoothing)
    )


def library_matcher(
    y: FloatArray,
    dt: float,
    library: Sequence[Primitive],
    options: SegmentOptions,
    *,
    window: Window | None = None,
    velocity: FloatArray | None = None,
) -> LibraryMatcher:
    """The :class:`LibraryMatcher` that :func:`segment` scores ``y`` with, library added.

    ``window`` defaults to :func:`segment_window` of the library and options.
    """
    window = segment_window(library, options) if window is None else window
    velocity = smoothed_velocity(y, dt) if velocity is None else velocity
    # Pieces that start part-way into a movement (co-articulation) only in the global
    # search: its per-segment penalty keeps such partial fits from splitting whole
    # movements, the greedy rule has no such brake.
    offsets = PHASE_OFFSETS if options.search == "global" else (0.0,)
    ruled = OFFSETS_ONLY_MOVING and len(offsets) > 1
    moving = ~stopped_at(velocity, np.arange(y.shape[0]), dt) if ruled else None
    matcher = LibraryMatcher(
        y,
        dt,
        length_scale(y, dt),
        min_duration=window.shortest,
        max_duration=window.discrete,
        rhythmic_max_duration=window.longest,
        durations=window.durations,
        phase_offsets=offsets,
        velocity=velocity,
        moving=moving,
        still_offset=STILL_OFFSET,
        lock_misfit=LOCK_MISFIT if library else None,
    )
    matcher.extend(library)
    return matcher


def _labelled(
    matcher: LibraryMatcher,
    piece: Piece,
    params: SearchParams,
    options,
    matches: PieceMatches | None = None,
) -> dict:
    """The confidence fields of a segment; ``matches``: its fits, if not the matcher's."""
    pm = matches or matcher.match(int(piece.start), np.array([int(piece.end)]))
    return confidence_fields(
        pm,
        piece.primitive,
        matcher.primitives,
        matcher.calibration,
        params.dt,
        threshold=params.threshold,
        penalty_gap=params.new_penalty - params.penalty,
        min_confidence=options.min_confidence,
    )


def _info(window: Window, smoothing: float) -> dict:
    """What a run chose for itself: its window of durations and candidate time scale."""
    return {"window": [window.shortest, window.longest], "smoothing": float(smoothing)}


def _global(
    matcher, nodes, params, options, learn, partial: Partial, progress
) -> tuple[list[Piece], FloatArray, PieceMatches | None]:
    """The global search's pieces, learning as it goes, the cut costs it used, and the
    library's matches of a last piece the recording cuts off (labelled by its partial
    fit, not learned; ``None`` if there is none)."""
    split_at_stops = repeats.SPLIT_AT_STOPS and stops_end_movements(matcher.primitives)
    sources: dict[int, tuple[int, int]] = {}  # learned primitive: the piece it came from
    if not matcher.primitives:
        # Nothing to compare a new piece with yet: the first primitive is the first
        # piece, cut where the model evidence is largest (Step 3 of the paper).
        end = _evidence_end(matcher, nodes, 0, params, options)
        sources[learn(new_piece(0, end, matcher.y.shape[1]))] = (0, end)
    mean_duration = float(np.mean([p.duration for p in matcher.primitives]))
    costs = cut_costs(matcher.velocity, nodes, params.dt, mean_duration)
    learned = 0
    proposed: set[tuple[int, int]] = set()
    while learned <= MAX_LEARNED:
        explained = None
        if options.learn and VERIFY_MISFIT is not None:
            explained = explained_samples(
                matcher,
                global_search(matcher, nodes, params, allow_new=False, cut_cost=costs),
                matcher.y.shape[0],
                VERIFY_MISFIT,
            )
        pieces = global_search(
            matcher,
            nodes,
            params,
            allow_new=options.learn,
            explained=explained,
            cut_cost=costs,
            sources=sources,
        )
        new = [p for p in pieces if p.primitive == NEW]
        fresh = [p for p in new if (p.start, p.end) not in proposed]
        if new and not fresh:
            break  # what was learned from each did not take it: they stay unexplained
        first = fresh[0] if fresh else None
        if first is None and explained is not None:
            first = stretched_novelty(matcher, nodes, pieces, explained, params)
        if first is None:
            return pieces, costs, None
        if (first.start, first.end) in proposed:
            break  # what was learned from it did not take it: it stays unexplained
        found = partial(first)
        if found is not None:  # the last piece, the beginning of a library movement
            if any(p.primitive == NEW for p in pieces[:-1]):
                break  # new pieces before it stay unexplained: the library's search stands
            return pieces[:-1] + [found[0]], costs, found[1]
        proposed.add((first.start, first.end))
        first = widen_new_piece(matcher, nodes, pieces, first, params, cut_cost=costs)
        first = shed_known_movement(matcher, nodes, first, params, cut_cost=costs)
        if SPLIT_REPEATS:
            first = first_repetition(matcher, nodes, first, params, n_basis=options.n_basis)
        if split_at_stops:
            first = novel_part(matcher, nodes, first, params)
        learned += 1
        sources[learn(first)] = (int(first.start), int(first.end))
        if progress:
            progress(0.5)
    return global_search(matcher, nodes, params, allow_new=False, cut_cost=costs), costs, None


def _greedy(
    matcher, nodes, params, options, learn, partial: Partial, progress, n
) -> tuple[list[Piece], PieceMatches | None]:
    pieces: list[Piece] = []
    tail = None
    start = 0
    while True:
        span = nodes - start
        ends = nodes[(span >= params.min_len - 1) & (span <= params.max_len - 1)]
        if ends.shape[0] == 0:
            break
        match, best = (
            greedy_step(matcher, start, ends, params) if matcher.primitives else (None, None)
        )
        new = None
        if match is None and options.learn:
            end = _evidence_end(matcher, nodes, start, params, options)
            new = new_piece(start, end, matcher.y.shape[1])
            runs_out = n - 1 - end < params.min_len - 1  # the last piece: it runs to the end
            found = partial(replace(new, end=n - 1)) if runs_out else None
            if found is not None:
                (match, tail), new = found, None
        if new is not None:
            idx = learn(new)
            fit = matcher.match_one(idx, start, np.array([end]))
            match = Piece(
                start,
                end,
                idx,
                float(fit.score[0]),
                float(fit.tau[0]),
                fit.theta[0],
                float(fit.misfit[0]),
                float(fit.phase0[0]),
            )
        elif match is None:
            match = best
        pieces.append(match)
        start = match.end
        if progress:
            progress(min(0.99, start / n))
    return pieces, tail


def _evidence_end(matcher, nodes, start, params, options) -> int:
    """Step 3's cut: the candidate end with the largest per-sample model evidence."""
    span = nodes - start
    ends = nodes[(span >= params.min_len - 1) & (span <= params.max_len - 1)]
    ev = np.array(
        [piece_evidence(matcher.y[start : e + 1], params.dt, n_basis=options.n_basis) for e in ends]
    )
    return int(ends[int(np.argmax(ev))])


def _borrowed_noise(library: Sequence[Primitive]) -> FloatArray | None:
    if not library:
        return None
    return np.median(np.stack([p.noise for p in library]), axis=0)


def _segment_of(
    start, end, n, dt, prim, learned, score, tau, theta, *, last, phase0: float = 0.0
) -> Segment:
    stop = n if last else end
    return Segment(
        start=int(start),
        end=int(stop),
        t_start=start * dt,
        t_end=stop * dt,
        primitive_key=prim.key or prim.name,
        primitive_name=prim.name,
        learned=bool(learned),
        score=float(score),
        tau=float(tau),
        goal=tuple(float(v) for v in theta[:, 0]),
        p0=tuple(float(v) for v in theta[:, 1]),
        # a rhythmic fit's third parameter is its amplitude, not a start velocity
        v0=() if prim.rhythmic else tuple(float(v) for v in theta[:, 2]),
        phase0=float(phase0),
        amplitude=tuple(float(v) for v in theta[:, 2]) if prim.rhythmic else (),
    )


def _candidate_scores(matcher, cands, pieces, params) -> FloatArray:
    """Best score of a piece from the start of the containing segment to each candidate."""
    out = np.full(cands.shape[0], np.nan)
    if not matcher.primitives:
        return out
    requests, slots = [], []
    for p in pieces:
        inside = np.nonzero((cands > p.start) & (cands <= p.end + params.max_len))[0]
        span = cands[inside] - p.start
        ok = inside[(span >= params.min_len - 1) & (span <= params.max_len - 1)]
        ok = ok[np.isnan(out[ok])]
        if ok.shape[0]:
            out[ok] = 0.0  # claimed by this piece (the first containing segment wins)
            requests.append((p.start, cands[ok]))
            slots.append(ok)
    for ok, pm in zip(slots, matcher.match_many(requests), strict=True):
        out[ok] = pm.best()[1]
    return out
