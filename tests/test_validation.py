"""Validation before work (issue 11): every error of a document at once, text where numbers
belong, trajectories outside the joints' ranges, contradictory faults, runs too large to
start, unreadable files, output folders and viewer addresses that cannot work."""

from __future__ import annotations

import copy
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

import ftcontrol
from ftcontrol.result import TIME_SERIES_FIELDS, Event
from ftcontrol.scenario import load_scenario, parse_scenario

SCENARIOS = Path(__file__).parents[1] / "scenarios"
NOMINAL = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())


def _data(**top) -> dict:
    d = copy.deepcopy(NOMINAL)
    for key, value in top.items():
        table, _, sub = key.partition("__")
        if sub:
            d.setdefault(table, {})[sub] = value
        else:
            d[key] = value
    return d


def test_every_error_of_a_document_in_one_message() -> None:
    """Three wrong values in three tables and an unknown key: one error names all four."""
    data = _data(seed=-3, simulation__max_speed="fast", sensors__noise_std=[-1, 0], colour="red")
    with pytest.raises(ftcontrol.ConfigError) as info:
        parse_scenario(data, "three.toml")
    text = str(info.value)
    assert "three.toml: 4 problems" in text
    for part in ("seed must be ≥ 0, got -3", "simulation.max_speed", "sensors.noise_std",
                 "unknown key 'colour'"):  # fmt: skip
        assert part in text, part
    assert ".seed" not in text  # a top-level key is named as the file writes it


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("controller__kv", ["25", "5", "2"]),
        ("controller__lambda", "20"),
        ("initial_offset", ["0.1", 0, 0]),
    ],
)
def test_numbers_written_as_text_are_refused(key: str, value) -> None:
    """numpy would read "25" as 25.0: the file would run with a typo'd type silently."""
    with pytest.raises(ftcontrol.ConfigError, match="not text"):
        parse_scenario(_data(**{key: value}))


def test_waypoints_as_text_are_refused() -> None:
    data = _data()
    data["trajectory"]["waypoints"][1] = ["1.4", "0.6", "-1.0"]
    with pytest.raises(ftcontrol.ConfigError, match=r"trajectory\.waypoints must be numbers"):
        parse_scenario(data)


def test_a_trajectory_outside_the_joint_ranges_is_refused_or_run_marked(tmp_path: Path) -> None:
    """models/scara_3dof: joint 2's range is ±2.6 rad. A waypoint at 3.0 rad is refused with
    the joint, the angle, the time and the override; with the override the run has an
    ``outside_range`` event and its metrics and campaign row say so."""
    from ftcontrol.campaign import result_row
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.sim import simulate

    data = _data(duration=0.3)
    data["trajectory"] = {
        "kind": "quintic",
        "times": [0.0, 0.3],
        "waypoints": [[0.0, 2.5, -0.5], [0.0, 3.0, -0.5]],
    }
    with pytest.raises(ftcontrol.ConfigError) as info:
        parse_scenario(data)
    text = str(info.value)
    import re

    found = re.search(r"scara_3dof: joint2 reaches ([\d.]+) at t = ([\d.]+) s, outside its "
                      r"range \[-2.6, 2.6\]", text)  # fmt: skip
    assert found, text
    angle, when = float(found[1]), float(found[2])
    assert 2.6 < angle < 2.61 and 0.0 < when < 0.3  # the first instant past the bound
    assert 'outside_joint_range = "allow"' in text
    data["simulation"]["outside_joint_range"] = "allow"
    r = simulate(parse_scenario(data))
    (event,) = r.events_of("outside_range")
    assert event.joint == 1 and abs(event.t - when) < 2e-3  # where the refusal said
    m = compute_metrics(r)
    assert m["run"]["outside_joint_range"] is True
    assert result_row(r, m)["outside_joint_range"] is True
    nominal = simulate(parse_scenario(_data(duration=0.1)))
    assert compute_metrics(nominal)["run"]["outside_joint_range"] is False


def test_every_bundled_scenario_stays_within_its_joint_ranges() -> None:
    from ftcontrol.arm import load_arm
    from ftcontrol.scenario import joint_range_excursions

    for path in sorted(SCENARIOS.glob("*.toml")):
        sc = load_scenario(path)
        arm = load_arm(sc.model, equip=sc.equip)
        found = joint_range_excursions(arm, sc.trajectory, sc.duration, 0.001)
        assert found == [], path.name


def test_two_faults_on_one_joint_at_one_instant_are_refused() -> None:
    data = _data()
    data["faults"] = [
        {"joint": 2, "type": "lock", "time": 0.5},
        {"joint": 2, "type": "stuck", "time": 0.5, "torque": 3.0},
    ]
    with pytest.raises(
        ftcontrol.ConfigError,
        match=r"faults\[0\] \(lock\) and faults\[1\] \(stuck\) both strike joint 2 at 0.5 s",
    ):
        parse_scenario(data)
    data["faults"][1]["time"] = 0.6  # one after the other: a sequence, not a contradiction
    assert len(parse_scenario(data).faults) == 2


