"""Fault detection and isolation on the controller's side, in Numba.

The controller sees its encoders, its own commands and its model (M, Vm, F with the current
mass estimates φ̂, and the drives' limits and L/R lag from the MJCF). From these alone:

**Detection, 1: a generalised-momentum residual** (De Luca's observer). With p = M(q) q̇ and
ṗ = τ + Vmᵀ(q, q̇) q̇ − G − F(q̇) (since Ṁ = Vm + Vmᵀ),

    ρ(t) = K_O [ p(t) − p(0) − ∫₀ᵗ (τ̂ + Vmᵀ q̇ − G − F(q̇) + ρ) dt ],

a first-order filtered estimate of the torque that acts on each joint but that the controller
did not expect: ρ̇ = K_O (τ_ext − ρ). τ̂ is the torque the controller expects its drive to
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

Joint j is *detected* when either holds for ``confirm`` consecutive control ticks.

Detection is global: it opens an isolation window of ``window`` seconds, during which no other
detection starts (one fault at a time); after a diagnosis the detector stays quiet for 2.5/K_O
while the observer settles, and it models the diagnosed fault from then on (a stuck, weak or
lost actuator's torque), so that the other joints' residuals stay consistent.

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
* a wrong speed with a bit-identical reading through the window is ``encoder_frozen`` (then
  every residual is built on that reading and detection stops);
* a torque on a joint whose speed is near zero at the end of the window is a ``lock``;
* otherwise :func:`classify_actuator`: the torque the joint got, τ_est = τ̂ + d (d undoing the
  observer's lag), against the torque the controller expected, τ̂: ``free_swing`` (it got almost
  none), ``stuck`` (a constant torque), ``loss_of_effectiveness`` (a fraction k), ``unknown``.

All state lives in rows of the kernel's per-joint array ``W`` and entries of ``I`` (see
:mod:`ftcontrol.control.kernel` for the layout).
"""

from __future__ import annotations

from numba import njit

# fault type codes, shared by the plant (injection) and the diagnosis
(
    F_NONE,
    F_LOCK,
    F_FREE_SWING,
    F_LOSS_OF_EFFECTIVENESS,
    F_STUCK,
    F_ENCODER_BIAS,
    F_ENCODER_FROZEN,
    F_UNKNOWN,
) = range(8)
#: Names of the fault types, by code (as written in scenario files and metrics).
FAULT_NAMES = (
    "none",
    "lock",
    "free_swing",
    "loss_of_effectiveness",
    "stuck",
    "encoder_bias",
    "encoder_frozen",
    "unknown",
)

# FDI state of a joint (I entries): watched, or diagnosed (then left alone)
ST_IDLE, ST_DIAGNOSED = range(2)

# thresholds of the isolation rules
#: |k| below this: the drive delivers (almost) none of its command.
K_NONE = 0.2
#: k above this: no loss of effectiveness worth reporting.
K_HEALTHY = 0.9


@njit(cache=True)
def regression(n_s, s_x, s_xx, s_y, s_xy):
    """Least-squares line y = k x + c from the sums (n, Σx, Σx², Σy, Σxy); (k, c)."""
    den = n_s * s_xx - s_x * s_x
    if n_s < 2.0 or abs(den) < 1e-12 * max(1.0, n_s * s_xx):
        c = s_y / n_s if n_s > 0 else 0.0
        return 0.0, c
    k = (n_s * s_xy - s_x * s_y) / den
    return k, (s_y - k * s_x) / n_s


@njit(cache=True)
def classify_actuator(stopped, n_s, s_x, s_xx, s_y, s_xy, theta):
    """Type and parameter of a fault on joint j's actuator, from the window's evidence.

    x = τ̂ (the torque the controller expected to apply), y = τ̂ + d (the torque the joint got,
    d the lag-corrected residual), summed over the window.

    Args:
        stopped: The joint's speed estimate at the end of the window is near zero.
        n_s, s_x, s_xx, s_y, s_xy: n, Σx, Σx², Σy, Σxy [–, N·m, N²·m², N·m, N²·m²].
        theta: The joint's threshold [N·m].

    Returns:
        (code, parameter): the parameter is k for a loss of effectiveness, the stuck torque
        [N·m] for stuck, else 0.

    Rules: a stopped joint is locked; a joint that got almost none of its torque (|ȳ| below
    0.2 |x̄| and below θ) swings freely; otherwise the line y = k x + c decides (k ≈ 0: stuck at
    c; 0 < k < 0.9: loss of effectiveness k) when x varied over the window (std > 0.1 θ), and
    the ratio ȳ/x̄ when it did not (a saturated command: a stuck torque and a lost gain then
    look alike, and a ratio in (0, 0.9) is read as a loss of effectiveness).
    """
    if stopped:
        return F_LOCK, 0.0
    xbar = s_x / n_s
    ybar = s_y / n_s
    if abs(ybar) < 0.2 * abs(xbar) and abs(ybar) < theta:
        return F_FREE_SWING, 0.0
    var_x = max(s_xx / n_s - xbar * xbar, 0.0)
    if var_x > (0.1 * theta) ** 2:
        k, _ = regression(n_s, s_x, s_xx, s_y, s_xy)
        if abs(k) < K_NONE:
            return F_STUCK, ybar
        if k < K_HEALTHY:
            return F_LOSS_OF_EFFECTIVENESS, k
        return F_UNKNOWN, k
    ratio = ybar / xbar if xbar != 0.0 else 0.0
    if 0.0 < ratio < K_HEALTHY:
        return F_LOSS_OF_EFFECTIVENESS, ratio
    return F_STUCK, ybar


@njit(cache=True)
def momentum_residual(M, V, q, v, tau_hat, friction, dp, acc, p0, rho, k_o, tc, first):
    """One tick of the momentum observer, in place.

    Args:
        M, V: M(q) and Vm(q, q̇) of the controller's model, (n, n).
        q, v: Measured angles and estimated speeds, (n,).
        tau_hat: Expected applied torque over the last tick [N·m], (n,).
        friction: F(q̇) the controller assumes [N·m], (n,).
        dp: Change of the model momentum M(φ̂) q̇ due to the estimates changing since the last
            tick, M(Δφ̂) q̇ [N·m·s], (n,): no torque caused it, so it is not a residual.
        acc: Integral of ṗ̂ so far (updated), (n,).
        p0: Momentum at the first tick (written when ``first``), (n,).
        rho: Residual (updated) [N·m], (n,).
        k_o: Observer gain K_O [1/s]; tc: control period [s]; first: initial tick.
    """
    n = q.shape[0]
    for i in range(n):
        p = 0.0
        for j in range(n):
            p += M[i, j] * v[j]
        if first:
            p0[i] = p
            acc[i] = 0.0
            rho[i] = 0.0
            continue
        vt = 0.0  # (Vmᵀ q̇)_i
        for j in range(n):
            vt += V[j, i] * v[j]
        acc[i] += (tau_hat[i] + vt - friction[i] + rho[i]) * tc + dp[i]
        rho[i] = k_o * (p - p0[i] - acc[i])
