"""Section 5: a library primitive from demonstrations."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError
from engine.kinematics import inner_stops, smoothed_velocity
from engine.primitives.alignment import align_demonstrations
from engine.primitives.calibration import copy_groups, held_out_residual
from engine.primitives.dmp import (
    ALPHA_X,
    ALPHA_Z,
    BETA_Z,
    N_BASIS,
    check_demonstrations,
    fit_weights,
    rollout,
)
from engine.primitives.primitive import Demonstrations, Primitive
from engine.primitives.repetition import split_repeated
from engine.primitives.rhythmic import N_BASIS_RHYTHMIC, fit_shape, shape_residual

FloatArray = NDArray[np.float64]

#: Measure the noise on demonstrations left out of the fit (see
#: :mod:`engine.primitives.calibration`); ``False``: in-sample, as the paper's EM.
CROSS_VALIDATE = True
#: Warp the demonstrations onto their common phase before their weights are fitted
#: (:mod:`engine.primitives.alignment`).
ALIGN = False
#: Smallest relative noise variance a primitive may carry.
MIN_NOISE = 1e-8
#: Smoothing window (s) of the speed :func:`start_speeds` measures.
START_SMOOTHING = 0.15


def demonstration_noise(
    primitive: Primitive, demonstrations: Sequence[FloatArray], dt: float
) -> FloatArray:
    """Observation-noise variance per DOF, relative to each demonstration's squared extent.

    With ``tau`` and ``g`` fixed to each demonstration's own duration and end point (and
    ``Q -> 0``), the EM update of ``R`` is the mean squared residual between the
    demonstration and the primitive's rollout; this returns its average over the
    demonstrations, divided by the squared extent of each (at least :data:`MIN_NOISE`).

    Returns
    -------
    ndarray, shape (n_dof,)
    """
    return np.maximum(_relative_residual(primitive, demonstrations, dt), MIN_NOISE)


def demonstration_stats(
    primitive: Primitive,
    demonstrations: Sequence[FloatArray],
    dt: float,
    *,
    repetitions: Sequence[int] | None = None,
) -> Demonstrations:
    """The spread of ``demonstrations`` a primitive keeps (durations, goal offsets).

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
        What the primitive was fitted to (units, for a repeated movement).
    repetitions : sequence of int, optional
        Units cut from each original demonstration (default: one each).
    """
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    residual = np.sqrt(_relative_residual(primitive, demos, dt))
    return Demonstrations(
        durations=np.array([(d.shape[0] - 1) * dt for d in demos]),
        offsets=np.array([d[-1] - d[0] for d in demos]),
        extents=np.array([float(np.max(np.ptp(d, axis=0))) for d in demos]),
        residual=residual,
        repetitions=np.asarray(
            [1] * len(demos) if repetitions is None else list(repetitions), dtype=np.int64
        ),
    )


def start_speeds(demonstrations: Sequence[FloatArray], dt: float) -> FloatArray:
    """How fast each demonstration already moves at its first sample, over its peak speed.

    The speed (norm of :func:`~engine.kinematics.smoothed_velocity` with
    :data:`START_SMOOTHING`) is taken with the first position held for the smoothing
    window before the start, so that a demonstration that starts at rest measures
    about 0 even with sensor noise (the filter's edge fit amplifies noise: 0.06-0.2 on
    the synthetic demonstrations, which all start at rest). A held start turns a moving
    start into a step in velocity, which the symmetric filter halves: the value is
    twice what it measures there. A demonstration that does not move gets 0.

    Returns
    -------
    ndarray, shape (n_demos,)
    """
    hold = int(round(START_SMOOTHING / dt)) + 2
    out = []
    for d in demonstrations:
        d = np.asarray(d, dtype=float)
        held = np.vstack([np.repeat(d[:1], hold, axis=0), d])
        speed = np.linalg.norm(smoothed_velocity(held, dt, smoothing=START_SMOOTHING), axis=1)
        top = float(np.max(speed[hold:]))
        out.append(min(1.0, 2.0 * float(speed[hold]) / top) if top > 0 else 0.0)
    return np.asarray(out)


def end_speeds(demonstrations: Sequence[FloatArray], dt: float) -> FloatArray:
    """How fast each demonstration still moves at its last sample, over its peak speed:
    :func:`start_speeds` of the demonstrations played backwards.

    Returns
    -------
    ndarray, shape (n_demos,)
    """
    return start_speeds([np.asarray(d, dtype=float)[::-1] for d in demonstrations], dt)


def _with_sources(
    primitive: Primitive, demonstrations: Sequence[FloatArray], dt: float
) -> Primitive:
    """``primitive`` with what its original demonstrations showed: start and end speeds
    and stops."""
    if primitive.demonstrations is None:
        return primitive
    demos = replace(
        primitive.demonstrations,
        start_speeds=start_speeds(demonstrations, dt),
        end_speeds=end_speeds(demonstrations, dt),
        inner_stops=np.array([inner_stops(d, dt) for d in demonstrations], dtype=np.int64),
    )
    return primitive.with_(demonstrations=demos)


def _relative_residual(
    primitive: Primitive, demonstrations: Sequence[FloatArray], dt: float
) -> FloatArray:
    """Mean over demonstrations of the squared rollout error / squared extent, per DOF."""
    acc = np.zeros(primitive.n_dof)
    for d in demonstrations:
        r = rollout(
            primitive.weights,
            primitive.delta_g,
            primitive.scaled,
            start=d[0],
            goal=d[-1],
            start_velocity=smoothed_velocity(d, dt)[0],
            duration=(d.shape[0] - 1) * dt,
            dt=dt,
            n_steps=d.shape[0],
            alpha_z=primitive.alpha_z,
            beta_z=primitive.beta_z,
            alpha_x=primitive.alpha_x,
        )
        extent = max(float(np.max(np.ptp(d, axis=0))), 1e-300)
        acc += np.mean((r - d) ** 2, axis=0) / extent**2
    return acc / len(demonstrations)


def train_primitive(
    demonstrations: Sequence[FloatArray],
    dt: float,
    *,
    name: str,
    n_basis: int = N_BASIS,
    key: str = "",
    template_index: int = 0,
    origin: str = "demonstrations",
    kind: str = "auto",
    dof_groups: Sequence[Sequence[int]] | None = None,
) -> Primitive:
    """Train a primitive from one or more demonstrations.

    Demonstrations that repeat a unit (strokes, circles: see
    :mod:`engine.primitives.repetition`) train, by default, a rhythmic primitive
    (:mod:`engine.primitives.rhythmic`): one primitive for a phase of any number of
    cycles; ``kind="units"`` trains a discrete primitive of the unit instead, fitted to
    every repetition. The :class:`~engine.primitives.primitive.Demonstrations` record how
    many cycles or units each demonstration held.

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
        Positions sampled every ``dt`` seconds, each one complete movement.
    dt : float
        Sample period in seconds.
    name : str
        Label of the primitive.
    template_index : int
        Which demonstration the DTW baseline keeps as the template (its first unit, for
        a repeated movement).
    kind : {"auto", "discrete", "rhythmic", "units"}
        ``"auto"`` (default): rhythmic when most demonstrations repeat a unit, else
        discrete; ``"discrete"``: each demonstration is one movement; ``"rhythmic"`` and
        ``"units"``: they must repeat a unit
        (:class:`~engine.errors.InvalidTrajectoryError` if none is found).
    dof_groups : sequence of sequence of int, optional
        Groups of DOF that keep their own phase in a match
        (:attr:`~engine.primitives.primitive.Primitive.dof_groups`): two arms, each with
        its own timing. A discrete primitive only: with them a repeated unit trains a
        discrete primitive of the unit (``kind="units"``).

    Returns
    -------
    Primitive
        With averaged weights, nominal duration, start and goal the means of the
        demonstrations, and the observation noise learned with tau and g fixed.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    check_demonstrations(demos)
    if not 0 <= template_index < len(demos):
        raise InvalidTrajectoryError(
            f"template_index {template_index} out of range for {len(demos)} demonstrations"
        )
    if kind not in ("auto", "discrete", "rhythmic", "units"):
        raise InvalidTrajectoryError(
            f"kind must be 'auto', 'discrete', 'rhythmic' or 'units', got {kind!r}"
        )
    originals = list(demos)
    repetitions = None
    units = split_repeated(demos, dt) if kind != "discrete" else None
    if units is None and kind in ("rhythmic", "units"):
        raise InvalidTrajectoryError("the demonstrations repeat no unit that could be found")
    if dof_groups is not None and kind == "rhythmic":
        raise InvalidTrajectoryError("dof_groups apply to discrete primitives only")
    if units is not None and kind in ("auto", "rhythmic") and dof_groups is None:
        try:
            rhythmic = _train_rhythmic(
                demos, dt, name=name, key=key, origin=origin, template_index=template_index
            )
            return _with_sources(rhythmic, originals, dt)
        except InvalidTrajectoryError:
            if kind == "rhythmic":
                raise
            units = None  # no whole cycle to fit: each demonstration is one movement
    if units is not None:
        repetitions = units.repetitions
        before = sum(repetitions[:template_index])
        if repetitions[template_index] == 0:
            before = 0
        demos, template_index = units.pieces, min(before, len(units.pieces) - 1)
    fitted = align_demonstrations(demos) if ALIGN else demos
    fit = fit_weights(fitted, dt, n_basis=n_basis)
    prim = Primitive(
        name=name,
        weights=fit.weights,
        delta_g=fit.delta_g,
        scaled=fit.scaled,
        duration=fit.duration,
        goal=fit.goal,
        start=fit.start,
        noise=np.ones(fit.weights.shape[1]),
        template=demos[template_index],
        template_dt=dt,
        key=key or name,
        alpha_z=ALPHA_Z,
        beta_z=BETA_Z,
        alpha_x=ALPHA_X,
        origin=origin,
    )
    stats = demonstration_stats(prim, demos, dt, repetitions=repetitions)
    noise = stats.residual**2
    held = None
    if CROSS_VALIDATE:
        sources = list(demonstrations)
        groups = copy_groups(sources)
        if repetitions is not None:  # units belong to the group of their demonstration
            groups = [g for g, k in zip(groups, repetitions, strict=True) for _ in range(k)]

        def residual(fit_to: Sequence[FloatArray], measure_on: Sequence[FloatArray]):
            part = fit_weights(list(fit_to), dt, n_basis=n_basis)
            other = prim.with_(weights=part.weights, delta_g=part.delta_g, scaled=part.scaled)
            return _relative_residual(other, measure_on, dt)

        held = held_out_residual(demos, groups, residual)
    if held is not None:
        stats = replace(stats, held_out=np.sqrt(held))
    prim = prim.with_(
        noise=np.maximum(noise, MIN_NOISE), demonstrations=stats, dof_groups=dof_groups
    )
    return _with_sources(prim, originals, dt)


