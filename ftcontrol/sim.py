"""``simulate()``: one closed-loop run of a scenario, returning data and writing nothing.

:func:`prepare` builds the blocks of :mod:`ftcontrol.blocks` for a scenario and wires them
(:mod:`ftcontrol.blocks.diagram`); :func:`run` installs the diagram as MuJoCo's control callback
(native when every block is Numba-compiled, Python otherwise), steps the model, injects the
scenario's faults into the plant at their times, and collects the result. The callback is
process-wide, so it is always removed when the run ends, also when it raises.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ftcontrol.arm import Arm, load_arm, set_payload
from ftcontrol.blocks import diagram as dg
from ftcontrol.blocks import logger as lg
from ftcontrol.blocks import native, registry
from ftcontrol.blocks.plant import clear, inject, plant_state
from ftcontrol.blocks.protocol import (
    FAULT_NAMES,
    Block,
    Controller,
    Detector,
    Nominal,
    PluginError,
    Supervisor,
    block_name,
    check_thresholds,
)
from ftcontrol.blocks.reference import (
    TaskReference,
    build_trajectory,
    path_samples,
    reference_state,
)
from ftcontrol.blocks.sensors import SpeedEstimator, encoder_state
from ftcontrol.drives import DriveParams
from ftcontrol.dynamics.serial import SerialChain, serial_chain, tool_path, tool_pose_path
from ftcontrol.errors import ConfigError, SimulationDiverged
from ftcontrol.kinematics import forward_kinematics_batch
from ftcontrol.params import PlanarChainParams, planar_chain_params
from ftcontrol.result import Event, SimResult, plain
from ftcontrol.scenario import FaultConfig, Scenario, range_excursions
from ftcontrol.trajectory import cartesian_reference

#: Physics steps between two checks for divergence (and progress reports).
CHUNK = 100
#: How long a run waits for another run of this process to release MuJoCo's callback [s].
LOCK_TIMEOUT = 600.0


@dataclass
class ClosedLoop:
    """One run, ready to step: the plant (model copy, data, faults), the blocks and the wiring.

    Built by :func:`prepare`; :func:`run` steps it and returns the result. The benchmark uses
    the same object to time the closed loop against the bare model.

    Attributes:
        scenario, arm: What is run.
        model, data: The plant's MuJoCo model copy and data (the truth).
        drives: The simulated drives.
        truth: The plant's link parameters (a payload included): the planar parameters, or
            the serial chain of a spatial arm (both have ``mass``).
        nominal: What the deciding blocks know (:class:`ftcontrol.blocks.Nominal`).
        controller, detector, supervisor: The deciding blocks.
        diagram: The blocks wired by their signals, with their records
            (:class:`ftcontrol.blocks.diagram.Diagram`).
        arrays: The plant's and the recorder's arrays after MuJoCo's seven
            (:data:`ftcontrol.blocks.diagram.ARRAYS`' order).
        steps: Physics steps of the run.
    """

    scenario: Scenario
    arm: Arm
    model: mujoco.MjModel
    data: mujoco.MjData
    drives: DriveParams
    truth: PlanarChainParams | SerialChain
    nominal: Nominal
    controller: Controller
    detector: Detector
    supervisor: Supervisor
    diagram: dg.Diagram
    arrays: dict[str, Any]
    steps: int

    @property
    def native(self) -> bool:
        """Whether the loop runs as a native callback (every hook Numba-compiled)."""
        return self.diagram.native

    def args(self) -> tuple:
        """The step's arrays (:data:`ftcontrol.blocks.diagram.ARRAYS`), MuJoCo's first."""
        d = self.data
        return (
            d.sensordata, d.qvel, d.actuator_force, d.ctrl, d.qpos, d.eq_active,
            self.model.eq_data, *self.arrays.values(),
        )  # fmt: skip

    def callback(self) -> Any:
        """What to install with ``mujoco.set_mjcb_control``: a native cfunc's ``ctypes``, or
        a :class:`~ftcontrol.blocks.diagram.PythonCallback`."""
        if self.native:
            return native.native_callback(self.diagram, self.args()).ctypes
        step, err = dg.python_step(self.diagram)
        return dg.PythonCallback(step, self.args(), err)

    @property
    def step_count(self) -> int:
        """Physics steps done so far."""
        return int(self.arrays["L"][dg.LP_STEP])


def _given_or_built(
    role: str,
    given: BlockArg,
    base: type[Block],
    nominal: Nominal,
    kind: str,
    params: dict[str, Any],
) -> Any:
    """The block of a role: the caller's (or built by the caller's function), else the
    scenario's kind built with its parameters; checked to be of the role."""
    try:
        if given is None:
            block = registry(role).resolve(kind, f"{role}.kind")(nominal, params)
        elif isinstance(given, Block):
            block = given
        else:
            block = given(nominal)
    except (ConfigError, PluginError):
        raise
    except Exception as exc:
        what = kind if given is None else repr(given)
        raise PluginError(f"{role} {what} could not be built: {type(exc).__name__}: {exc}") from exc
    if not isinstance(block, base):
        raise PluginError(f"the {role} must be a ftcontrol.blocks.{base.__name__}, got {block!r}")
    if isinstance(block, Detector):
        block.thresholds = check_thresholds(block, nominal.n, f"detector {block_name(block)!r}")
    return block


