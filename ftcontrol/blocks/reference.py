"""The reference: the desired joint trajectory, which the supervisor may replace.

Before any reconfiguration the reference is the scenario's joint trajectory, tabulated at every
physics step. After the supervisor switches it (:func:`add_lock`, :func:`remove_lock`,
:func:`safe_stop`), it is recomputed at every control tick around the locked joints, along
the same Cartesian path (the task): by the closed form of eq. 50-63 for joint 2 of a 3R arm
alone, by second-order CLIK on the reduced Jacobian (:mod:`ftcontrol.blocks.reconfigure`), or
brought to rest (a safe stop); once no joint is locked any more, CLIK on the whole arm brings
it back to the table along the path. It uses the nominal link lengths only.

On a spatial arm (any serial chain, :mod:`ftcontrol.dynamics.serial`) the task is the tool
point's 3D position (or, with ``reference.task = "pose"``, its 6D pose: the tool point and
the last link's orientation), and the reference after a lock is CLIK on the reduced Jacobian
with the table's joint trajectory in the null space (the spare joints of a redundant arm stay
near the planned motion, inside their ranges); the target counts as reachable while that
CLIK's task error stays within ``reach_margin`` (and the orientation's within
``orientation_margin``).

State (float64): ``ref_f`` rows ``RF_*`` (one column per joint; scalar settings repeated in
every column), ``ref_i`` entries ``RI_*`` (int64), and the table at every physics step: q_d,
q̇_d, q̈_d (n each), x_d, ẋ_d, ẍ_d (2 each on a planar arm, 3 on a spatial one), and on a
spatial arm the last link's orientation R_d (9), ω_d, ω̇_d (3 each): (T, 3n + 6) planar,
(T, 3n + 24) spatial.
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.arm import Arm, load_arm
from ftcontrol.blocks.protocol import Field, Nominal, Reference
from ftcontrol.blocks.reconfigure import (
    blend,
    clik_step,
    closed_form_lock2,
    project_annulus,
    solve_spd,
    spatial_clik_step,
)
from ftcontrol.dynamics.serial import SerialChain, tool_pose
from ftcontrol.errors import ConfigError
from ftcontrol.reach import reach_margin, reduced_annulus
from ftcontrol.trajectory import QuinticSpline, Sinusoids, Trajectory, minimum_jerk

(
    RF_Q,  # the reference tracked [rad]
    RF_QD,  # [rad/s]
    RF_QDD,  # [rad/s²]
    RF_D0,  # blend offset at the switch [rad]
    RF_V0,  # blend offset rate at the switch [rad/s]
    RF_L,  # nominal link length [m]
    RF_LOCKED,  # the angle a locked joint is held at [rad] (its column)
    RF_MASK,  # 1.0: the joint is locked (the reference holds it), else 0.0
    RF_HOLD,  # safe stop: the angle the joint comes to rest at [rad]
    RF_TC,  # control period [s]
    RF_BLEND,  # blend time [s]
    RF_IKKP,  # CLIK K_p [1/s²]
    RF_IKKD,  # CLIK K_d [1/s]
    RF_IKDAMP,  # CLIK damping λ [m]
    RF_MARGIN,  # distance kept inside the reduced arm's reach [m]
    RF_STOPT,  # safe stop: the halt's duration [s] (set when it starts)
    RF_SPATIAL,  # 1.0: a spatial arm (the serial chain's kinematics below), else planar
    RF_TASKERR,  # the CLIK's task error of the last tick [m] (a spatial arm's reachability)
    RF_VMAX,  # the drives' no-load speed [rad/s] (a spatial CLIK's speed cap)
    RF_LO,  # the joint's range [rad]
    RF_HI,
    RF_PKP,  # column 0: the spatial CLIK's posture gains while a joint is held [1/s², 1/s]
    RF_PKD,
    RF_POSE,  # column 0: 1.0 the spatial task is the 6D pose, 0.0 the tool point
    RF_ROTERR,  # column 0: the pose task's orientation error of the last tick [rad]
    RF_ROTMARGIN,  # column 0: the orientation error beyond which the pose is unreachable [rad]
    RF_TOOL,  # RF_TOOL … RF_TOOL + 2, column 0: the tool point in the last link's frame [m]
) = range(27)
RF_K = RF_TOOL + 3  # RF_K … RF_K + 16: the chain's kinematics K transposed (17 rows)
RF_P = RF_K + 17  # RF_P … RF_P + 9: the nominal chain's parameters P transposed (10 rows)
RF_G = RF_P + 10  # RF_G … RF_G + 2, column 0: the gravity [m/s²]
RF_TAUMAX = RF_G + 3  # the drives' torque limits [N·m] (inf: none)
RF_ROWS = RF_TAUMAX + 1
(
    RI_MODE,  # MODE_*: what the reference follows
    RI_TICK,  # tick of the last switch
    RI_METHOD,  # requested: 0 closed form where it applies, 1 Jacobian
    RI_SIGMA,  # elbow branch of the closed form (±1)
    RI_NLOCKED,  # joints locked
    RI_REACH,  # 1: this tick's target is reachable by the arm with its locked joints
    RI_ROWS,
) = range(7)
#: Reference modes: the table (with a decaying blend offset after a return to it), the closed
#: form of eq. 50-63, CLIK on the reduced Jacobian, a safe stop (a halt to rest), and the
#: return to the table once no joint is locked any more (CLIK on the whole arm, the table's
#: joint trajectory followed in the task's null space, until the two meet).
MODE_TABLE, MODE_CLOSED_FORM, MODE_CLIK, MODE_STOP, MODE_RETURN = range(5)
MODE_NAMES = (
    "table",
    "closed form, eq. 50-63",
    "Jacobian (CLIK)",
    "safe stop",
    "return to the table (CLIK, posture in the null space)",
)
#: The return meets the table when the reference is this close to it [rad], [rad/s].
RETURN_Q_TOL = 1e-3
RETURN_QD_TOL = 1e-2
#: ... or, at the latest, after this many blend times (then blended as before).
RETURN_LIMIT = 20.0
#: The posture's natural frequency in the return [rad/s] (critically damped). Measured on a
#: joint-2 lock released after 0.3 s (tests/test_faults.py): 3, 5, 7, 20 rad/s gave a steady RMS
#: of 2.1, 2.1, 1.6, 6 mm (joint 1 saturated 0, 0, 5 %, more); the joint-space blend it
#: replaces, 8.3 mm.
RETURN_W = 5.0
#: A spatial arm's CLIK settles after a switch within SPATIAL_SETTLE / √K_p [s] (about 8 time
#: constants of the critically damped task error: 0.27 s with the default K_p = 900 /s²);
#: its task error counts against reachability only after that. Measured on the 7-DOF arm's
#: joint-4 lock at 1 s: 11 mm at 30 ms, 3.8 mm at 0.1 s, 0.27 mm at 0.3 s.
SPATIAL_SETTLE = 8.0
#: The posture's natural frequency [rad/s] in a spatial arm's null space while a joint is
#: held: the spare joints follow the table's joint trajectory loosely (the locked joint is not
#: where the table has it, so the posture cannot be met exactly).
HOLD_W = 1.0
#: A safe stop comes to rest this far inside a limited joint's range [rad].
STOP_MARGIN = 0.05
#: The path the reference looks ahead along after a lock: this many samples of the task's
#: target, uniform in time over the run (a 5 s run: one every 4.9 ms). Columns: the time [s],
#: the tool point x_d [m] (3; a planar arm's third is 0), the orientation R_d (9, row-major;
#: zeros on a planar arm), then the planned joint angles q_d [rad] (n).
PATH_SAMPLES = 1024
PATH_COLS = 13  # (+ n)
#: A spatial arm's look-ahead: damped least-squares iterations on the free joints per path
#: sample, warm-started from the previous sample's solution (the arm's state at the switch for
#: the first), kept within the joint ranges, each step at most AHEAD_STEP [rad]; a sample not
#: reached within AHEAD_ITERS gets up to AHEAD_RETRY more (while its error still falls by
#: 1 µm an iteration) before it counts as out of reach.
AHEAD_ITERS = 12
#: A stretch of the path in reach for less than this [s] is not waited for (on a 2R arm with a
#: lock the path only crosses the one circle the tool can still sweep).
REJOIN_MIN_S = 0.2
AHEAD_RETRY = 60
AHEAD_DAMPING = 1e-3  # [m]
AHEAD_STEP = 0.3


def path_samples(table: np.ndarray, n: int, dt: float, spatial: bool) -> np.ndarray:
    """The look-ahead path (:data:`PATH_SAMPLES`, :data:`PATH_COLS` + n) from the task table
    (T, 3n + 6) planar or (T, 3n + 24) spatial, sampled at the physics step dt [s]."""
    steps = table.shape[0]
    k = np.unique(np.round(np.linspace(0, steps - 1, PATH_SAMPLES)).astype(int))
    k = np.concatenate([k, np.full(PATH_SAMPLES - len(k), k[-1])])  # a short run: repeat the end
    out = np.zeros((PATH_SAMPLES, PATH_COLS + n))
    out[:, 0] = k * dt
    out[:, PATH_COLS:] = table[k, :n]
    dims = 3 if spatial else 2
    out[:, 1 : 1 + dims] = table[k, 3 * n : 3 * n + dims]
    if spatial:
        out[:, 4:13] = table[k, 3 * n + 9 : 3 * n + 18]
    return out


@njit(cache=True)
def path_index(path, t):
    """The first look-ahead sample at or after time t [s] (the last one past the end)."""
    K = path.shape[0]
    span = path[K - 1, 0] - path[0, 0]
    if K < 2 or span <= 0.0:
        return K - 1
    k = math.ceil((t - path[0, 0]) * (K - 1) / span - 1e-9)
    return min(max(k, 0), K - 1)


@njit(cache=True)
def _ahead_solve(ref_f, K, tool, row, qs):
    """Damped least squares on the free joints from ``qs`` [rad] (n,) (updated in place) to
    the look-ahead sample ``row``: whether it ends within the reach margins."""
    n = ref_f.shape[1]
    pose = ref_f[RF_POSE, 0] > 0.5
    m = 6 if pose else 3
    lam2 = AHEAD_DAMPING**2
    zero = np.zeros(n)
    x = np.empty(3)
    R = np.empty((3, 3))
    J = np.empty((6, n))
    a6 = np.empty(6)
    e = np.zeros(6)
    A = np.empty((6, 6))
    y = np.empty(6)
    perr = rerr = 0.0
    prev = math.inf
    last = AHEAD_ITERS + AHEAD_RETRY
    for it in range(last + 1):
        tool_pose(K, tool, qs, zero, x, R, J, a6)
        perr = 0.0
        for i in range(3):
            e[i] = row[1 + i] - x[i]
            perr += e[i] * e[i]
        perr = math.sqrt(perr)
        rerr = 0.0
        if pose:  # e_o = ½ Σ_c R[:, c] × R_d[:, c]
            e[3] = e[4] = e[5] = 0.0
            for c in range(3):
                a0, a1, a2 = R[0, c], R[1, c], R[2, c]
                b0, b1, b2 = row[4 + c], row[7 + c], row[10 + c]
                e[3] += 0.5 * (a1 * b2 - a2 * b1)
                e[4] += 0.5 * (a2 * b0 - a0 * b2)
                e[5] += 0.5 * (a0 * b1 - a1 * b0)
            rerr = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
        near = perr <= ref_f[RF_MARGIN, 0] and (not pose or rerr <= ref_f[RF_ROTMARGIN, 0])
        if it == last or (perr < 1e-5 and rerr < 1e-5) or (it >= AHEAD_ITERS and near):
            return near
        if it > AHEAD_ITERS and perr + rerr > prev - 1e-6:  # stalled [m + rad]
            return near
        prev = perr + rerr
        # Δq = J_fᵀ (J_f J_fᵀ + λ² I)⁻¹ e on the free joints, each step capped
        for r in range(m):
            for c in range(m):
                acc = lam2 if r == c else 0.0
                for j in range(n):
                    if ref_f[RF_MASK, j] < 0.5:
                        acc += J[r, j] * J[c, j]
                A[r, c] = acc
        solve_spd(A[:m, :m], e[:m], y[:m])
        for j in range(n):
            if ref_f[RF_MASK, j] > 0.5:
                continue
            dq = 0.0
            for r in range(m):
                dq += J[r, j] * y[r]
            dq = min(max(dq, -AHEAD_STEP), AHEAD_STEP)
            qs[j] = min(max(qs[j] + dq, ref_f[RF_LO, j]), ref_f[RF_HI, j])
    return False


@njit(cache=True)
def _spatial_reaches(ref_f, path, q, ok):
    """A spatial arm's look-ahead: ok[k] = 1 where the tool point (and with the pose task the
    orientation) of path sample k is reached by the free joints, within the reach margins;
    ok[k] ≥ 0 marks the samples to judge, in order. Warm-started from ``q`` [rad] (n,), then
    from sample to sample; a sample missed from there is tried again from its planned angles
    (the locked joints where they are held), the branch the CLIK's posture pulls towards."""
    n = ref_f.shape[1]
    K = np.ascontiguousarray(ref_f[RF_K : RF_K + 17].T)
    tool = np.ascontiguousarray(ref_f[RF_TOOL : RF_TOOL + 3, 0])
    qs = q.copy()
    for j in range(n):
        if ref_f[RF_MASK, j] > 0.5:
            qs[j] = ref_f[RF_LOCKED, j]
    planned = np.empty(n)
    for k in range(path.shape[0]):
        if ok[k] < 0:
            continue
        good = _ahead_solve(ref_f, K, tool, path[k], qs)
        if not good:
            for j in range(n):
                locked = ref_f[RF_MASK, j] > 0.5
                planned[j] = ref_f[RF_LOCKED, j] if locked else path[k, PATH_COLS + j]
            good = _ahead_solve(ref_f, K, tool, path[k], planned)
            if good:
                qs[:] = planned
        ok[k] = 1 if good else 0


