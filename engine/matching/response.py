"""Linear responses of a primitive's rollout to its free parameters.

For a fixed time scale ``tau`` the discretised DMP is linear in its goal ``g``, start
``p0`` and start velocity ``v0``. Per DOF ``d`` the position after ``k`` steps is::

    p_k = g G_k + p0 P_k + v0 V_k + F_k

with, for a scaled DOF (``s = (g - p0) / delta_g``)::

    G_k = alpha_z beta_z step_k + force_k / delta_g      P_k = hom_p_k - force_k / delta_g
    F_k = 0

and for an unscaled DOF (``s = 1``)::

    G_k = alpha_z beta_z step_k      P_k = hom_p_k      F_k = force_k

where ``hom_p`` / ``hom_v`` are the free responses to a unit start position / velocity,
``step`` the response to a unit constant input and ``force`` the response to the input
``f(x_k)``. A :class:`ResponseBank` holds these for a grid of ``tau`` values, so fitting
``(g, p0, v0)`` of any piece at any of those ``tau`` is a small least-squares problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from engine.matching.table_kernels import simulate_responses
from engine.primitives.dmp import basis_activations, zoh_transition
from engine.primitives.primitive import Primitive

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ResponseBank:
    """Responses of one primitive on a ``tau`` grid.

    Attributes
    ----------
    taus : ndarray, shape (n_tau,)
        Time scales in 1/s.
    design : ndarray, shape (n_tau, n_steps, n_dof, 3)
        Columns ``(G, P, V)`` per step and DOF.
    offset : ndarray, shape (n_tau, n_steps, n_dof)
        ``F`` per step and DOF.
    dt : float
    phase0 : ndarray, shape (n_tau,)
        Fraction of the movement already done at the piece's first sample, per row (the
        phase there is ``exp(-alpha_x phase0)``): pieces of co-articulated movements
        start while the movement is under way.
    step, hom_p, hom_v : ndarray, shape (n_tau, n_steps)
        The parts of the design shared by all primitives with the same gains:
        ``alpha_z beta_z step``, ``hom_p`` and ``V`` (see the module docstring).
    force : ndarray, shape (n_tau, n_steps, n_dof)
        ``force_k``, the primitive's own part.
    az_bz : float
        ``alpha_z * beta_z``.
    scaled : ndarray of bool, shape (n_dof,)
    delta_g : ndarray, shape (n_dof,)
        The divisor of ``force`` in the scaled columns (1 for unscaled DOF).
    """

    taus: FloatArray
    design: FloatArray
    offset: FloatArray
    dt: float
    phase0: FloatArray
    step: FloatArray
    hom_p: FloatArray
    hom_v: FloatArray
    force: FloatArray
    az_bz: float
    scaled: NDArray[np.bool_]
    delta_g: FloatArray

    @property
    def n_steps(self) -> int:
        return int(self.design.shape[1])


@lru_cache(maxsize=64)
def _transitions(
    taus: tuple[float, ...], dt: float, alpha_z: float, beta_z: float
) -> tuple[FloatArray, FloatArray]:
    """ZOH transitions for every tau (shared by all primitives with the same gains)."""
    phis = np.empty((len(taus), 2, 2))
    gammas = np.empty((len(taus), 2))
    for i, tau in enumerate(taus):
        phis[i], gammas[i] = zoh_transition(tau, dt, alpha_z=alpha_z, beta_z=beta_z)
    phis.setflags(write=False)
    gammas.setflags(write=False)
    return phis, gammas


@lru_cache(maxsize=4)
def _activations(
    taus: tuple[float, ...],
    phase0: tuple[float, ...],
    n_steps: int,
    dt: float,
    n_basis: int,
    alpha_x: float,
) -> FloatArray:
    """Basis activations at every (tau, step), shape (n_tau * n_steps, n_basis).

    They depend on the grid and the basis only, so all primitives of a library share them.
    """
    k = np.arange(n_steps)
    tau = np.asarray(taus)[:, None]
    x = np.exp(-alpha_x * (np.asarray(phase0)[:, None] + tau * dt * k[None, :]))
    act = basis_activations(x.reshape(-1), n_basis, alpha_x)
    act.setflags(write=False)
    return act


def response_bank(
    primitive: Primitive,
    taus: FloatArray,
    n_steps: int,
    dt: float,
    phase0: FloatArray | float = 0.0,
) -> ResponseBank:
    """Simulate the unit responses of ``primitive`` for every ``tau`` in ``taus``.

    Parameters
    ----------
    taus : ndarray, shape (n_tau,)
        Time scales in 1/s.
    phase0 : float or ndarray, shape (n_tau,)
        Fraction of the movement done at the first sample, per ``tau`` row.
    n_steps : int
        Number of samples (the start sample included).
    dt : float
        Sample period in seconds.
    """
    taus = np.asarray(taus, dtype=float)
    n_tau, n_dof = taus.shape[0], primitive.n_dof
    phis, gammas = _transitions(tuple(taus.tolist()), dt, primitive.alpha_z, primitive.beta_z)
    # (n_tau, n_steps)
    phase0 = np.broadcast_to(np.asarray(phase0, dtype=float), taus.shape).copy()
    act = _activations(
        tuple(taus.tolist()),
        tuple(phase0.tolist()),
        n_steps,
        dt,
        primitive.n_basis,
        primitive.alpha_x,
    )
    f = (act @ primitive.weights).reshape(n_tau, n_steps, n_dof)

    hom_p, hom_z, step_p, force_p = simulate_responses(phis, gammas, np.ascontiguousarray(f))
    hom_v = hom_z / taus[:, None]  # position from unit start velocity (z0 = v0 / tau)

    az_bz = primitive.alpha_z * primitive.beta_z
    scaled = primitive.scaled
    dg = np.where(scaled, primitive.delta_g, 1.0)
    g_col = az_bz * step_p[:, :, None] + np.where(scaled, force_p / dg, 0.0)
    p_col = hom_p[:, :, None] - np.where(scaled, force_p / dg, 0.0)
    v_col = np.broadcast_to(hom_v[:, :, None], g_col.shape)
    design = np.stack([g_col, p_col, v_col], axis=-1)
    offset = np.where(scaled, 0.0, force_p)
    return ResponseBank(
        taus=taus,
        design=np.ascontiguousarray(design),
        offset=offset,
        dt=dt,
        phase0=phase0,
        step=step_p,
        hom_p=hom_p,
        hom_v=np.ascontiguousarray(hom_v),
        force=force_p,
        az_bz=float(az_bz),
        scaled=np.asarray(scaled, dtype=bool),
        delta_g=np.asarray(dg, dtype=float),
    )
