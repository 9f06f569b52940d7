"""Choosing the cuts: the paper's greedy sequential search and a global search.

Both work on the candidate cut points (nodes) and on the piece scores of a
:class:`~engine.matching.matcher.LibraryMatcher`. A piece runs from one node to a later one; the
node is shared: it is the last sample of one piece and the first of the next.

Objective of the global search
------------------------------
Dynamic programming over the nodes maximises, over all partitions of the recording::

    sum over pieces of   duration_s * score - PENALTY - cut cost at its end

``duration_s * score`` is the piece's log-likelihood per DOF in units of 1 / 100 Hz
samples ... made independent of the sample rate by measuring length in seconds; the
penalty per piece stops over-segmentation (every extra piece buys a fresh ``tau``,
goal and start); the cut cost (:mod:`engine.segmentation.cut_prior`) makes cuts where the recording
moves at full speed unlikely when its movements pause between each other. A piece may
also be *new*: it is then worth what its best primitive would be worth if that
primitive's misfit (reduced chi-square) sat exactly at the novelty threshold, minus
``NEW_PENALTY``; so a piece is new when no primitive explains it within the noise the
primitive showed in training (that noise scales with the piece's extent, taken as at
least ``NEW_MIN_EXTENT`` length scales of the recording). New pieces are learned one at
a time and the search is repeated (see :mod:`engine.segmentation.pipeline`); a piece mostly
inside samples that the library explains well may not be new (``explained``).

Greedy search
-------------
From the current start, every candidate end in the window is scored by its best
primitive; the end chosen is the one with the largest ``duration_s * (score -
BASELINE)``: the longest piece that stays well explained. (The paper's rule, the largest
per-sample score, prefers short pieces once ``tau`` and ``g`` are free.) If the chosen
piece's fit ``-misfit / 2`` is below the threshold, it is new (Step 3).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.kinematics import piece_extent
from engine.matching import priors
from engine.matching.matcher import LibraryMatcher, PieceMatches

FloatArray = NDArray[np.float64]

NEW = -1
PENALTY = 1.0
#: Default novelty threshold on the fit ``-misfit / 2`` (a reduced chi-square of 1.3).
THRESHOLD = -0.8
#: Price of a new piece beyond a library piece's (score-seconds); 0.9 chosen on seeds 0-9,
#: see docs/decisions.md (search.py, the price of a new piece).
NEW_PENALTY = 0.9
#: Extra cost of a new piece that follows another new piece, in score-seconds.
NEW_AFTER_NEW = 3.0
#: Extra cost of a new piece beside a piece of a primitive learned in this run
#: (``sources`` of :func:`global_search`), in score-seconds; ``None``: none.
NEW_BESIDE_SOURCE: float | None = 3.0
BASELINE = 0.5
#: A new piece's noise model uses an extent of at least this many length scales of the
#: recording (``LibraryMatcher.scale``): the noise a primitive learned is relative to
#: the extent of a movement, and without a floor a near-still stretch (a slow start)
#: looked precise enough to be worth a new primitive of its own.
NEW_MIN_EXTENT = 0.5
#: A new piece may not have more than this share of its samples explained well by the
#: library (``explained``): without the limit a new movement swallowed a well-fitted
#: neighbour (one piece instead of two saves a penalty and a cut).
EXPLAINED_SHARE = 0.75
#: Relative noise of a new piece's valuation when the library has none to lend.
DEFAULT_NEW_NOISE = 3e-3
NEW_PRIOR_SHARE = 0.0
#: Samples a cut may move from its candidate point when cuts are refined, in seconds.
REFINE_RADIUS = 0.15


@dataclass(frozen=True)
class Piece:
    """A chosen piece ``y[start : end + 1]`` and its best explanation.

    ``primitive`` indexes ``matcher.primitives``, or is :data:`NEW`.
    """

    start: int
    end: int
    primitive: int
    score: float
    tau: float
    theta: FloatArray
    misfit: float = float("nan")
    phase0: float = 0.0


def new_piece(start: int, end: int, n_dof: int, score: float = 0.0) -> Piece:
    """A new piece ``y[start : end + 1]`` of a recording with ``n_dof`` DOF: no primitive,
    no fit yet (``theta`` zeros of shape (n_dof, 3))."""
    return Piece(int(start), int(end), NEW, float(score), 0.0, np.zeros((n_dof, 3)))


@dataclass(frozen=True)
class SearchParams:
    """Window and objective of a search (lengths in samples, values in score-seconds)."""

    min_len: int
    max_len: int
    dt: float
    penalty: float = PENALTY
    new_penalty: float = NEW_PENALTY
    new_after_new: float = NEW_AFTER_NEW
    baseline: float = BASELINE
    threshold: float = THRESHOLD
    #: relative noise variance per DOF a learned primitive gets (valuing new pieces)
    new_noise: FloatArray | None = None


def typical_prior_cost() -> float:
    """What the priors of :mod:`engine.matching.priors` cost a typical instance (s).

    A new piece is valued as an instance of its best primitive at the novelty threshold
    (see the module docstring); such an instance also pays its priors, ``z**2 / 2`` of
    mean 1/2 for each of the duration and the goal offsets.
    """
    return 0.5 * (priors.DURATION_WEIGHT + priors.OFFSET_WEIGHT)


def _edges(nodes: NDArray[np.int64], i: int, p: SearchParams) -> NDArray[np.int64]:
    span = nodes[i + 1 :] - nodes[i]
    ok = (span >= p.min_len - 1) & (span <= p.max_len - 1)
    return np.nonzero(ok)[0] + i + 1


def global_search(
    matcher: LibraryMatcher,
    nodes: NDArray[np.int64],
    params: SearchParams,
    *,
    allow_new: bool,
    explained: NDArray[np.bool_] | None = None,
    cut_cost: FloatArray | None = None,
    sources: Mapping[int, tuple[int, int]] | None = None,
) -> list[Piece]:
    """Best partition of the recording by dynamic programming over ``nodes``.

    ``nodes`` are sorted sample indices that start with 0 and end with the last sample.
    The programme has two states per node: the piece ending there was explained by a
    library primitive, or it was new. A new piece right after another new one costs
    ``params.new_after_new`` more: without it a new movement is cheaper in two halves,
    each with a smaller extent and so a tighter noise model, than whole.

    ``explained`` (one flag per sample) marks samples the library explains well; a piece
    with more than :data:`EXPLAINED_SHARE` of its samples ``start .. end - 1`` marked may
    not be new. ``cut_cost`` (one per node, score-seconds) is charged to every piece
    that ends at that node (:mod:`engine.segmentation.cut_prior`).

    ``sources`` maps a primitive learned in this run to the ``(start, end)`` of the piece
    it was learned from. A new piece next to a piece of that primitive pays
    :data:`NEW_BESIDE_SOURCE` more, for the reason a new piece after a new one does:
    once one half of a new movement is learned, the other half next to it would
    otherwise come back as new on its own. A new piece that spans the whole source pays
    nothing: it may learn again, whole, a movement first learned from a piece cut short.
    """
    k = nodes.shape[0]
    best = np.full((k, 2), -np.inf)
    best[0, 0] = 0.0
    # how the best value of each (node, state) was reached: from node, state, edge index
    back = np.full((k, 2, 3), -1, dtype=np.int64)
    n_dof = matcher.y.shape[1]
    # Every piece's scores are independent of the programme: compute them in one pass.
    edges = [_edges(nodes, i, params) for i in range(k - 1)]
    todo = [i for i, js in enumerate(edges) if js.shape[0]]
    found = matcher.match_many([(int(nodes[i]), nodes[edges[i]]) for i in todo])
    matches = dict(zip(todo, found, strict=True))
    ends_cost = np.zeros(k) if cut_cost is None else np.asarray(cut_cost, dtype=float)
    # the learned primitive (or -1) of the best library piece ending at each node: a new
    # piece beside it pays NEW_BESIDE_SOURCE unless it spans the primitive's source
    learned_end = np.full(k, -1, dtype=np.int64)
    beside = NEW_BESIDE_SOURCE if allow_new and sources else None
    # unexplained samples before each sample
    loose = None
    if explained is not None:
        loose = np.concatenate([[0], np.cumsum(~np.asarray(explained, dtype=bool))])
    for i in range(k - 1):
        if not np.any(np.isfinite(best[i])):
            continue
        js = edges[i]
        if js.shape[0] == 0:
            continue
        pm = matches[i]
        m, sc = pm.best()
        dur = (nodes[js] - nodes[i]) * params.dt
        lib_val = dur * sc - params.penalty - ends_cost[js]
        # each end is reached once from this node, so the updates are independent
        after = np.full(js.shape[0], best[i, 1])
        if beside is not None and back[i, 1, 0] >= 0:  # from the new piece ending here
            new_start = int(nodes[back[i, 1, 0]])
            pays = [q in sources and not _spans(sources[q], new_start, nodes[i]) for q in m]
            after -= np.where(pays, beside, 0.0)
        from_state = (after > best[i, 0]).astype(np.int64)
        lib_total = np.maximum(best[i, 0], after) + lib_val
        up = np.nonzero(lib_total > best[js, 0])[0]
        best[js[up], 0] = lib_total[up]
        back[js[up], 0] = np.column_stack([np.full(up.shape[0], i), from_state[up], up])
        if beside is not None:
            learned_end[js[up]] = np.where(np.isin(m[up], list(sources)), m[up], -1)
        if allow_new:
            a = int(nodes[i])
            level = new_level(matcher, pm, a, nodes[js], params)
            new_val = (
                dur * (level + params.threshold)
                - params.new_penalty
                - NEW_PRIOR_SHARE * typical_prior_cost()
                - ends_cost[js]
            )
            if loose is not None:
                n_all = nodes[js] - a
                n_explained = n_all - (loose[nodes[js]] - loose[a])
                new_val[n_explained > EXPLAINED_SHARE * n_all] = -np.inf
            after_new = best[i, 1] - params.new_after_new
            after_lib = np.full(js.shape[0], best[i, 0])
            if beside is not None and learned_end[i] >= 0:  # after a learned primitive
                source = sources[int(learned_end[i])]
                after_lib -= np.where(_spans(source, a, nodes[js]), 0.0, beside)
            new_from = np.where(after_lib >= after_new, 0, 1)
            new_total = np.maximum(after_lib, after_new) + new_val
            up = np.nonzero(new_total > best[js, 1])[0]
            best[js[up], 1] = new_total[up]
            back[js[up], 1] = np.column_stack([np.full(up.shape[0], i), new_from[up], up])
    last = k - 1
    if not np.any(np.isfinite(best[last])):
        reachable = np.nonzero(np.any(np.isfinite(best), axis=1))[0]
        last = int(reachable[-1])
    pieces: list[Piece] = []
    j, state = last, int(np.argmax(best[last]))
    while j > 0:
        i, prev_state, e = (int(v) for v in back[j, state])
        if i < 0:
            break
        pm = matches[i]
        if state == 0:
            piece = best_piece(pm, e)
        else:
            sc = float(pm.best()[1][e])
            piece = new_piece(int(nodes[i]), int(nodes[j]), n_dof, sc)
        pieces.append(piece)
        j, state = i, prev_state
    pieces.reverse()
    return pieces


def _spans(source: tuple[int, int], start: int, end: NDArray[np.int64] | int) -> NDArray[np.bool_]:
    """Whether a piece from ``start`` to ``end`` spans ``source``'s ``(start, end)``."""
    return (start <= source[0]) & (np.asarray(end) >= source[1])


