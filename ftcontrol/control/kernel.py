"""The closed-loop kernel: sensors, control law, adaptation and drive command, in Numba.

MuJoCo's control callback calls :func:`physics_step` once per physics step. Every
``decimation``-th step is a control tick: the encoders are read (quantised, noisy), the speed
is estimated, the control law computes the joint torque and the adaptive law updates φ̂; the
motor-torque command is then held (zero-order hold) until the next tick. Every step appends one
row to the log. This file is the only implementation of the control laws: the tests call the
same functions (:func:`control_law`, :func:`adapt`) from Python.

Data layout (float64 unless said): ``W`` (W_ROWS + n, n) is every per-joint quantity, one
row each: constants ``P_*``, the parameters ``A_*`` (φ̂, Γ, floor: one link mass per joint),
the state ``S_*``, the rates ``C_*`` and, last, Y (n, n) as scratch. ``I`` (int64) holds the
integer state and configuration ``I_*``, then the n sensor addresses and the n actuator ids.
``ref`` (T, 4n) holds, at every physics step, q_d, q̇_d, q̈_d and the encoder noise [rad].
``log`` (T, log_width(n)). Few arrays keep the call cheap: each argument costs ~0.1 µs of
Numba dispatch, on a step of ~7 µs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ftcontrol.dynamics.planar import regressor

# -- controller kinds ----------------------------------------------------------------------
KIND_ADAPTIVE, KIND_COMPUTED_TORQUE, KIND_PD = 0, 1, 2
#: Names of the kinds, by code.
KIND_NAMES = ("adaptive", "computed_torque", "pd")

# -- W rows: per-joint constants ------------------------------------------------------------
(
    P_L,  # link length l_i [m]
    P_LC,  # COM distance l_ci [m]
    P_IPM,  # I_izz/m_i [m²]
    P_ARM,  # armature the controller assumes [kg·m²]
    P_DAMP,  # viscous friction it assumes [N·m·s/rad]
    P_FC,  # Coulomb friction it assumes [N·m]
    P_LAMBDA,  # Λ [1/s]
    P_KV,  # K_v [N·m·s/rad]
    P_KP,  # K_p [N·m/rad] (PD) or [1/s²] (computed torque)
    P_KD,  # K_d [N·m·s/rad] (PD) or [1/s] (computed torque)
    P_GEAR,  # gear ratio N
    P_RES,  # encoder resolution at the joint [rad] (0: not quantised)
    P_ROK,  # R/K of the motor [Ω·A/(N·m)]
    P_K,  # motor constant K [N·m/A]
    P_VMAX,  # driver voltage limit [V] (inf: none)
    P_TPEAK,  # motor peak torque [N·m] (inf: none)
    # per-parameter data (one link mass per joint)
    A_PHI,  # φ̂ [kg]
    A_GAMMA,  # Γ [kg²/J]
    A_MIN,  # projection floor [kg]
    # state
    S_QM,  # measured angle [rad]
    S_QPREV,  # previous measured angle [rad]
    S_V,  # estimated speed [rad/s]
    S_TAU,  # joint torque command held [N·m]
    S_CTRL,  # motor torque command held [N·m]
    S_Q,  # angle the law uses [rad]
    S_E,  # e = q_d − q [rad]
    S_ED,  # ė [rad/s]
    S_QREF,  # Q [rad/s]
    S_QREFD,  # Q̇ [rad/s²]
    S_R,  # r [rad/s]
    # rates (the same in every column)
    C_DT,  # physics step [s]
    C_TC,  # control period [s]
    C_ALPHA,  # pole of the speed filter, exp(−2π f_c T_c)
    W_Y,  # first of the n rows of Y
) = range(34)

# -- I entries ------------------------------------------------------------------------------
I_STEP, I_DECIM, I_KIND, I_ENCODER, I_KNOWN_DRIVE, I_N, I_ADAPT, I_FREEZE, I_HEADER = range(9)


def log_width(n: int) -> int:
    """Columns of the log: t, q, q̇, q_meas, q̇_est, τ_cmd, τ_applied, saturated, φ̂."""
    return 1 + 8 * n


def log_columns(n: int) -> dict[str, slice]:
    """Column slice of each logged quantity (the inverse of the layout written below)."""
    names = ("q", "qd", "q_meas", "qd_est", "tau_cmd", "tau_applied", "saturated")
    cols: dict[str, slice] = {"t": slice(0, 1)}
    for i, name in enumerate(names):
        cols[name] = slice(1 + i * n, 1 + (i + 1) * n)
    cols["phi_hat"] = slice(1 + 7 * n, 1 + 8 * n)
    return cols


@njit(cache=True)
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True)
def control_law(kind, known_drive, W, q, v, qdes, qddes, qdddes, tau):
    """Joint torque [N·m] of one controller into ``tau`` (n,).

    Args:
        kind: ``KIND_ADAPTIVE``, ``KIND_COMPUTED_TORQUE`` or ``KIND_PD``.
        known_drive: Add the known drive term J Q̇ + B Q + F_c sign Q (1) or not (0).
        W: Per-joint rows (module docstring); writes e, ė, Q, Q̇, r and Y into it.
        q, v: Measured angles [rad] and estimated speeds [rad/s], (n,).
        qdes, qddes, qdddes: Reference q_d, q̇_d, q̈_d, (n,).
        tau: Output, (n,).
    """
    n = q.shape[0]
    P = W
    e, ed, qr, qrd, r = W[S_E], W[S_ED], W[S_QREF], W[S_QREFD], W[S_R]
    for j in range(n):
        e[j] = qdes[j] - q[j]  # eq. 2
        ed[j] = qddes[j] - v[j]  # eq. 3
    Y = W[W_Y : W_Y + n]
    phi = W[A_PHI]
    if kind == KIND_PD:
        for j in range(n):
            tau[j] = P[P_KP, j] * e[j] + P[P_KD, j] * ed[j]
            r[j] = 0.0
        return
    if kind == KIND_ADAPTIVE:
        for j in range(n):
            lam = P[P_LAMBDA, j]
            r[j] = lam * e[j] + ed[j]  # eq. 8
            qr[j] = qddes[j] + lam * e[j]  # Q, eq. 65
            qrd[j] = qdddes[j] + lam * ed[j]  # Q̇, eq. 67
    else:  # computed torque: M̂ a + V̂m q̇ = Y(q, q̇, q̇, a) φ̂ with a = q̈_d + K_d ė + K_p e
        for j in range(n):
            r[j] = 0.0
            qr[j] = v[j]
            qrd[j] = qdddes[j] + P[P_KD, j] * ed[j] + P[P_KP, j] * e[j]
    regressor(P[P_L], P[P_LC], P[P_IPM], q, v, qr, qrd, Y)
    for i in range(n):
        acc = 0.0
        for k in range(phi.shape[0]):
            acc += Y[i, k] * phi[k]
        if known_drive:
            acc += P[P_ARM, i] * qrd[i] + P[P_DAMP, i] * qr[i] + P[P_FC, i] * _sign(qr[i])
        if kind == KIND_ADAPTIVE:
            acc += P[P_KV, i] * r[i]  # eq. 20
        tau[i] = acc


@njit(cache=True)
def adapt(W, dt):
    """φ̂ ← max(φ̂ + dt Γ Yᵀ r, φ_min) (eq. 21, explicit Euler at the control rate)."""
    n = W.shape[1]
    Y = W[W_Y : W_Y + n]
    r = W[S_R]
    for k in range(n):
        g = 0.0
        for i in range(n):
            g += Y[i, k] * r[i]
        val = W[A_PHI, k] + dt * W[A_GAMMA, k] * g
        W[A_PHI, k] = val if val > W[A_MIN, k] else W[A_MIN, k]


@njit(cache=True)
def _beyond_limit(W, tau):
    """True when a commanded joint torque exceeds its drive's limit N τ_peak."""
    for j in range(tau.shape[0]):
        if abs(tau[j]) > W[P_GEAR, j] * W[P_TPEAK, j]:
            return True
    return False


