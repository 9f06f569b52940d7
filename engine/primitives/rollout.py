"""Reproduction: the trajectory a primitive generates (what a robot replays)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError
from engine.primitives import dmp
from engine.primitives.primitive import Primitive
from engine.primitives.rhythmic import shape

FloatArray = NDArray[np.float64]


def rollout(
    primitive: Primitive,
    *,
    start: FloatArray,
    goal: FloatArray,
    duration: float,
    dt: float,
    start_velocity: FloatArray | None = None,
    n_steps: int | None = None,
    phase0: float | None = 0.0,
    amplitude: FloatArray | None = None,
) -> FloatArray:
    """Generate the primitive's movement from ``start`` to ``goal``.

    A rhythmic primitive (:mod:`engine.primitives.rhythmic`) generates its limit cycle
    around ``goal`` (the centre), ``duration`` being its period, from the phase
    ``phase0`` (in cycles; default: the phase whose position is closest to ``start``),
    each DOF times ``amplitude`` (default 1).

    Parameters
    ----------
    start, goal : ndarray, shape (n_dof,)
        In the unit of the primitive's training data.
    duration : float
        Movement duration ``1 / tau`` in seconds (a rhythmic primitive's period).
    dt : float
        Sample period of the output in seconds.

    Returns
    -------
    ndarray, shape (n_steps, n_dof)
        Sampled at ``t = arange(n_steps) * dt``; ``n_steps = round(duration / dt) + 1``.
    """
    start = np.asarray(start, dtype=float).reshape(-1)
    goal = np.asarray(goal, dtype=float).reshape(-1)
    for name, v in (("start", start), ("goal", goal)):
        if v.shape != (primitive.n_dof,) or not np.all(np.isfinite(v)):
            raise InvalidTrajectoryError(
                f"{name} must be {primitive.n_dof} finite numbers, got {v.tolist()}"
            )
    if not (np.isfinite(duration) and duration > 0):
        raise InvalidTrajectoryError(f"duration must be positive seconds, got {duration}")
    if not (np.isfinite(dt) and 0 < dt <= duration):
        raise InvalidTrajectoryError(f"dt must be in (0, duration], got {dt}")
    if round(duration / dt) > 1_000_000:
        raise InvalidTrajectoryError("duration / dt exceeds 1,000,000 samples")
    if primitive.rhythmic:
        return _cycle(primitive, start, goal, duration, dt, n_steps, phase0, amplitude)
    return dmp.rollout(
        primitive.weights,
        primitive.delta_g,
        primitive.scaled,
        start=start,
        goal=goal,
        duration=duration,
        dt=dt,
        n_steps=n_steps,
        start_velocity=start_velocity,
        phase0=0.0 if phase0 is None else phase0,
        alpha_z=primitive.alpha_z,
        beta_z=primitive.beta_z,
        alpha_x=primitive.alpha_x,
    )


def _cycle(
    primitive: Primitive,
    start: FloatArray,
    centre: FloatArray,
    period: float,
    dt: float,
    n_steps: int | None,
    phase0: float | None,
    amplitude: FloatArray | None,
) -> FloatArray:
    """A rhythmic primitive's limit cycle around ``centre``, shape (n_steps, n_dof)."""
    n = int(round(period / dt)) + 1 if n_steps is None else int(n_steps)
    a = np.ones(primitive.n_dof) if amplitude is None else np.asarray(amplitude, dtype=float)
    if phase0 is None:
        grid = np.linspace(0.0, 1.0, 360, endpoint=False)
        at = centre + a * shape(primitive.weights, 2.0 * np.pi * grid)
        phase0 = float(grid[int(np.argmin(np.sum((at - start) ** 2, axis=1)))])
    phi = 2.0 * np.pi * (phase0 + np.arange(n) * dt / period)
    return centre + a * shape(primitive.weights, np.mod(phi, 2.0 * np.pi))
