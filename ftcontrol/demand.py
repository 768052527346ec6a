"""What a desired trajectory asks of the drives, against what they can give.

The joint torque that the desired motion needs is the rigid-body inverse dynamics of the
nominal model, ``mj_inverse`` at (q_d, q̇_d, q̈_d) with contacts and equality constraints off
(gravity, the rotor inertia as armature, and passive forces included). A drive gives at most
(module :mod:`ftcontrol.drives`)

    motoring (τ·q̇ ≥ 0):  N min(τ_peak, K (V_max − K N |q̇|) / R),
    braking  (τ·q̇ < 0):  N min(τ_peak, K (V_max + K N |q̇|) / R),

and cannot turn faster than its no-load speed V_max / (K N) at all. Every value is the
compiled model's (:class:`ftcontrol.drives.DriveParams`).

A trajectory is **beyond the drives** when, at some instant, a joint's desired speed exceeds
its no-load speed, or its torque exceeds :data:`DEMAND_LIMIT` times what the drive gives at
that speed. Below that, the drives saturate now and then: the paper's SCARA path asks joint 1
for a little more than its envelope on purpose (the saturation it studies; the bundled
trajectories' ratios: ``bench/drive_demand.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ftcontrol.arm import Arm
from ftcontrol.drives import DriveParams

#: How far beyond the drive's torque-speed envelope a desired trajectory may ask [–].
DEMAND_LIMIT = 2.0

_RIGID: dict[int, tuple[mujoco.MjModel, mujoco.MjModel]] = {}


def _rigid_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """``model`` without contacts and constraints (a copy, kept while ``model`` lives)."""
    hit = _RIGID.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    import copy

    m = copy.deepcopy(model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    _RIGID[id(model)] = (model, m)
    return m


def required_torque(arm: Arm, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """The joint torques [N·m] (T, n) that the motion (q [rad], q̇ [rad/s], q̈ [rad/s²],
    each (T, n)) needs: the nominal model's inverse dynamics."""
    m = _rigid_model(arm.model)
    d = mujoco.MjData(m)
    dofs = np.array([m.jnt_dofadr[j] for j in range(arm.n)], dtype=int)
    qpos = np.array([m.jnt_qposadr[j] for j in range(arm.n)], dtype=int)
    out = np.empty_like(np.asarray(q, dtype=float))
    for i in range(len(out)):
        d.qpos[qpos] = q[i]
        d.qvel[dofs] = qd[i]
        d.qacc[dofs] = qdd[i]
        mujoco.mj_inverse(m, d)
        out[i] = d.qfrc_inverse[dofs]
    return out


def available_torque(drives: DriveParams, tau: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """The largest joint torque [N·m] (T, n) each drive gives in the direction of ``tau``
    at the joint speed ``qd`` [rad/s], both (T, n): the torque-speed envelope, motoring or
    braking (module docstring)."""
    n_g, k, r = drives.gear, drives.motor_constant, drives.resistance
    w_m = np.abs(qd) * n_g
    motoring = np.sign(tau) * np.sign(qd) >= 0
    volts = np.where(motoring, drives.vmax - k * w_m, drives.vmax + k * w_m)
    with np.errstate(invalid="ignore"):  # inf V_max: unlimited by voltage
        motor = np.clip(np.where(np.isfinite(volts), k * volts / r, np.inf), 0.0, None)
    return n_g * np.minimum(motor, drives.torque_peak)


@dataclass(frozen=True)
class Excess:
    """The first instant a joint's desired motion is beyond its drive.

    Attributes:
        joint: 0-based joint index.
        t: Time [s].
        kind: ``speed`` (faster than the no-load speed) or ``torque``.
        needed: The speed [rad/s] or torque [N·m] the trajectory asks.
        available: The no-load speed [rad/s], or the torque the drive gives at that speed.
    """

    joint: int
    t: float
    kind: str
    needed: float
    available: float

    def text(self, joint_name: str) -> str:
        if self.kind == "speed":
            return (
                f"{joint_name} needs {abs(self.needed):.4g} rad/s at t = {self.t:.4f} s, above "
                f"its drive's no-load speed {self.available:.4g} rad/s"
            )
        return (
            f"{joint_name} needs {abs(self.needed):.4g} N·m at t = {self.t:.4f} s, where its "
            f"drive gives at most {self.available:.4g} N·m at that speed "
            f"(×{abs(self.needed) / max(self.available, 1e-300):.4g}; the limit is "
            f"×{DEMAND_LIMIT:g})"
        )


def beyond_drives(
    arm: Arm,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    drives: DriveParams | None = None,
) -> list[Excess]:
    """The first instant each joint's desired motion (q, q̇, q̈ (T, n) at times ``t`` [s]
    (T,)) is beyond its drive (module docstring); one :class:`Excess` per such joint, in
    joint order. A joint with no voltage and no current limit is never beyond."""
    dp = DriveParams.from_model(arm) if drives is None else drives
    speed = dp.no_load_speed
    tau = required_torque(arm, q, qd, qdd)
    avail = available_torque(dp, tau, qd)
    out = []
    for j in range(q.shape[1]):
        fast = np.flatnonzero(np.abs(qd[:, j]) > speed[j])
        strong = np.flatnonzero(np.abs(tau[:, j]) > DEMAND_LIMIT * avail[:, j])
        first = min([*fast[:1], *strong[:1]], default=None)
        if first is None:
            continue
        if len(fast) and fast[0] == first:
            out.append(Excess(j, float(t[first]), "speed", float(qd[first, j]), float(speed[j])))
        else:
            i = int(first)
            out.append(Excess(j, float(t[i]), "torque", float(tau[i, j]), float(avail[i, j])))
    return out
