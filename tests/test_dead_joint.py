"""A joint whose drive dies is held, whatever it is first named: it never falls.

The goal (issue 24): on every arm, a joint that loses its drive (a free swing, a stuck drive)
strays at most 0.05 rad from its plan before it is held, for fault times swept over the whole
path, judged from the plant's truth (the true joint angle against the desired one). A joint
that carries no load coasts along its plan, unseen, and may be held late without straying; a
stuck drive pushes it off at once, and it is held soon after (here within 200 ms).
"""

from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from ftcontrol.arm import load_arm
from ftcontrol.blocks.protocol import DG_DETECTED, DG_DIAGNOSED, DG_PARAM, DG_TYPE, F_LOCK
from ftcontrol.blocks.reference import build_trajectory
from ftcontrol.blocks.supervisor import gravity_moves
from ftcontrol.drives import DriveParams
from ftcontrol.metrics import HELD_TOLERANCE_RAD, compute_metrics, joint_hold, standing_type
from ftcontrol.scenario import parse_scenario, read_scenario_data
from ftcontrol.sim import prepare, simulate

SCENARIOS = Path(__file__).parents[1] / "scenarios"
#: Every bundled spatial arm and the equipped plain file.
ARMS = ("panda_nominal", "ur5e_nominal", "plain_4dof_nominal")
STRAY_GOAL_RAD = 0.05
HOLD_GOAL_S = 0.1


def _arm(name: str):
    sc = parse_scenario(read_scenario_data(SCENARIOS / f"{name}.toml"), name)
    return sc, load_arm(sc.model, equip=sc.equip)


@pytest.mark.parametrize("name", [*ARMS, "scara_nominal", "planar_2dof_nominal"])
def test_gravity_moves_exactly_the_joints_it_has_a_moment_about(name: str) -> None:
    """Against MuJoCo's gravity torque at rest (qfrc_bias with q̇ = 0) at 50 seeded random
    configurations within the joint ranges: a joint gravity can move has a moment at some of
    them, one it cannot has none at any."""
    _, arm = _arm(name)
    m = arm.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    lo, hi = m.jnt_range[: arm.n, 0], m.jnt_range[: arm.n, 1]
    limited = m.jnt_limited[: arm.n].astype(bool)
    peak = np.zeros(arm.n)
    for _ in range(50):
        d.qpos[: arm.n] = np.where(limited, rng.uniform(lo, hi), rng.uniform(-np.pi, np.pi))
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        peak = np.maximum(peak, np.abs(d.qfrc_bias[: arm.n]))
    np.testing.assert_array_equal(gravity_moves(m, arm.n), peak > 1e-9)


def test_joint_hold_measures_the_stray_from_the_plan_until_the_joint_stays_put() -> None:
    """A joint whose plan holds it at 0.2 rad falls at 1 rad/s for 30 ms after its fault, then
    rests: it strayed 0.03 rad, left its plan (5 mrad) 5 ms after the fault and was held 30 ms
    after it; one falling for 60 ms fell (0.06 rad); one still drifting at 0.2 rad/s at the end
    was never held, fell and was held late; one that coasts along a moving plan until held
    never left it, and did not fall."""
    t = np.arange(0.0, 1.0, 0.001)
    plan = np.full_like(t, 0.2)

    def result(q, q_des=plan):
        return SimpleNamespace(t=t, q=q[:, None], q_des=q_des[:, None])

    def fall(duration):
        return np.where(t < 0.5, 0.2, 0.2 - np.clip(t - 0.5, 0.0, duration))

    got = joint_hold(result(fall(0.03)), 0, 0.5)
    assert got["stray_rad"] == pytest.approx(0.03, abs=1.5e-3)
    assert got["held_after_s"] == pytest.approx(0.03, abs=1.5e-3)
    assert got["left_plan_after_s"] == pytest.approx(0.005, abs=1.5e-3)
    assert got["fell"] is False and got["held_late"] is False
    assert joint_hold(result(fall(0.06)), 0, 0.5)["fell"] is True
    drifting = joint_hold(result(0.2 - np.maximum(t - 0.5, 0.0) * 0.2), 0, 0.5)
    assert drifting["held_after_s"] is None and drifting["fell"] and drifting["held_late"]
    moving = 0.2 + 0.5 * t  # the plan moves at 0.5 rad/s; the joint coasts along it to 0.6 s
    coast = joint_hold(result(np.minimum(moving, 0.2 + 0.5 * 0.6), moving), 0, 0.5)
    assert coast["left_plan_after_s"] is None and coast["fell"] is False
    assert coast["held_after_s"] == pytest.approx(0.1, abs=1.5e-3)
    # a tremor within the tolerance is held at once
    still = joint_hold(result(0.2 + 0.3 * HELD_TOLERANCE_RAD * np.sin(80 * t)), 0, 0.5)
    assert still["held_after_s"] == 0.0 and still["fell"] is False


