"""Which samples the library explains well: where a new piece may not lie.

Before a search that may create new pieces, the pipeline runs the search without them
and marks the samples its library pieces explain (``VERIFY_MISFIT`` in
:mod:`engine.segmentation.pipeline`); a new piece lying mostly on marked samples is not
allowed (:func:`engine.segmentation.search.global_search`). Such a "new" piece only won
because one piece across the blend of two library movements is cheaper than a cut.

A piece's misfit is a mean over its samples, so a library piece that stretched over a
movement the library lacks (its own movement fitted well, the missing one badly) can
have a mean below the limit and hide the missing movement from the search. Such a piece
is long for its primitive: its fitted movement lasts more than :data:`LONG_RATIO` times
the primitive's median demonstrated duration. Within a long discrete piece whose mean is
below the limit, a sample is explained only where the fit's residual, averaged over
:data:`LOCAL_WINDOW` seconds, is below it too (:func:`sample_misfits`: the residual of
the rollout at the fitted parameters, per DOF over the primitive's noise, divided by the
primitive's calibration, as the misfit is). The noise a primitive learned is relative
to the extent of one of its movements, and a piece over two movements spans more than
one does: the noise at each sample is taken at the extent of the recording within one
median demonstrated duration around it (:data:`EXTENT_WINDOW`), not at the whole
piece's. Pieces of ordinary length keep their mean's verdict: real demonstrations are
fitted unevenly along a movement, and a local criterion on every piece let spurious new
pieces in there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

from engine.kinematics import piece_extent
from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import EXTENT_FLOOR, NOISE_FLOOR
from engine.primitives.primitive import Primitive
from engine.primitives.rollout import rollout
from engine.segmentation.search import Piece

FloatArray = NDArray[np.float64]

#: Seconds over which a fit's residual is averaged before it is compared with the limit,
#: in a long piece; ``None``: each piece's mean only (docs/decisions.md, *explained.py*).
LOCAL_WINDOW: float | None = 0.4
#: A discrete piece is long, and judged locally, when its fitted movement lasts more than
#: this many times its primitive's median demonstrated duration (0: every piece).
LONG_RATIO = 1.4
#: A library piece whose priors (:mod:`engine.matching.priors`) cost more than this,
#: in score-seconds over the whole piece (the negative log prior of its fitted duration
#: and goal offsets, whatever the piece's length), explains none of its samples: its fit
#: needs a duration or goal offsets its demonstrations never showed (a mirrored reach
#: fitted the carrot retract within the noise); ``None``: the misfit alone decides. A
#: typical instance costs 0.5 (:func:`engine.segmentation.search.typical_prior_cost`);
#: 3.0 is a root-mean-square ``z`` of about 2.4 over the goal offsets. Chosen on the real
#: demonstrations, checked on Table 2, LASA and coffee (docs/decisions.md, explained.py).
PRIOR_LIMIT: float | None = 3.0
#: In a long piece, the noise at each sample is taken at the extent of the recording
#: within this share of the primitive's median demonstrated duration around it (``None``:
#: at the whole piece's extent). A primitive learned in a run keeps the piece's extent:
#: its one demonstration is a piece the search cut, not a measured movement.
EXTENT_WINDOW: float | None = 1.0


def sample_misfits(
    matcher: LibraryMatcher, piece: Piece, *, window: float | None = None
) -> FloatArray:
    """Calibrated misfit of each sample of a library piece, shape (end - start + 1,).

    The squared residual of the rollout at the piece's fitted ``tau``, ``(g, p0, v0)``
    and phase offset, per DOF over the primitive's noise ``noise * E**2``, averaged over
    DOF and divided by the primitive's calibration. ``E`` is the piece's extent, so the
    mean is about the piece's misfit (the misfit also counts the fitted parameters);
    with ``window`` (seconds) it is, at each sample, the extent of the recording within
    a window that long centred on it (inside the piece).
    """
    primitive = matcher.primitives[piece.primitive]
    a, b = int(piece.start), int(piece.end)
    y = matcher.y[a : b + 1]
    path = rollout(
        primitive,
        start=piece.theta[:, 1],
        goal=piece.theta[:, 0],
        duration=1.0 / piece.tau,
        dt=matcher.dt,
        n_steps=b - a + 1,
        start_velocity=piece.theta[:, 2],
        phase0=piece.phase0,
    )
    floor = EXTENT_FLOOR * matcher.scale
    if window is None:
        extent = np.full(y.shape[0], max(float(piece_extent(y)[-1]), floor))
    else:
        extent = np.maximum(_window_extent(y, int(round(window / matcher.dt))), floor)
    noise = np.maximum(primitive.noise, NOISE_FLOOR) * extent[:, None] ** 2
    chi = np.mean((y - path) ** 2 / noise, axis=1)
    return chi / float(matcher.calibration[piece.primitive])


def _window_extent(y: FloatArray, width: int) -> FloatArray:
    """Largest range over DOF of ``y`` (n, n_dof) within ``width`` samples centred on
    each sample (clipped at the ends), shape (n,)."""
    size = min(max(1, width), 2 * y.shape[0] + 1)
    top = maximum_filter1d(y, size=size, axis=0, mode="nearest")
    bottom = minimum_filter1d(y, size=size, axis=0, mode="nearest")
    return np.max(top - bottom, axis=1)


def is_long(primitive: Primitive, piece: Piece) -> bool:
    """Whether ``piece``'s fitted movement (``1 / tau`` seconds) lasts more than
    :data:`LONG_RATIO` times ``primitive``'s median demonstrated duration.

    Rhythmic primitives (a phase of any number of cycles is one piece) and primitives
    without a record of their demonstrations (documents exported before it) are never
    long.
    """
    if primitive.rhythmic or primitive.demonstrations is None or not piece.tau > 0:
        return False
    return 1.0 / piece.tau > LONG_RATIO * _median_duration(primitive)


def _median_duration(primitive: Primitive) -> float:
    """Median duration of ``primitive``'s demonstrations, in seconds."""
    return float(np.median(primitive.demonstrations.durations))


