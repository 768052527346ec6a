"""The closed-loop kernel: plant faults, sensors, control law, adaptation, fault detection and
reconfiguration, in Numba.

MuJoCo's control callback calls :func:`physics_step` once per physics step. Every
``decimation``-th step is a control tick: the encoders are read (quantised, noisy, possibly
faulty), the speed is estimated, the reference is taken from the table (or, after a locked
joint was diagnosed, recomputed around it), the control law computes the joint torque, the
adaptive law updates φ̂, the fault detector updates its residual, and the motor-torque command
is held until the next tick (zero-order hold). Every step appends a row to the log. This file
is the only implementation of the control laws: the tests call the same functions
(:func:`control_law`, :func:`adapt`) from Python.

Data layout (float64 unless said): ``W`` (W_ROWS + 3n, n) holds every per-joint quantity, one
row each: constants ``P_*``, the parameters ``A_*`` (φ̂, Γ, floor: one link mass per joint), the
state ``S_*``, the rates and gains ``C_*`` (the same in every column), the plant's faults
``PF_*``, the detector ``D_*`` and the reconfiguration ``R_*``; then Y, M and Vm (n rows each) as
scratch. ``I`` (int64) holds integer state and configuration ``I_*``, then eight blocks of n
per-joint integers (``IB_*``). ``ref`` (T, 4n + 6) holds, at every physics step, q_d, q̇_d, q̈_d,
the encoder noise [rad] and x_d, ẋ_d, ẍ_d (2 each). ``log`` (T, log_width(n)). Few arrays keep
the call cheap: each argument costs ~0.1 µs of Numba dispatch, on a step of ~7 µs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ftcontrol.control import fdi
from ftcontrol.control.reconfigure import blend, clik_step, closed_form_lock2
from ftcontrol.dynamics.planar import coriolis_matrix, mass_matrix, regressor
from ftcontrol.reach import reach_margin

# -- controller kinds ----------------------------------------------------------------------
KIND_ADAPTIVE, KIND_COMPUTED_TORQUE, KIND_PD = 0, 1, 2
#: Names of the kinds, by code.
KIND_NAMES = ("adaptive", "computed_torque", "pd")

# -- W rows ---------------------------------------------------------------------------------
(
    # constants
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
    P_LAG,  # 1 − exp(−T_c/τ_e): the drive's L/R lag per control period, as the model says
    # parameters (one link mass per joint)
    A_PHI,  # φ̂ [kg]
    A_GAMMA,  # Γ [kg²/J]
    A_MIN,  # projection floor [kg]
    # state
    S_QM,  # measured angle [rad]
    S_QPREV,  # previous measured angle [rad] (for the speed estimate)
    S_V,  # estimated speed [rad/s]
    S_TAU,  # joint torque command held [N·m]
    S_CTRL,  # motor torque command held [N·m] (after the plant's actuator faults)
    S_E,  # e = q_d − q [rad]
    S_ED,  # ė [rad/s]
    S_QREF,  # Q [rad/s]
    S_QREFD,  # Q̇ [rad/s²]
    S_R,  # r [rad/s]
    # rates and gains (the same in every column)
    C_DT,  # physics step [s]
    C_TC,  # control period [s]
    C_ALPHA,  # pole of the speed filter, exp(−2π f_c T_c)
    C_KO,  # momentum observer gain K_O [1/s]
    C_JUMP,  # largest unexplained change of a reading in one tick [rad]
    C_VSTOP,  # a joint slower than this [rad/s] is "stopped"
    C_BLEND,  # blend time of the new references [s]
    C_IKKP,  # CLIK K_p [1/s²]
    C_IKKD,  # CLIK K_d [1/s]
    C_IKDAMP,  # CLIK damping λ [m]
    C_MARGIN,  # distance kept inside the reduced arm's reach [m]
    C_BASE,  # T_c / T_b: the baseline's low-pass step
    # faults of the plant (the simulator's truth; written by the run loop at fault times)
    PF_EFF,  # torque effectiveness k ∈ [0, 1] (1 healthy, 0 free swinging)
    PF_STUCK_ON,  # 1: the actuator delivers PF_STUCK whatever it is told
    PF_STUCK,  # stuck joint torque [N·m]
    PF_BIAS,  # encoder bias [rad]
    PF_FROZEN_ON,  # 1: the encoder reading is frozen
    PF_FROZEN_VAL,  # the frozen reading [rad] (NaN until latched)
    # fault detection
    D_RHO,  # momentum residual ρ [N·m]
    D_ACC,  # observer integral [N·m·s]
    D_P0,  # initial momentum [N·m·s]
    D_TAUHAT,  # torque the controller expects its drive to deliver [N·m]
    D_THETA,  # threshold θ [N·m]
    D_QLAST,  # previous raw reading [rad] (for the jump test)
    D_NS,  # isolation window sums: n, Σx, Σx², Σy, Σxy (x = τ̂, y = τ̂ + ρ)
    D_SX,
    D_SXX,
    D_SY,
    D_SXY,
    D_SAME,  # 1 while the reading has stayed bit-identical through the window
    D_PARAM,  # estimated fault parameter (k, stuck torque, bias, lock angle)
    D_PHI,  # the estimates φ̂ the observer used last tick [kg]
    D_BASE,  # slow baseline of ρ (the model's own error) [N·m]
    D_STOP,  # δ_stop: a measured angle that stays within this [rad] has not moved
    D_RHOPREV,  # ρ of the previous tick [N·m] (to undo the observer's lag)
    D_JUMP,  # a candidate encoder step [rad], confirmed or dropped on the next tick
    D_VOLD,  # the speed estimate before the candidate step [rad/s]
    D_EACT,  # isolation: weighted misfit of "a torque on joint j" (ρ ∝ e_j)
    D_ESEN,  # isolation: weighted misfit of "joint j's speed is wrong" (ρ ∝ M e_j)
    # scratch vectors of one tick (rows, so that the control tick allocates nothing)
    X_IZZ,
    X_FRIC,
    X_DPHI,
    X_DP,
    X_SAME,
    X_D,
    X_ACTIVE,
    X_ZERO,  # always 0
    # reconfiguration
    R_Q,  # the reference the controller tracks [rad]
    R_QD,  # [rad/s]
    R_QDD,  # [rad/s²]
    R_D0,  # blend offset at the switch [rad]
    R_V0,  # blend offset rate at the switch [rad/s]
    D_HIST,  # first of H_ROWS rows: ring buffer of the measured angle [rad]
) = range(83)
#: Length of the ring buffers of measured and reference angles (the longest stall window).
H_ROWS = 16
D_HREF = D_HIST + H_ROWS  # first of H_ROWS rows: ring buffer of the reference angle [rad]
W_ROWS = D_HREF + H_ROWS  # first of the scratch rows: Y, then M, then Vm (n rows each)

# -- I entries ------------------------------------------------------------------------------
(
    I_STEP,
    I_DECIM,
    I_KIND,
    I_ENCODER,
    I_KNOWN_DRIVE,
    I_N,
    I_ADAPT,
    I_FREEZE,
    I_FDI,  # 1: fault detection on
    I_CONFIRM,  # ticks above threshold to detect
    I_WINDOW,  # ticks of the isolation window
    I_RECONF,  # 1: reconfigure on a diagnosed fault (the fault-tolerant controller)
    I_METHOD,  # requested: 0 closed form where it applies (joint 2 of a 3R), 1 Jacobian
    I_METHOD_ACTIVE,  # in use since the switch: 0 closed form, 1 Jacobian
    I_FT_JOINT,  # joint the references are recomputed around (−1: none)
    I_FT_TICK,  # tick of the switch
    I_SIGMA,  # elbow branch of the closed form (±1)
    I_STALL,  # ticks of the stall window (≤ H_ROWS)
    I_SUSPENDED,  # 1: detection stopped (a sensor the residuals need was diagnosed bad)
    I_QUIET,  # no new detection before this tick (the observer settles after a diagnosis)
    I_REFRACTORY,  # ticks of that settling (2.5 / K_O)
    I_REINIT,  # 1: restart the observer at the next tick (a corrected sensor step)
    I_OPEN,  # tick the isolation window opened (−1: closed)
    I_OPEN_STEP,  # step of that detection
    I_HEADER,
) = range(25)
# per-joint blocks after the header: I[I_HEADER + b * n + j]
(
    IB_ADR,  # sensordata address of the joint's position sensor
    IB_ACT,  # actuator id
    IB_STATE,  # fdi.ST_IDLE / ST_DIAGNOSED
    IB_COUNT,  # consecutive ticks above threshold
    IB_DET,  # step of detection (−1: none)
    IB_TYPE,  # diagnosed fault type (fdi.F_*)
    IB_DIAG,  # step of diagnosis (−1: none)
    IB_JUMP,  # tick of a candidate encoder step (−1: none)
    IB_COUNT_BLOCKS,
) = range(9)


# -- log layout ------------------------------------------------------------------------------
# Row k: column 0 the time, then one block of n columns per name below (block b of joint j at
# column 1 + b·n + j; φ̂ has n entries, one mass per link), then one column "reachable".
LOG_BLOCKS = (
    "q",
    "qd",
    "q_meas",
    "qd_est",
    "tau_cmd",
    "tau_applied",
    "saturated",
    "phi_hat",
    "residual",
    "q_ref",
)
(
    L_Q,
    L_QD,
    L_QMEAS,
    L_QDEST,
    L_TAU_CMD,
    L_TAU_APPLIED,
    L_SAT,
    L_PHI,
    L_RESIDUAL,
    L_QREF,
    L_REACHABLE,  # not a block: the single column after them
) = range(len(LOG_BLOCKS) + 1)


def log_width(n: int) -> int:
    """Columns of the log (see :func:`log_columns`)."""
    return 1 + L_REACHABLE * n + 1


def log_columns(n: int) -> dict[str, slice]:
    """Column slice of each logged quantity (the layout :func:`physics_step` writes)."""
    cols: dict[str, slice] = {"t": slice(0, 1)}
    for b, name in enumerate(LOG_BLOCKS):
        cols[name] = slice(1 + b * n, 1 + (b + 1) * n)
    cols["reachable"] = slice(1 + L_REACHABLE * n, 2 + L_REACHABLE * n)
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
    Y = W[W_ROWS : W_ROWS + n]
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
    Y = W[W_ROWS : W_ROWS + n]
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
def _ib(I, block, j):
    return I_HEADER + block * I[I_N] + j


@njit(cache=True)
def _reachable(W, lj, xd):
    """Whether the reduced arm (joint lj locked at W[D_PARAM, lj]) reaches x_d with margin."""
    n = W.shape[1]
    if n not in (2, 3):
        return True
    m = reach_margin(W[P_L], lj, W[D_PARAM, lj], xd[0], xd[1])
    # a 2R arm with a joint locked reaches a circle only: within the margin of it
    return m >= -W[C_MARGIN, 0] if n == 2 else m >= W[C_MARGIN, 0]


@njit(cache=True)
def _reference(W, I, row, tick):
    """The reference of this tick into W[R_Q], W[R_QD], W[R_QDD]; returns reachability."""
    n = I[I_N]
    lj = I[I_FT_JOINT]
    if lj < 0:
        for j in range(n):
            W[R_Q, j] = row[j]
            W[R_QD, j] = row[n + j]
            W[R_QDD, j] = row[2 * n + j]
        return True
    xd = row[4 * n : 4 * n + 6]
    ok = _reachable(W, lj, xd)
    if I[I_METHOD_ACTIVE] == 0:
        work = np.empty(13)
        closed_form_lock2(
            W[P_L],
            W[D_PARAM, lj],
            float(I[I_SIGMA]),
            W[C_MARGIN, 0],
            xd,
            W[R_Q],
            W[R_QD],
            W[R_QDD],
            work,
        )
        s = (tick - I[I_FT_TICK]) * W[C_TC, 0]
        for j in range(n):
            if j == lj:
                continue
            d, dd, ddd = blend(s, W[R_D0, j], W[R_V0, j], W[C_BLEND, 0])
            W[R_Q, j] += d
            W[R_QD, j] += dd
            W[R_QDD, j] += ddd
    else:
        work = np.empty(6 + 2 * n)
        clik_step(
            W[P_L],
            lj,
            W[R_Q],
            W[R_QD],
            W[R_QDD],
            xd,
            W[C_IKKP, 0],
            W[C_IKKD, 0],
            W[C_IKDAMP, 0],
            W[C_TC, 0],
            work,
        )
    return ok


@njit(cache=True)
def _switch_to_lock(W, I, j, tick, row):
    """Start recomputing the references around joint j, locked where it was measured.

    A bumpless transfer: the new references start at the arm's measured state (angle and
    speed), so that e, ė and r restart from zero instead of carrying the old references' error,
    which the lock made meaningless; a quintic offset (closed form) or the CLIK's own dynamics
    (Jacobian) then take them onto the path.
    """
    n = I[I_N]
    W[D_PARAM, j] = W[S_QM, j]
    I[I_FT_JOINT] = j
    I[I_FT_TICK] = tick
    I[I_METHOD_ACTIVE] = 0 if (I[I_METHOD] == 0 and n == 3 and j == 1) else 1
    if I[I_METHOD_ACTIVE] == 0:
        # elbow branch the arm is on: the sign of φ = θ3 + θγ, θγ = θ2* − θβ
        t2 = W[S_QM, 1]
        beta = math.atan2(W[P_L, 1] * math.sin(t2), W[P_L, 0] + W[P_L, 1] * math.cos(t2))
        I[I_SIGMA] = 1 if W[S_QM, 2] + t2 - beta >= 0.0 else -1
        for i in range(n):
            W[R_D0, i] = 0.0
            W[R_V0, i] = 0.0
        _reference(W, I, row, tick)
        for i in range(n):
            if i != j:
                W[R_D0, i] = W[S_QM, i] - W[R_Q, i]
                W[R_V0, i] = W[S_V, i] - W[R_QD, i]
    else:
        for i in range(n):
            W[R_Q, i] = W[S_QM, i]
            W[R_QD, i] = 0.0 if i == j else W[S_V, i]
            W[R_QDD, i] = 0.0


@njit(cache=True)
def _diagnose_bias(W, I, j, k, jump):
    """An encoder bias on joint j, estimated by the jump [rad], diagnosed at step k."""
    W[D_PARAM, j] = jump
    if I[_ib(I, IB_DET, j)] < 0:
        I[_ib(I, IB_DET, j)] = k
    I[_ib(I, IB_DIAG, j)] = k
    I[_ib(I, IB_TYPE, j)] = fdi.F_ENCODER_BIAS
    I[_ib(I, IB_STATE, j)] = fdi.ST_DIAGNOSED
    _settle(I, k // I[I_DECIM])


@njit(cache=True)
def _settle(I, tick):
    """After a diagnosis: the others' counts restart and no detection starts for a while."""
    n = I[I_N]
    for i in range(n):
        I[_ib(I, IB_COUNT, i)] = 0
    I[I_QUIET] = tick + I[I_REFRACTORY]


