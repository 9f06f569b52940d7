"""The EM problem of :mod:`engine.stochastic.em`: validated inputs, starting values, and the LDS.

:func:`_setup` checks the arguments of :func:`engine.stochastic.em.em_fit` and builds the fixed
:class:`_Problem` (observations, ``p0``, ``v0``, extent) and the starting :class:`_Params`
``theta = {tau, g, Q, R}``; :func:`_model` is the Euler LDS of :mod:`engine.stochastic.lds` at a
parameter set, with the prior on ``s_0`` that EM uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError
from engine.primitives.primitive import Primitive
from engine.stochastic.kalman import LinearGaussianModel
from engine.stochastic.lds import dmp_model

FloatArray = NDArray[np.float64]

#: Default process-noise sd of ``z`` and ``p`` per step, relative to the piece's extent.
Q_SD_RATIO = 1e-3
#: Default observation-noise sd when the primitive's learned noise is smaller.
R_SD_RATIO = 1e-3
#: Prior sd of ``z_0 = v_0 / tau`` relative to the extent (velocity in extents/duration).
VELOCITY_PRIOR = 0.3


@dataclass(frozen=True)
class _Params:
    tau: float
    goal: FloatArray  # (D,)
    q: FloatArray  # (D, 2, 2)
    r: FloatArray  # (D,)

    def toward(self, other: _Params, a: float) -> _Params:
        return _Params(
            tau=self.tau + a * (other.tau - self.tau),
            goal=self.goal + a * (other.goal - self.goal),
            q=self.q + a * (other.q - self.q),
            r=self.r + a * (other.r - self.r),
        )


@dataclass(frozen=True)
class _Problem:
    primitive: Primitive
    y: FloatArray  # (T, D)
    dt: float
    start: FloatArray  # (D,)
    v0: FloatArray  # (D,)
    extent: float
    q_form: str


def _model(prob: _Problem, par: _Params) -> tuple[LinearGaussianModel, FloatArray]:
    """The LDS at ``par``: prior ``s_0 ~ N((v0 / tau, p0), diag(var_z, R))``."""
    tau = par.tau
    d = prob.y.shape[1]
    z0_var = (VELOCITY_PRIOR * prob.extent) ** 2 + 3.25 * par.r / (tau * prob.dt) ** 2
    m0 = np.stack([prob.v0 / tau, prob.start], axis=-1)
    p0 = np.zeros((d, 2, 2))
    p0[:, 0, 0] = z0_var
    p0[:, 1, 1] = par.r
    return dmp_model(
        prob.primitive,
        tau,
        par.goal,
        prob.start,
        prob.dt,
        prob.y.shape[0],
        process_cov=par.q,
        obs_var=par.r,
        initial_mean=m0,
        initial_cov=p0,
    )


def _extent(y: FloatArray) -> float:
    ext = np.nanmax(y, axis=0) - np.nanmin(y, axis=0)
    e = float(np.max(ext))
    return e if e > 0 else 1.0


def _setup(
    primitive: Primitive,
    y: FloatArray,
    dt: float,
    tau0: float | None,
    g0: FloatArray | None,
    q0: FloatArray | None,
    r0: FloatArray | None,
    v0: FloatArray | None,
    q_form: str,
) -> tuple[_Problem, _Params]:
    """Validate the arguments and build the problem and the starting parameters."""
    y = np.asarray(y, dtype=float)
    d = primitive.n_dof
    if y.ndim != 2 or y.shape[1] != d:
        raise InvalidTrajectoryError(f"y must have shape (n, {d}), got {y.shape}")
    if y.shape[0] < 4:
        raise InvalidTrajectoryError(f"y has {y.shape[0]} samples, need at least 4")
    if not np.all(np.isfinite(y[0])):
        raise InvalidTrajectoryError("the first sample of y must be finite")
    if np.any(np.isinf(y)):
        raise InvalidTrajectoryError("y contains infinity")
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")
    if q_form not in ("diag", "full"):
        raise InvalidTrajectoryError(f"q_form must be 'diag' or 'full', got {q_form!r}")
    n = y.shape[0]
    ext = _extent(y)
    tau = 1.0 / ((n - 1) * dt) if tau0 is None else float(tau0)
    if not (np.isfinite(tau) and tau > 0):
        raise InvalidTrajectoryError(f"tau0 must be positive (1/s), got {tau0}")
    if g0 is None:
        idx = [np.flatnonzero(np.isfinite(y[:, j]))[-1] for j in range(d)]
        goal = y[idx, np.arange(d)]
    else:
        goal = np.asarray(g0, dtype=float).reshape(-1)
    if q0 is None:
        q = np.broadcast_to((Q_SD_RATIO * ext) ** 2 * np.eye(2), (d, 2, 2)).copy()
    else:
        q = np.broadcast_to(np.asarray(q0, dtype=float), (d, 2, 2)).copy()
    if r0 is None:
        r = np.maximum(primitive.noise * ext**2, (R_SD_RATIO * ext) ** 2)
    else:
        r = np.broadcast_to(np.asarray(r0, dtype=float).reshape(-1), (d,)).copy()
    if goal.shape != (d,) or not np.all(np.isfinite(goal)):
        raise InvalidTrajectoryError(f"g0 must be {d} finite numbers, got {goal.tolist()}")
    if np.any(r <= 0) or np.any(np.linalg.eigvalsh(q) <= 0):
        raise InvalidTrajectoryError("q0 must be positive definite and r0 positive")
    if v0 is None:
        vel = (-3.0 * y[0] + 4.0 * y[1] - y[2]) / (2.0 * dt)
        vel = np.where(np.isfinite(vel), vel, 0.0)
    else:
        vel = np.asarray(v0, dtype=float).reshape(-1)
    prob = _Problem(primitive, y, float(dt), y[0].copy(), vel, ext, q_form)
    return prob, _Params(tau, goal, q, r)
