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

import numpy as np
from numba import njit

from ftcontrol.dynamics.serial import gravity, tool_pose
from ftcontrol.kinematics import forward_kinematics, jacobian, jacobian_dot_qd
from ftcontrol.locked_ik import locked_joint2_ik, virtual_link


@njit(cache=True)
def project_annulus(x, r_lo, r_hi):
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
    ok = project_annulus(x, abs(lv - l[2]) + margin, lv + l[2] - margin)
    out = work[6:13]
    locked_joint2_ik(l[0], l[1], l[2], theta2, sigma, x[0], x[1], x[2], x[3], x[4], x[5], out)
    q[0], q[1], q[2] = out[0], theta2, out[1]
    qd[0], qd[1], qd[2] = out[2], 0.0, out[3]
    qdd[0], qdd[1], qdd[2] = out[4], 0.0, out[5]
    return ok


@njit(cache=True)
def clik_step(l, locked, q, qd, qdd, xd, kp, kd, damping, tc, work, posture=None, pkp=0.0, pkd=0.0):
    """One control tick of second-order CLIK with the ``locked`` joints held; updates q, q̇, q̈:
    first (q, q̇) advance to this tick with the last tick's q̈ (explicit Euler), then this
    tick's q̈ is computed from them.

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
        The task-space position error ‖x_d − FK(q)‖ [m] of this tick's reference.
    """
    n = q.shape[0]
    # advance (q, q̇) to this tick with the last tick's q̈: the reference given out is this
    # tick's, not one tick ahead of the target
    for j in range(n):
        if locked[j] > 0.5:
            qd[j] = 0.0
            qdd[j] = 0.0
            continue
        qd[j] += qdd[j] * tc
        q[j] += qd[j] * tc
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
            continue
        qdd[j] = jac[0, j] * b0 + jac[1, j] * b1
        if posture is not None:
            qdd[j] += work[6 + 2 * n + j]
    return math.hypot(ex, ey)


