"""Dynamic Movement Primitives (eq. 1 of Meier, Theodorou, Schaal 2012).

Conventions used throughout the engine
--------------------------------------
* ``tau`` is the paper's time scale: it multiplies the time step, so ``tau = 1 / T`` for a
  movement of duration ``T`` seconds. The phase is ``x(t) = exp(-alpha_x * tau * t)``, which
  falls to ``exp(-alpha_x)`` (0.01 by default) at ``t = T``.
* The transformation system (per DOF, state ``s = (z, p)``)::

      z'/tau = alpha_z (beta_z (g - p) - z) + s f(x)
      p'/tau = z

  is linear in ``s`` with input ``u = alpha_z beta_z g + s f(x)``. It is discretised with a
  zero-order hold on ``u`` (the exact solution of the linear system between samples), so
  a primitive trained at one duration reproduces the same shape at any other: the Euler
  step of the paper distorts the spring by ``O(alpha_z tau dt)``, up to 25 % for a 1 s
  movement at 100 Hz. The EM of :mod:`engine.stochastic.em` keeps the paper's Euler form, where the
  transition is linear in ``tau``.
* Spatial scaling ``s = (g - p0) / delta_g`` per DOF. Where a demonstration starts and ends
  at the same place (``|delta_g|`` below :data:`DEGENERATE_RATIO` of the DOF's extent) the
  ratio is meaningless, so that DOF is *unscaled*: ``s = 1``, the shape is only translated
  with the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.linalg import expm

from engine.errors import InvalidTrajectoryError

FloatArray = NDArray[np.float64]

ALPHA_Z = 25.0
BETA_Z = ALPHA_Z / 4.0
ALPHA_X = float(-np.log(0.01))
N_BASIS = 20
#: A DOF is unscaled when ``|delta_g| < DEGENERATE_RATIO * max(extent_d, 0.1 * extent_max)``.
DEGENERATE_RATIO = 0.2


@dataclass(frozen=True)
class DMPFit:
    """Weights fitted to one or several demonstrations.

    Attributes
    ----------
    weights : ndarray, shape (n_basis, n_dof)
    delta_g : ndarray, shape (n_dof,)
    scaled : ndarray of bool, shape (n_dof,)
    duration : float
        Mean demonstration duration in seconds.
    start, goal : ndarray, shape (n_dof,)
        Mean first and last points.
    """

    weights: FloatArray
    delta_g: FloatArray
    scaled: NDArray[np.bool_]
    duration: float
    start: FloatArray
    goal: FloatArray


def basis_centers(n_basis: int, alpha_x: float = ALPHA_X) -> FloatArray:
    """Centres ``c_i`` in phase space, equally spaced in time over the movement.

    Returns
    -------
    ndarray, shape (n_basis,)
    """
    return np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))


def basis_widths(centers: FloatArray) -> FloatArray:
    """Bandwidths ``h_i`` such that neighbouring basis functions cross at 0.5."""
    d = np.abs(np.diff(centers))
    d = np.append(d, d[-1])
    return 4.0 * np.log(2.0) / d**2


def phase(t_over_duration: FloatArray, alpha_x: float = ALPHA_X) -> FloatArray:
    """Canonical system ``x = exp(-alpha_x t / T)`` at normalised times ``t / T``."""
    return np.exp(-alpha_x * np.asarray(t_over_duration, dtype=float))


def basis_activations(x: FloatArray, n_basis: int, alpha_x: float = ALPHA_X) -> FloatArray:
    """Normalised, phase-weighted basis ``psi_i(x) x / sum_j psi_j(x)``.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Phase values in (0, 1].

    Returns
    -------
    ndarray, shape (n, n_basis)
        Row ``k`` times the weights gives ``f(x_k)``.
    """
    c = basis_centers(n_basis, alpha_x)
    h = basis_widths(c)
    x = np.asarray(x, dtype=float)[:, None]
    psi = np.exp(-h[None, :] * (x - c[None, :]) ** 2)
    return psi * x / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)


def forcing(x: FloatArray, weights: FloatArray, alpha_x: float = ALPHA_X) -> FloatArray:
    """Forcing term ``f(x)`` per DOF.

    Parameters
    ----------
    x : ndarray, shape (n,)
    weights : ndarray, shape (n_basis, n_dof)

    Returns
    -------
    ndarray, shape (n, n_dof)
    """
    return basis_activations(x, weights.shape[0], alpha_x) @ weights


def scaled_dofs(y: FloatArray) -> NDArray[np.bool_]:
    """Which DOF of a demonstration can use ``s = (g - p0) / delta_g``.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
    """
    extent = y.max(axis=0) - y.min(axis=0)
    ref = np.maximum(extent, 0.1 * extent.max())
    return np.abs(y[-1] - y[0]) >= DEGENERATE_RATIO * np.maximum(ref, 1e-300)


def _derivatives(y: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    v = np.gradient(y, dt, axis=0, edge_order=2)
    a = np.gradient(v, dt, axis=0, edge_order=2)
    return v, a


def forcing_target(
    y: FloatArray, dt: float, *, alpha_z: float = ALPHA_Z, beta_z: float = BETA_Z
) -> FloatArray:
    """The forcing values that make eq. 1 (with ``s = 1``) reproduce ``y``.

    Parameters
    ----------
    y : ndarray, shape (n, n_dof)
        Demonstration sampled every ``dt`` seconds; its duration sets ``tau = 1 / T``.

    Returns
    -------
    ndarray, shape (n, n_dof)
    """
    n = y.shape[0]
    tau = 1.0 / ((n - 1) * dt)
    v, a = _derivatives(y, dt)
    g = y[-1]
    return a / tau**2 - alpha_z * (beta_z * (g - y) - v / tau)


def check_demonstrations(demonstrations: list[FloatArray]) -> None:
    """Raise :class:`InvalidTrajectoryError` unless every demonstration can be fitted.

    Each must be a finite array of shape (n >= 10, n_dof), all with the same ``n_dof``.
    """
    if not demonstrations:
        raise InvalidTrajectoryError("at least one demonstration is needed")
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    n_dof = demos[0].shape[1] if demos[0].ndim == 2 else -1
    for i, d in enumerate(demos):
        if d.ndim != 2 or d.shape[1] != n_dof or n_dof < 1:
            raise InvalidTrajectoryError(
                f"demonstration {i} has shape {d.shape}, expected (n, {n_dof})"
            )
        if d.shape[0] < 10:
            raise InvalidTrajectoryError(f"demonstration {i} has {d.shape[0]} samples, need >= 10")
        if not np.all(np.isfinite(d)):
            raise InvalidTrajectoryError(f"demonstration {i} contains NaN or infinity")


def fit_weights(
    demonstrations: list[FloatArray],
    dt: float,
    *,
    n_basis: int = N_BASIS,
    alpha_z: float = ALPHA_Z,
    beta_z: float = BETA_Z,
    alpha_x: float = ALPHA_X,
    ridge: float = 1e-6,
) -> DMPFit:
    """Learn one DMP from demonstrations by (ridge-regularised) linear regression.

    Each demonstration is fitted at its own duration; forcing targets of scaled DOF are
    first brought to the mean ``delta_g`` (the weights are then the average of the
    per-demonstration weights, as in Section 5 of the paper, but fitted jointly).

    Parameters
    ----------
    demonstrations : list of ndarray, each shape (n_i, n_dof)
    dt : float
        Sample period in seconds.
    """
    check_demonstrations(demonstrations)
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    deltas = np.array([d[-1] - d[0] for d in demos])
    scaled = np.mean([scaled_dofs(d) for d in demos], axis=0) > 0.5
    same_sign = np.all(np.sign(deltas) == np.sign(deltas.mean(axis=0)), axis=0)
    scaled &= same_sign
    delta_g = deltas.mean(axis=0)
    rows, targets = [], []
    for d in demos:
        n = d.shape[0]
        x = phase(np.arange(n) / (n - 1), alpha_x)
        phi = basis_activations(x, n_basis, alpha_x)
        f = forcing_target(d, dt, alpha_z=alpha_z, beta_z=beta_z)
        s = np.where(scaled, (d[-1] - d[0]) / np.where(scaled, delta_g, 1.0), 1.0)
        rows.append(phi)
        targets.append(f / s)
    phi = np.vstack(rows)
    f = np.vstack(targets)
    a = phi.T @ phi
    a += ridge * np.trace(a) / n_basis * np.eye(n_basis)
    weights = np.linalg.solve(a, phi.T @ f)
    return DMPFit(
        weights=weights,
        delta_g=delta_g,
        scaled=scaled,
        duration=float(np.mean([(d.shape[0] - 1) * dt for d in demos])),
        start=np.mean([d[0] for d in demos], axis=0),
        goal=np.mean([d[-1] for d in demos], axis=0),
    )


def zoh_transition(
    tau: float, dt: float, *, alpha_z: float = ALPHA_Z, beta_z: float = BETA_Z
) -> tuple[FloatArray, FloatArray]:
    """Exact discretisation of the transformation system over one step.

    Returns
    -------
    phi : ndarray, shape (2, 2)
        State transition for ``s = (z, p)``.
    gamma : ndarray, shape (2,)
        Response of the state to a unit input ``u`` held over the step.
    """
    m = tau * np.array([[-alpha_z, -alpha_z * beta_z], [1.0, 0.0]])
    aug = np.zeros((3, 3))
    aug[:2, :2] = m * dt
    aug[0, 2] = tau * dt
    e = expm(aug)
    return e[:2, :2], e[:2, 2]


def rollout(
    weights: FloatArray,
    delta_g: FloatArray,
    scaled: NDArray[np.bool_],
    *,
    start: FloatArray,
    goal: FloatArray,
    duration: float,
    dt: float,
    n_steps: int | None = None,
    start_velocity: FloatArray | None = None,
    phase0: float = 0.0,
    alpha_z: float = ALPHA_Z,
    beta_z: float = BETA_Z,
    alpha_x: float = ALPHA_X,
) -> FloatArray:
    """Integrate the DMP from ``start`` towards ``goal``.

    Parameters
    ----------
    weights : ndarray, shape (n_basis, n_dof)
    start, goal : ndarray, shape (n_dof,)
    duration : float
        Movement duration ``T = 1 / tau`` in seconds.
    dt : float
        Output sample period in seconds.
    n_steps : int, optional
        Number of samples; default ``round(duration / dt) + 1``.
    start_velocity : ndarray, shape (n_dof,), optional
        Initial velocity in units per second (default at rest).
    phase0 : float
        Fraction of the movement already done at the first sample (default 0).

    Returns
    -------
    ndarray, shape (n_steps, n_dof)
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if n_steps is None:
        n_steps = int(round(duration / dt)) + 1
    tau = 1.0 / duration
    phi, gamma = zoh_transition(tau, dt, alpha_z=alpha_z, beta_z=beta_z)
    x = phase(phase0 + np.arange(n_steps) * dt * tau, alpha_x)
    f = forcing(x, weights, alpha_x)
    s = np.where(scaled, (goal - start) / np.where(scaled, delta_g, 1.0), 1.0)
    u = alpha_z * beta_z * goal[None, :] + s[None, :] * f
    z = np.zeros_like(start) if start_velocity is None else np.asarray(start_velocity) / tau
    return _step_through(phi, gamma, np.ascontiguousarray(u), z.astype(float), start.copy())


@njit(cache=True, nogil=True)
def _step_through(
    phi: FloatArray, gamma: FloatArray, u: FloatArray, z: FloatArray, p: FloatArray
) -> FloatArray:
    """Positions of ``[z, p]_k = phi [z, p]_{k-1} + gamma u_{k-1}`` from ``(z, p)``.

    Returns
    -------
    ndarray, shape (n_steps, n_dof), ``n_steps = u.shape[0]``
    """
    n_steps, n_dof = u.shape
    out = np.empty((n_steps, n_dof))
    out[0] = p
    for k in range(1, n_steps):
        for d in range(n_dof):
            zn = phi[0, 0] * z[d] + phi[0, 1] * p[d] + gamma[0] * u[k - 1, d]
            p[d] = phi[1, 0] * z[d] + phi[1, 1] * p[d] + gamma[1] * u[k - 1, d]
            z[d] = zn
            out[k, d] = p[d]
    return out
