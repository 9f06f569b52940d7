"""Section 4.2: Bayesian linear-regression model evidence with a Normal-Gamma prior.

For targets ``t`` (N,) and inputs ``Phi`` (N, M) with the prior
``p(w, beta) = N(w | 0, beta^-1 S0) Gam(beta | a0, b0)``, ``S0 = alpha^-1 I``, the evidence
integrates out both ``w`` and the noise precision ``beta``::

    ln p(t) = ln G(a_N) - ln G(a0) + a0 ln b0 - a_N ln b_N
              + 1/2 ln |S_N| - 1/2 ln |S0| - N/2 ln(2 pi)

with ``S_N^-1 = S0^-1 + Phi^T Phi``, ``m_N = S_N Phi^T t``, ``a_N = a0 + N/2`` and
``b_N = b0 + (t^T t - m_N^T S_N^-1 m_N) / 2``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import gammaln

FloatArray = NDArray[np.float64]

#: Broad prior on the weights (the paper's "very small alpha").
ALPHA = 1e-3
#: Gamma prior on the noise precision: weak, mean a0 / b0 = 1 in normalised units.
A0 = 1e-2
B0 = 1e-2


def log_evidence(
    phi: FloatArray, t: FloatArray, *, alpha: float = ALPHA, a0: float = A0, b0: float = B0
) -> float:
    """Log marginal likelihood ``ln p(t | alpha)`` of Bayesian linear regression.

    Parameters
    ----------
    phi : ndarray, shape (n, m)
        Regression inputs (one row per data point).
    t : ndarray, shape (n,)
        Targets.
    alpha : float
        Prior precision factor of the weights (``S0 = I / alpha``).
    a0, b0 : float
        Shape and rate of the Gamma prior on the noise precision.
    """
    phi = np.asarray(phi, dtype=float)
    t = np.asarray(t, dtype=float)
    n, m = phi.shape
    sn_inv = alpha * np.eye(m) + phi.T @ phi
    chol = np.linalg.cholesky(sn_inv)
    mn = np.linalg.solve(sn_inv, phi.T @ t)
    a_n = a0 + 0.5 * n
    b_n = b0 + 0.5 * float(t @ t - mn @ sn_inv @ mn)
    b_n = max(b_n, 1e-300)
    logdet_sn = -2.0 * float(np.sum(np.log(np.diag(chol))))
    logdet_s0 = -m * np.log(alpha)
    return float(
        gammaln(a_n)
        - gammaln(a0)
        + a0 * np.log(b0)
        - a_n * np.log(b_n)
        + 0.5 * logdet_sn
        - 0.5 * logdet_s0
        - 0.5 * n * np.log(2 * np.pi)
    )
