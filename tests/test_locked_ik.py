"""IK around a locked joint 2 (eq. 50-63): forward-kinematics round trip, finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from ftcontrol.kinematics import forward_kinematics
from ftcontrol.locked_ik import OUT_SIZE, locked_joint2_ik
from ftcontrol.verify import _fd

L = np.array([0.325, 0.275, 0.2])


def _path(t: float) -> np.ndarray:
    """x, y, ẋ, ẏ, ẍ, ÿ of a smooth closed curve inside the reduced arm's annulus."""
    w1, w2 = 2.0, 3.0
    return np.array(
        [
            0.35 + 0.1 * np.cos(w1 * t),
            0.2 + 0.08 * np.sin(w2 * t),
            -0.1 * w1 * np.sin(w1 * t),
            0.08 * w2 * np.cos(w2 * t),
            -0.1 * w1**2 * np.cos(w1 * t),
            -0.08 * w2**2 * np.sin(w2 * t),
        ]
    )


def _solve(t: float, theta2: float, sigma: float) -> np.ndarray:
    out = np.empty(OUT_SIZE)
    locked_joint2_ik(*L, theta2, sigma, *_path(t), out)
    return out


@pytest.mark.parametrize("sigma", [1.0, -1.0])
@pytest.mark.parametrize("theta2", [0.4, 1.1, -1.6, 2.3])
def test_round_trip_and_rates(theta2: float, sigma: float) -> None:
    x = np.empty(2)
    for t in np.linspace(0.0, 3.0, 13):
        o = _solve(t, theta2, sigma)
        if abs(o[6]) >= 1.0:  # outside the annulus of this lock angle: nothing to check
            continue
        forward_kinematics(L, np.array([o[0], theta2, o[1]]), x)
        np.testing.assert_allclose(x, _path(t)[:2], atol=1e-14)
        d = _fd(lambda h, t=t: _solve(t + h, theta2, sigma), 1e-4)
        np.testing.assert_allclose(o[2:4], d[0:2], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(o[4:6], d[2:4], rtol=1e-6, atol=1e-8)
        # the elbow branch is the one asked for
        assert (
            np.sign(o[1] + theta2 - np.arctan2(L[1] * np.sin(theta2), L[0] + L[1] * np.cos(theta2)))
            == sigma
        )