@njit(cache=True)
def physics_step(sd, qvel, act_force, ctrl, W, I, ref, log):
    """One physics step of the closed loop, called from MuJoCo's control callback.

    Args:
        sd, qvel, act_force, ctrl: Views of ``d.sensordata``, ``d.qvel``, ``d.actuator_force``
            (the previous step's) and ``d.ctrl``.
        W, I, ref, log: See the module docstring.
    """
    n = I[I_N]
    k = I[I_STEP]
    base_sat = 1 + 6 * n
    # the drive's output of the previous step, now known
    if k > 0:
        for j in range(n):
            f = act_force[I[I_HEADER + n + j]]
            log[k - 1, 1 + 5 * n + j] = f * W[P_GEAR, j]
            if abs(f) >= W[P_TPEAK, j] * (1.0 - 1e-9):
                log[k - 1, base_sat + j] = 1.0
    if k % I[I_DECIM] == 0:
        tick = k // I[I_DECIM]
        qm, qprev, v, q = W[S_QM], W[S_QPREV], W[S_V], W[S_Q]
        row = ref[k]
        for j in range(n):
            qt = sd[I[I_HEADER + j]]
            if I[I_ENCODER] == 1:
                x = qt + row[3 * n + j]
                res = W[P_RES, j]
                if res > 0.0:
                    x = res * math.floor(x / res + 0.5)
                if tick == 0:
                    raw = 0.0
                    qprev[j] = x
                else:
                    raw = (x - qprev[j]) / W[C_TC, j]
                # first-order low-pass on the difference quotient
                v[j] = W[C_ALPHA, j] * v[j] + (1.0 - W[C_ALPHA, j]) * raw
                qprev[j] = x
                qm[j] = x
            else:
                qm[j] = qt
                v[j] = qvel[j]
            q[j] = qm[j]
        tau = W[S_TAU]
        control_law(
            I[I_KIND],
            I[I_KNOWN_DRIVE],
            W,
            q,
            v,
            row[0:n],
            row[n : 2 * n],
            row[2 * n : 3 * n],
            tau,
        )
        if I[I_ADAPT] == 1 and not (I[I_FREEZE] == 1 and _beyond_limit(W, tau)):
            adapt(W, W[C_TC, 0])
        for j in range(n):
            cmd = tau[j] / W[P_GEAR, j]
            W[S_CTRL, j] = cmd
            ctrl[I[I_HEADER + n + j]] = cmd
    # log row k: state at the start of this step and the command held during it
    log[k, 0] = k * W[C_DT, 0]
    for j in range(n):
        log[k, 1 + j] = sd[I[I_HEADER + j]]
        log[k, 1 + n + j] = qvel[j]
        log[k, 1 + 2 * n + j] = W[S_QM, j]
        log[k, 1 + 3 * n + j] = W[S_V, j]
        log[k, 1 + 4 * n + j] = W[S_TAU, j]
        # driver voltage v = (R/K) τ_m + K ω_m beyond its clamp: voltage-saturated
        volt = W[P_ROK, j] * W[S_CTRL, j] + W[P_K, j] * W[P_GEAR, j] * qvel[j]
        if abs(volt) > W[P_VMAX, j]:
            log[k, base_sat + j] = 1.0
        log[k, 1 + 7 * n + j] = W[A_PHI, j]
    I[I_STEP] = k + 1


def empty_state(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Zeroed W and I arrays of the right shapes for n joints."""
    return np.zeros((W_Y + n, n)), np.zeros(I_HEADER + 2 * n, dtype=np.int64)
