"""The plug-in protocol: what a controller, a detector or a supervisor is, what it reads and
writes, and how one is found.

A deciding block (controller, detector, supervisor) is a class that **declares**:

* ``params`` — its parameter table in the scenario, key → :class:`Param` (validated like every
  other key); with ``constants`` (key → :class:`Field`, values it derives once from the nominal
  model in :meth:`Block.setup`) they make the block's read-only ``params`` record;
* ``state`` — its memory, name → :class:`Field` (shape in joints ``"n"``, unit, initial
  value): the ``state`` record, written by the block's hooks only;
* ``reads`` — per hook, the signals (:data:`SIGNALS`) it reads: the ``inp`` record holds a copy
  of each, taken just before the call, so a block cannot change another's signal;
* ``outputs`` — signals of its own beyond its role's (:data:`ROLE_HOOKS` names which signals
  each role's hooks write), for another plug-in to read.

Every hook has one shape, ``hook(clock, inp, state, params, out)``:

* ``clock`` — a record: ``step`` (physics step k, int), ``tick`` (control tick, int; a tick is
  every ``decimation``-th step), ``t`` (time k·dt [s]), ``period`` (control period T_c [s]);
* ``inp`` — the declared inputs by name (``inp.q`` (n,) [rad], ``inp.restart`` a float, ...);
* ``state``, ``params`` — the block's own records (fields by name);
* ``out`` — the block's outputs by name, written in place (``out.tau[j] = ...``); they keep
  their value from one tick to the next.

Records are numpy structured scalars: plain Python hooks get ``numpy.record`` views (``inp``
and ``params`` read-only: a write raises), Numba hooks get Numba records. The diagram
(:mod:`ftcontrol.blocks.diagram`) is built from the declarations: a signal read but written by
no block, or written by two, is refused before the run, naming both blocks and the signal.

Two ways to write the hooks, chosen per block:

* **plain Python** — ordinary methods (``def compute(self, clock, inp, state, params, out)``);
  the closed loop then runs a Python callback (see the README for the cost per step).
* **Numba** — ``compute = staticmethod(numba.njit(fn))``, no ``self``: all the block's memory is
  in ``state``. When every hook is Numba-compiled the whole closed loop is compiled into one
  native MuJoCo control callback, cached on disk (keyed by the plug-in's own source files and
  ftcontrol's): no Python runs per physics step, and the second process does not compile.

A plug-in is named in a scenario by import path: ``kind = "my_package.my_module:MyController"``.
The bundled blocks (:mod:`ftcontrol.blocks.controllers`, :mod:`ftcontrol.blocks.detector`,
:mod:`ftcontrol.blocks.supervisor`) are written against the same protocol and registered under
short names (``adaptive``, ``momentum``, ``reconfigure``, ...).
"""

from __future__ import annotations

import importlib
import os
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import mujoco
import numpy as np
from numba import njit
from numba.core.dispatcher import Dispatcher

from ftcontrol.dynamics.serial import SerialChain
from ftcontrol.errors import ConfigError, FtcontrolError
from ftcontrol.params import PlanarChainParams


class PluginError(FtcontrolError):
    """A plug-in could not be loaded, does not implement the protocol, or failed in a step.

    ``result`` holds what was computed up to a failure in a step (marked incomplete).
    """

    def __init__(self, message: str, result: object | None = None) -> None:
        self.result = result
        super().__init__(message)