@njit(cache=True)
def look_ahead(ref_f, path, ahead, q, t):
    """Judge the rest of the path for the arm with its locked joints, from time t [s] on:
    ``ahead[k]`` the first sample ≥ k it reaches (−1: none later; samples before t: −1), on
    a stretch that stays in reach for :data:`REJOIN_MIN_S` at least.
    Planar arms by their geometry (:func:`planar_reach`, anywhere in reach: the margin kept
    inside is the tracking's, not a reason to stop), spatial ones by damped least squares
    from the arm's angles ``q`` [rad] (n,) (:func:`_spatial_reaches`)."""
    K = path.shape[0]
    k0 = path_index(path, t)
    for k in range(K):
        ahead[k] = -1 if k < k0 else 0
    if ref_f[RF_SPATIAL, 0] > 0.5:
        _spatial_reaches(ref_f, path, q, ahead)
    else:
        for k in range(k0, K):
            ahead[k] = 1 if planar_reach(ref_f, path[k, 1:3], 0.0) else 0
    a = -1
    for k in range(k0, K + 1):  # drop the stretches in reach too short to rejoin
        inside = k < K and ahead[k] == 1
        if inside and a < 0:
            a = k
        elif not inside and a >= 0:
            if path[k - 1, 0] - path[a, 0] < REJOIN_MIN_S:
                for i in range(a, k):
                    ahead[i] = 0
            a = -1
    nxt = -1
    for k in range(K - 1, k0 - 1, -1):
        if ahead[k] == 1:
            nxt = k
        ahead[k] = nxt


