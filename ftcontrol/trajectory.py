"""Desired joint trajectories q_d(t), q̇_d(t), q̈_d(t), at least C², and their Cartesian image.

Three kinds, behind one :class:`Trajectory` interface (``evaluate(t)`` on an array of times):

* :class:`QuinticSpline` (``kind = "quintic"``): quintic Hermite segments through waypoints,
  with position, velocity and acceleration matched at every waypoint (so C²); the velocities at
  interior waypoints are the average of the neighbouring slopes, or zero (rest at every
  waypoint), accelerations are zero there.
* :func:`minimum_jerk` (``kind = "minimum_jerk"``): one rest-to-rest segment, the minimum-jerk
  profile 10s³ − 15s⁴ + 6s⁵ (a two-waypoint QuinticSpline).
* :class:`Sinusoids` (``kind = "sinusoids"``): q_d = c + w(t) Σ_k a_k sin(2π f_k t + p_k), with a
  minimum-jerk ramp w from 0 to 1 so that the arm starts at rest; persistently exciting when the
  frequencies are distinct.

Before its first time a trajectory holds its start, after its last its end (both at rest).
Shapes: t is (T,); q, q̇, q̈ are (T, n) [rad, rad/s, rad/s²].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ftcontrol.kinematics import (
    cartesian_acceleration_batch,
    cartesian_velocity_batch,
    forward_kinematics_batch,
)


class Trajectory(Protocol):
    """A desired joint trajectory."""

    @property
    def n(self) -> int:
        """Number of joints."""
        ...

    @property
    def duration(self) -> float:
        """Time [s] after which the trajectory is at rest."""
        ...

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at times t [s] (T,), each (T, n)."""
        ...


def _quintic_coeffs(
    h: float,
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    p1: np.ndarray,
    v1: np.ndarray,
    a1: np.ndarray,
) -> np.ndarray:
    """Coefficients c[0..5] (6, n) of p(s) = Σ c_k s^k on s ∈ [0, h] meeting both ends."""
    c0, c1, c2 = p0, v0, a0 / 2.0
    dp = p1 - p0 - v0 * h - a0 * h**2 / 2.0
    dv = v1 - v0 - a0 * h
    da = a1 - a0
    c3 = (10.0 * dp - 4.0 * dv * h + da * h**2 / 2.0) / h**3
    c4 = (-15.0 * dp + 7.0 * dv * h - da * h**2) / h**4
    c5 = (6.0 * dp - 3.0 * dv * h + da * h**2 / 2.0) / h**5
    return np.stack([c0, c1, c2, c3, c4, c5])


@dataclass(frozen=True)
class QuinticSpline:
    """Quintic Hermite segments through waypoints (C²).

    Args:
        times: Waypoint times [s], strictly increasing, (K,), K ≥ 2.
        waypoints: Joint angles [rad] at those times, (K, n).
        via_velocity: ``"auto"`` (average of the neighbouring slopes at interior waypoints) or
            ``"zero"`` (rest at every waypoint). The ends are always at rest.
    """

    times: np.ndarray
    waypoints: np.ndarray
    via_velocity: str = "auto"

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        pts = np.asarray(self.waypoints, dtype=float)
        if times.ndim != 1 or len(times) < 2 or np.any(np.diff(times) <= 0):
            raise ValueError(f"times must be ≥ 2 strictly increasing values, got {times.tolist()}")
        if pts.ndim != 2 or pts.shape[0] != len(times):
            raise ValueError(
                f"waypoints must have shape ({len(times)}, n) to match times, got {pts.shape}"
            )
        if self.via_velocity not in ("auto", "zero"):
            raise ValueError(f"via_velocity must be 'auto' or 'zero', got {self.via_velocity!r}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "waypoints", pts)
        vel = np.zeros_like(pts)
        if self.via_velocity == "auto":
            slope = np.diff(pts, axis=0) / np.diff(times)[:, None]
            vel[1:-1] = 0.5 * (slope[:-1] + slope[1:])
        acc = np.zeros_like(pts)
        coeffs = [
            _quintic_coeffs(
                times[k + 1] - times[k], pts[k], vel[k], acc[k], pts[k + 1], vel[k + 1], acc[k + 1]
            )
            for k in range(len(times) - 1)
        ]
        object.__setattr__(self, "_coeffs", np.stack(coeffs))  # (K-1, 6, n)

    @property
    def n(self) -> int:
        return self.waypoints.shape[1]

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tc = np.clip(t, self.times[0], self.times[-1])
        seg = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, len(self.times) - 2)
        s = (tc - self.times[seg])[:, None]
        c = self._coeffs[seg]  # (T, 6, n)
        q = c[:, 0] + s * (c[:, 1] + s * (c[:, 2] + s * (c[:, 3] + s * (c[:, 4] + s * c[:, 5]))))
        qd = c[:, 1] + s * (2 * c[:, 2] + s * (3 * c[:, 3] + s * (4 * c[:, 4] + s * 5 * c[:, 5])))
        qdd = 2 * c[:, 2] + s * (6 * c[:, 3] + s * (12 * c[:, 4] + s * 20 * c[:, 5]))
        outside = (t < self.times[0]) | (t > self.times[-1])
        qd[outside] = 0.0
        qdd[outside] = 0.0
        return q, qd, qdd