#: A block given to :func:`prepare`: built already, or built from the run's Nominal.
BlockArg = Block | Callable[[Nominal], Block] | None


def prepare(scenario: Scenario, *, controller: BlockArg = None, detector: BlockArg = None,
            supervisor: BlockArg = None) -> ClosedLoop:  # fmt: skip
    """Build the plant, the blocks and the wiring of one run.

    Args:
        scenario: A validated scenario.
        controller, detector, supervisor: Blocks of the caller's (Python API), in place of the
            scenario's ``[controller]`` / ``[fdi]`` / ``[supervisor]`` kinds: a block, or
            a function of the run's :class:`~ftcontrol.blocks.Nominal` that builds one, e.g.
            ``lambda nominal: MyController(nominal, {"kp": 100.0})``.

    Raises:
        ConfigError: The model's integrator is RK4 (it calls the callback 4 times a step).
        PluginError: A block could not be built.
    """
    sc = scenario
    arm = load_arm(sc.model, equip=sc.equip)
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
    planar = arm.is_planar
    params = arm.params if planar else None  # what the controller knows: the nominal model
    chain = arm.chain
    truth: PlanarChainParams | SerialChain = arm.params if planar else chain
    drives = DriveParams.from_model(arm, m)  # before the payload: the drives' data sheet
    if sc.plant.payload_mass is not None:
        set_payload(m, sc.plant.payload_mass)
        label = f"{arm.path} with a {sc.plant.payload_mass} kg payload"
        truth = planar_chain_params(m, label) if planar else serial_chain(m, label)
    n = arm.n
    dt = m.opt.timestep
    tc = sc.simulation.control_period
    steps = round(sc.duration / dt)
    t = np.arange(steps) * dt
    trajectory = build_trajectory(sc.trajectory.kind, sc.trajectory.spec, arm)
    q_des, qd_des, qdd_des = trajectory.evaluate(t)
    encoder = sc.sensors.kind == "encoder"
    quantized = encoder and sc.sensors.quantize
    noise = np.random.default_rng(sc.seed).normal(0.0, 1.0, (steps, n))
    noise *= sc.sensors.noise_std if encoder else 0.0
    if params is not None:
        x_des = cartesian_reference(params.length, q_des, qd_des, qdd_des)
    else:  # the tool point, then the orientation the pose task follows
        pose = np.empty((len(q_des), 15))
        tool_pose_path(
            chain.K, chain.tool, *(np.ascontiguousarray(a) for a in (q_des, qd_des, qdd_des)), pose
        )
        x_des = (*tool_positions(chain, q_des, qd_des, qdd_des), pose)
    table = np.ascontiguousarray(np.hstack([q_des, qd_des, qdd_des, *x_des]))

    nominal = Nominal(
        arm_name=arm.name,
        joint_names=arm.joint_names,
        params=params,
        model=arm.model.__copy__(),
        torque_limit=drives.joint_torque_limit,
        rated_torque_limit=DriveParams.from_model(arm).joint_torque_limit,
        gear=drives.gear.copy(),
        torque_peak=drives.torque_peak.copy(),
        drive_time_constant=drives.time_constant.copy(),
        encoder_resolution=drives.encoder_resolution if quantized else np.zeros(n),
        noise_std=sc.sensors.noise_std.copy() if encoder else np.zeros(n),
        timestep=dt,
        control_period=tc,
        velocity_cutoff=sc.sensors.velocity_cutoff,
        ideal_sensors=not encoder,
        q_start=q_des[0].copy(),
        brake_delay=sc.drives.brake_delay,
        chain=chain,
    )
    controller = _given_or_built(
        "controller", controller, Controller, nominal, sc.controller.kind, sc.controller.params
    )
    detector = _given_or_built("detector", detector, Detector, nominal, sc.fdi.kind, sc.fdi.params)
    supervisor = _given_or_built(
        "supervisor", supervisor, Supervisor, nominal, sc.supervisor.kind, sc.supervisor.params
    )
    rc = sc.reference
    ref_f, ref_i = reference_state(
        params.length if params is not None else np.zeros(n),
        tc,
        method=rc.method,
        blend_time=rc.blend_time,
        ik_gains=rc.ik_gains,
        ik_damping=rc.ik_damping,
        reach_margin=rc.reach_margin,
        chain=None if planar else chain,
        vmax=_speed_caps(arm, drives),
        ranges=np.array(m.jnt_range[:n], dtype=float),
        task=rc.task,
        orientation_margin=rc.orientation_margin,
        torque_limit=nominal.torque_limit,
    )
    blocks = {
        "estimator": SpeedEstimator(nominal, {}),
        "reference": TaskReference(
            nominal, (ref_f, ref_i), path_samples(table, n, dt, spatial=not planar)
        ),
        "controller": controller,
        "detector": detector,
        "supervisor": supervisor,
    }
    diagram = dg.build(blocks, n, table.shape[1], dt, tc, fdi=sc.fdi.enabled)
    masses = _initial_masses(controller, n)
    diagram.parts["controller"].out[0]["masses"] = masses
    qadr = m.jnt_qposadr[:n].copy()
    pl, idx = plant_state(
        drives,
        arm.position_sensor_adr,
        act,
        np.asarray(arm.lock_equality, dtype=np.int64),
        qadr,
        m.qpos0[qadr],
        round(sc.drives.brake_delay / dt),
    )
    L = np.zeros(dg.LP_ROWS, dtype=np.int64)
    L[dg.LP_DECIM] = sc.simulation.decimation
    L[dg.LP_FDI] = int(sc.fdi.enabled)
    arrays = {
        "L": L,
        "pl": pl,
        "idx": idx,
        "enc": encoder_state(n, nominal.encoder_resolution, encoder),
        "noise": noise,
        "table": table,
        "log": np.zeros((steps, lg.log_width(n))),
    }
    d = mujoco.MjData(m)
    d.qpos[:] = q_des[0] + sc.initial_offset
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    return ClosedLoop(
        sc,
        arm,
        m,
        d,
        drives,
        truth,
        nominal,
        controller,
        detector,
        supervisor,
        diagram,
        arrays,
        steps,
    )


