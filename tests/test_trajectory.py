"""Trajectories: closed-form values, C² continuity, derivatives by finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from ftcontrol.trajectory import QuinticSpline, Sinusoids, cartesian_reference, minimum_jerk
from ftcontrol.verify import _fd

TIMES = np.array([0.0, 0.75, 1.5, 2.25, 3.0])
WAYPOINTS = np.array(
    [[0, 0.9, -0.4], [1.5, 1.05, -1.0], [0.1, 1.4, 0.6], [1.3, 1.6, -0.9], [0.1, 1.2, -0.4]]
)


def test_minimum_jerk_closed_form() -> None:
    """q(T/2) is the midpoint; the peak speed is 15/8 Δq/T, at T/2; rest at both ends."""
    start, goal, T = np.array([0.0, 1.0]), np.array([1.0, -0.5]), 0.8
    traj = minimum_jerk(start, goal, T)
    q, qd, qdd = traj.evaluate(np.array([0.0, T / 2, T]))
    np.testing.assert_allclose(q, [start, (start + goal) / 2, goal], atol=1e-15)
    np.testing.assert_allclose(qd[1], 15 / 8 * (goal - start) / T, rtol=1e-13)
    np.testing.assert_allclose(qd[[0, 2]], 0.0, atol=1e-13)
    np.testing.assert_allclose(qdd[[0, 1, 2]], 0.0, atol=1e-12)  # inflection at T/2


@pytest.mark.parametrize("via", ["auto", "zero"])
def test_quintic_spline_passes_through_waypoints_and_is_c2(via: str) -> None:
    traj = QuinticSpline(TIMES, WAYPOINTS, via)
    q, qd, qdd = traj.evaluate(TIMES)
    np.testing.assert_allclose(q, WAYPOINTS, atol=1e-13)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-13)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-11)  # accelerations are zero at waypoints
    if via == "zero":
        np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    eps = 1e-9  # continuity of q, q̇, q̈ across every waypoint
    for tk in TIMES[1:-1]:
        left = traj.evaluate(np.array([tk - eps]))
        right = traj.evaluate(np.array([tk + eps]))
        for a, b, scale in zip(left, right, (1, 10, 100), strict=True):
            np.testing.assert_allclose(a, b, atol=scale * 1e-7)


@pytest.mark.parametrize(
    "traj",
    [
        QuinticSpline(TIMES, WAYPOINTS),
        Sinusoids(
            np.array([0.2, 1.2]),
            np.array([[0.3, 0.2], [0.1, -0.15]]),
            np.array([0.5, 1.3]),
            np.array([[0.0, 0.5], [1.0, 2.0]]),
            ramp=0.4,
            length=3.0,
        ),
    ],
    ids=["quintic", "sinusoids"],
)
def test_derivatives_match_finite_differences(traj) -> None:
    for t in np.linspace(0.07, 2.93, 20):  # off the knots (0.75 s apart), where jerk jumps
        _, qd, qdd = (x[0] for x in traj.evaluate(np.array([t])))
        np.testing.assert_allclose(
            qd, _fd(lambda h, t=t: traj.evaluate(np.array([t + h]))[0][0], 1e-4), atol=1e-8
        )
        np.testing.assert_allclose(
            qdd, _fd(lambda h, t=t: traj.evaluate(np.array([t + h]))[1][0], 1e-4), atol=1e-6
        )


def test_sinusoids_start_at_rest_at_the_centre() -> None:
    traj = Sinusoids(
        np.array([0.2, 1.2]),
        np.array([[0.3, 0.2]]),
        np.array([0.7]),
        np.array([[0.4, 1.1]]),
        ramp=0.5,
        length=2.0,
    )
    q, qd, qdd = traj.evaluate(np.array([0.0]))
    np.testing.assert_allclose(q[0], [0.2, 1.2], atol=1e-15)
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(qdd[0], 0.0, atol=1e-15)


def test_outside_the_time_span_the_trajectory_holds_at_rest() -> None:
    traj = QuinticSpline(TIMES, WAYPOINTS)
    q, qd, qdd = traj.evaluate(np.array([-1.0, 5.0]))
    np.testing.assert_allclose(q, WAYPOINTS[[0, -1]])
    assert np.all(qd == 0) and np.all(qdd == 0)


def test_cartesian_reference_derivatives(scara) -> None:
    traj = QuinticSpline(TIMES, WAYPOINTS)
    lengths = scara.params.length

    def x_at(t: float) -> np.ndarray:
        return cartesian_reference(lengths, *traj.evaluate(np.array([t])))

    for t in (0.3, 1.1, 2.6):
        _, xd, xdd = (a[0] for a in x_at(t))
        np.testing.assert_allclose(xd, _fd(lambda h, t=t: x_at(t + h)[0][0], 1e-4), atol=1e-9)
        np.testing.assert_allclose(xdd, _fd(lambda h, t=t: x_at(t + h)[1][0], 1e-4), atol=1e-7)


def test_bad_waypoints_are_refused() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        QuinticSpline(np.array([0.0, 0.0]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"shape \(3, n\)"):
        QuinticSpline(np.array([0.0, 1.0, 2.0]), np.zeros((2, 3)))
