"""Equip a plain arm: drives, encoders, lock faults and a tool site added through ``MjSpec``.

Arm files as model collections ship them have bodies and joints, perhaps position actuators, a
gripper and a scene with objects, but none of what ftcontrol's closed loop needs. :func:`equip`
reads such a file (never writing to it) and returns a compiled model that has:

* **the arm chain**: the hinge and slide joints on the path from the world to the tool body.
  Joints off that path (gripper fingers, a second branch) are welded (their joint removed, the
  bodies kept with their mass), free-floating bodies (objects of a scene) are removed, and so
  are every tendon and equality (the chain has none of its own; a gripper's couplings would
  name welded joints) and every sensor (replaced by the encoders below);
* **a drive per chain joint**: a ``dcmotor`` behind a gear in current-controlled mode
  (``input="ff"``), from :data:`DEFAULT_DRIVE` or the caller's table, with its peak torque set
  so that gear × peak is the joint's torque limit (the joint's ``actuatorfrcrange``, the
  actuator's ``forcerange`` it replaces, or ``default_torque_limit``); the rotor's inertia,
  viscous and Coulomb friction are reflected through the gear into the joint's ``armature``,
  ``damping`` and ``frictionloss``, the motor-side values kept as ``<custom>`` numerics, as the
  bundled models have them; the arm's own actuators are replaced;
* **an encoder per chain joint** (``jointpos``), **a lock equality per chain joint**
  (``lock_<joint>``, inactive), and **the tool site** ``end_effector`` (at the named site, or at
  the named body's origin).

:attr:`Equipped.report` says what was added, welded, removed and replaced.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco

from ftcontrol.drives import _INPUT_FF
from ftcontrol.errors import ConfigError, ModelCompileError, ModelStructureError
from ftcontrol.params import END_EFFECTOR_SITE

LOCK_PREFIX = "lock_"


@dataclass(frozen=True)
class Drive:
    """One joint's drive (a DC motor behind a gear, current-controlled), motor side.

    Attributes:
        gear: Reduction N [–].
        resistance: Winding resistance R [Ω].
        motorconst: Torque constant K [N·m/A] (= back-EMF constant [V·s/rad]).
        inductance: Winding inductance L [H].
        vmax: Supply voltage V_max [V].
        rotor_inertia: J_m [kg·m²]; rotor_damping: b_m [N·m·s/rad]; rotor_coulomb: τc_m [N·m].
        encoder_counts: Counts per motor revolution [–].
    """

    gear: float = 100.0
    resistance: float = 0.6
    motorconst: float = 0.08
    inductance: float = 6e-4
    vmax: float = 48.0
    rotor_inertia: float = 2e-5
    rotor_damping: float = 2e-5
    rotor_coulomb: float = 0.01
    encoder_counts: float = 16384.0


#: The default drive of every joint: a harmonic-drive gear of 100 and a 48 V servo motor of the
#: class the bundled 7-DOF arm uses (models/panda_7dof/README.md: 600 rad/s no load, L/R 1 ms).
DEFAULT_DRIVE = Drive()
_DRIVE_KEYS = tuple(Drive.__dataclass_fields__)


@dataclass
class EquipReport:
    """What :func:`equip` did to the arm."""

    source: Path
    chain: tuple[str, ...]
    tool: str
    added: list[str] = field(default_factory=list)
    welded: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    replaced: list[str] = field(default_factory=list)

    def to_text(self) -> str:
        lines = [f"{self.source}: arm chain {', '.join(self.chain)} (tool: {self.tool})"]
        for what, items in (
            ("added", self.added),
            ("welded (off the chain)", self.welded),
            ("removed", self.removed),
            ("replaced", self.replaced),
        ):
            if items:
                lines.append(f"  {what}: " + "; ".join(items))
        return "\n".join(lines)


@dataclass
class Equipped:
    """An equipped arm: its spec, the compiled model and the report."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    report: EquipReport


def _drive_table(drives: Mapping[str, Any] | None, chain: list[str]) -> dict[str, Drive]:
    """Each chain joint's drive: ``drives`` maps a joint name (or ``"default"``) to a table of
    :class:`Drive` fields; a joint not named gets the default."""
    drives = dict(drives or {})
    for name, table in drives.items():
        if name != "default" and name not in chain:
            raise ConfigError(
                f"drives.{name}: not a joint of the arm chain; the chain is {', '.join(chain)} "
                '(or "default")'
            )
        if not isinstance(table, Mapping):
            raise ConfigError(f"drives.{name} must be a table of {', '.join(_DRIVE_KEYS)}")
        bad = sorted(set(table) - set(_DRIVE_KEYS))
        if bad:
            raise ConfigError(
                f"drives.{name}: unknown key(s) {', '.join(bad)}; valid: {', '.join(_DRIVE_KEYS)}"
            )
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < math.inf:
                raise ConfigError(f"drives.{name}.{k} must be a positive, finite number, got {v!r}")
    base = replace(DEFAULT_DRIVE, **drives.get("default", {}))
    return {j: replace(base, **drives.get(j, {})) for j in chain}