@dataclass(frozen=True)
class Nominal:
    """What the controller's side knows: the nominal model and the data sheets, no truth.

    Attributes:
        arm_name: Model name.
        joint_names: Joint names, base to tip, (n,).
        params: The nominal link parameters of the hand-derived planar equations read from the
            MJCF (l, l_c, m, I_zz, armature, damping, Coulomb friction); None for an arm that
            is not a planar chain with vertical axes. The plant may differ (a payload), the
            controller is not told.
        model: A private copy of the nominal compiled ``MjModel`` (for a plug-in that wants
            MuJoCo's or Pinocchio's nominal dynamics); not the model the plant simulates.
        torque_limit: Joint-side torque limit N τ_peak the drives enforce in this run [N·m],
            (n,) (inf: none, with ``drives.saturation = false``).
        rated_torque_limit: The MJCF's N τ_peak [N·m], (n,), whatever the run enforces.
        gear: Gear ratio N [–], (n,).
        torque_peak: Motor peak torque [N·m], (n,).
        drive_time_constant: The drive's L/R time constant τ_e [s], (n,).
        encoder_resolution: One encoder count at the joint [rad], (n,) (0: not quantised).
        noise_std: The encoders' specified white noise [rad], (n,).
        timestep: Physics step [s].
        control_period: Control period T_c [s].
        velocity_cutoff: Cut-off of the speed estimate's filter [Hz].
        ideal_sensors: True when the sensors give the exact angle and speed.
        q_start: The reference's starting point q_d(0) [rad], (n,).
        brake_delay: Time from a brake command to the brake holding the joint [s].
        chain: The nominal serial chain of any arm (:mod:`ftcontrol.dynamics.serial`: M, C,
            G and the regressors with gravity, the tool's kinematics), read from the MJCF.
    """

    arm_name: str
    joint_names: tuple[str, ...]
    params: PlanarChainParams | None
    model: mujoco.MjModel
    torque_limit: np.ndarray
    rated_torque_limit: np.ndarray
    gear: np.ndarray
    torque_peak: np.ndarray
    drive_time_constant: np.ndarray
    encoder_resolution: np.ndarray
    noise_std: np.ndarray
    timestep: float
    control_period: float
    velocity_cutoff: float
    ideal_sensors: bool
    q_start: np.ndarray
    brake_delay: float = 0.01
    chain: SerialChain | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def drive_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The known drive terms (armature [kg·m²], viscous [N·m·s/rad] and Coulomb [N·m]
        friction at each joint, (n,) each), from the planar parameters or the serial chain.

        Raises:
            ConfigError: The Nominal has neither (one built by hand without its chain).
        """
        if self.params is not None:
            p = self.params
            return p.armature, p.damping, p.frictionloss
        if self.chain is None:
            raise ConfigError(
                f"{self.arm_name}: the nominal model has neither the planar parameters nor the "
                "serial chain"
            )
        c = self.chain
        return c.armature, c.damping, c.frictionloss

    def masses(self) -> np.ndarray:
        """The nominal link masses [kg] (n,), welded bodies included (a copy)."""
        if self.params is not None:
            return self.params.mass.copy()
        assert self.chain is not None
        return self.chain.mass


@dataclass(frozen=True)
class CheckContext:
    """What a block's :meth:`Block.check` may use while the scenario is validated.

    Attributes:
        n: Number of joints.
        timestep: Physics step [s].
        control_period: Control period T_c [s].
        rated_torque_limit: The MJCF's joint torque limits N τ_peak [N·m], (n,) (inf: none).
    """

    n: int
    timestep: float
    control_period: float
    rated_torque_limit: np.ndarray


@dataclass(frozen=True)
class Param:
    """One key of a block's parameter table.

    Attributes:
        type: ``"vector"`` (n numbers, or one number for all), ``"number"``, ``"integer"``,
            ``"bool"`` or ``"string"``.
        default: Value when the key is absent (None with ``required`` false: the block gets
            None).
        required: The key must be given.
        positive: Numbers (every entry) must be > 0.
        minimum: Numbers must be ≥ this.
        choices: Allowed strings.
        doc: One line, with the unit in brackets, for error messages and the README.
    """

    type: str
    default: Any = None
    required: bool = False
    positive: bool = False
    minimum: float | None = None
    choices: tuple[str, ...] = ()
    doc: str = ""


PARAM_TYPES = ("vector", "number", "integer", "bool", "string")


def validate_params(spec: Mapping[str, Param], table: Any, n: int) -> dict[str, Any]:
    """The validated parameters of a block from its scenario table (a ``_Table``).

    Raises:
        ConfigError: A key is missing, unknown (the valid ones are listed) or of the wrong type.
    """
    out: dict[str, Any] = {}
    for key, p in spec.items():
        if p.type not in PARAM_TYPES:
            raise PluginError(
                f"{table.where}.{key}: parameter type {p.type!r} is not one of "
                f"{', '.join(PARAM_TYPES)}"
            )
        if p.type == "vector":
            default = (
                None
                if p.default is None
                else np.broadcast_to(np.asarray(p.default, dtype=float), (n,)).copy()
            )
            val = table.array(
                key,
                (n,),
                required=p.required,
                default=default,
                positive=p.positive,
                scalar_ok=True,
            )
            if val is not None and p.minimum is not None and np.any(val < p.minimum):
                raise ConfigError(f"{table.where}.{key} must be ≥ {p.minimum}, got {val.tolist()}")
        elif p.type == "number":
            val = table.number(
                key, p.default, required=p.required, positive=p.positive, minimum=p.minimum
            )
        elif p.type == "integer":
            val = table.integer(key, p.default, required=p.required, minimum=p.minimum)
        elif p.type == "bool":
            val = table.boolean(key, p.default, required=p.required)
        else:
            val = table.string(key, p.default, required=p.required, choices=p.choices or None)
        out[key] = val
    return out


# -- fields and signals ---------------------------------------------------------------------

_SHAPE_EXPR = re.compile(r"^[n0-9+\-* ()]+$")


def resolve_shape(shape: tuple, n: int, where: str) -> tuple[int, ...]:
    """A declared shape with ``"n"`` (or an expression of it, ``"n + 3"``) for the joints."""
    out = []
    for d in shape:
        if isinstance(d, bool) or not isinstance(d, int | str):
            raise PluginError(
                f"{where}: shape {shape!r}: each entry is an int or an expression of n"
            )
        if isinstance(d, str):
            if not _SHAPE_EXPR.match(d):
                raise PluginError(f"{where}: shape entry {d!r} is not an expression of n")
            d = eval(d, {"__builtins__": {}}, {"n": n})  # digits, n and + - * ( ) only
        if d < 0:
            raise PluginError(f"{where}: shape {shape!r} gives {d} < 0 for n = {n}")
        out.append(int(d))
    return tuple(out)


DTYPES = ("float64", "int64", "bool")


@dataclass(frozen=True)
class Field:
    """A named field of a block's ``state`` or ``constants`` record.

    Attributes:
        shape: () a scalar, ("n",) one value per joint (default), ("n", 4), (64, "n"), ...
        unit: Its unit, e.g. ``"rad"``, ``"N·m"``, ``"–"``.
        doc: One line.
        dtype: ``"float64"`` (default), ``"int64"`` or ``"bool"``.
        init: Initial value of every entry (before :meth:`Block.setup`).
    """

    shape: tuple = ("n",)
    unit: str = "–"
    doc: str = ""
    dtype: str = "float64"
    init: float = 0.0


@dataclass(frozen=True)
class Signal:
    """A signal between blocks: one writer, any number of readers.

    Attributes:
        shape: () a scalar (read as a float), ("n",) one value per joint, ("n", 4), ...
        unit: Its unit.
        doc: One line.
        init: Its value before its writer first writes it.
    """

    shape: tuple = ("n",)
    unit: str = "–"
    doc: str = ""
    init: float = 0.0


#: The diagnosis table's columns: the physics step the detection began (−1: none), the step of
#: the diagnosis (−1: none, or withdrawn), the fault code (:data:`FAULT_NAMES`), its parameter.
DG_DETECTED, DG_DIAGNOSED, DG_TYPE, DG_PARAM = range(4)
DG_COLS = 4

#: The loop's signals, by name: every one has one writer (the role in ``writer``), and a block
#: reads any of them by naming it in its ``reads``. None is the plant's truth.
SIGNALS: dict[str, Signal] = {
    "y": Signal(unit="rad", doc="the encoders' readings (their faults, noise and counts included)"),
    "w": Signal(unit="rad/s", doc="the speed sensors' reading (ideal sensors; else 0)"),
    "q": Signal(unit="rad", doc="the conditioned angle: y − the supervisor's correction"),
    "v": Signal(unit="rad/s", doc="the speed estimate (filtered difference of q, or w)"),
    "q_ref": Signal(unit="rad", doc="the reference the controller tracks"),
    "qd_ref": Signal(unit="rad/s", doc="its speed"),
    "qdd_ref": Signal(unit="rad/s²", doc="its acceleration"),
    "reachable": Signal((), "–", "1.0 while this tick's path target is reachable", 1.0),
    "rejoin": Signal(
        (),
        "s",
        "while the target is out of reach, the time until the path comes back into reach"
        " (0 while reachable; −1: it never does, or the reference cannot tell)",
        -1.0,
    ),
    "task": Signal(
        ("3 * n + 6",),
        "mixed",
        "this step's row of the planned task: q_d, q̇_d, q̈_d (n each), then the tool's x_d, ẋ_d,"
        " ẍ_d (2 each planar; 3 each spatial, then R_d (9), ω_d, ω̇_d (3 each))",
    ),
    "tau": Signal(unit="N·m", doc="the control law's joint torque command"),
    "tau_sent": Signal(unit="N·m", doc="the command sent to the drives, after the supervisor"),
    "enabled": Signal(unit="–", doc="1.0 for a joint still driven, 0.0 for one given up", init=1.0),
    "masses": Signal(unit="kg", doc="the link masses the controller believes (φ̂)"),
    "residual": Signal(unit="(the detector's)", doc="the detector's statistic, against θ"),
    "diagnosis": Signal(("n", DG_COLS), "mixed", "the diagnosis table (DG_* columns)", -1.0),
    "restart": Signal((), "–", "1.0: a model-based residual restarts this tick"),
    "correction": Signal(unit="rad", doc="subtracted from each reading (a diagnosed bias)"),
    "brake": Signal(unit="–", doc="1.0: the joint's brake is commanded (latched by the plant)"),
    "mode": Signal(unit="–", doc="what the supervisor does for the joint (ACC_* code)"),
    "hold": Signal(unit="tick", doc="tick the joint was last held from (−1: free)", init=-1.0),
    "hold_angle": Signal(unit="rad", doc="where a held joint is held"),
    "stop": Signal((), "s", "> 0: bring the arm to rest within this time (a safe stop)"),
}

#: Who writes the standard signals (the simulator's encoders, the speed estimator, the
#: reference, and the deciding roles' hooks).
SIGNAL_WRITERS: dict[str, str] = {
    "y": "encoders",
    "w": "encoders",
    "q": "estimator",
    "v": "estimator",
    "q_ref": "reference",
    "qd_ref": "reference",
    "qdd_ref": "reference",
    "reachable": "reference",
    "rejoin": "reference",
    "task": "task",
    "tau": "controller.compute",
    "tau_sent": "supervisor.allocate",
    "enabled": "supervisor.allocate",
    "masses": "controller.update",
    "residual": "detector.update",
    "diagnosis": "detector.read/update",
    "restart": "supervisor.on_read",
    "correction": "supervisor.on_read",
    "brake": "supervisor.on_diagnosis",
    "mode": "supervisor.on_diagnosis",
    "hold": "supervisor.on_diagnosis",
    "hold_angle": "supervisor.on_diagnosis",
    "stop": "supervisor.on_diagnosis",
}


@dataclass(frozen=True)
class HookSpec:
    """What a role's hook writes, and whether a block of the role must define it."""

    writes: tuple[str, ...]
    required: bool = False
    doc: str = ""


