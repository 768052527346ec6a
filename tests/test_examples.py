"""The examples a researcher copies (examples/): the spatial controller, the detectors and the
supervisor plug-ins, each run from its TOML, from the Python API (the block built here) and
in a campaign, on what they are meant to do.

Bounds are about 1.5× the values measured when this file was added (stated with each); the
runs are the example scenarios (examples/*.toml) or the bundled ones with a block swapped.
"""

from __future__ import annotations

import functools
import math
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

from ftcontrol.blocks import ACC_BRAKING, ACC_HELD, ACC_NONE, ACC_SAFE_STOP
from ftcontrol.blocks.diagram import trampoline
from ftcontrol.campaign import load_campaign, run_one
from ftcontrol.dynamics import PinocchioDynamics
from ftcontrol.result import SimResult
from ftcontrol.scenario import load_scenario, merge, parse_scenario, read_scenario_data
from ftcontrol.sim import ClosedLoop, prepare, run, simulate

ROOT = Path(__file__).parents[1]
EXAMPLES = ROOT / "examples"
SCENARIOS = ROOT / "scenarios"
sys.path.insert(0, str(ROOT))  # the examples package, as `ftcontrol run` finds it from the root

from examples.detectors import TrackingDetector  # noqa: E402
from examples.spatial import Passivity  # noqa: E402
from examples.supervisors import BrakeHold  # noqa: E402

#: examples/panda_passivity.toml's gains
PANDA_GAINS = {"lambda": 40.0, "kd": [150.0, 150.0, 80.0, 80.0, 15.0, 15.0, 8.0]}
TRACKING = "examples.detectors:TrackingDetector"


def _path(name: str) -> Path:
    return EXAMPLES / f"{name}.toml" if (EXAMPLES / f"{name}.toml").exists() else SCENARIOS / name


def _scenario(name: str, **over: Any):
    """An example scenario (or a bundled one, ``name`` with .toml), with ``over`` merged on
    top as its file's tables would be."""
    path = _path(name)
    return parse_scenario(merge(read_scenario_data(path), over), str(path))


@functools.cache
def _result(name: str) -> SimResult:
    """An example scenario run from its file, once per session."""
    return simulate(load_scenario(_path(name)))


def _rms_mm(r: SimResult, after: float = 0.0) -> float:
    k = r.t >= after
    return 1e3 * float(np.sqrt(np.mean(np.sum((r.x[k] - r.x_des[k]) ** 2, axis=1))))


def _found(r: SimResult) -> list[tuple[int, str]]:
    return [(d["joint"], d["type"]) for d in r.diagnoses]


def _row(r: SimResult, t: float) -> int:
    return int(np.searchsorted(r.t, t - 1e-9))


# -- every example scenario ---------------------------------------------------------------------

SCENARIO_FILES = sorted(
    p.stem for p in EXAMPLES.glob("*.toml") if "base" not in read_scenario_data(p)
)  # a campaign file has a base; a scenario has not


@pytest.mark.parametrize("name", SCENARIO_FILES)
def test_every_example_scenario_runs_from_its_file(name: str) -> None:
    """Catches an example left behind by a change of the protocol or of the schema (a key
    renamed, a hook's shape changed): each file loads, builds and runs to the end, natively
    unless its plug-in is plain Python."""
    loop = prepare(load_scenario(_path(name)))
    assert loop.native == (name != "scara_python_pd")
    assert _result(name).complete


# -- the spatial controller -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "measured_mm"),
    [("panda_passivity", 0.165), ("ur5e_passivity", 0.060)],  # the adaptive law: 0.367, 0.262
)
def test_the_passivity_law_tracks_a_spatial_arm_with_gravity(name: str, measured_mm: float) -> None:
    """Catches a wrong model term (gravity left out: the arm sags by centimetres), a gain
    mix-up or a lost sign: the nominal sweep is tracked to 1.5× the RMS measured, without
    saturating a drive and without the bundled detector's false alarm."""
    assert prepare(load_scenario(_path(name))).native
    r = _result(name)
    assert _rms_mm(r) < 1.5 * measured_mm
    assert not r.saturated.any()
    assert r.diagnoses == []


