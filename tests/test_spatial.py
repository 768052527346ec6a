"""Spatial arms in closed loop: the 7-DOF and 6-DOF arms with gravity, their controllers, the
detector with gravity in its model, and the re-planned 3D reference around a locked joint.

Bounds are about 1.5× the values measured at the commit that adds this file (stated with each);
the scenarios are the bundled ones (scenarios/panda_*.toml, scenarios/ur5e_*.toml).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import ftcontrol
from ftcontrol.blocks import reference as rf
from ftcontrol.dynamics.serial import SerialDynamics
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario, merge, parse_scenario
from ftcontrol.sim import prepare, simulate, tool_positions

SCENARIOS = Path(__file__).parents[1] / "scenarios"


def _run(name: str, **over: object):
    path = SCENARIOS / f"{name}.toml"
    if not over:
        return simulate(load_scenario(path))
    from ftcontrol.scenario import read_scenario_data

    data = merge(read_scenario_data(path), over)  # the file's `extends` resolved
    return simulate(parse_scenario(data, str(path)))


def _error_mm(r) -> np.ndarray:
    return 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)


def _events(r, kind: str) -> list:
    return [e for e in r.events if e.kind == kind]


@pytest.fixture(scope="module")
def panda_nominal():
    return _run("panda_nominal")


def test_the_7dof_arm_tracks_its_path_in_3d_with_gravity(panda_nominal) -> None:
    """Measured: 0.367 mm RMS, 1.23 mm at worst, no false alarm, no saturation."""
    r = panda_nominal
    assert r.complete and r.x.shape == (len(r.t), 3)
    e = _error_mm(r)
    assert np.sqrt(np.mean(e**2)) < 0.55
    assert e.max() < 1.9
    assert not _events(r, "detection")
    assert not r.saturated.any()
    # the tool position is MuJoCo's end_effector site, not the ftcontrol's own FK only
    arm = ftcontrol.load_arm("panda_7dof")
    import mujoco

    d = mujoco.MjData(arm.model)
    for k in (0, 1234, len(r.t) - 1):
        d.qpos[:] = r.q[k]
        mujoco.mj_kinematics(arm.model, d)
        np.testing.assert_allclose(r.x[k], d.site_xpos[arm.end_effector_site], atol=1e-12)


def test_a_start_off_the_reference_saturates_a_drive_briefly_and_adaptation_waits() -> None:
    """Measured (panda_start_offset): joint 2 at its 87 N·m limit for 14 ms, joint 4 for 5 ms,
    the others never; every command beyond a limit leaves φ̂ unchanged (anti-windup); 0.37 mm
    RMS after 0.5 s. The nominal run (no offset) never saturates: the offset does it."""
    r = _run("panda_start_offset")
    sat_ms = r.saturated.sum(axis=0) * r.dt * 1e3
    assert 5.0 <= sat_ms[1] <= 60.0 and sat_ms[[0, 2, 4, 5, 6]].max() == 0.0
    assert r.t[r.saturated.any(axis=1)].max() < 0.1  # brief: only the start
    # the applied torque stays within the limit while the command goes beyond it
    assert np.abs(r.tau_applied).max(axis=0)[1] <= r.tau_limit[1] * (1 + 1e-9)
    beyond = np.flatnonzero((np.abs(r.tau_cmd) > r.tau_limit).any(axis=1))
    assert len(beyond) >= 5
    step = np.abs(np.diff(r.phi_hat, axis=0))
    assert step[beyond[beyond > 0] - 1].max() == 0.0  # frozen while beyond
    assert step[beyond[-1] + 1 : beyond[-1] + 20].max() > 0.0  # and adapting again after
    e = _error_mm(r)
    assert np.sqrt(np.mean(e[r.t > 0.5] ** 2)) < 0.55
    assert not _events(r, "detection")  # a saturated drive is not a fault


def test_the_null_space_unloads_a_drive_near_its_torque_limit() -> None:
    """A CLIK step at rest on its target: with every drive far from its limit, q̈ = 0; with
    joint 2's nominal gravity load at 90 % of a (lowered) limit, q̈ leaves the tool still
    (J q̈ ≈ 0) and is the null-space projection of −Γ ∇H, H = ½ (|G_2|/τ_2 − 0.8)², ∇H here by
    central differences of SerialDynamics.gravity: it lowers the load."""
    from ftcontrol.blocks.reconfigure import SPATIAL_TORQUE_GAIN, spatial_clik_step

    arm = ftcontrol.load_arm("panda_7dof")
    c = arm.chain
    sd = SerialDynamics(c)
    n = c.n
    lo, hi = arm.model.jnt_range[:n, 0].copy(), arm.model.jnt_range[:n, 1].copy()
    q0 = np.array([0.0, 0.6, 0.0, -1.5, 0.0, 1.8, 0.8])  # leaning forward: joint 2 carries
    x, R, J, _ = sd.pose(q0)
    xd = np.zeros(24)
    xd[0:3], xd[9:18] = x, R.ravel()

    def step(tau_max: np.ndarray) -> np.ndarray:
        q, qd, qdd = q0.copy(), np.zeros(n), np.zeros(n)
        posture = np.concatenate([q0, np.zeros(2 * n)])
        spatial_clik_step(
            c.K, c.tool, np.zeros(n), q, qd, qdd, xd, 100.0, 20.0, 1e-3, 1e-3, posture, 1.0,
            2.0, np.full(n, 2.0), lo, hi, c.P, c.gravity, tau_max,
        )  # fmt: skip
        return qdd

    assert np.abs(step(np.full(n, 1e3))).max() < 1e-12
    tau_max = np.full(n, 1e3)
    tau_max[1] = abs(sd.gravity(q0)[1]) / 0.9

    def load(q: np.ndarray) -> float:
        return 0.5 * max(abs(sd.gravity(q)[1]) / tau_max[1] - 0.8, 0.0) ** 2

    h = 1e-6
    grad = np.array([(load(q0 + h * e) - load(q0 - h * e)) / (2 * h) for e in np.eye(n)])
    qdd = step(tau_max)
    Jp = J[:3]
    null = np.eye(n) - np.linalg.pinv(Jp) @ Jp
    want = -SPATIAL_TORQUE_GAIN * null @ grad
    assert np.linalg.norm(want) > 1.0  # the push is not negligible: the check can fail
    # the step projects with the damped pseudo-inverse (λ = 1 mm), the check with the exact
    # one: they differ by O(λ²/σ²), well under the 0.1 % and 2 % allowed here
    assert np.abs(Jp @ qdd).max() < 1e-3 * np.abs(qdd).max()
    np.testing.assert_allclose(qdd, want, rtol=0, atol=0.02 * np.abs(want).max())
    assert grad @ qdd < 0.0


def test_the_masses_move_toward_the_truth(panda_nominal) -> None:
    """From half the masses: the estimate of the total mass moves toward the truth (the
    gravity terms excite every link's mass). Measured: 8.40 kg off at the start, 3.22 at the
    end (0.38 of it)."""
    r = panda_nominal
    err0 = abs(r.phi_hat[0].sum() - r.phi_true.sum())
    err1 = abs(r.phi_hat[-1].sum() - r.phi_true.sum())
    assert err1 < 0.57 * err0


@pytest.mark.parametrize(
    ("kind", "params", "bound_mm"),
    [  # measured RMS: 0.294 mm (computed torque, true masses), 3.49 mm (PD + gravity)
        ("computed_torque", {"kp": 400.0, "kd": 40.0}, 0.44),
        (
            "pd_gravity",
            {
                "kp": [3000.0, 3000.0, 2000.0, 2000.0, 300.0, 300.0, 100.0],
                "kd": [150.0, 150.0, 80.0, 80.0, 15.0, 15.0, 5.0],
            },
            5.2,
        ),
    ],
)
def test_the_other_laws_run_on_the_spatial_arm(kind: str, params: dict, bound_mm: float) -> None:
    r = _run("panda_nominal", controller={"kind": kind, **params})
    assert r.complete
    assert np.sqrt(np.mean(_error_mm(r) ** 2)) < bound_mm


def test_gravity_compensation_is_what_holds_a_pose() -> None:
    """Holding the ready pose: PD alone sags under gravity (joint error ≈ G/K_p); PD with the
    nominal gravity compensation holds it (measured 0.011 mrad against 21.9 mrad)."""
    hold = {
        "duration": 1.0,
        "trajectory": {
            "kind": "minimum_jerk",
            "start": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            "goal": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            "duration": 1.0,
        },
        "fdi": {"enabled": False},
    }
    gains = {"kp": 1000.0, "kd": 60.0}
    sag = _run("panda_nominal", **hold, controller={"kind": "pd", **gains})
    held = _run("panda_nominal", **hold, controller={"kind": "pd_gravity", **gains})
    e_sag = np.abs(sag.q[-1] - sag.q_des[-1]).max()
    e_held = np.abs(held.q[-1] - held.q_des[-1]).max()
    assert e_sag > 0.015
    assert e_held < 2e-5


@pytest.fixture(scope="module")
def lock6():
    return _run("panda_lock6_ft"), _run("panda_lock6_classic")


def test_a_locked_joint_of_the_7dof_arm_is_isolated_and_the_path_kept(lock6) -> None:
    """Joint 6 locks at 1.5 s. Measured: detected 2 ms and diagnosed a lock 12 ms after the
    fault; 0.312 mm RMS from 0.5 s after it (classic: 56.8 mm); no false alarm."""
    ft, classic = lock6
    tf = 1.5
    (det,) = _events(ft, "detection")
    assert det.joint == 5 and 0.0 < det.t - tf < 0.003
    (dg,) = ft.diagnoses
    assert dg["joint"] == 5 and dg["type"] == "lock" and dg["diagnosed_at"] - tf < 0.018
    after = ft.t > tf + 0.5
    rms_ft = np.sqrt(np.mean(_error_mm(ft)[after] ** 2))
    rms_classic = np.sqrt(np.mean(_error_mm(classic)[after] ** 2))
    assert rms_ft < 0.47
    assert rms_classic > 50 * rms_ft
    assert not _events(ft, "safe_stop")
    assert np.all(ft.reachable[after])


def test_a_base_lock_waits_while_the_path_is_out_of_reach() -> None:
    """Joint 1 (the base) locks: for a while the other six cannot follow the path within
    their speed limits (the reference reports it unreachable), but the path comes back into
    the locked arm's reach: the arm waits instead of stopping, raises no false alarm, and
    tracks the path where it can (measured: 0.85 s off the path, 1.06 mm steady RMS over the
    reachable rows)."""
    r = _run("panda_lock1_ft")
    assert not _events(r, "safe_stop")
    assert not np.all(r.reachable[r.t > 1.6]) and np.any(r.reachable[r.t > 1.6])
    m = compute_metrics(r)["faults"]
    assert m["false_alarms"] == 0 and 0.3 < m["after"]["off_path_s"] < 2.0
    assert m["steady"]["cartesian_rms_error_mm"] < 2.0


def test_the_6dof_arm_keeps_its_path_after_a_shoulder_lock() -> None:
    """UR5e joint 2 locks at 1.5 s. Measured 0.087 mm RMS from 0.5 s after it; classic 114 mm."""
    ft = _run("ur5e_lock2_ft")
    classic = _run("ur5e_lock2_classic")
    after = ft.t > 2.0
    rms = np.sqrt(np.mean(_error_mm(ft)[after] ** 2))
    assert rms < 0.13
    assert np.sqrt(np.mean(_error_mm(classic)[after] ** 2)) > 100 * rms
    assert [d["type"] for d in ft.diagnoses] == ["lock"]


def test_the_replanned_reference_is_on_the_path_at_its_own_tick() -> None:
    """The CLIK reference around a held joint, alone (no plant): from the table's state at the
    switch its tool stays on the path (FK of the reference against x_d at the same tick;
    measured 0.17 mm at worst after 0.3 s), within the joints' speed caps. A reference one
    tick ahead (the bug this guards) is off by |ẋ| T_c ≈ 1 mm."""
    loop = prepare(load_scenario(SCENARIOS / "panda_lock6_ft.toml"))
    ref = loop.diagram.parts["reference"].state[0]  # the reference block's state record
    ref_f, ref_i, table = ref["f"], ref["i"], loop.arrays["table"]
    n, k0 = 7, 1512
    q, v = table[k0, :n].copy(), table[k0, n : 2 * n].copy()
    v[5] = 0.0
    rf.add_lock(ref_f, ref_i, 5, q[5], q, v, k0, table[k0])
    qs = []
    for k in range(k0 + 1, len(table)):
        assert rf.reference_step(k, table[k], ref_f, ref_i) or k < k0 + 300
        qs.append(ref_f[rf.RF_Q].copy())
        assert np.all(np.abs(ref_f[rf.RF_QD]) <= ref_f[rf.RF_VMAX] * 0.8 + 1e-12)
    qs = np.array(qs)
    z = np.zeros_like(qs)
    x = tool_positions(loop.arm.chain, qs, z, z)[0]
    err = 1e3 * np.linalg.norm(x - table[k0 + 1 :, 3 * n : 3 * n + 3], axis=1)
    assert err[300:].max() < 0.26
    assert np.all(qs[:, 5] == q[5])  # the held joint stays where it locked


def test_a_payload_is_part_of_the_plant_only() -> None:
    """A 2 kg payload the controller is not told of: phi_true (the plant's) has it on the last
    link, the controller starts from the nominal masses."""
    r = _run("panda_nominal", plant={"payload_mass": 2.0}, duration=0.5)
    nominal = ftcontrol.load_arm("panda_7dof").chain.mass
    assert r.phi_true[-1] == pytest.approx(nominal[-1] + 2.0)
    np.testing.assert_allclose(r.phi_true[:-1], nominal[:-1])


def test_the_scenario_files_of_both_spatial_arms_load() -> None:
    names = sorted(p.stem for p in SCENARIOS.glob("*.toml"))
    panda = [s for s in names if s.startswith("panda_")]
    ur5e = [s for s in names if s.startswith("ur5e_")]
    assert {f"panda_lock{j}_ft" for j in range(1, 8)} <= set(panda)
    assert {f"ur5e_lock{j}_ft" for j in range(1, 7)} <= set(ur5e)
    for s in panda + ur5e:
        sc = load_scenario(SCENARIOS / f"{s}.toml")
        assert dataclasses.is_dataclass(sc)


def test_the_standard_parameter_law_is_slotine_lis_and_tracks() -> None:
    """`adaptive_standard`: its torque is M̂ Q̇ + Ĉ Q + Ĝ + friction + K_v r with M̂, Ĉ, Ĝ of
    its π̂ (the serial chain's API at those parameters), and one update adds T_c Γ Y_stdᵀ r;
    on the 7-DOF nominal run it tracks (measured 0.213 mm RMS from half the parameters)."""
    from ftcontrol.blocks.controllers import AdaptiveStandard
    from ftcontrol.dynamics.serial import SerialDynamics

    params = {"lambda": np.full(7, 20.0), "kv": np.full(7, 30.0), "gamma": 40.0,
              "gamma_first": None, "gamma_inertia": None, "mass_factor": 0.8,
              "known_drive": True, "min_mass": 0.01, "adapt_while_saturated": False}  # fmt: skip
    loop = prepare(
        load_scenario(SCENARIOS / "panda_nominal.toml"),
        controller=lambda nominal: AdaptiveStandard(nominal, params),
    )
    nominal, d = loop.nominal, loop.diagram
    part = d.parts["controller"]  # its records, as the loop hands them to its hooks
    st, par, out = part.state[0], part.params[0], part.out[0]
    calls = {c.hook: c for c in d.calls if c.role == "controller"}
    compute, update = calls["compute"].inp[0], calls["update"].inp[0]
    chain = dataclasses.replace(nominal.chain, P=st["PI"].reshape(7, 10).copy())
    sd = SerialDynamics(chain)
    rng = np.random.default_rng(4)
    q, v = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
    qd, vd, ad = q + rng.uniform(-0.05, 0.05, 7), rng.uniform(-1, 1, 7), rng.uniform(-3, 3, 7)
    lam = 20.0
    r = lam * (qd - q) + (vd - v)
    Q, Qd = vd + lam * (qd - q), ad + lam * (vd - v)
    for name, value in zip(("q", "v", "q_ref", "qd_ref", "qdd_ref"), (q, v, qd, vd, ad),
                           strict=True):  # fmt: skip
        compute[name] = value
    AdaptiveStandard.compute(d.clock[0], compute, st, par, out)
    friction = chain.damping * Q + chain.frictionloss * np.sign(Q)
    expected = sd.slotine_li(q, v, Q, Qd) + friction + 30.0 * r
    np.testing.assert_allclose(out["tau"], expected, rtol=1e-11)
    pi0 = st["PI"].copy()
    y = sd.regressor_standard(q, v, Q, Qd)
    update["tau_sent"], update["enabled"] = 0.0, 1.0
    AdaptiveStandard.update(d.clock[0], update, st, par, out)
    gam = np.tile([40.0, 4.0, 4.0, 4.0, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4], 7)
    np.testing.assert_allclose(st["PI"], pi0 + nominal.control_period * gam * (y.T @ r), rtol=1e-11)
    np.testing.assert_array_equal(out["masses"], st["PI"][0::10])  # the masses it reports

    run = _run("panda_nominal", controller={"kind": "adaptive_standard", "lambda": 20.0,
               "kv": [150.0, 150.0, 80.0, 80.0, 15.0, 15.0, 8.0], "gamma": 40.0,
               "mass_factor": 0.5})  # fmt: skip
    assert np.sqrt(np.mean(_error_mm(run) ** 2)) < 0.32


def _orientation_error_mrad(r, arm: str) -> np.ndarray:
    """½ Σ_c R_c × R_d,c of the last link, real against desired [mrad], every 10th row."""
    from ftcontrol.dynamics.serial import SerialDynamics

    sd = SerialDynamics(ftcontrol.load_arm(arm).chain)
    out = []
    for k in range(0, len(r.t), 10):
        R, Rd = sd.pose(r.q[k])[1], sd.pose(r.q_des[k])[1]
        out.append(np.linalg.norm(0.5 * sum(np.cross(R[:, c], Rd[:, c]) for c in range(3))))
    return 1e3 * np.array(out)


def test_the_pose_task_keeps_the_tools_orientation_too() -> None:
    """Joint 1 of the 7-DOF arm locks at 3 s (the slow sweep): with the 6D task the six other
    joints keep the tool point and the orientation (measured 0.123 mm, 0.286 mrad RMS from
    0.5 s after the lock, 0.52 mrad at worst); the position task keeps the point (0.117 mm)
    and lets the orientation go (144 mrad)."""
    pose = _run("panda_pose_lock1_ft")
    point = _run("panda_pose_lock1_ft", reconfiguration={"task": "position"})
    after_rows = pose.t > 3.5
    after_10 = pose.t[::10] > 3.5
    for r in (pose, point):
        assert not _events(r, "safe_stop")
        assert np.sqrt(np.mean(_error_mm(r)[after_rows] ** 2)) < 0.19
    eo_pose = _orientation_error_mrad(pose, "panda_7dof")[after_10]
    eo_point = _orientation_error_mrad(point, "panda_7dof")[after_10]
    assert np.sqrt(np.mean(eo_pose**2)) < 0.43 and eo_pose.max() < 0.8
    assert np.sqrt(np.mean(eo_point**2)) > 100.0


def test_the_pose_task_is_for_a_spatial_arm() -> None:
    import tomllib

    data = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())
    data["reconfiguration"] = {"task": "pose"}
    with pytest.raises(ftcontrol.ConfigError, match="task = 'pose' is for a spatial arm"):
        parse_scenario(data, "scara pose")
