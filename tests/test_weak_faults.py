"""Weak faults seen: thresholds from a noise model that matches the residual the noise makes,
and each drive's effectiveness estimated online (issue 24, part 2).

The truths: the residual's spread that encoder noise alone makes is measured as the
difference of two runs of the same scenario and seed, with and without the noise (the closed
loop barely changes its path, so the difference is the noise's share); a loss of
effectiveness is injected in the plant (the truth), and what the detector named is read
from its diagnoses.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftcontrol.blocks.detector import residual_noise
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import parse_scenario, read_scenario_data
from ftcontrol.sim import prepare, run, simulate

SCENARIOS = Path(__file__).parents[1] / "scenarios"
#: The bundled spatial arms, the equipped plain file and a planar arm (closed forms).
ARMS = ("panda_nominal", "ur5e_nominal", "plain_4dof_nominal", "scara_nominal")
NOISE = 1e-5
#: The loss of the sweep: 70 % of the torque lost.
K = 0.3


def _data(name: str, noise: float, duration: float | None = None) -> dict[str, Any]:
    data = copy.deepcopy(read_scenario_data(SCENARIOS / f"{name}.toml"))
    data.setdefault("sensors", {})["noise_std"] = noise
    data["faults"] = []
    data["seed"] = 11
    if duration is not None:
        data["duration"] = duration
    return data


@pytest.mark.parametrize("name", ARMS)
def test_the_noise_model_is_the_spread_of_the_residual_the_noise_makes(name: str) -> None:
    """σ_ρ of :func:`residual_noise` against the measured spread of the residual's noise
    share (2e-5 rad of encoder noise), averaged over the path's poses: within 10 % on every
    joint. The bound the thresholds use (K_O Σ_k |M_jk| σ_v, the filtered difference quotient's
    spread, :func:`noise_bound`) is 1.25–2.2× the predicted spread on these arms: in its place
    this test fails."""
    noisy = prepare(parse_scenario(_data(name, 2e-5, 1.5), f"{name} noisy"))
    r1 = run(noisy)
    r0 = simulate(parse_scenario(_data(name, 0.0, 1.5), f"{name} quiet"))
    skip = r1.t >= 0.2  # the observer's start
    measured = (r1.residual - r0.residual)[skip].std(axis=0)
    # the rounding to encoder counts is in both runs: the difference carries the noise only
    nominal = dataclasses.replace(noisy.nominal, encoder_resolution=np.zeros(noisy.nominal.n))
    poses = r1.q_des[skip][::50]
    predicted = np.sqrt(np.mean([residual_noise(nominal, 50.0, q) ** 2 for q in poses], axis=0))
    # 10 %: measured within 3 % on every joint; the bound is 25 % off at best
    np.testing.assert_allclose(measured / predicted, 1.0, atol=0.1, err_msg=name)


def test_the_noise_model_adds_the_encoder_rounding_and_vanishes_for_ideal_sensors() -> None:
    """Identities of the formula: σ_ρ scales with σ_q (twice the noise, twice σ_ρ); the
    rounding adds r²/12 to σ_q² (a resolution r alone gives what noise r/√12 gives); ideal
    sensors make none."""
    loop = prepare(parse_scenario(_data("ur5e_nominal", NOISE), "ur5e"))
    nom = dataclasses.replace(loop.nominal, encoder_resolution=np.zeros(loop.nominal.n))
    q = nom.q_start
    base = residual_noise(nom, 50.0, q)
    assert np.all(base > 0.0)
    twice = dataclasses.replace(nom, noise_std=2.0 * nom.noise_std)
    np.testing.assert_allclose(residual_noise(twice, 50.0, q), 2.0 * base, rtol=1e-12)
    r = 4e-5
    rounding = dataclasses.replace(
        nom, noise_std=np.zeros(nom.n), encoder_resolution=np.full(nom.n, r)
    )
    same = dataclasses.replace(nom, noise_std=np.full(nom.n, r / np.sqrt(12.0)))
    np.testing.assert_allclose(
        residual_noise(rounding, 50.0, q), residual_noise(same, 50.0, q), rtol=1e-12
    )
    ideal = dataclasses.replace(nom, ideal_sensors=True)
    np.testing.assert_array_equal(residual_noise(ideal, 50.0, q), np.zeros(nom.n))


def _twin(name: str) -> tuple[Any, Any]:
    loop = prepare(parse_scenario(_data(name, NOISE), f"{name} fault-free"))
    r = run(loop)
    return r, residual_noise(loop.nominal, 50.0, loop.nominal.q_start)


def _loss_run(name: str, joint: int, time: float, k: float, fdi: dict[str, Any]) -> dict:
    data = _data(name, NOISE, round(time + 0.4, 6))
    data["faults"] = [
        {"joint": joint, "type": "loss_of_effectiveness", "time": time, "effectiveness": k}
    ]
    data["fdi"] = data.get("fdi", {}) | fdi
    m = compute_metrics(simulate(parse_scenario(data, f"{name} k={k} j{joint} {time}")))
    return m["faults"]


@pytest.mark.parametrize(
    ("name", "beyond", "adds"),
    [
        ("panda_nominal", True, True),
        ("ur5e_nominal", False, True),
        # its threshold alone sees every loss the estimate sees: 7 of 12
        ("plain_4dof_nominal", True, False),
    ],
)
def test_a_loss_of_effectiveness_is_seen_and_named_on_the_joints_that_carry_it(
    name: str, beyond: bool, adds: bool
) -> None:
    """k = 0.3 on every joint at 3 times over the path, 1e-5 rad of noise. Read from the
    fault-free twin: the torque the joint was told over the 0.1 s after the fault, as its RMS τ.

    * where the loss's residual (1 − k) τ reaches the threshold θ, every run names it a loss of
      effectiveness on that joint, first, and most (≥ 3/4) within 50 ms (the UR5e carries
      less than 1.4 θ on any joint of its bundled path: no run of it is beyond θ);
    * the effectiveness estimate adds what the threshold alone misses (the same sweep with
      ``effectiveness_time = 0``): it sees at least as many, every one the threshold alone
      saw, and more on the Panda and the UR5e;
    * no run and no twin raises a false alarm.
    """
    twin, sigma = _twin(name)
    assert (compute_metrics(twin).get("faults") or {}).get("false_alarms", 0) == 0
    n = twin.tau_cmd.shape[1]
    duration = float(twin.t[-1])
    strong, seen_on, seen_off, fast = [], set(), set(), 0
    for time in np.linspace(0.4, duration - 0.5, 3):
        t = round(float(time), 3)
        sel = (twin.t >= t) & (twin.t < t + 0.1)
        rms = np.sqrt(np.mean(twin.tau_cmd[sel] ** 2, axis=0))
        for j in range(1, n + 1):
            on = _loss_run(name, j, t, K, {})
            off = _loss_run(name, j, t, K, {"effectiveness_time": 0.0})
            assert on["false_alarms"] == 0 and off["false_alarms"] == 0, (name, j, t)
            f_on, f_off = on["faults"][0], off["faults"][0]
            if f_on["diagnosed_type"] == "loss_of_effectiveness":
                seen_on.add((j, t))
            if f_off["diagnosed_type"] == "loss_of_effectiveness":
                seen_off.add((j, t))
            if (1.0 - K) * rms[j - 1] >= twin.thresholds[j - 1]:
                strong.append((j, t, f_on["diagnosed_type"]))
                fast += bool(f_on["isolated"])
            assert rms[j - 1] > 0.0 and sigma[j - 1] > 0.0
    assert bool(strong) == beyond, (name, strong)
    missed = [s for s in strong if s[2] != "loss_of_effectiveness"]
    assert not missed, f"{name}: losses beyond θ not named: {missed}"
    # bench/weak_faults.py at 4 times: 12/12 (Panda), 6/6 (plain) within 50 ms; 3/4 is the floor
    assert fast >= 0.75 * len(strong), (name, fast, len(strong))
    assert seen_off <= seen_on, f"{name}: seen without the estimate only: {seen_off - seen_on}"
    assert (len(seen_on) > len(seen_off)) == adds, (name, sorted(seen_on), sorted(seen_off))


def test_no_false_alarm_in_the_benchmarks_fault_free_draws() -> None:
    """Every fault-free draw among the fault benchmark's 240 runs of seed 0 (every arm, paths
    that rest and start again, payloads, noise, control periods): no diagnosis at all. Two of
    them (draws 110 and 160, minimum-jerk moves without noise) raised a loss before the
    effectiveness estimate left out the first 1/K_O of motion (static friction takes up the
    torque of a joint at rest, which reads as k = 0)."""
    from ftcontrol.benchmark.draws import draw_scenario

    free = []
    for i in range(240):
        data, drawn = draw_scenario(0, i)
        if drawn["fault_free"]:
            free.append((i, data))
    assert len(free) >= 30
    raised = {}
    for i, data in free:
        r = simulate(parse_scenario(data, f"bench {i}"))
        if r.diagnoses:
            raised[i] = [(d["joint"], d["type"], d["detected_at"]) for d in r.diagnoses]
    assert not raised, raised


def test_effectiveness_below_must_lie_between_zero_and_one() -> None:
    """A bad ``effectiveness_below`` is refused before any work, naming the key."""
    from ftcontrol.errors import ConfigError

    data = _data("scara_nominal", 0.0)
    data["fdi"] = data.get("fdi", {}) | {"effectiveness_below": 1.2}
    with pytest.raises(ConfigError, match="effectiveness_below"):
        prepare(parse_scenario(data, "bad"))
