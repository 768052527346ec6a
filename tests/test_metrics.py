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