#: Each role's hooks, in the order the diagram calls them within a tick (interleaved across
#: roles, see :mod:`ftcontrol.blocks.diagram`), and the signals each writes.
ROLE_HOOKS: dict[str, dict[str, HookSpec]] = {
    "controller": {
        "compute": HookSpec(("tau",), True, "the control law: out.tau [N·m] (n,)"),
        "update": HookSpec(
            ("masses",), False, "after the supervisor: its estimates, out.masses [kg] (n,)"
        ),
    },
    "detector": {
        "read": HookSpec(("diagnosis",), False, "on the raw readings, before the speed estimate"),
        "update": HookSpec(
            ("residual", "diagnosis"), True, "after the command is sent: out.residual, diagnoses"
        ),
    },
    "supervisor": {
        "on_read": HookSpec(
            ("restart", "correction"), False, "before the speed estimate: reading corrections"
        ),
        "on_diagnosis": HookSpec(
            ("brake", "mode", "hold", "hold_angle", "stop"),
            False,
            "after the detector: brakes, held joints (the reference replans), a safe stop",
        ),
        "allocate": HookSpec(
            ("tau_sent", "enabled"), False, "between the law and the drives (default: τ as is)"
        ),
    },
    "estimator": {
        "estimate": HookSpec(("q", "v"), True, "the conditioned angle and the speed estimate"),
    },
    "reference": {
        "step": HookSpec(
            ("q_ref", "qd_ref", "qdd_ref", "reachable", "rejoin"), True, "this tick's reference"
        ),
        "replan": HookSpec(
            ("q_ref", "qd_ref", "qdd_ref"), False, "after the supervisor: around held joints"
        ),
    },
}