def build_trajectory(kind: str, spec: dict, arm: Arm | None = None) -> Trajectory:
    """The trajectory object of a validated ``[trajectory]`` table (its kind and keys).

    ``fault_tolerant_redundancy`` needs the arm (it searches the arm's redundancy).
    """
    s = spec
    if kind == "fault_tolerant_redundancy":
        if arm is None:
            raise ConfigError("a fault_tolerant_redundancy trajectory needs the arm")
        return _lock_tolerant(json.dumps(s, sort_keys=True), str(arm.path))
    if kind == "quintic":
        return QuinticSpline(np.array(s["times"]), np.array(s["waypoints"]), s["via_velocity"])
    if kind == "minimum_jerk":
        return minimum_jerk(np.array(s["start"]), np.array(s["goal"]), s["duration"], s["t0"])
    return Sinusoids(
        np.array(s["center"]),
        np.array(s["amplitudes"]),
        np.array(s["frequencies"]),
        np.array(s["phases"]),
        s["ramp"],
        s["length"],
    )


@functools.lru_cache(maxsize=32)
def _lock_tolerant(spec_json: str, arm_path: str) -> Trajectory:
    """Build (once per process) the lock-tolerant resolution of a base trajectory."""
    from ftcontrol.redundancy import LockTolerantTrajectory

    spec = json.loads(spec_json)
    base = build_trajectory(spec["base"]["kind"], spec["base"]["spec"])
    arm = load_arm(arm_path)
    return LockTolerantTrajectory(
        base,
        arm.params.length,
        arm.model.jnt_range,
        knots=spec["knots"],
        margin=spec["margin"],
        seed=spec["seed"],
    )