@njit(cache=True)
def _stalled(W, I, j, tick):
    """A stall of joint j: over the last I_STALL ticks its measured angle stayed within
    δ_stop while its reference moved by more than 5 δ_stop (a reversing joint still moves) and
    its drive pushed with more than twice the Coulomb friction (static friction holds a healthy
    joint at the start of a slow move until the push exceeds it), and the residual shows at
    least 30 % of the threshold of unexplained torque (a joint held still by the coupling of the
    others is explained by the model)."""
    m = I[I_STALL]
    if tick < m or abs(W[D_TAUHAT, j]) <= 2.0 * W[P_FC, j]:
        return False
    if abs(W[D_RHO, j] - W[D_BASE, j]) < 0.3 * W[D_THETA, j]:
        return False
    lo = hi = W[D_HIST + tick % H_ROWS, j]
    for i in range(1, m + 1):
        x = W[D_HIST + (tick - i) % H_ROWS, j]
        lo = min(lo, x)
        hi = max(hi, x)
    moved = abs(W[D_HREF + tick % H_ROWS, j] - W[D_HREF + (tick - m) % H_ROWS, j])
    return hi - lo < W[D_STOP, j] and moved > 5.0 * W[D_STOP, j]


@njit(cache=True)
def _detect(W, I, k, tick, same, row):
    """One tick of residual detection and isolation (after the residual update).

    Detection is global: any joint whose statistic |ρ − baseline| exceeds θ, or that stalls,
    for ``confirm`` ticks opens the isolation window. Over the window every joint not yet
    diagnosed is a candidate under two hypotheses, fitted to the weighted residual vector
    d = (ρ − baseline)/θ: a torque on joint j (d ∝ e_j: a lock's constraint, a lost, weak or stuck
    actuator) or a wrong speed of joint j (d ∝ M e_j: a frozen reading). The best fit names the
    joint and the kind; that joint's own evidence then names the fault.

    Args:
        same: Per joint, 1.0 if the reading equals the previous one bit for bit.
        row: This step's reference row (for a switch to the reconfigured references).
    """
    n = I[I_N]
    if I[I_SUSPENDED] == 1:
        return
    d = W[X_D]
    active = W[X_ACTIVE]
    for i in range(n):
        active[i] = 1.0 if I[_ib(I, IB_STATE, i)] != fdi.ST_DIAGNOSED else 0.0
        d[i] = (W[D_RHO, i] - W[D_BASE, i]) / W[D_THETA, i] if active[i] > 0.5 else 0.0
    if I[I_OPEN] < 0:
        trigger = False
        for j in range(n):
            if active[j] < 0.5:
                continue
            suspect = abs(d[j]) > 1.0 or _stalled(W, I, j, tick)
            if suspect and tick >= I[I_QUIET]:
                I[_ib(I, IB_COUNT, j)] += 1
                if I[_ib(I, IB_COUNT, j)] >= I[I_CONFIRM]:
                    trigger = True
            else:
                I[_ib(I, IB_COUNT, j)] = 0
                if not suspect:  # the model's own error: let the baseline follow it
                    W[D_BASE, j] += (W[D_RHO, j] - W[D_BASE, j]) * W[C_BASE, j]
        if not trigger:
            return
        I[I_OPEN] = tick
        I[I_OPEN_STEP] = k
        for j in range(n):
            W[D_NS, j] = W[D_SX, j] = W[D_SXX, j] = W[D_SY, j] = W[D_SXY, j] = 0.0
            W[D_EACT, j] = W[D_ESEN, j] = 0.0
            W[D_SAME, j] = 1.0
    # the window is open: gather the evidence of every candidate
    M = W[W_ROWS + n : W_ROWS + 2 * n]
    for j in range(n):
        if active[j] < 0.5:
            continue
        # ρ lags the torque it estimates by the observer's 1/K_O: undo it, ρ + ρ̇/K_O
        x = W[D_TAUHAT, j]
        lagless = W[D_RHO, j] + (W[D_RHO, j] - W[D_RHOPREV, j]) / (W[C_KO, j] * W[C_TC, j])
        y = x + lagless - W[D_BASE, j]
        W[D_NS, j] += 1.0
        W[D_SX, j] += x
        W[D_SXX, j] += x * x
        W[D_SY, j] += y
        W[D_SXY, j] += x * y
        if same[j] < 0.5:
            W[D_SAME, j] = 0.0
        # misfit of the two hypotheses for joint j
        e_act = 0.0
        num = 0.0
        den = 0.0
        for i in range(n):
            if active[i] > 0.5:
                if i != j:
                    e_act += d[i] * d[i]
                m_ij = M[i, j] / W[D_THETA, i]
                num += m_ij * d[i]
                den += m_ij * m_ij
        b = num / den if den > 0.0 else 0.0
        e_sen = 0.0
        for i in range(n):
            if active[i] > 0.5:
                r_i = d[i] - b * M[i, j] / W[D_THETA, i]
                e_sen += r_i * r_i
        W[D_EACT, j] += e_act
        W[D_ESEN, j] += e_sen
    if tick - I[I_OPEN] < I[I_WINDOW]:
        return
    # close the window: the best hypothesis
    best = -1
    sensor = False
    err = np.inf
    for j in range(n):
        if active[j] < 0.5:
            continue
        if W[D_EACT, j] < err:
            err, best, sensor = W[D_EACT, j], j, False
        if W[D_ESEN, j] < err:
            err, best, sensor = W[D_ESEN, j], j, True
    j = best
    if sensor:
        code = fdi.F_ENCODER_FROZEN if W[D_SAME, j] > 0.5 else fdi.F_UNKNOWN
        param = 0.0
    else:
        stopped = abs(W[S_V, j]) < W[C_VSTOP, j]
        code, param = fdi.classify_actuator(
            stopped,
            W[D_NS, j],
            W[D_SX, j],
            W[D_SXX, j],
            W[D_SY, j],
            W[D_SXY, j],
            W[D_THETA, j],
        )
    I[_ib(I, IB_DET, j)] = I[I_OPEN_STEP]
    I[_ib(I, IB_TYPE, j)] = code
    I[_ib(I, IB_DIAG, j)] = k
    I[_ib(I, IB_STATE, j)] = fdi.ST_DIAGNOSED
    W[D_PARAM, j] = param
    I[I_OPEN] = -1
    _settle(I, tick)
    if code == fdi.F_ENCODER_FROZEN or (code == fdi.F_UNKNOWN and sensor):
        I[I_SUSPENDED] = 1  # every residual uses that reading: detection stops
    if code == fdi.F_LOCK and I[I_RECONF] == 1 and I[I_FT_JOINT] < 0:
        _switch_to_lock(W, I, j, tick, row)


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
    c_sat = 1 + L_SAT * n
    c_reach = 1 + L_REACHABLE * n
    reachable = 1.0
    # the drive's output of the previous step, now known
    if k > 0:
        for j in range(n):
            f = act_force[I[_ib(I, IB_ACT, j)]]
            log[k - 1, 1 + L_TAU_APPLIED * n + j] = f * W[P_GEAR, j]
            if abs(f) >= W[P_TPEAK, j] * (1.0 - 1e-9):
                log[k - 1, c_sat + j] = 1.0
    row = ref[k]
    if k % I[I_DECIM] == 0:
        tick = k // I[I_DECIM]
        qm, qprev, v = W[S_QM], W[S_QPREV], W[S_V]
        same = W[X_SAME]
        watch = I[I_FDI] == 1 and I[I_SUSPENDED] == 0
        for j in range(n):
            # the sensor: truth, then the plant's encoder faults, noise, counts
            x = sd[I[_ib(I, IB_ADR, j)]] + W[PF_BIAS, j]
            if I[I_ENCODER] == 1:
                x += row[3 * n + j]
                res = W[P_RES, j]
                if res > 0.0:
                    x = res * math.floor(x / res + 0.5)
            if W[PF_FROZEN_ON, j] > 0.5:
                if math.isnan(W[PF_FROZEN_VAL, j]):
                    W[PF_FROZEN_VAL, j] = x  # the reading at the fault, from then on
                x = W[PF_FROZEN_VAL, j]
            # the controller's side: a reading that jumped further than motion explains is an
            # encoder bias, diagnosed at once (the speed estimate is still last tick's)
            same[j] = 1.0 if x == W[D_QLAST, j] else 0.0
            if watch and tick > 1 and I[_ib(I, IB_STATE, j)] != fdi.ST_DIAGNOSED:
                if I[_ib(I, IB_JUMP, j)] >= 0:
                    # a bias is a step: the next difference continues at the old speed. A stop
                    # (lock, frozen reading) or a jolt (the others' coupling) does not
                    step = x - W[D_QLAST, j] - W[D_VOLD, j] * W[C_TC, j]
                    if abs(step) < 0.5 * W[C_JUMP, j]:
                        _diagnose_bias(W, I, j, I[_ib(I, IB_JUMP, j)] * I[I_DECIM], W[D_JUMP, j])
                        if I[I_RECONF] == 1:  # from now on the bias is subtracted: the last
                            qprev[j] -= W[D_JUMP, j]  # reading too, the speed spike goes, and
                            v[j] = W[D_VOLD, j]  # the observer restarts without the spike
                            I[I_REINIT] = 1
                    I[_ib(I, IB_JUMP, j)] = -1
                else:
                    jump = x - W[D_QLAST, j] - v[j] * W[C_TC, j]
                    if abs(jump) > W[C_JUMP, j]:
                        I[_ib(I, IB_JUMP, j)] = tick
                        W[D_JUMP, j] = jump
                        W[D_VOLD, j] = v[j]
            W[D_QLAST, j] = x
            if I[I_RECONF] == 1 and I[_ib(I, IB_TYPE, j)] == fdi.F_ENCODER_BIAS:
                x -= W[D_PARAM, j]  # undo the diagnosed bias
            if I[I_ENCODER] == 1:
                raw_v = 0.0 if tick == 0 else (x - qprev[j]) / W[C_TC, j]
                v[j] = W[C_ALPHA, j] * v[j] + (1.0 - W[C_ALPHA, j]) * raw_v
            else:
                v[j] = qvel[j]
            qprev[j] = x
            qm[j] = x
        reachable = 1.0 if _reference(W, I, row, tick) else 0.0
        for j in range(n):
            W[D_HIST + tick % H_ROWS, j] = qm[j]
            W[D_HREF + tick % H_ROWS, j] = W[R_Q, j]
        tau = W[S_TAU]
        control_law(I[I_KIND], I[I_KNOWN_DRIVE], W, qm, v, W[R_Q], W[R_QD], W[R_QDD], tau)
        lj = I[I_FT_JOINT]
        if lj >= 0:  # the locked joint's drive is given up: no torque, no adaptation from it
            tau[lj] = 0.0
            W[S_R, lj] = 0.0
        if I[I_RECONF] == 1:
            for j in range(n):
                if I[_ib(I, IB_TYPE, j)] == fdi.F_LOSS_OF_EFFECTIVENESS:
                    tau[j] /= max(W[D_PARAM, j], 0.2)  # compensate the lost gain (≤ 5×)
        if I[I_ADAPT] == 1 and not (I[I_FREEZE] == 1 and _beyond_limit(W, tau)):
            adapt(W, W[C_TC, 0])
        if I[I_FDI] == 1:
            M = W[W_ROWS + n : W_ROWS + 2 * n]
            V = W[W_ROWS + 2 * n : W_ROWS + 3 * n]
            mass = W[A_PHI]
            izz, fric, dphi, dp = W[X_IZZ], W[X_FRIC], W[X_DPHI], W[X_DP]
            moved = False
            for j in range(n):
                dphi[j] = mass[j] - W[D_PHI, j]
                izz[j] = W[P_IPM, j] * dphi[j]
                fric[j] = W[P_DAMP, j] * v[j] + W[P_FC, j] * _sign(v[j])
                dp[j] = 0.0
                moved = moved or dphi[j] != 0.0
            if tick > 0 and moved:  # M is linear in the masses: what the re-estimate added
                mass_matrix(W[P_L], W[P_LC], dphi, izz, W[X_ZERO], qm, M)
                for i in range(n):
                    for j in range(n):
                        dp[i] += M[i, j] * v[j]
            for j in range(n):
                izz[j] = W[P_IPM, j] * mass[j]
                W[D_PHI, j] = mass[j]
            mass_matrix(W[P_L], W[P_LC], mass, izz, W[P_ARM], qm, M)
            coriolis_matrix(W[P_L], W[P_LC], mass, qm, v, V)
            for j in range(n):
                W[D_RHOPREV, j] = W[D_RHO, j]
            fdi.momentum_residual(
                M,
                V,
                qm,
                v,
                W[D_TAUHAT],
                fric,
                dp,
                W[D_ACC],
                W[D_P0],
                W[D_RHO],
                W[C_KO, 0],
                W[C_TC, 0],
                tick == 0 or I[I_REINIT] == 1,
            )
            if I[I_REINIT] == 1:
                for j in range(n):
                    W[D_BASE, j] = 0.0
                    W[D_RHOPREV, j] = 0.0
                I[I_REINIT] = 0
            if tick > 0:
                _detect(W, I, k, tick, same, row)
        for j in range(n):
            # what the controller expects its drive to deliver next: the L/R lag, the limit,
            # and a diagnosed actuator fault (so that the others' residuals stay consistent)
            lim = W[P_GEAR, j] * W[P_TPEAK, j]
            kind = I[_ib(I, IB_TYPE, j)]
            target = tau[j]
            if kind == fdi.F_LOSS_OF_EFFECTIVENESS:
                target = tau[j] * W[D_PARAM, j]
            elif kind == fdi.F_FREE_SWING:
                target = 0.0
            th = W[D_TAUHAT, j] + (target - W[D_TAUHAT, j]) * W[P_LAG, j]
            W[D_TAUHAT, j] = min(max(th, -lim), lim)
            if kind == fdi.F_STUCK:
                W[D_TAUHAT, j] = W[D_PARAM, j]
            # the plant's actuator faults act on what reaches the motor
            if W[PF_STUCK_ON, j] > 0.5:
                cmd = W[PF_STUCK, j] / W[P_GEAR, j]
            else:
                cmd = W[PF_EFF, j] * tau[j] / W[P_GEAR, j]
            W[S_CTRL, j] = cmd
            ctrl[I[_ib(I, IB_ACT, j)]] = cmd
    else:
        reachable = log[k - 1, c_reach] if k > 0 else 1.0
    # log row k: state at the start of this step and the command held during it
    log[k, 0] = k * W[C_DT, 0]
    for j in range(n):
        log[k, 1 + L_Q * n + j] = sd[I[_ib(I, IB_ADR, j)]]
        log[k, 1 + L_QD * n + j] = qvel[j]
        log[k, 1 + L_QMEAS * n + j] = W[S_QM, j]
        log[k, 1 + L_QDEST * n + j] = W[S_V, j]
        log[k, 1 + L_TAU_CMD * n + j] = W[S_TAU, j]
        # driver voltage v = (R/K) τ_m + K ω_m beyond its clamp: voltage-saturated
        volt = W[P_ROK, j] * W[S_CTRL, j] + W[P_K, j] * W[P_GEAR, j] * qvel[j]
        if abs(volt) > W[P_VMAX, j]:
            log[k, c_sat + j] = 1.0
        log[k, 1 + L_PHI * n + j] = W[A_PHI, j]
        log[k, 1 + L_RESIDUAL * n + j] = W[D_RHO, j] - W[D_BASE, j]
        log[k, 1 + L_QREF * n + j] = W[R_Q, j]
    log[k, c_reach] = reachable
    I[I_STEP] = k + 1


def empty_state(n: int) -> tuple[np.ndarray, np.ndarray]:
    """W and I arrays of the right shapes for n joints, healthy plant, nothing detected."""
    W = np.zeros((W_ROWS + 3 * n, n))
    W[PF_EFF] = 1.0
    W[PF_FROZEN_VAL] = np.nan
    W[D_THETA] = np.inf
    I = np.zeros(I_HEADER + IB_COUNT_BLOCKS * n, dtype=np.int64)
    I[I_FT_JOINT] = -1
    I[I_SIGMA] = 1
    I[I_HEADER + IB_DET * n : I_HEADER + (IB_DET + 1) * n] = -1
    I[I_HEADER + IB_DIAG * n : I_HEADER + (IB_DIAG + 1) * n] = -1
    I[I_HEADER + IB_JUMP * n : I_HEADER + (IB_JUMP + 1) * n] = -1
    I[I_OPEN] = -1
    return W, I


def block(I: np.ndarray, b: int, n: int) -> np.ndarray:
    """The per-joint block b of I (a view), e.g. ``block(I, IB_DET, n)``."""
    return I[I_HEADER + b * n : I_HEADER + (b + 1) * n]
