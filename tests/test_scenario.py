"""Scenario files: every bad input gets an error naming the key, the value and what is allowed."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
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
    (
        lambda d: d.update(reference={"method": "magic"}),
        r"reference.method = 'magic' is not one of: auto, jacobian",
    ),
    (
        lambda d: d.update(supervisor={"stop_aftr": 0.1}),
        r"supervisor: unknown key 'stop_aftr'; valid keys: enabled, kind, stop_acceleration, "
        r"stop_after, stop_time",
    ),
    (
        lambda d: d.update(supervisor={"stop_time": -0.2}),
        r"supervisor.stop_time must be > 0, got -0.2",
    ),
    (
        lambda d: d.update(supervisor={"kind": "magic"}),
        r"supervisor.kind = 'magic' is not one of: reconfigure; a plug-in is named by import",
    ),
    (
        lambda d: d.update(supervisor={"blend_time": 0.2}),
        r"supervisor.blend_time is a key of \[reference\], not of \[supervisor\]: move it to "
        r"\[reference\]",
    ),
    (
        lambda d: d.update(reference={"enabled": False}),
        r"reference.enabled is a key of \[supervisor\], not of \[reference\]",
    ),
    (
        lambda d: d.update(reconfiguration={"stop_tme": 0.2}),
        r"reconfiguration: unknown key 'stop_tme'; valid keys: blend_time, enabled, .*stop_time",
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
    assert data["fdi"]["observer_gain"] == 50.0 and data["reference"]["blend_time"] == 0.1
    assert data["supervisor"] == {"kind": "reconfigure", "enabled": True, "stop_after": 0.05,
                                  "stop_time": 0.2, "stop_acceleration": 40.0}  # fmt: skip
    assert "reconfiguration" not in data  # written in the new spelling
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


# -- [supervisor] and [reference], and the old [reconfiguration] -----------------------------

PLUGIN = "tests.plugin_supervisor:BrakeDiagnosed"
LOCK2 = SCENARIOS / "scara_lock2_ft.toml"
#: scara_lock2_ft.toml as it was written before [supervisor] and [reference].
LOCK2_OLD = f"""extends = "{SCENARIOS / "scara_nominal.toml"}"
description = "Joint 2 locks at 0.5 s, fault-tolerant controller (paper Figs. 11-15)"

[[faults]]
joint = 2
type = "lock"
time = 0.5

