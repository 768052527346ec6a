"""New joint references around a locked joint, along the same Cartesian path, in Numba.

Two methods, both writing the references of every joint (the locked one held at its angle,
with zero speed and acceleration):

* :func:`closed_form_lock2` — the paper's eq. 50-63 (corrected, :mod:`ftcontrol.locked_ik`) for
  joint 2 of a 3R arm. A target outside the reduced arm's annulus [|l_v − l3|, l_v + l3] is
  replaced by the nearest reachable point (radial projection, ``margin`` inside the boundary,
  with the radial parts of its velocity and acceleration removed) and reported unreachable.
* :func:`clik_step` — any set of locked joints of any planar arm: second-order closed-loop
  inverse kinematics on the Jacobian without the locked columns, q̈_r = J_r^# (ẍ_d − J̇ q̇_r +
  K_d (ẋ_d − J q̇_r) + K_p (x_d − FK(q_r))), with a damped pseudo-inverse J_r^#, integrated at the
  control rate. Near or beyond the reach the damping keeps it finite and it settles at the
  nearest point it can reach. With a posture (a joint trajectory), the spare motion follows it
  in the task's null space: how the reference returns to the table after a lock is withdrawn,
  without leaving the path.

:func:`blend` removes the step between the arm's state at the switch and the new references
with a quintic offset that decays to zero over ``blend_time``.
"""

from __future__ import annotations

import math

from numba import njit

from ftcontrol.kinematics import forward_kinematics, jacobian, jacobian_dot_qd
from ftcontrol.locked_ik import locked_joint2_ik, virtual_link


@njit(cache=True)
def _project_annulus(x, r_lo, r_hi):
    """Nearest point of the annulus to x[0:2], its velocity and acceleration without the
    radial part when projected; writes x in place, returns True when x was reachable."""
    r = math.hypot(x[0], x[1])
    if r_lo <= r <= r_hi:
        return True
    if r < 1e-12:
        ex, ey = 1.0, 0.0
    else:
        ex, ey = x[0] / r, x[1] / r
    target = r_hi if r > r_hi else r_lo
    x[0], x[1] = target * ex, target * ey
    for base in (2, 4):
        radial = x[base] * ex + x[base + 1] * ey
        x[base] -= radial * ex
        x[base + 1] -= radial * ey
    return False


@njit(cache=True)
def closed_form_lock2(l, theta2, sigma, margin, xd, q, qd, qdd, work):
    """References of a 3R arm with joint 2 locked at ``theta2``, for the Cartesian target.

    Args:
        l: Link lengths [m], (3,).
        theta2: Locked angle [rad].
        sigma: Elbow branch ±1 (keep the one the arm is on).
        margin: Distance [m] kept inside the annulus.
        xd: Target x, y, ẋ, ẏ, ẍ, ÿ (6,) [m, m/s, m/s²]; copied, not changed.
        q, qd, qdd: Outputs (3,).
        work: Scratch (13,).

    Returns:
        True when the target was reachable (False: the nearest reachable point was used).
    """
    lv, _, _ = virtual_link(l[0], l[1], theta2)
    x = work[0:6]
    for i in range(6):
        x[i] = xd[i]
    ok = _project_annulus(x, abs(lv - l[2]) + margin, lv + l[2] - margin)
    out = work[6:13]
    locked_joint2_ik(l[0], l[1], l[2], theta2, sigma, x[0], x[1], x[2], x[3], x[4], x[5], out)
    q[0], q[1], q[2] = out[0], theta2, out[1]
    qd[0], qd[1], qd[2] = out[2], 0.0, out[3]
    qdd[0], qdd[1], qdd[2] = out[4], 0.0, out[5]
    return ok


