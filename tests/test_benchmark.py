"""The fault benchmark: its draws, its score, its command."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftcontrol.benchmark import (
    BASES,
    benchmark_runs,
    draw_scenario,
    draws,
    score_onset,
    score_table_onset,
)
from ftcontrol.errors import ConfigError
from ftcontrol.scenario import FAULT_TYPES

#: The draws the tests below look at: seeds 0-2, runs 0-159 of each (about 25 s to draw).
SEEDS, RUNS = (0, 1, 2), 160
#: The control periods a benchmark run draws [s].
PERIODS = (0.0005, 0.001, 0.002)


@pytest.fixture(scope="module")
def drawn_runs() -> dict[tuple[int, int], tuple[dict[str, Any], dict[str, Any]]]:
    """(seed, index) → draw_scenario(seed, index), for :data:`SEEDS` × :data:`RUNS`."""
    return {(s, i): draw_scenario(s, i) for s in SEEDS for i in range(RUNS)}


def _by_arm(runs: dict) -> dict[str, list[tuple[dict[str, Any], dict[str, Any]]]]:
    out: dict[str, list] = {label: [] for label in BASES}
    for data, drawn in runs.values():
        out[drawn["arm"]].append((data, drawn))
    return out


def test_draws_are_seeded_and_span_what_the_issue_randomises(drawn_runs: dict) -> None:
    drawn = [drawn_runs[0, i][1] for i in range(RUNS)]
    free = sum(d["fault_free"] for d in drawn)
    assert 15 <= free <= 50  # 20 % of 160 = 32
    kinds = Counter(t for d in drawn for t in d["fault_types"])
    assert set(kinds) == set(FAULT_TYPES)
    assert {d["trajectory"] for d in drawn} == {"quintic", "minimum_jerk", "sinusoids"}
    assert {d["control_period"] for d in drawn} == set(PERIODS)
    assert {d["arm"] for d in drawn} == set(BASES)
    assert {d["model"] for d in drawn} == set(BASES)  # each arm's label is its model's name
    factors = [d["mass_factor"] for d in drawn]
    assert 0.2 <= min(factors) < 0.3 and 2.5 < max(factors) <= 3.0
    assert any(len(d["fault_types"]) == 2 for d in drawn)  # a second lock


def test_the_arms_table_has_shares_summing_to_one_and_picks_by_them() -> None:
    """BASES is the single table of the arms: five, a fifth each; the first draw u picks the
    arm of the interval holding it (on a fine grid of u: each arm's share to 1e-4)."""
    assert len(BASES) == 5 and {"panda_7dof", "ur5e_6dof", "plain_4dof"} <= set(BASES)
    assert math.isclose(sum(w for _, w in BASES.values()), 1.0)
    assert all(w == pytest.approx(0.2) for _, w in BASES.values())
    grid = (np.arange(10_000) + 0.5) / 10_000
    got = Counter(draws.pick_arm(float(u)) for u in grid)
    for label, (_, w) in BASES.items():
        assert got[label] / len(grid) == pytest.approx(w, abs=1e-4), label
    assert draws.pick_arm(1.0 - 1e-16) == list(BASES)[-1]
    short = {"a": ("a.toml", 0.5), "b": ("b.toml", 0.4)}
    zero = {"a": ("a.toml", 1.0), "b": ("b.toml", 0.0)}
    for bad in (short, zero, {}):
        with pytest.raises(ConfigError, match="shares must be positive and sum to 1"):
            draws.pick_arm(0.5, bad)


def test_every_arm_is_drawn_with_its_share(drawn_runs: dict) -> None:
    """Over the seeds × runs each arm's count is within 4 standard deviations of its binomial
    mean (N p ± 4 √(N p (1 − p))): the draw is the table's, not a fixed count."""
    counts = Counter(drawn["arm"] for _, drawn in drawn_runs.values())
    total = len(drawn_runs)
    for label, (_, w) in BASES.items():
        mean, sd = total * w, math.sqrt(total * w * (1.0 - w))
        assert abs(counts[label] - mean) <= 4.0 * sd, (label, counts[label], mean)


def test_draws_are_deterministic_per_seed_and_index(drawn_runs: dict) -> None:
    """One run of each arm drawn again gives the same data and draws; another seed another."""
    first = {}
    for (s, i), (_, drawn) in drawn_runs.items():
        first.setdefault(drawn["arm"], (s, i))
    assert set(first) == set(BASES)
    for s, i in first.values():
        assert draw_scenario(s, i) == drawn_runs[s, i]
    assert draw_scenario(0, 17) != draw_scenario(1, 17)


#: Draws of each arm that are parsed and checked (about 4 s in all).
CHECKED_PER_ARM = 12


def test_each_arms_draws_parse_and_stay_within_ranges_and_drives(drawn_runs: dict) -> None:
    """The scenario module's own checks, on what it parsed (not the draw code's view): every
    drawn scenario parses (the checks refuse a trajectory out of a joint's range or beyond the
    drives, none of them switched to "allow"), and its trajectory is within both at every
    control period the benchmark draws; the faults are on the arm's joints, a stuck torque
    within 60 % of that drive's limit."""
    from ftcontrol.arm import load_arm
    from ftcontrol.drives import DriveParams
    from ftcontrol.scenario import (
        drive_reach_excursions,
        joint_range_excursions,
        parse_scenario,
    )

    for label, runs in _by_arm(drawn_runs).items():
        assert len(runs) >= CHECKED_PER_ARM, label
        for data, drawn in runs[:CHECKED_PER_ARM]:
            assert "outside_joint_range" not in data["simulation"]
            assert "beyond_drive_limits" not in data["simulation"]
            sc = parse_scenario(copy.deepcopy(data), f"{label} draw")
            arm = load_arm(sc.model, equip=sc.equip)
            assert arm.name == drawn["model"]
            for tc in PERIODS:
                assert joint_range_excursions(arm, sc.trajectory, sc.duration, tc) == []
                assert drive_reach_excursions(arm, sc.trajectory, sc.duration, tc) == []
            limit = DriveParams.from_model(arm).joint_torque_limit
            for f in sc.faults:
                assert 0 <= f.joint < arm.n
                if f.type == "stuck":
                    assert (
                        0.2 * limit[f.joint] - 0.01 <= abs(f.value) <= 0.6 * limit[f.joint] + 0.01
                    )


def test_payloads_and_second_locks_suit_each_arm(drawn_runs: dict) -> None:
    """A payload of up to half the last link's mass on an arm with a ``payload`` body (in about
    half its runs), none on the plain arm (it has no such body); a second lock on every arm of
    three joints or more, never on the 2R arm."""
    from ftcontrol.arm import load_arm

    for label, runs in _by_arm(drawn_runs).items():
        data0 = runs[0][0]
        arm = load_arm(data0["model"], equip=data0.get("equip"))
        payloads = [d["payload_kg"] for _, d in runs if d["payload_kg"] is not None]
        try:
            nominal = float(arm.model.body("payload").mass[0])
        except KeyError:
            assert payloads == [] and all("plant" not in data for data, _ in runs), label
        else:
            assert 0.3 * len(runs) <= len(payloads) <= 0.7 * len(runs), label
            top = nominal + 0.5 * float(arm.chain.mass[-1])
            assert all(nominal <= p <= top + 1e-3 for p in payloads), label
            for data, d in runs:
                assert data.get("plant", {}).get("payload_mass") == d["payload_kg"], label
        pairs = [d for _, d in runs if len(d["fault_types"]) == 2]
        if arm.n >= 3:
            assert pairs and all(d["fault_types"][1] == "lock" for d in pairs), label
        else:
            assert not pairs, label


def test_the_plain_arm_is_a_file_equipped_at_load_and_found_from_anywhere(
    drawn_runs: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The plain arm's file ships in the models folder (a wheel's too) without a scene.xml, so
    it is no equipped bundled model; its base scenario names it by its folder's name (found
    from any working directory) and equips it."""
    from ftcontrol.arm import available_models, models_dir, plain_models, resolve_model_path
    from ftcontrol.scenario import parse_scenario, read_scenario_data

    monkeypatch.chdir(tmp_path)  # not the checkout's root
    for label, (name, _) in BASES.items():
        base = read_scenario_data(draws.scenarios_dir() / name)
        sc = parse_scenario(base, name)
        assert sc.trajectory.kind == "quintic", label  # the draws spread around its waypoints
    base = read_scenario_data(draws.scenarios_dir() / BASES["plain_4dof"][0])
    assert base["equip"] == {"tool": "grip"}
    path = models_dir() / "plain_4dof" / "plain_4dof.xml"
    assert base["model"] == "plain_4dof" and path.is_file()
    assert not (path.parent / "scene.xml").exists() and "plain_4dof" not in available_models()
    assert plain_models() == ["plain_4dof"] and resolve_model_path("plain_4dof") == path
    for data, drawn in _by_arm(drawn_runs)["plain_4dof"]:
        assert data["model"] == "plain_4dof" and data["equip"] == {"tool": "grip"}
        assert drawn["model"] == "plain_4dof"


def _fault(kind: str, isolated: bool, correct: bool, delay: float | None) -> dict:
    return {
        "type": kind,
        "isolated": isolated,
        "correct": correct,
        "detection_delay_s": delay,
        "diagnosed_type": kind if correct else (None if delay is None else "unknown"),
    }


def test_the_old_score_counts_by_hand() -> None:
    """The old definitions (``score_onset``), kept to show the change of yardstick."""
    rows = [
        {  # a lock isolated in 5 ms, recovered
            "status": "ok",
            "n_faults": 1,
            "false_alarms": 0,
            "faults_json": json.dumps([_fault("lock", True, True, 0.005)]),
            "steady_cartesian_rms_error_mm": 1.0,
            "recovery_time_s": 0.3,
            "safe_stop_s": None,
        },
        {  # a stuck drive found late, with a false alarm
            "status": "ok",
            "n_faults": 1,
            "false_alarms": 1,
            "faults_json": json.dumps([_fault("stuck", False, True, 0.095)]),
            "steady_cartesian_rms_error_mm": 3.0,
            "recovery_time_s": None,
            "safe_stop_s": None,
        },
        {  # a missed loss of effectiveness, then a safe stop
            "status": "ok",
            "n_faults": 1,
            "false_alarms": 0,
            "faults_json": json.dumps([_fault("loss_of_effectiveness", False, False, None)]),
            "steady_cartesian_rms_error_mm": None,
            "recovery_time_s": None,
            "safe_stop_s": 1.2,
        },
        {"status": "ok", "n_faults": 0, "false_alarms": 2, "faults_json": "[]"},
        {"status": "failed"},
    ]
    s = score_onset(rows)
    o = s["overall"]
    assert (s["runs"], s["failed"]) == (5, 1)
    assert o["faults"] == 3 and o["missed"] == 1
    assert o["isolated_pct"] == pytest.approx(100 / 3)
    assert o["right_type_pct"] == pytest.approx(200 / 3)
    assert o["detection_delay_median_ms"] == pytest.approx(50.0)
    assert o["false_alarms_per_run"] == pytest.approx(3 / 4)
    assert (o["fault_free_runs"], o["fault_free_runs_with_alarm"]) == (1, 1)
    assert o["steady_rms_median_mm"] == pytest.approx(2.0)  # of the runs that did not stop
    assert o["steady_rms_within_goal_pct"] == pytest.approx(50.0)
    assert o["recovered_pct"] == pytest.approx(50.0)
    assert o["safe_stops"] == 1
    assert s["by_type"]["stuck"]["faults"] == 1 and s["by_type"]["lock"]["isolated_pct"] == 100
    table = score_table_onset(s, "test")
    assert "| all | 4 | 3 | 33 | 67 | 1 | 50 /" in table
    assert "fault-free runs with a false alarm: 1 of 1" in table


def test_parameter_tables_tune_the_blocks_that_run() -> None:
    c = benchmark_runs(0, 3, blocks={"momentum": {"baseline_time": 0.1}})
    assert all(r.scenario["fdi"]["baseline_time"] == 0.1 for r in c.runs)
    assert benchmark_runs(0, 3).runs[0].run_id != c.runs[0].run_id
    with pytest.raises(ConfigError, match=r"blocks\.'nosuch'.*momentum"):
        benchmark_runs(0, 3, blocks={"nosuch": {"x": 1}})
    with pytest.raises(ConfigError, match="baseline_time"):
        benchmark_runs(0, 3, blocks={"momentum": {"baseline_time": -1.0}})
    with pytest.raises(ConfigError, match="--runs"):
        benchmark_runs(0, 0)


def test_the_command_scores_every_fault_and_classifies_every_run(tmp_path) -> None:
    out = tmp_path / "bench"
    cmd = [sys.executable, "-m", "ftcontrol", "benchmark", "--out", str(out), "--runs", "8",
           "--arms", "planar_2dof"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    s = json.loads((out / "score.json").read_text())
    assert s["runs"] == 8 and s["failed"] == 0
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert {r["in.bench.model"] for r in rows} == {"planar_2dof"}
    faults = [f for r in rows for f in json.loads(r["faults_json"] or "[]")]
    drawn = [draw_scenario(0, i, ["planar_2dof"])[1] for i in range(8)]
    assert len(faults) == sum(len(d["fault_types"]) for d in drawn) > 0
    # every injected fault is in the score, a fault after a stop too; one outcome a run
    assert s["overall"]["faults"] == len(faults)
    assert sum(s["overall"]["outcomes"].values()) == 8
    assert sum(s["by_type"][k]["faults"] for k in s["by_type"]) == len(faults)
    assert sum(b["runs"] for b in s["by_arm"].values()) == 8
    assert all(r["outcome"] in s["overall"]["outcomes"] for r in rows)
    assert all("visible_at_s" in f and "accommodated" in f for f in faults)
    md = (out / "score.md").read_text()
    assert md.startswith("| runs of |") and "by the old definitions" in md


def test_a_drawn_trajectory_beyond_the_drives_is_drawn_again() -> None:
    """The generator of run 32 of seed 0 (its first draw taken, as the pick of the arm does)
    on the SCARA's base: its first trajectory asks joint 1 for twice its drive's envelope; the
    redraw gives another, one the scenario check accepts at every control period the benchmark
    draws."""
    from ftcontrol.arm import load_arm
    from ftcontrol.scenario import _Table, _trajectory, drive_reach_excursions, parse_scenario

    def generator() -> np.random.Generator:
        rng = np.random.default_rng([0, 32])
        rng.uniform()  # the arm's draw
        return rng

    base = draws.read_scenario_data(draws.scenarios_dir() / BASES["scara_3dof"][0])
    arm = load_arm("scara_3dof")
    T = float(base["duration"])
    first = draws._trajectory(generator(), base["trajectory"], arm.n, T)
    cfg = _trajectory(_Table(first, "trajectory"), arm.n)
    beyond = drive_reach_excursions(arm, cfg, T, 0.0005)
    assert [e.joint for e in beyond][:1] == [0] and beyond[0].kind == "torque"
    again = draws._reachable_trajectory(generator(), base["trajectory"], arm, T)
    assert again != first
    data = copy.deepcopy(base) | {"trajectory": again}
    for tc in PERIODS:
        data["simulation"] = {"timestep": min(tc, 0.001), "control_period": tc}
        parse_scenario(data)  # within the drives' reach: no ConfigError


def test_a_drawn_trajectory_out_of_a_joints_range_is_drawn_again() -> None:
    """The Panda's base with its joint 4 (range [−3.0718, −0.0698]) taken to −0.02 rad at the
    second waypoint: its quintic (the first draw of this generator) leaves the range; the redraw
    stays within it (the scenario module's check). A base wholly out of range: refused."""
    from ftcontrol.arm import load_arm
    from ftcontrol.scenario import _Table, _trajectory, joint_range_excursions

    base = draws.read_scenario_data(draws.scenarios_dir() / BASES["panda_7dof"][0])
    traj = copy.deepcopy(base["trajectory"])
    traj["waypoints"][1][3] = -0.02
    arm = load_arm("panda_7dof")
    T = float(base["duration"])
    first = draws._trajectory(np.random.default_rng(2), traj, arm.n, T)
    assert first["kind"] == "quintic"
    out = joint_range_excursions(arm, _trajectory(_Table(first, "trajectory"), arm.n), T, 0.0005)
    assert [j for j, _, _ in out] == [3]
    again = draws._reachable_trajectory(np.random.default_rng(2), traj, arm, T)
    assert again["kind"] != "quintic"
    cfg = _trajectory(_Table(copy.deepcopy(again), "trajectory"), arm.n)
    assert joint_range_excursions(arm, cfg, T, 0.0005) == []
    for w in traj["waypoints"]:
        w[3] = 0.5  # above the range at every waypoint: no draw within it
    with pytest.raises(ConfigError, match="no trajectory within the joints' ranges"):
        draws._reachable_trajectory(np.random.default_rng(0), traj, arm, T)