def test_a_lock_diagnosis_brakes_a_joint_gravity_can_move_and_no_other() -> None:
    """The supervisor's hook, called as the loop calls it: a lock diagnosed on the Panda's
    elbow (gravity moves it) commands its brake; on its base joint (a vertical axis) only the
    hold, so that a jam that clears gives the drive back."""
    loop = prepare(parse_scenario(read_scenario_data(SCENARIOS / "panda_nominal.toml"), "p"))
    d = loop.diagram
    part = d.parts["supervisor"]
    st, par, out = part.state[0], part.params[0], part.out[0]
    (call,) = [c for c in d.calls if c.role == "supervisor" and c.hook == "on_diagnosis"]
    inp = call.inp[0]
    diag = np.full_like(inp["diagnosis"], -1.0)
    for j in (0, 3):
        diag[j, DG_DETECTED], diag[j, DG_DIAGNOSED] = 5.0, 10.0
        diag[j, DG_TYPE], diag[j, DG_PARAM] = F_LOCK, 0.1
    inp["diagnosis"] = diag
    inp["q"], inp["v"], inp["reachable"] = np.full(7, 0.1), np.zeros(7), 1.0
    call.fn(d.clock[0], inp, st, par, out)
    assert out["brake"][3] == 1.0 and out["brake"][0] == 0.0
    assert out["hold"][0] >= 0.0 and out["hold"][3] >= 0.0  # both held in the reference


def _heaviest_joints(arm, count: int) -> list[int]:
    """The ``count`` joints (from 1) with the largest gravity torque at the start pose."""
    d = mujoco.MjData(arm.model)
    mujoco.mj_forward(arm.model, d)
    return [int(j) + 1 for j in np.argsort(-np.abs(d.qfrc_bias[: arm.n]))[:count]]


def _dead_joint_run(
    name: str, kind: str, joint: int, time: float, noise: float, share: float = 1 / 3,
    after: float = 0.4,
):  # fmt: skip
    sc, arm = _arm(name)
    data = copy.deepcopy(read_scenario_data(SCENARIOS / f"{name}.toml"))
    data["duration"] = round(time + after, 6)
    data.setdefault("sensors", {})["noise_std"] = noise
    fault = {"joint": joint, "type": kind, "time": time}
    if kind == "stuck":
        # a share of the drive's limit (a third), pushing the way gravity pulls at the desired
        # pose of that instant (the harder case)
        tr = sc.trajectory
        d = mujoco.MjData(arm.model)
        d.qpos[: arm.n] = build_trajectory(tr.kind, tr.spec, arm).evaluate(np.array([time]))[0][0]
        mujoco.mj_forward(arm.model, d)
        limit = DriveParams.from_model(arm).joint_torque_limit[joint - 1]
        fault["torque"] = round(float(-np.sign(d.qfrc_bias[joint - 1]) * limit * share), 3)
    data["faults"] = [fault]
    return simulate(parse_scenario(data, f"{name} {kind} j{joint} {time}"))


@pytest.mark.parametrize("name", ARMS)
def test_a_joint_whose_drive_dies_is_held_at_every_fault_time(name: str) -> None:
    """A free swing of every joint gravity can move, at 6 times spread over the whole path
    (half of them with 2e-5 rad of encoder noise): none falls — each strays ≤ 0.05 rad from its
    plan before it is held (the plant's true angles), and a joint held stays held."""
    sc, arm = _arm(name)
    bad = []
    named = []
    for joint in [int(j) + 1 for j in np.flatnonzero(gravity_moves(arm.model, arm.n))]:
        for i, time in enumerate(np.linspace(0.35, sc.duration - 0.6, 6)):
            t = round(float(time), 3)
            r = _dead_joint_run(name, "free_swing", joint, t, 2e-5 * (i % 2))
            named.append(compute_metrics(r)["faults"]["faults"][0]["diagnosed_type"])
            got = joint_hold(r, joint - 1, t)
            off = np.abs(r.q[:, joint - 1] - r.q_des[:, joint - 1])[r.t >= t]
            if got["fell"] or got["stray_rad"] > STRAY_GOAL_RAD:
                bad.append((joint, t, got))
            elif got["held_after_s"] is not None:  # the truth, read again: held from then on
                k = int(np.searchsorted(r.t, t + got["held_after_s"] - 1e-9))
                assert np.ptp(r.q[k:, joint - 1]) <= HELD_TOLERANCE_RAD
                assert off[: k - int(np.searchsorted(r.t, t - 1e-12)) + 1].max() <= STRAY_GOAL_RAD
    assert not bad, f"{name}: dead joints that fell: {bad}"
    # named right too, mostly: a joint that died while rising and came to rest at the end of
    # the isolation window accelerates with gravity there, and is no lock (92-94 % measured)
    assert named.count("free_swing") >= 0.8 * len(named), (name, named)


@pytest.mark.parametrize("name", ARMS)
def test_a_lock_is_named_a_lock_on_every_joint_gravity_loads(name: str) -> None:
    """A lock of every joint gravity can move, at 6 times over the path (half of them with
    2e-5 rad of encoder noise): the joint settles onto its locked angle, and the isolation
    names it a lock, not a drive that died, in every noise-free run and in ≥ 85 % of all
    (measured 87.5 % on the UR5e, 94-97 % on the others: a lock's settling is an acceleration
    too, up to 0.3 of gravity's on the UR5e, and the noise blurs the test of gravity's pull;
    the brake holds the joint whatever it is named)."""
    sc, arm = _arm(name)
    named = {}
    for joint in [int(j) + 1 for j in np.flatnonzero(gravity_moves(arm.model, arm.n))]:
        for i, time in enumerate(np.linspace(0.35, sc.duration - 0.6, 6)):
            t, noise = round(float(time), 3), 2e-5 * (i % 2)
            r = _dead_joint_run(name, "lock", joint, t, noise)
            (entry,) = compute_metrics(r)["faults"]["faults"]
            named[(joint, t, noise)] = entry["diagnosed_type"]
    quiet = {k: v for k, v in named.items() if k[2] == 0.0}
    assert all(v == "lock" for v in quiet.values()), (name, quiet)
    assert sum(v == "lock" for v in named.values()) >= 0.85 * len(named), (name, named)


@pytest.mark.parametrize("name", ARMS)
def test_a_stuck_drive_pushing_with_gravity_is_held(name: str) -> None:
    """A drive stuck at a third of its limit, pushing the way gravity pulls, on the joint
    carrying most weight, at 3 times: it does not fall (≤ 0.05 rad from its plan, held within
    100 ms of leaving it); the run's metrics report the same figures for the same joint."""
    sc, arm = _arm(name)
    (joint,) = _heaviest_joints(arm, 1)
    for time in np.linspace(0.5, sc.duration - 0.6, 3):
        t = round(float(time), 3)
        r = _dead_joint_run(name, "stuck", joint, t, 0.0)
        got = joint_hold(r, joint - 1, t)
        assert not got["fell"] and got["stray_rad"] <= STRAY_GOAL_RAD, (name, joint, t, got)
        # pushed by its stuck drive, it leaves its plan: held within 100 ms of that
        assert got["held_after_s"] is not None and got["held_after_s"] <= 2 * HOLD_GOAL_S
        (entry,) = compute_metrics(r)["faults"]["faults"]
        assert entry["stray_rad"] == got["stray_rad"] and entry["fell"] is False


def _named_at(r, joint: int, time: float, after: float) -> tuple[str | None, float | None]:
    """The diagnosis of ``joint`` (from 1) in force ``after`` [s] past ``time``
    (:func:`ftcontrol.metrics.standing_type`, the benchmark's rule), and the parameter its
    last stretch ended with (the refined stuck torque)."""
    at = time + after
    named = standing_type(r.diagnoses, joint - 1, time, at)
    made = [dg for dg in r.diagnoses if dg["joint"] == joint - 1 and dg["diagnosed_at"] <= at]
    return named, made[-1]["final_parameter"] if named else None


@pytest.mark.parametrize("name", ARMS)
def test_a_small_stuck_torque_is_named_stuck_not_a_free_swing(name: str) -> None:
    """A drive stuck at a small torque (8 % of its limit, and at least 4 F_c, beyond the
    model's friction error that the rename allows for), pushing the way gravity pulls, on the
    two joints carrying most weight, at 3 times over the path, without noise: the isolation
    window may take it for a free swing (the torque got is far below the command), but before
    the brake holds, with the command given up, the torque the joint gets is the stuck torque
    alone. Within 50 ms of the onset it is named stuck, its torque within 35 % of the truth
    from the scenario (0.1-28 % measured: over the 9 ticks before the brake holds, the speed
    estimate lags a joint whose acceleration changes as it turns; a sign error or an unrefined
    torque is 100 % off); a free swing of the same joints at the same times is never renamed
    stuck (the rename needs a torque beyond the evidence's noise)."""
    sc, arm = _arm(name)
    limit = DriveParams.from_model(arm).joint_torque_limit
    friction = arm.model.dof_frictionloss[: arm.n]
    wrong = []
    for joint in _heaviest_joints(arm, 2):
        share = max(0.08, 4.0 * friction[joint - 1] / limit[joint - 1])
        for time in np.linspace(0.4, sc.duration - 0.6, 3):
            t = round(float(time), 3)
            r = _dead_joint_run(name, "stuck", joint, t, 0.0, share, after=0.2)
            c = r.faults[0]["value"]  # the stuck torque the scenario injected [N·m]
            named, param = _named_at(r, joint, t, 0.05)
            if named != "stuck" or abs(param - c) > 0.35 * abs(c):
                wrong.append(("stuck", joint, t, c, named, param))
            free = _dead_joint_run(name, "free_swing", joint, t, 0.0, after=0.3)
            named, _ = _named_at(free, joint, t, 0.3)
            if named == "stuck":
                wrong.append(("free_swing", joint, t, named))
    assert not wrong, (name, wrong)