def new_level(
    matcher: LibraryMatcher,
    pm: PieceMatches,
    start: int,
    ends: NDArray[np.int64],
    params: SearchParams,
) -> FloatArray:
    """The noise level a new piece from ``start`` to each of ``ends`` is valued at.

    A piece's score is its level less half its misfit (less its priors); a new piece
    scores ``level + params.threshold`` per second. The level is that of the primitive
    that fits the piece best, with its calibrated misfit at the threshold (the level
    leaves out what the priors cost the primitive); where every fit was refused, but
    not before it was made (:mod:`engine.matching.under_way`), the highest level of
    them; where no primitive may explain the piece at all, the level of the noise a
    learned primitive gets (the library's median). ``pm`` are the matches from
    ``start`` to ``ends``.

    Returns
    -------
    ndarray, shape (len(ends),)
    """
    ext = piece_extent(matcher.y[start : int(ends[-1]) + 1])[ends - start]
    eff = np.maximum(ext, NEW_MIN_EXTENT * matcher.scale) / matcher.scale
    noise = params.new_noise if params.new_noise is not None else DEFAULT_NEW_NOISE
    median = -0.5 * np.mean(np.log(2 * np.pi * np.asarray(noise))) - np.log(eff)
    m, best = pm.best()
    if pm.level.shape[0] and not np.all(np.isfinite(best)):
        m = np.where(np.isfinite(best), m, np.argmax(pm.level, axis=0))
    level = pm.level[m, np.arange(ends.shape[0])] + params.threshold * (
        matcher.calibration[m] - 1.0
    )
    level -= np.maximum(0.0, np.log(NEW_MIN_EXTENT * matcher.scale / ext))
    return np.where(np.isfinite(level), level, median)