@pytest.mark.parametrize(
    ("change", "what"),
    [
        ({"duration": 1e9}, "duration 1e+09 s"),
        ({"simulation": {"timestep": 1e-7}}, "timestep 1e-07 s"),
    ],
)
def test_a_run_too_large_is_refused_with_its_estimate_before_anything_is_allocated(
    change: dict, what: str
) -> None:
    from ftcontrol.sim import MAX_RUN_BYTES, run_cost, simulate

    data = _data()
    for k, v in change.items():
        data[k] = v if not isinstance(v, dict) else {**data.get(k, {}), **v}
    sc = parse_scenario(data)
    cost = run_cost(sc)
    assert cost.steps == round(sc.duration / sc.simulation.timestep)
    assert cost.bytes > MAX_RUN_BYTES
    with pytest.raises(ftcontrol.ConfigError) as info:
        simulate(sc)
    assert what in str(info.value) and "GiB" in str(info.value) and "--yes" in str(info.value)


def test_the_estimate_bounds_what_a_run_allocates() -> None:
    """The estimate is not below the arrays a real run holds (the result's series and the
    log), so a refusal cannot let through a run that would need more."""
    from ftcontrol.result import TIME_SERIES_FIELDS
    from ftcontrol.sim import prepare, run_cost, simulate

    for name in ("scara_nominal", "panda_nominal"):
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        loop = prepare(sc)
        held = sum(a.nbytes for a in loop.arrays.values() if isinstance(a, np.ndarray))
        r = simulate(sc)
        held += sum(np.asarray(getattr(r, f)).nbytes for f in TIME_SERIES_FIELDS)
        assert run_cost(sc).bytes >= held, name


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('name = "x"\n'.encode("utf-16"), "not UTF-8"),
        (bytes(range(256)), "not UTF-8"),
        (b"duration = = 3", "not valid TOML"),
    ],
    ids=["utf16", "random-bytes", "bad-toml"],
)
def test_unreadable_scenario_and_campaign_files_are_named(
    tmp_path: Path, content: bytes, message: str
) -> None:
    from ftcontrol.campaign import load_campaign

    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    for load in (load_scenario, load_campaign):
        with pytest.raises(ftcontrol.ConfigError, match=message) as info:
            load(path)
        assert "bad.toml" in str(info.value)
    with pytest.raises(ftcontrol.ConfigError, match="is a folder, not a file"):
        load_scenario(tmp_path)


def test_a_scenario_saved_with_a_bom_reads() -> None:
    from ftcontrol.scenario import read_toml

    text = (SCENARIOS / "scara_nominal.toml").read_text()
    path = Path(os.environ.get("TMPDIR", "/tmp")) / "bom_scenario_test.toml"
    path.write_bytes("\ufeff".encode() + text.encode())
    try:
        assert read_toml(path, "scenario file")["name"] == "scara_nominal"
    finally:
        path.unlink()


def test_output_folders_that_cannot_work_are_refused(tmp_path: Path) -> None:
    from ftcontrol.writers.manifest import check_writable_dir

    (tmp_path / "file").write_text("x")
    with pytest.raises(ftcontrol.ConfigError, match="exists and is not a directory"):
        check_writable_dir(tmp_path / "file")
    with pytest.raises(ftcontrol.ConfigError, match=r"is below .*file.*a file, not a folder"):
        check_writable_dir(tmp_path / "file" / "run")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root writes anywhere: nothing to refuse
            pytest.skip("running as a user who can write a read-only folder")
        with pytest.raises(ftcontrol.ConfigError, match="not writable"):
            check_writable_dir(locked / "run")
    finally:
        locked.chmod(0o700)
    check_writable_dir(tmp_path / "new" / "deeper")  # to be made: fine
    assert not (tmp_path / "new").exists()  # and nothing made by checking


@pytest.mark.parametrize(
    "address", ["nonsense", "host:99999", "http://x:1", "a b:3", ":9876", "127.0.0.1:0"]
)
def test_a_viewer_address_that_is_not_one(address: str) -> None:
    from ftcontrol.writers.viewer import viewer_url

    with pytest.raises(ValueError, match="HOST:PORT"):
        viewer_url(address)


def test_viewer_addresses() -> None:
    from ftcontrol.writers.viewer import viewer_url

    assert viewer_url("127.0.0.1:9876") == "rerun+http://127.0.0.1:9876/proxy"
    assert viewer_url("[::1]:9876") == "rerun+http://[::1]:9876/proxy"
    url = "rerun+http://viewer.lab:9000/proxy"
    assert viewer_url(url) == url


def _dynamics() -> list:
    arm = ftcontrol.load_arm("scara_3dof")
    return [
        ftcontrol.AnalyticDynamics(arm.params),
        ftcontrol.SerialDynamics.from_model(arm.model),
        ftcontrol.PinocchioDynamics.from_mujoco(arm.model),
        ftcontrol.MujocoDynamics(arm.model),
    ]


