"""The benchmark's truth (``ftcontrol.benchmark.oracle``) and its paired runs and score
(``runs``, ``score``): checked against physics, closed-form geometry and hand-made rows."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ftcontrol.arm import load_arm
from ftcontrol.benchmark.oracle import ToolReach, held_joints, reading_floor, visible_at
from ftcontrol.benchmark.runs import PAIR_RUNNER, reference_run, run_pair
from ftcontrol.benchmark.score import MEASURE, OUTCOMES, score, score_table
from ftcontrol.campaign import RunSpec
from ftcontrol.metrics import recovery_time
from ftcontrol.reach import reach_margin
from ftcontrol.scenario import read_scenario_data

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def twin_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Reference runs kept in a folder of the test's own."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _planar(faults: list[dict]) -> dict:
    data = read_scenario_data(ROOT / "scenarios" / "planar_2dof_nominal.toml")
    data["faults"] = faults
    data["supervisor"] = {"enabled": True}
    return data


def test_visible_at_is_the_first_strict_excess_of_the_floor_after_the_onset() -> None:
    t = np.arange(1000) * 1e-3
    y_ref = np.zeros((1000, 2))
    y = y_ref.copy()
    floor = np.array([1e-5, 2e-5])
    y[100, 0] = 1.0  # before the onset: not this fault's
    y[600:, 1] = 2e-5  # exactly the floor: the sensor's own
    assert visible_at(t, y, t, y_ref, 0.5, floor) is None
    y[700:, 1] = 2.0001e-5
    assert visible_at(t, y, t, y_ref, 0.5, floor) == pytest.approx(0.7)
    y[650, 0] = -1.1e-5  # either sign, any joint
    assert visible_at(t, y, t, y_ref, 0.5, floor) == pytest.approx(0.65)
    # a reference that ended early: compared only where both have rows
    assert visible_at(t, y, t[:640], y_ref[:640], 0.5, floor) is None


def test_the_reading_floor_is_one_encoder_count_plus_three_sigma() -> None:
    arm = load_arm("scara_3dof")
    m = arm.model
    counts = m.numeric("encoder_counts_per_rev").data  # the MJCF's data sheet
    gear = np.array([m.actuator_gear[a, 0] for a in arm.actuator_of_joint])
    count = 2 * math.pi / (counts * gear)
    sigma = [1e-6, 0.0, 3e-6]
    floor = reading_floor({"sensors": {"kind": "encoder", "noise_std": sigma}}, arm)
    np.testing.assert_allclose(floor, count + 3 * np.array(sigma), rtol=1e-12)
    ideal = reading_floor({"sensors": {"kind": "ideal", "noise_std": 0.0}}, arm)
    np.testing.assert_array_equal(ideal, 0.0)


def test_a_weak_loss_of_effectiveness_becomes_visible_when_physics_says(twin_cache: Path) -> None:
    """Until the readings differ the controller sees the same as in the twin, so the deficit
    (1 − k) τ_j acts open loop: the joint drifts by ½ (M⁻¹ e_j)_i (1 − k) τ_j t². Visible
    once the drift passes the floor (one count): t ≈ √(2 floor / ((M⁻¹)_jj (1 − k) |τ_j|)),
    up to a count of quantisation (≤ √2) and the drive's 1 ms lag."""
    base = _planar([])
    twin = reference_run(base, 0)
    t = twin["t"]
    arm = load_arm("planar_2dof")
    floor = reading_floor(base, arm)
    # a moment where joint 1's torque is large and steady, from the healthy run's truth
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    r = simulate(parse_scenario(base, "twin"))
    tau = r.tau_applied[:, 0]
    k0 = int(np.argmax(np.abs(tau[500:2500]))) + 500
    t_f = round(float(t[k0]), 3)
    d = mujoco.MjData(arm.model)
    d.qpos[:2] = r.q[k0]
    mujoco.mj_forward(arm.model, d)
    M = np.zeros((arm.model.nv, arm.model.nv))
    mujoco.mj_fullM(arm.model, d, M)
    minv = np.linalg.inv(M)[0, 0]
    target = 0.015  # s: choose k so that the drift takes about this long
    loss = 2 * floor[0] / (minv * abs(tau[k0]) * target**2)
    k = round(1.0 - loss, 6)
    predicted = math.sqrt(2 * floor[0] / (minv * (1 - k) * abs(tau[k0])))
    data = _planar([{"joint": 1, "type": "loss_of_effectiveness", "time": t_f, "effectiveness": k}])
    row = run_pair(RunSpec(0, "x", {}, data, PAIR_RUNNER))
    (f,) = json.loads(row["faults_json"])
    assert f["detectable"]
    delay = f["visible_at_s"] - t_f
    assert 0.7 * predicted <= delay <= 2.0 * predicted, (delay, predicted)


