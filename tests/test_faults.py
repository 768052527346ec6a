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
    pytest.param(
        {"joint": 2, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.3},
        0.040,
        # measured: with the residual on the nominal masses (the default since issue 9, which
        # removed most false alarms) this one is diagnosed stuck at −7.7 N·m; with
        # fdi.model = "estimates" it is a loss of effectiveness, k̂ = 0.45
        marks=pytest.mark.xfail(strict=True, reason="diagnosed stuck (see the comment)"),
    ),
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
    # recovery is the last entry into the 1 mm band: the fault-tolerant run leaves it again
    # (its post-fault error peaks above 1 mm at the path's corners), the classic never enters
    assert classic["recovery_time_s"] is None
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


def test_lock_of_joint_3_through_the_jacobian() -> None:
    classic = compute_metrics(simulate(load_scenario(SCENARIOS / "scara_lock3_classic.toml")))
    ft_r = simulate(load_scenario(SCENARIOS / "scara_lock3_ft.toml"))
    ft = compute_metrics(ft_r)
    assert "Jacobian" in ft_r.events_of("reconfiguration")[0].message
    # the goal: at most a tenth of the classic controller's error (measured 64×)
    assert (
        ft["faults"]["after"]["cartesian_rms_error_mm"] * 10
        < (classic["faults"]["after"]["cartesian_rms_error_mm"])
    )
    assert ft["faults"]["safe_stop"] is None
    assert np.all(np.isfinite(ft_r.q_ref)) and np.all(np.isfinite(ft_r.tau_cmd))


def _first_unreachable(r: ftcontrol.result.SimResult) -> float:
    return float(r.t[np.flatnonzero(~r.reachable)[0]])


def test_a_path_out_of_reach_ends_in_a_safe_stop_within_the_limits() -> None:
    """Joint 1 locked at 0.5 s: the path leaves the reduced arm's annulus at 0.617 s; the
    supervisor stops after stop_after (0.05 s) out of reach, the arm comes to rest and every
    brake then holds it (measured: at rest 0.275 s after the stop began, the drives of joints 2
    and 3 saturated 0.7 % of the halt; bounds about 1.6× and 3×)."""
    r = simulate(load_scenario(SCENARIOS / "scara_lock1_ft.toml"))
    stop = compute_metrics(r)["faults"]["safe_stop"]
    assert stop is not None and r.events_of("safe_stop")
    t_out = _first_unreachable(r)
    assert t_out < stop["started_s"] <= t_out + 0.05 + 0.002
    assert stop["at_rest_s"] is not None and stop["halt_s"] < 0.45
    assert max(stop["saturated_fraction"]) < 0.02
    a = int(np.searchsorted(r.t, stop["at_rest_s"])) + 20
    assert np.all(np.abs(r.qd[a:]) < 1e-3)  # held by the brakes, not by a drive
    assert np.all(r.tau_cmd[a:] == 0.0)  # no drive pushes against a brake


def test_a_second_lock_is_caught_and_accommodated() -> None:
    """Joint 3 locks at 0.5 s, joint 2 at 1.2 s: both diagnosed (the detector stays armed
    after the first reconfiguration); with two joints held the 3R arm is left with one, the
    path is out of reach, and the supervisor stops safely."""
    data = copy.deepcopy(NOMINAL)
    data["faults"] = [
        {"joint": 3, "type": "lock", "time": 0.5},
        {"joint": 2, "type": "lock", "time": 1.2},
    ]
    r = simulate(parse_scenario(data, "two locks"))
    got = [(d["joint"], d["type"]) for d in r.diagnoses]
    assert got == [(2, "lock"), (1, "lock")]
    assert 0.0 <= r.diagnoses[1]["detected_at"] - 1.2 <= 0.010
    held = r.mode[-1]
    assert held[1] != 0 and held[2] != 0
    k = int(np.searchsorted(r.t, r.diagnoses[1]["diagnosed_at"])) + 5
    assert not r.reachable[k:].all()  # one free joint: a circle, not the path
    assert r.events_of("safe_stop")
    assert compute_metrics(r)["faults"]["missed"] == []


