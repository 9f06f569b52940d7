"""The Savitzky-Golay derivative of :mod:`engine.kinematics` against scipy's filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from engine.kinematics import savgol_derivative, smoothed_velocity, velocity_profile


@pytest.mark.parametrize("shape", [(640, 2), (501,), (12, 3), (7, 1), (2000, 3)])
@pytest.mark.parametrize(("window", "order"), [(7, 3), (5, 3), (11, 3), (5, 4), (9, 2)])
def test_savgol_derivative_is_scipys_filter_bit_for_bit(shape, window, order):
    if window > shape[0]:
        pytest.skip("the window is longer than the signal (scipy refuses it too)")
    rng = np.random.default_rng(sum(shape) + window)
    for scale in (1e-3, 1.0, 250.0):
        x = np.cumsum(rng.normal(size=shape), axis=0) * scale
        expected = savgol_filter(x, window, order, deriv=1, delta=0.01, axis=0)
        np.testing.assert_array_equal(savgol_derivative(x, window, order, 0.01), expected)


def test_velocity_and_profile_keep_scipys_values():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(size=(300, 2)), axis=0)
    v = smoothed_velocity(y, 0.01)
    np.testing.assert_array_equal(v, savgol_filter(y, 7, 3, deriv=1, delta=0.01, axis=0))
    speed = np.sqrt(np.sum(v**2, axis=1))
    accel = savgol_filter(speed, 7, 3, deriv=1, delta=0.01)
    v2, a2 = speed**2, accel**2
    np.testing.assert_array_equal(velocity_profile(v, 0.01), v2 / v2.mean() + a2 / a2.mean())


def test_a_short_recording_uses_the_whole_window():
    y = np.linspace(0.0, 1.0, 6)[:, None] ** 2
    np.testing.assert_array_equal(
        smoothed_velocity(y, 0.1), savgol_filter(y, 5, 3, deriv=1, delta=0.1, axis=0)
    )
