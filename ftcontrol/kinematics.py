"""Planar forward kinematics of an n-link revolute chain (end-effector point in the plane).

x = Σ_i l_i cos(θ_1 + … + θ_i),  y = Σ_i l_i sin(θ_1 + … + θ_i), with l_n the distance from
the last joint to the end-effector site. Shapes: q (n,), x (2,) [m], J (2, n) [m/rad].
The kernels write into ``out``; :func:`forward_kinematics_batch` is the vectorised form used to
post-process whole trajectories.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def forward_kinematics(l, q, out):
    """End-effector position [m] into ``out`` (2,)."""
    th = 0.0
    out[0] = 0.0
    out[1] = 0.0
    for i in range(q.shape[0]):
        th += q[i]
        out[0] += l[i] * math.cos(th)
        out[1] += l[i] * math.sin(th)


@njit(cache=True)
def jacobian(l, q, out):
    """Planar Jacobian ∂x/∂q [m/rad] into ``out`` (2, n)."""
    n = q.shape[0]
    th = 0.0
    for i in range(n):
        out[0, i] = 0.0
        out[1, i] = 0.0
    for i in range(n):
        th += q[i]
        c = l[i] * math.cos(th)
        s = l[i] * math.sin(th)
        for j in range(i + 1):  # link i moves with every joint j ≤ i
            out[0, j] -= s
            out[1, j] += c


@njit(cache=True)
def jacobian_dot_qd(l, q, qd, out):
    """J̇(q, q̇) q̇ [m/s²] into ``out`` (2,): the velocity-product part of ẍ = J q̈ + J̇ q̇."""
    th = 0.0
    w = 0.0
    out[0] = 0.0
    out[1] = 0.0
    for i in range(q.shape[0]):
        th += q[i]
        w += qd[i]  # absolute angular speed of link i
        out[0] -= l[i] * math.cos(th) * w * w
        out[1] -= l[i] * math.sin(th) * w * w


def forward_kinematics_batch(l: np.ndarray, q: np.ndarray) -> np.ndarray:
    """End-effector positions [m], shape (T, 2), for joint angles q of shape (T, n)."""
    th = np.cumsum(q, axis=1)
    return np.stack([(l * np.cos(th)).sum(axis=1), (l * np.sin(th)).sum(axis=1)], axis=1)


def cartesian_velocity_batch(l: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """End-effector velocity ẋ = J q̇ [m/s], shape (T, 2), for q, q̇ of shape (T, n)."""
    th = np.cumsum(q, axis=1)
    w = np.cumsum(qd, axis=1)
    return np.stack([-(l * np.sin(th) * w).sum(axis=1), (l * np.cos(th) * w).sum(axis=1)], axis=1)


def cartesian_acceleration_batch(
    l: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """End-effector acceleration ẍ = J q̈ + J̇ q̇ [m/s²], shape (T, 2)."""
    th = np.cumsum(q, axis=1)
    w = np.cumsum(qd, axis=1)
    a = np.cumsum(qdd, axis=1)
    c, s = l * np.cos(th), l * np.sin(th)
    return np.stack([(-s * a - c * w * w).sum(axis=1), (c * a - s * w * w).sum(axis=1)], axis=1)
