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
    (
        lambda d: d.update(faults=[{"joint": 4, "type": "lock", "time": 0.5}]),
        r"faults\[0\].joint = 4 does not exist: scara_3dof has joints 1 to 3 "
        r"\(joint1, joint2, joint3\)",
    ),
    (
        lambda d: d.update(faults=[{"joint": 2, "type": "lock", "time": 3.5}]),
        r"faults\[0\].time = 3.5 s is outside the run \(duration 3.0 s\)",
    ),
    (
        lambda d: d.update(faults=[{"joint": 2, "type": "jammed", "time": 0.5}]),
        r"faults\[0\].type = 'jammed' is not one of: lock, free_swing, "
        r"loss_of_effectiveness, stuck",
    ),
    (
        lambda d: d.update(
            faults=[
                {"joint": 2, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 1.5}
            ]
        ),
        r"faults\[0\].effectiveness = 1.5 must be in \[0, 1\)",
    ),
    (
        lambda d: d.update(faults=[{"joint": 2, "type": "stuck", "time": 0.5, "torque": 99.0}]),
        r"faults\[0\].torque = 99.0 N·m is beyond the drive's limit ±24 N·m",
    ),
    (
        lambda d: d.update(faults=[{"joint": 2, "type": "stuck", "time": 0.5}]),
        r"faults\[0\]: missing required key 'torque'",
    ),
    (
        lambda d: d.update(faults=[{"joint": 2, "type": "lock", "time": 0.5, "torque": 1.0}]),
        r"faults\[0\]: unknown key 'torque'; valid keys: joint, time, type",
    ),
    (
        lambda d: d.update(faults=[{"type": "lock", "time": 0.5}]),
        r"faults\[0\]: missing required key 'joint'",
    ),
    (
        lambda d: d.update(fdi={"window": 0.0001}),
        r"fdi.window = 0.0001 s is shorter than one control period",
    ),
    (
        lambda d: d.update(reconfiguration={"method": "magic"}),
        r"reconfiguration.method = 'magic' is not one of: auto, jacobian",
    ),
]


@pytest.mark.parametrize(("change", "message"), CASES, ids=[c[1][:40] for c in CASES])
def test_bad_input_is_named(change, message: str) -> None:
    with pytest.raises(ftcontrol.ConfigError, match=message):
        parse_scenario(_with(change), "scara_nominal.toml")


def test_unknown_model_lists_the_models() -> None:
    with pytest.raises(ftcontrol.UnknownModelError, match="planar_2dof, scara_3dof"):
        parse_scenario(_with(lambda d: d.update(model="kuka")))


def test_a_spatial_arm_without_drives_is_refused_before_running() -> None:
    """A spatial chain runs (tests/test_spatial.py), but one without ``dcmotor`` drives is
    refused while the scenario is read, naming the joint."""
    from tests.conftest import DATA

    with pytest.raises(ftcontrol.ModelStructureError, match="actuator of j1 must be <dcmotor"):
        parse_scenario(_with(lambda d: d.update(model=str(DATA / "spatial_3dof.xml"))))


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ftcontrol.ConfigError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ftcontrol.ConfigError, match="is not valid TOML"):
        load_scenario(bad)


def test_extends_merges_tables_and_replaces_arrays(tmp_path: Path) -> None:
    base = tmp_path / "base.toml"
    base.write_text((SCENARIOS / "scara_nominal.toml").read_text())
    child = tmp_path / "child.toml"
    child.write_text(
        'extends = "base.toml"\nduration = 1.0\n[controller]\nkv = 30.0\n'
        '[[faults]]\njoint = 2\ntype = "lock"\ntime = 0.5\n'
    )
    sc = load_scenario(child)
    assert sc.name == "child" and sc.duration == 1.0  # name is never inherited
    ctl = sc.controller.params
    assert list(ctl["kv"]) == [30.0] * 3 and list(ctl["lambda"]) == [20.0] * 3
    assert sc.faults[0].joint == 1 and sc.faults[0].type == "lock"


def test_extends_loop_is_refused(tmp_path: Path) -> None:
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    loop = r"extend each other in a loop: a\.toml → b\.toml"
    with pytest.raises(ftcontrol.ConfigError, match=loop):
        load_scenario(tmp_path / "a.toml")


def test_every_bundled_scenario_round_trips_through_its_resolved_data() -> None:
    """Scenario.to_data (a run's scenario.toml): every key with its value, defaults included,
    written as TOML and parsed again, gives the same scenario, for every bundled scenario and
    example (plug-ins, faults with parameters, intermittent faults, spatial arms)."""
    import tomllib

    from ftcontrol.scenario import dump_toml

    root = Path(__file__).parents[1]
    paths = sorted([*root.glob("scenarios/*.toml"), *root.glob("examples/*.toml")])
    checked = 0
    for path in paths:
        raw = tomllib.loads(path.read_text())
        if "model" not in raw and "extends" not in raw:
            continue  # a campaign file
        sc = load_scenario(path)
        data = sc.to_data()
        again = parse_scenario(tomllib.loads(dump_toml(data)), str(path))
        a, b = sc.to_dict(), again.to_dict()
        assert a | {"source": ""} == b | {"source": ""}, path.name
        checked += 1
    assert checked >= 30
    # the defaults are written out, not only what the file said
    data = load_scenario(root / "scenarios" / "scara_nominal.toml").to_data()
    assert data["fdi"]["observer_gain"] == 50.0 and data["reconfiguration"]["blend_time"] == 0.1
    assert data["controller"]["min_mass"] == 0.01 and data["simulation"]["max_speed"] == 50.0
    lock = load_scenario(root / "scenarios" / "scara_lock2_ft.toml").to_data()
    assert lock["faults"] == [{"joint": 2, "type": "lock", "time": 0.5}]  # counted from 1


def test_the_resolved_data_of_a_model_file_runs_from_anywhere(tmp_path: Path) -> None:
    """A model given as a relative file path is written absolute (the folder runs again from
    another directory); a bundled model stays a name."""
    import os

    models = Path(__file__).parents[1] / "models"
    here = os.getcwd()
    try:
        os.chdir(models)
        data = tomllib.loads((Path(__file__).parents[1] / "scenarios" / "scara_nominal.toml")
                           .read_text())  # fmt: skip
        data["model"] = "scara_3dof/scara_3dof.xml"  # relative to the working directory
        out = parse_scenario(data).to_data()
    finally:
        os.chdir(here)
    assert Path(out["model"]).is_absolute() and Path(out["model"]).is_file()
    os.chdir(tmp_path)
    try:
        assert parse_scenario(out).model == out["model"]
    finally:
        os.chdir(here)
    assert (
        load_scenario(Path(__file__).parents[1] / "scenarios" / "scara_nominal.toml").to_data()[
            "model"
        ]
        == "scara_3dof"
    )
