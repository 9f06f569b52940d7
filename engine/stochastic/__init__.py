"""The stochastic DMP (Section 3 of Meier, Theodorou and Schaal 2012).

The primitive written as a linear dynamical system with process and observation noise
(Section 3.1, :mod:`~engine.stochastic.lds`), the Kalman filter and RTS smoother that
give its likelihood and smoothed states (:mod:`~engine.stochastic.kalman`), and EM, which
fits a primitive's ``tau``, goal and noise to an observed, possibly partial, movement
(Section 3.2, :mod:`~engine.stochastic.em` with its problem set-up and M-step).
"""

from engine.stochastic.em import EMResult, em_fit, learn_noise
from engine.stochastic.kalman import (
    FilterResult,
    LinearGaussianModel,
    SmootherResult,
    kalman_filter,
    rts_smoother,
)

__all__ = [
    "EMResult",
    "FilterResult",
    "LinearGaussianModel",
    "SmootherResult",
    "em_fit",
    "kalman_filter",
    "learn_noise",
    "rts_smoother",
]
