"""Load an arm by name or path and find what ftcontrol needs in it.

A bundled model is a folder ``models/<name>/`` holding ``<name>.xml`` (the robot) and
``scene.xml`` (which includes it); loading by name compiles the scene.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from ftcontrol.errors import (
    ModelCompileError,
    ModelStructureError,
    NotPlanarChainError,
    UnknownModelError,
)
from ftcontrol.params import END_EFFECTOR_SITE, PlanarChainParams, planar_chain_params

if TYPE_CHECKING:
    from ftcontrol.dynamics.serial import SerialChain
    from ftcontrol.equip import EquipReport

#: Prefix of the joint-lock equality of each joint: ``lock_<joint name>``.
LOCK_PREFIX = "lock_"


def models_dir() -> Path:
    """The folder of bundled models: ``models/`` of a checkout, or the copy in a wheel."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "models", here / "_models"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"no models folder beside {here}")


def available_models() -> list[str]:
    """Names of the bundled models (folders of ``models/`` that hold a ``scene.xml``)."""
    return sorted(p.parent.name for p in models_dir().glob("*/scene.xml"))


def plain_models() -> list[str]:
    """Names of the bundled *plain* arm files: folders of ``models/`` without a ``scene.xml``
    that hold ``<name>/<name>.xml``, an arm as model collections ship it (no drives), loaded
    through a scenario's ``[equip]`` table."""
    return sorted(
        p.name
        for p in models_dir().iterdir()
        if (p / f"{p.name}.xml").is_file() and not (p / "scene.xml").is_file()
    )


def resolve_model_path(name_or_path: str | Path) -> Path:
    """The MJCF file for a bundled model name (:func:`available_models`, or a plain arm's:
    :func:`plain_models`), or an existing file path.

    Raises:
        UnknownModelError: Neither a bundled model nor an existing file; lists the models.
    """
    text = str(name_or_path)
    if text in available_models():
        return models_dir() / text / "scene.xml"
    if text in plain_models():
        return models_dir() / text / f"{text}.xml"
    path = Path(text).expanduser()
    if path.is_file():
        return path.resolve()
    if path.is_dir() and (path / "scene.xml").is_file():
        return (path / "scene.xml").resolve()
    raise UnknownModelError(text, available_models(), plain_models())


def compile_model(path: Path) -> mujoco.MjModel:
    """Compile an MJCF file, turning MuJoCo's error into one that names the file."""
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelCompileError(str(path), str(exc).strip()) from None


