"""EM for the stochastic DMP (Section 3.2 of Meier et al. 2012), and Section 5 training.

:func:`em_fit` estimates ``theta = {tau, g, Q, R}`` of a library primitive from an
observed (partial) trajectory by maximising ``ln p(Y | theta)`` of the Euler LDS of
:mod:`engine.stochastic.lds`. The E-step is the Kalman filter and RTS smoother of
:mod:`engine.stochastic.kalman` (one 2-state system per DOF, batched). The M-step is a sequence of
conditional maximisations of the expected complete-data log-likelihood ``Q(theta)``:

1. ``(tau, g)`` with ``Q, R`` at their old values;
2. ``Q`` (per DOF, diagonal by default, optionally full 2x2) at the new ``(tau, g)``;
3. ``R`` (per DOF), which does not depend on the others.

Joint versus sequential ``(tau, g)`` update
-------------------------------------------
Per DOF, ``s_t - s_{t-1} = tau (A2 s_{t-1} + B k_t) + (tau g) B c_t + eps`` (see
:mod:`engine.stochastic.lds` for ``c, k``), so with the phase held at the old ``tau`` the transition
is linear in ``theta = (tau, tau g_1, .., tau g_D)`` and ``Q(theta)`` is a concave
quadratic in it, built from the smoothed moments and weighted by ``Q^{-1}``. ``joint=True``
maximises it exactly with one ``(D + 1) x (D + 1)`` solve. ``joint=False`` is the paper's
sequential update: ``tau = Sigma1 / Sigma2`` with ``g`` fixed, then ``g`` with the new
``tau`` (here ``Q^{-1}``-weighted; the paper's formulas are the case ``Q`` proportional to
the identity, and its ``g`` step omits the ``-p0 f / delta_g`` part of ``u``). That is one
sweep of coordinate ascent on the same quadratic, so each joint M-step raises ``Q`` at
least as much. ``joint=True`` is the default because it gives the better fit where the
two are confounded, on short pieces: over 6 seeded 2-DOF rollouts (1 s, 100 Hz, small
``Q``/``R``, EM from the piece's own duration, all of ``tau, g, Q, R`` fitted), on the
first 60 % of the movement the joint update's ``ln p`` is ahead by 22 nats on average
(at least 3.8) after 20 iterations and by 2.4 after 50 (higher in 5 of 6), with a mean
``tau`` error of 1.1 % against 1.9 %. On 85 % and 100 % pieces the two differ by under
2 nats either way and reach the same estimates: the rate is then set by the E-step
(with small ``Q`` the smoothed states barely leave the old model's trajectory), not by
the M-step's coupling. Both converge to the same fixed points.

The phase ``x_t`` depends on ``tau`` as well, which the closed forms ignore (the paper's
footnote 1), and so does the prior mean ``v0 / tau`` of ``z_0``. Each new parameter set is
therefore accepted only if the exact log-likelihood did not decrease; otherwise the
step is halved (at most :data:`MAX_HALVINGS` times). ``history`` is thus non-decreasing;
in the tests the plain steps never needed halving.

Limitations: EM converges slowly when ``Q`` is small (tens to hundreds of iterations),
and a partial piece admits local optima -- e.g. an unscaled DOF whose last sample is far
from its goal, or (with ``overrelax=True``) a slower movement towards a farther goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from engine.errors import InvalidTrajectoryError
from engine.primitives.primitive import Primitive

# Input validation, starting values and the LDS are in engine.stochastic.em_problem, the M-step
# algebra in engine.stochastic.em_mstep; their constants and the M-step pieces the tests call
# stay importable from here (``X as X``: explicit re-exports).
from engine.stochastic.em_mstep import MIN_SD_RATIO as MIN_SD_RATIO
from engine.stochastic.em_mstep import _m_step, _Moments
from engine.stochastic.em_mstep import _quadratic as _quadratic
from engine.stochastic.em_mstep import _tau_goal_step as _tau_goal_step
from engine.stochastic.em_problem import Q_SD_RATIO as Q_SD_RATIO
from engine.stochastic.em_problem import R_SD_RATIO as R_SD_RATIO
from engine.stochastic.em_problem import VELOCITY_PRIOR as VELOCITY_PRIOR
from engine.stochastic.em_problem import _extent, _model, _Params, _Problem, _setup
from engine.stochastic.kalman import SmootherResult, kalman_filter, rts_smoother

FloatArray = NDArray[np.float64]

#: Step halvings tried when a new parameter set lowers the likelihood.
MAX_HALVINGS = 6
#: Adaptive over-relaxation: step multiplier growth per accepted step, and its cap.
OVERRELAX_GROWTH = 1.5
OVERRELAX_MAX = 30.0


@dataclass(frozen=True)
class EMResult:
    """Parameters found by :func:`em_fit`.

    Attributes
    ----------
    tau : float
        Time scale in 1/s (the movement's duration is ``1 / tau``).
    goal : ndarray, shape (n_dof,)
        Goal ``g``.
    q : ndarray, shape (n_dof, 2, 2)
        Process-noise covariance of ``(z, p)`` per step (squared length unit).
    r : ndarray, shape (n_dof,)
        Observation-noise variance (squared length unit).
    start : ndarray, shape (n_dof,)
        ``p0`` used by the scaling ``s = (g - p0) / delta_g`` (the first sample).
    log_likelihood : float
        ``ln p(Y | theta)`` at the returned parameters, summed over DOF (nats).
    history : ndarray, shape (n_iter + 1,)
        Log-likelihood at the start and after every iteration (non-decreasing).
    n_iter : int
        Iterations performed.
    converged : bool
        Whether the improvement fell below ``tol`` before ``n_iter`` ran out.
    """

    tau: float
    goal: FloatArray
    q: FloatArray
    r: FloatArray
    start: FloatArray
    log_likelihood: float
    history: FloatArray
    n_iter: int
    converged: bool


def _e_step(prob: _Problem, par: _Params) -> tuple[float, _Moments]:
    model, inputs = _model(prob, par)
    filt = kalman_filter(model, prob.y[:, :, None], inputs)
    sm: SmootherResult = rts_smoother(model, filt)
    m, P = sm.means, sm.covs
    outer = np.einsum("tdi,tdj->tdij", m, m)
    mom = _Moments(
        m0=m[:-1],
        m1=m[1:],
        s00=P[:-1] + outer[:-1],
        s11=P[1:] + outer[1:],
        s10=sm.cross_covs + np.einsum("tdi,tdj->tdij", m[1:], m[:-1]),
        p_mean=m[:, :, 1],
        p_var=P[:, :, 1, 1],
    )
    return float(np.sum(filt.log_likelihood)), mom


def _extrapolate(par: _Params, cand: _Params, eta: float) -> _Params | None:
    """``par + eta (cand - par)``; ``tau``, ``R`` and a diagonal ``Q`` in log space."""
    tau = par.tau * (cand.tau / par.tau) ** eta
    goal = par.goal + eta * (cand.goal - par.goal)
    r = par.r * (cand.r / par.r) ** eta
    if np.all(par.q[:, 0, 1] == 0) and np.all(cand.q[:, 0, 1] == 0):
        dq = np.einsum("dii->di", par.q)
        dc = np.einsum("dii->di", cand.q)
        q = (dq * (dc / dq) ** eta)[:, :, None] * np.eye(2)
    else:
        q = par.q + eta * (cand.q - par.q)
        if np.any(np.linalg.eigvalsh(q) <= 0):
            return None
    new = _Params(float(tau), goal, q, r)
    finite = np.isfinite(new.tau) and all(np.all(np.isfinite(a)) for a in (goal, q, r))
    return new if finite else None


def em_fit(
    primitive: Primitive,
    y: FloatArray,
    dt: float,
    *,
    tau0: float | None = None,
    g0: FloatArray | None = None,
    q0: FloatArray | None = None,
    r0: FloatArray | None = None,
    start_velocity: FloatArray | None = None,
    n_iter: int = 50,
    tol: float = 1e-6,
    fit_tau: bool = True,
    fit_goal: bool = True,
    fit_q: bool = True,
    fit_r: bool = True,
    joint: bool = True,
    q_form: Literal["diag", "full"] = "diag",
    overrelax: bool = False,
) -> EMResult:
    """Maximum-likelihood ``tau, g, Q, R`` of ``primitive`` for the observed ``y`` by EM.

    Parameters
    ----------
    primitive : Primitive
        Library primitive (weights, ``delta_g``, gains are fixed).
    y : ndarray, shape (n, n_dof)
        Observed positions every ``dt`` seconds, from the movement's start on; it may end
        before the movement does. NaN entries are missing observations; ``y[0]`` must
        be finite (it is ``p0`` and the prior mean of ``p_0``).
    dt : float
        Sample period in seconds.
    tau0 : float, optional
        Starting ``tau`` in 1/s; default ``1 / ((n - 1) dt)``, the piece's own duration.
    g0 : ndarray, shape (n_dof,), optional
        Starting goal; default the last finite sample of each DOF.
    q0 : ndarray, shape (n_dof, 2, 2) or (2, 2), optional
        Starting ``Q``; default ``(Q_SD_RATIO * extent)^2 I``.
    r0 : ndarray, shape (n_dof,), optional
        Starting ``R``; default ``primitive.noise * extent^2``, at least
        ``(R_SD_RATIO * extent)^2``. ``extent`` is ``max(np.ptp(y, axis=0))``.
    start_velocity : ndarray, shape (n_dof,), optional
        ``v0`` of the prior mean ``(v0 / tau, y_0)`` of ``s_0``, units per second;
        default a second-order finite difference of the first three samples.
    n_iter : int
        Maximum number of EM iterations.
    tol : float
        Stop when an iteration improves the log-likelihood by less than
        ``tol * max(1, |ln p|)``.
    fit_tau, fit_goal, fit_q, fit_r : bool
        Which parameters EM updates (the others stay at their starting values).
    joint : bool
        Update ``(tau, g)`` jointly (exact conditional maximiser) rather than the paper's
        ``tau`` then ``g``; better on short pieces, equal otherwise (module docstring).
    q_form : {"diag", "full"}
        ``Q`` per DOF diagonal (default: the ``z``-``p`` correlation is poorly identified
        from positions alone) or a full 2x2 covariance.
    overrelax : bool
        Adaptive over-relaxation: extrapolate accepted steps by a growing factor (1.5x
        per success, reset on failure). Off by default: on 85 % pieces it jumped to a
        worse local optimum (``tau`` 35 % low, goal far beyond the piece).

    Returns
    -------
    EMResult

    Raises
    ------
    InvalidTrajectoryError
        If ``y`` has the wrong shape, fewer than 4 samples, a non-finite first sample,
        or the arguments are out of range.
    """
    prob, par = _setup(primitive, y, dt, tau0, g0, q0, r0, start_velocity, q_form)
    if n_iter < 0:
        raise InvalidTrajectoryError(f"n_iter must be >= 0, got {n_iter}")
    flags = {"fit_tau": fit_tau, "fit_goal": fit_goal, "fit_q": fit_q, "fit_r": fit_r}
    ll, mom = _e_step(prob, par)
    history = [ll]
    converged = False
    eta = 1.0
    it = 0
    for it in range(1, n_iter + 1):  # noqa: B007
        cand = _m_step(prob, par, mom, joint=joint, **flags)
        accepted = None
        if overrelax and eta > 1.0:
            trial = _extrapolate(par, cand, eta)
            if trial is not None:
                t_ll, t_mom = _e_step(prob, trial)
                if np.isfinite(t_ll) and t_ll >= ll:
                    accepted = (trial, t_ll, t_mom)
        if accepted is None:
            eta = 1.0
            step = 1.0
            for _ in range(MAX_HALVINGS + 1):
                trial = par.toward(cand, step)
                t_ll, t_mom = _e_step(prob, trial)
                if np.isfinite(t_ll) and t_ll >= ll:
                    accepted = (trial, t_ll, t_mom)
                    break
                step *= 0.5
        if accepted is None:
            history.append(ll)
            converged = True
            break
        eta = min(eta * OVERRELAX_GROWTH, OVERRELAX_MAX)
        gain = accepted[1] - ll
        par, ll, mom = accepted
        history.append(ll)
        if gain < tol * max(1.0, abs(ll)):
            converged = True
            break
    return EMResult(
        tau=par.tau,
        goal=par.goal.copy(),
        q=par.q.copy(),
        r=par.r.copy(),
        start=prob.start.copy(),
        log_likelihood=ll,
        history=np.asarray(history),
        n_iter=it if n_iter > 0 else 0,
        converged=converged,
    )


def learn_noise(
    primitive: Primitive,
    demonstrations: Sequence[FloatArray],
    dt: float,
    *,
    n_iter: int = 30,
    q0: FloatArray | None = None,
) -> FloatArray:
    """Section 5 training of the observation noise, relative to each demonstration's extent.

    For each demonstration, EM updates ``R`` only, with ``tau`` and ``g`` fixed to the
    demonstration's own duration and end point and ``Q`` fixed (default
    ``(Q_SD_RATIO * extent)^2 I``). The learned ``R`` is divided by the squared extent
    (``max`` over DOF of ``np.ptp``) and averaged over demonstrations, the dimensionless
    convention of :attr:`engine.primitives.primitive.Primitive.noise`.

    Parameters
    ----------
    primitive : Primitive
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
        Complete movements sampled every ``dt`` seconds.
    dt : float
        Sample period in seconds.
    n_iter : int
        EM iterations per demonstration.

    Returns
    -------
    ndarray, shape (n_dof,)
        Relative observation-noise variance per DOF.
    """
    if len(demonstrations) == 0:
        raise InvalidTrajectoryError("at least one demonstration is needed")
    acc = np.zeros(primitive.n_dof)
    for d in demonstrations:
        d = np.asarray(d, dtype=float)
        res = em_fit(
            primitive,
            d,
            dt,
            tau0=1.0 / ((d.shape[0] - 1) * dt),
            g0=d[-1],
            q0=q0,
            n_iter=n_iter,
            fit_tau=False,
            fit_goal=False,
            fit_q=False,
            fit_r=True,
        )
        acc += res.r / _extent(d) ** 2
    return acc / len(demonstrations)