def _initial_masses(controller: Controller, n: int) -> np.ndarray:
    """The controller's starting masses [kg] (n,), checked.

    Raises:
        PluginError: Not n finite numbers.
    """
    name = f"controller {block_name(controller)!r}"
    try:
        masses = np.asarray(controller.initial_masses(), dtype=float)
    except Exception as exc:  # the plug-in's own failure, named
        raise PluginError(f"{name}: initial_masses() raised {type(exc).__name__}: {exc}") from exc
    if masses.shape != (n,) or not np.all(np.isfinite(masses)):
        raise PluginError(
            f"{name}: initial_masses() gave {masses.tolist()}; expected ({n},) finite masses [kg]"
        )
    return masses


def _speed_caps(arm: Arm, drives: DriveParams) -> np.ndarray:
    """The fastest a re-planned reference may move each joint [rad/s] (n,): the drives'
    no-load speed, or the arm's ``joint_speed_limit`` custom numeric where it has one."""
    caps = np.array(drives.no_load_speed, dtype=float)
    if mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_NUMERIC, "joint_speed_limit") >= 0:
        caps = np.minimum(caps, arm.numeric("joint_speed_limit")[: arm.n])
    return caps


def tool_positions(
    chain: SerialChain, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tool point's x, ẋ, ẍ [m, m/s, m/s²] (T, 3) along joint trajectories (T, n)."""
    shape = (q.shape[0], 3)
    x, xd, xdd = np.empty(shape), np.empty(shape), np.empty(shape)
    tool_path(chain.K, chain.tool, *(np.ascontiguousarray(a) for a in (q, qd, qdd)), x, xd, xdd)
    return x, xd, xdd


def chain_lengths(chain: SerialChain) -> np.ndarray:
    """Distances [m] (n,) from each joint's anchor to the next one's (the last: to the tool),
    at q0; their sum bounds the reach."""
    r = chain.K[1:, 1:4]
    return np.array([*np.linalg.norm(r, axis=1), float(np.linalg.norm(chain.tool))])


#: A run whose arrays :func:`run_cost` estimates above this is refused unless allowed [bytes].
MAX_RUN_BYTES = 2 * 1024**3
#: ... or whose stepping it estimates longer than this [s] (at :data:`STEP_COST_S` a step).
MAX_RUN_SECONDS = 600.0
#: The estimate's cost of one physics step [s]: above what this machine measures for the
#: bundled arms (4–10 µs), so that the estimate errs long.
STEP_COST_S = 2e-5


@dataclass(frozen=True)
class RunCost:
    """What a run will take, estimated before anything is allocated.

    Attributes:
        steps: Physics steps.
        bytes: The arrays it allocates (the reference table, the log, the result) [bytes].
        seconds: Stepping time at :data:`STEP_COST_S` a step [s].
    """

    steps: int
    bytes: int
    seconds: float

    def describe(self) -> str:
        return (
            f"{self.steps:,} physics steps, about {self.bytes / 2**30:.3g} GiB of arrays and "
            f"{self.seconds:.3g} s of stepping"
        )


def run_cost(scenario: Scenario) -> RunCost:
    """Estimate a run's steps, memory and time from its scenario alone (the model's joint
    count; nothing allocated)."""
    arm = load_arm(scenario.model, equip=scenario.equip)
    n = arm.n
    steps = max(1, round(scenario.duration / scenario.simulation.timestep))
    p = 10 * n  # at most ten parameters a link
    # the result's series (13 n + p + 8 floats a row), the log, the reference table, noise
    per_row = 13 * n + p + 8 + lg.log_width(n) + (3 * n + 24) + n
    return RunCost(steps, 8 * per_row * steps, steps * STEP_COST_S)


def check_run_cost(scenario: Scenario) -> RunCost:
    """:func:`run_cost`, refused when above :data:`MAX_RUN_BYTES` or :data:`MAX_RUN_SECONDS`.

    Raises:
        ConfigError: The estimate, the limit, and how to go on (``allow_large``, ``--yes``).
    """
    cost = run_cost(scenario)
    if cost.bytes > MAX_RUN_BYTES or cost.seconds > MAX_RUN_SECONDS:
        raise ConfigError(
            f"scenario {scenario.name!r} (duration {scenario.duration:g} s, timestep "
            f"{scenario.simulation.timestep:g} s) would take {cost.describe()}: more than the "
            f"limits of {MAX_RUN_BYTES / 2**30:g} GiB and {MAX_RUN_SECONDS:g} s; shorten the "
            "duration or lengthen the timestep, or pass --yes (allow_large=True) to run it"
        )
    return cost


def _check_scenario(scenario: object) -> None:
    """A Scenario (its values are checked when it is made, replaced ones too)."""
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            "simulate takes a Scenario (load_scenario(path) or parse_scenario(data)), got "
            f"{type(scenario).__name__}"
        )