def reference_state(
    length: np.ndarray,
    control_period: float,
    *,
    method: str,
    blend_time: float,
    ik_gains: tuple[float, float],
    ik_damping: float,
    reach_margin: float,
    chain: SerialChain | None = None,
    vmax: np.ndarray | None = None,
    ranges: np.ndarray | None = None,
    task: str = "position",
    orientation_margin: float = 0.005,
    torque_limit: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(ref_f, ref_i)`` of a reference that follows its table.

    Args:
        length: The planar arm's link lengths [m] (n,) (zeros with ``chain``).
        chain: A spatial arm's nominal serial chain (None: a planar arm).
        vmax: The drives' no-load speeds [rad/s] (n,) (a spatial arm; default: no cap).
        ranges: The joint ranges [rad] (n, 2) (a spatial arm; default: none).
        task: A spatial arm's task, ``position`` or ``pose`` (the table then carries the
            orientation columns); orientation_margin: the pose's reachability margin [rad].
        torque_limit: The drives' joint torque limits [N·m] (n,) (a spatial arm: the CLIK
            unloads a joint near its limit; default: none).
    """
    n = len(length)
    ref_f = np.zeros((RF_ROWS, n))
    if chain is not None:
        ref_f[RF_SPATIAL] = 1.0
        ref_f[RF_TOOL : RF_TOOL + 3, 0] = chain.tool
        ref_f[RF_K : RF_K + 17] = chain.K.T
        ref_f[RF_P : RF_P + 10] = chain.P.T
        ref_f[RF_G : RF_G + 3, 0] = chain.gravity
        ref_f[RF_TAUMAX] = np.inf if torque_limit is None else torque_limit
        ref_f[RF_VMAX] = np.inf if vmax is None else vmax
        ref_f[RF_LO] = -np.inf if ranges is None else ranges[:, 0]
        ref_f[RF_HI] = np.inf if ranges is None else ranges[:, 1]
        ref_f[RF_PKP], ref_f[RF_PKD] = HOLD_W * HOLD_W, 2.0 * HOLD_W
        ref_f[RF_POSE] = 1.0 if task == "pose" else 0.0
        ref_f[RF_ROTMARGIN] = orientation_margin
    ref_f[RF_L] = length
    ref_f[RF_TC] = control_period
    ref_f[RF_BLEND] = blend_time
    ref_f[RF_IKKP], ref_f[RF_IKKD] = ik_gains
    ref_f[RF_IKDAMP] = ik_damping
    ref_f[RF_MARGIN] = reach_margin
    ref_i = np.zeros(RI_ROWS, dtype=np.int64)
    ref_i[RI_MODE] = MODE_TABLE
    ref_i[RI_TICK] = -(10**9)  # no blend offset pending
    ref_i[RI_SIGMA] = 1
    ref_i[RI_METHOD] = 0 if method == "auto" else 1
    ref_i[RI_REACH] = 1
    return ref_f, ref_i


@njit(cache=True)
def reachable(ref_f, xd):
    """Whether the arm with its locked joints (``RF_MASK``, at ``RF_LOCKED``) reaches the
    target x_d = xd[0:2] [m] of a planar 2R or 3R arm, with the margin ``RF_MARGIN``.

    * no joint locked: yes;
    * a 3R arm with one joint locked: inside the reduced annulus by the margin
      (:func:`ftcontrol.reach.reach_margin`);
    * one free joint (a 2R arm with a lock, a 3R arm with two): the tool turns about that
      joint's axis on a circle: within the margin of it;
    * no free joint: no.

    Arms of other sizes have no geometry here: yes.
    """
    if ref_f[RF_SPATIAL, 0] > 0.5:  # no geometry: the CLIK's task errors (reference_step)
        return (
            ref_f[RF_TASKERR, 0] <= ref_f[RF_MARGIN, 0]
            and ref_f[RF_ROTERR, 0] <= ref_f[RF_ROTMARGIN, 0]
        )
    return planar_reach(ref_f, xd, ref_f[RF_MARGIN, 0])


@njit(cache=True)
def planar_reach(ref_f, xd, inside):
    """:func:`reachable` for a planar arm, with the distance ``inside`` [m] a 3R arm with one
    lock keeps inside its reduced annulus (:func:`look_ahead` asks for 0: in reach at all)."""
    n = ref_f.shape[1]
    locked = 0
    free = -1
    for j in range(n):
        if ref_f[RF_MASK, j] > 0.5:
            locked += 1
        else:
            free = j
    if locked == 0 or n not in (2, 3):
        return True
    margin = ref_f[RF_MARGIN, 0]
    if n - locked >= 2:  # a 3R arm with one lock
        lj = 0
        for j in range(n):
            if ref_f[RF_MASK, j] > 0.5:
                lj = j
        return reach_margin(ref_f[RF_L], lj, ref_f[RF_LOCKED, lj], xd[0], xd[1]) >= inside
    if free < 0:
        return False
    # one free joint f: centre = its axis (the locked joints before it), radius = the rest
    cx = cy = 0.0
    ang = 0.0
    for j in range(free):
        ang += ref_f[RF_LOCKED, j]
        cx += ref_f[RF_L, j] * math.cos(ang)
        cy += ref_f[RF_L, j] * math.sin(ang)
    rx = ry = 0.0
    ang = 0.0
    for j in range(free, n):
        if j > free:
            ang += ref_f[RF_LOCKED, j]
        rx += ref_f[RF_L, j] * math.cos(ang)
        ry += ref_f[RF_L, j] * math.sin(ang)
    return abs(math.hypot(xd[0] - cx, xd[1] - cy) - math.hypot(rx, ry)) <= margin


@njit(cache=True)
def _annulus_target(ref_f, xd):
    """The CLIK's target for a 3R arm with one locked joint: x_d held inside the reduced
    annulus by the margin (the nearest point there, its radial speed and acceleration
    removed), so that while the path is out of reach the arm waits at the boundary of its
    reach, short of the singular stretched or folded pose. x, y, ẋ, ẏ, ẍ, ÿ (6,)."""
    lj = 0
    for j in range(ref_f.shape[1]):
        if ref_f[RF_MASK, j] > 0.5:
            lj = j
    cx, cy, r_in, r_out = reduced_annulus(ref_f[RF_L], lj, ref_f[RF_LOCKED, lj])
    margin = ref_f[RF_MARGIN, 0]
    x = np.empty(6)
    for i in range(6):
        x[i] = xd[i]
    x[0] -= cx
    x[1] -= cy
    project_annulus(x, r_in + margin, r_out - margin)
    x[0] += cx
    x[1] += cy
    return x


@njit(cache=True)
def _offset(tick, ref_f, ref_i, skip_locked):
    """Add the decaying blend offset (from the last switch) to the reference."""
    s = (tick - ref_i[RI_TICK]) * ref_f[RF_TC, 0]
    if s >= ref_f[RF_BLEND, 0]:
        return
    for j in range(ref_f.shape[1]):
        if skip_locked and ref_f[RF_MASK, j] > 0.5:
            continue
        d, dd, ddd = blend(s, ref_f[RF_D0, j], ref_f[RF_V0, j], ref_f[RF_BLEND, 0])
        ref_f[RF_Q, j] += d
        ref_f[RF_QD, j] += dd
        ref_f[RF_QDD, j] += ddd


@njit(cache=True)
def reference_step(tick, row, ref_f, ref_i):
    """The reference of this tick into ``ref_f[RF_Q]``, ``[RF_QD]``, ``[RF_QDD]``.

    Args:
        tick: Control tick.
        row: This step's table row, (3n + 6,) planar, (3n + 24,) spatial.
        ref_f, ref_i: The reference's state.

    Returns:
        Whether the path's target is reachable by the arm with its locked joints (always,
        with none); also kept in ``ref_i[RI_REACH]``.
    """
    n = ref_f.shape[1]
    mode = ref_i[RI_MODE]
    xd = row[3 * n :]
    spatial = ref_f[RF_SPATIAL, 0] > 0.5
    if spatial and (mode == MODE_CLIK or mode == MODE_RETURN):
        # the spatial arm's reachability is its CLIK's task error: computed first, then judged
        K = np.ascontiguousarray(ref_f[RF_K : RF_K + 17].T)
        errs = np.zeros(2)
        spatial_clik_step(
            K,
            np.ascontiguousarray(ref_f[RF_TOOL : RF_TOOL + 3, 0]),
            ref_f[RF_MASK],
            ref_f[RF_Q],
            ref_f[RF_QD],
            ref_f[RF_QDD],
            xd,
            ref_f[RF_IKKP, 0],
            ref_f[RF_IKKD, 0],
            ref_f[RF_IKDAMP, 0],
            ref_f[RF_TC, 0],
            row[0 : 3 * n],
            RETURN_W * RETURN_W if mode == MODE_RETURN else ref_f[RF_PKP, 0],
            2.0 * RETURN_W if mode == MODE_RETURN else ref_f[RF_PKD, 0],
            ref_f[RF_VMAX],
            ref_f[RF_LO],
            ref_f[RF_HI],
            np.ascontiguousarray(ref_f[RF_P : RF_P + 10].T),
            np.ascontiguousarray(ref_f[RF_G : RF_G + 3, 0]),
            ref_f[RF_TAUMAX],
            ref_f[RF_POSE, 0] > 0.5,
            errs,
        )
        ref_f[RF_TASKERR, 0] = errs[0]
        ref_f[RF_ROTERR, 0] = errs[1]
    if ref_i[RI_NLOCKED] == 0:
        ok = True
    elif spatial:
        # CLIK's own transient after a switch (from the arm's state, the locked joint's speed
        # gone) is not unreachability: judged once it has settled (SPATIAL_SETTLE / √K_p)
        since = (tick - ref_i[RI_TICK]) * ref_f[RF_TC, 0]
        settling = since < SPATIAL_SETTLE / math.sqrt(ref_f[RF_IKKP, 0])
        ok = settling or (
            ref_f[RF_TASKERR, 0] <= ref_f[RF_MARGIN, 0]
            and ref_f[RF_ROTERR, 0] <= ref_f[RF_ROTMARGIN, 0]
        )
    else:
        ok = reachable(ref_f, xd)
    ref_i[RI_REACH] = 1 if ok else 0
    if mode == MODE_TABLE:
        for j in range(n):
            ref_f[RF_Q, j] = row[j]
            ref_f[RF_QD, j] = row[n + j]
            ref_f[RF_QDD, j] = row[2 * n + j]
        _offset(tick, ref_f, ref_i, False)
    elif mode == MODE_CLOSED_FORM:
        lj = 1
        work = np.empty(13)
        closed_form_lock2(
            ref_f[RF_L],
            ref_f[RF_LOCKED, lj],
            float(ref_i[RI_SIGMA]),
            ref_f[RF_MARGIN, 0],
            xd,
            ref_f[RF_Q],
            ref_f[RF_QD],
            ref_f[RF_QDD],
            work,
        )
        _offset(tick, ref_f, ref_i, True)
    elif mode == MODE_CLIK or mode == MODE_RETURN:
        back = mode == MODE_RETURN  # the table's joint trajectory as the posture
        if not spatial:  # (a spatial arm's CLIK stepped above)
            work = np.empty(6 + 3 * n)
            target = xd
            if not back and n == 3 and ref_i[RI_NLOCKED] == 1:
                target = _annulus_target(ref_f, xd)
            clik_step(
                ref_f[RF_L],
                ref_f[RF_MASK],
                ref_f[RF_Q],
                ref_f[RF_QD],
                ref_f[RF_QDD],
                target,
                ref_f[RF_IKKP, 0],
                ref_f[RF_IKKD, 0],
                ref_f[RF_IKDAMP, 0],
                ref_f[RF_TC, 0],
                work,
                row[0 : 3 * n] if back else None,
                RETURN_W * RETURN_W,
                2.0 * RETURN_W,
            )
        if back:
            dq = dv = 0.0
            for j in range(n):
                dq = max(dq, abs(ref_f[RF_Q, j] - row[j]))
                dv = max(dv, abs(ref_f[RF_QD, j] - row[n + j]))
            late = (tick - ref_i[RI_TICK]) * ref_f[RF_TC, 0] > RETURN_LIMIT * ref_f[RF_BLEND, 0]
            if (dq < RETURN_Q_TOL and dv < RETURN_QD_TOL) or late:
                # met: the table from now on, the small remaining step blended away
                ref_i[RI_MODE] = MODE_TABLE
                ref_i[RI_TICK] = tick
                for j in range(n):
                    ref_f[RF_D0, j] = ref_f[RF_Q, j] - row[j]
                    ref_f[RF_V0, j] = ref_f[RF_QD, j] - row[n + j]
    else:  # a safe stop: to rest at RF_HOLD along the blend
        s = (tick - ref_i[RI_TICK]) * ref_f[RF_TC, 0]
        for j in range(n):
            d, dd, ddd = blend(s, ref_f[RF_D0, j], ref_f[RF_V0, j], ref_f[RF_STOPT, 0])
            ref_f[RF_Q, j] = ref_f[RF_HOLD, j] + d
            ref_f[RF_QD, j] = dd
            ref_f[RF_QDD, j] = ddd
    for j in range(n):  # a locked joint is held where it locked
        if ref_f[RF_MASK, j] > 0.5:
            ref_f[RF_Q, j] = ref_f[RF_LOCKED, j]
            ref_f[RF_QD, j] = 0.0
            ref_f[RF_QDD, j] = 0.0
    return ok


@njit(cache=True)
def _replan(ref_f, ref_i, q, v, tick, row):
    """Choose the method for the locked set and start it from the arm's measured state (a
    bumpless transfer: the tracking error restarts from zero instead of carrying the old
    reference's, which the lock made meaningless)."""
    n = ref_f.shape[1]
    if ref_i[RI_MODE] == MODE_STOP:
        return
    ref_i[RI_TICK] = tick
    if ref_i[RI_NLOCKED] == 0:  # back to the table along the path (MODE_RETURN)
        ref_i[RI_MODE] = MODE_RETURN
        for i in range(n):
            ref_f[RF_Q, i] = q[i]
            ref_f[RF_QD, i] = v[i]
            ref_f[RF_QDD, i] = 0.0
        return
    only2 = (
        ref_i[RI_NLOCKED] == 1 and n == 3 and ref_f[RF_MASK, 1] > 0.5 and ref_f[RF_SPATIAL, 0] < 0.5
    )
    if ref_i[RI_METHOD] == 0 and only2:
        ref_i[RI_MODE] = MODE_CLOSED_FORM
        # elbow branch the arm is on: the sign of φ = θ3 + θγ, θγ = θ2* − θβ
        t2 = ref_f[RF_LOCKED, 1]
        beta = math.atan2(
            ref_f[RF_L, 1] * math.sin(t2), ref_f[RF_L, 0] + ref_f[RF_L, 1] * math.cos(t2)
        )
        ref_i[RI_SIGMA] = 1 if q[2] + t2 - beta >= 0.0 else -1
        for i in range(n):
            ref_f[RF_D0, i] = 0.0
            ref_f[RF_V0, i] = 0.0
        reference_step(tick, row, ref_f, ref_i)
        for i in range(n):
            ref_f[RF_D0, i] = q[i] - ref_f[RF_Q, i]
            ref_f[RF_V0, i] = v[i] - ref_f[RF_QD, i]
    else:
        ref_i[RI_MODE] = MODE_CLIK
        for i in range(n):
            held = ref_f[RF_MASK, i] > 0.5
            ref_f[RF_Q, i] = ref_f[RF_LOCKED, i] if held else q[i]
            ref_f[RF_QD, i] = 0.0 if held else v[i]
            ref_f[RF_QDD, i] = 0.0


