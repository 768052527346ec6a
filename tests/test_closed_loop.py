"""The closed loop: adaptation, stability, saturation, determinism, sensors, the callback."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

import ftcontrol
from ftcontrol.blocks import controllers as ct
from ftcontrol.dynamics.serial import workspace
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario, parse_scenario
from ftcontrol.sim import simulate

SCENARIOS = Path(__file__).parents[1] / "scenarios"


def _nominal_data() -> dict:
    return tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())


@pytest.fixture(scope="module")
def nominal() -> ftcontrol.result.SimResult:
    return simulate(load_scenario(SCENARIOS / "scara_nominal.toml"))


def test_joint1_saturates_briefly_in_the_nominal_run(nominal) -> None:
    """The paper's Fig. 6: joint 1's drive reaches its limit for a short while, no other."""
    frac = nominal.saturated.mean(axis=0)
    assert 0.0 < frac[0] < 0.15, frac  # measured 6.1 %; "briefly": under 15 % of the run
    assert frac[1] == 0.0 and frac[2] == 0.0
    assert np.max(np.abs(nominal.tau_applied[:, 0])) == pytest.approx(nominal.tau_limit[0])
    sat = nominal.events_of("saturation")
    assert sat and all(e.joint == 0 for e in sat)


def test_tracking_error_falls_as_the_estimates_adapt(nominal) -> None:
    ex = np.linalg.norm(nominal.x - nominal.x_des, axis=1)
    first, last = ex[nominal.t < 1.0], ex[nominal.t >= 2.0]
    assert np.sqrt(np.mean(last**2)) < 0.2 * np.sqrt(np.mean(first**2))  # measured 0.091
    # the estimates moved from the wrong guess (half the true masses) toward the truth: every
    # error shrank (measured 3.25 → 2.84, 2.0 → 0.25, 1.4 → 0.05 kg)
    np.testing.assert_allclose(nominal.phi_hat[0], 0.5 * nominal.phi_true)
    before = np.abs(nominal.phi_hat[0] - nominal.phi_true)
    after = np.abs(nominal.phi_hat[-1] - nominal.phi_true)
    assert np.all(after < 0.9 * before)


def test_lyapunov_function_does_not_increase_without_saturation() -> None:
    """V = ½ rᵀ M r + ½ φ̃ᵀ Γ⁻¹ φ̃ (M with armature) is non-increasing, up to the discrete-time
    error of a 1 ms zero-order hold: measured 8e-6 V(0) per step at 1 ms, 1.6e-6 at 0.2 ms."""
    data = _nominal_data()
    data["drives"] = {"saturation": False, "electrical": False}
    data["sensors"] = {"kind": "ideal"}
    data["initial_offset"] = [0.05, -0.05, 0.05]  # r(0) ≠ 0 as well as φ̃(0) ≠ 0
    r = simulate(parse_scenario(data, "lyapunov"))
    arm = ftcontrol.load_arm("scara_3dof")
    hand = ftcontrol.AnalyticDynamics(arm.params)
    lam = np.array(data["controller"]["lambda"])
    gamma = np.array(data["controller"]["gamma"])
    rr = lam * (r.q_des - r.q) + (r.qd_des - r.qd)
    v = np.array([0.5 * x @ hand.mass_matrix(q) @ x for x, q in zip(rr, r.q, strict=True)])
    v += 0.5 * np.sum((r.phi_true - r.phi_hat) ** 2 / gamma, axis=1)
    assert np.max(np.diff(v)) < 1e-4 * v[0]
    assert np.max(v) <= v[0] * (1 + 1e-4)
    assert v[-1] < 0.25 * v[0]


def test_estimates_converge_under_persistent_excitation() -> None:
    """Two sinusoids per joint, 20 s, no saturation, ideal sensors, 0.2 ms step: every mass
    within 3 % (measured: 1.6 %, 0.01 %, 0.3 %). Delays (L/R lag, a 1 ms hold, the encoder's
    speed filter) bias the weakly excited m1 by 5-12 %; see README."""
    data = {
        "name": "excitation",
        "model": "scara_3dof",
        "duration": 20.0,
        "seed": 3,
        "simulation": {"timestep": 0.0002},
        "trajectory": {
            "kind": "sinusoids",
            "center": [0.3, 1.3, -0.3],
            "amplitudes": [[0.6, 0.3, 0.6], [0.3, 0.2, 0.4]],
            "frequencies": [0.4, 0.95],
            "phases": [[0, 1, 2], [0.5, 1.5, 2.5]],
            "ramp": 0.5,
            "length": 20.0,
        },
        "controller": {
            "kind": "adaptive",
            "lambda": 20,
            "kv": [50, 25, 4],
            "gamma": [3000, 100, 100],
            "mass_factor": 0.5,
        },
        "drives": {"saturation": False, "electrical": False},
        "sensors": {"kind": "ideal"},
    }
    r = simulate(parse_scenario(data, "excitation"))
    rel = np.abs(r.phi_hat[-1] - r.phi_true) / r.phi_true
    assert np.all(rel < 0.03), rel


def test_same_scenario_and_seed_give_identical_metrics() -> None:
    data = _nominal_data()
    data["sensors"]["noise_std"] = 2e-5  # rad: seeded noise must repeat too
    runs = [compute_metrics(simulate(parse_scenario(data))) for _ in range(2)]
    for m in runs:
        del m["run"]["wall_time_s"], m["run"]["real_time_factor"]
    assert runs[0] == runs[1]
    data["seed"] = 2
    other = compute_metrics(simulate(parse_scenario(data)))
    assert other["tracking"] != runs[0]["tracking"]


def test_encoder_quantises_and_adds_seeded_noise(scara) -> None:
    from ftcontrol.drives import DriveParams

    res = DriveParams.from_model(scara).encoder_resolution
    data = _nominal_data()
    data["duration"] = 0.5
    r = simulate(parse_scenario(data))
    counts = r.q_meas / res
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.all(np.abs(r.q_meas - r.q) <= 0.5 * res + 1e-12)
    sigma = 1e-4  # rad, ≫ one count (4.8e-6 rad), so the count rounding adds little
    data["sensors"]["noise_std"] = sigma
    r = simulate(parse_scenario(data))
    err = r.q_meas - r.q
    assert np.std(err) == pytest.approx(sigma, rel=0.05)
    # the speed estimate is the filtered difference quotient: close to the true speed. Its
    # error is the noise's, √2 σ / 1 ms = 0.14 rad/s before the filter; measured 0.073 rad/s
    # (0.0046 without noise)
    assert np.sqrt(np.mean((r.qd_est - r.qd) ** 2)) < 0.1


def test_control_period_is_a_zero_order_hold() -> None:
    data = _nominal_data()
    data["duration"] = 0.2
    data["simulation"] = {"timestep": 0.001, "control_period": 0.004}
    data["sensors"]["velocity_cutoff"] = 50.0  # below the 125 Hz Nyquist limit of 4 ms
    r = simulate(parse_scenario(data))
    tau = r.tau_cmd.reshape(-1, 4, 3)
    assert np.all(tau == tau[:, :1, :])  # constant within each control period
    assert not np.all(tau[1:, 0] == tau[:-1, 0])


@pytest.mark.parametrize("serial", [0, 1], ids=["planar closed form", "serial RNEA"])
def test_the_kernel_law_is_the_analytic_inverse_dynamics(scara, serial: int) -> None:
    """Computed torque with the true masses and zero error is M q̈ + Vm q̇ + F(q̇): the Numba law
    and the analytic API agree, through the planar closed forms and through the serial chain's
    regressor (the path of a spatial arm)."""
    hand = ftcontrol.AnalyticDynamics(scara.params)
    p = scara.params
    chain = scara.chain
    W = np.zeros((ct.C_ROWS + 3, 3))
    W[ct.P_L], W[ct.P_LC], W[ct.P_IPM] = p.length, p.com, p.izz_per_mass
    W[ct.P_ARM], W[ct.P_DAMP], W[ct.P_FC] = p.armature, p.damping, p.frictionloss
    W[ct.P_KP], W[ct.P_KD] = 100.0, 20.0
    W[ct.A_PHI] = p.mass
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, v, a = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        tau = np.empty(3)
        ct.control_law(
            ct.KIND_COMPUTED_TORQUE, 1, serial, W, chain.K, chain.unit_params, chain.gravity,
            workspace(3),
            q, v, q, v, a, tau,
        )  # fmt: skip
        np.testing.assert_allclose(tau, hand.inverse_dynamics(q, v, a), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("serial", [0, 1], ids=["planar closed form", "serial RNEA"])
def test_the_adaptive_law_is_slotine_lis(scara, serial: int) -> None:
    """τ = M̂ Q̇ + Ĉ(q, q̇) Q + F(Q) + K_v r with r = Λe + ė, Q = q̇_d + Λe, Q̇ = q̈_d + Λė
    (eq. 8, 20, 65, 67), M̂ and Ĉ of the estimated masses from the analytic API; the adaptation
    step φ̂ += T_c Γ Yᵀ r with Y from the analytic regressor."""
    p = scara.params
    chain = scara.chain
    lam, kv, gamma = np.array([20.0, 15.0, 10.0]), np.array([50.0, 25.0, 4.0]), 7.0
    W = np.zeros((ct.C_ROWS + 3, 3))
    W[ct.P_L], W[ct.P_LC], W[ct.P_IPM] = p.length, p.com, p.izz_per_mass
    W[ct.P_ARM], W[ct.P_DAMP], W[ct.P_FC] = p.armature, p.damping, p.frictionloss
    W[ct.P_LAMBDA], W[ct.P_KV], W[ct.P_LIMIT] = lam, kv, np.inf
    W[ct.A_GAMMA], W[ct.A_MIN], W[ct.C_TC] = gamma, 0.0, 1e-3
    rng = np.random.default_rng(8)
    for _ in range(20):
        phi = p.mass * rng.uniform(0.5, 1.5, 3)
        W[ct.A_PHI] = phi
        hand = ftcontrol.AnalyticDynamics(p.with_masses(phi))
        q, v = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        qd, vd, ad = q + rng.uniform(-0.1, 0.1, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        e, ed = qd - q, vd - v
        r, Q, Qd = lam * e + ed, vd + lam * e, ad + lam * ed
        tau = np.empty(3)
        ct.control_law(
            ct.KIND_ADAPTIVE, 1, serial, W, chain.K, chain.unit_params, chain.gravity, workspace(3),
            q, v, qd, vd, ad, tau,
        )  # fmt: skip
        friction = p.damping * Q + p.frictionloss * np.sign(Q)
        want = hand.mass_matrix(q) @ Qd + hand.coriolis_matrix(q, v) @ Q + friction + kv * r
        np.testing.assert_allclose(tau, want, rtol=1e-12, atol=1e-12)
        y = hand.regressor(q, v, Q, Qd)
        ct.adapt(W, 1e-3, np.ones(3))
        np.testing.assert_allclose(W[ct.A_PHI], phi + 1e-3 * gamma * (y.T @ r), rtol=1e-12)


@pytest.mark.parametrize(
    ("kind", "extra", "rms_mm"),
    [  # bounds: 1.5× the RMS error measured (0.62, 13.2 and 10.0 mm)
        ("computed_torque", {"kp": 400.0, "kd": 40.0}, 1.0),
        ("computed_torque", {"kp": 400.0, "kd": 40.0, "mass_factor": 0.5}, 20.0),
        ("pd", {"kp": [3000.0, 1500.0, 200.0], "kd": [120.0, 60.0, 6.0]}, 15.0),
    ],
)
def test_baselines_behind_the_same_interface(kind: str, extra: dict, rms_mm: float) -> None:
    data = _nominal_data()
    data["controller"] = {"kind": kind, **extra}
    m = compute_metrics(simulate(parse_scenario(data)))
    assert m["run"]["controller"] == kind
    assert m["tracking"]["cartesian_rms_error_mm"] < rms_mm


def test_computed_torque_with_the_true_model_beats_a_wrong_one() -> None:
    errs = []
    for factor in (1.0, 0.5):
        data = _nominal_data()
        data["controller"] = {
            "kind": "computed_torque",
            "kp": 400.0,
            "kd": 40.0,
            "mass_factor": factor,
        }
        data["drives"] = {"saturation": False}
        errs.append(compute_metrics(simulate(parse_scenario(data)))["tracking"])
    assert errs[0]["cartesian_rms_error_mm"] < 0.5 * errs[1]["cartesian_rms_error_mm"]


def test_callback_is_removed_after_a_run_and_when_it_raises() -> None:
    sc = load_scenario(SCENARIOS / "planar_2dof_nominal.toml")
    simulate(sc)
    assert mujoco.get_mjcb_control() is None

    def boom(fraction: float) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(sc, progress=boom)
    assert mujoco.get_mjcb_control() is None


def test_divergence_stops_with_a_clear_error_and_keeps_what_it_had(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT where it runs
    data = _nominal_data()
    data["controller"]["kv"] = [5e5, 5e5, 5e5]  # far beyond what a 1 ms hold can stabilise
    data["drives"] = {"saturation": False}
    data["simulation"]["max_speed"] = 20.0
    with pytest.raises(ftcontrol.SimulationDiverged, match="diverged") as err:
        simulate(parse_scenario(data))
    r = err.value.result
    assert r is not None and not r.complete and "diverged" in r.message
    assert 0 < len(r.t) < 3000 and np.all(np.isfinite(r.q))
    assert r.events[-1].kind == "diverged"
    assert mujoco.get_mjcb_control() is None


def test_result_round_trips_through_npz(nominal, tmp_path) -> None:
    path = tmp_path / "r.npz"
    nominal.save(path)
    back = ftcontrol.result.SimResult.load(path)
    for name in ftcontrol.result.ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(nominal, name))
    assert back.events == nominal.events and back.scenario == copy.deepcopy(nominal.scenario)