def minimum_jerk(
    start: np.ndarray, goal: np.ndarray, duration: float, t0: float = 0.0
) -> QuinticSpline:
    """Rest-to-rest minimum-jerk motion from ``start`` to ``goal`` [rad] in ``duration`` [s]."""
    return QuinticSpline(
        np.array([t0, t0 + duration]), np.stack([np.asarray(start, float), np.asarray(goal, float)])
    )


def _ramp(t: np.ndarray, t_ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk ramp 0 → 1 over [0, t_ramp] and its first two derivatives, each (T,)."""
    if t_ramp <= 0.0:
        one = np.ones_like(t)
        return one, 0 * one, 0 * one
    s = np.clip(t / t_ramp, 0.0, 1.0)
    w = s**3 * (10 - 15 * s + 6 * s**2)
    wd = 30 * s**2 * (1 - s) ** 2 / t_ramp
    wdd = 60 * s * (1 - s) * (1 - 2 * s) / t_ramp**2
    return w, wd, wdd


@dataclass(frozen=True)
class Sinusoids:
    """q_d(t) = c + w(t) Σ_k a_k sin(2π f_k t + p_k), w a minimum-jerk ramp over ``ramp`` s.

    Args:
        center: c [rad], (n,).
        amplitudes: a_k [rad], (K, n): one row per frequency.
        frequencies: f_k [Hz], (K,).
        phases: p_k [rad], (K, n).
        ramp: Duration [s] of the ramp-in from rest.
        length: Duration [s] of the trajectory (it keeps oscillating after, but ``duration``
            says how long a scenario should run).
    """

    center: np.ndarray
    amplitudes: np.ndarray
    frequencies: np.ndarray
    phases: np.ndarray
    ramp: float
    length: float

    def __post_init__(self) -> None:
        c = np.asarray(self.center, dtype=float)
        a = np.atleast_2d(np.asarray(self.amplitudes, dtype=float))
        f = np.atleast_1d(np.asarray(self.frequencies, dtype=float))
        p = np.atleast_2d(np.asarray(self.phases, dtype=float))
        if a.shape != (len(f), len(c)) or p.shape != a.shape:
            raise ValueError(
                f"amplitudes and phases must have shape ({len(f)}, {len(c)}) (frequencies × "
                f"joints), got {a.shape} and {p.shape}"
            )
        for name, val in (("center", c), ("amplitudes", a), ("frequencies", f), ("phases", p)):
            object.__setattr__(self, name, val)

    @property
    def n(self) -> int:
        return len(self.center)

    @property
    def duration(self) -> float:
        return float(self.length)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w, wd, wdd = (x[:, None] for x in _ramp(t, self.ramp))
        om = 2 * np.pi * self.frequencies  # (K,)
        arg = t[:, None, None] * om[None, :, None] + self.phases[None]  # (T, K, n)
        s = (self.amplitudes * np.sin(arg)).sum(axis=1)
        sd = (self.amplitudes * om[:, None] * np.cos(arg)).sum(axis=1)
        sdd = -(self.amplitudes * (om**2)[:, None] * np.sin(arg)).sum(axis=1)
        q = self.center + w * s
        qd = wd * s + w * sd
        qdd = wdd * s + 2 * wd * sd + w * sdd
        return q, qd, qdd


def cartesian_reference(
    lengths: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Cartesian path x_d = FK(q_d) with ẋ_d and ẍ_d [m, m/s, m/s²], each (T, 2)."""
    return (
        forward_kinematics_batch(lengths, q),
        cartesian_velocity_batch(lengths, q, qd),
        cartesian_acceleration_batch(lengths, q, qd, qdd),
    )