def test_the_passivity_law_from_the_python_api_is_its_scenarios_run() -> None:
    """Catches a parameter filled otherwise from the Python API than from the file (one Λ for
    all joints given as a number): the block built here gives the file's run bit for bit."""
    sc = load_scenario(SCENARIOS / "panda_nominal.toml")  # the bundled adaptive law's file
    loop = prepare(sc, controller=lambda nominal: Passivity(nominal, PANDA_GAINS))
    assert loop.native
    r = run(loop)
    ref = _result("panda_passivity")
    for field in ("q", "tau_cmd", "residual"):
        np.testing.assert_array_equal(getattr(r, field), getattr(ref, field))


def _law_written_out(
    model: mujoco.MjModel, q, v, q_ref, qd_ref, qdd_ref, lam, kd, known: bool
) -> np.ndarray:
    """τ = M q̈_r + C q̇_r + G + B q̇_r + F_c sign(q̇_r) + K_d s, with M, C (Christoffel), G
    from Pinocchio (built from MuJoCo's compiled model) and B, F_c, the armature from the
    model's dof fields: nothing of ftcontrol's serial chain."""
    assert not model.actuator_damping.any() and not model.actuator_armature.any()
    pin = PinocchioDynamics.from_mujoco(model)
    qr = qd_ref + lam * (q_ref - q)
    qrd = qdd_ref + lam * (qd_ref - v)
    tau = pin.mass_matrix(q) @ qrd + pin.coriolis_matrix(q, v) @ qr + pin.gravity(q)
    if known:
        tau += model.dof_damping * qr + model.dof_frictionloss * np.sign(qr)
    return tau + kd * (qr - v)


@pytest.mark.parametrize("known_drive", [True, False])
@pytest.mark.parametrize("scenario", ["panda_nominal.toml", "ur5e_nominal.toml",
                                      "scara_nominal.toml"])  # fmt: skip
def test_the_passivity_torque_is_the_law_written_out(scenario: str, known_drive: bool) -> None:
    """Catches an error in the law itself (C q̇_r in place of C q̇, the armature or a friction
    term missing or counted twice, Λ applied to the wrong joint): its compiled hook, called at
    a random state with random per-joint gains, gives Pinocchio's M, C, G in the law to 1e-9."""
    rng = np.random.default_rng(7)
    sc = load_scenario(SCENARIOS / scenario)
    n = sc.initial_offset.shape[0]
    lam, kd = rng.uniform(5.0, 50.0, n), rng.uniform(1.0, 100.0, n)
    params = {"lambda": lam, "kd": kd, "known_drive": known_drive}
    loop: ClosedLoop = prepare(sc, controller=lambda nominal: Passivity(nominal, params))
    d = loop.diagram
    call = next(c for c in d.calls if c.role == "controller" and c.hook == "compute")
    part = d.parts["controller"]
    lo, hi = loop.model.jnt_range[:n].T
    state = {
        "q": rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5)),
        "v": rng.uniform(-1.5, 1.5, n),
        "q_ref": rng.uniform(-2.5, 2.5, n),
        "qd_ref": rng.uniform(-1.5, 1.5, n),
        "qdd_ref": rng.uniform(-5.0, 5.0, n),
    }
    for name, value in state.items():
        call.inp[0][name] = value
    trampoline(call.fn)(d.clock, call.inp, part.state, part.params, part.out)
    tau = part.out[0]["tau"]
    want = _law_written_out(loop.nominal.model, *state.values(), lam, kd, known_drive)
    np.testing.assert_allclose(tau, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))


@njit
def _nothing(clock, inp, state, params, out) -> None:
    pass


def _allocations(fn: Any, args: tuple, calls: int = 100) -> int:
    """Numba's allocations in ``calls`` calls of ``fn(*args)`` (after one to compile)."""
    fn(*args)
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        for _ in range(calls):
            fn(*args)
        return rtsys.get_allocation_stats().alloc - before
    finally:
        _nrt_python.memsys_disable_stats()