def test_a_lock_of_a_moving_joint_is_visible_at_once_and_a_bias_at_its_onset(
    twin_cache: Path,
) -> None:
    base = _planar([])
    twin = reference_run(base, 0)
    speed = np.abs(np.gradient(twin["y"][:, 1], twin["t"]))
    k0 = int(np.argmax(speed[500:2500])) + 500
    t_f = round(float(twin["t"][k0]), 3)
    lock = run_pair(RunSpec(0, "a", {}, _planar([{"joint": 2, "type": "lock", "time": t_f}]),
                            PAIR_RUNNER))  # fmt: skip
    (f,) = json.loads(lock["faults_json"])
    assert 0.0 <= f["visible_at_s"] - t_f <= 0.003  # a joint at ≥ 1 rad/s stops within 3 ms
    bias = _planar([{"joint": 1, "type": "encoder_bias", "time": 1.0, "bias": 0.001}])
    (f,) = json.loads(run_pair(RunSpec(0, "b", {}, bias, PAIR_RUNNER))["faults_json"])
    assert f["visible_at_s"] == pytest.approx(1.0)
    # the twin was computed once: read back the second time
    again = reference_run(base, 0)
    assert again["cached"] and np.array_equal(again["y"], twin["y"])


def test_tool_reach_agrees_with_the_locked_arms_closed_form_annulus() -> None:
    """A 3R arm with a joint held is a 2R arm of one virtual link: an annulus
    (``ftcontrol.reach``). Points well inside it are reached, points well outside are not."""
    arm = load_arm("scara_3dof")
    reach = ToolReach(arm, planar=True)
    l = arm.params.length
    rng = np.random.default_rng(3)
    q0 = np.array([0.3, 1.1, -0.6])
    checked = {True: 0, False: 0}
    for locked in range(3):
        held_q = q0.copy()
        for _ in range(60):
            x = rng.uniform(-l.sum(), l.sum(), 2)
            margin = reach_margin(l, locked, held_q[locked], x[0], x[1])
            if abs(margin) < 0.01:
                continue  # near the border: the tolerance decides
            ok, worst = reach.path_reach(held_q, [locked], x[None, :])
            # a point the free joints' ranges exclude is out of reach too: only claim inside
            if margin < 0:
                assert not ok and worst > 0.002
            elif ok:
                assert worst <= 0.002
            checked[ok] += 1
            assert reach.tool(held_q)[0] == pytest.approx(
                float(np.sum(l * np.cos(np.cumsum(held_q))))
            )
    assert checked[True] > 20 and checked[False] > 20


def test_held_joints_are_the_faults_that_need_holding_and_the_brakes_on_faulty_joints() -> None:
    from types import SimpleNamespace

    from ftcontrol.blocks.protocol import ACC_HELD

    r = SimpleNamespace(
        t=np.arange(100) * 0.01,
        mode=np.zeros((100, 3), dtype=np.int8),
        faults=[
            {"joint": 0, "type": "loss_of_effectiveness", "time": 0.1},
            {"joint": 2, "type": "stuck", "time": 0.2},
        ],
    )
    assert held_joints(r, 0.5) == [2]  # a weak drive still serves; a stuck one does not
    r.mode[40:, 0] = ACC_HELD
    assert held_joints(r, 0.5) == [0, 2]  # braked while truly faulty
    r.mode[40:, 1] = ACC_HELD
    assert held_joints(r, 0.5) == [0, 2]  # a brake on a healthy joint excuses nothing
    assert held_joints(r, 0.15) == []  # before the stuck fault, before the brake


def test_recovery_into_a_band_that_varies_along_the_run() -> None:
    t = np.arange(1000) * 1e-3
    err = np.full(1000, 0.5)
    err[400:600] = 3.0
    band = np.full(1000, 1.0)
    assert recovery_time(t, err, 0.3, None, band) == pytest.approx(0.3)
    band[400:600] = 4.0  # the twin's own error is large there: still inside
    assert recovery_time(t, err, 0.3, None, band) == 0.0
    assert recovery_time(t, err, 0.3) == pytest.approx(0.3)  # the fixed 1 mm band