@njit(cache=True)
def add_lock(ref_f, ref_i, j, angle, q, v, tick, row):
    """Recompute the reference around joint j, held at ``angle`` [rad], from now on (with the
    joints already locked): the closed form of eq. 50-63 when it is joint 2 of a 3R arm alone,
    CLIK on the reduced Jacobian otherwise.

    Args:
        j: The locked joint (0-based); angle: where it is held [rad].
        q, v: Measured angles [rad] and estimated speeds [rad/s], (n,).
        tick: Control tick of the switch; row: this step's table row.
    """
    if ref_f[RF_MASK, j] < 0.5:
        ref_i[RI_NLOCKED] += 1
    ref_f[RF_MASK, j] = 1.0
    ref_f[RF_LOCKED, j] = angle
    _replan(ref_f, ref_i, q, v, tick, row)


@njit(cache=True)
def remove_lock(ref_f, ref_i, j, q, v, tick, row):
    """Joint j is free again (a lock diagnosis withdrawn): re-plan with the others, or, when
    none is left, return to the table along the path (``MODE_RETURN``)."""
    if ref_f[RF_MASK, j] < 0.5:
        return
    ref_f[RF_MASK, j] = 0.0
    ref_i[RI_NLOCKED] -= 1
    _replan(ref_f, ref_i, q, v, tick, row)