def simulate(
    scenario: Scenario,
    *,
    progress: Callable[[float], None] | None = None,
    allow_large: bool = False,
) -> SimResult:
    """Run one scenario in closed loop.

    Args:
        scenario: A validated scenario (:func:`ftcontrol.scenario.load_scenario`).
        progress: Called with the fraction done: 0 when stepping starts, then every
            :data:`CHUNK` physics steps.
        allow_large: Run even when :func:`run_cost` is beyond the limits
            (:data:`MAX_RUN_BYTES`, :data:`MAX_RUN_SECONDS`).

    Returns:
        The result. Its time series have one row per physics step, from t = 0 to
        ``duration`` − timestep.

    Raises:
        SimulationDiverged: NaN, MuJoCo's bad-acceleration warning, or a joint faster than
            ``simulation.max_speed``; ``.result`` holds the rows up to then (incomplete).
        ConfigError: The model's integrator is RK4, or the run is beyond the limits
            (:func:`check_run_cost`) without ``allow_large``.
    """
    _check_scenario(scenario)
    if not allow_large:
        check_run_cost(scenario)
    loop = prepare(scenario)
    return run(loop, progress=progress)


def run(loop: ClosedLoop, *, progress: Callable[[float], None] | None = None) -> SimResult:
    """Step a prepared loop to the end (or to divergence, or a block's failure) and collect
    the result.

    Raises:
        SimulationDiverged: See :func:`simulate`.
        PluginError: A block failed in a step (it raised, or wrote a non-finite torque or
            residual, or an unknown fault code); ``.result`` holds the rows before that step.
            Without ``.result`` (None): no step failed, MuJoCo's callback was held by
            another run of the process.
        KeyboardInterrupt: Interrupted (Ctrl-C, or ``ftcontrol``'s SIGTERM handler); the
            callback is removed, nothing is collected.
    """
    sc, m, d = loop.scenario, loop.model, loop.data
    steps = loop.steps
    message = ""
    bad = mujoco.mjtWarning.mjWARN_BADQACC
    if not native.RUN_LOCK.acquire(timeout=LOCK_TIMEOUT):
        raise PluginError(
            f"another closed-loop run of this process held MuJoCo's control callback for "
            f"{LOCK_TIMEOUT:g} s; runs of one process go one at a time"
        )
    try:
        cb = loop.callback()  # compiled (once per process) before the clock starts
        if progress is not None:
            progress(0.0)
        start = time.perf_counter()
        mujoco.set_mjcb_control(cb)
        # (step, 0: inject / 1: clear, fault), in time order; an end after a start
        pending = sorted(
            [(round(f.time / m.opt.timestep), 0, i, f) for i, f in enumerate(sc.faults)]
            + [
                (round((f.time + f.duration) / m.opt.timestep), 1, i, f)
                for i, f in enumerate(sc.faults)
                if f.duration is not None
            ]
        )
        L = loop.arrays["L"]
        pl, enc = loop.arrays["pl"], loop.arrays["enc"]
        try:
            done = 0
            while done < steps:
                while pending and pending[0][0] <= done:
                    _, end, _, f = pending.pop(0)
                    (clear if end else inject)(f, loop.arm, m, d, pl, enc)
                chunk = min(CHUNK, steps - done, *(pending[:1] and [pending[0][0] - done]))
                # A signal's KeyboardInterrupt raised in a Python hook leaves mj_step at once
                # (the finally below removes the callback); with a native callback it is
                # raised after the chunk. A Numba hook that never returns cannot be
                # interrupted: Python never runs again in this thread (ftcontrol.cli's
                # watchdog ends such a process 3 s after SIGINT / SIGTERM).
                mujoco.mj_step(m, d, chunk)
                done += chunk
                if L[dg.LP_STATUS] != dg.STATUS_OK:
                    break
                speed = float(np.max(np.abs(d.qvel)))
                if d.warning[bad].number > 0 or not math.isfinite(speed):
                    message = (
                        f"simulation diverged near t = {d.time:.4f} s (non-finite acceleration)"
                    )
                elif speed > sc.simulation.max_speed:
                    message = (
                        f"simulation diverged near t = {d.time:.4f} s: a joint reached "
                        f"{speed:.1f} rad/s, beyond simulation.max_speed = "
                        f"{sc.simulation.max_speed} rad/s"
                    )
                if message:
                    break
                if progress is not None:
                    progress(done / steps)
        finally:
            mujoco.set_mjcb_control(None)
        wall = time.perf_counter() - start
    finally:
        native.RUN_LOCK.release()
    failure = _failure(loop, cb)
    result = _collect(loop, wall, failure or message)
    if failure:
        raise PluginError(failure, result)
    if message:
        raise SimulationDiverged(message, result)
    return result