#: The clock record every hook is handed.
CLOCK_DTYPE = np.dtype([("step", "<i8"), ("tick", "<i8"), ("t", "<f8"), ("period", "<f8")])


def record_dtype(fields: Mapping[str, tuple[tuple[int, ...], str]]) -> np.dtype:
    """A structured dtype of named fields, name → (shape, dtype); always ``_status`` last (an
    int64 the contract functions set when they are misused, see :func:`diagnose`)."""
    spec: list[tuple] = []
    for name, (shape, dt) in fields.items():
        code = "?" if dt == "bool" else np.dtype(dt).str
        spec.append((name, code, shape) if shape else (name, code))
    spec.append(("_status", "<i8"))
    return np.dtype(spec)


def new_record(dtype: np.dtype) -> np.ndarray:
    """A 1-element structured array of ``dtype``, zeros (the record is ``a[0]``)."""
    return np.zeros(1, dtype=dtype)


# -- what a detector tells the supervisor ----------------------------------------------------

#: ``out._status`` codes the contract functions set (the loop then stops with a PluginError).
STATUS_BAD_JOINT, STATUS_BAD_CODE = 1, 2


@njit(cache=True)
def _ok(out, j, code):
    n = out.diagnosis.shape[0]
    if j < 0 or j >= n:
        out._status = STATUS_BAD_JOINT
        return False
    if code < 0 or code >= N_FAULTS:
        out._status = STATUS_BAD_CODE
        return False
    return True


