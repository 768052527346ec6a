"""The reference: the desired joint trajectory, which the supervisor may replace.

Before any reconfiguration the reference is the scenario's joint trajectory, tabulated at every
physics step. After the supervisor switches it (:func:`switch_to_lock`), it is recomputed at
every control tick around a locked joint, along the same Cartesian path (the task): by the
closed form of eq. 50-63 for joint 2 of a 3R arm, or by second-order CLIK on the reduced
Jacobian (:mod:`ftcontrol.blocks.reconfigure`). It uses the nominal link lengths only.

State (float64): ``ref_f`` rows ``RF_*`` (one column per joint; scalar settings repeated in
every column), ``ref_i`` entries ``RI_*`` (int64), and the table (T, 3n + 6): q_d, q̇_d, q̈_d
(n each) and x_d, ẋ_d, ẍ_d (2 each) at every physics step.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
from numba import njit

from ftcontrol.arm import Arm, load_arm
from ftcontrol.blocks.reconfigure import blend, clik_step, closed_form_lock2
from ftcontrol.errors import ConfigError
from ftcontrol.reach import reach_margin
from ftcontrol.trajectory import QuinticSpline, Sinusoids, Trajectory, minimum_jerk

(
    RF_Q,  # the reference tracked [rad]
    RF_QD,  # [rad/s]
    RF_QDD,  # [rad/s²]
    RF_D0,  # blend offset at the switch [rad]
    RF_V0,  # blend offset rate at the switch [rad/s]
    RF_L,  # nominal link length [m]
    RF_LOCKED,  # the angle the locked joint is held at [rad] (its column)
    RF_TC,  # control period [s]
    RF_BLEND,  # blend time [s]
    RF_IKKP,  # CLIK K_p [1/s²]
    RF_IKKD,  # CLIK K_d [1/s]
    RF_IKDAMP,  # CLIK damping λ [m]
    RF_MARGIN,  # distance kept inside the reduced arm's reach [m]
    RF_ROWS,
) = range(14)
(
    RI_JOINT,  # joint the reference is recomputed around (−1: the table)
    RI_TICK,  # tick of the switch
    RI_METHOD,  # requested: 0 closed form where it applies, 1 Jacobian
    RI_ACTIVE,  # in use since the switch: 0 closed form, 1 Jacobian
    RI_SIGMA,  # elbow branch of the closed form (±1)
    RI_ROWS,
) = range(6)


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
) -> tuple[np.ndarray, np.ndarray]:
    """``(ref_f, ref_i)`` of a reference that follows its table."""
    n = len(length)
    ref_f = np.zeros((RF_ROWS, n))
    ref_f[RF_L] = length
    ref_f[RF_TC] = control_period
    ref_f[RF_BLEND] = blend_time
    ref_f[RF_IKKP], ref_f[RF_IKKD] = ik_gains
    ref_f[RF_IKDAMP] = ik_damping
    ref_f[RF_MARGIN] = reach_margin
    ref_i = np.zeros(RI_ROWS, dtype=np.int64)
    ref_i[RI_JOINT] = -1
    ref_i[RI_SIGMA] = 1
    ref_i[RI_METHOD] = 0 if method == "auto" else 1
    return ref_f, ref_i


@njit(cache=True)
def _reachable(ref_f, lj, xd):
    """Whether the reduced arm (joint lj locked) reaches x_d with the margin."""
    n = ref_f.shape[1]
    if n not in (2, 3):
        return True
    m = reach_margin(ref_f[RF_L], lj, ref_f[RF_LOCKED, lj], xd[0], xd[1])
    # a 2R arm with a joint locked reaches a circle only: within the margin of it
    return m >= -ref_f[RF_MARGIN, 0] if n == 2 else m >= ref_f[RF_MARGIN, 0]


@njit(cache=True)
def reference_step(tick, row, ref_f, ref_i):
    """The reference of this tick into ``ref_f[RF_Q]``, ``[RF_QD]``, ``[RF_QDD]``.

    Args:
        tick: Control tick.
        row: This step's table row, (3n + 6,).
        ref_f, ref_i: The reference's state.

    Returns:
        Whether the path is reachable (always, before a switch).
    """
    n = ref_f.shape[1]
    lj = ref_i[RI_JOINT]
    if lj < 0:
        for j in range(n):
            ref_f[RF_Q, j] = row[j]
            ref_f[RF_QD, j] = row[n + j]
            ref_f[RF_QDD, j] = row[2 * n + j]
        return True
    xd = row[3 * n : 3 * n + 6]
    ok = _reachable(ref_f, lj, xd)
    if ref_i[RI_ACTIVE] == 0:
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
        s = (tick - ref_i[RI_TICK]) * ref_f[RF_TC, 0]
        for j in range(n):
            if j == lj:
                continue
            d, dd, ddd = blend(s, ref_f[RF_D0, j], ref_f[RF_V0, j], ref_f[RF_BLEND, 0])
            ref_f[RF_Q, j] += d
            ref_f[RF_QD, j] += dd
            ref_f[RF_QDD, j] += ddd
    else:
        work = np.empty(6 + 2 * n)
        clik_step(
            ref_f[RF_L],
            lj,
            ref_f[RF_Q],
            ref_f[RF_QD],
            ref_f[RF_QDD],
            xd,
            ref_f[RF_IKKP, 0],
            ref_f[RF_IKKD, 0],
            ref_f[RF_IKDAMP, 0],
            ref_f[RF_TC, 0],
            work,
        )
    return ok


@njit(cache=True)
def switch_to_lock(ref_f, ref_i, j, q, v, tick, row):
    """Recompute the reference around joint j, held at its measured angle q[j], from now on.

    A bumpless transfer: the new reference starts at the arm's measured state (angle and
    speed), so that the tracking error restarts from zero instead of carrying the old
    reference's error, which the lock made meaningless; a quintic offset (closed form) or the
    CLIK's own dynamics (Jacobian) then take it onto the path.

    Args:
        j: The locked joint (0-based).
        q, v: Measured angles [rad] and estimated speeds [rad/s], (n,).
        tick: Control tick of the switch; row: this step's table row.
    """
    n = ref_f.shape[1]
    ref_f[RF_LOCKED, j] = q[j]
    ref_i[RI_JOINT] = j
    ref_i[RI_TICK] = tick
    ref_i[RI_ACTIVE] = 0 if (ref_i[RI_METHOD] == 0 and n == 3 and j == 1) else 1
    if ref_i[RI_ACTIVE] == 0:
        # elbow branch the arm is on: the sign of φ = θ3 + θγ, θγ = θ2* − θβ
        t2 = q[1]
        beta = math.atan2(
            ref_f[RF_L, 1] * math.sin(t2), ref_f[RF_L, 0] + ref_f[RF_L, 1] * math.cos(t2)
        )
        ref_i[RI_SIGMA] = 1 if q[2] + t2 - beta >= 0.0 else -1
        for i in range(n):
            ref_f[RF_D0, i] = 0.0
            ref_f[RF_V0, i] = 0.0
        reference_step(tick, row, ref_f, ref_i)
        for i in range(n):
            if i != j:
                ref_f[RF_D0, i] = q[i] - ref_f[RF_Q, i]
                ref_f[RF_V0, i] = v[i] - ref_f[RF_QD, i]
    else:
        for i in range(n):
            ref_f[RF_Q, i] = q[i]
            ref_f[RF_QD, i] = 0.0 if i == j else v[i]
            ref_f[RF_QDD, i] = 0.0