def _failure(loop: ClosedLoop, cb: Any) -> str:
    """What a failed step did, naming the block, the hook and the step (empty: no failure)."""
    L = loop.arrays["L"]
    what = dg.failure_text(loop.diagram, L, getattr(cb, "error", None))
    if not what:
        return ""
    k = int(L[dg.LP_STATUS_STEP])
    t = k * loop.model.opt.timestep
    return (
        f"{what} at t = {t:.4f} s (step {k}); the callback was removed and the result holds "
        "the steps before it"
    )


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
    rows = loop.step_count
    cols = lg.log_columns(n)
    log = loop.arrays["log"][:rows]
    if rows > 0 and (rows == loop.steps or loop.arrays["L"][dg.LP_STATUS] == dg.STATUS_OK):
        # the last step's drive output, computed after its callback
        log[rows - 1, cols["tau_applied"]] = d.actuator_force[act] * drives.gear
        lim = drives.torque_peak * (1.0 - 1e-9)
        log[rows - 1, cols["saturated"]] = np.maximum(
            log[rows - 1, cols["saturated"]], np.abs(d.actuator_force[act]) >= lim
        )
    ref = loop.arrays["table"][:rows]
    q = log[:, cols["q"]].copy()
    q_des = ref[:, 0:n].copy()
    if arm.is_planar:
        lengths = arm.params.length.copy()
        x, x_des = forward_kinematics_batch(lengths, q), forward_kinematics_batch(lengths, q_des)
    else:
        zero = np.zeros_like(q)
        x = tool_positions(arm.chain, q, zero, zero)[0]
        x_des = ref[:, 3 * n : 3 * n + 3].copy()
        lengths = chain_lengths(arm.chain)
    faults = [
        {"joint": f.joint, "type": f.type, "time": f.time, "value": f.value}
        | ({} if f.duration is None else {"duration": f.duration})
        for f in loop.scenario.faults
    ]
    diagnoses = _diagnoses(log, cols, loop.model.opt.timestep)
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
        x=x,
        x_des=x_des,
        tau_cmd=log[:, cols["tau_cmd"]].copy(),
        tau_applied=log[:, cols["tau_applied"]].copy(),
        saturated=log[:, cols["saturated"]] > 0.5,
        phi_hat=log[:, cols["phi_hat"]].copy(),
        link_lengths=lengths,
        tau_limit=drives.joint_torque_limit,
        phi_true=loop.truth.mass.copy(),
        q_ref=log[:, cols["q_ref"]].copy(),
        residual=log[:, cols["residual"]].copy(),
        reachable=log[:, cols["reachable"]].ravel() > 0.5,
        thresholds=np.asarray(loop.detector.thresholds, dtype=float).copy(),
        mode=log[:, cols["mode"]].astype(np.int8),
        residual_unit=str(type(loop.detector).residual_unit),
        blocks=_blocks_of(loop),
        faults=faults,
        diagnoses=diagnoses,
        complete=not message,
        message=message,
        wall_time=wall,
        seed=loop.scenario.seed,
    )
    result.events = _events(result, loop)
    if message:
        result.events.append(Event(_last_time(result), "diverged", message))
    return result