def _extent_window(primitive: Primitive) -> float | None:
    """Seconds around each sample whose extent sets a long piece's noise (see
    :data:`EXTENT_WINDOW`), or ``None`` for the piece's own extent."""
    if EXTENT_WINDOW is None or primitive.origin == "learned":
        return None
    return EXTENT_WINDOW * _median_duration(primitive)


def explained_samples(
    matcher: LibraryMatcher, library_only: Sequence[Piece], n: int, misfit: float
) -> NDArray[np.bool_]:
    """Per sample: whether the library piece covering it explains it within ``misfit``.

    Sample ``i`` belongs to the piece with ``start <= i < end`` (the last sample to the
    last piece). A piece whose misfit is not below ``misfit`` explains none of its
    samples; one whose misfit is explains all of them unless it is long for its
    primitive (:func:`is_long`), and then those where :func:`sample_misfits` (with the
    noise at the extent of one movement, :data:`EXTENT_WINDOW`), averaged over
    :data:`LOCAL_WINDOW` seconds, is below it.
    """
    out = np.zeros(n, dtype=bool)
    for p in library_only:
        if not p.misfit < misfit or not _plausible(matcher, p):
            continue
        if LOCAL_WINDOW is None or not is_long(matcher.primitives[p.primitive], p):
            out[p.start : p.end] = True
            continue
        chi = sample_misfits(matcher, p, window=_extent_window(matcher.primitives[p.primitive]))
        width = min(max(1, int(round(LOCAL_WINDOW / matcher.dt))), chi.shape[0])
        local = uniform_filter1d(chi, size=width, mode="nearest")
        out[p.start : p.end] = local[:-1] < misfit
    if library_only:
        last = library_only[-1]
        out[-1] = last.misfit < misfit and _plausible(matcher, last)
    return out


def prior_cost(matcher: LibraryMatcher, piece: Piece) -> float:
    """What the duration and goal-offset priors take off ``piece``'s value, in
    score-seconds over the piece (its primitive's fit of ``y[start : end + 1]``: the
    cost per second times the piece's duration)."""
    pm = matcher.match(int(piece.start), np.array([int(piece.end)]))
    per_second = float(pm.prior(matcher.calibration)[piece.primitive, 0])
    return per_second * (piece.end - piece.start) * matcher.dt


def _plausible(matcher: LibraryMatcher, piece: Piece) -> bool:
    """Whether ``piece``'s priors cost at most :data:`PRIOR_LIMIT`."""
    return PRIOR_LIMIT is None or prior_cost(matcher, piece) <= PRIOR_LIMIT