def _train_rhythmic(
    demos: list[FloatArray],
    dt: float,
    *,
    name: str,
    key: str,
    origin: str,
    template_index: int,
    n_basis: int = N_BASIS_RHYTHMIC,
) -> Primitive:
    """A rhythmic primitive from demonstrations of a repeated movement."""
    fit = fit_shape(demos, dt, n_basis=n_basis)
    kept = [demos[i] for i in fit.used]
    phase_of = {id(d): phi for d, phi in zip(kept, fit.phases, strict=True)}
    in_sample = shape_residual(fit.weights, kept, fit.phases)
    held = None
    if CROSS_VALIDATE:

        def residual(fit_to: Sequence[FloatArray], measure_on: Sequence[FloatArray]):
            part = fit_shape(list(fit_to), dt, n_basis=n_basis)
            return shape_residual(part.weights, measure_on, [phase_of[id(m)] for m in measure_on])

        held = held_out_residual(kept, copy_groups(kept), residual)
    n_dof = fit.weights.shape[1]
    cycles = [max(1, int(round((phi[-1] - phi[0]) / (2 * np.pi)))) for phi in fit.phases]
    stats = Demonstrations(
        durations=fit.periods,
        offsets=np.zeros((len(kept), n_dof)),
        extents=np.array([float(np.max(np.ptp(d, axis=0))) for d in kept]),
        residual=np.sqrt(in_sample),
        repetitions=np.asarray(cycles, dtype=np.int64),
        held_out=None if held is None else np.sqrt(held),
    )
    return Primitive(
        name=name,
        weights=fit.weights,
        delta_g=np.zeros(n_dof),
        scaled=np.zeros(n_dof, dtype=bool),
        duration=float(np.mean(fit.periods)),
        goal=fit.centres.mean(axis=0),
        start=np.mean([d[0] for d in kept], axis=0),
        noise=np.maximum(in_sample, MIN_NOISE),
        template=demos[template_index],
        template_dt=dt,
        key=key or name,
        alpha_z=ALPHA_Z,
        beta_z=BETA_Z,
        alpha_x=ALPHA_X,
        origin=origin,
        demonstrations=stats,
        kind="rhythmic",
    )
