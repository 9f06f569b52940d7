"""Section 5: a library primitive from demonstrations."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError
from engine.primitives.dmp import ALPHA_X, ALPHA_Z, BETA_Z, N_BASIS, fit_weights, rollout
from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]

#: Smallest relative noise variance a primitive may carry.
MIN_NOISE = 1e-8


def demonstration_noise(
    primitive: Primitive, demonstrations: Sequence[FloatArray], dt: float
) -> FloatArray:
    """Observation-noise variance per DOF, relative to each demonstration's squared extent.

    With ``tau`` and ``g`` fixed to each demonstration's own duration and end point (and
    ``Q -> 0``), the EM update of ``R`` is the mean squared residual between the
    demonstration and the primitive's rollout; this returns its average over the
    demonstrations, divided by the squared extent of each.

    Returns
    -------
    ndarray, shape (n_dof,)
    """
    acc = np.zeros(primitive.n_dof)
    for d in demonstrations:
        r = rollout(
            primitive.weights,
            primitive.delta_g,
            primitive.scaled,
            start=d[0],
            goal=d[-1],
            duration=(d.shape[0] - 1) * dt,
            dt=dt,
            n_steps=d.shape[0],
            alpha_z=primitive.alpha_z,
            beta_z=primitive.beta_z,
            alpha_x=primitive.alpha_x,
        )
        extent = max(float(np.max(np.ptp(d, axis=0))), 1e-300)
        acc += np.mean((r - d) ** 2, axis=0) / extent**2
    return np.maximum(acc / len(demonstrations), MIN_NOISE)


def train_primitive(
    demonstrations: Sequence[FloatArray],
    dt: float,
    *,
    name: str,
    n_basis: int = N_BASIS,
    key: str = "",
    template_index: int = 0,
    origin: str = "demonstrations",
) -> Primitive:
    """Train a primitive from one or more demonstrations.

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
        Positions sampled every ``dt`` seconds, each one complete movement.
    dt : float
        Sample period in seconds.
    name : str
        Label of the primitive.
    template_index : int
        Which demonstration the DTW baseline keeps as the template.

    Returns
    -------
    Primitive
        With averaged weights, nominal duration, start and goal the means of the
        demonstrations, and the observation noise learned with tau and g fixed.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    fit = fit_weights(demos, dt, n_basis=n_basis)
    if not 0 <= template_index < len(demos):
        raise InvalidTrajectoryError(
            f"template_index {template_index} out of range for {len(demos)} demonstrations"
        )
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
    return prim.with_(noise=demonstration_noise(prim, demos, dt))
