"""The bundled MJCF models: they compile, step cleanly, and say what their READMEs say."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

import ftcontrol

SCENES = sorted(ftcontrol.models_dir().glob("*/scene.xml"))


def test_both_paper_arms_are_bundled() -> None:
    assert {"planar_2dof", "scara_3dof"} <= set(ftcontrol.available_models())


@pytest.mark.parametrize("scene", SCENES, ids=lambda p: p.parent.name)
def test_scene_steps_one_second_without_warnings(scene: Path) -> None:
    """Menagerie's test: compile, step 1 s under seeded random commands, no MuJoCo warning."""
    m = mujoco.MjModel.from_xml_path(str(scene))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    # commands up to twice the torque limit, so that the saturation path is exercised too
    limit = np.where(m.actuator_forcelimited, m.actuator_forcerange[:, 1], 1.0)
    for _ in range(round(1.0 / m.opt.timestep)):
        d.ctrl[:] = rng.uniform(-2.0, 2.0, m.nu) * limit
        mujoco.mj_step(m, d)
    warnings = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(d.warning)}
    assert not any(warnings.values()), warnings
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


@pytest.mark.parametrize("scene", SCENES, ids=lambda p: p.parent.name)
def test_no_geom_pair_of_a_bundled_scene_can_make_a_contact(scene: Path) -> None:
    """The README says the bundled arms' runs contain no contacts: MuJoCo's own rule (a pair
    collides when contype of one and conaffinity of the other share a bit, or an explicit
    <pair> names it) admits none, and 500 steps of random commands up to twice the limits make
    none."""
    m = mujoco.MjModel.from_xml_path(str(scene))
    ct, ca = m.geom_contype, m.geom_conaffinity
    mask = (ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :])
    assert not np.any(mask) and m.npair == 0, (scene, np.argwhere(mask))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    limit = np.where(m.actuator_forcelimited, m.actuator_forcerange[:, 1], 1.0)
    for _ in range(500):  # every joint swept hard into its limits
        d.ctrl[:] = rng.uniform(-2.0, 2.0, m.nu) * limit
        mujoco.mj_step(m, d)
        assert d.ncon == 0


def test_drive_data_is_reflected_through_the_gear(any_arm: ftcontrol.Arm) -> None:
    """Joint armature, damping, frictionloss = N² J_m, N² b_m, N τc_m (README, drive table)."""
    arm = any_arm
    m = arm.model
    gear = m.actuator_gear[arm.actuator_of_joint, 0]
    np.testing.assert_allclose(m.dof_armature, gear**2 * arm.numeric("drive_rotor_inertia"))
    np.testing.assert_allclose(m.dof_damping, gear**2 * arm.numeric("drive_rotor_damping"))
    np.testing.assert_allclose(m.dof_frictionloss, gear * arm.numeric("drive_rotor_coulomb"))


def test_every_joint_has_drive_sensor_and_lock(any_arm: ftcontrol.Arm) -> None:
    arm = any_arm
    assert len(arm.actuator_of_joint) == arm.n
    assert len(arm.position_sensor_adr) == arm.n
    assert len(arm.lock_equality) == arm.n
    # the locks are off until a fault switches them on
    assert not arm.model.eq_active0[arm.lock_equality].any()
    assert arm.keyframe_qpos("home").shape == (arm.n,)


_ROW = re.compile(r"^\|\s*`(?P<key>[a-z_0-9]+)\[(?P<elem>[a-z_0-9]+)\](?:\[(?P<col>\d)\])?`")


def _readme_rows(readme: Path) -> list[tuple[str, str, int, float]]:
    rows = []
    for line in readme.read_text().splitlines():
        mt = _ROW.match(line)
        if mt:
            value = float(line.split("|")[3].strip())
            rows.append((mt["key"], mt["elem"], int(mt["col"] or 0), value))
    return rows


def _element_id(m: mujoco.MjModel, field: str, name: str) -> int:
    kind = field.split("_")[0]
    accessor = {
        "body": m.body,
        "dof": m.joint,
        "jnt": m.joint,
        "actuator": m.actuator,
        "eq": m.equality,
    }[kind]
    return accessor(name).id


@pytest.mark.parametrize("scene", SCENES, ids=lambda p: p.parent.name)
def test_readme_parameter_table_matches_the_compiled_model(scene: Path) -> None:
    """Every `field[element][col]` row of the model README equals the compiled value."""
    m = mujoco.MjModel.from_xml_path(str(scene))
    rows = _readme_rows(scene.parent / "README.md")
    assert len(rows) >= 10, "the README should list the model's parameters"
    for field, elem, col, value in rows:
        arr = np.asarray(getattr(m, field))[_element_id(m, field, elem)]
        got = float(np.atleast_1d(arr)[col])
        assert got == pytest.approx(value, rel=1e-12), f"{field}[{elem}][{col}]"


def test_locked_joint_drifts_less_than_1e4_rad_with_every_motor_at_its_limit(
    arm: ftcontrol.Arm,
) -> None:
    """Lock each joint while moving; every motor then pushes at twice its torque limit."""
    for j in range(arm.n):
        m = arm.model.__copy__()
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        d.qvel[:] = 1.0  # rad/s: the lock must stop a moving joint
        mujoco.mj_forward(m, d)
        ftcontrol.engage_lock(arm, m, d, j)
        q_locked = d.qpos[j]
        worst = 0.0
        for k in range(1000):
            sign = 1.0 if (k // 200) % 2 == 0 else -1.0  # reverse every 0.2 s
            d.ctrl[:] = 2.0 * sign * m.actuator_forcerange[:, 1]
            mujoco.mj_step(m, d)
            worst = max(worst, abs(d.qpos[j] - q_locked))
        assert worst < 1e-4, f"{arm.joint_names[j]} drifted {worst:.2e} rad"
        # the others still move: the lock holds one joint, not the arm
        assert np.max(np.abs(np.delete(d.qvel, j))) > 0.1
