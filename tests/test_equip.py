"""Equipping a plain arm (``ftcontrol.equip``): what is added, welded, removed, and that the
result runs a scenario; the user's file is never written."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import ftcontrol
from ftcontrol.drives import DriveParams
from ftcontrol.dynamics.mjdyn import MujocoDynamics
from ftcontrol.dynamics.serial import SerialDynamics
from ftcontrol.equip import DEFAULT_DRIVE, equip
from ftcontrol.scenario import parse_scenario
from ftcontrol.sim import simulate

# A 4-DOF arm as model collections ship it: position actuators (force-limited), a gripper
# with two slide fingers coupled by a tendon and an equality, a free box on the floor, a grip
# site, a keyframe, no sensors, no lock equalities.
PLAIN = """
<mujoco model="plain4">
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default><geom contype="0" conaffinity="0" density="0"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="base" pos="0 0 0.1">
      <body name="l1" pos="0 0 0.2">
        <joint name="shoulder_pan" axis="0 0 1" range="-3 3"/>
        <inertial pos="0 0 0.05" mass="3" diaginertia="0.02 0.02 0.01"/>
        <body name="l2" pos="0 0 0.1">
          <joint name="shoulder_lift" axis="0 1 0" range="-2 2"/>
          <inertial pos="0.15 0 0" mass="2.5" diaginertia="0.005 0.03 0.03"/>
          <body name="l3" pos="0.3 0 0">
            <joint name="elbow" axis="0 1 0" range="-2.5 2.5"/>
            <inertial pos="0.12 0 0" mass="1.5" diaginertia="0.002 0.015 0.015"/>
            <body name="l4" pos="0.25 0 0">
              <joint name="wrist" axis="1 0 0" range="-3 3"/>
              <inertial pos="0.03 0 0" mass="0.6" diaginertia="0.001 0.001 0.001"/>
              <site name="grip" pos="0.12 0 0"/>
              <body name="finger_a" pos="0.08 0.02 0">
                <joint name="finger_a" type="slide" axis="0 1 0" range="0 0.04"/>
                <inertial pos="0.02 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
              </body>
              <body name="finger_b" pos="0.08 -0.02 0">
                <joint name="finger_b" type="slide" axis="0 -1 0" range="0 0.04"/>
                <inertial pos="0.02 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="box" pos="0.5 0 0.05">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="fingers">
      <joint joint="finger_a" coef="1"/><joint joint="finger_b" coef="-1"/>
    </fixed>
  </tendon>
  <equality><joint name="mirror" joint1="finger_a" joint2="finger_b"/></equality>
  <actuator>
    <position name="a1" joint="shoulder_pan" kp="500" forcerange="-60 60"/>
    <position name="a2" joint="shoulder_lift" kp="500" forcerange="-60 60"/>
    <position name="a3" joint="elbow" kp="300" forcerange="-30 30"/>
    <position name="a4" joint="wrist" kp="50" gear="2" forcerange="-4 4"/>
    <position name="grip" tendon="fingers" kp="20"/>
  </actuator>
  <keyframe><key name="home" qpos="0 0.3 0.8 0 0 0  0.5 0 0.05 1 0 0 0"/></keyframe>
</mujoco>
"""
CHAIN = ("shoulder_pan", "shoulder_lift", "elbow", "wrist")


@pytest.fixture
def plain(tmp_path: Path) -> Path:
    path = tmp_path / "plain4.xml"
    path.write_text(PLAIN)
    return path


def test_the_plain_arm_gets_drives_encoders_locks_and_a_tool(plain: Path) -> None:
    before = plain.read_bytes()
    done = equip(plain, tool="grip")
    assert plain.read_bytes() == before  # the user's file is not touched
    rep, m = done.report, done.model
    assert rep.chain == CHAIN
    assert any("finger_a" in w for w in rep.welded) and any("finger_b" in w for w in rep.welded)
    assert "free body box" in rep.removed
    assert "tendon fingers" in rep.removed and "equality mirror" in rep.removed
    assert {f"actuator a{j}" for j in range(1, 5)} <= set(rep.replaced)
    assert "actuator grip" in rep.removed
    assert [m.joint(j).name for j in range(m.njnt)] == list(CHAIN)
    # what load_arm needs: one dcmotor (input ff), one encoder, one lock per joint, the tool
    arm = ftcontrol.Arm(name="plain4", path=plain, model=m)
    assert list(arm.actuator_of_joint) == [0, 1, 2, 3]
    assert len(arm.position_sensor_adr) == 4 and len(arm.lock_equality) == 4
    drives = DriveParams.from_model(arm)
    # gear × peak = the torque limit of the actuator it replaced (the wrist's: 4 N at gear 2)
    np.testing.assert_allclose(drives.joint_torque_limit, [60.0, 60.0, 30.0, 8.0])
    # the default drive table as the README documents it: gear 100, 0.6 Ω, 0.08 N·m/A,
    # 0.6 mH, 48 V
    act = arm.actuator_of_joint
    np.testing.assert_allclose(m.actuator_gear[act, 0], 100.0)
    np.testing.assert_allclose(m.actuator_gainprm[act, 0], 0.6)  # R
    np.testing.assert_allclose(m.actuator_gainprm[act, 1], 0.08)  # K
    np.testing.assert_allclose(m.actuator_gainprm[act, 7], 48.0)  # V_max
    np.testing.assert_allclose(m.actuator_dynprm[act, 0], 6e-4 / 0.6)  # L/R
    np.testing.assert_allclose(drives.gear, DEFAULT_DRIVE.gear)
    # the rotor reflected through the gear
    np.testing.assert_allclose(m.dof_armature, DEFAULT_DRIVE.gear**2 * DEFAULT_DRIVE.rotor_inertia)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    ref = mujoco.MjModel.from_xml_string(PLAIN)
    dr = mujoco.MjData(ref)
    mujoco.mj_kinematics(ref, dr)
    np.testing.assert_allclose(
        d.site_xpos[m.site("end_effector").id], dr.site_xpos[ref.site("grip").id], atol=1e-12
    )


def test_the_equipped_chain_carries_the_welded_fingers(plain: Path) -> None:
    """The fingers' mass stays on the last link: the serial chain (welded bodies merged)
    against MuJoCo's M and bias of the equipped model, with gravity."""
    m = equip(plain, tool="grip").model
    sd, mj = SerialDynamics.from_model(m), MujocoDynamics(m)
    assert sd.chain.mass[-1] == pytest.approx(0.6 + 0.2)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, v = rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
        np.testing.assert_allclose(sd.mass_matrix(q), mj.mass_matrix(q), atol=1e-13)
        np.testing.assert_allclose(
            sd.coriolis_matrix(q, v) @ v + sd.gravity(q), mj.bias(q, v), atol=1e-12
        )