@dataclass
class Arm:
    """A compiled arm and the indices ftcontrol uses in it.

    Attributes:
        name: Bundled model name, or the file's stem.
        path: The MJCF file compiled.
        model: The compiled MuJoCo model (the single source of every physical parameter).
        equipped: What :func:`ftcontrol.equip.equip` added to a plain arm (None: the file
            is used as it is).
    """

    name: str
    path: Path
    model: mujoco.MjModel
    equipped: EquipReport | None = None

    @property
    def n(self) -> int:
        """Number of joints (= dofs)."""
        return self.model.njnt

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, base to tip."""
        return tuple(self.model.joint(j).name for j in range(self.model.njnt))

    @cached_property
    def params(self) -> PlanarChainParams:
        """Parameters of the hand-derived equations.

        Raises:
            NotPlanarChainError: The arm is not a planar revolute chain.
        """
        return planar_chain_params(self.model, str(self.path))

    @cached_property
    def chain(self) -> SerialChain:
        """The serial chain for the spatial dynamics (:mod:`ftcontrol.dynamics.serial`).

        Raises:
            ModelStructureError: The joints do not form one serial chain of hinges and slides.
        """
        from ftcontrol.dynamics.serial import serial_chain

        return serial_chain(self.model, str(self.path))

    @cached_property
    def is_planar(self) -> bool:
        """The arm is a planar revolute chain with vertical axes: the paper's hand-derived
        equations (:attr:`params`) hold for it."""
        try:
            _ = self.params
        except NotPlanarChainError:
            return False
        return True

    @cached_property
    def end_effector_site(self) -> int:
        """Id of the ``end_effector`` site."""
        try:
            return self.model.site(END_EFFECTOR_SITE).id
        except KeyError:
            raise ModelStructureError(
                f"{self.path} has no site named {END_EFFECTOR_SITE!r}"
            ) from None

    @cached_property
    def actuator_of_joint(self) -> np.ndarray:
        """Actuator id driving each joint, shape (n,).

        Raises:
            ModelStructureError: A joint has no actuator, or more than one.
        """
        ids = np.full(self.n, -1, dtype=int)
        for a in range(self.model.nu):
            if self.model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            j = int(self.model.actuator_trnid[a, 0])
            if ids[j] != -1:
                raise ModelStructureError(f"joint {self.joint_names[j]} has two actuators")
            ids[j] = a
        missing = [self.joint_names[j] for j in range(self.n) if ids[j] == -1]
        if missing:
            raise ModelStructureError(f"{self.path}: joints without an actuator: {missing}")
        return ids

    @cached_property
    def position_sensor_adr(self) -> np.ndarray:
        """Address in ``sensordata`` of each joint's ``jointpos`` sensor, shape (n,).

        Raises:
            ModelStructureError: A joint has no position sensor.
        """
        adr = np.full(self.n, -1, dtype=int)
        for s in range(self.model.nsensor):
            if self.model.sensor_type[s] == mujoco.mjtSensor.mjSENS_JOINTPOS:
                adr[self.model.sensor_objid[s]] = self.model.sensor_adr[s]
        missing = [self.joint_names[j] for j in range(self.n) if adr[j] == -1]
        if missing:
            raise ModelStructureError(f"{self.path}: joints without a jointpos sensor: {missing}")
        return adr

    @cached_property
    def lock_equality(self) -> np.ndarray:
        """Id of each joint's lock equality ``lock_<joint>``, shape (n,).

        Raises:
            ModelStructureError: A joint has no lock equality, or it is not a joint equality
                on that joint alone.
        """
        ids = np.empty(self.n, dtype=int)
        for j, name in enumerate(self.joint_names):
            try:
                eq = self.model.equality(LOCK_PREFIX + name).id
            except KeyError:
                raise ModelStructureError(
                    f"{self.path}: no equality named {LOCK_PREFIX + name!r} to lock {name}"
                ) from None
            ok = (
                self.model.eq_type[eq] == mujoco.mjtEq.mjEQ_JOINT
                and self.model.eq_obj1id[eq] == j
                and self.model.eq_obj2id[eq] == -1
            )
            if not ok:
                raise ModelStructureError(
                    f"equality {LOCK_PREFIX + name!r} must be <joint joint1={name!r}/> alone"
                )
            ids[j] = eq
        return ids

    def keyframe_qpos(self, name: str = "home") -> np.ndarray:
        """Joint angles [rad] of a keyframe, shape (n,).

        Raises:
            ModelStructureError: No keyframe of that name; lists the keyframes.
        """
        try:
            return self.model.key(name).qpos.copy()
        except KeyError:
            keys = [self.model.key(k).name for k in range(self.model.nkey)]
            raise ModelStructureError(
                f"{self.path} has no keyframe {name!r}; keyframes: {keys}"
            ) from None

    def numeric(self, name: str) -> np.ndarray:
        """A ``<custom><numeric>`` array of the MJCF.

        Raises:
            ModelStructureError: No such numeric; lists the ones there are.
        """
        try:
            return self.model.numeric(name).data.copy()
        except KeyError:
            names = [self.model.numeric(k).name for k in range(self.model.nnumeric)]
            raise ModelStructureError(
                f"{self.path} has no custom numeric {name!r}; it has {names}"
            ) from None


_CACHE: dict[tuple[str, str, int, int, str], Arm] = {}


def load_arm(name_or_path: str | Path, equip: Mapping[str, Any] | None = None) -> Arm:
    """Load a bundled model by name (see :func:`available_models`) or an MJCF file by path.

    Loading the same unchanged file again returns the same :class:`Arm` (a campaign validates
    and runs many scenarios of one model): treat ``arm.model`` as read-only and simulate on a
    copy, as :mod:`ftcontrol.sim` does.

    Args:
        name_or_path: A bundled name or an MJCF file.
        equip: Options of :func:`ftcontrol.equip.equip` (``tool``, ``default_torque_limit``,
            ``drives``) to add drives, encoders, locks and the tool site to a plain arm (the
            file is not changed); None: the file has them.

    Raises:
        UnknownModelError: The name is not bundled and no such file exists.
        ModelCompileError: MuJoCo could not compile the file (its message, with the file).
        ConfigError: ``equip`` is not a table of those options, or a value is wrong (the
            scenario file's ``[equip]`` rules).
    """
    import json

    if equip is not None:  # the scenario file's [equip] rules: one validation of them
        from ftcontrol.scenario import _equip, _Table

        equip = _equip(_Table({"equip": equip}, ""))
    path = resolve_model_path(name_or_path)
    text = str(name_or_path)
    # a scene includes its robot file: any MJCF of the folder changing invalidates the entry
    stamps = [p.stat() for p in path.parent.glob("*.xml")] or [path.stat()]
    options = json.dumps(dict(equip), sort_keys=True, default=repr) if equip is not None else ""
    key = (
        text,
        str(path),
        max(s.st_mtime_ns for s in stamps),
        sum(s.st_size for s in stamps),
        options,
    )
    if key not in _CACHE:
        name = text if text in available_models() else path.stem
        if equip is None:
            _CACHE[key] = Arm(name=name, path=path, model=compile_model(path))
        else:
            from ftcontrol.equip import equip as equip_arm

            done = equip_arm(path, **dict(equip))
            _CACHE[key] = Arm(name=name, path=path, model=done.model, equipped=done.report)
    return _CACHE[key]


def engage_lock(arm: Arm, model: mujoco.MjModel, data: mujoco.MjData, joint: int) -> float:
    """Switch on the lock of ``joint`` so that it holds the angle it has now.

    The joint equality holds q − qpos0 = polycoef[0] (``model.eq_data[eq, 0]``); it is written
    first, otherwise the lock would yank the joint to whatever value it held.

    Args:
        arm: The arm (for the equality ids).
        model: The model being simulated (its ``eq_data`` is written: use a per-run copy).
        data: The simulation state.
        joint: Joint index, 0-based.

    Returns:
        The locked angle [rad].
    """
    eq = int(arm.lock_equality[joint])
    adr = int(model.jnt_qposadr[joint])
    angle = float(data.qpos[adr])
    model.eq_data[eq, :] = 0.0
    model.eq_data[eq, 0] = angle - model.qpos0[adr]
    data.eq_active[eq] = 1
    return angle


def set_payload(model: mujoco.MjModel, mass: float) -> None:
    """Give the ``payload`` body of ``model`` (a per-run copy) the mass ``mass`` [kg], its
    inertia scaled with it (the same solid, denser)."""
    body = model.body("payload").id
    if model.body_mass[body] > 0:
        model.body_inertia[body] *= mass / model.body_mass[body]
    model.body_mass[body] = mass


def release_lock(arm: Arm, data: mujoco.MjData, joint: int) -> None:
    """Switch off the lock of ``joint``."""
    data.eq_active[int(arm.lock_equality[joint])] = 0
