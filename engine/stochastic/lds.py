"""The stochastic DMP as a linear dynamical system (Section 3.1 of Meier et al. 2012).

Euler discretisation, exactly as in the paper, per degree of freedom with the state
``s_t = (z_t, p_t)``::

    s_t = A1 s_{t-1} + A2 s_{t-1} tau + B tau u_{t-1} + eps,    eps ~ N(0, Q)
    y_t = C s_t + v,                                             v ~ N(0, R)

    A1 = I,  A2 = [[-alpha_z dt, -alpha_z beta_z dt], [dt, 0]],  B = [dt, 0]^T,  C = [0, 1]
    u_t = alpha_z beta_z g + s f(x_t),    x_t = exp(-alpha_x tau dt t)

with ``s = (g - p0) / delta_g`` for a scaled DOF and ``s = 1`` otherwise (see
:mod:`engine.primitives.dmp`). ``tau`` is ``1 / duration`` in 1/s and ``z = v / tau`` carries the
unit of length. The DOF share the phase and are independent given ``tau``.

The input is affine in the goal: ``u_t = g c_t + k_t`` with

* scaled DOF:   ``c_t = alpha_z beta_z + f(x_t) / delta_g``,  ``k_t = -p0 f(x_t) / delta_g``
* unscaled DOF: ``c_t = alpha_z beta_z``,                     ``k_t = f(x_t)``

so the transition term ``B tau u`` is linear in ``(tau, tau g)``, which :mod:`engine.stochastic.em`
exploits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidPrimitiveError, InvalidTrajectoryError
from engine.primitives.dmp import forcing
from engine.primitives.primitive import Primitive
from engine.stochastic.kalman import LinearGaussianModel

FloatArray = NDArray[np.float64]

#: Observation matrix ``C`` (position is observed).
C_MATRIX = np.array([[0.0, 1.0]])


def a2_matrix(dt: float, alpha_z: float, beta_z: float) -> FloatArray:
    """``A2`` of the paper, shape (2, 2)."""
    return np.array([[-alpha_z * dt, -alpha_z * beta_z * dt], [dt, 0.0]])


def b_vector(dt: float) -> FloatArray:
    """``B`` of the paper as a vector, shape (2,)."""
    return np.array([dt, 0.0])


def transition_matrix(tau: float, dt: float, alpha_z: float, beta_z: float) -> FloatArray:
    """``A1 + tau A2``, shape (2, 2)."""
    return np.eye(2) + tau * a2_matrix(dt, alpha_z, beta_z)


def phase_values(tau: float, dt: float, n: int, alpha_x: float) -> FloatArray:
    """``x_t = exp(-alpha_x tau dt t)`` for ``t = 0 .. n-1``, shape (n,)."""
    return np.exp(-alpha_x * tau * dt * np.arange(n))


@dataclass(frozen=True)
class InputCoefficients:
    """``u_t = g c_t + k_t`` per step and DOF.

    Attributes
    ----------
    c : ndarray, shape (n, n_dof)
        Dimensionless (like ``alpha_z beta_z``; ``tau`` carries the 1/s).
    k : ndarray, shape (n, n_dof)
        In the unit of length (like ``f``).
    """

    c: FloatArray
    k: FloatArray


def input_coefficients(
    primitive: Primitive, tau: float, start: FloatArray, dt: float, n: int
) -> InputCoefficients:
    """The affine dependence of the input on the goal, for ``n`` steps.

    Parameters
    ----------
    primitive : Primitive
    tau : float
        Time scale in 1/s.
    start : ndarray, shape (n_dof,)
        ``p0``, the start position of the movement.
    dt : float
        Sample period in seconds.
    n : int
        Number of steps ``t = 0 .. n-1``.
    """
    _check_tau(tau, dt)
    start = _vector(start, primitive.n_dof, "start")
    x = phase_values(tau, dt, n, primitive.alpha_x)
    f = forcing(x, primitive.weights, primitive.alpha_x)  # (n, n_dof)
    az_bz = primitive.alpha_z * primitive.beta_z
    scaled = primitive.scaled
    dg = np.where(scaled, primitive.delta_g, 1.0)
    if np.any(scaled & (dg == 0.0)):
        raise InvalidPrimitiveError("a scaled DOF has delta_g = 0")
    c = np.where(scaled, az_bz + f / dg, az_bz)
    k = np.where(scaled, -start * f / dg, f)
    return InputCoefficients(c=c, k=k)


def dmp_inputs(
    primitive: Primitive, tau: float, goal: FloatArray, start: FloatArray, dt: float, n: int
) -> FloatArray:
    """The input sequence ``u_t = alpha_z beta_z g + s f(x_t)``, shape (n, n_dof).

    Parameters
    ----------
    primitive : Primitive
    tau : float
        Time scale ``1 / duration`` in 1/s.
    goal, start : ndarray, shape (n_dof,)
        ``g`` and ``p0``.
    dt : float
        Sample period in seconds.
    n : int
        Number of steps.
    """
    goal = _vector(goal, primitive.n_dof, "goal")
    co = input_coefficients(primitive, tau, start, dt, n)
    return goal[None, :] * co.c + co.k


def dmp_model(
    primitive: Primitive,
    tau: float,
    goal: FloatArray,
    start: FloatArray,
    dt: float,
    n: int,
    *,
    process_cov: FloatArray,
    obs_var: FloatArray,
    initial_mean: FloatArray,
    initial_cov: FloatArray,
) -> tuple[LinearGaussianModel, FloatArray]:
    """The batched (one system per DOF) model and its inputs ``B tau u_{t-1}``.

    Parameters
    ----------
    process_cov : ndarray, shape (n_dof, 2, 2)
        ``Q`` per DOF.
    obs_var : ndarray, shape (n_dof,)
        ``R`` per DOF (variance, squared unit of length).
    initial_mean : ndarray, shape (n_dof, 2)
        Prior mean of ``s_0 = (z_0, p_0)``.
    initial_cov : ndarray, shape (n_dof, 2, 2)
        Prior covariance of ``s_0``.

    Returns
    -------
    model : LinearGaussianModel
        Batch shape ``(n_dof,)``, state dimension 2, observation dimension 1.
    inputs : ndarray, shape (n - 1, n_dof, 2)
        ``B tau u_{t-1}`` for ``t = 1 .. n-1``.
    """
    d = primitive.n_dof
    u = dmp_inputs(primitive, tau, goal, start, dt, n)
    F = transition_matrix(tau, dt, primitive.alpha_z, primitive.beta_z)
    model = LinearGaussianModel(
        transition=np.broadcast_to(F, (d, 2, 2)),
        observation=np.broadcast_to(C_MATRIX, (d, 1, 2)),
        process_cov=np.asarray(process_cov, dtype=float),
        obs_cov=np.asarray(obs_var, dtype=float).reshape(d, 1, 1),
        initial_mean=np.asarray(initial_mean, dtype=float),
        initial_cov=np.asarray(initial_cov, dtype=float),
    )
    inputs = tau * u[:-1, :, None] * b_vector(dt)[None, None, :]
    return model, inputs


def simulate(
    primitive: Primitive,
    *,
    tau: float,
    goal: FloatArray,
    start: FloatArray,
    dt: float,
    n: int,
    process_cov: FloatArray | None = None,
    obs_var: FloatArray | None = None,
    start_velocity: FloatArray | None = None,
    rng: np.random.Generator | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Roll out the stochastic Euler DMP.

    Parameters
    ----------
    process_cov : ndarray, shape (n_dof, 2, 2) or (2, 2), optional
        ``Q``; default zero (deterministic Euler rollout).
    obs_var : ndarray, shape (n_dof,), optional
        ``R``; default zero.
    start_velocity : ndarray, shape (n_dof,), optional
        Initial velocity in units per second (``z_0 = v_0 / tau``); default at rest.
    rng : numpy.random.Generator, optional
        Needed when any noise is non-zero.

    Returns
    -------
    states : ndarray, shape (n, n_dof, 2)
        ``(z_t, p_t)``.
    y : ndarray, shape (n, n_dof)
        Observed positions.
    """
    d = primitive.n_dof
    start = _vector(start, d, "start")
    u = dmp_inputs(primitive, tau, goal, start, dt, n)
    F = transition_matrix(tau, dt, primitive.alpha_z, primitive.beta_z)
    b = b_vector(dt)
    q = np.zeros((d, 2, 2)) if process_cov is None else np.broadcast_to(process_cov, (d, 2, 2))
    r = np.zeros(d) if obs_var is None else _vector(obs_var, d, "obs_var")
    noisy = np.any(q != 0) or np.any(r != 0)
    if noisy and rng is None:
        raise InvalidTrajectoryError("simulate with noise needs an rng")
    chol = np.linalg.cholesky(q + 1e-300 * np.eye(2)) if noisy else None
    v0 = np.zeros(d) if start_velocity is None else _vector(start_velocity, d, "start_velocity")
    states = np.empty((n, d, 2))
    states[0, :, 0] = v0 / tau
    states[0, :, 1] = start
    for t in range(1, n):
        states[t] = states[t - 1] @ F.T + tau * u[t - 1][:, None] * b[None, :]
        if chol is not None:
            states[t] += np.einsum("dij,dj->di", chol, rng.standard_normal((d, 2)))
    y = states[:, :, 1].copy()
    if noisy:
        y += np.sqrt(r)[None, :] * rng.standard_normal((n, d))
    return states, y


def _check_tau(tau: float, dt: float) -> None:
    if not (np.isfinite(tau) and tau > 0):
        raise InvalidTrajectoryError(f"tau must be a positive number (1/s), got {tau}")
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")


def _vector(a: FloatArray, n: int, name: str) -> FloatArray:
    arr = np.asarray(a, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise InvalidTrajectoryError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr
