"""What a desired trajectory asks of the drives (:mod:`ftcontrol.demand`), and the scenario
check built on it: refused beyond the drives' reach unless ``[simulation]
beyond_drive_limits = "allow"`` (then marked); a physics step too coarse for the drives'
current lag refused. Truth: MuJoCo's forward dynamics (the inverse's own inverse), the drive
model's envelope (:class:`~ftcontrol.drives.DriveParams`, tested against MuJoCo's motor in
tests/test_drives.py), and its closed-form corners (stall torque, no-load speed)."""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np
import pytest

import ftcontrol
from ftcontrol.demand import DEMAND_LIMIT, available_torque, required_torque
from ftcontrol.drives import DriveParams
from ftcontrol.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).parents[1]
SCENARIOS = ROOT / "scenarios"


def test_the_required_torque_gives_back_the_motion_in_forward_dynamics(any_arm) -> None:
    """τ = inverse(q, q̇, q̈); MuJoCo's forward dynamics with τ applied (contacts and
    constraints off, as the inverse has them) gives back q̈ at seeded random states."""
    arm = any_arm
    rng = np.random.default_rng(11)
    n = arm.n
    q = rng.uniform(-1.0, 1.0, (5, n))
    qd = rng.uniform(-2.0, 2.0, (5, n))
    qdd = rng.uniform(-5.0, 5.0, (5, n))
    tau = required_torque(arm, q, qd, qdd)
    m = copy.deepcopy(arm.model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(m)
    for i in range(5):
        d.qpos[:n], d.qvel[:n] = q[i], qd[i]
        d.qfrc_applied[:n] = tau[i]
        mujoco.mj_forward(m, d)
        # round-off only (MuJoCo solves with its factorised M): measured 4e-14 relative on the
        # bundled arms; 1e-8 is room for an ill-conditioned M, far below a wrong torque's error
        np.testing.assert_allclose(d.qacc[:n], qdd[i], rtol=1e-8, atol=1e-8)
    # and gravity is in it: at rest, a spatial arm needs torque to hold itself
    rest = required_torque(arm, q[:1], 0 * qd[:1], 0 * qdd[:1])
    if np.linalg.norm(m.opt.gravity) > 0 and arm.name.startswith(("panda", "ur5e")):
        assert np.abs(rest).max() > 1.0


def test_the_envelope_s_corners_and_its_motoring_side(scara) -> None:
    dp = DriveParams.from_model(scara)
    stall = dp.gear * np.minimum(dp.torque_peak, dp.motor_constant * dp.vmax / dp.resistance)
    zero = np.zeros((1, scara.n))
    np.testing.assert_allclose(available_torque(dp, zero + 1.0, zero)[0], stall)
    speeds = np.linspace(-1.0, 1.0, 7)[:, None] * dp.no_load_speed
    motoring = available_torque(dp, np.sign(speeds) + (speeds == 0), speeds)
    np.testing.assert_allclose(motoring, dp.gear * dp.torque_speed_limit(speeds))
    assert np.allclose(motoring[[0, -1]], 0.0)  # at the no-load speed: nothing left
    braking = available_torque(dp, -np.sign(speeds) - (speeds == 0), speeds)
    assert np.all(braking >= motoring - 1e-12) and np.all(braking[[0, -1]] > 0)


def test_the_bundled_trajectories_are_within_the_drives() -> None:
    """Including the paper's SCARA path, which asks joint 1 for more than its envelope on
    purpose (the torque saturation it studies) but below :data:`DEMAND_LIMIT` times it."""
    from ftcontrol.scenario import drive_reach_excursions

    for path in sorted(SCENARIOS.glob("*.toml")):
        sc = load_scenario(path)
        arm = ftcontrol.load_arm(sc.model, equip=sc.equip)
        found = drive_reach_excursions(arm, sc.trajectory, sc.duration, 0.001)
        assert found == [], (path.name, found)


def _sinusoid(freq: float, amp: float = 0.5) -> dict:
    return {
        "kind": "sinusoids",
        "center": [0.3, 1.0, -0.5],
        "amplitudes": [[amp, 0.0, 0.0]],
        "frequencies": [freq],
        "ramp": 0.0,
        "length": 0.4,
    }


def _data(**top) -> dict:
    import tomllib

    data = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())
    data.update(top)
    return data