def test_the_passivity_tick_allocates_nothing() -> None:
    """Catches scratch allocated at every tick (serial.slotine_li allocates its workspace at
    each call): the hook allocates no more than a hook that does nothing, on the same records
    (their boxing is the harness's, 5 a call measured)."""
    loop = prepare(
        load_scenario(SCENARIOS / "panda_nominal.toml"),
        controller=lambda nominal: Passivity(nominal, PANDA_GAINS),
    )
    d = loop.diagram
    call = next(c for c in d.calls if c.role == "controller" and c.hook == "compute")
    part = d.parts["controller"]
    args = (d.clock, call.inp, part.state, part.params, part.out)
    assert _allocations(trampoline(call.fn), args) == _allocations(trampoline(_nothing), args)


@pytest.mark.parametrize(
    ("name", "joint", "measured_mm"),
    [("panda_lock6_passivity", 5, 0.205), ("ur5e_lock2_passivity", 1, 0.081)],
)
def test_the_passivity_law_keeps_tracking_around_a_locked_joint(
    name: str, joint: int, measured_mm: float
) -> None:
    """Catches a law that cannot follow the re-planned reference (or that the detector mistakes
    for a fault): the lock is diagnosed on its joint (measured 12 ms after it, both arms) and
    the tool is back on the path from 0.5 s after it (RMS from 2.0 s, 1.5× measured)."""
    r = _result(name)
    assert _found(r) == [(joint, "lock")]
    assert 1.5 < r.diagnoses[0]["diagnosed_at"] < 1.518
    assert _rms_mm(r, after=2.0) < 1.5 * measured_mm


# -- the tracking-error detector ---------------------------------------------------------------


def test_the_tracking_detector_diagnoses_the_locked_joint() -> None:
    """Catches a wrong joint index, a wrong fault code or parameter, or a residual that is not
    the tracking error: the paper's joint-2 lock (0-based 1) is diagnosed a lock at the angle
    it stopped at, 30 ms after the fault (measured: the slow joint's error takes that long to
    pass θ = 10 mrad), the bundled supervisor reconfigures and the tool is back on the path
    (0.744 mm RMS from 1 s, measured)."""
    r = _result("scara_lock2_tracking_detector")
    assert _found(r) == [(1, "lock")]
    dg = r.diagnoses[0]
    assert 0.5 < dg["diagnosed_at"] < 0.545
    assert dg["parameter"] == pytest.approx(r.q_meas[_row(r, dg["diagnosed_at"]), 1], abs=1e-3)
    assert r.residual_unit == "rad"
    np.testing.assert_array_equal(r.thresholds, [0.01, 0.01, 0.01])
    before = r.t < 0.5  # its statistic is |q_d − q|, up to the logging of one tick
    np.testing.assert_allclose(r.residual[before], np.abs(r.q_ref - r.q_meas)[before], atol=2e-4)
    assert any(e.kind == "reconfiguration" for e in r.events)
    assert _rms_mm(r, after=1.0) < 1.5 * 0.744


@pytest.mark.parametrize(
    ("name", "over"),
    [
        ("scara_nominal.toml", {"fdi": {"kind": TRACKING}}),  # 4.9 mrad still, θ 10 mrad
        ("panda_passivity", {"fdi": {"kind": TRACKING, "theta": 0.002}}),  # 0.22 mrad, θ 2
        ("panda_nominal.toml", {"fdi": {"kind": TRACKING, "theta": 0.005}}),  # 2.3 mrad, θ 5
    ],
)
def test_the_tracking_detector_raises_no_false_alarm(name: str, over: dict) -> None:
    """Catches a test that fires on a healthy arm (a joint passing a waypoint is slow while it
    still lags): no diagnosis on the nominal runs, θ about twice the largest error measured
    while a joint is slower than ``still``."""
    r = simulate(_scenario(name, **over))
    assert r.diagnoses == []


def test_the_tracking_detector_from_the_python_api() -> None:
    """Catches thresholds not built from one number (the Python API's), or the block reading
    its parameters from the scenario rather than its own: built here on the bundled lock
    scenario, it diagnoses as from its file, at the same step."""
    sc = load_scenario(SCENARIOS / "scara_lock2_ft.toml")
    loop = prepare(sc, detector=lambda nominal: TrackingDetector(nominal, {"theta": 0.01}))
    assert loop.native
    r = run(loop)
    assert r.diagnoses == _result("scara_lock2_tracking_detector").diagnoses


