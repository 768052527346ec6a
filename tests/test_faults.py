"""Faults: injection (the plant's truth), detection and isolation, reconfiguration."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import ftcontrol
from ftcontrol.blocks import reconfigure
from ftcontrol.kinematics import forward_kinematics_batch
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario, parse_scenario
from ftcontrol.sim import simulate

SCENARIOS = Path(__file__).parents[1] / "scenarios"
NOMINAL = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())


def _run(
    fault: dict | None = None, reconfigure_: bool = False, **changes
) -> ftcontrol.result.SimResult:
    data = copy.deepcopy(NOMINAL)
    if fault is not None:
        data["faults"] = [fault]
    data["reconfiguration"] = {"enabled": reconfigure_}
    for key, value in changes.items():
        section, _, name = key.partition("__")
        data.setdefault(section, {})[name] = value
    return simulate(parse_scenario(data, "test"))


# -- injection: what the simulator does (the truth) ------------------------------------------


def test_injected_faults_act_on_the_plant_as_specified() -> None:
    t_f = 0.5
    after = slice(round(t_f / 0.001) + 2, None)
    r = _run({"joint": 1, "type": "free_swing", "time": t_f}, fdi__enabled=False)
    # the winding current decays with L/R = 1.5 ms: nothing left after 30 ms
    late = slice(round(t_f / 0.001) + 30, None)
    np.testing.assert_allclose(r.tau_applied[late, 0], 0.0, atol=1e-6)
    assert np.any(np.abs(r.tau_cmd[late, 0]) > 1.0)
    r = _run({"joint": 2, "type": "stuck", "time": t_f, "torque": 10.0}, fdi__enabled=False)
    np.testing.assert_allclose(r.tau_applied[late, 1], 10.0, rtol=1e-6)
    r = _run(
        {"joint": 3, "type": "loss_of_effectiveness", "time": t_f, "effectiveness": 0.4},
        fdi__enabled=False,
    )
    # the drive delivers 0.4 of each command through its L/R lag, which MuJoCo integrates
    # exactly: y_k = y_{k-1} + (0.4 τ_k − y_{k-1})(1 − e^{−dt/τ_e})
    k_f = round(t_f / 0.001)
    a = 1.0 - math.exp(-0.001 / (1.6e-3 / 2.0))
    y = [r.tau_applied[k_f - 1, 2]]
    for cmd in r.tau_cmd[k_f:, 2]:
        y.append(y[-1] + (0.4 * cmd - y[-1]) * a)
    assert not r.saturated[k_f:, 2].any()
    np.testing.assert_allclose(r.tau_applied[k_f:, 2], y[1:], rtol=1e-9, atol=1e-9)
    r = _run({"joint": 2, "type": "encoder_bias", "time": t_f, "bias": 0.01}, fdi__enabled=False)
    res = 2 * math.pi / (16384 * 80)
    assert np.all(np.abs(r.q_meas[after, 1] - r.q[after, 1] - 0.01) <= 0.5 * res + 1e-12)
    r = _run({"joint": 2, "type": "encoder_frozen", "time": t_f}, fdi__enabled=False)
    assert np.all(r.q_meas[after, 1] == r.q_meas[after.start, 1])
    assert np.ptp(r.q[after, 1]) > 0.01  # the joint itself keeps moving
    r = _run({"joint": 2, "type": "lock", "time": t_f}, fdi__enabled=False)
    locked = r.q[round(t_f / 0.001), 1]
    assert np.max(np.abs(r.q[after, 1] - locked)) < 1e-4  # the model README's drift goal


# -- detection and isolation: what the controller concludes ---------------------------------

CASES = [
    # fault, bound on the detection delay [s] (measured: see README)
    ({"joint": 2, "type": "lock", "time": 0.5}, 0.010),
    ({"joint": 1, "type": "lock", "time": 0.5}, 0.010),
    ({"joint": 3, "type": "lock", "time": 0.5}, 0.010),
    ({"joint": 1, "type": "free_swing", "time": 0.5}, 0.020),
    ({"joint": 2, "type": "free_swing", "time": 1.2}, 0.020),
    ({"joint": 2, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.3}, 0.040),
    ({"joint": 3, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.2}, 0.040),
    ({"joint": 2, "type": "stuck", "time": 0.5, "torque": 10.0}, 0.020),
    ({"joint": 3, "type": "stuck", "time": 1.0, "torque": -4.0}, 0.020),
    ({"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01}, 0.002),
    ({"joint": 1, "type": "encoder_bias", "time": 0.5, "bias": -0.005}, 0.002),
    ({"joint": 2, "type": "encoder_frozen", "time": 0.5}, 0.010),
    ({"joint": 3, "type": "encoder_frozen", "time": 0.5}, 0.010),
]


@pytest.mark.parametrize(
    ("fault", "bound"), CASES, ids=lambda c: str(c)[:48] if isinstance(c, dict) else ""
)
def test_detection_isolates_the_right_joint_and_type(fault: dict, bound: float) -> None:
    r = _run(fault)
    first = r.diagnoses[0] if r.diagnoses else None
    assert first is not None, "not detected"
    assert first["joint"] == fault["joint"] - 1
    assert first["type"] == fault["type"]
    assert 0.0 <= first["detected_at"] - fault["time"] <= bound
    assert first["diagnosed_at"] - first["detected_at"] <= 0.012  # the 10 ms isolation window
    # nothing before the fault
    assert all(d["detected_at"] >= fault["time"] for d in r.diagnoses)


def test_estimated_fault_parameters() -> None:
    r = _run({"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01})
    assert r.diagnoses[0]["parameter"] == pytest.approx(0.01, abs=2e-5)  # the step, ± counts
    r = _run({"joint": 3, "type": "stuck", "time": 1.0, "torque": -4.0})
    assert r.diagnoses[0]["parameter"] == pytest.approx(-4.0, rel=0.05)  # measured 1.8 % off
    r = _run({"joint": 2, "type": "lock", "time": 0.5}, reconfigure_=True)
    t_f = round(0.5 / 0.001)
    assert r.diagnoses[0]["parameter"] == pytest.approx(r.q[t_f, 1], abs=1e-4)  # locked angle


@pytest.mark.parametrize("noise", [0.0, 1e-5, 2e-5])
@pytest.mark.parametrize("scenario", ["scara_nominal", "planar_2dof_nominal"])
def test_no_false_alarm_without_a_fault(scenario: str, noise: float) -> None:
    data = tomllib.loads((SCENARIOS / f"{scenario}.toml").read_text())
    data.setdefault("sensors", {})["noise_std"] = noise
    r = simulate(parse_scenario(data, scenario))
    assert r.diagnoses == [], r.diagnoses
    assert not r.events_of("detection")


# -- reconfiguration ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lock2() -> tuple[ftcontrol.result.SimResult, ftcontrol.result.SimResult]:
    return (
        simulate(load_scenario(SCENARIOS / "scara_lock2_classic.toml")),
        simulate(load_scenario(SCENARIOS / "scara_lock2_ft.toml")),
    )


def test_fault_tolerant_beats_classic_after_a_joint2_lock(lock2) -> None:
    """Measured: 189 mm classic, 2.2 mm fault-tolerant (RMS after the fault): a factor 87."""
    classic, ft = (compute_metrics(r)["faults"] for r in lock2)
    assert ft["after"]["cartesian_rms_error_mm"] * 10 < classic["after"]["cartesian_rms_error_mm"]
    assert ft["steady"]["cartesian_rms_error_mm"] < 1.0
    assert ft["recovery_time_s"] is not None and classic["recovery_time_s"] is None
    # the paper's Fig. 15: joints 1 and 3 carry the locked joint's share
    assert ft["after"]["torque_peak_nm"][2] > ft["before"]["torque_peak_nm"][2]
    assert lock2[1].events_of("reconfiguration")
    assert not lock2[0].events_of("reconfiguration")


def test_reconfigured_references_reproduce_the_cartesian_path(lock2) -> None:
    """After the blend, FK(q_ref) is x_d to round-off: the closed form is exact."""
    ft = lock2[1]
    t_sw = ft.events_of("reconfiguration")[0].t
    blend = ft.scenario["reconfiguration"]["blend_time"]
    rows = ft.t > t_sw + blend + 0.002
    x_ref = forward_kinematics_batch(ft.link_lengths, ft.q_ref[rows])
    assert np.all(ft.reachable[rows])
    np.testing.assert_allclose(x_ref, ft.x_des[rows], atol=1e-9)
    # the locked joint's reference is its locked angle, and the joint stays there
    locked = ft.diagnoses[0]["parameter"]
    assert np.all(ft.q_ref[rows, 1] == locked)
    assert np.max(np.abs(ft.q[rows, 1] - locked)) < 1e-4


def test_the_switch_is_bumpless(lock2) -> None:
    """The new references start at the measured state: the error restarts from zero and the
    blend then moves the references smoothly onto the path (no step after the switch)."""
    ft = lock2[1]
    k = int(np.searchsorted(ft.t, ft.events_of("reconfiguration")[0].t)) + 1
    # one tick apart: at most one millisecond of motion (2.8e-3 rad nominal; measured 2.9e-3)
    np.testing.assert_allclose(ft.q_ref[k, [0, 2]], ft.q_meas[k - 1, [0, 2]], atol=5e-3)
    step = np.abs(np.diff(ft.q_ref[k : k + 80], axis=0))
    assert np.max(step[:, [0, 2]]) < 0.006  # rad per ms, against 2.8e-3 of nominal motion


@pytest.mark.parametrize("joint", [1, 3])
def test_locks_of_joints_1_and_3_through_the_jacobian(joint: int) -> None:
    classic = compute_metrics(
        simulate(load_scenario(SCENARIOS / f"scara_lock{joint}_classic.toml"))
    )
    ft_r = simulate(load_scenario(SCENARIOS / f"scara_lock{joint}_ft.toml"))
    ft = compute_metrics(ft_r)
    assert "Jacobian" in ft_r.events_of("reconfiguration")[0].message
    # the goal: at most a tenth of the classic controller's error (measured 23× and 64×)
    assert (
        ft["faults"]["after"]["cartesian_rms_error_mm"] * 10
        < (classic["faults"]["after"]["cartesian_rms_error_mm"])
    )
    assert np.all(np.isfinite(ft_r.q_ref)) and np.all(np.isfinite(ft_r.tau_cmd))


def test_jacobian_method_also_handles_joint_2() -> None:
    r = _run(
        {"joint": 2, "type": "lock", "time": 0.5},
        reconfigure_=True,
        reconfiguration__method="jacobian",
    )
    m = compute_metrics(r)["faults"]
    assert "Jacobian" in r.events_of("reconfiguration")[0].message
    # measured 1.52 mm: the CLIK references lag the path (the closed form gives 0.75 mm)
    assert m["steady"]["cartesian_rms_error_mm"] < 2.0


def test_unreachable_path_is_followed_at_the_nearest_point_and_reported() -> None:
    """With joint 1 locked the reduced arm reaches a small annulus: 18 % of the path after the
    fault is beyond it. No NaN, events and metrics say so."""
    r = simulate(load_scenario(SCENARIOS / "scara_lock1_ft.toml"))
    m = compute_metrics(r)["faults"]
    assert 0.15 < m["unreachable_fraction"] < 0.22  # measured 0.181
    assert r.events_of("unreachable")
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.q_ref))


def test_closed_form_projects_an_unreachable_target_onto_the_annulus() -> None:
    l = np.array([0.325, 0.275, 0.2])
    theta2 = 1.0
    lv = math.sqrt(l[0] ** 2 + l[1] ** 2 + 2 * l[0] * l[1] * math.cos(theta2))
    q, qd, qdd, work = np.empty(3), np.empty(3), np.empty(3), np.empty(13)
    for radius, inside in ((1.5, False), (0.05, False), (0.6, True)):
        xd = np.array([radius * 0.6, radius * 0.8, 0.3, -0.1, 0.0, 0.0])
        ok = reconfigure.closed_form_lock2(l, theta2, 1.0, 0.005, xd, q, qd, qdd, work)
        assert ok == inside and np.all(np.isfinite([*q, *qd, *qdd]))
        x = forward_kinematics_batch(l, q[None])[0]
        r_expected = min(max(radius, abs(lv - l[2]) + 0.005), lv + l[2] - 0.005)
        assert np.hypot(*x) == pytest.approx(r_expected, abs=1e-12)
        np.testing.assert_allclose(np.arctan2(x[1], x[0]), np.arctan2(0.8, 0.6), atol=1e-12)


def test_clik_converges_to_a_fixed_reachable_target() -> None:
    l = np.array([0.325, 0.275, 0.2])
    q, qd, qdd = np.array([0.2, 1.0, -0.5]), np.zeros(3), np.zeros(3)
    target = np.array([0.35, 0.45, 0, 0, 0, 0])
    work = np.empty(12)
    for _ in range(3000):
        err = reconfigure.clik_step(l, 0, q, qd, qdd, target, 900.0, 60.0, 1e-4, 1e-3, work)
    assert err < 1e-9 and q[0] == 0.2  # the locked joint did not move


def test_blend_goes_from_the_offset_to_rest() -> None:
    d0, v0, T = 0.1, -2.0, 0.05
    assert reconfigure.blend(0.0, d0, v0, T) == (d0, v0, 0.0)
    end = reconfigure.blend(T * (1 - 1e-12), d0, v0, T)
    np.testing.assert_allclose(end, 0.0, atol=1e-6)
    assert reconfigure.blend(T, d0, v0, T) == (0.0, 0.0, 0.0)