def _row(index: int, outcome: str, faults: list[dict], **kw: object) -> dict:
    fs = [
        {"joint": 1, "time": 1.0, "correct": True, "isolated": False, "detection_delay_s": 0.01,
         "diagnosis_delay_s": 0.02, "diagnosed_type": f["type"]} | f
        for f in faults
    ]  # fmt: skip
    return {"index": index, "status": "ok" if outcome != "lost" else "diverged",
            "outcome": outcome, "faults_json": json.dumps(fs), "n_faults": len(fs),
            "in.bench.model": "planar_2dof", "false_alarms": 0} | kw  # fmt: skip


def test_every_fault_is_scored_and_a_needless_stop_costs_what_it_should() -> None:
    """Hand-made rows with a known score: a fault after a needless stop is counted and not
    accommodated; a needless stop's tracking counts as ∞, never as a missing run."""
    lock = {"type": "lock", "detectable": True, "isolated_from_visible": True}
    rows = [
        _row(0, "tracked", [lock | {"accommodated": True}], steady_rms_mm=0.5, recovered_rel=True),
        _row(
            1,
            "stopped_needlessly",
            [
                lock | {"accommodated": False},
                {
                    "type": "stuck",
                    "time": 1.5,
                    "after_safe_stop": True,
                    "accommodated": False,
                    "detectable": False,
                    "isolated_from_visible": False,
                },
            ],
        ),
        _row(2, "stopped_rightly", [lock | {"accommodated": True}]),
        _row(3, "tracked", [], steady_rms_mm=0.2),
        _row(4, "lost", [lock | {"accommodated": False, "isolated_from_visible": False}]),
    ]
    s = score(rows)
    o = s["overall"]
    assert sum(o["outcomes"].values()) == o["runs"] == 5
    assert o["outcomes"] == dict.fromkeys(OUTCOMES, 1) | {"tracked": 2, "degraded": 0}
    assert o["faults"] == 5 and o["never_detectable"] == 1
    assert o["accommodated_pct"] == pytest.approx(100 * 2 / 5)
    assert o["isolated_visible_pct"] == pytest.approx(100 * 3 / 4)
    # tracking over the faulty runs that stayed within reach: 0.5, ∞ (needless), ∞ (lost)
    assert o["steady_rms_median_mm"] == math.inf
    assert o["within_goal_pct"] == pytest.approx(100 / 3)
    assert s["by_type"]["stuck"]["faults"] == 1 and s["by_type"]["stuck"]["accommodated_pct"] == 0
    assert [d["index"] for d in s["never_detectable"]] == [1]
    assert "∞" in score_table(s)
    # the old yardstick left the fault after the stop out
    assert s["onset"]["overall"]["faults"] == 3


def test_the_quantiles_treat_an_abandoned_path_as_infinite() -> None:
    m = MEASURE["steady_rms_median_mm"]
    assert m.aggregate([[1.0], [2.0], [math.inf]]) == 2.0
    assert m.aggregate([[1.0], [math.inf]]) == math.inf
    assert m.aggregate([[1.0], [2.0]]) == 1.5
    assert m.aggregate([]) is None


def test_a_paired_row_says_its_outcome_and_its_twin(twin_cache: Path) -> None:
    data = copy.deepcopy(_planar([{"joint": 1, "type": "encoder_bias", "time": 1.0, "bias": 0.01}]))
    data["duration"] = 1.5
    row = run_pair(RunSpec(7, "z", {}, data, PAIR_RUNNER))
    assert row["status"] == "ok" and row["outcome"] in OUTCOMES
    assert row["twin_status"] == "ok" and row["twin_cached"] is False


def test_a_run_that_ended_early_still_scores_every_injected_fault() -> None:
    """A run that failed before its first step (or diverged before a fault) lists no entry
    for the faults it did not reach; the pair lists every injected one, not accommodated,
    and the score counts them (apart from the faults that never showed)."""
    from ftcontrol.benchmark.runs import pair_columns

    injected = [{"joint": 2, "type": "lock", "time": 1.2},
                {"joint": 1, "type": "stuck", "time": 0.6, "torque": 3.0}]  # fmt: skip
    row = {"index": 0, "status": "failed", "faults_json": "[]", "in.bench.model": "scara_3dof"}
    cols = pair_columns(row, None, [], injected)
    faults = json.loads(cols["faults_json"])
    assert [f["type"] for f in faults] == ["stuck", "lock"]  # in time order
    assert not any(f["reached"] or f["accommodated"] or f["detectable"] for f in faults)
    assert cols["outcome"] == "lost"
    s = score([row | cols])
    o = s["overall"]
    assert (o["faults"], o["unreached"], o["never_detectable"]) == (2, 2, 0)
    assert o["accommodated_pct"] == 0 and o["outcomes"]["lost"] == 1