def test_a_free_swinging_joint_is_braked_then_held() -> None:
    """A free swing is accommodated: the brake is commanded at the diagnosis, the plant holds
    the joint brake_delay later, and the references are re-planned around it."""
    r = _run({"joint": 2, "type": "free_swing", "time": 1.2}, reconfigure_=True)
    dg = r.diagnoses[0]
    assert dg["type"] == "free_swing"
    rows = np.flatnonzero(r.mode[:, 1] == 3)  # ACC_HELD
    assert len(rows) and r.t[rows[0]] - dg["diagnosed_at"] == pytest.approx(0.011, abs=1.5e-3)
    held_at = r.q[rows[0], 1]
    after = slice(rows[0] + 5, int(np.searchsorted(r.t, 2.7)))
    assert np.max(np.abs(r.q[after, 1] - held_at)) < 1e-3  # the brake holds it
    m = compute_metrics(r)["faults"]
    # the classic controller with a free-swinging joint: 317 mm RMS (the figure)
    assert m["steady"]["cartesian_rms_error_mm"] < 2.0


def test_a_false_alarm_is_withdrawn_and_detection_stays_armed() -> None:
    """Thresholds far below the model's own error raise false alarms on a fault-free run: a
    healthy joint diagnosed locked is given up, moves, and the diagnosis is withdrawn (its
    drive given back); detection keeps running (later alarms are raised)."""
    data = copy.deepcopy(NOMINAL)
    data["fdi"] = {"thresholds": [1.0, 0.6, 0.15]}
    data["reconfiguration"] = {"enabled": True}
    r = simulate(parse_scenario(data, "low thresholds"))
    locks = [d for d in r.diagnoses if d["type"] == "lock"]
    assert locks and locks[0]["ended"] == "withdrawn"
    j, t_w = locks[0]["joint"], locks[0]["ended_at"]
    k = int(np.searchsorted(r.t, t_w))
    assert r.mode[k - 2, j] == 3 and r.mode[k + 2, j] == 0  # held, then given back
    assert np.any(r.tau_cmd[k + 2 : k + 50, j] != 0.0)
    assert any(d["diagnosed_at"] > t_w for d in r.diagnoses)  # not blind afterwards
    assert compute_metrics(r)["faults"]["false_alarms"] >= len(locks)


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
        held = np.array([1.0, 0.0, 0.0])
        err = reconfigure.clik_step(l, held, q, qd, qdd, target, 900.0, 60.0, 1e-4, 1e-3, work)
    assert err < 1e-9 and q[0] == 0.2  # the locked joint did not move


def test_blend_goes_from_the_offset_to_rest() -> None:
    d0, v0, T = 0.1, -2.0, 0.05
    assert reconfigure.blend(0.0, d0, v0, T) == (d0, v0, 0.0)
    end = reconfigure.blend(T * (1 - 1e-12), d0, v0, T)
    np.testing.assert_allclose(end, 0.0, atol=1e-6)
    assert reconfigure.blend(T, d0, v0, T) == (0.0, 0.0, 0.0)


def test_recovery_is_the_last_entry_into_the_band() -> None:
    """An error that dips inside the band and leaves it again has not recovered then."""
    from ftcontrol.metrics import recovery_time

    t = np.arange(0.0, 2.0, 0.001)
    err = np.full(len(t), 5.0)
    err[(t > 0.6) & (t < 0.9)] = 0.5  # 0.3 s inside: the old rule called this recovered
    err[t >= 1.4] = 0.5  # for good from 1.4 s
    assert recovery_time(t, err, 0.5) == pytest.approx(0.9, abs=1e-9)
    err[-10:] = 3.0  # out again at the end: not recovered
    assert recovery_time(t, err, 0.5) is None


def test_bias_is_subtracted_with_reconfiguration_on() -> None:
    """Measured 0.33 mm steady RMS with the bias subtracted; with it added instead (a sign
    error) 9 mm (issue 13's probe)."""
    r = _run({"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01}, reconfigure_=True)
    m = compute_metrics(r)["faults"]
    assert m["faults"][0]["isolated"]
    assert m["steady"]["cartesian_rms_error_mm"] < 1.0
    assert np.max(np.abs(r.q_meas[-100:, 1] - r.q[-100:, 1])) < 1e-4  # corrected reading
