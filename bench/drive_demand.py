"""What the bundled scenarios' desired trajectories ask of the drives: for each distinct
trajectory of each arm, the largest ratio of the torque it needs (the nominal model's inverse
dynamics) to the torque the drive gives at that speed (:mod:`ftcontrol.demand`), and of its
speed to the drive's no-load speed, over every joint and every control instant. The scenario
check refuses a trajectory above :data:`ftcontrol.demand.DEMAND_LIMIT` (torque) or 1 (speed).

    .venv/bin/python bench/drive_demand.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import ftcontrol
from ftcontrol.blocks.reference import build_trajectory
from ftcontrol.demand import DEMAND_LIMIT, available_torque, required_torque
from ftcontrol.drives import DriveParams
from ftcontrol.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def table() -> str:
    """One row per arm and distinct trajectory kind/spec of ``scenarios/``."""
    seen: dict[tuple[str, str], list[str]] = {}
    rows: dict[tuple[str, str], tuple[str, float, float, str]] = {}
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        sc = load_scenario(path)
        if sc.trajectory.kind == "fault_tolerant_redundancy":
            continue  # searched after a lock: not checked
        arm = ftcontrol.load_arm(sc.model, equip=sc.equip)
        key = (arm.name, json.dumps([sc.trajectory.kind, sc.trajectory.spec], default=str))
        seen.setdefault(key, []).append(path.stem)
        if key in rows:
            continue
        tc = sc.simulation.control_period
        t = np.linspace(0.0, sc.duration, round(sc.duration / tc) + 1)
        q, qd, qdd = build_trajectory(sc.trajectory.kind, sc.trajectory.spec, arm).evaluate(t)[:3]
        dp = DriveParams.from_model(arm)
        tau = required_torque(arm, q, qd, qdd)
        ratio = np.abs(tau) / available_torque(dp, tau, qd)
        j = int(np.unravel_index(np.argmax(ratio), ratio.shape)[1])
        speed = float((np.abs(qd) / dp.no_load_speed).max())
        rows[key] = (arm.name, float(ratio.max()), speed, arm.joint_names[j])
    lines = [
        f"| arm | scenarios | torque / envelope, largest (joint) | speed / no-load speed, "
        f"largest | the check (refuses above {DEMAND_LIMIT:g} and 1) |",
        "|---|---|---|---|---|",
    ]
    for key, (arm_name, ratio, speed, joint) in rows.items():
        names = seen[key]
        shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        ok = ratio <= DEMAND_LIMIT and speed <= 1.0
        lines.append(
            f"| {arm_name} | {shown} | {ratio:.2f} ({joint}) | {speed:.2f} "
            f"| {'runs' if ok else 'refused'} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(table())
