"""Bad input gets a clear error that names what is wrong and what is allowed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ftcontrol
from tests.conftest import DATA


def test_unknown_model_lists_the_bundled_ones() -> None:
    with pytest.raises(ftcontrol.UnknownModelError) as err:
        ftcontrol.load_arm("scara_4dof")
    msg = str(err.value)
    assert "scara_4dof" in msg and "planar_2dof" in msg and "scara_3dof" in msg


def test_missing_file_is_an_unknown_model(tmp_path: Path) -> None:
    with pytest.raises(ftcontrol.UnknownModelError, match="not an existing file"):
        ftcontrol.load_arm(tmp_path / "nope.xml")


def test_mjcf_that_does_not_compile_names_the_file_and_mujocos_reason(tmp_path: Path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text(
        '<mujoco><worldbody><body><joint type="hinge" foo="1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ftcontrol.ModelCompileError) as err:
        ftcontrol.load_arm(bad)
    assert str(bad) in str(err.value) and "unrecognized attribute: 'foo'" in str(err.value)


def test_non_planar_arm_asked_for_hand_dynamics_points_to_pinocchio() -> None:
    arm = ftcontrol.load_arm(DATA / "spatial_3dof.xml")
    with pytest.raises(ftcontrol.NotPlanarChainError) as err:
        ftcontrol.AnalyticDynamics(arm.params)
    assert "joint j2 axis" in str(err.value) and "PinocchioDynamics" in str(err.value)


@pytest.mark.parametrize(
    ("xml", "reason"),
    [
        ('<joint type="slide" axis="1 0 0"/>', "is slide, not a hinge"),
        ('<joint type="hinge" axis="0 0 1" ref="0.2"/>', "nonzero ref"),
    ],
)
def test_non_planar_reasons(tmp_path: Path, xml: str, reason: str) -> None:
    f = tmp_path / "arm.xml"
    f.write_text(
        f"<mujoco><worldbody><body>{xml}<inertial pos='0.1 0 0' mass='1' diaginertia='1 1 1'/>"
        "<site name='end_effector' pos='0.2 0 0'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ftcontrol.NotPlanarChainError, match=reason):
        _ = ftcontrol.load_arm(f).params


def test_com_off_the_link_axis_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "arm.xml"
    f.write_text(
        "<mujoco><worldbody><body><joint type='hinge' axis='0 0 1'/>"
        "<inertial pos='0.1 0.02 0' mass='1' diaginertia='1 1 1'/>"
        "<site name='end_effector' pos='0.2 0 0'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ftcontrol.NotPlanarChainError, match="off its axis"):
        _ = ftcontrol.load_arm(f).params


def test_wrong_shapes_name_the_expected_shape(scara) -> None:
    hand = ftcontrol.AnalyticDynamics(scara.params)
    with pytest.raises(ftcontrol.ShapeError, match=r"q must have shape \(3,\), got \(2,\)"):
        hand.mass_matrix(np.zeros(2))
    with pytest.raises(ftcontrol.ShapeError, match=r"Qd must have shape \(3,\)"):
        hand.regressor(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((3, 1)))
    pin_ = ftcontrol.PinocchioDynamics.from_mjcf(scara.path)
    with pytest.raises(ftcontrol.ShapeError, match=r"v must have shape \(3,\)"):
        pin_.coriolis_matrix(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match=r"mass must have shape \(3,\)"):
        scara.params.with_masses(np.ones(2))


def test_missing_keyframe_lists_the_keyframes(scara) -> None:
    with pytest.raises(ftcontrol.ModelStructureError, match=r"keyframes: \['home'\]"):
        scara.keyframe_qpos("away")