@njit(cache=True)
def safe_stop(ref_f, ref_i, q, v, tick, duration, lo, hi):
    """A controlled halt from the measured state: each joint comes to rest at q + v T/2 (kept
    within [lo, hi], its range) along a quintic of duration T = ``duration`` [s] (peak
    deceleration 1.5 |v|/T); locked joints stay held. Final: the reference stays at rest."""
    n = ref_f.shape[1]
    ref_i[RI_MODE] = MODE_STOP
    ref_i[RI_TICK] = tick
    ref_f[RF_STOPT] = duration
    for i in range(n):
        ref_f[RF_HOLD, i] = min(max(q[i] + 0.5 * v[i] * duration, lo[i]), hi[i])
        ref_f[RF_D0, i] = q[i] - ref_f[RF_HOLD, i]
        ref_f[RF_V0, i] = v[i]


@njit(cache=True)
def _publish(f, out):
    n = f.shape[1]
    for j in range(n):
        out.q_ref[j] = f[RF_Q, j]
        out.qd_ref[j] = f[RF_QD, j]
        out.qdd_ref[j] = f[RF_QDD, j]


@njit(cache=True)
def _step_hook(clock, inp, state, params, out):
    """The ``step`` hook: :func:`reference_step` on this step's task row, and while a joint is
    locked and the target is out of reach, the time until the look-ahead (:func:`look_ahead`)
    has the path back in reach (``rejoin``: −1 when it never is)."""
    f, i = state.f[:], state.i[:]
    ok = reference_step(clock.tick, inp.task[:], f, i)
    rejoin = 0.0
    if not ok and i[RI_NLOCKED] > 0 and i[RI_MODE] != MODE_STOP:
        path = state.path[:]
        a = state.ahead[path_index(path, clock.t)]
        rejoin = -1.0 if a < 0 else max(path[a, 0] - clock.t, 0.0)
    _publish(f, out)
    out.reachable = 1.0 if ok else 0.0
    out.rejoin = rejoin


