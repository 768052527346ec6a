"""The data a simulation returns: what the writers (metrics, plots, CSV, rerun) read.

``simulate()`` computes a :class:`SimResult` and nothing else; displaying it is the writers'
job. Time series share the first axis T (one row per physics step, at ``t``); n is the number of
joints and p the number of adapted parameters.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Fields of :class:`SimResult` with one row per time step.
TIME_SERIES_FIELDS = (
    "t",
    "q",
    "qd",
    "q_meas",
    "qd_est",
    "q_des",
    "qd_des",
    "qdd_des",
    "x",
    "x_des",
    "tau_cmd",
    "tau_applied",
    "saturated",
    "phi_hat",
    "q_ref",
    "residual",
    "reachable",
    "mode",
)
#: Every array field of :class:`SimResult`, in the order they are saved.
ARRAY_FIELDS = (*TIME_SERIES_FIELDS, "link_lengths", "tau_limit", "phi_true", "thresholds")


def plain(value: Any) -> Any:
    """``value`` as JSON-safe data: arrays and tuples as lists, numpy scalars as Python ones,
    mappings with string keys; anything else as its ``repr`` (a block's parameter of a type
    of its own)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


@dataclass(frozen=True)
class Event:
    """Something that happened at one instant of a run.

    Attributes:
        t: Time [s].
        kind: ``start``, ``end``, ``saturation``, ``fault``, ``detection``,
            ``reconfiguration``, ``unreachable``, ``diverged``, ...
        message: One line for a human.
        joint: Joint index (0-based) the event concerns, if any.
    """

    t: float
    kind: str
    message: str
    joint: int | None = None