@njit(cache=True)
def detect(out, clock, j):
    """Mark joint j's detection at this step (kept if already marked). The supervisor acts on
    diagnoses only; detection times are for the result."""
    if _ok(out, j, 0) and out.diagnosis[j, DG_DETECTED] < 0.0:
        out.diagnosis[j, DG_DETECTED] = clock.step


@njit(cache=True)
def diagnose(out, clock, j, code, param):
    """Diagnose joint j (0-based) with fault ``code`` (``F_*``) and its parameter (k for a loss of
    effectiveness, the stuck torque [N·m], the bias [rad], the lock angle [rad]; 0 otherwise).

    A diagnosis at a new step is a new decision: the bundled supervisor undoes what it did for
    the joint's previous one and acts on this one. Detection is marked now if it was not.
    ``F_NONE`` is no diagnosis (it would leave the joint "diagnosed" with nothing): a bad code,
    like one outside ``FAULT_NAMES``; :func:`withdraw` clears a diagnosis.
    """
    if not _ok(out, j, code):
        return
    if code == F_NONE:
        out._status = STATUS_BAD_CODE
        return
    if out.diagnosis[j, DG_DETECTED] < 0.0:
        out.diagnosis[j, DG_DETECTED] = clock.step
    out.diagnosis[j, DG_DIAGNOSED] = clock.step
    out.diagnosis[j, DG_TYPE] = code
    out.diagnosis[j, DG_PARAM] = param


@njit(cache=True)
def refine(out, j, param):
    """A better estimate of joint j's diagnosed parameter, without a new decision: the bundled
    supervisor follows it for a loss of effectiveness (the gain it divides by)."""
    if _ok(out, j, 0):
        out.diagnosis[j, DG_PARAM] = param


@njit(cache=True)
def withdraw(out, j):
    """Joint j's diagnosis is withdrawn (the evidence contradicts it): the supervisor undoes
    what it did (a brake, once commanded, stays). Its detection is cleared too."""
    if _ok(out, j, 0):
        out.diagnosis[j, DG_DETECTED] = -1.0
        out.diagnosis[j, DG_DIAGNOSED] = -1.0
        out.diagnosis[j, DG_TYPE] = F_NONE
        out.diagnosis[j, DG_PARAM] = 0.0


@njit(cache=True)
def diagnosed(diag, j):
    """Whether joint j holds a diagnosis in a diagnosis table (``inp.diagnosis`` or
    ``out.diagnosis``); its code is ``diag[j, DG_TYPE]``."""
    return diag[j, DG_DIAGNOSED] >= 0.0


# -- the three deciding roles ---------------------------------------------------------------


class Block:
    """What every deciding block has: a kind, its declarations, its records.

    Attributes:
        kind: The name a scenario uses, for a bundled block ("": a plug-in, named by its
            import path ``module:Class``, see :func:`block_name`).
        params: Parameter declaration: key → :class:`Param` (the scenario's table).
        constants: Values derived once from the nominal model: name → :class:`Field`, filled
            by :meth:`setup`; read-only in the hooks, in the same ``params`` record.
        state: The block's memory: name → :class:`Field`.
        reads: Per hook, the signals it reads (names of :data:`SIGNALS` or of another block's
            ``outputs``), e.g. ``{"compute": ("q", "v", "q_ref", "qd_ref")}``. A hook defined
            but not listed reads nothing.
        outputs: Signals of its own beyond its role's, name → :class:`Signal`; ``writes``
            names the hook that writes each (default: the role's first defined hook).
    """

    kind: ClassVar[str] = ""
    role: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}
    constants: ClassVar[dict[str, Field]] = {}
    state: ClassVar[dict[str, Field]] = {}
    reads: ClassVar[dict[str, tuple[str, ...]]] = {}
    outputs: ClassVar[dict[str, Signal]] = {}
    writes: ClassVar[dict[str, str]] = {}

    def __init__(self, nominal: Nominal, params: Mapping[str, Any]) -> None:
        self.nominal = nominal
        self.config = dict(params)

    @classmethod
    def check(cls, params: dict[str, Any], ctx: CheckContext, where: str) -> None:
        """Cross-key validation of the parameters (raise ConfigError); default: none."""

    def setup(self, params: Any, state: Any) -> None:
        """Fill the ``constants`` of the ``params`` record and the ``state`` record's initial
        values (numpy records, writable here only), once before the run. Default: nothing
        (every field starts at its ``init``)."""

    @classmethod
    def hooks(cls) -> tuple[str, ...]:
        """The role's hooks this block defines, in the role's order."""
        return tuple(h for h in ROLE_HOOKS[cls.role] if callable(getattr(cls, h, None)))


