"""The lock-tolerant redundancy resolution: same path, more of it reachable after a lock."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import ftcontrol
from ftcontrol.blocks.reference import build_trajectory
from ftcontrol.kinematics import forward_kinematics_batch
from ftcontrol.redundancy import LockTolerantTrajectory, survival
from ftcontrol.scenario import load_scenario, parse_scenario
from ftcontrol.verify import _fd

SCENARIOS = Path(__file__).parents[1] / "scenarios"


@pytest.fixture(scope="module")
def resolved(scara):
    tc = load_scenario(SCENARIOS / "scara_nominal.toml").trajectory
    base = build_trajectory(tc.kind, tc.spec)
    return base, LockTolerantTrajectory(base, scara.params.length, scara.model.jnt_range)


def test_the_path_is_the_same_and_more_of_it_survives_a_lock(scara, resolved) -> None:
    base, lt = resolved
    l = scara.params.length
    t = lt.times
    qb = base.evaluate(t)[0]
    q, qd, qdd = lt.evaluate(t)
    np.testing.assert_allclose(
        forward_kinematics_batch(l, q), forward_kinematics_batch(l, qb), atol=1e-12
    )
    x = forward_kinematics_batch(l, qb)
    assert survival(l, q, x, t, 0.005) == pytest.approx(lt.survival)
    assert lt.survival > lt.base_survival + 0.1  # measured 0.74 → 0.90
    lo, hi = scara.model.jnt_range.T
    assert np.all(q >= lo) and np.all(q <= hi)
    np.testing.assert_allclose(q[0], qb[0], atol=1e-12)  # it starts where the paper's does
    # at rest, up to the one-sided difference at the grid's edge (measured 7e-5 rad/s)
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-3)
    # the search penalises accelerations beyond 1.5× the base's (a soft bound: 1 % slack);
    # measured 1.09×
    assert np.max(np.abs(qdd)) <= 1.5 * np.max(np.abs(base.evaluate(t)[2])) * 1.01


def test_its_rates_are_the_derivatives_of_its_angles(resolved) -> None:
    _, lt = resolved
    # q̇, q̈ are second-order differences of q on the 1 ms grid, and evaluate() interpolates
    # the table linearly: both agree with a difference of the interpolated q to O(dt²).
    # Measured 2.1e-5 rad/s and 2.6e-4 rad/s² (|q̇| ≤ 4 rad/s, |q̈| ≤ 14 rad/s²); 5× margin.
    for t in (0.4, 1.3, 2.2):
        _, qd, qdd = (a[0] for a in lt.evaluate(np.array([t])))
        np.testing.assert_allclose(
            qd, _fd(lambda h, t=t: lt.evaluate(np.array([t + h]))[0][0], 1e-3), atol=1e-4
        )
        np.testing.assert_allclose(
            qdd, _fd(lambda h, t=t: lt.evaluate(np.array([t + h]))[1][0], 1e-3), atol=1.5e-3
        )


def test_as_a_scenario_trajectory_and_its_errors() -> None:
    data = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())
    data["trajectory"] = {"kind": "fault_tolerant_redundancy", "base": data["trajectory"]}
    sc = parse_scenario(data)
    assert sc.trajectory.kind == "fault_tolerant_redundancy"
    data2 = tomllib.loads((SCENARIOS / "planar_2dof_nominal.toml").read_text())
    data2["trajectory"] = {"kind": "fault_tolerant_redundancy", "base": data2["trajectory"]}
    with pytest.raises(ftcontrol.ConfigError, match="needs a 3-joint arm"):
        parse_scenario(data2)
