"""The run metrics against values computed here from the result's own series."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario
from ftcontrol.sim import simulate

SCENARIOS = Path(__file__).parents[1] / "scenarios"


@pytest.fixture(scope="module")
def nominal():
    r = simulate(load_scenario(SCENARIOS / "scara_nominal.toml"))
    return r, compute_metrics(r)


def test_tracking_over_the_run_and_its_last_fifth(nominal) -> None:
    r, m = nominal
    err = 1e3 * np.hypot(*(r.x - r.x_des).T)  # [mm]
    assert m["tracking"]["cartesian_rms_error_mm"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert m["tracking"]["cartesian_max_error_mm"] == pytest.approx(err.max())
    duration = r.t[-1] + (r.t[1] - r.t[0])
    last = r.t >= 0.8 * duration - 1e-12  # the last 20 % of the run's time
    fw = m["final_window"]
    assert fw["from_s"] == pytest.approx(0.8 * duration, abs=1e-9)
    assert fw["cartesian_rms_error_mm"] == pytest.approx(np.sqrt(np.mean(err[last] ** 2)))
    # and it differs from the whole run's on this scenario (joint 1 saturates early)
    assert fw["cartesian_rms_error_mm"] < 0.5 * m["tracking"]["cartesian_rms_error_mm"]
    joint_rms = np.sqrt(np.mean((r.q_des - r.q)[last] ** 2, axis=0))
    np.testing.assert_allclose(fw["joint_rms_error_rad"], joint_rms, rtol=1e-12)


def test_torque_and_saturation_figures(nominal) -> None:
    r, m = nominal
    tq = m["torques"]
    np.testing.assert_allclose(tq["saturated_fraction"], r.saturated.mean(axis=0), rtol=1e-12)
    # the README's figure: joint 1 saturated 6.1 % of the 3 s, the others never
    assert tq["saturated_fraction"][0] == pytest.approx(0.061, abs=0.002)
    assert tq["saturated_fraction"][1:] == [0.0, 0.0]
    # saturated means the applied torque at the drive's limit
    at_limit = np.abs(r.tau_applied) >= r.tau_limit * (1 - 1e-6)
    assert np.array_equal(r.saturated[:, 0] & ~at_limit[:, 0], np.zeros(len(r.t), bool))


def test_peak_over_limit_against_the_drives() -> None:
    """Peak applied torque over the drive's limit; with no limit (saturation off) it is 0."""
    import copy
    import tomllib

    from ftcontrol.scenario import parse_scenario

    data = tomllib.loads((SCENARIOS / "planar_2dof_nominal.toml").read_text())
    r = simulate(parse_scenario(data, "limited"))
    tq = compute_metrics(r)["torques"]
    peak = np.max(np.abs(r.tau_applied), axis=0)
    np.testing.assert_allclose(tq["torque_peak_nm"], peak)
    np.testing.assert_allclose(tq["torque_peak_over_limit"], peak / r.tau_limit)
    free = copy.deepcopy(data)
    free["drives"] = {"saturation": False}
    r = simulate(parse_scenario(free, "unlimited"))
    assert np.all(np.isinf(r.tau_limit))
    assert compute_metrics(r)["torques"]["torque_peak_over_limit"] == [0.0] * r.n


def test_the_parameters_start_where_the_scenario_puts_them(nominal) -> None:
    """scara_nominal starts from half the true masses (mass_factor = 0.5)."""
    r, m = nominal
    par = m["parameters"]
    np.testing.assert_allclose(par["initial_kg"], 0.5 * np.asarray(par["true_kg"]), rtol=1e-12)
    np.testing.assert_allclose(par["final_kg"], r.phi_hat[-1], rtol=1e-12)
    np.testing.assert_allclose(
        par["final_relative_error"], (r.phi_hat[-1] - r.phi_true) / r.phi_true, rtol=1e-12
    )


def test_before_and_after_split_at_the_fault_instant() -> None:
    """The paper's joint-2 lock at 0.5 s: "after" is every row from t = 0.5 s on, "before"
    every row before it (computed here from x and x_des)."""
    r = simulate(load_scenario(SCENARIOS / "scara_lock2_ft.toml"))
    f = compute_metrics(r)["faults"]
    err = 1e3 * np.hypot(*(r.x - r.x_des).T)
    after = r.t >= 0.5 - 1e-12
    assert f["first_fault_s"] == 0.5
    assert f["after"]["cartesian_rms_error_mm"] == pytest.approx(np.sqrt(np.mean(err[after] ** 2)))
    assert f["before"]["cartesian_max_error_mm"] == pytest.approx(err[~after].max())
    peak = np.max(np.abs(r.tau_applied[after]), axis=0)
    np.testing.assert_allclose(f["after"]["torque_peak_nm"], peak)