class Controller(Block):
    """A control law: from measurements and references to joint torques.

    Hooks (``hook(clock, inp, state, params, out)``):

    ``compute`` (required) — writes ``out.tau`` [N·m] (n,), the torque command. It typically
    reads ``q``, ``v`` (the measurements) and ``q_ref``, ``qd_ref``, ``qdd_ref`` (the reference,
    which the supervisor may have re-planned).

    ``update`` (optional) — after the supervisor's allocation, e.g. reading ``tau_sent`` (the
    command actually sent [N·m]) and ``enabled`` (1.0 for a joint still driven, 0.0 for one
    given up): writes ``out.masses`` [kg] (n,), the link masses it now believes (the
    detector's model with ``model = "estimates"``, and the logged φ̂). It starts at
    :meth:`initial_masses` and keeps its value if not written.
    """

    role = "controller"

    def initial_masses(self) -> np.ndarray:
        """The link masses [kg] (n,) the controller starts from (default: nominal)."""
        return self.nominal.masses()


class Detector(Block):
    """Residual generation and isolation: from what the controller sees to diagnoses.

    Hooks (``hook(clock, inp, state, params, out)``):

    ``read`` (optional) — at each tick on the raw readings (``y``, and last tick's ``v``),
    before the speed estimate: may write ``out.diagnosis`` (an ``encoder_bias`` diagnosed here
    is corrected in the same tick).

    ``update`` (required) — after the command is sent (``q``, ``v``, ``q_ref``, ``tau_sent``,
    ``masses``, ``restart``: 1.0 when a model-based residual should restart): writes
    ``out.residual`` (n,), the statistic compared with :attr:`thresholds` (in
    :attr:`residual_unit`; logged, drawn and recorded), and its diagnoses in
    ``out.diagnosis`` (n, 4) through :func:`diagnose`, :func:`refine`, :func:`withdraw`.

    Attributes:
        residual_unit: The unit of the residual and the thresholds (default ``"N·m"``).
        thresholds: θ (n,) in that unit, positive (inf: never); set by the constructor and
            checked when the block is built.
    """

    role = "detector"
    residual_unit: ClassVar[str] = "N·m"
    thresholds: np.ndarray


class Supervisor(Block):
    """What is done about a diagnosis: accommodation commands to the other blocks.

    Hooks (``hook(clock, inp, state, params, out)``):

    ``on_read`` (optional) — after the detector's read stage, before the speed estimate
    (e.g. reading ``diagnosis``): writes ``out.correction`` [rad] (n,), subtracted from each
    reading from now on (the estimator restarts its difference), and ``out.restart`` (1.0: a
    model-based residual restarts this tick).

    ``on_diagnosis`` (optional) — after the detector's update: writes ``out.brake`` (1.0:
    engage the joint's brake; latched by the plant ``brake_delay`` later), ``out.hold``
    (the tick a joint was held from, −1 free: the reference re-plans around every held joint
    whenever this changes) with ``out.hold_angle`` [rad], ``out.stop`` (> 0: a safe stop of the
    whole arm within that many seconds; final) and ``out.mode`` (n,), one of
    :data:`ACCOMMODATIONS` by code (logged).

    ``allocate`` (optional) — between the control law and the drives, reading ``tau``: writes
    ``out.tau_sent`` [N·m] and ``out.enabled`` (n,). Without it τ is sent as it is.
    """

    role = "supervisor"


class Estimator(Block):
    """The speed estimator: readings to the conditioned angle and speed (hook ``estimate``,
    writes ``out.q`` [rad], ``out.v`` [rad/s]). Bundled: :mod:`ftcontrol.blocks.sensors`."""

    role = "estimator"


class Reference(Block):
    """The reference: the task to the joint reference (hook ``step``), re-planned around the
    held joints (hook ``replan``). Bundled: :mod:`ftcontrol.blocks.reference`."""

    role = "reference"


#: What the supervisor does for a joint, by the code it writes in ``mode``: nothing; a
#: compensation (a corrected gain or reading); its brake commanded and engaging; held (locked
#: or braked, the reference re-planned around it); a safe stop of the whole arm.
ACCOMMODATIONS = ("none", "compensated", "braking", "held", "safe_stop")
ACC_NONE, ACC_COMPENSATED, ACC_BRAKING, ACC_HELD, ACC_SAFE_STOP = range(5)