@njit(cache=True)
def _replan_hook(clock, inp, state, params, out):
    """The ``replan`` hook: follow the supervisor's holds (``inp.hold``: a new tick re-plans
    around joint j held at ``inp.hold_angle[j]``, −1 frees it: :func:`add_lock`,
    :func:`remove_lock`) and its safe stop (``inp.stop`` > 0: :func:`safe_stop`, once), from
    the measured state, joint by joint."""
    f, i, seen = state.f[:], state.i[:], state.seen[:]
    n = f.shape[1]
    q, v, row, tick = inp.q[:], inp.v[:], inp.task[:], clock.tick
    changed = False
    for j in range(n):
        h = inp.hold[j]
        if h != seen[j]:
            if f[RF_MASK, j] > 0.5:
                remove_lock(f, i, j, q, v, tick, row)
            if h >= 0.0:
                add_lock(f, i, j, inp.hold_angle[j], q, v, tick, row)
            seen[j] = h
            changed = True
    if changed and i[RI_NLOCKED] > 0:  # the rest of the path, for the new locked set
        look_ahead(f, state.path[:], state.ahead[:], q, clock.t)
    if inp.stop > 0.0 and state.stopped == 0:
        safe_stop(f, i, q, v, tick, inp.stop, state.lo[:], state.hi[:])
        state.stopped = 1
    _publish(f, out)


