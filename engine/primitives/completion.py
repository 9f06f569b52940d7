"""Section 4: a new primitive from a piece that matches nothing in the library.

The piece is assumed to end close to the end of its movement, where the phase is small:
it covers ``coverage`` of the whole movement (``x = eta = exp(-alpha_x coverage)`` at the
cut), which fixes the duration estimate ``T = h dt / coverage`` (the paper's
``tau = -ln(eta) / (alpha_x dt h)``). The missing end is filled by completing the velocity
with a cubic Hermite spline to ``v(T) = 0, v'(T) = 0`` (4.1) and integrating it. Weights
are fitted to the completed trajectory; the per-sample model evidence of that fit
(:func:`piece_evidence`) ranks the possible cuts (4.2).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicHermiteSpline

from engine.kinematics import smoothed_velocity
from engine.primitives.dmp import ALPHA_X, N_BASIS, basis_activations, forcing_target, phase
from engine.primitives.evidence import log_evidence
from engine.primitives.primitive import Primitive
from engine.primitives.training import train_primitive

FloatArray = NDArray[np.float64]

#: Fraction of the whole movement a new piece is assumed to cover.
COVERAGE = 0.95
#: Relative noise of a learned primitive when the library has none to borrow from.
DEFAULT_NOISE = 3e-3


@dataclass(frozen=True)
class Completion:
    """A piece completed to rest.

    Attributes
    ----------
    positions : ndarray, shape (n_total, n_dof)
        The observed piece followed by the completed tail.
    n_observed : int
        Samples of ``positions`` that were observed.
    duration : float
        Estimated movement duration in seconds.
    """

    positions: FloatArray
    n_observed: int
    duration: float


def complete_trajectory(
    y: FloatArray, dt: float, *, coverage: float = COVERAGE, velocity: FloatArray | None = None
) -> Completion:
    """Extend a piece to rest with a velocity spline (Section 4.1).

    Parameters
    ----------
    y : ndarray, shape (h, n_dof)
        The observed piece.
    dt : float
        Sample period in seconds.
    coverage : float
        Assumed observed fraction of the movement, in (0, 1].
    velocity : ndarray, shape (h, n_dof), optional
        Velocity of the piece (default: Savitzky-Golay estimate).
    """
    h = y.shape[0]
    duration = (h - 1) * dt / coverage
    n_total = int(round(duration / dt)) + 1
    if n_total <= h:
        return Completion(y.copy(), h, (h - 1) * dt)
    v = smoothed_velocity(y, dt) if velocity is None else velocity
    a = np.gradient(v, dt, axis=0)
    t0, t1 = (h - 1) * dt, (n_total - 1) * dt
    spline = CubicHermiteSpline(
        [t0, t1], np.stack([v[-1], np.zeros_like(v[-1])]), np.stack([a[-1], np.zeros_like(a[-1])])
    )
    tail_t = np.arange(h, n_total) * dt
    tail = y[-1] + spline.antiderivative()(tail_t)
    return Completion(np.vstack([y, tail]), h, (n_total - 1) * dt)


def piece_evidence(
    y: FloatArray, dt: float, *, n_basis: int = N_BASIS, coverage: float = COVERAGE
) -> float:
    """Per-sample log model evidence of a new DMP for the piece, summed over DOF (4.2).

    The regression targets are the forcing values of the completed trajectory, divided by
    ``extent * tau^2`` so that the evidence does not depend on the unit of length or on
    the duration; the normaliser is the number of observed samples ``h``.
    """
    comp = complete_trajectory(y, dt, coverage=coverage)
    pos = comp.positions
    n = pos.shape[0]
    tau = 1.0 / comp.duration
    extent = max(float(np.max(np.ptp(pos, axis=0))), 1e-300)
    x = phase(np.arange(n) / (n - 1), ALPHA_X)
    phi = basis_activations(x, n_basis, ALPHA_X)
    f = forcing_target(pos, dt) / (extent * tau**2)
    return sum(log_evidence(phi, f[:, d]) for d in range(pos.shape[1])) / comp.n_observed


def learn_primitive(
    y: FloatArray,
    dt: float,
    *,
    name: str,
    key: str,
    noise: FloatArray | None = None,
    n_basis: int = N_BASIS,
    coverage: float = COVERAGE,
) -> Primitive:
    """Turn an unmatched piece into a library primitive.

    One piece cannot tell how much instances of its movement vary, so the primitive's
    relative noise is ``noise`` (the caller passes the library's median) or
    :data:`DEFAULT_NOISE`.
    """
    comp = complete_trajectory(y, dt, coverage=coverage)
    prim = train_primitive(
        [comp.positions],
        dt,
        name=name,
        key=key,
        n_basis=n_basis,
        origin="learned",
        kind="discrete",
    )
    n = np.full(prim.n_dof, DEFAULT_NOISE) if noise is None else np.asarray(noise, dtype=float)
    # the piece starts and ends where the search cut it, not where a person marked it
    demos = (
        None
        if prim.demonstrations is None
        else replace(prim.demonstrations, start_speeds=None, end_speeds=None, inner_stops=None)
    )
    return prim.with_(noise=n, template=np.asarray(y, dtype=float), demonstrations=demos)