def test_the_tracking_detector_withdraws_a_lock_that_clears() -> None:
    """Catches a withdrawal that does not reach the supervisor: the lock ends at 0.8 s, the
    joint (its drive given up) is moved by the others, its diagnosis is withdrawn (measured
    5 ms later) and the supervisor gives its drive back."""
    faults = [{"joint": 2, "type": "lock", "time": 0.5, "duration": 0.3}]
    r = simulate(_scenario("scara_lock2_tracking_detector", faults=faults))
    assert _found(r) == [(1, "lock")]
    dg = r.diagnoses[0]
    assert dg["ended"] == "withdrawn" and 0.8 < dg["ended_at"] < 0.8075
    assert r.mode[_row(r, 0.7), 1] == ACC_HELD
    assert r.mode[-1, 1] == ACC_NONE


# -- the brake-and-hold supervisor --------------------------------------------------------------


def _modes(r: SimResult, j: int) -> list[tuple[float, int]]:
    """Joint j's supervisor modes, each with the time it began [s]."""
    m = r.mode[:, j]
    starts = [0, *(np.flatnonzero(np.diff(m) != 0) + 1)]
    return [(float(r.t[a]), int(m[a])) for a in starts]


def test_the_brake_supervisor_brakes_then_holds_the_locked_joint() -> None:
    """Catches a hold before the brake holds, or a brake on the wrong joint: from its file, the
    lock diagnosed at 0.512 s is braked at once and held 11 ticks later (brake_delay 10 ms and
    one tick); the other joints are left alone and the tool is back on the path (0.78 mm RMS
    from 1 s, measured)."""
    loop = prepare(load_scenario(_path("scara_lock2_brake_supervisor")))
    assert loop.native and isinstance(loop.supervisor, BrakeHold)
    r = _result("scara_lock2_brake_supervisor")
    assert _found(r) == [(1, "lock")]
    t = r.diagnoses[0]["diagnosed_at"]
    ticks = math.ceil(loop.nominal.brake_delay / loop.nominal.control_period) + 1
    dt = loop.nominal.control_period
    modes = _modes(r, 1)
    assert [m for _, m in modes] == [ACC_NONE, ACC_BRAKING, ACC_HELD]
    assert modes[1][0] == pytest.approx(t) and modes[2][0] == pytest.approx(t + ticks * dt)
    assert not r.mode[:, [0, 2]].any()
    # its drive given up: the current decays with the drive's L/R (0.23 mN·m left at 10 ms)
    assert np.abs(r.tau_applied[_row(r, t + 0.01) :, 1]).max() < 1e-3
    assert _rms_mm(r, after=1.0) < 1.5 * 0.78


def test_the_brake_supervisor_from_the_python_api_is_its_scenarios_run() -> None:
    sc = load_scenario(SCENARIOS / "scara_lock2_ft.toml")
    params = {"max_held": 2, "stop_time": 0.3}
    r = run(prepare(sc, supervisor=lambda nominal: BrakeHold(nominal, params)))
    ref = _result("scara_lock2_brake_supervisor")
    for field in ("q", "tau_cmd", "mode"):
        np.testing.assert_array_equal(getattr(r, field), getattr(ref, field))


def test_the_brake_engages_on_a_free_swinging_joint() -> None:
    """Catches a brake commanded but not engaged, or not commanded for a free swing: joint 2's
    actuator is lost at 0.5 s; diagnosed (measured 20 ms later), braked and held, the joint
    stands still (measured 5e-6 rad of motion after 0.6 s), where without a supervisor it
    swings by tenths of a radian."""
    faults = [{"joint": 2, "type": "free_swing", "time": 0.5}]
    sc = _scenario("scara_lock2_ft.toml", faults=faults)
    r = run(prepare(sc, supervisor=lambda nominal: BrakeHold(nominal, {})))
    assert _found(r) == [(1, "free_swing")]
    assert [m for _, m in _modes(r, 1)] == [ACC_NONE, ACC_BRAKING, ACC_HELD]
    later = r.t >= 0.6
    assert np.ptp(r.q[later, 1]) < 1e-4 and np.abs(r.qd[later, 1]).max() < 1e-3
    free = simulate(_scenario("scara_lock2_ft.toml", faults=faults, supervisor={"enabled": False}))
    assert np.ptp(free.q[later, 1]) > 0.05


