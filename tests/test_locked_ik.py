"""IK around a locked joint 2 (eq. 50-63): forward-kinematics round trip, finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from ftcontrol.kinematics import forward_kinematics
from ftcontrol.locked_ik import OUT_SIZE, locked_joint2_ik
from ftcontrol.verify import _fd

L = np.array([0.325, 0.275, 0.2])


def _path(t: float, r: float = 0.4) -> np.ndarray:
    """x, y, ẋ, ẏ, ẍ, ÿ of a smooth closed curve about the base, through all four quadrants
    (atan2's branches), its radius r + 0.03 sin 5t [m]."""
    w, a, k = 2.0, 0.03, 5.0
    rho = r + a * np.sin(k * t)
    rd = a * k * np.cos(k * t)
    rdd = -a * k * k * np.sin(k * t)
    c, s = np.cos(w * t), np.sin(w * t)
    return np.array(
        [
            rho * c,
            rho * s,
            rd * c - rho * w * s,
            rd * s + rho * w * c,
            rdd * c - 2 * rd * w * s - rho * w * w * c,
            rdd * s + 2 * rd * w * c - rho * w * w * s,
        ]
    )


def _inside(theta2: float) -> float:
    """The middle radius of the reduced arm's annulus for this lock angle [m]."""
    lv = np.hypot(L[0] + L[1] * np.cos(theta2), L[1] * np.sin(theta2))
    return 0.5 * (abs(lv - L[2]) + lv + L[2])


def _solve(t: float, theta2: float, sigma: float) -> np.ndarray:
    out = np.empty(OUT_SIZE)
    locked_joint2_ik(*L, theta2, sigma, *_path(t, _inside(theta2)), out)
    return out


@pytest.mark.parametrize("sigma", [1.0, -1.0])
@pytest.mark.parametrize("theta2", [0.4, 1.1, -1.6, 2.3])
def test_round_trip_and_rates(theta2: float, sigma: float) -> None:
    x = np.empty(2)
    ts = np.linspace(0.0, np.pi, 25)  # a whole turn about the base
    quadrants = {(bool(p[0] > 0), bool(p[1] > 0)) for p in (_path(t) for t in ts)}
    assert len(quadrants) == 4
    for t in ts:
        o = _solve(t, theta2, sigma)
        assert abs(o[6]) < 1.0  # every point of the path is inside the annulus: none skipped
        forward_kinematics(L, np.array([o[0], theta2, o[1]]), x)
        np.testing.assert_allclose(x, _path(t, _inside(theta2))[:2], atol=1e-14)

        def near(h: float, t: float = t, o: np.ndarray = o) -> np.ndarray:
            # θ1 from atan2 wraps by 2π where the path crosses the negative x axis
            p = _solve(t + h, theta2, sigma)
            p[0] = o[0] + (p[0] - o[0] + np.pi) % (2 * np.pi) - np.pi
            return p

        d = _fd(near, 1e-4)
        np.testing.assert_allclose(o[2:4], d[0:2], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(o[4:6], d[2:4], rtol=1e-6, atol=1e-8)
        # the elbow branch is the one asked for
        assert (
            np.sign(o[1] + theta2 - np.arctan2(L[1] * np.sin(theta2), L[0] + L[1] * np.cos(theta2)))
            == sigma
        )