def test_a_trajectory_beyond_the_drives_is_refused_or_run_marked() -> None:
    """Joint 1 of the SCARA swinging ±0.5 rad at 2 Hz: 6.3 rad/s, within its no-load speed
    (8 rad/s), but 79 rad/s² against its inertia: a torque far beyond the envelope near that
    speed. At 40 Hz, 126 rad/s: beyond its no-load speed. Refused with the joint, the
    figure and the override; allowed, the run carries a ``beyond_drives`` event where the
    refusal said, and its metrics and campaign row say so."""
    from ftcontrol.campaign import result_row
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.sim import simulate

    scara = ftcontrol.load_arm("scara_3dof")
    dp = DriveParams.from_model(scara)
    assert 2 * 2 * np.pi * 0.5 < dp.no_load_speed[0] < 40 * 2 * np.pi * 0.5
    fast = _data(duration=0.4, trajectory=_sinusoid(40.0))
    with pytest.raises(ftcontrol.ConfigError, match=r"joint1 needs 125\.7 rad/s at t = 0\.0000 s"
                       r", above its drive's no-load speed"):  # fmt: skip
        parse_scenario(fast)
    data = _data(duration=0.4, trajectory=_sinusoid(2.0))
    with pytest.raises(ftcontrol.ConfigError) as info:
        parse_scenario(data)
    text = str(info.value)
    import re

    found = re.search(r"joint1 needs ([\d.]+) N·m at t = ([\d.]+) s, where its drive gives at "
                      r"most ([\d.]+) N·m at that speed", text)  # fmt: skip
    assert found and 'beyond_drive_limits = "allow"' in text, text
    needed, when, avail = float(found[1]), float(found[2]), float(found[3])
    assert needed > DEMAND_LIMIT * avail
    data["simulation"]["beyond_drive_limits"] = "allow"
    r = simulate(parse_scenario(data))
    events = {e.joint: e for e in r.events_of("beyond_drives")}  # joint 1 drags 2 and 3 too
    assert sorted(events) == [0, 1, 2] and abs(events[0].t - when) < 2e-3
    m = compute_metrics(r)
    assert m["run"]["beyond_drive_limits"] is True
    assert result_row(r, m)["beyond_drive_limits"] is True
    assert r.saturated[:, 0].mean() > 0.5  # the drive is saturated most of the time
    nominal = simulate(parse_scenario(_data(duration=0.1)))
    assert compute_metrics(nominal)["run"]["beyond_drive_limits"] is False
    # without the drives' limits (saturation off) there is nothing to be beyond
    data["simulation"]["beyond_drive_limits"] = "refuse"
    data["drives"] = {**data.get("drives", {}), "saturation": False}
    parse_scenario(data)


def test_a_step_too_coarse_for_the_drives_lag_is_refused() -> None:
    """The SCARA's fastest drive is joint 3's, L/R = 0.8 ms: 1.6 ms runs, 2 ms is refused
    naming it, and runs with the electrical dynamics off."""
    tau = DriveParams.from_model(ftcontrol.load_arm("scara_3dof")).time_constant
    assert tau.min() == pytest.approx(0.8e-3)
    ok = _data(simulation={"timestep": 0.0016, "control_period": 0.0016})
    parse_scenario(ok)
    coarse = _data(simulation={"timestep": 0.002, "control_period": 0.002})
    with pytest.raises(ftcontrol.ConfigError, match=r"timestep = 0\.002 s is 2\.5 times .* "
                       r"joint3's drive \(0\.8 ms.*timestep ≤ 0\.0016 s"):  # fmt: skip
        parse_scenario(coarse)
    coarse["drives"] = {"electrical": False}
    parse_scenario(coarse)