@dataclass
class SimResult:
    """Time series and outcome of one closed-loop run.

    Attributes:
        scenario: The validated scenario, as plain data (what was run).
        arm_name: Model name.
        joint_names: Joint names, (n,).
        param_names: Names of the adapted parameters, (p,).
        t: Time [s], (T,).
        q, qd: True joint angles [rad] and speeds [rad/s], (T, n).
        q_meas, qd_est: What the controller saw: encoder angles [rad] and estimated speeds
            [rad/s], (T, n).
        q_des, qd_des, qdd_des: The scenario's desired trajectory [rad, rad/s, rad/s²],
            (T, n).
        x, x_des: End-effector position and its desired value in the plane [m], (T, 2).
        tau_cmd: Joint torque the controller commanded [N·m], (T, n).
        tau_applied: Joint torque the drive delivered [N·m], (T, n).
        saturated: Drive at its torque (current) limit or voltage limit, (T, n) bool.
        phi_hat: Parameter estimates (link masses [kg]), (T, p).
        q_ref: The reference the controller tracked [rad], (T, n): q_des until a
            reconfiguration, then the joint trajectory recomputed around the locked joint.
        residual: The fault detector's residual ρ [``residual_unit``], (T, n) (0 when off).
        reachable: The Cartesian target was within reach of the arm with its held (locked or
            braked) joints, (T,) bool (always true before a reconfiguration).
        mode: What the supervisor did for each joint, (T, n) int: codes of
            :data:`ftcontrol.blocks.ACCOMMODATIONS` (none, compensated, braking, held,
            safe_stop).
        link_lengths: l_i [m], (n,), for forward kinematics and drawing.
        tau_limit: Joint torque limit of each drive [N·m], (n,).
        phi_true: True value of the adapted parameters, (p,).
        thresholds: The detector's thresholds θ_j [``residual_unit``], (n,).
        residual_unit: The unit of ``residual`` and ``thresholds``, as the detector declares it
            (:attr:`ftcontrol.blocks.Detector.residual_unit`; the bundled one's: "N·m").
        blocks: The deciding blocks that ran, by role (``controller``, ``detector``,
            ``supervisor``): ``{"kind": <bundled name or module:Class>, "params": {key:
            value}}``, the validated parameters as plain data (vectors as lists, (n,)); {}
            for a result saved before it was recorded.
        faults: The faults injected (the truth): dicts with joint (0-based), type, time [s],
            value.
        diagnoses: What the detector concluded, one dict per diagnosis it made (a withdrawn
            or revised one included): joint, detected_at [s], diagnosed_at [s], type,
            parameter (when diagnosed), final_parameter (when it ended: a refined k̂),
            ended_at [s] (None: held to the end) and ended ("withdrawn", "revised" or None).
        events: What happened, in time order.
        complete: False when the run stopped early (divergence, a block's failure); the
            arrays then hold the rows computed up to the stop (none, T = 0, for a failure in
            step 0).
        message: Why the run stopped early, or "".
        wall_time: Seconds the run took.
        seed: The seed that drove every random choice of the run.
    """

    scenario: dict[str, Any]
    arm_name: str
    joint_names: tuple[str, ...]
    param_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    qd_est: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray
    x: np.ndarray
    x_des: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    saturated: np.ndarray
    phi_hat: np.ndarray
    link_lengths: np.ndarray
    tau_limit: np.ndarray
    phi_true: np.ndarray
    q_ref: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    residual: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    reachable: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    thresholds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mode: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int8))
    residual_unit: str = "N·m"
    blocks: dict[str, dict[str, Any]] = field(default_factory=dict)
    faults: list[dict[str, Any]] = field(default_factory=list)
    diagnoses: list[dict[str, Any]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    complete: bool = True
    message: str = ""
    wall_time: float = 0.0
    seed: int = 0

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def dt(self) -> float:
        """Time between rows [s]."""
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0

    def events_of(self, kind: str) -> list[Event]:
        """The events of one kind."""
        return [e for e in self.events if e.kind == kind]

    def check(self, min_rows: int = 0) -> None:
        """Check that the arrays agree with each other and with the names: ``t`` (N,),
        the joint series (N, n), ``x``/``x_des`` (N, 2 or 3), ``phi_hat`` (N, p),
        ``tau_limit`` and ``link_lengths`` (n,), ``phi_true`` (p,); the optional ``q_ref``,
        ``residual``, ``mode`` (N, n), ``reachable`` (N,) and ``thresholds`` (n,) may be
        empty. n joints, p parameters, N ≥ ``min_rows`` rows (a figure needs one); every
        array numbers; every event's, fault's and diagnosis' joint one of the n (0-based) or
        none.

        Raises:
            ConfigError: One disagrees; the message names every array that does.
        """
        from ftcontrol.errors import ConfigError

        n, p = len(self.joint_names), len(self.param_names)
        t = np.asarray(self.t)
        rows = t.shape[0] if t.ndim == 1 else -1
        want: dict[str, tuple[tuple[int, ...], ...]] = {"t": ((rows,),)}
        for k in ("q", "qd", "q_meas", "qd_est", "q_des", "qd_des", "qdd_des"):
            want[k] = ((rows, n),)
        for k in ("tau_cmd", "tau_applied", "saturated"):
            want[k] = ((rows, n),)
        want["x"] = want["x_des"] = ((rows, 2), (rows, 3))
        want["phi_hat"] = ((rows, p),)
        for k in ("q_ref", "residual", "mode"):
            want[k] = ((rows, n), (0, 0))
        want["reachable"] = ((rows,), (0,))
        want["link_lengths"] = want["tau_limit"] = ((n,),)
        want["phi_true"] = ((p,),)
        want["thresholds"] = ((n,), (0,))
        bad = []
        for k, shapes in want.items():
            value = getattr(self, k)
            got = np.shape(value)
            kind = np.asarray(value).dtype.kind
            if kind not in "biuf":  # text or objects: no figure or table can take them
                bad.append(f"{k} holds {np.asarray(value).dtype} values, not numbers")
            elif got not in shapes:
                bad.append(f"{k} {got} (expected {' or '.join(map(str, shapes))})")
        if rows < 0:
            bad.insert(0, f"t has shape {t.shape}, not (N,)")
        elif rows < min_rows:
            bad.insert(0, f"{rows} rows, and {min_rows} at least are needed here")
        joints = [("events", e.joint) for e in self.events]
        joints += [(what, d.get("joint")) for what in ("faults", "diagnoses")
                   for d in getattr(self, what)]  # fmt: skip
        for what, j in joints:
            if j is not None and not (isinstance(j, int | np.integer) and 0 <= j < n):
                bad.append(f"{what} name joint {j!r}, not one of the {n} joints (0-based)")
                break
        if np.shape(self.x) != np.shape(self.x_des):
            bad.append(f"x {np.shape(self.x)} and x_des {np.shape(self.x_des)} differ")
        if bad:
            raise ConfigError(
                f"the result's arrays disagree ({n} joints, {p} parameters, {rows} rows): "
                + "; ".join(bad)
            )

    def save(self, path: str | Path) -> None:
        """Write the result to one ``.npz`` file (arrays, and the rest as JSON inside)."""
        meta = {
            "scenario": self.scenario,
            "arm_name": self.arm_name,
            "joint_names": list(self.joint_names),
            "param_names": list(self.param_names),
            "events": [asdict(e) for e in self.events],
            "faults": self.faults,
            "diagnoses": self.diagnoses,
            "complete": self.complete,
            "message": self.message,
            "wall_time": self.wall_time,
            "seed": self.seed,
            "residual_unit": self.residual_unit,
            "blocks": plain(self.blocks),
        }
        arrays = {k: getattr(self, k) for k in ARRAY_FIELDS}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a result written by :meth:`save`.

        Raises:
            ConfigError: The file is missing, or is not a result :meth:`save` wrote (not an
                ``.npz``, truncated, or without its fields); the message names the file.
        """
        from ftcontrol.errors import ConfigError

        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"result file {str(path)!r} does not exist")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in ARRAY_FIELDS if k in z}
            result = cls(
                scenario=meta["scenario"],
                arm_name=meta["arm_name"],
                joint_names=tuple(meta["joint_names"]),
                param_names=tuple(meta["param_names"]),
                events=[Event(**e) for e in meta["events"]],
                faults=meta.get("faults", []),
                diagnoses=meta.get("diagnoses", []),
                complete=meta["complete"],
                message=meta["message"],
                wall_time=meta["wall_time"],
                seed=meta["seed"],
                residual_unit=str(meta.get("residual_unit", "N·m")),  # older files: N·m
                blocks=meta.get("blocks") or {},
                **arrays,
            )
            result.check()
            return result
        except ConfigError as exc:
            raise ConfigError(f"{str(path)!r} is not a whole result (result.npz): {exc}") from None
        except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile) as exc:
            why = str(exc)
            if "allow_pickle" in why:  # numpy's advice to unpickle an unknown file: not ours
                why = "it is no npz archive (numpy reads it as a pickle, which is never loaded)"
            raise ConfigError(
                f"{str(path)!r} is not a result ftcontrol wrote (result.npz): {why}"
            ) from None


def check_result(value: object, who: str, min_rows: int = 0) -> SimResult:
    """``value`` itself if it is a :class:`SimResult`, else a ConfigError saying what
    ``who`` (a writer's name) takes."""
    if not isinstance(value, SimResult):
        from ftcontrol.errors import ConfigError

        raise ConfigError(
            f"{who} takes a SimResult (from simulate(...) or SimResult.load(path)), got "
            f"{type(value).__name__} {str(value)[:60]!r}"
        )
    value.check(min_rows)  # a hand-made result whose arrays disagree: named here, not in a plot
    return value


def synthetic_result(n: int = 3, duration: float = 1.0, dt: float = 0.001) -> SimResult:
    """A small, physically consistent result without simulating, for testing writers.

    The joints follow sinusoids; the "real" arm lags the desired one by a small offset; the
    torque of joint 1 exceeds its limit part of the time.
    """
    from ftcontrol.kinematics import forward_kinematics_batch

    t = np.arange(0.0, duration + 0.5 * dt, dt)
    k = np.arange(1, n + 1)
    q_des = 0.4 * np.sin(np.outer(t, k) * 2.0) + 0.5
    qd_des = 0.8 * k * np.cos(np.outer(t, k) * 2.0)
    qdd_des = -1.6 * k**2 * np.sin(np.outer(t, k) * 2.0)
    q = q_des - 0.01 * np.exp(-t)[:, None]
    lengths = np.linspace(0.35, 0.2, n)
    tau_limit = np.linspace(30.0, 8.0, n)
    tau_cmd = tau_limit * 1.2 * np.sin(np.outer(t, k) * 3.0)
    tau_applied = np.clip(tau_cmd, -tau_limit, tau_limit)
    p = n
    phi_true = np.linspace(6.0, 2.0, p)
    phi_hat = phi_true * (1.0 - 0.5 * np.exp(-3.0 * t))[:, None]
    return SimResult(
        scenario={"name": "synthetic", "model": "synthetic", "duration": duration},
        arm_name="synthetic",
        joint_names=tuple(f"joint{i + 1}" for i in range(n)),
        param_names=tuple(f"m{i + 1}" for i in range(p)),
        t=t,
        q=q,
        qd=qd_des,
        q_meas=q,
        qd_est=qd_des,
        q_des=q_des,
        qd_des=qd_des,
        qdd_des=qdd_des,
        x=forward_kinematics_batch(lengths, q),
        x_des=forward_kinematics_batch(lengths, q_des),
        tau_cmd=tau_cmd,
        tau_applied=tau_applied,
        saturated=np.abs(tau_cmd) > tau_limit,
        phi_hat=phi_hat,
        link_lengths=lengths,
        tau_limit=tau_limit,
        phi_true=phi_true,
        q_ref=q_des,
        residual=0.1 * tau_cmd,
        reachable=np.ones(len(t), dtype=bool),
        thresholds=0.25 * tau_limit,
        mode=np.zeros((len(t), n), dtype=np.int8),
        events=[Event(0.0, "start", "run starts"), Event(duration, "end", "run ends")],
    )