[reconfiguration]
enabled = true
method = "auto"
"""


def _file(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_supervisors_defaults_are_its_declarations() -> None:
    """No [supervisor] table: the bundled supervisor with its Param defaults (declared once,
    in the block), the same as a Scenario built without one."""
    from ftcontrol.blocks.supervisor import Reconfigure
    from ftcontrol.scenario import SupervisorConfig

    declared = {k: p.default for k, p in Reconfigure.params.items()}
    sc = load_scenario(SCENARIOS / "scara_nominal.toml")
    assert sc.supervisor == SupervisorConfig() == SupervisorConfig("reconfigure", declared)


def test_a_plugin_supervisor_from_toml_runs_and_round_trips(tmp_path: Path) -> None:
    """[supervisor] kind = a plug-in's import path, over a base that has the bundled one's
    keys: the plug-in's table replaces the base's (its `enabled` is not inherited), the
    plug-in supervises the run (joint 2's lock diagnosed, its brake commanded `delay` later,
    nothing re-planned), and the resolved scenario names it and parses back the same."""
    from ftcontrol.scenario import dump_toml
    from ftcontrol.sim import simulate

    path = _file(
        tmp_path,
        "plug.toml",
        f'extends = "{LOCK2}"\n[supervisor]\nkind = "{PLUGIN}"\ndelay = 0.02\n',
    )
    sc = load_scenario(path)
    assert (sc.supervisor.kind, sc.supervisor.params) == (PLUGIN, {"delay": 0.02})
    data = sc.to_data()
    assert data["supervisor"] == {"kind": PLUGIN, "delay": 0.02}
    again = parse_scenario(tomllib.loads(dump_toml(data)), "again")
    assert again.to_dict() | {"source": ""} == sc.to_dict() | {"source": ""}

    r = simulate(sc)
    assert r.complete
    (lock,) = r.diagnoses
    assert lock["joint"] == 1 and lock["type"] == "lock"
    braking = r.t[r.mode[:, 1] == 2]  # ACC_BRAKING
    assert braking[0] == pytest.approx(lock["diagnosed_at"] + 0.02, abs=1.5e-3)
    assert not r.mode[:, [0, 2]].any()  # the other joints: nothing done
    assert np.array_equal(r.q_ref, r.q_des)  # no re-planning: this supervisor does not hold
    assert np.all(r.tau_cmd[r.t > braking[0] + 0.002, 1] == 0.0)  # its drive given up


def test_a_plugin_supervisors_keys_are_validated_by_its_declaration(tmp_path: Path) -> None:
    """An unknown key is named with the plug-in's valid keys; a wrong value by its Param; its
    own check() runs (a delay shorter than one control period)."""
    base = f'extends = "{LOCK2}"\n[supervisor]\nkind = "{PLUGIN}"\n'
    for extra, message in (
        ("dleay = 0.02\n", r"supervisor: unknown key 'dleay'; valid keys: delay, kind$"),
        ("delay = -1.0\n", r"supervisor.delay must be ≥ 0.0, got -1.0"),
        ("delay = 0.0005\n", r"supervisor.delay = 0.0005 s is shorter than one control period"),
        ("enabled = false\n", r"supervisor: unknown key 'enabled'; valid keys: delay, kind$"),
    ):
        with pytest.raises(ftcontrol.ConfigError, match=message):
            load_scenario(_file(tmp_path, "plug.toml", base + extra))
    with pytest.raises(ftcontrol.FtcontrolError, match=r"supervisor.kind = 'tests.nope:Sup'"):
        load_scenario(_file(tmp_path, "nope.toml", base.replace(PLUGIN, "tests.nope:Sup")))


def test_the_old_spelling_maps_every_key_to_its_table() -> None:
    """[reconfiguration]'s supervisor keys go to [supervisor], the reference's to
    [reference], each value as given; the resolved data is in the new spelling."""
    data = copy.deepcopy(BASE)
    data["reconfiguration"] = {
        "enabled": False, "stop_after": 0.07, "stop_time": 0.3, "stop_acceleration": 20.0,
        "method": "jacobian", "blend_time": 0.12, "ik_gains": [400.0, 40.0],
        "ik_damping": 0.02, "reach_margin": 0.01,
    }  # fmt: skip
    sc = parse_scenario(data, "old")
    assert sc.supervisor.kind == "reconfigure"
    assert sc.supervisor.params == {
        "enabled": False, "stop_after": 0.07, "stop_time": 0.3, "stop_acceleration": 20.0,
    }  # fmt: skip
    ref = sc.reference
    assert (ref.method, ref.blend_time, ref.ik_gains) == ("jacobian", 0.12, (400.0, 40.0))
    assert (ref.ik_damping, ref.reach_margin, ref.task) == (0.02, 0.01, "position")
    new = sc.to_data()
    assert "reconfiguration" not in new and new["supervisor"]["stop_time"] == 0.3
    assert parse_scenario(new, "new").to_dict() | {"source": ""} == sc.to_dict() | {"source": ""}
    assert sc.supervisor.params["enabled"] is False


def test_the_old_and_the_new_spelling_run_bit_identically(tmp_path: Path) -> None:
    """The paper's joint-2 lock as written before [supervisor] / [reference] and as the
    bundled file is now: the same scenario, the same metrics, the same arrays."""
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.sim import simulate

    old = load_scenario(_file(tmp_path, "scara_lock2_ft.toml", LOCK2_OLD))
    new = load_scenario(LOCK2)
    assert "[supervisor]" in LOCK2.read_text() and "[reconfiguration]" not in LOCK2.read_text()
    assert old.to_dict() | {"source": ""} == new.to_dict() | {"source": ""}
    a, b = simulate(old), simulate(new)
    ma, mb = compute_metrics(a), compute_metrics(b)
    for m in (ma, mb):
        m["run"].pop("wall_time_s", None)
        m["run"].pop("real_time_factor", None)
    assert ma == mb and ma["faults"]["diagnoses"]
    for name in ("q", "q_ref", "tau_cmd", "tau_applied", "residual", "mode", "phi_hat"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert [str(e) for e in a.events] == [str(e) for e in b.events]


def test_a_file_with_both_spellings_is_refused(tmp_path: Path) -> None:
    """[reconfiguration] beside [supervisor] or [reference]: refused naming the file, each key
    to move and the table it goes to; the same for plain data (Python API)."""
    both = LOCK2_OLD + "\n[supervisor]\nstop_time = 0.3\n"
    path = _file(tmp_path, "both.toml", both)
    with pytest.raises(ftcontrol.ConfigError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert str(path) in msg and "has [supervisor] too" in msg
    assert (
        "move reconfiguration.enabled to [supervisor], reconfiguration.method to [reference]" in msg
    )
    data = copy.deepcopy(BASE) | {"reconfiguration": {"task": "position"}, "reference": {}}
    with pytest.raises(ftcontrol.ConfigError, match=r"reconfiguration.task to \[reference\]"):
        parse_scenario(data, "both")
    # a base with both is refused too, even under a child that has neither
    child = _file(tmp_path, "child.toml", 'extends = "both.toml"\nduration = 1.0\n')
    with pytest.raises(ftcontrol.ConfigError, match=r"both.toml: \[reconfiguration\] is the old"):
        load_scenario(child)


def test_extends_across_the_spellings(tmp_path: Path) -> None:
    """A child in the new spelling over a base in the old (keys merge into the new tables; a
    plug-in's table replaces the base's), and a child in the old over a base in the new."""
    _file(tmp_path, "old.toml", LOCK2_OLD + "stop_time = 0.3\nblend_time = 0.15\n")
    child = _file(
        tmp_path, "child.toml",
        'extends = "old.toml"\n[supervisor]\nstop_after = 0.08\n[reference]\nmethod = "jacobian"\n',
    )  # fmt: skip
    sc = load_scenario(child)
    assert sc.supervisor.params == {
        "enabled": True, "stop_after": 0.08, "stop_time": 0.3, "stop_acceleration": 40.0,
    }  # fmt: skip
    assert (sc.reference.method, sc.reference.blend_time) == ("jacobian", 0.15)
    plug = _file(tmp_path, "plug.toml", f'extends = "old.toml"\n[supervisor]\nkind = "{PLUGIN}"\n')
    assert load_scenario(plug).supervisor.params == {"delay": 0.0}
    classic = _file(
        tmp_path, "classic.toml", f'extends = "{LOCK2}"\n[reconfiguration]\nenabled = false\n'
    )
    sc = load_scenario(classic)
    assert sc.supervisor.params["enabled"] is False and sc.reference.method == "auto"


def test_merge_takes_an_old_spelled_override_over_new_data() -> None:
    """Python code written for the old spelling, over a bundled scenario now in the new."""
    from ftcontrol.scenario import merge, read_scenario_data

    data = merge(read_scenario_data(LOCK2), {"reconfiguration": {"method": "jacobian"}})
    assert "reconfiguration" not in data
    assert data["reference"] == {"method": "jacobian"} and data["supervisor"] == {"enabled": True}


def test_the_python_api_supervisor_argument_still_replaces_the_scenarios() -> None:
    from ftcontrol.sim import prepare
    from tests.plugin_supervisor import BrakeDiagnosed

    sc = load_scenario(LOCK2)
    loop = prepare(sc, supervisor=lambda nominal: BrakeDiagnosed(nominal, {"delay": 0.0}))
    assert isinstance(loop.supervisor, BrakeDiagnosed)
    assert type(prepare(sc).supervisor).__name__ == "Reconfigure"