def _last_time(r: SimResult) -> float:
    """The time of the result's last row [s]; 0 for a result without rows (a failed step 0)."""
    return float(r.t[-1]) if len(r.t) else 0.0


def _blocks_of(loop: ClosedLoop) -> dict[str, dict[str, Any]]:
    """The deciding blocks that ran, by role: kind (:func:`block_name`) and the values of
    their declared parameters as JSON-safe data (what their ``params`` record got: the
    validated value, or the declaration's default; a vector's broadcast to (n,))."""
    n = loop.arm.n
    out: dict[str, dict[str, Any]] = {}
    for role in ("controller", "detector", "supervisor"):
        block: Block = getattr(loop, role)
        config = getattr(block, "config", None) or {}  # a block that skipped Block.__init__
        params: dict[str, Any] = {}
        for key, p in type(block).params.items():
            value = config.get(key, p.default)
            if p.type == "vector" and value is not None and np.ndim(value) == 0:
                value = np.full(n, float(value))
            params[key] = value
        out[role] = {"kind": block_name(block), "params": plain(params)}
    return out


def _diagnosis_events(r: SimResult, dg: dict) -> list[Event]:
    """The detection, diagnosis and withdrawal events of one diagnosis."""
    j = dg["joint"]
    name = r.joint_names[j]
    truth = [f for f in r.faults if f["joint"] == j and f["time"] <= dg["detected_at"]]
    if truth:
        after = f", {1e3 * (dg['detected_at'] - truth[-1]['time']):.0f} ms after the fault"
    else:
        after = " — FALSE ALARM: no fault on this joint"
    out = []
    if not dg["revises"]:
        out.append(
            Event(
                dg["detected_at"],
                "detection",
                f"{name}: residual beyond {r.thresholds[j]:.2f} {r.residual_unit}{after}",
                j,
            )
        )
    what = dg["type"]
    if what == "loss_of_effectiveness":
        what += f" (k = {dg['parameter']:.2f}"
        if dg["final_parameter"] != dg["parameter"]:
            what += f", refined to {dg['final_parameter']:.2f}"
        what += ")"
    elif what in ("stuck", "encoder_bias", "lock"):
        what += f" ({dg['parameter']:.4g})"
    verdict = ""
    if truth:
        ok = truth[-1]["type"] == dg["type"]
        verdict = " (right)" if ok else f" (WRONG: it was {truth[-1]['type']})"
    out.append(Event(dg["diagnosed_at"], "diagnosis", f"{name}: {what}{verdict}", j))
    if dg["ended"] is not None:
        out.append(Event(dg["ended_at"], "withdrawal", f"{name}: {dg['type']} {dg['ended']}", j))
    return out


