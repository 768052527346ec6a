"""The fault benchmark: its draws, its score, its command."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import pytest

from ftcontrol.benchmark import benchmark_runs, draw_scenario, score, score_table
from ftcontrol.errors import ConfigError
from ftcontrol.scenario import FAULT_TYPES


def test_draws_are_seeded_and_span_what_the_issue_randomises() -> None:
    assert draw_scenario(0, 17) == draw_scenario(0, 17)
    assert draw_scenario(0, 17) != draw_scenario(1, 17)
    drawn = [draw_scenario(0, i)[1] for i in range(240)]
    free = sum(d["fault_free"] for d in drawn)
    assert 30 <= free <= 70  # 20 % of 240 = 48
    kinds = Counter(t for d in drawn for t in d["fault_types"])
    assert set(kinds) == set(FAULT_TYPES)
    assert {d["trajectory"] for d in drawn} == {"quintic", "minimum_jerk", "sinusoids"}
    assert {d["control_period"] for d in drawn} == {0.0005, 0.001, 0.002}
    assert {d["model"] for d in drawn} == {"scara_3dof", "planar_2dof"}
    factors = [d["mass_factor"] for d in drawn]
    assert 0.2 <= min(factors) < 0.3 and 2.5 < max(factors) <= 3.0
    assert any(len(d["fault_types"]) == 2 for d in drawn)  # a second lock
    # the payload never exceeds the nominal one plus half the last link's mass (SCARA: 2.4 kg)
    assert max(d["payload_kg"] or 0.0 for d in drawn) <= 2.4


def _fault(kind: str, isolated: bool, correct: bool, delay: float | None) -> dict:
    return {
        "type": kind,
        "isolated": isolated,
        "correct": correct,
        "detection_delay_s": delay,
        "diagnosed_type": kind if correct else (None if delay is None else "unknown"),
    }


def test_the_score_counts_by_hand() -> None:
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
    s = score(rows)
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
    table = score_table(s, "test")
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


def test_the_command_scores_its_runs(tmp_path) -> None:
    out = tmp_path / "bench"
    cmd = [sys.executable, "-m", "ftcontrol", "benchmark", "--out", str(out), "--runs", "6"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    s = json.loads((out / "score.json").read_text())
    assert s["runs"] == 6 and s["failed"] == 0
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    faults = [f for r in rows for f in json.loads(r["faults_json"] or "[]")]
    assert len(faults) == sum(len(draw_scenario(0, i)[1]["fault_types"]) for i in range(6))
    # a fault that comes while the arm is being stopped is not scored
    assert s["overall"]["faults"] == sum(1 for f in faults if not f.get("after_safe_stop"))
    assert (out / "score.md").read_text().startswith("| fault |")


def test_a_drawn_trajectory_beyond_the_drives_is_drawn_again() -> None:
    """Run 32 of seed 0: its first draw (the same generator, the same order of draws) asks the
    SCARA's joint 1 for twice its drive's envelope; the run has another draw, one the scenario
    check accepts at every control period the benchmark draws."""
    import numpy as np

    from ftcontrol import benchmark
    from ftcontrol.arm import load_arm
    from ftcontrol.scenario import _Table, _trajectory, drive_reach_excursions, parse_scenario

    rng = np.random.default_rng([0, 32])
    model = "scara_3dof" if rng.uniform() < benchmark.BASES["scara_3dof"][1] else "planar_2dof"
    base = benchmark.read_scenario_data(benchmark.scenarios_dir() / benchmark.BASES[model][0])
    arm = load_arm(model)
    first = benchmark._trajectory(rng, base["trajectory"], arm.n, float(base["duration"]))
    cfg = _trajectory(_Table(first, "trajectory"), arm.n)
    beyond = drive_reach_excursions(arm, cfg, float(base["duration"]), 0.0005)
    assert [e.joint for e in beyond][:1] == [0] and beyond[0].kind == "torque"
    data, _ = draw_scenario(0, 32)
    assert data["trajectory"] != first
    for tc in (0.0005, 0.001, 0.002):
        data["simulation"] = {"timestep": min(tc, 0.001), "control_period": tc}
        parse_scenario(data)  # within the drives' reach: no ConfigError