def test_an_equipped_arm_runs_a_scenario_and_a_lock_is_isolated(plain: Path) -> None:
    data = {
        "name": "plain_lock",
        "model": str(plain),
        "equip": {"tool": "grip", "drives": {"wrist": {"gear": 50.0}}},
        "duration": 1.5,
        "trajectory": {
            "kind": "quintic",
            "times": [0.0, 0.75, 1.5],
            "waypoints": [[0.0, 0.3, 0.8, 0.0], [0.6, 0.1, 1.1, 0.4], [0.0, 0.3, 0.8, 0.0]],
        },
        "controller": {
            "kind": "pd_gravity",
            "kp": [800.0, 800.0, 400.0, 40.0],
            "kd": [60.0, 60.0, 30.0, 3.0],
        },
        "faults": [{"joint": 3, "type": "lock", "time": 0.6}],
        "reconfiguration": {"enabled": True},
    }
    r = simulate(parse_scenario(data, str(plain)))
    assert r.complete and r.x.shape[1] == 3
    assert r.tau_limit[3] == pytest.approx(8.0)  # gear 50 × its peak still gives the limit
    (dg,) = r.diagnoses
    assert dg["joint"] == 2 and dg["type"] == "lock" and dg["diagnosed_at"] - 0.6 < 0.03


def test_bad_equip_input_is_refused_by_name(plain: Path) -> None:
    with pytest.raises(
        ftcontrol.ModelStructureError,
        match="tool 'nope' is neither a site nor a body; sites: \\['grip'\\]",
    ):
        equip(plain, tool="nope")
    with pytest.raises(ftcontrol.ModelStructureError, match="the arm branches"):
        equip(plain)  # two fingers: which branch is the arm's?
    with pytest.raises(
        ftcontrol.ConfigError, match=r"drives\.finger_a: not a joint of the arm chain"
    ):
        equip(plain, tool="grip", drives={"finger_a": {"gear": 10.0}})
    with pytest.raises(ftcontrol.ConfigError, match=r"unknown key\(s\) ratio; valid: gear"):
        equip(plain, tool="grip", drives={"default": {"ratio": 10.0}})
    with pytest.raises(
        ftcontrol.ConfigError, match=r"drives\.elbow\.gear must be a positive, finite number"
    ):
        equip(plain, tool="grip", drives={"elbow": {"gear": -1.0}})
    no_limits = plain.with_name("free.xml")
    no_limits.write_text(
        PLAIN.replace('forcerange="-60 60"', "")
        .replace('forcerange="-30 30"', "")
        .replace('forcerange="-4 4"', "")
    )
    with pytest.raises(ftcontrol.ModelStructureError, match="have no torque limit"):
        equip(no_limits, tool="grip")
    assert equip(no_limits, tool="grip", default_torque_limit=20.0).model.nu == 4


def test_an_arm_without_a_tool_site_is_refused_before_running(plain: Path) -> None:
    """Equipped without naming a tool, the 4-DOF arm branches at its fingers and is refused;
    a spatial arm file without an end_effector site is refused when the scenario is read."""
    no_site = plain.with_name("no_site.xml")
    no_site.write_text(PLAIN.replace('<site name="grip" pos="0.12 0 0"/>', ""))
    data = {
        "model": str(no_site),
        "equip": {"tool": "l4"},  # a body: the site goes at its origin
        "duration": 0.2,
        "trajectory": {"kind": "minimum_jerk", "start": [0.0, 0.3, 0.8, 0.0],
                       "goal": [0.1, 0.3, 0.8, 0.0], "duration": 0.2},
        "controller": {"kind": "pd_gravity", "kp": 200.0, "kd": 20.0},
    }  # fmt: skip
    r = simulate(parse_scenario(data, str(no_site)))
    assert r.complete
    bare = plain.with_name("bare.xml")
    src = (ftcontrol.models_dir() / "ur5e_6dof" / "ur5e_6dof.xml").read_text()
    import re

    bare.write_text(re.sub(r'<site name="end_effector"[^>]*/>', "", src))
    data = {**data, "model": str(bare), "equip": None}
    data.pop("equip")
    with pytest.raises(ftcontrol.ModelStructureError, match="no site named 'end_effector'"):
        parse_scenario(data, str(bare))


def test_a_bad_drive_table_in_a_scenario_names_its_key(plain: Path) -> None:
    data = {
        "model": str(plain),
        "equip": {"tool": "grip", "drives": {"wrist": {"ratio": 5.0}}},
        "duration": 1.0,
    }
    with pytest.raises(
        ftcontrol.ConfigError, match=r"^equip\.drives\.wrist: unknown key\(s\) ratio"
    ):
        parse_scenario(data, str(plain))
