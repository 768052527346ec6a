"""Scenario files: every bad input gets an error naming the key, the value and what is allowed."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

import ftcontrol
from ftcontrol.scenario import load_scenario, parse_scenario

SCENARIOS = Path(__file__).parents[1] / "scenarios"
BASE = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())


def _with(change) -> dict:
    data = copy.deepcopy(BASE)
    change(data)
    return data


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_bundled_scenario_is_valid(path: Path) -> None:
    sc = load_scenario(path)
    assert sc.name == path.stem and sc.duration > 0


CASES = [
    (lambda d: d.update(durtion=3.0), r"unknown key 'durtion'; valid keys: .*duration"),
    (
        lambda d: d["controller"].update(lamda=1.0),
        r"controller: unknown key 'lamda'; valid keys: .*lambda",
    ),
    (lambda d: d.pop("model"), r"missing required key 'model'"),
    (lambda d: d.update(duration="3"), r"duration must be a finite number, got '3'"),
    (lambda d: d.update(duration=-1.0), r"duration must be > 0, got -1.0"),
    (
        lambda d: d["controller"].update(kv=[50.0, 0.0, 4.0]),
        r"controller.kv must be positive definite.*\[50.0, 0.0, 4.0\]",
    ),
    (
        lambda d: d["controller"].update({"lambda": -20.0}),
        r"controller.lambda must be positive definite",
    ),
    (
        lambda d: d["controller"].update(gamma=[1.0, 2.0]),
        r"controller.gamma must have shape \(3\) or be one number, got shape \(2,\)",
    ),
    (
        lambda d: d["controller"].update(kind="robust"),
        r"controller.kind = 'robust' is not one of: adaptive, computed_torque, pd",
    ),
    (
        lambda d: d["trajectory"].update(kind="spline"),
        r"trajectory.kind = 'spline' is not one of: quintic, minimum_jerk, sinusoids",
    ),
    (
        lambda d: d["trajectory"].update(times=[0.0, 1.0, 1.0, 2.0, 3.0]),
        r"trajectory: times must be ≥ 2 strictly increasing",
    ),
    (
        lambda d: d["trajectory"]["waypoints"].pop(),
        r"trajectory.waypoints must have shape \(5 × 3\)",
    ),
    (
        lambda d: d["simulation"].update(control_period=0.0015),
        r"control_period = 0.0015 s is not a whole number of physics steps \(timestep 0.001 s\)",
    ),
    (
        lambda d: d["sensors"].update(kind="camera"),
        r"sensors.kind = 'camera' is not one of: encoder, ideal",
    ),
    (lambda d: d["sensors"].update(noise_std=-1e-3), r"sensors.noise_std must be ≥ 0"),
    (
        lambda d: d["drives"].update(saturation="yes"),
        r"drives.saturation must be true or false, got 'yes'",
    ),
    (
        lambda d: d["controller"].update(initial_masses=[1.0, 1.0, 1.0]),
        r"give initial_masses or mass_factor, not both",
    ),
    (lambda d: d.update(controller=3), r"controller must be a table"),
]


@pytest.mark.parametrize(("change", "message"), CASES, ids=[c[1][:40] for c in CASES])
def test_bad_input_is_named(change, message: str) -> None:
    with pytest.raises(ftcontrol.ConfigError, match=message):
        parse_scenario(_with(change), "scara_nominal.toml")


def test_unknown_model_lists_the_models() -> None:
    with pytest.raises(ftcontrol.UnknownModelError, match="planar_2dof, scara_3dof"):
        parse_scenario(_with(lambda d: d.update(model="kuka")))


def test_a_model_that_is_not_a_planar_chain_is_refused_before_running() -> None:
    from tests.conftest import DATA

    with pytest.raises(ftcontrol.NotPlanarChainError):
        parse_scenario(_with(lambda d: d.update(model=str(DATA / "spatial_3dof.xml"))))


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ftcontrol.ConfigError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ftcontrol.ConfigError, match="is not valid TOML"):
        load_scenario(bad)
