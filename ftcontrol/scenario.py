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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.arm import Arm, load_arm
from ftcontrol.errors import ConfigError, FtcontrolError
from ftcontrol.trajectory import QuinticSpline, Sinusoids, Trajectory, minimum_jerk

CONTROLLER_KINDS = ("adaptive", "computed_torque", "pd")
TRAJECTORY_KINDS = ("quintic", "minimum_jerk", "sinusoids")
SENSOR_KINDS = ("encoder", "ideal")


class _Table:
    """A TOML table being validated: every read is checked and recorded; leftovers are errors."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where} must be a table, got {type(data).__name__}")
        self.data = dict(data)
        self.where = where
        self.used: set[str] = set()

    def _get(self, key: str, required: bool) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ConfigError(f"{self.where}: missing required key {key!r}")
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
        if val is None:
            return default  # type: ignore[return-value]
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
            raise ConfigError(f"{self.where}.{key} must be a finite number, got {val!r}")
        if positive and val <= 0:
            raise ConfigError(f"{self.where}.{key} must be > 0, got {val!r}")
        if minimum is not None and val < minimum:
            raise ConfigError(f"{self.where}.{key} must be ≥ {minimum}, got {val!r}")
        return float(val)

    def integer(self, key: str, default: int) -> int:
        val = self._get(key, False)
        if val is None:
            return default
        if isinstance(val, bool) or not isinstance(val, int):
            raise ConfigError(f"{self.where}.{key} must be an integer, got {val!r}")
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
        if val is None:
            return default  # type: ignore[return-value]
        if not isinstance(val, str):
            raise ConfigError(f"{self.where}.{key} must be a string, got {val!r}")
        if choices is not None and val not in choices:
            raise ConfigError(f"{self.where}.{key} = {val!r} is not one of: {', '.join(choices)}")
        return val

    def boolean(self, key: str, default: bool) -> bool:
        val = self._get(key, False)
        if val is None:
            return default
        if not isinstance(val, bool):
            raise ConfigError(f"{self.where}.{key} must be true or false, got {val!r}")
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
        if val is None:
            return default  # type: ignore[return-value]
        try:
            arr = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.where}.{key} must be numbers, got {val!r}") from None
        if isinstance(val, bool) or arr.dtype == object or not np.all(np.isfinite(arr)):
            raise ConfigError(f"{self.where}.{key} must be finite numbers, got {val!r}")
        if arr.ndim == 0 and scalar_ok:
            arr = np.full(shape, float(arr))
        want = tuple(
            s if s >= 0 else arr.shape[i] if i < arr.ndim else -1 for i, s in enumerate(shape)
        )
        if arr.shape != want:
            shp = " × ".join("any" if s < 0 else str(s) for s in shape)
            alt = " or be one number" if scalar_ok else ""
            raise ConfigError(
                f"{self.where}.{key} must have shape ({shp}){alt}, got shape {arr.shape}: {val!r}"
            )
        if positive and np.any(arr <= 0):
            raise ConfigError(
                f"{self.where}.{key} must be positive definite (every diagonal entry > 0), "
                f"got {arr.tolist()}"
            )
        return arr

    def table(self, key: str) -> _Table:
        val = self._get(key, False)
        return _Table({} if val is None else val, f"{self.where}.{key}" if self.where else key)

    def finish(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ConfigError(
                f"{self.where or 'scenario'}: unknown key {extra[0]!r}; valid keys: "
                f"{', '.join(sorted(self.used))}"
            )


@dataclass(frozen=True)
class SimulationConfig:
    """Physics and control rates.

    Attributes:
        timestep: Physics step [s] (default: the MJCF's ``option/timestep``).
        control_period: Control period [s], a whole number of physics steps (default: one).
        max_speed: A joint faster than this [rad/s] means the simulation diverged.
    """

    timestep: float
    control_period: float
    max_speed: float = 50.0

    @property
    def decimation(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.timestep)


@dataclass(frozen=True)
class TrajectoryConfig:
    """The desired joint trajectory; ``spec`` holds the kind's own keys (validated)."""

    kind: str
    spec: dict[str, Any]

    def build(self) -> Trajectory:
        """The trajectory object."""
        s = self.spec
        if self.kind == "quintic":
            return QuinticSpline(np.array(s["times"]), np.array(s["waypoints"]), s["via_velocity"])
        if self.kind == "minimum_jerk":
            return minimum_jerk(np.array(s["start"]), np.array(s["goal"]), s["duration"], s["t0"])
        return Sinusoids(
            np.array(s["center"]),
            np.array(s["amplitudes"]),
            np.array(s["frequencies"]),
            np.array(s["phases"]),
            s["ramp"],
            s["length"],
        )


@dataclass(frozen=True)
class ControllerConfig:
    """Controller kind and gains (diagonals, shape (n,)).

    Attributes:
        kind: ``adaptive`` (Slotine–Li, eq. 8, 20, 21), ``computed_torque`` or ``pd``.
        lam: Λ [1/s] (adaptive).
        kv: K_v [N·m·s/rad] (adaptive).
        gamma: Γ [kg²/J] (adaptive), one per link mass.
        kp, kd: PD gains [N·m/rad, N·m·s/rad] (pd), or the error dynamics
            ë + K_d ė + K_p e = 0 [1/s², 1/s] (computed_torque).
        masses: The link masses the controller starts from (adaptive) or uses
            (computed_torque) [kg], (n,).
        known_drive: Compensate the drives' armature and friction, read from the model.
        min_mass: Projection floor of the estimates [kg].
        adapt_while_saturated: Keep adapting while a commanded torque exceeds its drive's
            limit (the paper's law); false freezes φ̂ then (anti-windup).
    """

    kind: str
    lam: np.ndarray
    kv: np.ndarray
    gamma: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    masses: np.ndarray
    known_drive: bool
    min_mass: float
    adapt_while_saturated: bool = True


@dataclass(frozen=True)
class DriveConfig:
    """Drive options.

    Attributes:
        saturation: Keep the drives' torque and voltage limits (off: unlimited, to test the
            control law alone).
        electrical: Keep the winding's L/R lag (off: the current follows at once).
    """

    saturation: bool = True
    electrical: bool = True


@dataclass(frozen=True)
class SensorConfig:
    """Position sensors and speed estimation.

    Attributes:
        kind: ``encoder`` (quantised, optionally noisy, speed from filtered differences) or
            ``ideal`` (the simulator's exact q and q̇).
        noise_std: Standard deviation of white encoder noise at the joint [rad], (n,).
        quantize: Round to whole encoder counts.
        velocity_cutoff: −3 dB frequency of the first-order filter on the difference quotient
            [Hz].
    """

    kind: str = "encoder"
    noise_std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    quantize: bool = True
    velocity_cutoff: float = 200.0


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
        simulation, trajectory, controller, drives, sensors: The sections.
        source: The file it came from, if any.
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
    source: str = ""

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


def _trajectory(t: _Table, n: int) -> TrajectoryConfig:
    kind = t.string("kind", required=True, choices=TRAJECTORY_KINDS)
    spec: dict[str, Any] = {}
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


def _controller(t: _Table, arm: Arm) -> ControllerConfig:
    n = arm.n
    kind = t.string("kind", required=True, choices=CONTROLLER_KINDS)
    zeros = np.zeros(n)
    lam = kv = gamma = kp = kd = zeros
    if kind == "adaptive":
        lam = t.array("lambda", (n,), required=True, positive=True, scalar_ok=True)
        kv = t.array("kv", (n,), required=True, positive=True, scalar_ok=True)
        gamma = t.array("gamma", (n,), required=True, positive=True, scalar_ok=True)
    else:
        kp = t.array("kp", (n,), required=True, positive=True, scalar_ok=True)
        kd = t.array("kd", (n,), required=True, positive=True, scalar_ok=True)
    true_masses = arm.params.mass
    masses = true_masses.copy()
    if kind != "pd":
        given = t.array("initial_masses", (n,), positive=True)
        factor = t.number("mass_factor", None, positive=True)
        if given is not None and factor is not None:
            raise ConfigError(f"{t.where}: give initial_masses or mass_factor, not both")
        if given is not None:
            masses = given
        elif factor is not None:
            masses = factor * true_masses
    known = t.boolean("known_drive", True)
    min_mass = t.number("min_mass", 0.01, positive=True)
    adapt_sat = t.boolean("adapt_while_saturated", True)
    t.finish()
    return ControllerConfig(kind, lam, kv, gamma, kp, kd, masses, known, min_mass, adapt_sat)


def parse_scenario(data: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Validate a scenario given as plain data (a parsed TOML document).

    Raises:
        ConfigError: Anything wrong, with the key, the value and what is allowed.
        UnknownModelError, ModelCompileError: The model cannot be loaded.
    """
    top = _Table(data, "")
    name = top.string("name", Path(source).stem)
    description = top.string("description", "")
    model = top.string("model", required=True)
    arm = load_arm(model)
    _ = arm.params  # the controllers need a planar chain: fail here, not mid-run
    n = arm.n
    duration = top.number("duration", required=True, positive=True)
    seed = top.integer("seed", 0)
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
    st.finish()
    simulation = SimulationConfig(dt, tc, max_speed)

    trajectory = _trajectory(top.table("trajectory"), n)
    controller = _controller(top.table("controller"), arm)

    dr = top.table("drives")
    drives = DriveConfig(dr.boolean("saturation", True), dr.boolean("electrical", True))
    dr.finish()

    se = top.table("sensors")
    skind = se.string("kind", "encoder", choices=SENSOR_KINDS)
    noise = se.array("noise_std", (n,), default=np.zeros(n), scalar_ok=True)
    if np.any(noise < 0):
        raise ConfigError(f"sensors.noise_std must be ≥ 0, got {noise.tolist()}")
    quantize = se.boolean("quantize", True)
    cutoff = se.number("velocity_cutoff", 200.0, positive=True)
    if cutoff >= 0.5 / tc:
        raise ConfigError(
            f"sensors.velocity_cutoff = {cutoff} Hz must be below the Nyquist frequency of the "
            f"control rate, {0.5 / tc:g} Hz"
        )
    se.finish()
    sensors = SensorConfig(skind, noise, quantize, cutoff)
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
        source,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises:
        ConfigError: The file is missing, is not TOML, or a value is wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"scenario file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from None
    return parse_scenario(data, str(path))
