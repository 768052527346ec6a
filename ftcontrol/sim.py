"""``simulate()``: one closed-loop run of a scenario, returning data and writing nothing.

The control law runs inside MuJoCo's control callback (``mujoco.set_mjcb_control``), which
calls the Numba kernel :func:`ftcontrol.control.kernel.physics_step` once per physics step. The
callback is process-wide, so it is always removed when the run ends, also when it raises.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from ftcontrol.arm import Arm, engage_lock, load_arm
from ftcontrol.control import fdi
from ftcontrol.control import kernel as kn
from ftcontrol.drives import DriveParams
from ftcontrol.errors import ConfigError, SimulationDiverged
from ftcontrol.kinematics import forward_kinematics_batch
from ftcontrol.params import PlanarChainParams, planar_chain_params
from ftcontrol.result import Event, SimResult
from ftcontrol.scenario import FaultConfig, Scenario
from ftcontrol.trajectory import cartesian_reference

#: Physics steps between two checks for divergence (and progress reports).
CHUNK = 100


def _warm_up() -> None:
    """Compile the kernel (or load it from Numba's cache) outside the timed loop."""
    n = 2
    W, I = kn.empty_state(n)
    I[kn.I_N], I[kn.I_DECIM] = n, 1
    kn.block(I, kn.IB_ADR, n)[:] = np.arange(n)
    kn.block(I, kn.IB_ACT, n)[:] = np.arange(n)
    W[kn.P_GEAR] = 1.0
    W[kn.P_TPEAK] = W[kn.P_VMAX] = np.inf
    W[kn.P_L] = W[kn.P_LC] = 0.1
    W[kn.C_DT] = W[kn.C_TC] = 1e-3
    z = np.zeros(n)
    kn.physics_step(
        z.copy(),
        z.copy(),
        z.copy(),
        z.copy(),
        W,
        I,
        np.zeros((1, 4 * n)),
        np.zeros((1, kn.log_width(n))),
    )


@dataclass
class ClosedLoop:
    """Everything one run needs, ready to step: the model copy, its data and the kernel arrays.

    Built by :func:`prepare`; :func:`run` steps it and returns the result. The benchmark uses
    the same object to time the closed loop against the bare model.
    """

    scenario: Scenario
    arm: Arm
    model: mujoco.MjModel
    data: mujoco.MjData
    drives: DriveParams
    truth: PlanarChainParams
    W: np.ndarray
    I: np.ndarray
    ref: np.ndarray
    log: np.ndarray
    steps: int

    def callback(self) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
        """The function to install with ``mujoco.set_mjcb_control``."""
        d = self.data
        args = (d.sensordata, d.qvel, d.actuator_force, d.ctrl, self.W, self.I, self.ref, self.log)
        step = kn.physics_step

        def callback(_m: mujoco.MjModel, _d: mujoco.MjData, step=step, args=args) -> None:
            step(*args)

        return callback


#: Default detection threshold, as a fraction of each drive's torque limit, before noise.
THRESHOLD_FRACTION = 0.15
#: Standard deviations of the noise-driven residual added to it.
THRESHOLD_SIGMAS = 6.0


def default_thresholds(sc: Scenario, arm: Arm, drives: DriveParams) -> np.ndarray:
    """θ_j = 0.15 N τ_peak,j + 6 σ_ρ,j [N·m], (n,).

    The first term covers the model's own error (measured below 0.09 of the limit on the
    bundled scenarios once φ̂ is frozen in saturation); the second, the residual that encoder
    noise alone makes: ρ carries K_O M q̇_est, and white noise σ_q on the readings gives q̇_est a
    standard deviation σ_v = σ_q √(2(1 − α)/(1 + α)) / T_c through the difference quotient and
    the filter, so σ_ρ,j = K_O Σ_k |M_jk| σ_v,k (M of the initial guess, at the start).
    """
    limit = drives.joint_torque_limit
    tc = sc.simulation.control_period
    sigma_q = sc.sensors.noise_std if sc.sensors.kind == "encoder" else np.zeros(arm.n)
    alpha = math.exp(-2.0 * math.pi * sc.sensors.velocity_cutoff * tc)
    sigma_v = sigma_q * math.sqrt(2.0 * (1.0 - alpha) / (1.0 + alpha)) / tc
    guess = arm.params.with_masses(sc.controller.masses)
    from ftcontrol.dynamics.analytic import AnalyticDynamics

    q0 = sc.trajectory.build(arm).evaluate(np.zeros(1))[0][0] + sc.initial_offset
    m0 = np.abs(AnalyticDynamics(guess).mass_matrix(q0))
    sigma_rho = sc.fdi.observer_gain * (m0 @ sigma_v)
    return THRESHOLD_FRACTION * limit + THRESHOLD_SIGMAS * sigma_rho


def prepare(scenario: Scenario) -> ClosedLoop:
    """Build the model copy, the data and the kernel arrays of one run.

    Raises:
        ConfigError: The model's integrator is RK4 (it calls the callback 4 times a step).
    """
    sc = scenario
    arm = load_arm(sc.model)
    m = arm.model.__copy__()  # per run: faults and options write into the model
    m.opt.timestep = sc.simulation.timestep
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise ConfigError(
            f"{arm.path}: integrator RK4 evaluates the control callback 4 times a step; use "
            "Euler, implicit or implicitfast"
        )
    act = arm.actuator_of_joint
    if not sc.drives.saturation:
        m.actuator_forcelimited[act] = 0
        m.actuator_gainprm[act, 7] = 0.0  # Vmax 0: no voltage clamp
    if not sc.drives.electrical:
        m.actuator_dynprm[act, 0] = 1e-9 * m.opt.timestep  # current follows within one step
    params = arm.params  # what the controller knows: the nominal model
    truth = params
    if sc.plant.payload_mass is not None:
        body = m.body("payload").id
        if m.body_mass[body] > 0:
            m.body_inertia[body] *= sc.plant.payload_mass / m.body_mass[body]
        m.body_mass[body] = sc.plant.payload_mass
        truth = planar_chain_params(m, f"{arm.path} with a {sc.plant.payload_mass} kg payload")
    drives = DriveParams.from_model(arm, m)
    n = arm.n
    ctl = sc.controller

    dt = m.opt.timestep
    steps = round(sc.duration / dt)
    t = np.arange(steps) * dt
    q_des, qd_des, qdd_des = sc.trajectory.build(arm).evaluate(t)
    encoder = sc.sensors.kind == "encoder"
    noise = np.random.default_rng(sc.seed).normal(0.0, 1.0, (steps, n))
    noise *= sc.sensors.noise_std if encoder else 0.0
    x_des = cartesian_reference(params.length, q_des, qd_des, qdd_des)
    ref = np.ascontiguousarray(np.hstack([q_des, qd_des, qdd_des, noise, *x_des]))

    W, I = kn.empty_state(n)
    W[kn.P_L], W[kn.P_LC], W[kn.P_IPM] = params.length, params.com, params.izz_per_mass
    W[kn.P_ARM], W[kn.P_DAMP], W[kn.P_FC] = params.armature, params.damping, params.frictionloss
    W[kn.P_LAMBDA], W[kn.P_KV] = ctl.lam, ctl.kv
    W[kn.P_KP], W[kn.P_KD] = ctl.kp, ctl.kd
    W[kn.P_GEAR] = drives.gear
    if encoder and sc.sensors.quantize:
        W[kn.P_RES] = drives.encoder_resolution
    W[kn.P_ROK] = drives.resistance / drives.motor_constant
    W[kn.P_K] = drives.motor_constant
    W[kn.P_VMAX] = drives.vmax
    W[kn.P_TPEAK] = drives.torque_peak
    W[kn.A_PHI] = ctl.masses
    W[kn.A_GAMMA] = ctl.gamma if ctl.kind == "adaptive" else 0.0
    W[kn.A_MIN] = ctl.min_mass
    W[kn.C_DT] = dt
    W[kn.C_TC] = sc.simulation.control_period
    W[kn.C_ALPHA] = math.exp(-2.0 * math.pi * sc.sensors.velocity_cutoff * W[kn.C_TC, 0])
    tau_e = np.maximum(drives.time_constant, 1e-12)
    W[kn.P_LAG] = 1.0 - np.exp(-sc.simulation.control_period / tau_e)
    f, rc = sc.fdi, sc.reconfiguration
    W[kn.D_THETA] = f.thresholds if len(f.thresholds) else default_thresholds(sc, arm, drives)
    W[kn.C_KO] = f.observer_gain
    W[kn.C_BASE] = min(1.0, sc.simulation.control_period / f.baseline_time)
    W[kn.C_JUMP] = f.jump_tolerance
    W[kn.C_VSTOP] = f.stop_speed
    res = drives.encoder_resolution if (encoder and sc.sensors.quantize) else np.zeros(n)
    noise_std = sc.sensors.noise_std if encoder else np.zeros(n)
    W[kn.D_STOP] = np.maximum.reduce([4.0 * res, 6.0 * noise_std, np.full(n, 1e-6)])
    I[kn.I_STALL] = min(kn.H_ROWS, max(2, round(f.stall_window / sc.simulation.control_period)))
    W[kn.C_BLEND] = rc.blend_time
    W[kn.C_IKKP], W[kn.C_IKKD] = rc.ik_gains
    W[kn.C_IKDAMP] = rc.ik_damping
    W[kn.C_MARGIN] = rc.reach_margin
    I[kn.I_FDI] = int(f.enabled)
    I[kn.I_CONFIRM] = f.confirm
    I[kn.I_REFRACTORY] = max(1, round(2.5 / f.observer_gain / sc.simulation.control_period))
    I[kn.I_WINDOW] = max(1, round(f.window / sc.simulation.control_period))
    I[kn.I_RECONF] = int(rc.enabled)
    I[kn.I_METHOD] = 0 if rc.method == "auto" else 1
    I[kn.I_DECIM] = sc.simulation.decimation
    I[kn.I_KIND] = kn.KIND_NAMES.index(ctl.kind)
    I[kn.I_ENCODER] = int(encoder)
    I[kn.I_KNOWN_DRIVE] = int(ctl.known_drive)
    I[kn.I_N] = n
    I[kn.I_ADAPT] = int(ctl.kind == "adaptive")
    I[kn.I_FREEZE] = int(not ctl.adapt_while_saturated)
    kn.block(I, kn.IB_ADR, n)[:] = arm.position_sensor_adr
    kn.block(I, kn.IB_ACT, n)[:] = act

    d = mujoco.MjData(m)
    d.qpos[:] = q_des[0] + sc.initial_offset
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    log = np.zeros((steps, kn.log_width(n)))
    return ClosedLoop(sc, arm, m, d, drives, truth, W, I, ref, log, steps)


def simulate(scenario: Scenario, *, progress: Callable[[float], None] | None = None) -> SimResult:
    """Run one scenario in closed loop.

    Args:
        scenario: A validated scenario (:func:`ftcontrol.scenario.load_scenario`).
        progress: Called with the fraction done: 0 when stepping starts, then every
            :data:`CHUNK` physics steps.

    Returns:
        The result. Its time series have one row per physics step, from t = 0 to
        ``duration`` − timestep.

    Raises:
        SimulationDiverged: NaN, MuJoCo's bad-acceleration warning, or a joint faster than
            ``simulation.max_speed``; ``.result`` holds the rows up to then (incomplete).
        ConfigError: The model's integrator is RK4.
    """
    loop = prepare(scenario)
    return run(loop, progress=progress)


def run(loop: ClosedLoop, *, progress: Callable[[float], None] | None = None) -> SimResult:
    """Step a prepared loop to the end (or to divergence) and collect the result."""
    sc, m, d = loop.scenario, loop.model, loop.data
    steps = loop.steps
    _warm_up()
    message = ""
    bad = mujoco.mjtWarning.mjWARN_BADQACC
    if progress is not None:
        progress(0.0)
    start = time.perf_counter()
    mujoco.set_mjcb_control(loop.callback())
    pending = sorted(sc.faults, key=lambda f: f.time)
    fault_steps = [round(f.time / m.opt.timestep) for f in pending]
    try:
        done = 0
        while done < steps:
            while pending and fault_steps[0] <= done:
                _inject(loop, pending.pop(0))
                fault_steps.pop(0)
            chunk = min(CHUNK, steps - done, *(fault_steps[:1] and [fault_steps[0] - done]))
            mujoco.mj_step(m, d, chunk)
            done += chunk
            speed = float(np.max(np.abs(d.qvel)))
            if d.warning[bad].number > 0 or not math.isfinite(speed):
                message = f"simulation diverged near t = {d.time:.4f} s (non-finite acceleration)"
            elif speed > sc.simulation.max_speed:
                message = (
                    f"simulation diverged near t = {d.time:.4f} s: a joint reached {speed:.1f} "
                    f"rad/s, beyond simulation.max_speed = {sc.simulation.max_speed} rad/s"
                )
            if message:
                break
            if progress is not None:
                progress(done / steps)
    finally:
        mujoco.set_mjcb_control(None)
    wall = time.perf_counter() - start
    result = _collect(loop, wall, message)
    if message:
        raise SimulationDiverged(message, result)
    return result


def _inject(loop: ClosedLoop, fault: FaultConfig) -> None:
    """Apply a fault to the plant now (the controller is not told)."""
    j, W = fault.joint, loop.W
    if fault.type == "lock":
        engage_lock(loop.arm, loop.model, loop.data, j)
    elif fault.type == "free_swing":
        W[kn.PF_EFF, j] = 0.0
    elif fault.type == "loss_of_effectiveness":
        W[kn.PF_EFF, j] = fault.value
    elif fault.type == "stuck":
        W[kn.PF_STUCK_ON, j] = 1.0
        W[kn.PF_STUCK, j] = fault.value
    elif fault.type == "encoder_bias":
        W[kn.PF_BIAS, j] += fault.value
    elif fault.type == "encoder_frozen":
        W[kn.PF_FROZEN_ON, j] = 1.0
    else:  # the scenario validated the type; this is a programming error
        raise AssertionError(fault.type)


def _fault_text(f: FaultConfig, name: str) -> str:
    return {
        "lock": f"{name} locked",
        "free_swing": f"{name} actuator lost (free-swinging)",
        "loss_of_effectiveness": f"{name} actuator at {100 * f.value:.0f} % effectiveness",
        "stuck": f"{name} actuator stuck at {f.value:g} N·m",
        "encoder_bias": f"{name} encoder biased by {f.value:g} rad",
        "encoder_frozen": f"{name} encoder frozen",
    }[f.type]


def _collect(loop: ClosedLoop, wall: float, message: str) -> SimResult:
    arm, d, drives = loop.arm, loop.data, loop.drives
    n = arm.n
    act = arm.actuator_of_joint
    rows = int(loop.I[kn.I_STEP])
    cols = kn.log_columns(n)
    log = loop.log[:rows]
    # the last step's drive output, computed after its callback
    log[rows - 1, cols["tau_applied"]] = d.actuator_force[act] * drives.gear
    lim = drives.torque_peak * (1.0 - 1e-9)
    log[rows - 1, cols["saturated"]] = np.maximum(
        log[rows - 1, cols["saturated"]], np.abs(d.actuator_force[act]) >= lim
    )
    ref = loop.ref[:rows]
    params = arm.params
    q = log[:, cols["q"]].copy()
    q_des = ref[:, 0:n].copy()
    faults = [
        {"joint": f.joint, "type": f.type, "time": f.time, "value": f.value}
        for f in loop.scenario.faults
    ]
    diagnoses = _diagnoses(loop, rows)
    result = SimResult(
        scenario=loop.scenario.to_dict(),
        arm_name=arm.name,
        joint_names=arm.joint_names,
        param_names=tuple(f"m{j + 1}" for j in range(n)),
        t=log[:, 0].copy(),
        q=q,
        qd=log[:, cols["qd"]].copy(),
        q_meas=log[:, cols["q_meas"]].copy(),
        qd_est=log[:, cols["qd_est"]].copy(),
        q_des=q_des,
        qd_des=ref[:, n : 2 * n].copy(),
        qdd_des=ref[:, 2 * n : 3 * n].copy(),
        x=forward_kinematics_batch(params.length, q),
        x_des=forward_kinematics_batch(params.length, q_des),
        tau_cmd=log[:, cols["tau_cmd"]].copy(),
        tau_applied=log[:, cols["tau_applied"]].copy(),
        saturated=log[:, cols["saturated"]] > 0.5,
        phi_hat=log[:, cols["phi_hat"]].copy(),
        link_lengths=params.length.copy(),
        tau_limit=drives.joint_torque_limit,
        phi_true=loop.truth.mass.copy(),
        q_ref=log[:, cols["q_ref"]].copy(),
        residual=log[:, cols["residual"]].copy(),
        reachable=log[:, cols["reachable"]].ravel() > 0.5,
        thresholds=loop.W[kn.D_THETA].copy(),
        faults=faults,
        diagnoses=diagnoses,
        complete=not message,
        message=message,
        wall_time=wall,
        seed=loop.scenario.seed,
    )
    result.events = _events(result, loop)
    if message:
        result.events.append(Event(float(result.t[-1]), "diverged", message))
    return result


def _diagnosis_events(r: SimResult, loop: ClosedLoop, dg: dict) -> list[Event]:
    """The detection, diagnosis and reconfiguration events of one flagged joint."""
    j = dg["joint"]
    name = r.joint_names[j]
    truth = [f for f in r.faults if f["joint"] == j and f["time"] <= dg["detected_at"]]
    if truth:
        after = f", {1e3 * (dg['detected_at'] - truth[0]['time']):.0f} ms after the fault"
    else:
        after = " — FALSE ALARM: no fault on this joint"
    out = [
        Event(
            dg["detected_at"],
            "detection",
            f"{name}: residual beyond {r.thresholds[j]:.2f} N·m{after}",
            j,
        )
    ]
    if dg["diagnosed_at"] is None:
        return out
    what = dg["type"]
    if what == "loss_of_effectiveness":
        what += f" (k = {dg['parameter']:.2f})"
    elif what in ("stuck", "encoder_bias"):
        what += f" ({dg['parameter']:.4g})"
    verdict = ""
    if truth:
        ok = truth[0]["type"] == dg["type"]
        verdict = " (right)" if ok else f" (WRONG: it was {truth[0]['type']})"
    out.append(Event(dg["diagnosed_at"], "diagnosis", f"{name}: {what}{verdict}", j))
    if (
        dg["type"] == "lock"
        and loop.scenario.reconfiguration.enabled
        and (loop.I[kn.I_FT_JOINT] == j)
    ):
        method = "closed form, eq. 50-63" if loop.I[kn.I_METHOD_ACTIVE] == 0 else "Jacobian"
        out.append(
            Event(
                dg["diagnosed_at"],
                "reconfiguration",
                f"references recomputed around {name} locked at "
                f"{dg['parameter']:.4f} rad ({method})",
                j,
            )
        )
    return out


def _diagnoses(loop: ClosedLoop, rows: int) -> list[dict]:
    """What the detector concluded for each joint it flagged, from the kernel's state."""
    n, I, W, dt = loop.arm.n, loop.I, loop.W, loop.model.opt.timestep
    det = kn.block(I, kn.IB_DET, n)
    diag = kn.block(I, kn.IB_DIAG, n)
    kinds = kn.block(I, kn.IB_TYPE, n)
    out = []
    for j in range(n):
        if det[j] < 0 or det[j] >= rows:
            continue
        done = 0 <= diag[j] < rows
        out.append(
            {
                "joint": j,
                "detected_at": float(det[j] * dt),
                "diagnosed_at": float(diag[j] * dt) if done else None,
                "type": fdi.FAULT_NAMES[kinds[j]] if done else None,
                "parameter": float(W[kn.D_PARAM, j]) if done else None,
            }
        )
    return sorted(out, key=lambda dg: dg["detected_at"])


def _events(r: SimResult, loop: ClosedLoop) -> list[Event]:
    """Start, end, faults, detections, diagnoses, reconfiguration, unreachable targets, and
    every interval a drive spent saturated."""
    reconf = loop.scenario.reconfiguration.enabled
    ft = " with reconfiguration" if reconf and r.faults else ""
    events = [
        Event(
            0.0,
            "start",
            f"{r.scenario['name']}: {r.scenario['controller']['kind']} controller{ft} on "
            f"{r.arm_name}",
        )
    ]
    for f in loop.scenario.faults:
        if f.time <= r.t[-1]:
            events.append(Event(f.time, "fault", _fault_text(f, r.joint_names[f.joint]), f.joint))
    for dg in r.diagnoses:
        events.extend(_diagnosis_events(r, loop, dg))
    unreach = (~r.reachable).astype(np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], unreach, [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        t0, t1 = r.t[a], r.t[min(b, len(r.t) - 1)]
        events.append(
            Event(
                float(t0),
                "unreachable",
                f"path beyond the reduced arm's reach for {1e3 * (t1 - t0):.0f} ms: following "
                "the nearest reachable point",
            )
        )
    for j, name in enumerate(r.joint_names):
        sat = r.saturated[:, j].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], sat, [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            t0, t1 = r.t[a], r.t[min(b, len(r.t) - 1)]
            events.append(
                Event(float(t0), "saturation", f"{name} saturated for {1e3 * (t1 - t0):.0f} ms", j)
            )
    events.append(Event(float(r.t[-1]), "end", "run ends" if r.complete else r.message))
    events.sort(key=lambda e: e.t)
    return events
