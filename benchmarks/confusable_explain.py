"""Why a confused label won: both primitives fitted to the piece the search chose.

For a true segment labelled by the wrong library primitive, the piece the global search
placed there (from the segment's ``fit_start`` to the next piece's start) is fitted
again by the true and by the winning primitive, as the search fitted it
(:class:`engine.matching.matcher.LibraryMatcher` with the options of the run). With the
primitives' learned noise the score of a fit is::

    score = level - misfit / 2 - offset cost
    level = -1/2 mean over DOF of ln(2 pi R_d E^2 / A^2)

(:mod:`engine.matching.scoring`): ``R_d`` the primitive's learned relative noise, ``E``
the piece's extent, ``A`` the recording's length scale. ``level`` depends on the
primitive only through ``R``: of two primitives that fit a piece alike, the one
trained on the more consistent demonstrations wins. ``misfit`` (the reduced
chi-square) holds the data's residual and the priors; ``data`` is the residual alone,
recomputed from a rollout of the fitted ``(tau, g, p0, v0, phase0)``, so ``misfit -
data`` is what the start-state and goal priors cost. Per DOF: ``s`` the spatial scale
``(g - p0) / delta_g`` of a scaled DOF; ``off`` for an unscaled one (the DMP keeps its
shape and only translates it), its goal offset ``(g - p0 - delta_g) / E``, which the goal
prior weighs with standard deviation ``GOAL_PRIOR``; ``p0`` the start offset ``(p0 -
y_first) / E``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

import engine
from benchmarks.metrics import assign_segments
from engine.kinematics import smoothed_velocity
from engine.matching import scoring
from engine.matching.matcher import LibraryMatcher
from engine.segmentation.pipeline import library_matcher
from fixtures.sequences import LabelledSequence


@dataclass(frozen=True)
class Fit:
    """One primitive fitted to one piece (see the module docstring for the terms)."""

    primitive: str
    score: float
    level: float
    misfit: float
    data: float
    offset_cost: float
    duration: float
    phase0: float
    scaled: tuple[bool, ...]
    #: per DOF: (g - p0) / delta_g if scaled, else (g - p0 - delta_g) / E
    goal: tuple[float, ...]
    #: per DOF: (p0 - y_first) / E
    start: tuple[float, ...]


@dataclass(frozen=True)
class Explanation:
    """A confused true segment, the piece the search placed on it, both fits."""

    seed: int
    sequence: int
    true: str
    predicted: str
    start: int
    end: int
    true_fit: Fit
    won_fit: Fit

    def as_json(self) -> dict:
        return asdict(self)


def fit(
    matcher: LibraryMatcher, library: list[engine.Primitive], index: int, start: int, end: int
) -> Fit:
    """Primitive ``index`` fitted to ``y[start : end + 1]`` as the search fits it."""
    prim = library[index]
    y = matcher.y
    piece = y[start : end + 1]
    view = matcher.match_one(index, start, np.array([end], dtype=np.int64))
    # the matcher reports a calibrated misfit; the raw reduced chi-square is what the
    # score carries
    raw = float(view.misfit[0]) * float(matcher.calibration[index])
    score, tau, misfit = float(view.score[0]), float(view.tau[0]), raw
    phase0 = float(view.phase0[0])
    g, p0, v0 = view.theta[0, :, 0], view.theta[0, :, 1], view.theta[0, :, 2]
    extent = float(np.max(np.ptp(piece, axis=0)))
    noise = np.maximum(prim.noise, scoring.NOISE_FLOOR)
    level = -0.5 * float(np.mean(np.log(2 * np.pi * noise * extent**2 / matcher.scale**2)))
    # the phase-offset cost and what the priors took off the score
    offset_cost = scoring.OFFSET_COST * phase0 / ((piece.shape[0] - 1) * matcher.dt) + float(
        view.prior[0]
    )
    model = engine.rollout(
        prim,
        start=p0,
        goal=g,
        duration=1 / tau,
        dt=matcher.dt,
        start_velocity=v0,
        n_steps=piece.shape[0],
        phase0=phase0,
    )
    data = float(np.mean(np.mean((model - piece) ** 2, axis=0) / (noise * extent**2)))
    divisor = np.where(prim.scaled, prim.delta_g, 1.0)  # unscaled DOF: delta_g is ~0
    goal = np.where(prim.scaled, (g - p0) / divisor, (g - p0 - prim.delta_g) / extent)
    return Fit(
        prim.name,
        score,
        level,
        misfit,
        data,
        offset_cost,
        1 / tau,
        phase0,
        tuple(bool(s) for s in prim.scaled),
        tuple(float(v) for v in goal),
        tuple(float(v) for v in (p0 - piece[0]) / extent),
    )


def matcher_for(
    y: np.ndarray, dt: float, library: list[engine.Primitive], options: engine.SegmentOptions
) -> LibraryMatcher:
    """The matcher :func:`engine.segment` builds for ``y`` (global search) with ``library``."""
    return library_matcher(y, dt, library, options, velocity=smoothed_velocity(y, dt))


def piece_of(segments: list[engine.Segment], j: int, n: int) -> tuple[int, int]:
    """First and last sample of the piece the search fitted for segment ``j``.

    It starts at the segment's ``fit_start`` and ends where the next piece starts (the
    last piece at the last sample): reported cuts may have moved off those nodes.
    """
    s = segments[j]
    start = s.start if s.fit_start is None else s.fit_start
    if s.fit_end is not None:
        return start, s.fit_end
    if j + 1 == len(segments):
        return start, n - 1
    nxt = segments[j + 1]
    return start, nxt.start if nxt.fit_start is None else nxt.fit_start


def explain(
    seq: LabelledSequence,
    result: engine.SegmentationResult,
    library: list[engine.Primitive],
    options: engine.SegmentOptions,
    *,
    seed: int,
    index: int,
) -> list[Explanation]:
    """An :class:`Explanation` for every true segment labelled by another library primitive."""
    y, dt = seq.positions, seq.dt
    segs = list(result.segments)
    assigned = assign_segments(segs, seq.boundaries)
    wrong = [
        (lab, s)
        for lab, s in zip(seq.labels, assigned, strict=True)
        if not s.learned and s.primitive_name != lab
    ]
    if not wrong:
        return []
    matcher = matcher_for(y, dt, library, options)
    names = [p.name for p in library]
    out = []
    for lab, s in wrong:
        start, end = piece_of(segs, segs.index(s), y.shape[0])
        out.append(
            Explanation(
                seed,
                index,
                lab,
                s.primitive_name,
                start,
                end,
                fit(matcher, library, names.index(lab), start, end),
                fit(matcher, library, names.index(s.primitive_name), start, end),
            )
        )
    return out


def _dofs(values: tuple[float, ...], scaled: tuple[bool, ...]) -> str:
    return " ".join(
        f"s={v:.2f}" if sc else f"off={v:+.2f}" for v, sc in zip(values, scaled, strict=True)
    )


def print_explanations(explanations: list[Explanation]) -> None:
    """One block per confused segment: the true primitive's fit, then the winner's."""
    if not explanations:
        return
    print(
        f"  {'':4s} {'primitive':12s} {'score':>7s} {'level':>7s} {'misfit':>7s} {'data':>6s} "
        f"{'offset':>6s} {'dur s':>5s} {'phase':>5s}  goal per DOF        start per DOF"
    )
    for e in explanations:
        print(f"  seq {e.sequence} samples {e.start}-{e.end}: {e.true} taken for {e.predicted}")
        for tag, f in (("true", e.true_fit), ("won", e.won_fit)):
            start = " ".join(f"{v:+.2f}" for v in f.start)
            print(
                f"  {tag:4s} {f.primitive:12s} {f.score:7.3f} {f.level:7.3f} {f.misfit:7.3f} "
                f"{f.data:6.3f} {f.offset_cost:6.3f} {f.duration:5.2f} {f.phase0:5.2f}  "
                f"{_dofs(f.goal, f.scaled):19s} {start}"
            )
