"""Faults: injection (the plant's truth), detection and isolation, reconfiguration."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import ftcontrol
from ftcontrol.blocks import protocol, reconfigure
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
    # fault, bound on the detection delay [s]: 1.5× the measured delay (in the comment), at
    # least one tick more
    ({"joint": 2, "type": "lock", "time": 0.5}, 0.003),  # 2 ms
    ({"joint": 1, "type": "lock", "time": 0.5}, 0.003),  # 2 ms
    ({"joint": 3, "type": "lock", "time": 0.5}, 0.003),  # 2 ms
    ({"joint": 1, "type": "free_swing", "time": 0.5}, 0.009),  # 6 ms
    ({"joint": 2, "type": "free_swing", "time": 1.2}, 0.012),  # 8 ms
    ({"joint": 2, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.3}, 0.020),  # 13
    ({"joint": 3, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.2}, 0.012),  # 8
    ({"joint": 2, "type": "stuck", "time": 0.5, "torque": 10.0}, 0.008),  # 5 ms
    ({"joint": 3, "type": "stuck", "time": 1.0, "torque": -4.0}, 0.012),  # 8 ms
    ({"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01}, 0.001),  # 0 ms
    ({"joint": 1, "type": "encoder_bias", "time": 0.5, "bias": -0.005}, 0.001),  # 0 ms
    ({"joint": 2, "type": "encoder_frozen", "time": 0.5}, 0.003),  # 2 ms
    ({"joint": 3, "type": "encoder_frozen", "time": 0.5}, 0.003),  # 2 ms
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
    # measured 5.8 % off: the window now opens earlier (θ 0.1 of the limit), in the L/R lag
    assert r.diagnoses[0]["parameter"] == pytest.approx(-4.0, rel=0.09)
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
    blend = ft.scenario["reference"]["blend_time"]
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


def test_a_path_out_of_reach_for_a_while_is_waited_for() -> None:
    """Joint 1 locked at 0.5 s: the path leaves the reduced arm's annulus at 0.617 s and comes
    back later; the supervisor does not stop (the reference's look-ahead sees it return), the
    arm waits at the boundary and rejoins the path (measured: 0.45 s off the path, 2.5 mm
    steady RMS over the reachable rows, the rejoin bridges included). Where the path never
    comes back: tests/test_rejoin.py."""
    r = simulate(load_scenario(SCENARIOS / "scara_lock1_ft.toml"))
    m = compute_metrics(r)["faults"]
    assert m["safe_stop"] is None and not r.events_of("safe_stop")
    t_out = _first_unreachable(r)
    assert 0.6 < t_out < 0.65
    k = int(np.searchsorted(r.t, 0.5))
    off = np.count_nonzero(~r.reachable[k:]) * r.dt
    assert m["after"]["off_path_s"] == pytest.approx(off) and 0.2 < off < 1.0
    assert m["steady"]["cartesian_rms_error_mm"] < 4.0
    assert m["false_alarms"] == 0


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
    # held one tick after the brake surely holds: ceil(brake_delay / T_c) + 1 = 11 ticks of 1 ms
    assert len(rows) and r.t[rows[0]] - dg["diagnosed_at"] == pytest.approx(0.011, abs=2e-4)
    held_at = r.q[rows[0], 1]
    after = slice(rows[0] + 5, int(np.searchsorted(r.t, 2.7)))
    assert np.max(np.abs(r.q[after, 1] - held_at)) < 1e-3  # the brake holds it
    m = compute_metrics(r)["faults"]
    # the classic controller with a free-swinging joint: 317 mm RMS (the figure)
    assert m["steady"]["cartesian_rms_error_mm"] < 2.0


def test_a_false_alarm_is_withdrawn_and_detection_stays_armed() -> None:
    """Thresholds far below the model's own error raise false alarms on a fault-free run
    (measured: `unknown` on joint 3 at 0.628 s, joint 1 at 0.783 s and 1.544 s, ...): each is
    withdrawn once the observer settles, and detection keeps running (later alarms)."""
    data = copy.deepcopy(NOMINAL)
    data["fdi"] = {"thresholds": [0.6, 0.4, 0.1]}
    data["reconfiguration"] = {"enabled": True}
    r = simulate(parse_scenario(data, "low thresholds"))
    alarms = [d for d in r.diagnoses if d["type"] == "unknown"]
    assert len(alarms) >= 3 and all(d["ended"] == "withdrawn" for d in alarms)
    # withdrawn once the observer has settled, 2.5/K_O = 50 ms after the diagnosis (a tick)
    for d in alarms:
        assert d["ended_at"] - d["diagnosed_at"] == pytest.approx(0.05, abs=1.5e-3)
    assert alarms[1]["detected_at"] > alarms[0]["ended_at"]  # not blind after a withdrawal
    assert compute_metrics(r)["faults"]["false_alarms"] >= len(alarms)


def test_a_lock_that_lets_go_is_withdrawn_and_its_drive_given_back() -> None:
    """A joint-2 lock of 0.3 s (``duration``): diagnosed, accommodated (drive given up, the
    references re-planned), then, once the joint moves, withdrawn and undone."""
    r = _run({"joint": 2, "type": "lock", "time": 0.5, "duration": 0.3}, reconfigure_=True)
    lock = r.diagnoses[0]
    assert lock["type"] == "lock" and lock["ended"] == "withdrawn"
    assert 0.8 < lock["ended_at"] < 0.9  # it moved 1 mrad soon after the release at 0.8 s
    k = int(np.searchsorted(r.t, lock["ended_at"]))
    assert r.mode[k - 2, 1] == 3 and r.mode[k + 2, 1] == 0  # held, then given back
    assert np.all(r.tau_cmd[k - 100 : k - 2, 1] == 0.0)  # given up while held
    assert np.any(r.tau_cmd[k + 2 : k + 50, 1] != 0.0)
    m = compute_metrics(r)["faults"]
    assert m["false_alarms"] == 0
    # back to the table along the path: measured 2.13 mm (8.3 mm with a joint-space blend)
    assert m["steady"]["cartesian_rms_error_mm"] < 3.2
    assert r.saturated[800:, 0].mean() == 0.0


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
    assert 0.15 < m["after"]["unreachable_fraction"] < 0.22  # measured 0.181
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
    # up to t_end (excluded: the window [t_fault, t_end)), the rows from t_end on not counted
    k_end = int(np.flatnonzero(np.isclose(t, 1.9))[0])
    err[k_end:] = 3.0
    assert recovery_time(t, err, 0.5, t_end=1.9) == pytest.approx(0.9, abs=1e-9)
    err[k_end - 1] = 3.0  # the last row before t_end is out: not recovered
    assert recovery_time(t, err, 0.5, t_end=1.9) is None
    # the window starts at the fault's row: an error out of the band exactly then counts
    err[:] = 0.5
    assert recovery_time(t, err, 0.5) == 0.0
    err[int(np.flatnonzero(np.isclose(t, 0.5))[0])] = 3.0
    assert recovery_time(t, err, 0.5) == pytest.approx(0.001, abs=1e-9)


def test_bias_is_subtracted_with_reconfiguration_on() -> None:
    """Measured 0.33 mm steady RMS with the bias subtracted; with it added instead (a sign
    error) 9 mm (issue 13's probe)."""
    r = _run({"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01}, reconfigure_=True)
    m = compute_metrics(r)["faults"]
    assert m["faults"][0]["isolated"]
    assert m["steady"]["cartesian_rms_error_mm"] < 1.0
    assert np.max(np.abs(r.q_meas[-100:, 1] - r.q[-100:, 1])) < 1e-4  # corrected reading


# -- actuator faults: naming, review, accommodation ---------------------------------------------


def _sums(x: np.ndarray, y: np.ndarray) -> tuple[float, ...]:
    return (len(x), x.sum(), (x * x).sum(), y.sum(), (x * y).sum(), (y * y).sum())


def test_the_drive_model_that_fits_names_the_fault() -> None:
    from ftcontrol.blocks.detector import classify_actuator

    rng = np.random.default_rng(3)
    theta = 1.2
    ramp = np.linspace(-20.0, 20.0, 40)  # a command that moves through zero
    noise = rng.normal(0.0, 0.05, ramp.size)
    code, k = classify_actuator(False, *_sums(ramp, 0.3 * ramp + noise), theta)
    assert code == protocol.F_LOSS_OF_EFFECTIVENESS and k == pytest.approx(0.3, abs=0.01)
    # a stuck torque does not follow the command, whichever way it goes
    code, c = classify_actuator(False, *_sums(ramp, np.full(40, 6.0) + noise), theta)
    assert code == protocol.F_STUCK and c == pytest.approx(6.0, abs=0.05)
    steady = np.full(11, -15.0) + rng.normal(0.0, 1.0, 11)
    # against the command's sign: stuck (a gain fitted through it would be negative)
    code, c = classify_actuator(False, *_sums(steady, np.full(11, 4.0) + noise[:11]), theta)
    assert code == protocol.F_STUCK and c == pytest.approx(4.0, abs=0.1)
    # a steady command and a weaker torque of its sign: the two fit alike, the milder is named
    code, k = classify_actuator(False, *_sums(steady, 0.27 * steady + noise[:11]), theta)
    assert code == protocol.F_LOSS_OF_EFFECTIVENESS and k == pytest.approx(0.27, abs=0.03)
    # almost nothing delivered over one window: free swing; over longer evidence the means say
    # nothing of it, and a gain near zero is a torque stuck near zero
    code, _ = classify_actuator(False, *_sums(steady, 0.02 * steady), theta)
    assert code == protocol.F_FREE_SWING
    code, c = classify_actuator(False, *_sums(ramp, 0.01 * ramp), theta, False)
    assert code == protocol.F_STUCK and abs(c) < 0.05
    assert classify_actuator(True, *_sums(ramp, ramp), theta)[0] == protocol.F_LOCK
    assert classify_actuator(False, *_sums(ramp, ramp + noise), theta)[0] == protocol.F_UNKNOWN


@pytest.mark.parametrize(
    "fault",
    [
        {"joint": 2, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.3},
        {"joint": 3, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.2},
        {"joint": 1, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.5},
    ],
    ids=["j2_k0.3", "j3_k0.2", "j1_k0.5"],
)
def test_a_lost_gain_is_refined_within_5_percent_and_compensated(fault: dict) -> None:
    """Measured k̂ 0.275 → 0.2997, 0.1682 → 0.2014, 0.5028 → 0.5006 (the window's, then the
    review's on the longer evidence); steady RMS 0.70, 0.88, 0.69 mm."""
    from ftcontrol.blocks import ACCOMMODATIONS

    r = _run(fault, reconfigure_=True)
    k = fault["effectiveness"]
    (d,) = r.diagnoses
    assert d["type"] == "loss_of_effectiveness" and d["ended"] is None
    assert d["final_parameter"] == pytest.approx(k, rel=0.05)
    j = fault["joint"] - 1
    assert ACCOMMODATIONS[r.mode[-1, j]] == "compensated"
    m = compute_metrics(r)["faults"]
    assert m["false_alarms"] == 0
    assert m["steady"]["cartesian_rms_error_mm"] < 1.35  # 1.5× the largest measured, 0.89 mm


def test_a_stuck_drive_is_braked_and_held() -> None:
    """Measured: diagnosed stuck at 10.56 N·m (true 10), braked, steady RMS 0.81 mm."""
    from ftcontrol.blocks import ACCOMMODATIONS

    r = _run({"joint": 2, "type": "stuck", "time": 0.5, "torque": 10.0}, reconfigure_=True)
    assert [d["type"] for d in r.diagnoses] == ["stuck"]
    modes = [ACCOMMODATIONS[c] for c in r.mode[:, 1]]
    t_held = r.t[modes.index("held")]
    # the brake holds brake_delay (10 ms) after it is commanded; the references are re-planned
    # around it the tick after (measured: 11 ms after the diagnosis; 21 ms with 20 ms, 1 with
    # 0), and the joint stays put
    assert t_held - r.diagnoses[0]["diagnosed_at"] == pytest.approx(0.011, abs=1e-9)
    k = np.searchsorted(r.t, t_held + 0.01)
    assert np.ptp(r.q[k:, 1]) < 1e-3
    # measured 0.81 mm since the thresholds are 0.1 of the limit (0.91 before): 1.5× that
    assert compute_metrics(r)["faults"]["steady"]["cartesian_rms_error_mm"] < 1.25


def test_a_stuck_drive_first_named_a_lost_gain_is_renamed_and_braked() -> None:
    """Benchmark run 209 (seed 0): joint 1 stuck at −14.2 N·m with the command of its sign;
    measured: named a lost gain at 1.022 s, renamed stuck at 1.150 s, then braked."""
    from ftcontrol.benchmark import draw_scenario
    from ftcontrol.blocks import ACCOMMODATIONS

    data, _ = draw_scenario(0, 209)
    assert data["faults"] == [{"joint": 1, "type": "stuck", "time": 0.983, "torque": -14.18}]
    r = simulate(parse_scenario(data, "bench 209"))
    first, second = r.diagnoses[:2]
    assert first["joint"] == second["joint"] == 0
    assert (first["type"], first["ended"]) == ("loss_of_effectiveness", "revised")
    assert second["type"] == "stuck" and second["revises"]
    assert second["parameter"] == pytest.approx(-14.18, rel=0.1)  # measured −15.59 (9.9 %)
    assert second["diagnosed_at"] - first["diagnosed_at"] < 0.2
    modes = [ACCOMMODATIONS[c] for c in r.mode[:, 0]]
    assert "braking" in modes and "compensated" in modes


def test_a_frozen_encoder_ends_in_a_safe_stop() -> None:
    """Measured: diagnosed 12 ms after; halt 0.223 s; at rest at 0.735 s under every brake."""
    from ftcontrol.blocks import ACCOMMODATIONS

    r = _run({"joint": 2, "type": "encoder_frozen", "time": 0.5}, reconfigure_=True)
    assert r.diagnoses[0]["type"] == "encoder_frozen" and r.diagnoses[0]["joint"] == 1
    stop = compute_metrics(r)["faults"]["safe_stop"]
    # once the halt is over every brake holds the arm: the drives' residual is not watched
    # (before, a braked arm raised false alarms: on a spatial arm the brakes carry its weight)
    assert not [e for e in r.events_of("detection") if e.t > stop["started_s"] + stop["halt_s"]]
    assert stop is not None and stop["halt_s"] < 0.34  # 1.5× the measured 0.223 s
    # at rest: the first instant after the stop began with every joint slower than 0.01 rad/s
    k0 = int(np.searchsorted(r.t, stop["started_s"] - 1e-12))
    slow = np.all(np.abs(r.qd[k0:]) < 0.01, axis=1)
    assert stop["at_rest_s"] == pytest.approx(r.t[k0 + int(np.argmax(slow))], abs=1e-9)
    assert r.events_of("safe_stop")
    assert {ACCOMMODATIONS[c] for c in r.mode[-1]} == {"safe_stop"}
    # the truth: the arm (the frozen joint too) is at rest at the end
    assert np.max(np.abs(r.qd[-50:])) < 1e-3


def _payload_run(mass_factor: float, tc: float, payload_time: float, jerk: bool) -> list:
    data = copy.deepcopy(NOMINAL)
    data["plant"] = {"payload_mass": 2.4}  # the nominal 1 kg + half the last link's 2.8 kg
    data["controller"].pop("initial_masses", None)
    data["controller"]["mass_factor"] = mass_factor
    data["simulation"] = {"timestep": min(0.001, tc), "control_period": tc}
    data["sensors"]["noise_std"] = 2e-5
    data["fdi"] = {"payload_time": payload_time}
    data["reconfiguration"] = {"enabled": True}
    if jerk:
        start = data["trajectory"]["waypoints"][0]
        data["trajectory"] = {
            "kind": "minimum_jerk",
            "start": start,
            "goal": [s + 0.8 for s in start],
            "duration": 1.2,
        }
    return simulate(parse_scenario(data, "payload")).diagnoses


@pytest.mark.parametrize(
    ("mass_factor", "tc", "jerk"),
    [(0.2, 0.0005, False), (0.5, 0.002, False), (3.0, 0.001, True), (0.3, 0.002, True)],
)
def test_no_false_alarm_with_an_unmodelled_payload(mass_factor: float, tc: float, jerk: bool):
    """The detector estimates the payload from its healthy residual (``payload_time``)."""
    assert _payload_run(mass_factor, tc, 1.0, jerk) == []


def test_without_the_payload_estimate_the_same_payload_raises_alarms() -> None:
    """The control for the test above: measured 4–7 alarms with ``payload_time = 0``."""
    assert len(_payload_run(0.5, 0.002, 0.0, False)) >= 2


def test_an_intermittent_fault_ends_and_the_plant_is_healthy_again() -> None:
    """``duration``: the truth after the end is a healthy plant; a braked joint stays held."""
    k0, k1 = 500, 550  # 0.5 s, + 50 ms, 1 ms steps
    r = _run(
        {"joint": 2, "type": "stuck", "time": 0.5, "torque": 10.0, "duration": 0.05},
        fdi__enabled=False,
    )
    np.testing.assert_allclose(r.tau_applied[k0 + 30 : k1, 1], 10.0, rtol=1e-6)
    # after it the drive follows its command again, through its L/R lag (1.6 ms / 2)
    late = slice(k1 + 15, None)
    lim = r.tau_limit[1]
    wanted = np.clip(r.tau_cmd[late, 1], -lim, lim)
    np.testing.assert_allclose(r.tau_applied[late, 1], wanted, atol=0.05 * lim)
    assert [e.t for e in r.events_of("fault_end")] == [pytest.approx(0.55)]
    r = _run({"joint": 2, "type": "lock", "time": 0.5, "duration": 0.1}, fdi__enabled=False)
    assert np.ptp(r.q[k0 + 2 : 600, 1]) < 1e-4 and np.ptp(r.q[610:800, 1]) > 0.01
    r = _run(
        {"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01, "duration": 0.1},
        fdi__enabled=False,
    )
    assert abs(r.q_meas[k0 + 5, 1] - r.q[k0 + 5, 1] - 0.01) < 1e-5
    assert abs(r.q_meas[605, 1] - r.q[605, 1]) < 1e-5
    # braked by the supervisor before it ends: the joint stays held
    r = _run(
        {"joint": 2, "type": "stuck", "time": 0.5, "torque": 10.0, "duration": 0.2},
        reconfigure_=True,
    )
    assert r.diagnoses[0]["type"] == "stuck"
    assert np.ptp(r.q[800:, 1]) < 1e-3


def test_a_fault_duration_must_be_positive() -> None:
    data = copy.deepcopy(NOMINAL)
    data["faults"] = [{"joint": 2, "type": "stuck", "time": 0.5, "torque": 1.0, "duration": 0}]
    with pytest.raises(ftcontrol.ConfigError, match=r"faults\[0\]\.duration"):
        parse_scenario(data, "test")


def test_a_bias_that_goes_away_is_followed() -> None:
    """The step test keeps watching a biased encoder: when the bias goes (a 0.5 s bias), the
    correction follows it back (measured: total 1.9e-6 rad left, steady RMS 0.59 mm; with the
    encoder no longer watched the stale correction would stay, 0.01 rad off)."""
    r = _run(
        {"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01, "duration": 0.5},
        reconfigure_=True,
    )
    (d,) = r.diagnoses
    # what is left is within the step test's reading of the two steps: 4 counts (1.9e-5 rad)
    assert d["type"] == "encoder_bias" and abs(d["final_parameter"]) < 2e-5
    assert compute_metrics(r)["faults"]["steady"]["cartesian_rms_error_mm"] < 0.9  # 1.5× 0.59


@pytest.mark.parametrize("confirm", [1, 2, 3])
def test_detection_comes_confirm_ticks_after_the_residual_crosses(confirm: int) -> None:
    """From the logged residual (ρ − baseline), independently of the detector's counters: the
    detection is at the tick where |residual| has exceeded θ for ``confirm`` ticks in a row
    (measured on a joint-2 lock: crossed at 0.501 s, detected at 0.501/0.502/0.503 s)."""
    r = _run({"joint": 2, "type": "lock", "time": 0.5}, fdi__confirm=confirm)
    over = (np.abs(r.residual[:, 1]) > r.thresholds[1]) & (r.t >= 0.5)
    run = 0
    for k in range(len(r.t)):
        run = run + 1 if over[k] else 0
        if run == confirm:
            break
    assert r.diagnoses[0]["detected_at"] == pytest.approx(r.t[k], abs=1e-9)


def test_what_an_arm_with_one_free_joint_reaches() -> None:
    """One free joint: the tool turns on a circle about that joint's axis. Points on it (within
    the margin) are reachable, points off it are not — for a 2R arm with either joint locked
    and a 3R arm with two (geometry computed here from the link lengths)."""
    from ftcontrol.blocks.reference import RF_LOCKED, RF_MASK, reachable, reference_state

    rng = np.random.default_rng(5)
    for l, locked in (([0.5, 0.3], [0]), ([0.5, 0.3], [1]), ([0.4, 0.3, 0.2], [0, 2])):
        n = len(l)
        ref_f, _ = reference_state(
            np.array(l), 1e-3, method="auto", blend_time=0.1, ik_gains=(900.0, 60.0),
            ik_damping=0.01, reach_margin=0.005,
        )  # fmt: skip
        angles = rng.uniform(-2.0, 2.0, n)
        for j in locked:
            ref_f[RF_MASK, j] = 1.0
            ref_f[RF_LOCKED, j] = angles[j]
        free = next(j for j in range(n) if j not in locked)

        lengths = np.array(l)

        def fk(q, lengths=lengths):  # the tool by forward kinematics [m]
            a = np.cumsum(q)
            return np.array([np.sum(lengths * np.cos(a)), np.sum(lengths * np.sin(a))])

        q0 = angles.copy()
        q0[free] = 0.0
        axis = (
            sum(
                l[k] * np.array([np.cos(np.sum(q0[: k + 1])), np.sin(np.sum(q0[: k + 1]))])
                for k in range(free)
            )
            if free
            else np.zeros(2)
        )
        for phi in rng.uniform(-np.pi, np.pi, 5):
            q = q0.copy()
            q[free] = phi
            on = fk(q)  # the tool with the free joint at phi: on the circle
            assert reachable(ref_f, np.r_[on, 0, 0, 0, 0])
            radial = (on - axis) / np.linalg.norm(on - axis)
            off = on + 0.02 * radial  # 20 mm off the circle, 4× the margin
            assert not reachable(ref_f, np.r_[off, 0, 0, 0, 0])
            near = on + 0.003 * radial  # within the 5 mm margin
            assert reachable(ref_f, np.r_[near, 0, 0, 0, 0])