def greedy_step(
    matcher: LibraryMatcher, start: int, ends: NDArray[np.int64], params: SearchParams
) -> tuple[Piece | None, Piece]:
    """One step of the sequential search from ``start``.

    Returns
    -------
    match : Piece or None
        The chosen piece if its score reaches the threshold, else None (Step 3).
    best : Piece
        The best-ranked piece whatever its score.
    """
    pm = matcher.match(start, ends)
    _, sc = pm.best()
    dur = (ends - start) * params.dt
    k = int(np.argmax(dur * (sc - params.baseline)))
    piece = best_piece(pm, k)
    fit = -0.5 * piece.misfit
    return (piece if fit >= params.threshold else None), piece


def best_piece(pm: PieceMatches, e: int) -> Piece:
    """The piece from ``pm.start`` to its ``e``-th end, as its best primitive fits it."""
    m, sc = pm.best()
    p = int(m[e])
    return Piece(
        int(pm.start),
        int(pm.ends[e]),
        p,
        float(sc[e]),
        float(pm.tau[p, e]),
        pm.best_theta[e],
        float(pm.misfit[p, e]),
        float(pm.phase0[p, e]),
    )


def refine_cuts(matcher: LibraryMatcher, pieces: list[Piece], params: SearchParams) -> list[Piece]:
    """Move each cut between two library pieces off the candidate grid, if that pays.

    A cut may move by up to :data:`REFINE_RADIUS` seconds; its new place maximises the
    sum of the two adjacent pieces' values with their primitives kept.
    """
    out = list(pieces)
    radius = int(round(REFINE_RADIUS / params.dt))
    for i in range(len(out) - 1):
        left, right = out[i], out[i + 1]
        if left.primitive == NEW or right.primitive == NEW:
            continue
        lo = max(left.start + params.min_len - 1, left.end - radius, right.end - params.max_len + 1)
        hi = min(right.end - params.min_len + 1, left.end + radius, left.start + params.max_len - 1)
        if hi <= lo:
            continue
        cuts = np.arange(lo, hi + 1)
        lm = matcher.match_one(left.primitive, left.start, cuts)
        lval = (cuts - left.start) * params.dt * lm.score
        rval = np.full(cuts.shape[0], -np.inf)
        rfits = []
        for c_i, c in enumerate(cuts):
            rm = matcher.match_one(right.primitive, int(c), np.array([right.end]))
            rval[c_i] = (right.end - c) * params.dt * rm.score[0]
            rfits.append(rm)
        total = lval + rval
        b = int(np.argmax(total))
        if not np.isfinite(total[b]):
            continue
        c = int(cuts[b])
        rm = rfits[b]
        out[i] = Piece(
            left.start,
            c,
            left.primitive,
            float(lm.score[b]),
            float(lm.tau[b]),
            lm.theta[b],
            float(lm.misfit[b]),
            float(lm.phase0[b]),
        )
        out[i + 1] = Piece(
            c,
            right.end,
            right.primitive,
            float(rm.score[0]),
            float(rm.tau[0]),
            rm.theta[0],
            float(rm.misfit[0]),
            float(rm.phase0[0]),
        )
    return out
