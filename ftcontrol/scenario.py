"""Scenario files (TOML): what to simulate, validated before anything runs.

A scenario names a model, a trajectory, a controller with its gains, drive and sensor options,
a duration and a seed. :func:`load_scenario` checks every key and value and raises
:class:`~ftcontrol.errors.ConfigError` naming the key, the value and what is allowed: unknown
keys, wrong types, missing required values, gains that are not positive definite, a control
period that is not a whole number of physics steps, unknown model or trajectory kinds.

Diagonal gain matrices (Λ, K_v, Γ, K_p, K_d) are given as a list of their diagonal, or as one
number for all. Units: SI (s, rad, N·m, kg).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.arm import Arm, load_arm
from ftcontrol.blocks.protocol import FAULT_NAMES
from ftcontrol.errors import ConfigError, FtcontrolError, ModelStructureError
from ftcontrol.trajectory import QuinticSpline

#: The fault types a scenario may inject (the detector's names, without "none" and "unknown").
FAULT_TYPES = tuple(name for name in FAULT_NAMES if name not in ("none", "unknown"))
#: The parameter key each fault type takes (None: no parameter).
FAULT_PARAMETER = {
    "lock": None,
    "free_swing": None,
    "loss_of_effectiveness": "effectiveness",
    "stuck": "torque",
    "encoder_bias": "bias",
    "encoder_frozen": None,
}
#: How the reference re-plans around a held joint (``[reference] method``).
REFERENCE_METHODS = ("auto", "jacobian")
#: A spatial arm's task after a lock: the tool point (3D) or its full pose (6D).
REFERENCE_TASKS = ("position", "pose")
#: The supervisor of a ``[supervisor]`` table without a kind: the bundled one.
DEFAULT_SUPERVISOR = "reconfigure"
#: The old table that held both the supervisor's and the reference's keys (still read).
OLD_TABLE = "reconfiguration"
TRAJECTORY_KINDS = ("quintic", "minimum_jerk", "sinusoids", "fault_tolerant_redundancy")
SENSOR_KINDS = ("encoder", "ideal")
#: ``simulation.outside_joint_range``: refuse a desired trajectory that leaves a joint's
#: range (the model's ``range`` of a limited joint), or run it (marked in the events and
#: the metrics).
OUTSIDE_RANGE = ("refuse", "allow")
#: ``simulation.beyond_drive_limits``: refuse a desired trajectory beyond the drives' reach
#: (:mod:`ftcontrol.demand`: faster than a drive's no-load speed, or asking more than
#: :data:`~ftcontrol.demand.DEMAND_LIMIT` times its torque-speed envelope), or run it (marked).
BEYOND_DRIVES = ("refuse", "allow")
#: The coarsest physics step, as a multiple of the fastest drive's electrical time constant
#: L/R, with the electrical dynamics on. MuJoCo integrates the current exactly over a step,
#: but with the speed (the back-EMF) of the step's start: a longer step leaves the drive's lag
#: unresolved and changes the answer (``bench/timestep_resolution.py``: the planar arm's
#: nominal RMS path error moves by 4 % at 2.5 L/R, 37 % at 10 L/R). The bundled arms run at
#: 1.25 L/R or less.
MAX_STEP_PER_TIME_CONSTANT = 2.0
#: The most instants of a trajectory the drive-reach check evaluates (inverse dynamics at
#: each: about 5 µs an instant).
MAX_DEMAND_SAMPLES = 20_000
#: The most instants of a trajectory the joint-range check evaluates.
MAX_RANGE_SAMPLES = 200_000


def _has_text(val: Any) -> bool:
    """``val`` holds a string at any depth (numpy would turn ``"3"`` into 3.0)."""
    if isinstance(val, str | bytes):
        return True
    return isinstance(val, list | tuple) and any(_has_text(v) for v in val)


class _Table:
    """A TOML table being validated: every read is checked and recorded; leftovers are errors.

    With an ``errors`` list (shared by the tables of one document), a wrong value is recorded
    there and a stand-in returned (its default, or a harmless value), so that one pass finds
    every error of the document; without, the first raises.
    """

    def __init__(
        self, data: Any, where: str, errors: list[str] | None = None, doc: str = "scenario"
    ) -> None:
        self.where = where
        self.errors = errors
        self.doc = doc  # what the document is, named where a top-level key is at fault
        self.used: set[str] = set()
        if not isinstance(data, Mapping):
            self._fail(f"{where or 'the ' + doc} must be a table, got {type(data).__name__}")
            data = {}
        self.data = dict(data)

    def _fail(self, message: str) -> None:
        if self.errors is None:
            raise ConfigError(message)
        self.errors.append(message)

    def key(self, key: str) -> str:
        """The key's full name, as a file writes it (``simulation.timestep``, ``duration``)."""
        return f"{self.where}.{key}" if self.where else key

    def _get(self, key: str, required: bool) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                self._fail(f"{self.where or self.doc}: missing required key {key!r}")
            return None
        return self.data[key]

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        required: bool = False,
        positive: bool = False,
        minimum: float | None = None,
    ) -> float:
        val = self._get(key, required)
        stand_in = default if default is not None else max(1.0, minimum or 0.0)
        if val is None:
            return default if not required else stand_in  # type: ignore[return-value]
        name = self.key(key)
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
            self._fail(f"{name} must be a finite number, got {val!r}")
            return stand_in
        if positive and val <= 0:
            self._fail(f"{name} must be > 0, got {val!r}")
            return stand_in
        if minimum is not None and val < minimum:
            self._fail(f"{name} must be ≥ {minimum}, got {val!r}")
            return stand_in
        return float(val)

    def integer(
        self,
        key: str,
        default: int | None = None,
        *,
        required: bool = False,
        minimum: float | None = None,
    ) -> int:
        val = self._get(key, required)
        stand_in = default if default is not None else max(1, int(minimum or 0))
        if val is None:
            return default if not required else stand_in  # type: ignore[return-value]
        name = self.key(key)
        if isinstance(val, bool) or not isinstance(val, int):
            self._fail(f"{name} must be an integer, got {val!r}")
            return stand_in
        if minimum is not None and val < minimum:
            self._fail(f"{name} must be ≥ {minimum:g}, got {val!r}")
            return stand_in
        return val

    def string(
        self,
        key: str,
        default: str | None = None,
        *,
        required: bool = False,
        choices: tuple[str, ...] | None = None,
    ) -> str:
        val = self._get(key, required)
        stand_in = default if default is not None else (choices[0] if choices else "")
        if val is None:
            return default if not required else stand_in  # type: ignore[return-value]
        if not isinstance(val, str):
            self._fail(f"{self.key(key)} must be a string, got {val!r}")
            return stand_in
        if choices is not None and val not in choices:
            self._fail(f"{self.key(key)} = {val!r} is not one of: {', '.join(choices)}")
            return stand_in
        return val

    def boolean(self, key: str, default: bool | None = None, *, required: bool = False) -> bool:
        val = self._get(key, required)
        if val is None:
            return default if default is not None or not required else False  # type: ignore[return-value]
        if not isinstance(val, bool):
            self._fail(f"{self.key(key)} must be true or false, got {val!r}")
            return bool(default)
        return val

    def array(
        self,
        key: str,
        shape: tuple[int, ...],
        *,
        required: bool = False,
        default: np.ndarray | None = None,
        positive: bool = False,
        scalar_ok: bool = False,
    ) -> np.ndarray:
        """An array of the given shape (−1: any length); one number broadcasts if allowed."""
        val = self._get(key, required)
        stand_in = default if default is not None else np.ones([max(s, 1) for s in shape])
        if val is None:
            return default if not required else stand_in  # type: ignore[return-value]
        name = self.key(key)
        if _has_text(val):
            self._fail(f"{name} must be numbers, not text, got {val!r}")
            return stand_in
        try:
            arr = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            self._fail(f"{name} must be numbers, got {val!r}")
            return stand_in
        if isinstance(val, bool) or arr.dtype == object or not np.all(np.isfinite(arr)):
            self._fail(f"{name} must be finite numbers, got {val!r}")
            return stand_in
        if arr.ndim == 0 and scalar_ok:
            arr = np.full(shape, float(arr))
        want = tuple(
            s if s >= 0 else arr.shape[i] if i < arr.ndim else -1 for i, s in enumerate(shape)
        )
        if arr.shape != want:
            shp = " × ".join("any" if s < 0 else str(s) for s in shape)
            alt = " or be one number" if scalar_ok else ""
            self._fail(f"{name} must have shape ({shp}){alt}, got shape {arr.shape}: {val!r}")
            return stand_in
        if positive and np.any(arr <= 0):
            self._fail(
                f"{name} must be positive definite (every diagonal entry > 0), got {arr.tolist()}"
            )
            return stand_in
        return arr

    def table(self, key: str) -> _Table:
        val = self._get(key, False)
        return _Table({} if val is None else val, self.key(key), self.errors, self.doc)

    def finish(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            what = "unknown key" if len(extra) == 1 else "unknown keys"
            self._fail(
                f"{self.where or self.doc}: {what} {', '.join(map(repr, extra))}; valid keys: "
                f"{', '.join(sorted(self.used))}"
            )


class _Stop(Exception):
    """Validation cannot go on (the errors so far are in the document's list)."""


def collected(source: str, errors: list[str]) -> ConfigError:
    """One error naming every problem found in ``source``."""
    if len(errors) == 1:
        return ConfigError(errors[0])
    listed = "\n".join(f"  - {e}" for e in errors)
    return ConfigError(f"{source}: {len(errors)} problems:\n{listed}")


@dataclass(frozen=True)
class SimulationConfig:
    """Physics and control rates.

    Attributes:
        timestep: Physics step [s] (default: the MJCF's ``option/timestep``).
        control_period: Control period [s], a whole number of physics steps (default: one).
        max_speed: A joint faster than this [rad/s] means the simulation diverged.
        outside_joint_range: ``refuse`` (default) a desired trajectory that leaves a limited
            joint's range, or ``allow`` it (the run then has an ``outside_range`` event).
        beyond_drive_limits: ``refuse`` (default) a desired trajectory beyond the drives'
            reach (:mod:`ftcontrol.demand`), or ``allow`` it (a ``beyond_drives`` event).
    """

    timestep: float
    control_period: float
    max_speed: float = 50.0
    outside_joint_range: str = "refuse"
    beyond_drive_limits: str = "refuse"

    @property
    def decimation(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.timestep)


@dataclass(frozen=True)
class TrajectoryConfig:
    """The desired joint trajectory; ``spec`` holds the kind's own keys (validated)."""

    kind: str
    spec: dict[str, Any]


@dataclass(frozen=True)
class ControllerConfig:
    """The controller: a kind (bundled name or plug-in import path) and its parameters.

    Attributes:
        kind: ``adaptive`` (Slotine–Li, eq. 8, 20, 21), ``computed_torque``, ``pd``
            (:mod:`ftcontrol.blocks.controllers`) or ``"module:Class"`` (a plug-in).
        params: The ``[controller]`` table's other keys, validated against the class's
            declaration (:class:`ftcontrol.blocks.Param`); absent keys hold their defaults.
    """

    kind: str
    params: dict[str, Any]


@dataclass(frozen=True)
class DriveConfig:
    """Drive options.

    Attributes:
        saturation: Keep the drives' torque and voltage limits (off: unlimited, to test the
            control law alone).
        electrical: Keep the winding's L/R lag (off: the current follows at once).
        brake_delay: Time from a brake command (the supervisor's) to the brake holding the
            joint [s]; the brake is the joint's lock equality in the MJCF.
    """

    saturation: bool = True
    electrical: bool = True
    brake_delay: float = 0.01


@dataclass(frozen=True)
class SensorConfig:
    """Position sensors and speed estimation.

    Attributes:
        kind: ``encoder`` (quantised, optionally noisy, speed from filtered differences) or
            ``ideal`` (the simulator's exact q and q̇).
        noise_std: Standard deviation of white encoder noise at the joint [rad], (n,).
        quantize: Round to whole encoder counts.
        velocity_cutoff: −3 dB frequency of the first-order filter on the difference quotient
            [Hz] (default 200 Hz, or 0.4 / control period if lower).
    """

    kind: str = "encoder"
    noise_std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    quantize: bool = True
    velocity_cutoff: float = 200.0


@dataclass(frozen=True)
class PlantConfig:
    """Changes to the simulated plant that the controller is not told about.

    Attributes:
        payload_mass: Mass [kg] of the body named ``payload`` (its inertia scales with it);
            None keeps the MJCF's. The controller's model keeps the nominal geometry (I/m and
            l_c of the MJCF), so a heavier payload is a model error it has to adapt to.
    """

    payload_mass: float | None = None


@dataclass(frozen=True)
class FaultConfig:
    """A fault of the plant, injected at a time; the controller is not told.

    Attributes:
        joint: Joint index, 0-based (scenario files count from 1, as the paper does).
        type: One of :data:`FAULT_TYPES`.
        time: When it happens [s].
        value: Its parameter: the torque effectiveness k ∈ [0, 1) of ``loss_of_effectiveness``,
            the joint torque [N·m] of ``stuck``, the bias [rad] of ``encoder_bias``; else 0.
        duration: How long it lasts [s] (an intermittent fault: the plant is healthy again
            after it, unless the supervisor has braked the joint); ``None``: to the end.
    """

    joint: int
    type: str
    time: float
    value: float = 0.0
    duration: float | None = None


@dataclass(frozen=True)
class FdiConfig:
    """The fault detector: a kind and its parameters.

    Attributes:
        enabled: Run the detector.
        kind: ``momentum`` (:mod:`ftcontrol.blocks.detector`) or ``"module:Class"``.
        params: The ``[fdi]`` table's other keys, validated against the class's declaration.
    """

    enabled: bool = True
    kind: str = "momentum"
    params: dict[str, Any] = field(default_factory=dict)


def default_params(kind: str, role: str = "supervisor") -> dict[str, Any]:
    """The parameters of a block kind left at its declared defaults (:class:`Param`), as
    its table without any key gives them (scalar parameters only, as the supervisor's are)."""
    from ftcontrol.blocks import registry

    cls = registry(role).resolve(kind, f"{role}.kind")
    return {k: p.default for k, p in cls.params.items()}


@dataclass(frozen=True)
class SupervisorConfig:
    """The supervisor: a kind and its parameters (``[supervisor]``).

    Attributes:
        kind: ``reconfigure`` (:mod:`ftcontrol.blocks.supervisor`: a lock, a free swing or a
            stuck actuator: the joint held and the reference re-planned around it; a loss of
            effectiveness: the command divided by the estimated k; an encoder bias subtracted;
            a frozen encoder or a task out of reach: a safe stop; ``enabled = false``: the
            classic controller) or ``"module:Class"`` (a plug-in).
        params: The table's other keys, validated against the class's declaration
            (:class:`ftcontrol.blocks.Param`); absent keys hold their defaults.
    """

    kind: str = DEFAULT_SUPERVISOR
    params: dict[str, Any] = field(default_factory=lambda: default_params(DEFAULT_SUPERVISOR))


@dataclass(frozen=True)
class ReferenceConfig:
    """How the reference is re-planned around the joints the supervisor holds
    (``[reference]``).

    Attributes:
        method: ``auto`` (the closed form of eq. 50-63 for joint 2 of a 3R arm, the Jacobian
            elsewhere) or ``jacobian`` (always).
        blend_time: The closed form's references blend from the arm's state in this long [s]
            (default 0.1: on the paper's joint-2 lock, 0.02–0.2 s measured, 0.05 s was the
            worst and 0.1 s the best, for the adaptive and the computed-torque controller).
        ik_gains: K_p [1/s²], K_d [1/s] of the Jacobian method's second-order CLIK.
        ik_damping: λ of its damped pseudo-inverse [m].
        reach_margin: Distance kept inside the reduced arm's reach [m].
        task: A spatial arm's task after a lock: ``position`` (the tool point, 3D) or
            ``pose`` (the tool point and the last link's orientation, 6D). A planar arm's is
            its tool point in the plane.
        orientation_margin: The pose task's orientation error [rad] beyond which its target
            counts as unreachable (as ``reach_margin`` for the position).
    """

    method: str = "auto"
    blend_time: float = 0.1
    ik_gains: tuple[float, float] = (900.0, 60.0)
    ik_damping: float = 0.01
    reach_margin: float = 0.005
    task: str = "position"
    orientation_margin: float = 0.005


#: The ``[reference]`` table's keys (in an old ``[reconfiguration]`` table: the reference's).
REFERENCE_KEYS = tuple(f.name for f in fields(ReferenceConfig))


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes:
        name: Identifier (file stem by default).
        description: One line for humans.
        model: Bundled model name or MJCF path, as given.
        duration: Simulated time [s].
        seed: Seed of every random choice (sensor noise).
        initial_offset: q(0) − q_d(0) [rad], (n,); the arm starts at rest.
        simulation, trajectory, controller, drives, sensors, fdi, supervisor, reference: The
            sections.
        faults: The faults injected, in time order.
        source: The file it came from, if any.
        equip: The ``[equip]`` table: options of :func:`ftcontrol.equip.equip` for a plain arm
            (None: the model file has its drives, encoders and locks).
    """

    name: str
    description: str
    model: str
    duration: float
    seed: int
    initial_offset: np.ndarray
    simulation: SimulationConfig
    trajectory: TrajectoryConfig
    controller: ControllerConfig
    drives: DriveConfig
    sensors: SensorConfig
    fdi: FdiConfig = field(default_factory=FdiConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    faults: tuple[FaultConfig, ...] = ()
    plant: PlantConfig = field(default_factory=PlantConfig)
    source: str = ""
    equip: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        # parse_scenario checks these with the rest; dataclasses.replace does not parse
        d, s = self.duration, self.seed
        if (
            isinstance(d, bool)
            or not isinstance(d, int | float)
            or not (math.isfinite(d) and d > 0)
        ):
            raise ConfigError(f"duration must be a finite number > 0 [s], got {d!r}")
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError(f"seed must be an integer ≥ 0, got {s!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists, not arrays), for results and metrics files."""

        def plain(x: Any) -> Any:
            if isinstance(x, np.ndarray):
                return x.tolist()
            if isinstance(x, dict):
                return {k: plain(v) for k, v in x.items()}
            if isinstance(x, list | tuple):
                return [plain(v) for v in x]
            return x

        return plain(asdict(self))

    def to_data(self) -> dict[str, Any]:
        """The scenario as the data of a scenario file, every key with its value, the
        defaults included (what :func:`dump_toml` writes as a run's ``scenario.toml``):
        :func:`parse_scenario` of it gives this scenario again. Keys left at None (a default
        computed from the model, e.g. the detector's thresholds) are left out, so computed
        again the same way; joints count from 1 and a fault's value takes its key's name, as
        in a file; a model file's path is absolute."""

        def given(table: dict[str, Any]) -> dict[str, Any]:
            return {k: v for k, v in table.items() if v is not None}

        from ftcontrol.arm import available_models, plain_models, resolve_model_path

        d = self.to_dict()
        out: dict[str, Any] = {
            k: d[k] for k in ("name", "description", "model", "duration", "seed")
        }
        if self.model not in (*available_models(), *plain_models()):  # a file: absolute, so
            # the data runs anywhere
            out["model"] = str(resolve_model_path(self.model))
        out["initial_offset"] = d["initial_offset"]
        out["simulation"] = given(d["simulation"])
        out["trajectory"] = {"kind": d["trajectory"]["kind"], **given(d["trajectory"]["spec"])}
        out["controller"] = {"kind": d["controller"]["kind"], **given(d["controller"]["params"])}
        out["drives"] = given(d["drives"])
        out["sensors"] = given(d["sensors"])
        if given(d["plant"]):
            out["plant"] = given(d["plant"])
        fdi = d["fdi"]
        out["fdi"] = {"enabled": fdi["enabled"], "kind": fdi["kind"], **given(fdi["params"])}
        sup = d["supervisor"]
        out["supervisor"] = {"kind": sup["kind"], **given(sup["params"])}
        out["reference"] = given(d["reference"])
        faults = []
        for f in self.faults:
            row: dict[str, Any] = {"joint": f.joint + 1, "type": f.type, "time": f.time}
            key = FAULT_PARAMETER[f.type]
            if key is not None:
                row[key] = f.value
            if f.duration is not None:
                row["duration"] = f.duration
            faults.append(row)
        if faults:
            out["faults"] = faults
        if self.equip is not None:
            out["equip"] = d["equip"]
        return out


def _trajectory(t: _Table, n: int) -> TrajectoryConfig:
    kind = t.string("kind", required=True, choices=TRAJECTORY_KINDS)
    spec: dict[str, Any] = {}
    if kind == "fault_tolerant_redundancy":
        if n != 3:
            raise ConfigError(
                f"{t.where}.kind = 'fault_tolerant_redundancy' needs a 3-joint arm (one spare "
                f"degree of freedom on a planar path), this one has {n}"
            )
        base = _trajectory(t.table("base"), n)
        if base.kind == kind:
            raise ConfigError(f"{t.where}.base cannot itself be fault_tolerant_redundancy")
        spec["base"] = {"kind": base.kind, "spec": base.spec}
        spec["knots"] = t.integer("knots", 5, minimum=1)
        spec["margin"] = t.number("margin", 0.005, minimum=0.0)
        spec["seed"] = t.integer("seed", 0, minimum=0)
        t.finish()
        return TrajectoryConfig(kind, spec)
    try:
        if kind == "quintic":
            times = t.array("times", (-1,), required=True)
            spec["times"] = times.tolist()
            spec["waypoints"] = t.array("waypoints", (len(times), n), required=True).tolist()
            spec["via_velocity"] = t.string("via_velocity", "auto", choices=("auto", "zero"))
            QuinticSpline(times, np.array(spec["waypoints"]), spec["via_velocity"])
        elif kind == "minimum_jerk":
            spec["start"] = t.array("start", (n,), required=True).tolist()
            spec["goal"] = t.array("goal", (n,), required=True).tolist()
            spec["duration"] = t.number("duration", required=True, positive=True)
            spec["t0"] = t.number("t0", 0.0, minimum=0.0)
        else:
            freqs = t.array("frequencies", (-1,), required=True, positive=True)
            k = len(freqs)
            spec["frequencies"] = freqs.tolist()
            spec["center"] = t.array("center", (n,), required=True).tolist()
            spec["amplitudes"] = t.array("amplitudes", (k, n), required=True).tolist()
            spec["phases"] = t.array("phases", (k, n), default=np.zeros((k, n))).tolist()
            spec["ramp"] = t.number("ramp", 0.5, minimum=0.0)
            spec["length"] = t.number("length", required=True, positive=True)
    except ValueError as exc:
        if isinstance(exc, FtcontrolError):
            raise
        raise ConfigError(f"{t.where}: {exc}") from None
    t.finish()
    return TrajectoryConfig(kind, spec)


def joint_range_excursions(
    arm: Arm, trajectory: TrajectoryConfig, duration: float, period: float
) -> list[tuple[int, float, float]]:
    """Where the desired trajectory leaves a limited joint's range (the model's ``range``):
    (joint, 0-based; time [s]; angle [rad or m]) of the first excursion of each joint, at
    the control period's instants (at most :data:`MAX_RANGE_SAMPLES` instants, evenly spaced,
    for a longer run). A lock-tolerant (searched) trajectory is not checked."""
    from ftcontrol.blocks.reference import build_trajectory

    if trajectory.kind == "fault_tolerant_redundancy":
        return []
    count = min(round(duration / period) + 1, MAX_RANGE_SAMPLES)  # a long run: evenly spaced
    t = np.linspace(0.0, duration, count)
    q = build_trajectory(trajectory.kind, trajectory.spec, arm).evaluate(t)[0]
    return range_excursions(arm.model, t, q)


def range_excursions(model: Any, t: np.ndarray, q: np.ndarray) -> list[tuple[int, float, float]]:
    """The first instant each limited joint of ``model`` is outside its ``range`` along the
    joint angles ``q`` [rad or m] (T, n) at times ``t`` [s] (T,): (joint, 0-based; time;
    angle)."""
    out = []
    for j in range(q.shape[1]):
        if not model.jnt_limited[j]:
            continue
        lo, hi = model.jnt_range[j]
        bad = np.flatnonzero((q[:, j] < lo - 1e-9) | (q[:, j] > hi + 1e-9))
        if len(bad):
            out.append((j, float(t[bad[0]]), float(q[bad[0], j])))
    return out


def _check_joint_ranges(arm: Arm, trajectory: TrajectoryConfig, duration: float, tc: float) -> None:
    found = joint_range_excursions(arm, trajectory, duration, tc)
    if not found:
        return
    m = arm.model
    lines = [
        f"{arm.joint_names[j]} reaches {q:.6g} at t = {tm:.4f} s, outside its range "
        f"[{m.jnt_range[j][0]:g}, {m.jnt_range[j][1]:g}]"
        for j, tm, q in found
    ]
    raise ConfigError(
        f"trajectory leaves the joints' ranges of {arm.name}: {'; '.join(lines)}. Give a "
        'trajectory within them, or set [simulation] outside_joint_range = "allow" to run it '
        "anyway (marked in the run's events and metrics)"
    )


def _check_timestep(arm: Arm, dt: float) -> None:
    from ftcontrol.drives import DriveParams

    tau = DriveParams.from_model(arm).time_constant
    if not np.any(tau > 0):
        return
    j = int(np.argmin(np.where(tau > 0, tau, np.inf)))
    bound = MAX_STEP_PER_TIME_CONSTANT * tau[j]
    if dt > bound * (1 + 1e-9):
        raise ConfigError(
            f"simulation.timestep = {dt:g} s is {dt / tau[j]:.3g} times the electrical time "
            f"constant L/R of {arm.joint_names[j]}'s drive ({1e3 * tau[j]:g} ms, the model's "
            f"dynprm): a step that long does not resolve the drive's current lag. Give "
            f"timestep ≤ {bound:.3g} s ({MAX_STEP_PER_TIME_CONSTANT:g} L/R), or set [drives] "
            "electrical = false (no electrical dynamics)"
        )


def drive_reach_excursions(
    arm: Arm, trajectory: TrajectoryConfig, duration: float, period: float
) -> list[Any]:
    """Where the desired trajectory is beyond the drives' reach
    (:func:`ftcontrol.demand.beyond_drives`, at the control period's instants, at most
    :data:`MAX_DEMAND_SAMPLES` evenly spaced); a lock-tolerant (searched) trajectory is not
    checked. The same trajectory of the same model is evaluated once (a campaign's runs
    mostly differ in their faults)."""
    if trajectory.kind == "fault_tolerant_redundancy":
        return []
    import json

    count = min(round(duration / period) + 1, MAX_DEMAND_SAMPLES)
    key = (
        id(arm.model),
        json.dumps(trajectory.spec, sort_keys=True, default=str),
        trajectory.kind,
        duration,
        count,
    )
    hit = _REACH_CACHE.get(key)
    if hit is not None and hit[0] is arm.model:
        return hit[1]
    from ftcontrol.blocks.reference import build_trajectory
    from ftcontrol.demand import beyond_drives

    t = np.linspace(0.0, duration, count)
    q, qd, qdd = build_trajectory(trajectory.kind, trajectory.spec, arm).evaluate(t)[:3]
    found = beyond_drives(arm, t, q, qd, qdd)
    if len(_REACH_CACHE) > 64:
        _REACH_CACHE.clear()
    _REACH_CACHE[key] = (arm.model, found)
    return found


_REACH_CACHE: dict[tuple[Any, ...], tuple[Any, list[Any]]] = {}


def _check_drive_reach(arm: Arm, trajectory: TrajectoryConfig, duration: float, tc: float) -> None:
    found = drive_reach_excursions(arm, trajectory, duration, tc)
    if not found:
        return
    lines = [e.text(arm.joint_names[e.joint]) for e in found]
    raise ConfigError(
        f"trajectory is beyond the drives of {arm.name}: {'; '.join(lines)}. Slow the "
        'trajectory down, or set [simulation] beyond_drive_limits = "allow" to run it '
        "anyway (marked in the run's events and metrics)"
    )


def _block(
    t: _Table, role: str, default: str | None, ctx: Any, used: bool = True
) -> tuple[str, dict[str, Any]]:
    """The kind of a block's table and its parameters, validated by the block's declaration
    and, when the block is ``used`` (a detector with ``[fdi] enabled = false`` is not), its
    own :meth:`~ftcontrol.blocks.Block.check` (``ctx``: a CheckContext)."""
    from ftcontrol.blocks import registry
    from ftcontrol.blocks.protocol import validate_params

    kind = t.string("kind", default, required=default is None)
    cls = registry(role).resolve(kind, f"{t.where}.kind")
    params = validate_params(cls.params, t, ctx.n)
    if used:
        cls.check(params, ctx, t.where)
    return kind, params


def _supervisor_and_reference(
    top: _Table, planar: bool, ctx: Any
) -> tuple[SupervisorConfig, ReferenceConfig]:
    """The ``[supervisor]`` and ``[reference]`` tables, or the old ``[reconfiguration]``
    table that held both (the bundled supervisor's parameters and the reference's keys; its
    errors name its keys as the file spells them). A document with both spellings is
    refused."""
    from ftcontrol.blocks import registry
    from ftcontrol.blocks.protocol import validate_params

    if OLD_TABLE in top.data:
        clash = spelling_clash(top.data)
        if clash:
            top.used.add(OLD_TABLE)
            top._fail(clash)  # and read the new tables: their own errors are found too
        else:
            rc = top.table(OLD_TABLE)
            cls = registry("supervisor").resolve(DEFAULT_SUPERVISOR, "supervisor.kind")
            params = validate_params(cls.params, rc, ctx.n)
            cls.check(params, ctx, rc.where)
            reference = _reference(rc, planar)
            rc.finish()
            return SupervisorConfig(DEFAULT_SUPERVISOR, params), reference
    st = top.table("supervisor")
    supervisor = SupervisorConfig(*_block(st, "supervisor", DEFAULT_SUPERVISOR, ctx))
    rt = top.table("reference")
    reference = _reference(rt, planar)
    # a key in the other table than its own: say where it goes, not only "unknown"
    for table, other, theirs in (
        (st, "reference", REFERENCE_KEYS),
        (rt, "supervisor", tuple(supervisor.params)),
    ):
        for key in sorted(set(table.data) - table.used):
            if key in theirs:
                del table.data[key]  # reported here, and not listed as a valid key
                table._fail(
                    f"{table.key(key)} is a key of [{other}], not of [{table.where}]: move it "
                    f"to [{other}]"
                )
    st.finish()
    rt.finish()
    return supervisor, reference


def _reference(t: _Table, planar: bool) -> ReferenceConfig:
    """The reference's keys of ``t`` (``[reference]``, or an old ``[reconfiguration]``), with
    :class:`ReferenceConfig`'s defaults."""
    d = ReferenceConfig()
    gains = t.array("ik_gains", (2,), default=np.array(d.ik_gains), positive=True)
    reference = ReferenceConfig(
        method=t.string("method", d.method, choices=REFERENCE_METHODS),
        blend_time=t.number("blend_time", d.blend_time, positive=True),
        ik_gains=(float(gains[0]), float(gains[1])),
        ik_damping=t.number("ik_damping", d.ik_damping, positive=True),
        reach_margin=t.number("reach_margin", d.reach_margin, minimum=0.0),
        task=t.string("task", d.task, choices=REFERENCE_TASKS),
        orientation_margin=t.number("orientation_margin", d.orientation_margin, positive=True),
    )
    if reference.task == "pose" and planar:
        t._fail(
            f"{t.key('task')} = 'pose' is for a spatial arm; a planar arm's task is its "
            "tool point in the plane (task = 'position')"
        )
    return reference


def _new_tables(data: Mapping[str, Any]) -> list[str]:
    return [k for k in ("supervisor", "reference") if k in data]


def spelling_clash(data: Mapping[str, Any], where: str = "") -> str:
    """Why ``data`` is refused when it has the old ``[reconfiguration]`` table and also
    ``[supervisor]`` or ``[reference]`` (each key named with the table it goes to); "" when
    it has not both."""
    new = _new_tables(data)
    old = data.get(OLD_TABLE)
    if old is None or not new:
        return ""
    keys = list(old) if isinstance(old, Mapping) else []
    moves = [
        f"{OLD_TABLE}.{k} to [{'reference' if k in REFERENCE_KEYS else 'supervisor'}]" for k in keys
    ]
    todo = (f"move {', '.join(moves)} and remove [{OLD_TABLE}]" if moves
            else f"remove the empty [{OLD_TABLE}] table")  # fmt: skip
    return (
        f"{where + ': ' if where else ''}[{OLD_TABLE}] is the old spelling of [supervisor] and "
        f"[reference]; this scenario has {' and '.join(f'[{k}]' for k in new)} too: {todo}"
    )


def new_spelling(data: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """``data`` (a scenario's) with an old ``[reconfiguration]`` table split into
    ``[supervisor]`` (the bundled supervisor's keys, and any unknown one) and ``[reference]``
    (:data:`REFERENCE_KEYS`); a copy, unchanged without one (or with one that is not a table:
    the parser says so).

    Raises:
        ConfigError: ``data`` has ``[reconfiguration]`` and ``[supervisor]`` or
            ``[reference]`` too (:func:`spelling_clash`), ``where`` (a file) named.
    """
    out = dict(data)
    old = out.get(OLD_TABLE)
    if not isinstance(old, Mapping):
        return out
    clash = spelling_clash(out, where)
    if clash:
        raise ConfigError(clash)
    del out[OLD_TABLE]
    supervisor = {k: v for k, v in old.items() if k not in REFERENCE_KEYS}
    reference = {k: v for k, v in old.items() if k in REFERENCE_KEYS}
    if supervisor:
        out["supervisor"] = supervisor
    if reference:
        out["reference"] = reference
    return out


def parse_scenario(data: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Validate a scenario given as plain data (a parsed TOML document).

    Every wrong key and value of the document is reported at once (one ConfigError listing
    them); a check that needs the values before it (a fault's time against the duration,
    say) stops there, with what was found so far.

    Raises:
        ConfigError: Anything wrong, with the key, the value and what is allowed.
        UnknownModelError, ModelCompileError: The model cannot be loaded.
    """
    errors: list[str] = []
    try:
        scenario = _parse(data, source, errors)
    except _Stop:
        raise collected(source, errors) from None
    except ConfigError as exc:
        if not errors:
            raise
        raise collected(source, [*errors, str(exc)]) from None
    if errors:
        raise collected(source, errors)
    return scenario


def _parse(data: Mapping[str, Any], source: str, errors: list[str]) -> Scenario:
    top = _Table(data, "", errors)
    name = top.string("name", Path(source).stem)
    description = top.string("description", "")
    model = top.string("model", required=True)
    equip = _equip(top)
    if errors:  # everything after needs the model
        raise _Stop
    try:
        arm = load_arm(model, equip=equip)
    except ConfigError as exc:  # a drive table of [equip]: name the key as the file has it
        raise ConfigError(f"equip.{exc}") from exc
    if not arm.chain.has_tool:  # the blocks need a serial chain and a tool: fail here
        raise ModelStructureError(
            f"{arm.path} has no site named 'end_effector' (the tool point the Cartesian path "
            "and its metrics follow); add one, or name a tool in an [equip] table"
        )
    n = arm.n
    duration = top.number("duration", required=True, positive=True)
    seed = top.integer("seed", 0, minimum=0)
    offset = top.array("initial_offset", (n,), default=np.zeros(n), scalar_ok=True)

    st = top.table("simulation")
    dt = st.number("timestep", float(arm.model.opt.timestep), positive=True)
    tc = st.number("control_period", dt, positive=True)
    decim = tc / dt
    if abs(decim - round(decim)) > 1e-9 * decim or round(decim) < 1:
        raise ConfigError(
            f"simulation.control_period = {tc} s is not a whole number of physics steps "
            f"(timestep {dt} s); use e.g. {max(1, round(decim)) * dt:g}"
        )
    if duration < tc:
        raise ConfigError(f"duration = {duration} s is shorter than one control period ({tc} s)")
    max_speed = st.number("max_speed", 50.0, positive=True)
    outside = st.string("outside_joint_range", "refuse", choices=OUTSIDE_RANGE)
    beyond = st.string("beyond_drive_limits", "refuse", choices=BEYOND_DRIVES)
    st.finish()
    simulation = SimulationConfig(dt, tc, max_speed, outside, beyond)

    trajectory = _trajectory(top.table("trajectory"), n)
    if outside == "refuse" and not errors:
        _check_joint_ranges(arm, trajectory, duration, tc)
    ct = top.table("controller")
    from ftcontrol.blocks.protocol import CheckContext
    from ftcontrol.drives import DriveParams

    limit = DriveParams.from_model(arm).joint_torque_limit
    ctx = CheckContext(n, dt, tc, limit)
    controller = ControllerConfig(*_block(ct, "controller", None, ctx))
    ct.finish()

    dr = top.table("drives")
    drives = DriveConfig(
        dr.boolean("saturation", True),
        dr.boolean("electrical", True),
        dr.number("brake_delay", 0.01, minimum=0.0),
    )
    dr.finish()
    if drives.electrical and not errors:
        _check_timestep(arm, dt)
    if drives.saturation and beyond == "refuse" and not errors:
        _check_drive_reach(arm, trajectory, duration, tc)

    se = top.table("sensors")
    skind = se.string("kind", "encoder", choices=SENSOR_KINDS)
    noise = se.array("noise_std", (n,), default=np.zeros(n), scalar_ok=True)
    if np.any(noise < 0):
        raise ConfigError(f"sensors.noise_std must be ≥ 0, got {noise.tolist()}")
    quantize = se.boolean("quantize", True)
    # the default: 200 Hz, or 0.4 of the control rate when that is below its Nyquist frequency
    cutoff = se.number("velocity_cutoff", min(200.0, 0.4 / tc), positive=True)
    if cutoff >= 0.5 / tc and skind == "encoder":  # the ideal sensor does not filter
        raise ConfigError(
            f"sensors.velocity_cutoff = {cutoff} Hz must be below the Nyquist frequency of the "
            f"control rate, {0.5 / tc:g} Hz"
        )
    se.finish()
    sensors = SensorConfig(skind, noise, quantize, cutoff)

    ft = top.table("fdi")
    fdi_on = ft.boolean("enabled", True)
    fdi_cfg = FdiConfig(fdi_on, *_block(ft, "detector", "momentum", ctx, used=fdi_on))
    ft.finish()

    supervisor, reference = _supervisor_and_reference(top, arm.is_planar, ctx)

    faults = _faults(top._get("faults", False), arm, duration, limit, errors)
    pl = top.table("plant")
    payload = pl.number("payload_mass", None, minimum=0.0)
    if payload is not None:
        try:
            arm.model.body("payload")
        except KeyError:
            raise ConfigError(
                f"plant.payload_mass: {arm.name} has no body named 'payload' to change"
            ) from None
    pl.finish()
    top.finish()
    return Scenario(
        name,
        description,
        model,
        duration,
        seed,
        offset,
        simulation,
        trajectory,
        controller,
        drives,
        sensors,
        fdi_cfg,
        supervisor,
        reference,
        faults,
        PlantConfig(payload),
        source,
        equip,
    )


def _equip(top: _Table) -> dict[str, Any] | None:
    """The ``[equip]`` table: ``tool`` (a site or body name), ``default_torque_limit`` [N·m],
    ``drives`` (per-joint drive tables, checked by :func:`ftcontrol.equip.equip`)."""
    if top._get("equip", False) is None:
        return None
    t = top.table("equip")
    out: dict[str, Any] = {}
    tool = t.string("tool", None)
    if tool is not None:
        out["tool"] = tool
    limit = t.number("default_torque_limit", None, positive=True)
    if limit is not None:
        out["default_torque_limit"] = limit
    drives = t._get("drives", False)
    if drives is not None:
        if not isinstance(drives, Mapping):
            raise ConfigError("equip.drives must be a table of per-joint drive tables")
        out["drives"] = {
            str(k): dict(v) if isinstance(v, Mapping) else v for k, v in drives.items()
        }
    t.finish()
    return out


def _faults(
    data: Any, arm: Arm, duration: float, limit: np.ndarray, errors: list[str] | None = None
) -> tuple[FaultConfig, ...]:
    """Validate the ``[[faults]]`` array of tables."""
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ConfigError("faults must be an array of tables: [[faults]] ... ")
    n = arm.n
    faults = []
    for i, item in enumerate(data):
        t = _Table(item, f"faults[{i}]", errors)
        if "joint" not in t.data:
            raise ConfigError(f"faults[{i}]: missing required key 'joint'")
        joint = t.integer("joint", 0)
        if not 1 <= joint <= n:
            raise ConfigError(
                f"faults[{i}].joint = {joint} does not exist: {arm.name} has joints 1 to {n} "
                f"({', '.join(arm.joint_names)})"
            )
        kind = t.string("type", required=True, choices=FAULT_TYPES)
        time = t.number("time", required=True, minimum=0.0)
        if time >= duration:
            raise ConfigError(
                f"faults[{i}].time = {time} s is outside the run (duration {duration} s)"
            )
        key = FAULT_PARAMETER[kind]
        value = 0.0
        if key is not None:
            value = t.number(key, required=True)
            if kind == "loss_of_effectiveness" and not 0.0 <= value < 1.0:
                raise ConfigError(
                    f"faults[{i}].effectiveness = {value} must be in [0, 1) (1 is healthy)"
                )
            if kind == "stuck" and abs(value) > limit[joint - 1]:
                raise ConfigError(
                    f"faults[{i}].torque = {value} N·m is beyond the drive's limit "
                    f"±{limit[joint - 1]:g} N·m"
                )
            if kind == "encoder_bias" and value == 0.0:
                raise ConfigError(f"faults[{i}].bias must be nonzero [rad]")
        length = t.number("duration", positive=True) if "duration" in t.data else None
        t.finish()
        for k, other in enumerate(faults):
            if other.joint == joint - 1 and abs(other.time - time) < 1e-12:
                raise ConfigError(
                    f"faults[{k}] ({other.type}) and faults[{i}] ({kind}) both strike joint "
                    f"{joint} at {time} s: a joint takes one fault at an instant (give them "
                    "different times, or one fault)"
                )
        faults.append(FaultConfig(joint - 1, kind, time, value, length))
    return tuple(sorted(faults, key=lambda f: f.time))


def _plain(value: Any) -> Any:
    """``value`` with every mapping a dict and every tuple a list (what ``tomli_w`` writes)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def dump_toml(data: Mapping[str, Any]) -> str:
    """Scenario data as TOML text that ``tomllib`` reads back equal (NaN and ±inf included,
    any string, any key), so that a run directory's resolved scenario runs again. Written by
    ``tomli_w``, not by hand: a multi-line description once made the file invalid.

    Raises:
        TypeError: a value TOML cannot hold (e.g. None), naming its type.
    """
    import tomli_w

    return tomli_w.dumps(_plain(data))


#: The kind of a section whose table names none, where it has a default (for :func:`merge`).
DEFAULT_KINDS = {"supervisor": DEFAULT_SUPERVISOR}


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base`` (scenario data): tables merge key by key, anything else is
    replaced.

    A table that names another ``kind`` than the base's (a controller, a detector, a
    supervisor, a trajectory) replaces it whole: the base's keys belong to the other kind. One
    side in the old ``[reconfiguration]`` spelling and the other in the new
    (``[supervisor]``, ``[reference]``): both are merged in the new (:func:`new_spelling`).

    Raises:
        ConfigError: One side has both spellings.
    """
    old_base, old_over = OLD_TABLE in base, OLD_TABLE in over
    if old_base != old_over and _new_tables(over if old_base else base):
        base, over = new_spelling(base), new_spelling(over)
    return _merge(base, over, DEFAULT_KINDS)


def _merge(
    base: Mapping[str, Any], over: Mapping[str, Any], kinds: Mapping[str, str]
) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        old = out.get(key)
        if isinstance(value, Mapping) and isinstance(old, Mapping):
            was, now = old.get("kind", kinds.get(key)), value.get("kind")
            if was is None or now is None or was == now:
                out[key] = _merge(old, value, {})
                continue
        out[key] = value
    return out


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The TOML document of a file (``what``: "scenario file", "campaign file", ...).

    Raises:
        ConfigError: The file is missing, a folder, unreadable, not UTF-8 text (saved as
            UTF-16, say) or not TOML; the message names the file.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {str(path)!r} is a folder, not a file")
    if not path.is_file():
        raise ConfigError(f"{what} {str(path)!r} does not exist")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{what} {str(path)!r} is not UTF-8 text (byte {exc.start}); save it as UTF-8, "
            "as TOML requires"
        ) from None
    except OSError as exc:
        raise ConfigError(f"{what} {str(path)!r} cannot be read: {exc.strerror}") from None
    try:
        return tomllib.loads(text.removeprefix("\ufeff"))  # a BOM some editors write
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from None


def read_scenario_data(path: str | Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML data of a scenario file, with ``extends = "other.toml"`` resolved.

    ``extends`` names a scenario file (relative to this one) whose keys this file overrides:
    tables merge key by key, values and arrays (``[[faults]]`` included) replace (see
    :func:`merge`: the old ``[reconfiguration]`` spelling of one file merges with the new of
    another). ``name`` is never inherited: it defaults to this file's stem.

    Raises:
        ConfigError: A file is missing, is not TOML, has both spellings of the supervisor's
            and the reference's tables, or the ``extends`` chain loops.
    """
    path = Path(path).resolve()
    if path in _seen:
        chain = " → ".join(p.name for p in (*_seen, path))
        raise ConfigError(f"scenario files extend each other in a loop: {chain}")
    data = read_toml(path, "scenario file")
    clash = spelling_clash(data, str(path))
    if clash:
        raise ConfigError(clash)
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ConfigError(f"{path}: extends must be a file name, got {parent!r}")
    base = read_scenario_data(path.parent / parent, (*_seen, path))
    base.pop("name", None)
    return merge(base, data)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (``extends`` resolved).

    Raises:
        ConfigError: The file is missing, is not TOML, or a value is wrong.
    """
    return parse_scenario(read_scenario_data(path), str(path))