def _diagnoses(log: np.ndarray, cols: dict[str, slice], dt: float) -> list[dict]:
    """Every diagnosis the detector made, from the logged diagnosis table: one per stretch of
    rows in which a joint held the same diagnosis (a withdrawn or revised one included)."""
    code = log[:, cols["diagnosis"]].astype(np.int64)
    det = log[:, cols["detected_step"]]
    par = log[:, cols["diagnosis_param"]]
    rows, n = code.shape
    out: list[dict] = []
    if rows == 0:  # a run that failed in its first step: nothing diagnosed
        return out
    for j in range(n):
        key = np.stack([code[:, j], det[:, j]], axis=1)
        change = np.flatnonzero(np.any(np.diff(key, axis=0) != 0, axis=1)) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [rows]])
        for a, b in zip(starts, ends, strict=True):
            if code[a, j] == 0:
                continue
            revises = a > 0 and code[a - 1, j] != 0  # a revision of the previous diagnosis
            ended = None
            if b < rows:
                ended = "withdrawn" if code[b, j] == 0 else "revised"
            out.append(
                {
                    "joint": j,
                    "detected_at": float(det[a, j] * dt),
                    "diagnosed_at": float(a * dt),
                    "type": FAULT_NAMES[code[a, j]],
                    "parameter": float(par[a, j]),
                    "final_parameter": float(par[b - 1, j]),
                    "ended_at": float(b * dt) if ended else None,
                    "ended": ended,
                    "revises": bool(revises),
                }
            )
    return sorted(out, key=lambda dg: (dg["diagnosed_at"], dg["joint"]))