@pytest.mark.parametrize(
    ("q", "error", "message"),
    [
        ([0.1, np.nan, 0.2], ftcontrol.InputError, "finite"),
        ([0.1, np.inf, 0.2], ftcontrol.InputError, "finite"),
        (["0.1", "a", 0.2], ftcontrol.InputError, "numbers"),
        ([0.1, None, 0.2], ftcontrol.InputError, "finite"),  # numpy reads None as NaN
        ([0.1, 0.2], ftcontrol.ShapeError, r"shape \(3,\)"),
        ([[0.1, 0.2, 0.3]], ftcontrol.ShapeError, r"shape \(3,\)"),
    ],
    ids=["nan", "inf", "text", "none", "short", "2d"],
)
def test_the_dynamics_refuse_states_that_are_not_finite_numbers_of_the_right_shape(
    q: list, error: type, message: str
) -> None:
    """Every dynamics class (hand-derived, compiled serial, Pinocchio, MuJoCo): an error
    naming the argument, not NaN matrices or numpy's error."""
    for dyn in _dynamics():
        with pytest.raises(error, match=message) as info:
            dyn.mass_matrix(q)
        assert str(info.value).startswith("q "), (type(dyn).__name__, info.value)
        assert isinstance(info.value, ftcontrol.FtcontrolError)


@pytest.mark.parametrize(
    "content", [b"garbage", b"PK\x03\x04 truncated zip", None], ids=["text", "zip", "missing"]
)
def test_a_result_file_that_is_not_one_is_named(tmp_path: Path, content: bytes | None) -> None:
    from ftcontrol.result import SimResult, synthetic_result

    path = tmp_path / "result.npz"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ftcontrol.ConfigError, match=r"result\.npz"):
        SimResult.load(path)
    np.savez(path, meta=np.array("{}"))  # an npz, but not a result's
    with pytest.raises(ftcontrol.ConfigError, match="not a result ftcontrol wrote"):
        SimResult.load(path)
    r = synthetic_result(duration=0.05)
    r.save(path)
    assert SimResult.load(path).n == r.n


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"q": lambda r: r.q[:5]}, r"q \(5, 3\)"),  # fewer rows than t
        ({"phi_hat": lambda r: r.phi_hat[:, :2]}, r"phi_hat \(51, 2\)"),  # a parameter short
        ({"x": lambda r: np.zeros((len(r.t), 3))}, "x .* and x_des .* differ"),
        ({"tau_limit": lambda r: r.tau_limit[:2]}, r"tau_limit \(2,\)"),
        ({"t": lambda r: r.t[:, None]}, r"t has shape \(51, 1\)"),
        ({"mode": lambda r: r.mode[:10]}, r"mode \(10, 3\) \(expected \(51, 3\) or \(0, 0\)\)"),
        ({"t": lambda r: r.t.astype(str)}, r"t holds <U\d+ values, not numbers"),
        ({"events": lambda r: [*r.events, Event(0.1, "fault", "x", 99)]}, "joint 99, not one"),
    ],
    ids=["rows", "params", "x-dims", "limits", "t-2d", "mode", "text", "joint"],
)
def test_a_result_whose_arrays_disagree_is_refused_naming_them(
    tmp_path: Path, change: dict, named: str
) -> None:
    """SimResult.check (called by SimResult.load and by every writer): not a traceback from
    deep inside a figure or a table."""
    import dataclasses

    from ftcontrol.result import SimResult, synthetic_result
    from ftcontrol.writers.timeseries import write_timeseries_parquet

    r = synthetic_result(duration=0.05)
    r.check()  # a whole result passes; so do its optional arrays left empty
    dataclasses.replace(r, q_ref=np.zeros((0, 0)), reachable=np.zeros(0, bool)).check()
    bad = dataclasses.replace(r, **{k: f(r) for k, f in change.items()})
    with pytest.raises(ftcontrol.ConfigError, match=named):
        bad.check()
    path = tmp_path / "result.npz"
    bad.save(path)
    with pytest.raises(ftcontrol.ConfigError, match=rf"result\.npz.*{named}"):
        SimResult.load(path)
    with pytest.raises(ftcontrol.ConfigError, match=named):
        write_timeseries_parquet(bad, tmp_path / "t.parquet")
    assert not (tmp_path / "t.parquet").exists()


def test_a_result_without_rows_makes_tables_but_no_figures(tmp_path: Path) -> None:
    """Zero rows: the tables have their columns and nothing else; a figure or a comparison
    is refused naming why (it was an IndexError from inside matplotlib)."""
    import dataclasses

    from ftcontrol.result import synthetic_result
    from ftcontrol.writers.compare import write_comparison
    from ftcontrol.writers.plots import write_figures
    from ftcontrol.writers.timeseries import write_timeseries_parquet

    r = synthetic_result(duration=0.05)
    empty = dataclasses.replace(r, **{k: getattr(r, k)[:0] for k in TIME_SERIES_FIELDS})
    empty.check()
    write_timeseries_parquet(empty, tmp_path / "t.parquet")
    with pytest.raises(ftcontrol.ConfigError, match="0 rows, and 1 at least are needed"):
        write_figures(empty, tmp_path / "figures")
    with pytest.raises(ftcontrol.ConfigError, match="0 rows"):
        write_comparison([r, empty], ["a", "b"], tmp_path / "cmp")
    assert not (tmp_path / "figures").exists() and not (tmp_path / "cmp").exists()
