"""Bayesian linear-regression evidence with a Normal-Gamma prior (engine.primitives.evidence)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy.special import gammaln

from engine.primitives.evidence import A0, ALPHA, B0, log_evidence


def _log_joint(w, beta, phi, t, alpha, a0, b0):
    """ln N(t | phi w, 1/beta) + ln N(w | 0, 1/(alpha beta)) + ln Gam(beta | a0, b0)."""
    n = t.shape[0]
    r = t - phi[:, 0] * w
    return (
        0.5 * n * np.log(beta / (2 * np.pi))
        - 0.5 * beta * np.sum(r**2)
        + 0.5 * np.log(alpha * beta / (2 * np.pi))
        - 0.5 * alpha * beta * w**2
        + a0 * np.log(b0)
        - gammaln(a0)
        + (a0 - 1) * np.log(beta)
        - b0 * beta
    )


def _numeric_log_evidence(phi, t, alpha, a0, b0):
    """ln of the double integral over w and beta of the joint density (scipy dblquad)."""
    prec = alpha + float(phi[:, 0] @ phi[:, 0])
    m = float(phi[:, 0] @ t) / prec
    a_n = a0 + 0.5 * t.shape[0]
    b_n = b0 + 0.5 * float(t @ t - prec * m**2)
    beta_mode = max((a_n - 1) / b_n, 1e-3)
    c = _log_joint(m, beta_mode, phi, t, alpha, a0, b0)

    def f(w, beta):
        return np.exp(_log_joint(w, beta, phi, t, alpha, a0, b0) - c)

    def half_width(beta):
        return 40.0 / np.sqrt(beta * prec)

    total = 0.0
    # Split beta at the mode so that quad sees the peak; beyond 60 / b_n the tail is nil.
    for lo, hi in ((0.0, beta_mode), (beta_mode, 60.0 * a_n / b_n)):
        val, _ = integrate.dblquad(
            f,
            lo,
            hi,
            lambda b: m - half_width(b),
            lambda b: m + half_width(b),
            epsabs=0.0,
            epsrel=1e-7,
        )
        total += val
    return c + np.log(total)


@pytest.mark.parametrize(
    ("alpha", "a0", "b0"),
    [(0.5, 2.0, 1.0), (2.0, 3.0, 0.5), (ALPHA, A0, B0)],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_log_evidence_against_numeric_integration(alpha, a0, b0, seed):
    """N = 4 points, M = 1 weight: the closed form equals a dblquad over (w, beta) to 1e-4."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0.5, 2.0, (4, 1))
    t = 0.8 * phi[:, 0] + 0.3 * rng.standard_normal(4)
    got = log_evidence(phi, t, alpha=alpha, a0=a0, b0=b0)
    ref = _numeric_log_evidence(phi, t, alpha, a0, b0)
    assert got == pytest.approx(ref, rel=1e-4, abs=1e-4)


def test_log_evidence_of_two_weights_against_the_marginal_student_t():
    """M = 2: ln p(t) equals the multivariate Student-t density of t (rtol 1e-10).

    Integrating w and beta out of the Normal-Gamma model gives
    t ~ St(0, (b0 / a0) (I + Phi Phi^T / alpha), 2 a0).
    """
    from scipy.stats import multivariate_t

    rng = np.random.default_rng(5)
    phi = rng.standard_normal((7, 2))
    t = phi @ np.array([1.0, -0.5]) + 0.2 * rng.standard_normal(7)
    alpha, a0, b0 = 0.7, 1.5, 0.4
    shape = (b0 / a0) * (np.eye(7) + phi @ phi.T / alpha)
    ref = multivariate_t(loc=np.zeros(7), shape=shape, df=2 * a0).logpdf(t)
    assert log_evidence(phi, t, alpha=alpha, a0=a0, b0=b0) == pytest.approx(ref, rel=1e-10)


def test_more_data_favours_the_true_model_more():
    """The log-evidence margin of the generating basis over an unrelated one grows with N."""
    rng = np.random.default_rng(2)
    margins = []
    for n in (10, 40, 160):
        x = np.linspace(0.0, 1.0, n)
        true_phi = np.stack([np.sin(2 * np.pi * x), x], axis=1)
        other_phi = np.stack([np.exp(-10 * (x - 0.2) ** 2), np.exp(-10 * (x - 0.8) ** 2)], axis=1)
        t = true_phi @ np.array([1.0, 0.5]) + 0.1 * rng.standard_normal(n)
        margins.append(log_evidence(true_phi, t) - log_evidence(other_phi, t))
    assert 0 < margins[0] < margins[1] < margins[2]


def test_log_evidence_is_finite_for_an_exact_fit():
    """Targets exactly in the span of Phi still give a finite evidence (b_N > 0 via b0)."""
    phi = np.stack([np.ones(5), np.arange(5.0)], axis=1)
    assert np.isfinite(log_evidence(phi, phi @ np.array([2.0, -1.0])))