# fault type codes, shared by the plant (injection) and the diagnosis
(
    F_NONE,
    F_LOCK,
    F_FREE_SWING,
    F_LOSS_OF_EFFECTIVENESS,
    F_STUCK,
    F_ENCODER_BIAS,
    F_ENCODER_FROZEN,
    F_UNKNOWN,
) = range(8)
#: Names of the fault types, by code (as written in scenario files and metrics).
FAULT_NAMES = (
    "none",
    "lock",
    "free_swing",
    "loss_of_effectiveness",
    "stuck",
    "encoder_bias",
    "encoder_frozen",
    "unknown",
)
N_FAULTS = len(FAULT_NAMES)

ROLES: dict[str, type[Block]] = {
    "controller": Controller,
    "detector": Detector,
    "supervisor": Supervisor,
    "estimator": Estimator,
    "reference": Reference,
}


@dataclass
class Registry:
    """Bundled blocks of one role, by short name."""

    role: str
    bundled: dict[str, type[Block]] = field(default_factory=dict)

    def names(self) -> tuple[str, ...]:
        return tuple(self.bundled)

    def resolve(self, kind: str, where: str) -> type[Block]:
        """The class a scenario's ``kind`` names: a bundled name or ``module:Class``.

        Raises:
            ConfigError: Neither a bundled name nor an import path.
            PluginError: The path does not import, or the class breaks the protocol.
        """
        if kind in self.bundled:
            return self.bundled[kind]
        if ":" not in kind:
            raise ConfigError(
                f"{where} = {kind!r} is not one of: {', '.join(self.bundled)}; a plug-in is "
                f'named by import path, e.g. "my_package.my_module:My{self.role.title()}"'
            )
        return load_plugin(kind, self.role, where)


def _import_error(path: str, mod_name: str, exc: BaseException) -> str:
    """The import failure with the plug-in's own file and line (its innermost frame there)."""
    where = ""
    if isinstance(exc, SyntaxError) and exc.filename:
        where = f" at {exc.filename}:{exc.lineno}"
    else:
        tb = exc.__traceback__
        last = None
        while tb is not None:
            fname = tb.tb_frame.f_code.co_filename
            if "importlib" not in fname and "<frozen" not in fname:
                last = (fname, tb.tb_lineno)
            tb = tb.tb_next
        if last is not None:
            where = f" at {last[0]}:{last[1]}"
    return f"module {mod_name!r} does not import{where} ({type(exc).__name__}: {exc})"


def load_plugin(path: str, role: str, where: str = "kind") -> type[Block]:
    """Import ``module:Class`` and check that it implements the ``role``'s protocol.

    Raises:
        PluginError: The module does not import (its file and line named), has no such class,
            or the class is not a :class:`Controller` / :class:`Detector` / :class:`Supervisor`
            with its required hooks and valid declarations.
    """
    mod_name, _, cls_name = path.partition(":")
    if not mod_name or not cls_name:
        raise PluginError(f"{where} = {path!r}: a plug-in path is 'module.path:ClassName'")
    cwd = os.getcwd()
    if cwd not in sys.path:  # a user's package beside the scenarios, as pytest finds tests
        sys.path.append(cwd)
    try:
        mod = importlib.import_module(mod_name)
    except Exception as exc:  # any import failure is the plug-in's, reported as such
        raise PluginError(f"{where} = {path!r}: {_import_error(path, mod_name, exc)}") from None
    obj = mod
    for part in cls_name.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise PluginError(f"{where} = {path!r}: module {mod_name!r} has no {cls_name!r}")
    base = ROLES[role]
    if not (isinstance(obj, type) and issubclass(obj, base)):
        raise PluginError(
            f"{where} = {path!r} is not a {role}: subclass ftcontrol.blocks.{base.__name__} "
            f"and define {', '.join(h for h, s in ROLE_HOOKS[role].items() if s.required)}"
        )
    check_declarations(obj, f"{where} = {path!r}")
    return obj


#: Field names a record view of a Python hook uses itself (diagram.RecordView).
RESERVED_FIELDS = ("data",)