def test_the_brake_supervisor_stops_the_arm_when_two_joints_are_held() -> None:
    """Catches a miscount of the held joints: a free swing of joint 2, then a lock of joint 3
    at 1.2 s: once both are held (measured 1.223 s) the arm is brought to rest (its halt
    0.3 s), then every brake holds it."""
    faults = [
        {"joint": 2, "type": "free_swing", "time": 0.5},
        {"joint": 3, "type": "lock", "time": 1.2},
    ]
    r = simulate(_scenario("scara_lock2_brake_supervisor", faults=faults))
    assert _found(r) == [(1, "free_swing"), (2, "lock")]
    stop = np.flatnonzero(np.all(r.mode == ACC_SAFE_STOP, axis=1))
    assert len(stop) and 1.2 < r.t[stop[0]] < 1.235
    assert (r.mode[stop[0] :] == ACC_SAFE_STOP).all()
    at_rest = r.t >= r.t[stop[0]] + 0.35
    assert np.abs(r.qd[at_rest]).max() < 1e-3


def test_the_brake_supervisor_ignores_encoder_faults() -> None:
    """Catches a brake on a sensor fault: the bundled detector diagnoses joint 3's encoder
    bias; nothing is braked, every joint stays driven."""
    faults = [{"joint": 3, "type": "encoder_bias", "bias": 0.01, "time": 0.5}]
    r = simulate(_scenario("scara_lock2_brake_supervisor", faults=faults))
    assert _found(r) == [(2, "encoder_bias")]
    assert not r.mode.any()
    assert np.abs(r.tau_applied[r.t > 0.6, 2]).max() > 0.1


# -- in campaigns -------------------------------------------------------------------------------


def test_the_spatial_plugins_run_in_a_campaign_beside_the_bundled_blocks() -> None:
    """Catches a plug-in's parameters lost between the campaign's [blocks] table and the run:
    the four pairs of controller and detector meet the same locks; on joint 6 each diagnoses
    it right (measured 11.5 ms the momentum detector, 9.5-10.5 ms the tracking one) and raises
    no false alarm."""
    c = load_campaign(EXAMPLES / "spatial_plugins_vs_bundled.toml")
    kinds = {(r.values["controller_kind"], r.values["detector_kind"]) for r in c.runs}
    assert len(kinds) == 4 and len(c.runs) == 24
    first = c.runs[0].values["fault_time"]
    picked = [r for r in c.runs if r.values["fault_joint"] == 6 and r.values["fault_time"] == first]
    assert len(picked) == 4
    rows = [run_one(r) for r in picked]
    assert {r["status"] for r in rows} == {"ok"}, [r["error"] for r in rows]
    for spec, row in zip(picked, rows, strict=True):
        assert row["diagnosed_type"] == "lock" and row["diagnosis_correct"]
        assert row["false_alarms"] == 0
        assert row["diagnosis_delay_s"] < 0.018
        if "Passivity" in spec.values["controller_kind"]:
            assert spec.scenario["controller"]["lambda"] == 40.0
        if spec.values["detector_kind"] == TRACKING:
            assert spec.scenario["fdi"]["theta"] == 0.005


def test_the_brake_supervisor_runs_in_a_campaign() -> None:
    """Catches the supervisor's table lost in a campaign's runs: a lock and a free swing of
    joint 2, each diagnosed right, braked and held."""
    c = load_campaign(EXAMPLES / "brake_supervisor_faults.toml")
    assert len(c.runs) == 6
    picked = [r for r in c.runs if r.values["fault_joint"] == 2]
    assert {r.scenario["supervisor"]["kind"] for r in picked} == {"examples.supervisors:BrakeHold"}
    rows = [run_one(r) for r in picked]
    assert {r["status"] for r in rows} == {"ok"}, [r["error"] for r in rows]
    assert [r["diagnosed_type"] for r in rows] == [r.values["fault_type"] for r in picked]
    assert all(r["diagnosis_correct"] and r["false_alarms"] == 0 for r in rows)
    assert all(r["steady_cartesian_rms_error_mm"] < 1.5 * 0.86 for r in rows)  # 0.78, 0.86