class TaskReference(Reference):
    """The bundled reference (the module docstring): the table, re-planned around held joints
    along the task, or brought to rest."""

    kind = "task"
    step = staticmethod(_step_hook)
    replan = staticmethod(_replan_hook)
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "step": ("task",),
        "replan": ("q", "v", "task", "hold", "hold_angle", "stop"),
    }
    state: ClassVar[dict[str, Field]] = {
        "f": Field((RF_ROWS, "n"), "mixed", "rows RF_*"),
        "i": Field((RI_ROWS,), "–", "entries RI_*", "int64"),
        "seen": Field(("n",), "tick", "the supervisor's hold last followed", init=-1.0),
        "lo": Field(("n",), "rad", "a safe stop's lowest rest angle (range + 0.05)"),
        "hi": Field(("n",), "rad", "its highest"),
        "stopped": Field((), "–", "1: the safe stop has begun", "int64"),
        "path": Field(
            (PATH_SAMPLES, f"n + {PATH_COLS}"), "mixed", "the look-ahead path (path_samples)"
        ),
        "ahead": Field(
            (PATH_SAMPLES,), "–", "the first sample ≥ k the arm reaches (−1: none)", "int64", -1
        ),
    }

    def __init__(
        self,
        nominal: Nominal,
        arrays: tuple[np.ndarray, np.ndarray],
        path: np.ndarray,
    ) -> None:
        """Args:
        nominal: The nominal data sheets.
        arrays: ``(ref_f, ref_i)`` of :func:`reference_state`.
        path: The look-ahead path (:func:`path_samples`), (PATH_SAMPLES, PATH_COLS + n).
        """
        super().__init__(nominal, {})
        self._f, self._i = arrays
        self._path = path
        n = nominal.n
        rng = nominal.model.jnt_range[:n]
        limited = nominal.model.jnt_limited[:n].astype(bool)
        self._lo = np.where(limited, rng[:, 0] + STOP_MARGIN, -np.inf)
        self._hi = np.where(limited, rng[:, 1] - STOP_MARGIN, np.inf)

    def setup(self, params: Any, state: Any) -> None:
        state["f"], state["i"] = self._f, self._i
        state["lo"], state["hi"] = self._lo, self._hi
        state["path"] = self._path
