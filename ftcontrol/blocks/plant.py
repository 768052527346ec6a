"""The plant: the MuJoCo model being simulated, its drives and the injected faults.

Everything here is the simulator's truth. The plant's state ``pl`` (float64, rows ``PL_*``, one
column per joint) holds the drives' data read from the simulated model's copy, the actuator
faults injected by :func:`inject` (torque effectiveness, a stuck torque) and the motor command
last sent; ``idx`` (int64, rows ``IX_*``) the sensor and actuator addresses. The encoders'
faults are in the encoder state (:mod:`ftcontrol.blocks.sensors`). No deciding block is given
any of these arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ftcontrol.arm import engage_lock, release_lock
from ftcontrol.blocks.sensors import EN_BIAS, EN_FROZEN_ON, EN_FROZEN_VAL
from ftcontrol.drives import DriveParams

(
    PL_GEAR,  # gear ratio N
    PL_TPEAK,  # motor peak torque [N·m] (inf: none)
    PL_ROK,  # R/K of the motor [Ω·A/(N·m)]
    PL_K,  # motor constant K [N·m/A]
    PL_VMAX,  # driver voltage limit [V] (inf: none)
    PL_EFF,  # torque effectiveness k ∈ [0, 1] (1 healthy, 0 free swinging)
    PL_STUCK_ON,  # 1: the actuator delivers PL_STUCK whatever it is told
    PL_STUCK,  # stuck joint torque [N·m]
    PL_CTRL,  # motor torque command last sent [N·m]
    PL_QPOS0,  # the joint's qpos0 (its lock equality holds q − qpos0) [rad]
    PL_BRAKE_DELAY,  # physics steps from a brake command to the brake holding
    PL_BRAKE_AT,  # step at which the commanded brake holds (−1: not commanded)
    PL_ROWS,
) = range(13)
IX_ADR, IX_ACT, IX_EQ, IX_QADR, IX_ROWS = range(5)


def plant_state(
    drives: DriveParams,
    sensor_adr: np.ndarray,
    actuator: np.ndarray,
    lock_equality: np.ndarray,
    qpos_adr: np.ndarray,
    qpos0: np.ndarray,
    brake_steps: int,
):
    """``(pl, idx)`` of a healthy plant; a brake holds ``brake_steps`` physics steps after it
    is commanded, through the joint's lock equality ``lock_equality``."""
    n = len(drives.gear)
    pl = np.zeros((PL_ROWS, n))
    pl[PL_GEAR] = drives.gear
    pl[PL_TPEAK] = drives.torque_peak
    pl[PL_ROK] = drives.resistance / drives.motor_constant
    pl[PL_K] = drives.motor_constant
    pl[PL_VMAX] = drives.vmax
    pl[PL_EFF] = 1.0
    pl[PL_QPOS0] = qpos0
    pl[PL_BRAKE_DELAY] = brake_steps
    pl[PL_BRAKE_AT] = -1.0
    idx = np.zeros((IX_ROWS, n), dtype=np.int64)
    idx[IX_ADR] = sensor_adr
    idx[IX_ACT] = actuator
    idx[IX_EQ] = lock_equality
    idx[IX_QADR] = qpos_adr
    return pl, idx


@njit(cache=True)
def brake(k, command, pl, idx, qpos, eq_active, eq_data):
    """The joints' brakes at physics step k: a brake commanded (``command[j]`` = 1, from the
    supervisor, latched) holds the joint ``PL_BRAKE_DELAY`` steps later at the angle it has
    then, through its lock equality (MuJoCo's ``eq_active``, ``eq_data``: the simulated model's
    and data's arrays; it takes effect from the next step)."""
    for j in range(command.shape[0]):
        if command[j] > 0.5 and pl[PL_BRAKE_AT, j] < 0.0:
            pl[PL_BRAKE_AT, j] = k + pl[PL_BRAKE_DELAY, j]
        at = pl[PL_BRAKE_AT, j]
        if at >= 0.0 and k >= at and not eq_active[idx[IX_EQ, j]]:
            eq = idx[IX_EQ, j]
            for c in range(eq_data.shape[1]):
                eq_data[eq, c] = 0.0
            eq_data[eq, 0] = qpos[idx[IX_QADR, j]] - pl[PL_QPOS0, j]
            eq_active[eq] = True


@njit(cache=True)
def actuate(tau, pl, idx, ctrl):
    """Send the joint torque command ``tau`` [N·m] (n,) to the motors, through the actuator
    faults: ``ctrl`` (MuJoCo's) gets the motor torque k τ / N, or the stuck torque / N."""
    for j in range(tau.shape[0]):
        if pl[PL_STUCK_ON, j] > 0.5:
            cmd = pl[PL_STUCK, j] / pl[PL_GEAR, j]
        else:
            cmd = pl[PL_EFF, j] * tau[j] / pl[PL_GEAR, j]
        pl[PL_CTRL, j] = cmd
        ctrl[idx[IX_ACT, j]] = cmd


def inject(fault, arm, model, data, pl: np.ndarray, enc: np.ndarray) -> None:
    """Apply a fault (:class:`ftcontrol.scenario.FaultConfig`) to the plant now.

    The controller is not told: only the plant's and the encoders' states change (and, for a
    lock, the simulated model's equality constraint).
    """
    j = fault.joint
    if fault.type == "lock":
        engage_lock(arm, model, data, j)
    elif fault.type == "free_swing":
        pl[PL_EFF, j] = 0.0
    elif fault.type == "loss_of_effectiveness":
        pl[PL_EFF, j] = fault.value
    elif fault.type == "stuck":
        pl[PL_STUCK_ON, j] = 1.0
        pl[PL_STUCK, j] = fault.value
    elif fault.type == "encoder_bias":
        enc[EN_BIAS, j] += fault.value
    elif fault.type == "encoder_frozen":
        enc[EN_FROZEN_ON, j] = 1.0
    else:  # the scenario validated the type; this is a programming error
        raise AssertionError(fault.type)


def clear(fault, arm, model, data, pl: np.ndarray, enc: np.ndarray) -> bool:
    """End an intermittent fault (:attr:`FaultConfig.duration`): the plant is healthy again.

    A joint whose brake the supervisor has engaged stays held (the brake is the same
    equality as the lock). Returns whether anything changed.
    """
    j = fault.joint
    braked = pl[PL_BRAKE_AT, j] >= 0.0
    if fault.type == "lock":
        if braked:
            return False
        release_lock(arm, data, j)
    elif fault.type in ("free_swing", "loss_of_effectiveness"):
        pl[PL_EFF, j] = 1.0
    elif fault.type == "stuck":
        pl[PL_STUCK_ON, j] = 0.0
    elif fault.type == "encoder_bias":
        enc[EN_BIAS, j] -= fault.value
    elif fault.type == "encoder_frozen":
        enc[EN_FROZEN_ON, j] = 0.0
        enc[EN_FROZEN_VAL, j] = np.nan
    else:  # the scenario validated the type; this is a programming error
        raise AssertionError(fault.type)
    return True