def _mode_events(r: SimResult, loop: ClosedLoop) -> list[Event]:
    """What the supervisor did, from its logged modes: each change of a joint's mode."""
    from ftcontrol.blocks.protocol import ACC_HELD, ACC_SAFE_STOP, ACCOMMODATIONS
    from ftcontrol.blocks.reference import MODE_NAMES

    ref_mode = loop.arrays["log"][: len(r.t), lg.log_columns(r.n)["ref_mode"]].ravel()

    out: list[Event] = []
    if len(r.mode) == 0:
        return out
    stop = np.flatnonzero(np.any(r.mode == ACC_SAFE_STOP, axis=1))
    if len(stop):
        out.append(
            Event(
                float(r.t[stop[0]]),
                "safe_stop",
                "safe stop: the task is no longer feasible (or a joint's position is unknown); "
                "the arm comes to rest, then every brake holds",
            )
        )
    for j, name in enumerate(r.joint_names):
        m = r.mode[:, j]
        for a in np.flatnonzero(np.diff(m) != 0) + 1:
            new = int(m[a])
            if new == ACC_SAFE_STOP:
                continue
            text = f"{name}: {ACCOMMODATIONS[int(m[a - 1])]} → {ACCOMMODATIONS[new]}"
            if new == ACC_HELD:
                method = MODE_NAMES[int(ref_mode[min(a + 1, len(ref_mode) - 1)])]
                text += f" (its drive given up, the references re-planned around it: {method})"
            out.append(Event(float(r.t[a]), "reconfiguration", text, j))
    return out


def _events(r: SimResult, loop: ClosedLoop) -> list[Event]:
    """Start, end, faults, detections, diagnoses, reconfiguration, unreachable targets, and
    every interval a drive spent saturated."""
    reconf = r.blocks["supervisor"]["params"].get("enabled", True)  # the supervisor that ran
    ft = " with reconfiguration" if reconf and r.faults else ""
    events = [
        Event(
            0.0,
            "start",
            f"{r.scenario['name']}: {r.scenario['controller']['kind']} controller{ft} on "
            f"{r.arm_name}",
        )
    ]
    t_end = _last_time(r)
    rows = len(r.t)
    for f in loop.scenario.faults:
        if rows and f.time <= t_end:
            text = _fault_text(f, r.joint_names[f.joint])
            if f.duration is not None:
                text += f" for {1e3 * f.duration:g} ms"
                end = f.time + f.duration
                if end <= t_end:
                    events.append(Event(end, "fault_end", f"{text}: over", f.joint))
            events.append(Event(f.time, "fault", text, f.joint))
    if rows and loop.scenario.simulation.outside_joint_range == "allow":
        m = loop.arm.model
        for j, t_out, q_out in range_excursions(m, r.t, r.q_des):
            lo, hi = m.jnt_range[j]
            events.append(
                Event(
                    t_out,
                    "outside_range",
                    f"{r.joint_names[j]}'s desired angle {q_out:.6g} leaves its range "
                    f"[{lo:g}, {hi:g}] (allowed by simulation.outside_joint_range)",
                    j,
                )
            )
    if (
        rows
        and loop.scenario.simulation.beyond_drive_limits == "allow"
        and loop.scenario.drives.saturation
    ):
        from ftcontrol.demand import beyond_drives

        for e in beyond_drives(loop.arm, r.t, r.q_des, r.qd_des, r.qdd_des):
            text = e.text(r.joint_names[e.joint])
            events.append(
                Event(
                    e.t,
                    "beyond_drives",
                    f"{text} (allowed by simulation.beyond_drive_limits)",
                    e.joint,
                )
            )
    for diag in r.diagnoses:
        events.extend(_diagnosis_events(r, diag))
    events.extend(_mode_events(r, loop))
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
    events.append(Event(t_end, "end", "run ends" if r.complete else r.message))
    events.sort(key=lambda e: e.t)
    return events