@njit(cache=True)
def solve_spd(S, a, out):
    """out = S⁻¹ a for a small symmetric positive definite S (m, m), by Cholesky."""
    m = S.shape[0]
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = S[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(acc) if i == j else acc / L[j, j]
    y = np.empty(m)
    for i in range(m):
        acc = a[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(m - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, m):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


#: Spatial CLIK: the damping grows from λ to λ + SPATIAL_DAMP_MAX [m] as the reduced arm's
#: manipulability √det(J Jᵀ) (of the position rows) falls below SPATIAL_W0 [m³/rad³] (a
#: singular direction gets damped, not a 10 rad/s joint speed); joint speeds are kept within
#: SPATIAL_VMAX_FRACTION of the caps; within SPATIAL_LIMIT_ZONE of its range from a limit, a
#: joint is pushed back in the task's null space with SPATIAL_LIMIT_GAIN [1/s²].
SPATIAL_DAMP_MAX = 0.08
SPATIAL_W0 = 5e-3
SPATIAL_VMAX_FRACTION = 0.8
SPATIAL_LIMIT_ZONE = 0.1
SPATIAL_LIMIT_GAIN = 400.0
#: Beyond SPATIAL_TORQUE_ZONE of a drive's torque limit by the nominal gravity alone, a joint's
#: load is relieved in the task's null space: q̈ gets −SPATIAL_TORQUE_GAIN [rad²/s²] × ∇H,
#: H = ½ Σ_j (|G_j(q)|/τ_max,j − SPATIAL_TORQUE_ZONE)² over the joints beyond it (∇H by central
#: differences of G, step SPATIAL_TORQUE_STEP [rad], computed only then).
SPATIAL_TORQUE_ZONE = 0.8
SPATIAL_TORQUE_GAIN = 400.0
SPATIAL_TORQUE_STEP = 1e-6


@njit(cache=True)
def torque_load(K, P, g, tau_max, q, over):
    """H(q) = ½ Σ_j (|G_j(q)|/τ_max,j − SPATIAL_TORQUE_ZONE)² over the joints beyond the
    zone (dimensionless), the load :func:`spatial_clik_step` relieves; ``over`` (n,) gets each
    joint's excess (0 within the zone), G the nominal gravity torque."""
    n = q.shape[0]
    G = np.empty(n)
    gravity(K, P, g, q, G)
    h = 0.0
    for j in range(n):
        u = abs(G[j]) / tau_max[j] - SPATIAL_TORQUE_ZONE
        over[j] = u if u > 0.0 else 0.0
        h += 0.5 * over[j] * over[j]
    return h


@njit(cache=True)
def _unload(K, P, g, tau_max, locked, q, p):
    """p −= SPATIAL_TORQUE_GAIN ∇H (:func:`torque_load`) for the free joints, when a joint is
    beyond the zone (∇H by central differences; nothing computed otherwise)."""
    n = q.shape[0]
    over = np.empty(n)
    if torque_load(K, P, g, tau_max, q, over) <= 0.0:
        return
    h = SPATIAL_TORQUE_STEP
    for k in range(n):
        if locked[k] > 0.5:
            continue
        qk = q[k]
        q[k] = qk + h
        hp = torque_load(K, P, g, tau_max, q, over)
        q[k] = qk - h
        hm = torque_load(K, P, g, tau_max, q, over)
        q[k] = qk
        p[k] -= SPATIAL_TORQUE_GAIN * (hp - hm) / (2.0 * h)


@njit(cache=True)
def spatial_clik_step(
    K, tool, locked, q, qd, qdd, xd, kp, kd, damping, tc, posture, pkp, pkd, vmax, lo, hi,
    P, g, tau_max, pose=False, errs=None,
):  # fmt: skip
    """:func:`clik_step` for any serial chain: a 3D position task, or with ``pose`` the 6D
    task of the tool point and the last link's orientation.

    q̈ = J^# a + (I − J^# J) p with a = ẍ_d − J̇ q̇ + K_d (ẋ_d − J q̇) + K_p e (the orientation
    rows: ω̇_d − J̇_ω q̇ + K_d (ω_d − J_ω q̇) + K_p e_o, e_o = ½ Σ_k R_k × R_d,k, the rotation
    error of the columns): J^# the damped pseudo-inverse of the Jacobian without the locked
    columns, its damping raised near a singularity (:data:`SPATIAL_DAMP_MAX`); p the
    null-space motion: the posture (q_t, q̇_t, q̈_t) with gains pkp, pkd, a push away from
    a joint limit within :data:`SPATIAL_LIMIT_ZONE`, and one that unloads a drive whose
    gravity load passes :data:`SPATIAL_TORQUE_ZONE` of its limit. The state is first advanced
    to this tick with the last tick's q̈ (its speeds scaled down together so that none exceeds
    :data:`SPATIAL_VMAX_FRACTION` of ``vmax``: the task then lags, unreachable at this speed),
    then this tick's q̈ is computed: the reference given out is this tick's, not one tick
    ahead of the target.

    Args:
        K, tool: The nominal chain's kinematics and tool point (:mod:`ftcontrol.dynamics.serial`).
        locked, q, qd, qdd, kp, kd, damping, tc: As :func:`clik_step`.
        xd: Target x, ẋ, ẍ (9) [m, m/s, m/s²], then R_d (9, row-major), ω_d, ω̇_d (3 each)
            [rad/s, rad/s²], in the world frame (24,).
        posture: The joint trajectory (q_t, q̇_t, q̈_t) (3n,); pkp [1/s²], pkd [1/s] its gains.
        vmax: The joints' speed caps [rad/s] (n,); lo, hi: the joint ranges [rad] (n,).
        P, g, tau_max: The nominal chain's standard parameters (n, 10), gravity [m/s²] (3,)
            and the drives' torque limits [N·m] (n,) (inf: none, no unloading).
        pose: The 6D task (else the 3D position).
        errs: If given, (2,): the position error [m] and the orientation error [rad] written.

    Returns:
        The task-space position error ‖x_d − FK(q)‖ [m] of this tick's reference.
    """
    n = q.shape[0]
    # advance (q, q̇) to this tick with the last tick's q̈, the speeds capped together, so that
    # the reference given out is this tick's (not one tick ahead of the target)
    scale = 1.0
    for j in range(n):
        if locked[j] > 0.5:
            continue
        v = abs(qd[j] + qdd[j] * tc)
        cap = SPATIAL_VMAX_FRACTION * vmax[j]
        if v * scale > cap:
            scale = cap / v
    for j in range(n):
        if locked[j] > 0.5:
            qd[j] = 0.0
            qdd[j] = 0.0
            continue
        qd[j] = (qd[j] + qdd[j] * tc) * scale
        q[j] += qd[j] * tc
    # this tick's acceleration
    m = 6 if pose else 3
    x = np.empty(3)
    R = np.empty((3, 3))
    J = np.empty((6, n))
    jdq = np.empty(6)
    tool_pose(K, tool, q, qd, x, R, J, jdq)
    e = np.zeros(6)
    for i in range(3):
        e[i] = xd[i] - x[i]
    err_o = 0.0
    if pose:
        for c in range(3):  # ½ Σ_c R[:, c] × R_d[:, c]
            r0, r1, r2 = R[0, c], R[1, c], R[2, c]
            d0, d1, d2 = xd[9 + c], xd[9 + 3 + c], xd[9 + 6 + c]
            e[3] += 0.5 * (r1 * d2 - r2 * d1)
            e[4] += 0.5 * (r2 * d0 - r0 * d2)
            e[5] += 0.5 * (r0 * d1 - r1 * d0)
        err_o = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
    a = np.empty(m)
    for i in range(m):
        v = 0.0
        for j in range(n):
            v += J[i, j] * qd[j]
        if i < 3:
            a[i] = xd[6 + i] - jdq[i] + kd * (xd[3 + i] - v) + kp * e[i]
        else:
            a[i] = xd[18 + i] - jdq[i] + kd * (xd[15 + i] - v) + kp * e[i]
    err = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if errs is not None:
        errs[0] = err
        errs[1] = err_o
    p = np.zeros(n)
    _unload(K, P, g, tau_max, locked, q, p)
    for j in range(n):
        if locked[j] > 0.5:
            continue
        p[j] += posture[2 * n + j] + pkd * (posture[n + j] - qd[j]) + pkp * (posture[j] - q[j])
        zone = SPATIAL_LIMIT_ZONE * (hi[j] - lo[j])
        if q[j] < lo[j] + zone:
            p[j] += SPATIAL_LIMIT_GAIN * (lo[j] + zone - q[j])
        elif q[j] > hi[j] - zone:
            p[j] -= SPATIAL_LIMIT_GAIN * (q[j] - hi[j] + zone)
        for i in range(m):
            a[i] -= J[i, j] * p[j]
    S = np.zeros((m, m))
    for i in range(m):
        for k in range(m):
            for j in range(n):
                if locked[j] < 0.5:
                    S[i, k] += J[i, j] * J[k, j]
    det = (
        S[0, 0] * (S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1])
        - S[0, 1] * (S[1, 0] * S[2, 2] - S[1, 2] * S[2, 0])
        + S[0, 2] * (S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0])
    )
    w = math.sqrt(max(det, 0.0))
    lam = damping
    if w < SPATIAL_W0:
        lam += SPATIAL_DAMP_MAX * (1.0 - w / SPATIAL_W0)
    for i in range(m):
        S[i, i] += lam * lam
    b = np.empty(m)
    solve_spd(S, a, b)
    for j in range(n):
        if locked[j] < 0.5:
            acc = p[j]
            for i in range(m):
                acc += J[i, j] * b[i]
            qdd[j] = acc
    return err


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