def test_an_alarm_on_a_healthy_joint_after_another_joints_fault_is_false() -> None:
    """A lock on joint 2 (0-based 1), then an `unknown` on joint 1 that has no fault: the
    latter is a false alarm though a fault came before it; the lock's diagnosis is not."""
    import dataclasses

    from ftcontrol.result import Event, synthetic_result
    from tests.conftest import with_lock

    r = with_lock(synthetic_result(n=3), 1, 0.4)
    alarm = Event(0.7, "detection", "joint1: residual beyond threshold", joint=0)
    r = dataclasses.replace(
        r,
        events=sorted([*r.events, alarm], key=lambda e: e.t),
        diagnoses=[
            *r.diagnoses,
            {
                "joint": 0,
                "detected_at": 0.7,
                "diagnosed_at": 0.71,
                "type": "unknown",
                "parameter": 0.0,
            },
        ],
    )
    m = compute_metrics(r)["faults"]
    by_joint = {d["joint"]: d for d in m["diagnoses"]}
    assert by_joint[0]["false_alarm"] is True
    assert by_joint[1]["false_alarm"] is False
    assert m["false_alarms"] == 1


def test_a_revised_diagnosis_is_judged_against_the_joints_fault() -> None:
    """A stuck drive first named a lost gain, then revised to stuck: the first is wrong, the
    revision right, and neither is a false alarm (the joint has a fault)."""
    import dataclasses

    from ftcontrol.result import synthetic_result

    r = synthetic_result(n=3)
    r = dataclasses.replace(
        r,
        faults=[{"joint": 1, "type": "stuck", "time": 0.4, "value": 5.0}],
        diagnoses=[
            {
                "joint": 1,
                "detected_at": 0.41,
                "diagnosed_at": 0.42,
                "type": "loss_of_effectiveness",
                "parameter": 0.5,
                "revises": False,
                "ended": "revised",
                "ended_at": 0.6,
            },
            {
                "joint": 1,
                "detected_at": 0.41,
                "diagnosed_at": 0.6,
                "type": "stuck",
                "parameter": 5.0,
                "revises": True,
            },
        ],
    )
    m = compute_metrics(r)["faults"]
    first, revised = m["diagnoses"]
    assert first["correct"] is False and revised["correct"] is True
    assert not first["false_alarm"] and not revised["false_alarm"]
    assert m["false_alarms"] == 0


def _revised(first_type: str, second_type: str, revised_at: float, fault: str = "stuck"):
    """A synthetic run: a fault on joint 2 (0-based 1) at 0.4 s, diagnosed at 0.42 s as
    ``first_type``, revised to ``second_type`` at ``revised_at`` [s]."""
    import dataclasses

    from ftcontrol.result import synthetic_result

    return dataclasses.replace(
        synthetic_result(n=3),
        faults=[{"joint": 1, "type": fault, "time": 0.4, "value": 5.0}],
        diagnoses=[
            {"joint": 1, "detected_at": 0.41, "diagnosed_at": 0.42, "type": first_type,
             "parameter": 0.0, "revises": False, "ended": "revised", "ended_at": revised_at},
            {"joint": 1, "detected_at": 0.41, "diagnosed_at": revised_at, "type": second_type,
             "parameter": 5.0, "revises": True, "ended": None, "ended_at": None},
        ],
    )  # fmt: skip


@pytest.mark.parametrize(
    ("first", "second", "at", "isolated", "first_right"),
    [
        ("free_swing", "stuck", 0.43, True, False),  # revised right within 50 ms: isolated
        ("free_swing", "stuck", 0.46, False, False),  # revised right 60 ms after the onset
        ("stuck", "free_swing", 0.43, False, True),  # right first, renamed wrong in time
        ("stuck", "free_swing", 0.48, True, True),  # right first, renamed wrong only later
    ],
)
def test_isolation_is_the_diagnosis_in_force_at_the_deadline(
    first: str, second: str, at: float, isolated: bool, first_right: bool
) -> None:
    """A fault is isolated when the diagnosis of its joint in force 50 ms after its onset
    names its type; ``isolated_first`` keeps the older rule (the first diagnosis, in time);
    ``isolation_delay_s`` is the time to the first diagnosis of the right type."""
    from ftcontrol.metrics import standing_type

    r = _revised(first, second, at)
    (f,) = compute_metrics(r)["faults"]["faults"]
    assert f["isolated"] is isolated
    assert f["isolated_first"] is first_right
    assert f["isolation_delay_s"] == pytest.approx(0.02 if first_right else at - 0.4)
    assert standing_type(r.diagnoses, 1, 0.4, 0.425) == first
    assert standing_type(r.diagnoses, 1, 0.4, 0.415) is None  # detected, not yet named
    assert standing_type(r.diagnoses, 1, 0.5, 0.6) is None  # detected before 0.5 s
    assert standing_type(r.diagnoses, 0, 0.4, 0.6) is None  # another joint


def test_tracking_over_a_single_row() -> None:
    from ftcontrol.metrics import tracking_metrics
    from ftcontrol.result import synthetic_result

    r = synthetic_result(n=2)
    one = tracking_metrics(r, slice(5, 6))
    e = float(np.linalg.norm(r.x[5] - r.x_des[5])) * 1e3
    assert one["cartesian_rms_error_mm"] == pytest.approx(e)
    assert tracking_metrics(r, slice(5, 5)) == {}
