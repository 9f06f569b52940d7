"""Rhythmic movement primitives: one primitive for a phase of any number of cycles.

A rhythmic DMP (Ijspeert et al. 2013) replaces the decaying phase of eq. 1 by a periodic
one, ``phi = phi0 + Omega t``, and its forcing term by a function of ``phi`` on von Mises
basis functions ``psi_i = exp(h (cos(phi - c_i) - 1))``::

    z' / Omega = alpha_z (beta_z (c - p) - z) + f(phi),      p' / Omega = z

With time measured in phase the system does not depend on ``Omega``: after its
transient the movement is a limit cycle ``p = c + S(phi)`` around the centre ``c``
whose shape ``S`` solves ``S'' + alpha_z S' + alpha_z beta_z S = f`` and is the same at
every frequency. The engine therefore stores the shape ``S`` on the basis (the
primitive's ``weights``; the forcing term follows from it, :func:`forcing_weights`) and
scores a piece as ``c + S(phi0 + Omega t)`` with a free centre, on a grid of frequencies
and starting phases (:mod:`engine.matching.rhythmic`).

Training (:func:`fit_shape`) needs each demonstration's phase. The positions of all
demonstrations, centred, are projected on their first principal direction (one
direction for all, so all agree in sign), and the phase of that signal is taken from
its analytic signal (Hilbert transform), unwrapped: it advances by ``2 pi`` per cycle and
follows a demonstration that speeds up or slows down, so cycles are aligned in phase
before they are averaged. The first and last half cycle (where the Hilbert transform is
unreliable) are left out of the fit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import hilbert

from engine.errors import InvalidTrajectoryError

FloatArray = NDArray[np.float64]

#: Von Mises basis functions of a rhythmic primitive.
N_BASIS_RHYTHMIC = 20
#: Share of a cycle left out at each end of a demonstration when fitting.
EDGE_CYCLES = 0.5
#: Cycles per window when the residual of a demonstration is measured.
RESIDUAL_CYCLES = 2.0
#: Ridge of the shape regression, relative to the trace of its normal matrix.
RIDGE = 1e-6


@dataclass(frozen=True)
class RhythmicFit:
    """A limit-cycle shape fitted to demonstrations.

    Attributes
    ----------
    weights : ndarray, shape (n_basis, n_dof)
        The shape ``S(phi)`` on the von Mises basis (length unit).
    periods : ndarray, shape (n_demos,)
        Mean period of each demonstration, in seconds.
    centres : ndarray, shape (n_demos, n_dof)
        Centre of each demonstration's oscillation.
    phases : list of ndarray
        Unwrapped phase (radians) of every sample of each demonstration used.
    used : list of int
        Which demonstrations were used (those holding at least one whole cycle).
    """

    weights: FloatArray
    periods: FloatArray
    centres: FloatArray
    phases: list[FloatArray]
    used: list[int]


def basis_centres(n_basis: int) -> FloatArray:
    """Centres ``c_i`` of the von Mises basis, equally spaced over a cycle (radians)."""
    return 2.0 * np.pi * np.arange(n_basis) / n_basis


def basis_width(n_basis: int) -> float:
    """Concentration ``h`` such that neighbouring basis functions cross at 0.5."""
    return float(np.log(2.0) / (1.0 - np.cos(np.pi / n_basis)))


def shape_activations(phi: FloatArray, n_basis: int) -> FloatArray:
    """Normalised von Mises activations ``psi_i(phi) / sum_j psi_j(phi)``.

    Parameters
    ----------
    phi : ndarray, shape (n,)
        Phase in radians.

    Returns
    -------
    ndarray, shape (n, n_basis)
    """
    c = basis_centres(n_basis)
    h = basis_width(n_basis)
    psi = np.exp(h * (np.cos(np.asarray(phi, dtype=float)[:, None] - c[None, :]) - 1.0))
    return psi / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)


def shape(weights: FloatArray, phi: FloatArray) -> FloatArray:
    """The limit cycle ``S(phi)`` per DOF, shape (n, n_dof)."""
    return shape_activations(phi, weights.shape[0]) @ weights


def demonstration_phases(demonstrations: Sequence[FloatArray]) -> list[FloatArray]:
    """Unwrapped phase (radians) of every sample of each demonstration.

    The centred positions of all demonstrations are projected on their common first
    principal direction; the phase is the angle of that signal's analytic signal,
    unwrapped, and turned so that it increases.
    """
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    centred = [d - d.mean(axis=0) for d in demos]
    pooled = np.vstack(centred)
    _, _, vt = np.linalg.svd(pooled - pooled.mean(axis=0), full_matrices=False)
    axis = vt[0]
    out = []
    for c in centred:
        signal = c @ axis
        phi = np.unwrap(np.angle(hilbert(signal - signal.mean())))
        if phi[-1] < phi[0]:  # the same signal, read with the phase increasing
            phi = -phi
        # phase 0 is where the common projection peaks, in every demonstration
        out.append(phi)
    return out


def fit_shape(
    demonstrations: Sequence[FloatArray], dt: float, *, n_basis: int = N_BASIS_RHYTHMIC
) -> RhythmicFit:
    """Fit one limit-cycle shape to demonstrations of a rhythmic movement.

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
        Each several cycles of the movement, sampled every ``dt`` seconds.

    Raises
    ------
    InvalidTrajectoryError
        If no demonstration holds a whole cycle.
    """
    demos = [np.asarray(d, dtype=float) for d in demonstrations]
    phases = demonstration_phases(demos)
    rows, targets, periods, centres, kept, used = [], [], [], [], [], []
    for i, (d, phi) in enumerate(zip(demos, phases, strict=True)):
        cycles = (phi[-1] - phi[0]) / (2.0 * np.pi)
        if cycles < 1.0:
            continue
        edge = 2.0 * np.pi * EDGE_CYCLES
        inner = (phi >= phi[0] + edge) & (phi <= phi[-1] - edge)
        if np.count_nonzero(inner) < n_basis:
            inner = np.ones(d.shape[0], dtype=bool)
        # the period from the phase's mean slope inside (the ends are less reliable)
        t = np.arange(d.shape[0]) * dt
        slope = np.polyfit(t[inner], phi[inner], 1)[0]
        periods.append(2.0 * np.pi / max(float(slope), 1e-12))
        centre = d[inner].mean(axis=0)
        centres.append(centre)
        rows.append(shape_activations(np.mod(phi[inner], 2.0 * np.pi), n_basis))
        targets.append(d[inner] - centre)
        kept.append(phi)
        used.append(i)
    if not rows:
        raise InvalidTrajectoryError("no demonstration holds a whole cycle of the movement")
    a = np.vstack(rows)
    b = np.vstack(targets)
    gram = a.T @ a
    gram += RIDGE * np.trace(gram) / n_basis * np.eye(n_basis)
    weights = np.linalg.solve(gram, a.T @ b)
    # the shape has no offset of its own: its cycle mean belongs to the centre
    grid = np.linspace(0.0, 2.0 * np.pi, 256, endpoint=False)
    weights = weights - shape(weights, grid).mean(axis=0)
    return RhythmicFit(weights, np.array(periods), np.array(centres), kept, used)


def forcing_weights(
    weights: FloatArray, *, alpha_z: float, beta_z: float, n_grid: int = 512
) -> FloatArray:
    """Forcing-term weights whose limit cycle is the shape ``weights``.

    ``f = S'' + alpha_z S' + alpha_z beta_z S`` (derivatives in phase) projected back on
    the basis by least squares.

    Returns
    -------
    ndarray, shape (n_basis, n_dof)
    """
    phi = np.linspace(0.0, 2.0 * np.pi, n_grid, endpoint=False)
    s = shape(weights, phi)
    d = 2.0 * np.pi / n_grid
    s1 = (np.roll(s, -1, axis=0) - np.roll(s, 1, axis=0)) / (2 * d)
    s2 = (np.roll(s, -1, axis=0) - 2 * s + np.roll(s, 1, axis=0)) / d**2
    f = s2 + alpha_z * s1 + alpha_z * beta_z * s
    act = shape_activations(phi, weights.shape[0])
    return np.linalg.lstsq(act, f, rcond=None)[0]


def shape_residual(
    weights: FloatArray,
    demonstrations: Sequence[FloatArray],
    phases: Sequence[FloatArray],
    *,
    cycles: float = RESIDUAL_CYCLES,
) -> FloatArray:
    """Mean squared residual per DOF about the shape, relative to the extent, per window.

    Each demonstration is cut into windows of ``cycles`` cycles (as long as the pieces a
    segmentation scores); each window is compared with ``centre + S(phi)`` at its own
    phases, its centre the window's mean residual, and its squared residual divided by
    the window's squared extent (the noise model of :mod:`engine.matching.rhythmic`).

    Returns
    -------
    ndarray, shape (n_dof,)
    """
    acc = np.zeros(weights.shape[1])
    count = 0
    for d, phi in zip(demonstrations, phases, strict=True):
        model = shape(weights, np.mod(phi, 2.0 * np.pi))
        span = 2.0 * np.pi * cycles
        edges = np.arange(phi[0], phi[-1] + span, span)
        for lo, hi in zip(edges[:-1], edges[1:], strict=False):
            sel = (phi >= lo) & (phi < hi)
            if np.count_nonzero(sel) < 4:
                continue
            r = d[sel] - model[sel]
            r = r - r.mean(axis=0)
            extent = max(float(np.max(np.ptp(d[sel], axis=0))), 1e-300)
            acc += np.mean(r**2, axis=0) / extent**2
            count += 1
    return acc / max(count, 1)