@njit(cache=True)
def clik_step(l, locked, q, qd, qdd, xd, kp, kd, damping, tc, work, posture=None, pkp=0.0, pkd=0.0):
    """One control tick of second-order CLIK with the ``locked`` joints held; updates q, q̇, q̈.

    Args:
        l: Link lengths [m], (n,).
        locked: 1.0 for each locked joint, else 0.0, (n,) (their q is left as it is, with
            q̇ = q̈ = 0).
        q, qd, qdd: Reference state (n,), integrated in place.
        xd: Target x, y, ẋ, ẏ, ẍ, ÿ (6,).
        kp, kd: Task-space gains [1/s², 1/s].
        damping: λ of the damped pseudo-inverse [m].
        tc: Control period [s].
        work: Scratch, (6n + 12,).
        posture: A joint trajectory (q_t, q̇_t, q̈_t), (3n,), to follow in the task's null
            space: q̈ += (I − J^# J)(q̈_t + k_d (q̇_t − q̇) + k_p (q_t − q)). None: no posture.
        pkp, pkd: The posture's gains k_p [1/s²], k_d [1/s].

    Returns:
        The task-space position error ‖x_d − FK(q)‖ [m] before the step.
    """
    n = q.shape[0]
    x = work[0:2]
    jdq = work[2:4]
    a = work[4:6]
    jac = work[6 : 6 + 2 * n].reshape((2, n))
    forward_kinematics(l, q, x)
    jacobian(l, q, jac)
    jacobian_dot_qd(l, q, qd, jdq)
    ex, ey = xd[0] - x[0], xd[1] - x[1]
    vx = 0.0
    vy = 0.0
    for j in range(n):
        vx += jac[0, j] * qd[j]
        vy += jac[1, j] * qd[j]
    a[0] = xd[4] - jdq[0] + kd * (xd[2] - vx) + kp * ex
    a[1] = xd[5] - jdq[1] + kd * (xd[3] - vy) + kp * ey
    # damped pseudo-inverse of the reduced Jacobian: J_rᵀ (J_r J_rᵀ + λ² I)⁻¹
    s00 = damping * damping
    s01 = 0.0
    s11 = damping * damping
    for j in range(n):
        if locked[j] > 0.5:
            continue
        s00 += jac[0, j] * jac[0, j]
        s01 += jac[0, j] * jac[1, j]
        s11 += jac[1, j] * jac[1, j]
    det = s00 * s11 - s01 * s01
    if posture is not None:
        # the posture's acceleration, less what of it the task would see: a −= J p, then
        # q̈ = J^# a + p (p = 0 on the locked joints)
        p = work[6 + 2 * n : 6 + 3 * n]
        for j in range(n):
            if locked[j] > 0.5:
                p[j] = 0.0
                continue
            p[j] = posture[2 * n + j] + pkd * (posture[n + j] - qd[j]) + pkp * (posture[j] - q[j])
            a[0] -= jac[0, j] * p[j]
            a[1] -= jac[1, j] * p[j]
    b0 = (s11 * a[0] - s01 * a[1]) / det
    b1 = (-s01 * a[0] + s00 * a[1]) / det
    for j in range(n):
        if locked[j] > 0.5:
            qd[j] = 0.0
            qdd[j] = 0.0
            continue
        qdd[j] = jac[0, j] * b0 + jac[1, j] * b1
        if posture is not None:
            qdd[j] += work[6 + 2 * n + j]
        qd[j] += qdd[j] * tc
        q[j] += qd[j] * tc
    return math.hypot(ex, ey)


@njit(cache=True)
def blend(s, d0, v0, T):
    """Offset (δ, δ̇, δ̈) at time s [s] of a quintic going from (d0, v0, 0) to rest at 0 in T."""
    if s >= T:
        return 0.0, 0.0, 0.0
    # p(s) = d0 + v0 s + c3 s³ + c4 s⁴ + c5 s⁵ with p(T) = p'(T) = p''(T) = 0
    c3 = (-10.0 * d0 - 6.0 * v0 * T) / T**3
    c4 = (15.0 * d0 + 8.0 * v0 * T) / T**4
    c5 = (-6.0 * d0 - 3.0 * v0 * T) / T**5
    p = d0 + s * (v0 + s * s * (c3 + s * (c4 + s * c5)))
    pd = v0 + s * s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5))
    pdd = s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
    return p, pd, pdd
