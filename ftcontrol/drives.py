"""The drives: DC motors behind a gear, as MuJoCo's native ``dcmotor`` actuator models them.

Each joint is driven by a ``dcmotor`` actuator with ``input="ff"``: the command is the motor
torque τ_m [N·m]; a current-controlled driver applies the terminal voltage

    v = (R/K) τ_m + K ω_m,   clamped to ±V_max,   ω_m = N q̇,

the winding current obeys L di/dt = v − R i − K ω_m (time constant τ_e = L/R), and the motor
torque K i is clamped to ±τ_peak (the driver's current limit). The joint receives N K i.
Consequences used by the tests and the metrics:

* step response at stall (ω = 0): τ(t) = clamp(τ_∞ (1 − e^{−t/τ_e}), ±τ_peak) with
  τ_∞ = K clamp((R/K) τ_m, ±V_max) / R, so the stall torque is min(τ_peak, K V_max / R);
* torque-speed envelope: |τ_m| ≤ min(τ_peak, K (V_max − K |ω_m|) / R) in steady state.

Every value is read from the compiled model: R = ``gainprm[0]``, K = ``gainprm[1]``,
V_max = ``gainprm[7]``, τ_e = ``dynprm[0]``, τ_peak = ``forcerange[1]``, N = ``gear[0]``; the
encoder resolution from the ``encoder_counts_per_rev`` custom numeric.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ftcontrol.arm import Arm
from ftcontrol.errors import ModelStructureError

#: ``dcmotor`` control signature of a current-controlled driver (torque feedforward only).
_INPUT_FF = 4


@dataclass(frozen=True)
class DriveParams:
    """Drive data of every joint, arrays of shape (n,).

    Attributes:
        gear: Reduction N [–].
        resistance: R [Ω].
        motor_constant: K [N·m/A] = [V·s/rad].
        time_constant: τ_e = L/R [s] (0: no electrical dynamics).
        torque_peak: τ_peak, motor side [N·m] (inf: unlimited).
        vmax: Driver voltage limit V_max [V] (inf: unlimited).
        encoder_counts: Encoder counts per motor revolution [–].
    """

    gear: np.ndarray
    resistance: np.ndarray
    motor_constant: np.ndarray
    time_constant: np.ndarray
    torque_peak: np.ndarray
    vmax: np.ndarray
    encoder_counts: np.ndarray

    @classmethod
    def from_model(cls, arm: Arm, model: mujoco.MjModel | None = None) -> DriveParams:
        """Read the drives of ``arm`` from ``model`` (default: the arm's own model).

        Raises:
            ModelStructureError: An actuator is not a ``dcmotor`` with ``input="ff"``.
        """
        m = arm.model if model is None else model
        act = arm.actuator_of_joint
        for j, a in enumerate(act):
            ok = (
                m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_DCMOTOR
                and int(m.actuator_ctrlspec[a]) == _INPUT_FF
            )
            if not ok:
                raise ModelStructureError(
                    f'the actuator of {arm.joint_names[j]} must be <dcmotor input="ff">: '
                    "ftcontrol commands motor torque through a current-controlled driver"
                )
        inf = np.inf
        vmax = m.actuator_gainprm[act, 7].copy()
        peak = np.where(m.actuator_forcelimited[act], m.actuator_forcerange[act, 1], inf)
        return cls(
            gear=m.actuator_gear[act, 0].copy(),
            resistance=m.actuator_gainprm[act, 0].copy(),
            motor_constant=m.actuator_gainprm[act, 1].copy(),
            time_constant=m.actuator_dynprm[act, 0].copy(),
            torque_peak=peak,
            vmax=np.where(vmax > 0, vmax, inf),
            encoder_counts=arm.numeric("encoder_counts_per_rev")
            if "encoder_counts_per_rev" in _numeric_names(m)
            else np.full(len(act), np.nan),
        )

    @property
    def joint_torque_limit(self) -> np.ndarray:
        """Joint-side torque limit N τ_peak [N·m], (n,)."""
        return self.gear * self.torque_peak

    @property
    def encoder_resolution(self) -> np.ndarray:
        """One encoder count at the joint, 2π / (counts · N) [rad], (n,)."""
        return 2.0 * np.pi / (self.encoder_counts * self.gear)

    @property
    def no_load_speed(self) -> np.ndarray:
        """Joint speed at V_max and zero torque, V_max / (K N) [rad/s], (n,)."""
        return self.vmax / (self.motor_constant * self.gear)

    def stall_step_response(self, t: np.ndarray, torque_cmd: np.ndarray) -> np.ndarray:
        """Motor torque [N·m] at times t [s] (T,) after a step command [N·m] (n,), rotor locked.

        Returns:
            (T, n) array.
        """
        r, k = self.resistance, self.motor_constant
        v = np.clip(r / k * torque_cmd, -self.vmax, self.vmax)
        tau_inf = k * v / r
        tau_e = np.maximum(self.time_constant, 1e-300)
        tau = tau_inf * (1.0 - np.exp(-np.asarray(t)[:, None] / tau_e))
        return np.clip(tau, -self.torque_peak, self.torque_peak)

    def torque_speed_limit(self, joint_speed: np.ndarray) -> np.ndarray:
        """Largest steady motor torque [N·m] the drive gives at a joint speed [rad/s], (…, n).

        Driving in the direction of motion, the back-EMF K ω_m eats into V_max.
        """
        k, r = self.motor_constant, self.resistance
        w_m = np.abs(joint_speed) * self.gear
        return np.clip(k * (self.vmax - k * w_m) / r, 0.0, self.torque_peak)


def _numeric_names(m: mujoco.MjModel) -> set[str]:
    return {m.numeric(i).name for i in range(m.nnumeric)}
