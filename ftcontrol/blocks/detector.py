"""Fault detection and isolation on the controller's side, in Numba.

The controller sees its encoders, its own commands and its model (M, Vm, F with the current
mass estimates φ̂, and the drives' limits and L/R lag from the MJCF). From these alone:

**Detection, 1: a generalised-momentum residual** (De Luca's observer). With p = M(q) q̇ and
ṗ = τ + Vmᵀ(q, q̇) q̇ − G − F(q̇) (since Ṁ = Vm + Vmᵀ),

    ρ(t) = K_O [ p(t) − p(0) − ∫₀ᵗ (τ̂ + Vmᵀ q̇ − G − F(q̇) + ρ) dt ],

a first-order filtered estimate of the torque that acts on each joint but that the controller
did not expect: ρ̇ = K_O (τ_ext − ρ). An unmodelled payload at the tool is estimated from ρ
itself while nothing looks wrong (:func:`_fit_payload`: recursive least squares of ρ on Φ, the
residual a unit point mass at the tool makes, observed alongside; memory ``payload_time``),
and its share Φ m̂ is taken out of ρ. τ̂ is the torque the controller expects its drive to
deliver (its command through the known L/R lag, clipped to the drive's limit), and the momentum
change that re-estimating φ̂ causes is not counted. The residual also carries the model's own
error (M(φ̂) ≠ M while φ̂ adapts), which varies with the motion, while a fault changes it
within a tick or two: the statistic is therefore ρ minus a slow baseline of itself (time
constant ``baseline_time``, frozen while anything looks wrong).

**Detection, 2: a stall.** Over the last ``stall_window`` the measured angle of joint j stayed
within δ_stop while its reference moved by more than 5 δ_stop and its drive pushed with more
than twice the model's Coulomb friction (static friction may hold a healthy joint for a moment
at the start of a slow move) and its residual shows at least 30 % of θ_j (a joint held still by
the others' coupling is explained by the model): a locked joint on a slow move
builds its residual too gently for the first test, but it stalls at once. δ_stop is set above
what the sensor alone can show: four encoder counts, or six standard deviations of the noise.
(A joint reversing its motion still moves by ½ a t² over the window, and the test looks at the
range of the angle, not its net change.)

**Detection, 3: a drive's effectiveness** (:func:`_effectiveness`). Each drive's k̂ (the torque
it delivers per unit of command) is fitted to the residual with its own confidence, over a
memory of ``effectiveness_time``: a loss below ``effectiveness_below`` by more than
``effectiveness_z`` standard deviations counts as a crossing. It sees a weak loss whose residual
never reaches θ, from evidence accumulated over time. k̂ and σ_k are kept in the state
(``eff``, ``eff_sd``).

Joint j is *detected* when any of these holds for ``confirm`` consecutive control ticks.

Detection is global: it opens an isolation window of ``window`` seconds, during which no other
detection starts (one fault at a time); after a diagnosis (or a restart of the observer: a
correction of the readings, a reconfiguration, a withdrawal) the detector stays quiet for
2.5/K_O while the observer settles, then it is armed again on every joint not diagnosed. It
models a diagnosed actuator fault (a stuck, weak or lost actuator's torque), so that the other
joints' residuals stay consistent; a joint held by a lock or a brake acts on its own dof only.
The thresholds are θ_j = 0.1 N τ_peak,j + 6 σ̄_ρ,j (:func:`default_thresholds`), σ̄_ρ,j a
bound on the spread of the residual the readings' noise makes (:func:`noise_bound`); the
spread itself, derived through the speed filter and the observer (:func:`residual_noise`,
within 3 % of the measured spread on four arms), is the effectiveness estimate's noise
floor. The residual's model uses the nominal masses (``model = "nominal"``; ``"estimates"``: the
controller's φ̂), and the thresholds may also widen by the residual an unmodelled payload at
the tool would make (``payload_allowance``, off by default: the estimate does better). Every
diagnosis is provisional (:func:`_review`): a lock that moves and an ``unknown`` are withdrawn,
a stuck torque or a lost gain is renamed, refined or withdrawn on the evidence that follows.

**Isolation**, over the window:

* ``encoder_bias`` — checked at every tick, outside the window: a reading that moved more than
  ``jump_tolerance`` beyond what the estimated speed explains, and whose next difference
  continues at the old speed (a step); a stop (lock, frozen reading) or a jolt (the coupling of
  another joint) does not continue. The step estimates the bias.
* which joint, and whether its actuator or its speed is wrong: the weighted residual vector
  d = (ρ − baseline)/θ is fitted over the window by a torque on joint j (d ∝ e_j: a lock's
  constraint, a lost, weak or stuck actuator act on their own dof only) and by a wrong speed of
  joint j (d ∝ M e_j: a frozen reading shows as a momentum error on every joint through M); the
  best of the 2n fits wins.
* a wrong speed with a bit-identical reading through the window is ``encoder_frozen`` (the
  supervisor then brakes the joint and stops the arm); a wrong speed with a reading that moved
  names no sensor fault, and the best torque hypothesis is classified instead;
* a torque on a joint whose speed estimate is near zero (``stop_speed``) at the window's end
  is a ``lock``, unless its measured angle accelerates over the window's second half the way
  the model's gravity pulls it (:func:`_falls`: a joint that lost its drive while rising
  comes to rest under gravity, but only for an instant);
* otherwise :func:`classify_actuator`: the torque the joint got, τ_est = τ̂ + d (d undoing the
  observer's lag), against the torque the controller expected, τ̂: ``free_swing`` (it got almost
  none), else the better of two drive models, ``loss_of_effectiveness`` (τ_est = k τ̂) or
  ``stuck`` (τ_est = c), or ``unknown`` (k ≥ 0.9).

State record (declared in ``Momentum.state``): ``W`` float64 (rows ``D_*`` etc., one column per
joint, then M and Vm as scratch, n rows each), ``I`` int64 (entries ``DI_*``, then per-joint
blocks ``DB_*`` of n), the nominal chain and the model's scratch; the diagnoses are written in
its ``out.diagnosis`` (:class:`ftcontrol.blocks.Detector`), the signal the supervisor reads.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks.protocol import (
    DG_DETECTED,
    DG_DIAGNOSED,
    DG_PARAM,
    DG_TYPE,
    F_ENCODER_BIAS,
    F_ENCODER_FROZEN,
    F_FREE_SWING,
    F_LOCK,
    F_LOSS_OF_EFFECTIVENESS,
    F_NONE,
    F_STUCK,
    F_UNKNOWN,
    CheckContext,
    Detector,
    Field,
    Nominal,
    Param,
)
from ftcontrol.dynamics import serial as sr
from ftcontrol.dynamics.planar import coriolis_matrix, mass_matrix, sign
from ftcontrol.errors import ConfigError

# thresholds of the isolation rules
#: k below this: the drive delivers (almost) none of its command.
K_NONE = 0.05
#: k above this: no loss of effectiveness worth reporting.
K_HEALTHY = 0.9


@njit(cache=True)
def classify_actuator(stopped, n_s, s_x, s_xx, s_y, s_xy, s_yy, theta, short=True):
    """Type and parameter of a fault on joint j's actuator, from the window's evidence.

    x = τ̂ (the torque a healthy drive would deliver), y = τ̂ + d (the torque the joint got,
    d the lag-corrected residual), summed over the window.

    Args:
        stopped: The joint's speed estimate at the end of the window is near zero.
        n_s, s_x, s_xx, s_y, s_xy, s_yy: n, Σx, Σx², Σy, Σxy, Σy² [–, N·m, N²·m², N·m,
            N²·m², N²·m²].
        theta: The joint's threshold [N·m].
        short: The evidence is one isolation window, over which the command keeps its sign
            (the means then tell a free swing); over longer evidence they do not.

    Returns:
        (code, parameter): the parameter is k for a loss of effectiveness, the stuck torque
        [N·m] for stuck, else 0.

    Rules: a stopped joint is locked; a joint that got almost none of its torque (|ȳ| below
    0.2 |x̄| and below θ) swings freely. Otherwise two one-parameter models of the drive are
    fitted by least squares: a lost gain, y = k x (no torque without a command), and a stuck
    torque, y = c. The lost gain is named (k ∈ [0.05, 0.9): a loss of effectiveness; k ≥ 0.9:
    ``unknown``, no fault worth naming) unless its squared misfit exceeds the stuck torque's
    by more than 4 σ² (σ² the better fit's misfit per degree of freedom); else stuck at ȳ.
    With a steady command the two fit alike: the lost gain, whose accommodation is the
    milder, is then named, and the review (:func:`_revise_actuator`) corrects it once the
    command moves.
    """
    if stopped:
        return F_LOCK, 0.0
    xbar = s_x / n_s
    ybar = s_y / n_s
    if short and abs(ybar) < 0.2 * abs(xbar) and abs(ybar) < theta:
        return F_FREE_SWING, 0.0
    sse_stuck = max(s_yy - s_y * s_y / n_s, 0.0)
    if s_xx > 0.0:
        k = s_xy / s_xx
        sse_gain = max(s_yy - s_xy * k, 0.0)
        # within the noise (4 σ², σ² from the better fit) the two fit alike
        tie = 4.0 * min(sse_gain, sse_stuck) / max(n_s - 1.0, 1.0)
        if k >= K_NONE and sse_gain <= sse_stuck + tie:
            if k < K_HEALTHY:
                return F_LOSS_OF_EFFECTIVENESS, k
            return F_UNKNOWN, k
    return F_STUCK, ybar


@njit(cache=True)
def momentum_residual(p, ctq, tau_hat, friction, dp, acc, p0, rho, k_o, tc, first):
    """One tick of the momentum observer, in place: ρ = K_O (p − p(0) − ∫(τ̂ + Cᵀq̇ − F − G
    + ρ) dt), which follows the torque the model does not explain.

    Args:
        p: The model's momentum M(q) q̇ [N·m·s], (n,).
        ctq: Cᵀ(q, q̇) q̇ of the model [N·m], (n,).
        tau_hat: Expected applied torque over the last tick [N·m], (n,).
        friction: F(q̇) + G(q) the model assumes [N·m], (n,).
        dp: Change of the model momentum M(φ̂) q̇ due to the estimates changing since the last
            tick, M(Δφ̂) q̇ [N·m·s], (n,): no torque caused it, so it is not a residual.
        acc: Integral of ṗ̂ so far (updated), (n,).
        p0: Momentum at the first tick (written when ``first``), (n,).
        rho: Residual (updated) [N·m], (n,).
        k_o: Observer gain K_O [1/s]; tc: control period [s]; first: initial tick.
    """
    n = p.shape[0]
    for i in range(n):
        if first:
            p0[i] = p[i]
            acc[i] = 0.0
            rho[i] = 0.0
            continue
        acc[i] += (tau_hat[i] + ctq[i] - friction[i] + rho[i]) * tc + dp[i]
        rho[i] = k_o * (p[i] - p0[i] - acc[i])


@njit(cache=True)
def model_momentum(W, masses, unit_izz, arm, q, v, M, V, p, ctq, lc):
    """The observer's p = M(q) q̇ and Cᵀ(q, q̇) q̇ (n,) of a planar arm with links of these
    ``masses`` (armature ``arm``), by the closed forms (rows P_L, COM distances ``lc``, I_zz
    ``unit_izz``); M and Vm are left in ``M``, ``V``."""
    n = q.shape[0]
    mass_matrix(W[P_L], lc, masses, unit_izz, arm, q, M)
    coriolis_matrix(W[P_L], lc, masses, q, v, V)
    for i in range(n):
        a = 0.0
        b = 0.0
        for j in range(n):
            a += M[i, j] * v[j]
            b += V[j, i] * v[j]
        p[i] = a
        ctq[i] = b


#: Rows of the model terms of a tick (T_p, T_c, T_g: p = M q̇, Cᵀq̇, G; (n + 3, n)): the
#: residual's model, what this tick's re-estimate of the masses added (p only), then the
#: observer of a unit mass on link k (T_UNIT + k), and of a unit point mass at the tool
#: (T_UNIT + n).
T_MODEL, T_ADDED, T_UNIT = range(3)
#: The detector's model arrays after W and I (state[2:]): the serial chain (K, unit-mass
#: parameters U, gravity g), its kinematics' scratch R (n, 3, 3) and r (n, 3), the parameter
#: sets P (n + 3, n, 10) and armatures (n + 3, n) of the rows T_*, scratch V (n, 9) and
#: H (n + 3, 10), the terms T_p, T_c, T_g (n + 3, n) and which rows are computed (n + 3,).
S_K, S_U, S_G, S_RS, S_RT, S_P, S_ARM, S_V, S_H, S_TP, S_TC, S_TG, S_ON = range(13)


@njit(cache=True)
def serial_mass_matrix(W, S, masses, q, M):
    """M(q) of a spatial arm's model with these masses (armature included), for isolation."""
    K, U, P = S[S_K], S[S_U], S[S_P]
    _scale_into(U, masses, P[T_ADDED])
    sr.mass_matrix(K, P[T_ADDED], W[P_ARM], q, M)


@njit(cache=True)
def _scale_into(U, masses, P):
    """P = the links' standard parameters for these masses, each link's unit-mass parameters
    ``U`` (n, 10) held (the paper's parameterisation), in place."""
    for j in range(masses.shape[0]):
        for k in range(sr.N_STD):
            P[j, k] = masses[j] * U[j, k]


@njit(cache=True)
def _models(W, S, q, v, masses, dphi, added, links, tool):
    """This tick's model terms into T_p, T_c, T_g (rows :data:`T_MODEL` …): the residual's
    model (masses, armature), what the re-estimate added (``dphi``, if ``added``), the unit
    masses' observers on the links (if ``links``) and at the tool (if ``tool``). A spatial
    arm's in one velocity pass (:func:`ftcontrol.dynamics.serial.observer_terms_at`); a planar
    arm's by the closed forms (M and Vm of the model left in the scratch rows, for isolation;
    G = 0: vertical axes)."""
    n = q.shape[0]
    Tp, Tc, Tg, on = S[S_TP], S[S_TC], S[S_TG], S[S_ON]
    for s in range(n + 3):
        on[s] = 0.0
    on[T_MODEL] = 1.0
    on[T_ADDED] = 1.0 if added else 0.0
    for k in range(n):
        on[T_UNIT + k] = 1.0 if links else 0.0
    on[T_UNIT + n] = 1.0 if tool else 0.0
    if W[C_SERIAL, 0] > 0.5:
        K, U, g, Rs, rs = S[S_K], S[S_U], S[S_G], S[S_RS], S[S_RT]
        P, arm, V9, H = S[S_P], S[S_ARM], S[S_V], S[S_H]
        sr._kinematics(K, q, Rs, rs)
        _scale_into(U, masses, P[T_MODEL])
        if added:
            _scale_into(U, dphi, P[T_ADDED])
        sr.observer_terms_at(K, Rs, rs, P, arm, g, v, on, Tp, Tc, Tg, V9, H)
        return
    izz, unit, uizz = W[X_IZZ], W[X_UNIT], W[X_UIZZ]
    M = W[D_ROWS : D_ROWS + n]
    V = W[D_ROWS + n : D_ROWS + 2 * n]
    Mk = W[D_ROWS + D_MK * n : D_ROWS + (D_MK + 1) * n]
    Vk = W[D_ROWS + D_VK * n : D_ROWS + (D_VK + 1) * n]
    if added:  # M is linear in the masses
        for j in range(n):
            izz[j] = W[P_IPM, j] * dphi[j]
        model_momentum(W, dphi, izz, W[X_ZERO], q, v, Mk, Vk, Tp[T_ADDED], Tc[T_ADDED], W[P_LC])
    for j in range(n):
        izz[j] = W[P_IPM, j] * masses[j]
    model_momentum(W, masses, izz, W[P_ARM], q, v, M, V, Tp[T_MODEL], Tc[T_MODEL], W[P_LC])
    for s in range(T_UNIT, n + 3):
        if on[s] <= 0.0:
            continue
        kk = s - T_UNIT
        at_tool = kk == n
        for i in range(n):
            unit[i] = 1.0 if i == (n - 1 if at_tool else kk) else 0.0
            uizz[i] = 0.0 if at_tool else W[P_IPM, i] * unit[i]
        lc = W[P_LCT] if at_tool else W[P_LC]
        model_momentum(W, unit, uizz, W[X_ZERO], q, v, Mk, Vk, Tp[s], Tc[s], lc)
    # T_g stays as built, zeros: a planar arm's vertical axes feel no gravity


# -- the bundled detector's state -------------------------------------------------------------
(
    P_L,  # link length l_i [m] (nominal)
    P_LC,  # COM distance l_ci [m]
    P_IPM,  # I_izz/m_i [m²]
    P_ARM,  # armature [kg·m²]
    P_DAMP,  # viscous friction [N·m·s/rad]
    P_FC,  # Coulomb friction [N·m]
    P_LIMIT,  # the drive's joint torque limit N τ_peak [N·m]
    P_LAG,  # 1 − exp(−T_c/τ_e): the drive's L/R lag per control period
    C_TC,  # control period [s]
    C_KO,  # observer gain K_O [1/s]
    C_JUMP,  # largest unexplained change of a reading in one tick [rad]
    C_VSTOP,  # a joint slower than this [rad/s] is "stopped"
    C_BASE,  # T_c / T_b: the baseline's low-pass step
    D_RHO,  # momentum residual ρ, less the estimated payload's share Φ_tool m̂ [N·m]
    D_ACC,  # observer integral [N·m·s]
    D_P0,  # initial momentum [N·m·s]
    D_TAUHAT,  # torque the controller expects its drive to deliver [N·m]
    D_THETA,  # threshold θ [N·m]
    D_QLAST,  # previous raw reading [rad] (for the jump test)
    D_NS,  # isolation window sums: n, Σx, Σx², Σy, Σxy, Σy² (x = τ̂, y = τ̂ + ρ)
    D_SX,
    D_SXX,
    D_SY,
    D_SXY,
    D_SYY,
    D_SAME,  # 1 while the reading has stayed bit-identical through the window
    D_PHI,  # the estimates φ̂ the observer used last tick [kg]
    D_BASE,  # slow baseline of ρ (the model's own error) [N·m]
    D_STOP,  # δ_stop: a measured angle that stays within this [rad] has not moved
    D_RHOPREV,  # ρ of the previous tick [N·m] (to undo the observer's lag)
    D_JUMP,  # a candidate encoder step [rad], confirmed or dropped on the next tick
    D_VOLD,  # the speed estimate before the candidate step [rad/s]
    D_EACT,  # isolation: weighted misfit of "a torque on joint j" (ρ ∝ e_j)
    D_ESEN,  # isolation: weighted misfit of "joint j's speed is wrong" (ρ ∝ M e_j)
    C_MOVED,  # a joint diagnosed locked that moves further than this [rad] is not locked
    P_MASS,  # the nominal link masses [kg] (the data sheet's)
    C_NOMINAL,  # 1: the residual's model uses the nominal masses; 0: the controller's φ̂
    P_UNC,  # the masses' uncertainty u_k [kg] (a payload the model does not know)
    D_THEFF,  # this tick's threshold θ_j + Σ_k |Φ_kj| u_k [N·m]
    X_UNIT,  # scratch: a unit mass vector
    X_UIZZ,  # scratch: its I_zz
    P_LCT,  # l_c with the last link's COM at the tool (a payload's point mass) [m]
    C_PAYLOAD,  # the payload at the tool the thresholds allow for [kg]
    # scratch vectors of one tick (rows, so that the tick allocates nothing)
    X_IZZ,
    X_FRIC,
    X_DPHI,
    X_DP,
    X_SAME,
    X_D,
    X_ACTIVE,
    X_ZERO,  # always 0
    D_TAUH,  # the command through the drive's lag, before its limit [N·m]
    D_RNS,  # review of an actuator diagnosis, sums since it settled: n, Σx, Σx², Σy, Σxy, Σy²
    D_RSX,  # (x = D_TAUH, y = the torque the joint got)
    D_RSXX,
    D_RSY,
    D_RSXY,
    D_RSYY,
    D_RAW,  # the observer's own residual, before the payload's share is taken out [N·m]
    X_PAY,  # column 0: the payload estimate m̂ [kg]
    X_PSS,  # column 0: its sum Σλ(Φ/θ)² [1/kg²]
    X_PSR,  # column 0: its sum Σλ Φ ρ/θ² [1/kg]
    C_PLAMBDA,  # column 0: forgetting factor of the payload estimate per tick (0: off)
    C_SERIAL,  # column 0: 1 for a spatial arm (the serial chain's model, gravity), 0 planar
    E_XF,  # effectiveness: the expected torque through the observer's lag, x_f [N·m]
    E_S0,  # its forgetting sums: Σλ, Σx_f, Σx_f², Σρ, Σx_f ρ, Σρ² (see _effectiveness)
    E_SX,
    E_SXX,
    E_SR,
    E_SXR,
    E_SRR,
    P_SIGMA,  # σ_ρ: the residual the readings' noise makes (residual_noise) [N·m]
    C_ELAMBDA,  # column 0: the effectiveness estimate's forgetting factor per tick (0: off)
    C_EINFL,  # column 0: variance inflation of its slope, (2 − K_O T_c)/(K_O T_c)
    C_EZ,  # column 0: standard deviations of k̂ below 1 that detect a loss of effectiveness
    C_EBELOW,  # column 0: k̂ below this detects one
    C_EARM,  # column 0: the effectiveness estimate detects from this time on [s]
    D_HIST,  # first of H_ROWS rows: ring buffer of the measured angle [rad]
) = range(78)
#: Length of the ring buffers of measured and reference angles (the longest stall window).
H_ROWS = 16
D_HREF = D_HIST + H_ROWS  # first of H_ROWS rows: ring buffer of the reference angle [rad]
D_ROWS = D_HREF + H_ROWS  # first of the scratch rows: M, then Vm (n rows each)
# then M_k and Vm_k of a unit mass on link k (n rows each, scratch), and the observers of the
# residual each mass's error makes, Φ_k, with their integrals and initial momenta (n rows each:
# row k is mass k's, column j joint j's)
D_MK = 2  # offsets in units of n rows, from D_ROWS
D_VK = 3
# the observers Φ_k: n + 1 rows each (k = n: a point mass at the tool, a payload), from
# D_ROWS + 4 n: Φ, its integral, its initial momentum
(
    DI_DECIM,  # physics steps per control tick
    DI_CONFIRM,  # ticks above threshold to detect
    DI_WINDOW,  # ticks of the isolation window
    DI_STALL,  # ticks of the stall window (≤ H_ROWS)
    DI_RESTART,  # 1: restart the observer at the next tick (a diagnosis was withdrawn)
    DI_QUIET,  # no new detection before this tick (the observer settles after a diagnosis)
    DI_REFRACTORY,  # ticks of that settling (2.5 / K_O)
    DI_OPEN,  # tick the isolation window opened (−1: closed)
    DI_OPEN_STEP,  # step of that detection
    DI_BRAKE_TICKS,  # ticks after a brake command is first seen before it can hold
    DI_HEADER,
) = range(11)
# per-joint blocks after the header: I[DI_HEADER + b * n + j]
# DB_SINCE: tick of j's diagnosis; DB_BAD: ticks its residual has contradicted it; DB_EVID:
# ticks in a row the effectiveness estimate has shown a loss; DB_MOVING: ticks in a row j moved;
# DB_BRAKED: tick j's brake command was first seen (−1: none)
DB_COUNT, DB_JUMP, DB_SINCE, DB_BAD, DB_EVID, DB_MOVING, DB_BRAKED, DB_BLOCKS = range(8)


@njit(cache=True)
def _diagnosed(diag, j):
    return diag[j, DG_DIAGNOSED] >= 0.0


@njit(cache=True)
def _settle(I, n, tick):
    """After a diagnosis: the others' counts restart and no detection starts for a while."""
    for i in range(n):
        I[DI_HEADER + DB_COUNT * n + i] = 0
    I[DI_QUIET] = tick + I[DI_REFRACTORY]


@njit(cache=True)
def _read(k, tick, y, v, diag, state):
    """The encoder-step test on the raw readings (see the module docstring, ``encoder_bias``).

    A reading that jumped further than motion explains is a candidate; on the next tick it is
    an encoder bias when the difference continues at the old speed (a step), and dropped when
    it does not (a stop, or a jolt from the others' coupling).
    """
    W, I = state[0], state[1]
    n = y.shape[0]
    same = W[X_SAME]
    for j in range(n):
        x = y[j]
        same[j] = 1.0 if x == W[D_QLAST, j] else 0.0
        # a biased encoder stays watched: a further step (the bias changing, or going) adds up
        biased = _diagnosed(diag, j) and diag[j, DG_TYPE] == F_ENCODER_BIAS
        if tick > 1 and (biased or not _diagnosed(diag, j)):
            jb = DI_HEADER + DB_JUMP * n + j
            if I[jb] >= 0:
                step = x - W[D_QLAST, j] - W[D_VOLD, j] * W[C_TC, j]
                if abs(step) < 0.5 * W[C_JUMP, j]:
                    if diag[j, DG_DETECTED] < 0.0:
                        diag[j, DG_DETECTED] = I[jb] * I[DI_DECIM]
                    diag[j, DG_DIAGNOSED] = I[jb] * I[DI_DECIM]
                    diag[j, DG_TYPE] = F_ENCODER_BIAS
                    diag[j, DG_PARAM] = W[D_JUMP, j] + (diag[j, DG_PARAM] if biased else 0.0)
                    I[DI_HEADER + DB_SINCE * n + j] = tick
                    _settle(I, n, I[jb])
                I[jb] = -1
            else:
                jump = x - W[D_QLAST, j] - v[j] * W[C_TC, j]
                if abs(jump) > W[C_JUMP, j]:
                    I[jb] = tick
                    W[D_JUMP, j] = jump
                    W[D_VOLD, j] = v[j]
        W[D_QLAST, j] = x


@njit(cache=True)
def _stalled(W, I, n, j, tick):
    """A stall of joint j: over the last DI_STALL ticks its measured angle stayed within
    δ_stop while its reference moved by more than 5 δ_stop (a reversing joint still moves) and
    its drive pushed with more than twice the Coulomb friction (static friction holds a healthy
    joint at the start of a slow move until the push exceeds it), and the residual shows at
    least 30 % of the threshold of unexplained torque (a joint held still by the coupling of the
    others is explained by the model) and more than twice the Coulomb friction (what static
    friction can hide from the model's F_c sign(v̂))."""
    m = I[DI_STALL]
    if tick < m or abs(W[D_TAUHAT, j]) <= 2.0 * W[P_FC, j]:
        return False
    # a joint held by static friction shows up to 2 F_c (the model's F_c sign(v̂) against any
    # friction in [−F_c, F_c]): a stall is more than that
    if abs(W[D_RHO, j] - W[D_BASE, j]) < max(0.3 * W[D_THEFF, j], 2.0 * W[P_FC, j]):
        return False
    lo = hi = W[D_HIST + tick % H_ROWS, j]
    for i in range(1, m + 1):
        x = W[D_HIST + (tick - i) % H_ROWS, j]
        lo = min(lo, x)
        hi = max(hi, x)
    moved = abs(W[D_HREF + tick % H_ROWS, j] - W[D_HREF + (tick - m) % H_ROWS, j])
    return hi - lo < W[D_STOP, j] and moved > 5.0 * W[D_STOP, j]


@njit(cache=True)
def _falls(W, S, M, j, tick, window):
    """Joint j accelerates the way gravity alone pulls it, over the last half of the
    isolation window: a joint that lost its drive, not a lock, though its speed reads zero.

    A joint that lost its drive while rising is slowed to rest by gravity, and its filtered
    speed estimate reads near zero at the turn (the Panda's elbow, at 0.58 rad/s when its drive
    died, came to rest exactly at the window's end); a locked joint settles onto its locked
    angle, with an acceleration that dies out (up to 0.3 |a_g| in gravity's direction, measured
    on the UR5e's elbow at the window's end: the constraint's give).

    The model's free acceleration a_g = −G_j/M_jj (nominal masses) is set against the second
    difference of the measured angle, a = (q_t − 2 q_{t−h} + q_{t−2h})/(h T_c)², h a quarter of
    the window. The joint falls when a points the way a_g does and exceeds both half of |a_g|
    and three standard deviations of what the readings' noise makes of a (σ_q ≈ δ_stop/6, so
    σ_a = √6 σ_q/(h T_c)²). A joint that gravity does not move (a planar arm's) never falls.
    """
    if W[C_SERIAL, 0] < 0.5 or M[j, j] <= 0.0:
        return False
    a_g = -S[S_TG][T_MODEL, j] / M[j, j]
    h = max(1, min(window // 2, H_ROWS - 1) // 2)
    dt = h * W[C_TC, j]
    q0 = W[D_HIST + tick % H_ROWS, j]
    q1 = W[D_HIST + (tick - h) % H_ROWS, j]
    q2 = W[D_HIST + (tick - 2 * h) % H_ROWS, j]
    a = (q0 - 2.0 * q1 + q2) / (dt * dt)
    noise = 3.0 * math.sqrt(6.0) * W[D_STOP, j] / 6.0 / (dt * dt)
    return a * a_g > 0.0 and abs(a) > max(0.5 * abs(a_g), noise)


@njit(cache=True)
def _fit_payload(W, n, active):
    """One step of the payload's recursive least squares: ρ ≈ Φ_tool m over the healthy
    joints (weighted by 1/θ), forgetting with ``payload_time``. Only while nothing looks wrong:
    a fault's residual is not the payload's."""
    lam = W[C_PLAMBDA, 0]
    phi = W[D_ROWS + 4 * n + n]  # Φ_tool, (n,)
    s_pp = lam * W[X_PSS, 0]
    s_pr = lam * W[X_PSR, 0]
    for j in range(n):
        if active[j] > 0.5:
            w = 1.0 / (W[D_THETA, j] * W[D_THETA, j])
            s_pp += phi[j] * phi[j] * w
            s_pr += phi[j] * W[D_RAW, j] * w
    W[X_PSS, 0] = s_pp
    W[X_PSR, 0] = s_pr
    # a weak regulariser: with no excitation the estimate stays near zero
    W[X_PAY, 0] = s_pr / (s_pp + 1e-3)


@njit(cache=True)
def _gather(W, at, j, x):
    """Add one tick of joint j's actuator evidence to the sums n, Σx, Σx², Σy, Σxy, Σy² in
    rows ``at`` … ``at + 5``: x the torque given (a healthy drive's, or the one expected), y the
    torque the joint got, τ̂ + ρ − baseline, with the observer's lag undone. The observer's
    tick is ρ_t = ρ_{t−1} + g (τ_ext − ρ_{t−1}), g = K_O T_c, so that τ_ext = ρ_{t−1} +
    (ρ_t − ρ_{t−1})/g exactly (the continuous form ρ + ρ̇/K_O is off by g (τ_ext − ρ_{t−1}):
    a drive stuck at −5 N·m on the UR5e's elbow read −6.7 to −7.3 N·m with it as its command
    faded after a diagnosis, −5.0 to −5.4 N·m with this)."""
    lagless = W[D_RHOPREV, j] + (W[D_RHO, j] - W[D_RHOPREV, j]) / (W[C_KO, j] * W[C_TC, j])
    y = W[D_TAUHAT, j] + lagless - W[D_BASE, j]
    W[at, j] += 1.0
    W[at + 1, j] += x
    W[at + 2, j] += x * x
    W[at + 3, j] += y
    W[at + 4, j] += x * y
    W[at + 5, j] += y * y


@njit(cache=True)
def _detect(W, I, diag, k, tick, q, v, S):
    """One tick of residual detection and isolation (after the residual update).

    Detection is global: any joint whose statistic |ρ − baseline| exceeds θ, or that stalls,
    for ``confirm`` ticks opens the isolation window. Over the window every joint not yet
    diagnosed is a candidate under two hypotheses, fitted to the weighted residual vector
    d = (ρ − baseline)/θ: a torque on joint j (d ∝ e_j: a lock's constraint, a lost, weak or stuck
    actuator) or a wrong speed of joint j (d ∝ M e_j: a frozen reading). The best fit names the
    joint and the kind; that joint's own evidence then names the fault.
    """
    n = q.shape[0]
    d = W[X_D]
    active = W[X_ACTIVE]
    for i in range(n):
        active[i] = 0.0 if _diagnosed(diag, i) else 1.0
        d[i] = (W[D_RHO, i] - W[D_BASE, i]) / W[D_THEFF, i] if active[i] > 0.5 else 0.0
    if I[DI_OPEN] < 0:
        trigger = False
        calm = tick >= I[DI_QUIET]
        for j in range(n):
            if active[j] < 0.5:
                continue
            cb = DI_HEADER + DB_COUNT * n + j
            # the effectiveness estimate's evidence of a loss counts as a crossing; while it
            # builds, the baseline holds (it would absorb the residual the loss leaves)
            ev = I[DI_HEADER + DB_EVID * n + j]
            suspect = abs(d[j]) > 1.0 or _stalled(W, I, n, j, tick) or ev > 0
            if suspect and tick >= I[DI_QUIET]:
                I[cb] += 1
                if I[cb] >= I[DI_CONFIRM]:
                    trigger = True
            else:
                I[cb] = 0
                if not suspect:  # the model's own error: let the baseline follow it
                    W[D_BASE, j] += (W[D_RHO, j] - W[D_BASE, j]) * W[C_BASE, j]
            calm = calm and not suspect
        if calm and W[C_PLAMBDA, 0] > 0.0:
            _fit_payload(W, n, active)
        if not trigger:
            return
        I[DI_OPEN] = tick
        I[DI_OPEN_STEP] = k
        for j in range(n):
            W[D_NS, j] = W[D_SX, j] = W[D_SXX, j] = W[D_SY, j] = W[D_SXY, j] = W[D_SYY, j] = 0.0
            W[D_EACT, j] = W[D_ESEN, j] = 0.0
            W[D_SAME, j] = 1.0
    # the window is open: gather the evidence of every candidate
    M = W[D_ROWS : D_ROWS + n]
    if W[C_SERIAL, 0] > 0.5:  # a spatial arm's M is built only while a window is open
        serial_mass_matrix(W, S, W[D_PHI], q, M)
    same = W[X_SAME]
    for j in range(n):
        if active[j] < 0.5:
            continue
        _gather(W, D_NS, j, W[D_TAUHAT, j])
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
                m_ij = M[i, j] / W[D_THEFF, i]
                num += m_ij * d[i]
                den += m_ij * m_ij
        b = num / den if den > 0.0 else 0.0
        e_sen = 0.0
        for i in range(n):
            if active[i] > 0.5:
                r_i = d[i] - b * M[i, j] / W[D_THEFF, i]
                e_sen += r_i * r_i
        W[D_EACT, j] += e_act
        W[D_ESEN, j] += e_sen
    if tick - I[DI_OPEN] < I[DI_WINDOW]:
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
    if sensor and W[D_SAME, j] < 0.5:
        # a wrong speed is a frozen reading, and this one moved: the torque on a joint that
        # fits best explains it instead (near the tip, where M e_j ≈ M_jj e_j, the two
        # hypotheses look alike and a stuck wrist would otherwise be named nothing)
        sensor = False
        err = np.inf
        for i in range(n):
            if active[i] > 0.5 and W[D_EACT, i] < err:
                err, j = W[D_EACT, i], i
    if sensor:
        code = F_ENCODER_FROZEN
        param = 0.0
    else:
        stopped = abs(v[j]) < W[C_VSTOP, j] and not _falls(W, S, M, j, tick, I[DI_WINDOW])
        code, param = classify_actuator(
            stopped,
            W[D_NS, j],
            W[D_SX, j],
            W[D_SXX, j],
            W[D_SY, j],
            W[D_SXY, j],
            W[D_SYY, j],
            W[D_THETA, j],
        )
        if code == F_LOCK:
            param = q[j]  # locked where it was measured
    diag[j, DG_DETECTED] = I[DI_OPEN_STEP]
    diag[j, DG_TYPE] = code
    diag[j, DG_DIAGNOSED] = k
    diag[j, DG_PARAM] = param
    I[DI_HEADER + DB_SINCE * n + j] = tick
    I[DI_HEADER + DB_BAD * n + j] = 0
    W[D_RNS, j] = W[D_RSX, j] = W[D_RSXX, j] = W[D_RSY, j] = 0.0
    W[D_RSXY, j] = W[D_RSYY, j] = 0.0
    I[DI_OPEN] = -1
    _settle(I, n, tick)


@njit(cache=True)
def _effectiveness(W, I, diag, tick, v, restart, eff, eff_sd):
    """One tick of each drive's effectiveness estimate, and the loss it detects.

    A drive that delivers k τ of its command τ leaves the residual (k − 1) τ, seen through the
    observer's lag: ρ_j = (k − 1) x_f + b, x_f the expected torque (before the drive's limit)
    through the observer's first-order lag K_O, b the model's own slow error. Fitted by least
    squares with forgetting λ = exp(−T_c/``effectiveness_time``), over the ticks where the
    joint has moved for 1/K_O (at rest static friction takes up any torque within ±F_c, which
    reads as k = 0, and the model's friction is wrong for a while after the joint starts: with
    10 ms instead, a fault-free run of the benchmark, seed 0, raised a loss) and its drive is
    below its limit (there the torque it gets says nothing of k):

        β̂ = Σ(x_f − x̄)(ρ − ρ̄) / Σ(x_f − x̄)²,   k̂ = 1 + β̂,
        σ_k² = s² / Σ(x_f − x̄)² · (2 − K_O T_c)/(K_O T_c),

    s² the fit's residual variance (the noise and the model's error, measured), inflated for
    the observer's correlation of successive ticks. Only the torque's variation carries the
    evidence: a steady torque and a steady model error look alike. Joint j shows a loss while
    k̂ < ``effectiveness_below`` and 1 − k̂ > ``effectiveness_z`` σ_k, with the evidence spanning
    at least half the memory and a torque that varies by more than 5 σ_ρ,j (the noise floor,
    :func:`residual_noise`), and once the payload's estimate has had its memory
    (``payload_time``: an unmodelled payload's inertia reads as a lost gain until it is
    estimated); ``DB_EVID`` counts the ticks in a row. For ``confirm`` ticks it
    detects, as a threshold crossing does (:func:`_detect`), and the isolation window names
    the fault: right after the onset the fit mixes ticks before and after it, and the step
    (k − 1) x̄ that its offset should take goes partly into the slope (k̂ overshoots, even below
    0), so k̂ detects but does not name. A restart of the observer, or a diagnosis of j, starts
    the estimate again.

    Writes k̂ and σ_k into ``eff``, ``eff_sd`` (1 and 1 while there is no evidence).
    """
    n = eff.shape[0]
    lam = W[C_ELAMBDA, 0]
    if lam <= 0.0:
        return
    g = W[C_KO, 0] * W[C_TC, 0]
    for j in range(n):
        ev = DI_HEADER + DB_EVID * n + j
        if restart or _diagnosed(diag, j):
            for row in range(E_XF, E_SRR + 1):
                W[row, j] = 0.0
            eff[j] = 1.0
            eff_sd[j] = 1.0
            I[ev] = 0
            continue
        x = W[D_TAUH, j]  # the torque expected over the last tick, unclipped
        # at rest static friction takes up any torque in [−F_c, F_c] (k would read 0), and its
        # mismatch leaves the residual for 1/K_O after the joint starts; at the drive's limit
        # the torque got says nothing of k
        mv = DI_HEADER + DB_MOVING * n + j
        I[mv] = I[mv] + 1 if abs(v[j]) > W[C_VSTOP, j] else 0
        settled = I[mv] > round(1.0 / g)
        if settled and abs(W[D_TAUHAT, j]) < 0.98 * W[P_LIMIT, j]:
            xf = W[E_XF, j]
            rho = W[D_RHO, j]
            W[E_S0, j] = lam * W[E_S0, j] + 1.0
            W[E_SX, j] = lam * W[E_SX, j] + xf
            W[E_SXX, j] = lam * W[E_SXX, j] + xf * xf
            W[E_SR, j] = lam * W[E_SR, j] + rho
            W[E_SXR, j] = lam * W[E_SXR, j] + xf * rho
            W[E_SRR, j] = lam * W[E_SRR, j] + rho * rho
        W[E_XF, j] += g * (x - W[E_XF, j])  # what ρ of the next tick has seen of it
        s0 = W[E_S0, j]
        if s0 < 3.0:
            continue
        sxx = W[E_SXX, j] - W[E_SX, j] * W[E_SX, j] / s0
        if sxx <= 1e-12:
            eff[j] = 1.0
            eff_sd[j] = 1.0
            I[ev] = 0
            continue
        beta = (W[E_SXR, j] - W[E_SX, j] * W[E_SR, j] / s0) / sxx
        srr = W[E_SRR, j] - W[E_SR, j] * W[E_SR, j] / s0
        var_r = max(srr - beta * beta * sxx, 0.0) / (s0 - 2.0)
        sd = math.sqrt(var_r / sxx * W[C_EINFL, 0])
        kh = 1.0 + beta
        eff[j] = kh
        eff_sd[j] = min(sd, 1e6)
        enough = s0 * (1.0 - lam) >= 0.5
        varies = math.sqrt(sxx / s0) > 5.0 * W[P_SIGMA, j]
        loss = kh < W[C_EBELOW, 0] and 1.0 - kh > W[C_EZ, 0] * sd
        armed = tick * W[C_TC, 0] >= W[C_EARM, 0]
        I[ev] = I[ev] + 1 if armed and enough and varies and loss else 0


@njit(cache=True)
def _withdraw(W, I, diag, n, j, tick):
    """Evidence contradicts joint j's diagnosis: clear it (the supervisor undoes what it did)
    and restart the observer, whose model held the diagnosed fault."""
    diag[j, DG_DETECTED] = -1.0
    diag[j, DG_DIAGNOSED] = -1.0
    diag[j, DG_TYPE] = F_NONE
    diag[j, DG_PARAM] = 0.0
    I[DI_RESTART] = 1
    _settle(I, n, tick)


@njit(cache=True)
def _revise_actuator(W, I, diag, k, tick, n, j):
    """Joint j's ``stuck`` or ``loss_of_effectiveness`` diagnosis, reviewed once its observer
    has settled: the residual models the diagnosed fault, so a residual beyond θ_j for a window
    contradicts it. The evidence gathered since (x: the torque a healthy drive would deliver,
    y: the torque the joint got) then names the fault again (:func:`classify_actuator`): in a
    10 ms window with a steady command, a stuck torque and a lost gain look alike, but the
    command changes once the fault acts. Not contradicted, a lost gain is reviewed on the same
    evidence at every window once it spans ten: renamed stuck when that fits better, else its
    k̂ refined (the supervisor follows the refined k̂). Evidence of a drive that follows its
    command again (k ≥ 0.9: an intermittent fault is over) withdraws the diagnosis. At the
    drive's limit only one thing is told apart: a joint that gets almost none of the torque
    for a window is renamed a free swing."""
    code = diag[j, DG_TYPE]
    bad = DI_HEADER + DB_BAD * n + j
    if abs(W[D_TAUHAT, j]) >= 0.98 * W[P_LIMIT, j]:
        # the drive is at its limit: the torque it gets says nothing of k or c, but a joint
        # that gets almost none of it for a window swings free (a lost gain's compensation
        # drove the command to the limit, and nothing else would rename it)
        # (ρ itself, not its lag undone: the difference of noisy readings that undoes it is
        # too noisy tick by tick, and at a steady limit ρ has caught up)
        got = W[D_TAUHAT, j] + W[D_RHO, j] - W[D_BASE, j]
        if abs(got) < min(0.2 * abs(W[D_TAUHAT, j]), W[D_THETA, j]):
            I[bad] += 1
        else:
            I[bad] = 0
        if I[bad] >= I[DI_WINDOW] and code != F_FREE_SWING:
            I[bad] = 0
            diag[j, DG_TYPE] = F_FREE_SWING
            diag[j, DG_PARAM] = 0.0
            diag[j, DG_DIAGNOSED] = k  # a new diagnosis step: the supervisor brakes it
            I[DI_HEADER + DB_SINCE * n + j] = tick
            I[DI_RESTART] = 1
            _settle(I, n, tick)
        return
    _gather(W, D_RNS, j, W[D_TAUH, j])
    if abs(W[D_RHO, j] - W[D_BASE, j]) > W[D_THEFF, j]:
        I[bad] += 1
    else:
        I[bad] = 0
    contradicted = I[bad] >= I[DI_WINDOW] and W[D_RNS, j] >= I[DI_WINDOW]
    # not contradicted, a lost gain is reviewed on the longer evidence, every window
    long = code == F_LOSS_OF_EFFECTIVENESS and W[D_RNS, j] >= 10 * I[DI_WINDOW]
    if not contradicted and not (long and int(W[D_RNS, j]) % I[DI_WINDOW] == 0):
        return
    I[bad] = 0
    new, param = classify_actuator(
        False,
        W[D_RNS, j],
        W[D_RSX, j],
        W[D_RSXX, j],
        W[D_RSY, j],
        W[D_RSXY, j],
        W[D_RSYY, j],
        W[D_THETA, j],
        W[D_RNS, j] <= 2 * I[DI_WINDOW],
    )
    if new == F_UNKNOWN:  # the drive follows its command again: the fault is over
        _withdraw(W, I, diag, n, j, tick)
        return
    if new != F_STUCK and new != F_LOSS_OF_EFFECTIVENESS and new != F_FREE_SWING:
        return
    if new == code:
        if code == F_LOSS_OF_EFFECTIVENESS:
            diag[j, DG_PARAM] = param  # refined (the supervisor follows it)
        return
    diag[j, DG_TYPE] = new
    diag[j, DG_PARAM] = param
    diag[j, DG_DIAGNOSED] = k  # a new diagnosis step: the supervisor acts on the revision
    I[DI_HEADER + DB_SINCE * n + j] = tick
    # the new hypothesis is reviewed on evidence gathered under it
    W[D_RNS, j] = W[D_RSX, j] = W[D_RSXX, j] = W[D_RSY, j] = 0.0
    W[D_RSXY, j] = W[D_RSYY, j] = 0.0
    I[DI_RESTART] = 1  # the observer's model of the joint changed
    _settle(I, n, tick)


@njit(cache=True)
def _dead_evidence(W, n, j):
    """The mean torque joint j got since its drive was given up, and how far from a value it
    must lie to contradict it.

    Once a dead drive's joint is given up its command fades to zero, so the torque the joint
    gets, y (summed in the review rows ``D_R*``), is the stuck torque c, or nothing for a free
    swing. The tolerance is the larger of four standard errors of ȳ and twice the Coulomb
    friction (what the model's friction may miss). Most of y's spread s is the readings' noise
    in ρ differenced (y undoes the observer's lag with (ρ_t − ρ_{t−1})/g, g = K_O T_c): summed
    over n ticks the differences telescope, so their share of the mean's error is s/n, not
    s/√n (the Panda's shoulder, 9 ticks: s = 8 N·m about a mean of −7.7, for a drive stuck at
    −7.0); the observer's input noise, σ_ρ √((2 − g)/g) per tick, adds its 1/√n share (σ_ρ
    from :func:`residual_noise`).

    Returns:
        (ȳ [N·m], tolerance [N·m]); the tolerance is infinite with fewer than 3 ticks.
    """
    ns = W[D_RNS, j]
    if ns < 3.0:
        return 0.0, np.inf
    ybar = W[D_RSY, j] / ns
    spread = max(W[D_RSYY, j] - W[D_RSY, j] * W[D_RSY, j] / ns, 0.0) / (ns - 1.0)
    g = W[C_KO, j] * W[C_TC, j]
    se = math.sqrt(spread / (ns * ns) + W[P_SIGMA, j] * W[P_SIGMA, j] * (2.0 - g) / g / ns)
    return ybar, max(4.0 * se, 2.0 * W[P_FC, j])


@njit(cache=True)
def _revise_dead(W, I, diag, k, tick, n, j, decide):
    """Joint j's ``free_swing`` or ``stuck`` diagnosis (or a ``lock`` on a braked joint),
    reviewed on the evidence before its brake holds: after that the brake takes up any
    torque, and nothing the controller sees tells a dead drive from a stuck one.

    Each tick while the brake surely does not hold yet (``DI_BRAKE_TICKS`` from its command
    being first seen; every tick for a joint that is not braked) the torque the joint got is
    gathered. With ``decide``, at the last such tick (every isolation window while unbraked)
    :func:`_rename_dead` names the fault again where the evidence contradicts it: a free swing
    renamed stuck where a torque remains, a stuck torque refined, or renamed a free swing where
    none does."""
    bt = I[DI_HEADER + DB_BRAKED * n + j]
    if bt >= 0 and tick - bt >= I[DI_BRAKE_TICKS]:
        return
    _gather(W, D_RNS, j, W[D_TAUH, j])
    if not decide:
        return
    if bt >= 0:
        last = tick - bt == I[DI_BRAKE_TICKS] - 1
    else:
        last = int(W[D_RNS, j]) % I[DI_WINDOW] == 0
    if last:
        _rename_dead(W, I, diag, k, tick, n, j)


@njit(cache=True)
def _rename_dead(W, I, diag, k, tick, n, j):
    """Joint j's dead-drive diagnosis against :func:`_dead_evidence`, changed only where the
    evidence contradicts it: a free swing is renamed stuck at ȳ when ȳ lies beyond the
    tolerance from zero; a stuck torque c is refined to ȳ when ȳ does, and renamed a free swing
    when ȳ lies beyond it from c but within it of zero. Evidence that tells neither (noise, a
    model that is off) leaves the diagnosis as it is. A rename is a new diagnosis step (the
    supervisor's brake stays)."""
    ybar, tol = _dead_evidence(W, n, j)
    code = diag[j, DG_TYPE]
    if code == F_FREE_SWING:
        new, c = (F_STUCK, ybar) if abs(ybar) > tol else (F_FREE_SWING, 0.0)
    elif abs(ybar) > tol:
        new, c = F_STUCK, ybar
    elif abs(ybar - diag[j, DG_PARAM]) > tol:
        new, c = F_FREE_SWING, 0.0
    else:
        return
    if new != code:
        diag[j, DG_TYPE] = new
        diag[j, DG_DIAGNOSED] = k
        I[DI_HEADER + DB_SINCE * n + j] = tick
    diag[j, DG_PARAM] = c


@njit(cache=True)
def _review(W, I, diag, k, tick, q, v):
    """Every diagnosis is provisional; the evidence since it was made may withdraw or revise it.

    * ``lock``: withdrawn when the joint moved further than ``C_MOVED`` from where it locked;
      on a braked joint (it stays held) renamed instead, a free swing or stuck by the torque it
      got before its brake held (:func:`_revise_dead`);
    * ``free_swing``, and ``stuck`` while the observer settles: renamed one for the other, or
      the stuck torque refined, on the torque the joint got before its brake held
      (:func:`_revise_dead`);
    * ``unknown``: withdrawn at the end of the observer's settling (it names nothing to do);
    * ``stuck`` once settled, ``loss_of_effectiveness``: revised (or withdrawn) when the
      residual, which models them, contradicts them (:func:`_revise_actuator`).

    ``encoder_bias`` and ``encoder_frozen`` stay, and so does anything once its brake holds:
    what is done about them (a correction, a brake, a stop) leaves no evidence against them.
    """
    n = q.shape[0]
    for j in range(n):
        if not _diagnosed(diag, j):
            continue
        code = diag[j, DG_TYPE]
        since = tick - I[DI_HEADER + DB_SINCE * n + j]
        braked = I[DI_HEADER + DB_BRAKED * n + j] >= 0
        if code == F_LOCK:
            if abs(q[j] - diag[j, DG_PARAM]) > W[C_MOVED, j]:
                if braked:
                    # a dead drive that looked locked (its brake holds it anyway): named by
                    # the torque it got since, a free swing where that does not tell
                    diag[j, DG_TYPE] = F_FREE_SWING
                    diag[j, DG_PARAM] = 0.0
                    diag[j, DG_DIAGNOSED] = k
                    I[DI_HEADER + DB_SINCE * n + j] = tick
                    _rename_dead(W, I, diag, k, tick, n, j)
                else:
                    _withdraw(W, I, diag, n, j, tick)
            elif braked:
                _revise_dead(W, I, diag, k, tick, n, j, False)
        elif code == F_FREE_SWING:
            _revise_dead(W, I, diag, k, tick, n, j, True)
        elif code == F_STUCK and since < I[DI_REFRACTORY]:
            _revise_dead(W, I, diag, k, tick, n, j, True)
        elif code == F_UNKNOWN:
            if since >= I[DI_REFRACTORY]:
                _withdraw(W, I, diag, n, j, tick)
        elif code == F_STUCK or code == F_LOSS_OF_EFFECTIVENESS:
            # a stopped joint may be braked: its residual then holds the brake's torque
            moving = abs(v[j]) > W[C_VSTOP, j]
            if moving and since >= I[DI_REFRACTORY] and tick >= I[DI_QUIET]:
                _revise_actuator(W, I, diag, k, tick, n, j)


@njit(cache=True)
def _update(k, tick, q, v, q_ref, tau, masses, rebased, brake, diag, residual, eff, eff_sd, state):
    """One tick of the observer, the detection and isolation, the drives' effectiveness
    estimates (``eff``, ``eff_sd``, (n,)) and the expected drive torque. ``brake`` (n,): the
    supervisor's brake commands as of the last tick."""
    W, I = state[0], state[1]
    S = state[2:]
    n = q.shape[0]
    for j in range(n):
        W[D_HIST + tick % H_ROWS, j] = q[j]
        W[D_HREF + tick % H_ROWS, j] = q_ref[j]
        bb = DI_HEADER + DB_BRAKED * n + j
        if brake[j] > 0.5 and I[bb] < 0:
            I[bb] = tick
    fric, dphi, dp = W[X_FRIC], W[X_DPHI], W[X_DP]
    if W[C_NOMINAL, 0] > 0.5:
        masses = W[P_MASS]
    moved = False
    for j in range(n):
        dphi[j] = masses[j] - W[D_PHI, j]
        fric[j] = W[P_DAMP, j] * v[j] + W[P_FC, j] * sign(v[j])
        dp[j] = 0.0
        moved = moved or dphi[j] != 0.0
    restart = tick == 0 or rebased > 0.5 or I[DI_RESTART] == 1
    links = False  # the link masses' observers serve only their threshold widening
    for kk in range(n):
        links = links or W[P_UNC, kk] > 0.0
    tool = W[C_PLAMBDA, 0] > 0.0 or W[C_PAYLOAD, 0] > 0.0
    _models(W, S, q, v, masses, dphi, tick > 0 and moved, links, tool)
    Tp, Tc, Tg, on = S[S_TP], S[S_TC], S[S_TG], S[S_ON]
    for j in range(n):
        W[D_PHI, j] = masses[j]
        if tick > 0 and moved:  # what the re-estimate added
            dp[j] = Tp[T_ADDED, j]
        # the observer's ṗ = τ + Cᵀq̇ − G − F: G enters with the friction
        fric[j] += Tg[T_MODEL, j]
        W[D_RHOPREV, j] = W[D_RHO, j]
    # the residual an error of mass k would make, Φ_k (ρ ≈ Σ_k δm_k Φ_k): its observer on the
    # unit-mass model, with no torque; the threshold widens by Σ_k |Φ_kj| u_k
    bp = D_ROWS + 4 * n
    for kk in range(n + 1):
        if on[T_UNIT + kk] <= 0.0:
            continue
        # the unit mass's residual M_u q̈ + C_u q̇ + G_u: its gravity enters as the friction
        momentum_residual(
            Tp[T_UNIT + kk],
            Tc[T_UNIT + kk],
            W[X_ZERO],
            Tg[T_UNIT + kk],
            W[X_ZERO],
            W[bp + (n + 1) + kk],
            W[bp + 2 * (n + 1) + kk],
            W[bp + kk],
            W[C_KO, 0],
            W[C_TC, 0],
            restart,
        )
    for j in range(n):
        widen = abs(W[bp + n, j]) * W[C_PAYLOAD, 0]
        if links:
            for kk in range(n):
                widen += abs(W[bp + kk, j]) * W[P_UNC, kk]
        W[D_THEFF, j] = W[D_THETA, j] + widen
    momentum_residual(
        Tp[T_MODEL],
        Tc[T_MODEL],
        W[D_TAUHAT],
        fric,
        dp,
        W[D_ACC],
        W[D_P0],
        W[D_RAW],
        W[C_KO, 0],
        W[C_TC, 0],
        restart,
    )
    for j in range(n):  # the estimated payload's share is the model's, not a fault's
        W[D_RHO, j] = W[D_RAW, j] - W[bp + n, j] * W[X_PAY, 0]
    if restart and tick > 0:
        for j in range(n):
            W[D_BASE, j] = 0.0
            W[D_RHOPREV, j] = 0.0
        I[DI_RESTART] = 0
        I[DI_QUIET] = max(I[DI_QUIET], tick + I[DI_REFRACTORY])
    if tick > 0:
        _review(W, I, diag, k, tick, q, v)
    _effectiveness(W, I, diag, tick, v, restart, eff, eff_sd)
    if tick > 0:
        _detect(W, I, diag, k, tick, q, v, S)
    for j in range(n):
        # what the controller expects its drive to deliver next: the L/R lag, the limit,
        # and a diagnosed actuator fault (so that the others' residuals stay consistent)
        lim = W[P_LIMIT, j]
        kind = diag[j, DG_TYPE] if _diagnosed(diag, j) else 0.0
        target = tau[j]
        if kind == F_LOSS_OF_EFFECTIVENESS:
            target = tau[j] * diag[j, DG_PARAM]
        elif kind == F_FREE_SWING:
            target = 0.0
        th = W[D_TAUHAT, j] + (target - W[D_TAUHAT, j]) * W[P_LAG, j]
        W[D_TAUHAT, j] = min(max(th, -lim), lim)
        # unclipped: a lost gain scales the command before the drive's limit does
        W[D_TAUH, j] += (tau[j] - W[D_TAUH, j]) * W[P_LAG, j]
        if kind == F_STUCK:
            W[D_TAUHAT, j] = diag[j, DG_PARAM]
        residual[j] = W[D_RHO, j] - W[D_BASE, j]


#: Default baseline time constants [s]: with the nominal masses the model's error is the
#: payload's (estimated) and friction's, slow; with the estimates it moves as they adapt.
#: Chosen on the fault benchmark (seed 0): 0.02 s with the nominal model absorbed a loss of
#: effectiveness's residual (3 % isolated), 0.5 s and 2 s isolated 69 % of all faults.
BASELINE_NOMINAL = 0.5
BASELINE_ESTIMATES = 0.02

#: Default detection threshold, as a fraction of each drive's torque limit, before noise.
THRESHOLD_FRACTION = 0.1
#: Standard deviations of the noise-driven residual added to it.
THRESHOLD_SIGMAS = 6.0


@njit(cache=True)
def _read_hook(clock, inp, state, params, out):
    """The ``read`` hook: :func:`_read` on the readings and last tick's speed estimate."""
    # fields as plain arrays ([:]): the tests are compiled once for every arm's n
    _read(clock.step, clock.tick, inp.y[:], inp.v[:], out.diagnosis[:], (state.W[:], state.I[:]))


@njit(cache=True)
def _update_hook(clock, inp, state, params, out):
    """The ``update`` hook: :func:`_update` on the conditioned measurements and the command
    sent; the residual and the diagnoses into ``out``."""
    s = state
    _update(
        clock.step, clock.tick, inp.q[:], inp.v[:], inp.q_ref[:], inp.tau_sent[:],
        inp.masses[:], inp.restart, inp.brake[:], out.diagnosis[:], out.residual[:], s.eff[:],
        s.eff_sd[:],
        (s.W[:], s.I[:], s.K[:], s.U[:], s.g[:], s.Rs[:], s.rs[:], s.P[:], s.arm[:], s.V9[:],
         s.H[:], s.Tp[:], s.Tc[:], s.Tg[:], s.on[:]),
    )  # fmt: skip


def residual_noise(nominal: Nominal, observer_gain: float, q: np.ndarray) -> np.ndarray:
    """σ_ρ,j: the standard deviation of the residual that the readings' noise alone makes, at
    angles ``q`` (with the nominal M) [N·m], (n,).

    Derived through the two filters it passes, not bounded: a reading y_k = q_k + e_k (e white,
    σ_e² = σ_q² + r²/12, the noise and the encoder's rounding to its resolution r) gives the
    speed estimate v̂ = (1 − α)/T_c · (1 − z⁻¹)/(1 − α z⁻¹) e (the difference quotient and the
    first-order filter, α = exp(−2π f_c T_c)); the discrete observer ρ_k = K_O (p_k − p_0 −
    Σ(… + ρ) T_c) passes the momentum's noise p = M v̂ as ρ = K_O (1 − z⁻¹)/(1 − β z⁻¹) p with
    β = 1 − K_O T_c. Independent across joints:

        σ_ρ,j² = (K_O (1 − α)/T_c)² ‖h‖² Σ_k M_jk² σ_e,k²,
        h = impulse response of (1 − z⁻¹)² / ((1 − α z⁻¹)(1 − β z⁻¹)).

    (The command's own noise reaches the plant and the observer's τ̂ alike, and cancels.)
    ``tests/test_detector.py`` checks it against the residual's measured spread.
    """
    from ftcontrol.dynamics.analytic import AnalyticDynamics
    from ftcontrol.dynamics.serial import SerialDynamics

    n = nominal.n
    tc = nominal.control_period
    if nominal.ideal_sensors:
        return np.zeros(n)
    sigma_e2 = nominal.noise_std**2 + nominal.encoder_resolution**2 / 12.0
    alpha = math.exp(-2.0 * math.pi * nominal.velocity_cutoff * tc)
    beta = 1.0 - observer_gain * tc
    # the impulse response, long enough for the slower pole to die out (1e-12 of its start)
    slow = max(alpha, abs(beta))
    steps = 8 if slow <= 0.0 else int(min(2e5, 8 + 28.0 / max(-math.log(slow), 1e-6)))
    x = np.zeros(steps)
    x[:3] = 1.0, -2.0, 1.0  # (1 − z⁻¹)²
    h = np.zeros(steps)
    u = np.zeros(steps)
    for k in range(steps):  # u = x / (1 − α z⁻¹), h = u / (1 − β z⁻¹)
        u[k] = x[k] + (alpha * u[k - 1] if k else 0.0)
        h[k] = u[k] + (beta * h[k - 1] if k else 0.0)
    gain2 = (observer_gain * (1.0 - alpha) / tc) ** 2 * float(h @ h)
    if nominal.params is not None:
        m0 = AnalyticDynamics(nominal.params).mass_matrix(q)
    else:
        assert nominal.chain is not None
        m0 = SerialDynamics(nominal.chain).mass_matrix(q)
    return np.sqrt(gain2 * ((m0**2) @ sigma_e2))


def noise_bound(nominal: Nominal, observer_gain: float, q: np.ndarray) -> np.ndarray:
    """The bound on σ_ρ,j the thresholds use: K_O Σ_k |M_jk| σ_v,k [N·m], (n,), σ_v the spread
    of the filtered difference quotient, σ_q √(2(1 − α)/(1 + α)) / T_c (white noise σ_q).

    A product of worst cases: 1.25–2.2× the spread :func:`residual_noise` derives (and
    ``tests/test_weak_faults.py`` measures) on the bundled arms. Kept in θ because the stall
    test's floor (0.3 θ) rests on it: with θ from the derived spread, an unmodelled 1.4 kg
    payload at the SCARA's tool (mass estimates at 0.2×, 0.5 ms period, 2e-5 rad of noise)
    lagged its plan at a reversal and was taken for a stall (see the closing note of issue 24).
    """
    from ftcontrol.dynamics.analytic import AnalyticDynamics
    from ftcontrol.dynamics.serial import SerialDynamics

    tc = nominal.control_period
    sigma_q = np.zeros(nominal.n) if nominal.ideal_sensors else nominal.noise_std
    alpha = math.exp(-2.0 * math.pi * nominal.velocity_cutoff * tc)
    sigma_v = sigma_q * math.sqrt(2.0 * (1.0 - alpha) / (1.0 + alpha)) / tc
    if nominal.params is not None:
        m0 = np.abs(AnalyticDynamics(nominal.params).mass_matrix(q))
    else:
        assert nominal.chain is not None
        m0 = np.abs(SerialDynamics(nominal.chain).mass_matrix(q))
    return observer_gain * (m0 @ sigma_v)


def default_thresholds(nominal: Nominal, observer_gain: float, q_start: np.ndarray) -> np.ndarray:
    """θ_j = 0.1 N τ_peak,j + 6 σ̄_ρ,j [N·m], (n,).

    The first term covers the model's own error: with the nominal masses and the payload
    estimated, the largest residual of the 50 fault-free runs of the fault benchmark (seed 0)
    was 0.47 of the thresholds with 0.15 here, i.e. 0.07 of the limit (0.15 → 0.1 raised the
    faults isolated within 50 ms from 69 to 72 % and 67 to 72 % with seeds 0 and 1, no
    fault-free alarm; 0.08 gave 73/74 % but more alarms after a fault). The second term covers
    the residual that encoder noise alone makes, by :func:`noise_bound` at the reference's
    start (the derived spread, :func:`residual_noise`, is what the effectiveness estimate's
    noise floor uses).
    """
    sigma = noise_bound(nominal, observer_gain, q_start)
    return THRESHOLD_FRACTION * nominal.torque_limit + THRESHOLD_SIGMAS * sigma


class Momentum(Detector):
    """The bundled detector: generalised-momentum residual, baseline, stall test, isolation
    (the module docstring)."""

    kind = "momentum"
    params: ClassVar[dict[str, Param]] = {
        "thresholds": Param(
            "vector", positive=True, doc="θ_j [N·m] (default: from the drives and the noise)"
        ),
        "threshold_fraction": Param("number", positive=True, doc="θ_j as a fraction of N τ_peak"),
        "observer_gain": Param("number", 50.0, positive=True, doc="K_O [1/s]"),
        "confirm": Param("integer", 2, minimum=1, doc="ticks above threshold to detect"),
        "window": Param("number", 0.01, positive=True, doc="isolation window [s]"),
        "jump_tolerance": Param("number", 1e-3, positive=True, doc="encoder step test [rad]"),
        "stop_speed": Param("number", 0.02, positive=True, doc="a stopped joint [rad/s]"),
        "stall_window": Param("number", 0.006, positive=True, doc="stall test window [s]"),
        "baseline_time": Param(
            "number",
            positive=True,
            doc='baseline time constant [s] (default: 0.5 with model = "nominal", 0.02 with '
            '"estimates", whose own error moves with the estimates)',
        ),
        "mass_uncertainty": Param(
            "vector",
            minimum=0.0,
            doc="u_k [kg]: link mass errors the thresholds allow for (default: none)",
        ),
        "payload_allowance": Param(
            "number",
            minimum=0.0,
            doc="an unmodelled point mass at the tool the thresholds allow for [kg] (default 0)",
        ),
        "payload_time": Param(
            "number",
            1.0,
            minimum=0.0,
            doc="memory of the estimate of an unmodelled payload at the tool, fitted to the "
            "residual while it is healthy [s] (0: no estimate)",
        ),
        "model": Param(
            "string",
            "nominal",
            choices=("nominal", "estimates"),
            doc="masses of the residual's model: the data sheet's, or the controller's φ̂",
        ),
        "lock_moved": Param(
            "number", 1e-3, positive=True, doc="a locked joint moving this far is not [rad]"
        ),
        "effectiveness_time": Param(
            "number",
            0.05,
            minimum=0.0,
            doc="memory of each drive's effectiveness estimate [s] (0: no estimate)",
        ),
        "effectiveness_z": Param(
            "number",
            4.0,
            positive=True,
            doc="standard deviations of k̂ below 1 that detect a loss of effectiveness",
        ),
        "effectiveness_below": Param(
            "number",
            0.8,
            positive=True,
            doc="k̂ below this detects a loss of effectiveness (with effectiveness_z)",
        ),
    }

    @classmethod
    def check(cls, params: dict[str, Any], ctx: CheckContext, where: str) -> None:
        if params["thresholds"] is not None and params["threshold_fraction"] is not None:
            raise ConfigError(f"{where}: give thresholds or threshold_fraction, not both")
        if params["window"] < ctx.control_period:
            raise ConfigError(
                f"{where}.window = {params['window']} s is shorter than one control period "
                f"({ctx.control_period} s)"
            )
        if not 0.0 < params["effectiveness_below"] < 1.0:
            raise ConfigError(
                f"{where}.effectiveness_below = {params['effectiveness_below']} must lie in "
                "(0, 1): a drive's effectiveness k̂ below it detects a loss"
            )
        frac = params["threshold_fraction"]
        if frac is not None and not np.all(np.isfinite(frac * ctx.rated_torque_limit)):
            raise ConfigError(
                f"{where}: a drive has no torque limit, so threshold_fraction cannot apply; give "
                f"{where}.thresholds [N·m]"
            )

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        n = nominal.n
        tc = nominal.control_period
        p = nominal.params
        if params["thresholds"] is not None:
            theta = np.asarray(params["thresholds"], dtype=float)
        elif params["threshold_fraction"] is not None:
            theta = params["threshold_fraction"] * nominal.rated_torque_limit  # checked finite
        else:
            theta = default_thresholds(nominal, params["observer_gain"], nominal.q_start)
        self.thresholds = theta
        W = np.zeros((D_ROWS + 4 * n + 3 * (n + 1), n))
        chain = nominal.chain
        W[P_ARM], W[P_DAMP], W[P_FC] = nominal.drive_terms()
        if p is not None:
            W[P_L], W[P_LC], W[P_IPM] = p.length, p.com, p.izz_per_mass
        else:
            W[C_SERIAL] = 1.0
        W[P_LIMIT] = nominal.torque_limit
        tau_e = np.maximum(nominal.drive_time_constant, 1e-12)
        W[P_LAG] = 1.0 - np.exp(-tc / tau_e)
        W[C_TC] = tc
        W[C_KO] = params["observer_gain"]
        W[C_JUMP] = params["jump_tolerance"]
        W[C_VSTOP] = params["stop_speed"]
        base = params["baseline_time"]
        if base is None:
            base = BASELINE_NOMINAL if params["model"] == "nominal" else BASELINE_ESTIMATES
        W[C_BASE] = min(1.0, tc / base)
        W[D_THETA] = theta
        W[D_THEFF] = theta
        unc = params["mass_uncertainty"]
        W[P_UNC] = np.zeros(n) if unc is None else unc
        payload = params["payload_allowance"]
        W[C_PAYLOAD] = 0.0 if payload is None else payload
        tp = params["payload_time"]
        W[C_PLAMBDA] = math.exp(-tc / tp) if tp > 0.0 else 0.0
        if p is not None:
            W[P_LCT] = p.com
            W[P_LCT, n - 1] = p.length[-1]
        res = nominal.encoder_resolution
        W[D_STOP] = np.maximum.reduce([4.0 * res, 6.0 * nominal.noise_std, np.full(n, 1e-6)])
        W[P_MASS] = nominal.masses()
        W[C_NOMINAL] = 1.0 if params["model"] == "nominal" else 0.0
        W[C_MOVED] = np.maximum(params["lock_moved"], 10.0 * W[D_STOP])
        W[P_SIGMA] = residual_noise(nominal, params["observer_gain"], nominal.q_start)
        te = params["effectiveness_time"]
        W[C_ELAMBDA] = math.exp(-tc / te) if te > 0.0 else 0.0
        g = params["observer_gain"] * tc
        W[C_EINFL] = max(1.0, (2.0 - g) / g)
        W[C_EZ] = params["effectiveness_z"]
        W[C_EBELOW] = params["effectiveness_below"]
        # an unmodelled payload's inertia reads as a lost gain too (τ = M q̈ with a larger M)
        # until the payload's estimate has caught it: after its memory (SCARA, +1.4 kg at the
        # tool, 0.5 ms period: a false loss at 0.65 s before this)
        W[C_EARM] = tp if tp > 0.0 else 0.0
        I = np.zeros(DI_HEADER + DB_BLOCKS * n, dtype=np.int64)
        I[DI_DECIM] = round(tc / nominal.timestep)
        I[DI_CONFIRM] = params["confirm"]
        I[DI_WINDOW] = max(1, round(params["window"] / tc))
        I[DI_STALL] = min(H_ROWS, max(2, round(params["stall_window"] / tc)))
        I[DI_REFRACTORY] = max(1, round(2.5 / params["observer_gain"] / tc))
        I[DI_OPEN] = -1
        I[DI_HEADER + DB_JUMP * n : DI_HEADER + (DB_JUMP + 1) * n] = -1
        I[DI_HEADER + DB_BRAKED * n : DI_HEADER + (DB_BRAKED + 1) * n] = -1
        # the plant holds a brake brake_delay after its command, which this block sees a tick
        # after it was given: the ticks before are the drive's alone
        I[DI_BRAKE_TICKS] = max(0, math.floor(nominal.brake_delay / tc + 1e-9) - 1)
        # the model's arrays (S_*): the unit masses' parameter sets are constant, set here
        P = np.zeros((n + 3, n, 10))
        arm = np.zeros((n + 3, n))
        arm[T_MODEL] = W[P_ARM]
        if chain is not None:
            U = chain.unit_params
            for k in range(n):
                P[T_UNIT + k, k] = U[k]
            t = chain.tool
            P[T_UNIT + n, n - 1] = (
                [1.0, *t, t[1] ** 2 + t[2] ** 2, -t[0] * t[1], t[0] ** 2 + t[2] ** 2,
                 -t[0] * t[2], -t[1] * t[2], t[0] ** 2 + t[1] ** 2]
            )  # fmt: skip  # a unit point mass at the tool, about the last link's origin
            model = (chain.K.copy(), U, chain.gravity.copy())
        else:
            model = (np.zeros((n, 17)), np.zeros((n, 10)), np.zeros(3))
        scratch = (
            np.zeros((n, 3, 3)),
            np.zeros((n, 3)),
            P,
            arm,
            np.zeros((n, 9)),
            np.zeros((n + 3, 10)),
            np.zeros((n + 3, n)),
            np.zeros((n + 3, n)),
            np.zeros((n + 3, n)),
            np.zeros(n + 3),
        )
        self._state = (W, I, *model, *scratch)

    read = staticmethod(_read_hook)
    update = staticmethod(_update_hook)
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "read": ("y", "v"),
        "update": ("q", "v", "q_ref", "tau_sent", "masses", "restart", "brake"),
    }
    state: ClassVar[dict[str, Field]] = {
        "W": Field(
            (f"{D_ROWS} + 7 * n + 3", "n"),
            "mixed",
            "rows D_*, P_*, C_*, X_*, then M, Vm and the isolation's scratch",
        ),
        "I": Field((f"{DI_HEADER} + {DB_BLOCKS} * n",), "–", "entries DI_*, blocks DB_*", "int64"),
        "K": Field(("n", 17), "mixed", "the nominal chain's kinematics"),
        "U": Field(("n", 10), "mixed", "its parameters per unit mass"),
        "g": Field((3,), "m/s²", "gravity"),
        "Rs": Field(("n", 3, 3), "–", "each joint's rotation (scratch)"),
        "rs": Field(("n", 3), "m", "each joint's offset (scratch)"),
        "P": Field(("n + 3", "n", 10), "mixed", "the parameter sets of the rows T_*"),
        "arm": Field(("n + 3", "n"), "kg·m²", "their armatures"),
        "V9": Field(("n", 9), "mixed", "scratch"),
        "H": Field(("n + 3", 10), "mixed", "scratch"),
        "Tp": Field(("n + 3", "n"), "N·m·s", "the terms p = M q̇ of the rows T_*"),
        "Tc": Field(("n + 3", "n"), "N·m", "Cᵀ q̇"),
        "Tg": Field(("n + 3", "n"), "N·m", "G"),
        "on": Field(("n + 3",), "–", "which rows are computed"),
        # (state, not outputs: they moved here while a crash of processes that ran arms of
        # different n in turn was blamed on outputs; its cause was Numba's naming of records,
        # see ftcontrol/_records.py)
        "eff": Field(("n",), "–", "k̂: each drive's effectiveness, estimated", init=1.0),
        "eff_sd": Field(("n",), "–", "its standard deviation σ_k", init=1.0),
    }

    def setup(self, params: Any, state: Any) -> None:
        for name, a in zip(list(self.state)[: len(self._state)], self._state, strict=True):
            state[name] = a


#: The bundled detectors, by the name a scenario uses.
BUNDLED: dict[str, type[Detector]] = {Momentum.kind: Momentum}