def _joint_limit(spec_joint: Any, actuators: list[Any], default: float | None) -> float | None:
    """The torque a joint's drive may give [N·m]: its actuatorfrcrange, else the largest force
    of an actuator it had, else ``default``."""
    lo, hi = spec_joint.actfrcrange
    if hi > lo and max(abs(lo), abs(hi)) > 0:
        return float(max(abs(lo), abs(hi)))
    best = 0.0
    for a in actuators:
        flo, fhi = a.forcerange
        if fhi > flo:
            best = max(best, abs(flo), abs(fhi)) * abs(float(a.gear[0]) or 1.0)
    return best if best > 0 else default


def equip(
    path: str | Path,
    *,
    tool: str | None = None,
    drives: Mapping[str, Any] | None = None,
    default_torque_limit: float | None = None,
) -> Equipped:
    """Read an arm MJCF and add what the closed loop needs (module docstring).

    Args:
        path: The arm's MJCF (a scene including it is fine); read, never written.
        tool: A site or body name where the tool point is (default: the ``end_effector`` site
            if the file has one, else the deepest body of the chain when the arm does not
            branch).
        drives: Per-joint drive tables (:class:`Drive` fields), ``"default"`` for all.
        default_torque_limit: Joint torque limit [N·m] of a joint whose file gives none.

    Raises:
        ModelCompileError: The file does not compile.
        ModelStructureError: No tool can be found or the name is neither a site nor a body; a
            chain joint is a ball joint; a joint has no torque limit and none is given.
        ConfigError: A bad drive table (unknown joint or key, a value not positive).
    """
    path = Path(path)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError with its own message
        raise ModelCompileError(str(path), str(exc)) from exc
    report = EquipReport(source=path, chain=(), tool="")

    # free bodies (objects of a scene) are not the arm
    for j in list(spec.joints):
        if j.type == mujoco.mjtJoint.mjJNT_FREE:
            body = j.parent
            report.removed.append(f"free body {body.name or '(unnamed)'}")
            spec.delete(body)

    # the tool body
    site = None
    if tool is None and spec.site(END_EFFECTOR_SITE) is not None:
        tool = END_EFFECTOR_SITE
    if tool is not None:
        site = spec.site(tool)
        body = site.parent if site is not None else spec.body(tool)
        if body is None:
            sites = [s.name for s in spec.sites if s.name]
            bodies = [b.name for b in spec.bodies if b.name and b.name != "world"]
            raise ModelStructureError(
                f"{path}: tool {tool!r} is neither a site nor a body; sites: {sites}; "
                f"bodies: {bodies}"
            )
    else:
        leaves = [b for b in spec.bodies if b.name != "world" and b.first_body() is None]
        jointed = [b for b in leaves if _path_joints(b)]
        if len(jointed) != 1:
            names = [b.name or "(unnamed)" for b in jointed]
            raise ModelStructureError(
                f"{path}: the arm branches (leaf bodies {names}); name the tool body or site "
                "with tool=..."
            )
        body = jointed[0]
    chain_joints = _path_joints(body)
    if not chain_joints:
        raise ModelStructureError(f"{path}: no joint between the world and the tool {tool!r}")
    for j in chain_joints:
        if j.type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            kind = mujoco.mjtJoint(j.type).name.removeprefix("mjJNT_").lower()
            raise ModelStructureError(
                f"{path}: joint {j.name!r} on the arm chain is a {kind} joint; the chain takes "
                "hinge and slide joints"
            )
    unnamed = [j for j in chain_joints if not j.name]
    for k, j in enumerate(unnamed):
        j.name = f"joint_{k + 1}"
    chain = [j.name for j in chain_joints]
    table = _drive_table(drives, chain)  # bad tables fail before the spec is changed
    report.chain = tuple(chain)
    report.tool = tool or (body.name or "(unnamed body)")

    # weld the joints off the chain, with what names them
    off = [j for j in spec.joints if j.name not in chain]
    old_actuators: dict[str, list[Any]] = {name: [] for name in chain}
    for a in list(spec.actuators):
        if a.target in old_actuators:
            old_actuators[a.target].append(a)
    limits = {
        j.name: _joint_limit(j, old_actuators[j.name], default_torque_limit) for j in chain_joints
    }
    missing = [name for name, lim in limits.items() if lim is None]
    if missing:
        raise ModelStructureError(
            f"{path}: joints {missing} have no torque limit (no actuatorfrcrange, no actuator "
            "forcerange); give default_torque_limit [N·m] (scenario: equip.default_torque_limit; "
            "CLI: --torque-limit)"
        )
    for t in list(spec.tendons):
        report.removed.append(f"tendon {t.name or '(unnamed)'}")
        spec.delete(t)
    for e in list(spec.equalities):
        report.removed.append(f"equality {e.name or '(unnamed)'}")
        spec.delete(e)
    for a in list(spec.actuators):
        what = f"actuator {a.name or '(unnamed)'}"
        (report.replaced if a.target in chain else report.removed).append(what)
        spec.delete(a)
    for s in list(spec.sensors):
        report.removed.append(f"sensor {s.name or '(unnamed)'}")
        spec.delete(s)
    for j in off:
        report.welded.append(f"joint {j.name or '(unnamed)'} (body {j.parent.name or '?'})")
        spec.delete(j)

    # the drives, encoders, locks and the tool site
    for j in chain_joints:
        dr = table[j.name]
        lim = float(limits[j.name])
        j.armature = dr.gear**2 * dr.rotor_inertia
        j.damping = [dr.gear**2 * dr.rotor_damping, 0.0, 0.0]
        j.frictionloss = dr.gear * dr.rotor_coulomb
        a = spec.add_actuator()
        a.name = j.name
        a.target = j.name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_dcmotor(
            motorconst=[dr.motorconst, dr.motorconst],
            resistance=dr.resistance,
            saturation=[lim / dr.gear, 0.0, 0.0],
            inductance=[dr.inductance, 0.0],
            controller=[0.0, 0.0, 0.0, 0.0, 0.0, dr.vmax],
            ctrlspec=_INPUT_FF,
        )
        a.gear[0] = dr.gear
        s = spec.add_sensor()
        s.name = f"{j.name}_pos"
        s.type = mujoco.mjtSensor.mjSENS_JOINTPOS
        s.objtype = mujoco.mjtObj.mjOBJ_JOINT
        s.objname = j.name
        e = spec.add_equality()
        e.name = LOCK_PREFIX + j.name
        e.type = mujoco.mjtEq.mjEQ_JOINT
        e.name1 = j.name
        e.active = False
        e.solref = [0.002, 1.0]
        e.solimp = [0.99, 0.9999, 0.001, 0.5, 2.0]
    for key, attr in (
        ("drive_rotor_inertia", "rotor_inertia"),
        ("drive_rotor_damping", "rotor_damping"),
        ("drive_rotor_coulomb", "rotor_coulomb"),
        ("encoder_counts_per_rev", "encoder_counts"),
    ):
        old = spec.numeric(key)
        if old is not None:
            spec.delete(old)
        num = spec.add_numeric()
        num.name = key
        num.data = [float(getattr(table[j], attr)) for j in chain]
    report.added.append(
        f"{len(chain)} dcmotor drives (gear {', '.join(f'{table[j].gear:g}' for j in chain)}; "
        f"joint torque limits {', '.join(f'{limits[j]:g}' for j in chain)} N·m)"
    )
    report.added.append(f"{len(chain)} jointpos encoders, {len(chain)} lock equalities")
    if site is None or site.name != END_EFFECTOR_SITE:
        old = spec.site(END_EFFECTOR_SITE)
        if old is not None:
            spec.delete(old)
        new = body.add_site()
        new.name = END_EFFECTOR_SITE
        if site is not None:
            new.pos = site.pos
            new.quat = site.quat
        report.added.append(
            f"site {END_EFFECTOR_SITE} at "
            + (f"site {site.name}" if site is not None else f"body {body.name or '?'}'s origin")
        )
    for k in list(spec.keys):
        report.removed.append(f"keyframe {k.name or '(unnamed)'} (its qpos no longer fits)")
        spec.delete(k)
    try:
        model = spec.compile()
    except Exception as exc:
        raise ModelCompileError(str(path), f"after equipping: {exc}") from exc
    return Equipped(spec, model, report)


def _path_joints(body: Any) -> list[Any]:
    """The joints on the path from the world to ``body``, base first."""
    out: list[Any] = []
    b = body
    while b is not None and b.name != "world":
        out = list(b.joints) + out
        b = b.parent
    return out