def check_declarations(cls: type[Block], where: str) -> None:
    """The class-level declarations of a block: its required hooks, ``params`` of
    :class:`Param`, ``state`` / ``constants`` of :class:`Field`, ``reads`` of known hooks and
    names, ``outputs`` of :class:`Signal` not clashing with the standard signals.

    Raises:
        PluginError: The first wrong declaration, with the valid options.
    """
    role = cls.role
    hooks = ROLE_HOOKS[role]
    missing = [h for h, s in hooks.items() if s.required and not callable(getattr(cls, h, None))]
    if missing:
        raise PluginError(f"{where} does not define {', '.join(missing)} (hooks of a {role}: "
                          f"{', '.join(hooks)})")  # fmt: skip
    for attr, kind in (("params", Param), ("state", Field), ("constants", Field),
                       ("outputs", Signal)):  # fmt: skip
        decl = getattr(cls, attr)
        if not isinstance(decl, Mapping):
            raise PluginError(f"{where}: {attr} must be a dict of name → {kind.__name__}")
        bad = [k for k, p in decl.items() if not isinstance(p, kind)]
        if bad:
            raise PluginError(f"{where}: {attr} {bad} are not ftcontrol.blocks.{kind.__name__}")
        for k, p in decl.items():
            if not isinstance(k, str) or not k.isidentifier() or k.startswith("_"):
                raise PluginError(f"{where}: {attr} name {k!r} is not an identifier (no leading _)")
            if k in RESERVED_FIELDS:
                raise PluginError(
                    f"{where}: {attr} name {k!r} is reserved (a Python hook's record view uses "
                    f"it); reserved: {', '.join(RESERVED_FIELDS)}"
                )
            dtype = getattr(p, "dtype", "float64")
            if dtype not in DTYPES:
                raise PluginError(f"{where}: {attr}.{k} dtype {dtype!r} is not one of {DTYPES}")
    clash = set(cls.params) & set(cls.constants)
    if clash:
        raise PluginError(f"{where}: {sorted(clash)} declared both in params and constants")
    own = set(cls.outputs) & set(SIGNALS)
    if own:
        raise PluginError(f"{where}: outputs {sorted(own)} are standard signals; name them "
                          "otherwise")  # fmt: skip
    if not isinstance(cls.reads, Mapping):
        raise PluginError(f"{where}: reads must be a dict of hook → signal names")
    for hook, names in cls.reads.items():
        if hook not in hooks:
            raise PluginError(
                f"{where}: reads[{hook!r}]: a {role} has no hook {hook!r}; its hooks: "
                f"{', '.join(hooks)}"
            )
        if not callable(getattr(cls, hook, None)):
            raise PluginError(f"{where}: reads[{hook!r}] is declared but {hook} is not defined")
        if isinstance(names, str) or not all(isinstance(s, str) for s in names):
            raise PluginError(f"{where}: reads[{hook!r}] must be a tuple of signal names")
    for name, hook in cls.writes.items():
        if name not in cls.outputs:
            raise PluginError(f"{where}: writes[{name!r}]: not one of its outputs "
                              f"{sorted(cls.outputs)}")  # fmt: skip
        if hook not in cls.hooks():
            raise PluginError(f"{where}: writes[{name!r}] = {hook!r} is not a hook it defines "
                              f"({', '.join(cls.hooks())})")  # fmt: skip
    if issubclass(cls, Detector):
        unit = cls.residual_unit
        # the unit labels figures and the CSV header ("residual.<joint> [unit]")
        if not isinstance(unit, str) or not unit or any(c in unit for c in ',"[]\n'):
            raise PluginError(
                f'{where}: residual_unit {unit!r} must be a non-empty string without , " [ ] or '
                "a line break, e.g. 'N·m' or 'rad'"
            )


def check_thresholds(block: Detector, n: int, where: str) -> np.ndarray:
    """A built detector's ``thresholds``: (n,) numbers > 0 (inf allowed: never).

    Raises:
        PluginError: Missing, of another shape, or not positive numbers.
    """
    theta = getattr(block, "thresholds", None)
    if theta is None:
        raise PluginError(
            f"{where}: a detector sets self.thresholds, its θ ({n},) in {block.residual_unit}, in "
            "its constructor"
        )
    try:
        arr = np.asarray(theta, dtype=float)
    except (TypeError, ValueError):
        raise PluginError(f"{where}: thresholds {theta!r} are not numbers") from None
    if arr.shape != (n,):
        raise PluginError(f"{where}: thresholds have shape {arr.shape}; expected ({n},)")
    if np.any(np.isnan(arr)) or np.any(arr <= 0.0):
        raise PluginError(f"{where}: thresholds must be > 0 (inf: never), got {arr.tolist()}")
    return arr


def block_name(block: Block | type[Block]) -> str:
    """How messages name a block: its bundled kind, or its import path ``module:Class`` (also
    for a subclass of a bundled block: the kind is the class's own, not inherited)."""
    cls = block if isinstance(block, type) else type(block)
    return cls.__dict__.get("kind") or f"{cls.__module__}:{cls.__qualname__}"


def is_native(fn: Any) -> bool:
    """Whether a hook is Numba-compiled (it can run inside the native callback)."""
    return isinstance(fn, Dispatcher)
