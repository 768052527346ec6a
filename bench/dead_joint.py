"""Does a joint whose drive dies fall? A sweep of fault times over the whole path.

    .venv/bin/python bench/dead_joint.py [--times 24] [--noise 2e-5] [--arms panda_nominal,...]

For each arm's nominal scenario (the fault-tolerant controller, the bundled detector and
supervisor), each joint that gravity can move (:func:`ftcontrol.blocks.supervisor
.gravity_moves`) and each of ``--times`` fault times evenly spread over [0.3, T − 0.5] s, a
free swing and a stuck drive (30 % of the drive's limit, against gravity's pull at the
fault), each run to 0.5 s after its fault. Prints, per arm and type, from the plant's truth
(:func:`ftcontrol.metrics.joint_hold`): how far the joint strayed from its plan until it was
held (median, largest), the longest delay until it was held, the runs in which it *fell*
(strayed beyond 0.05 rad of its plan before it was held), those held more than 100 ms after
leaving it (by 5 mrad), the first diagnoses named, and the diagnosis in force 50 ms after
the fault (a revision in time counts).

Not a test (it asserts nothing): ``tests/test_dead_joint.py`` checks the goal on a coarser
sweep. About 4 minutes on 2 idle cores with the loops compiled.
"""

from __future__ import annotations

import argparse
import collections
import copy
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("panda_nominal", "ur5e_nominal", "plain_4dof_nominal")
#: One run of the sweep: (scenario, fault type, joint from 1, fault time [s], noise [rad]).
Task = tuple[str, str, int, float, float]


def _scenario(name: str) -> dict[str, Any]:
    from ftcontrol.scenario import read_scenario_data

    return read_scenario_data(ROOT / "scenarios" / f"{name}.toml")


def one_run(task: Task) -> dict[str, Any]:
    """Run ``(scenario, fault type, joint from 1, time [s], noise [rad])`` and score its joint."""
    from ftcontrol.metrics import ISOLATION_DEADLINE_S, compute_metrics, standing_type
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    name, kind, joint, time, noise = task
    data = copy.deepcopy(_scenario(name))
    data["duration"] = round(time + 0.5, 6)
    data.setdefault("sensors", {})["noise_std"] = noise
    fault: dict[str, Any] = {"joint": joint, "type": kind, "time": time}
    if kind == "stuck":
        fault["torque"] = _stuck_torque(name, joint, time)
    data["faults"] = [fault]
    r = simulate(parse_scenario(data, f"{name}: {kind} of joint {joint} at {time:.3f} s"))
    f = compute_metrics(r)["faults"]["faults"][0]
    return (
        {"arm": name, "type": kind, "joint": joint, "time": time}
        | {
            k: f.get(k)
            for k in (
                "stray_rad",
                "held_after_s",
                "left_plan_after_s",
                "fell",
                "held_late",
                "diagnosed_type",
            )
        }
        | {
            "named_at_deadline": standing_type(
                r.diagnoses, joint - 1, time, time + ISOLATION_DEADLINE_S
            )
        }
    )


def _stuck_torque(name: str, joint: int, time: float) -> float:
    """30 % of the drive's limit, of the sign of gravity's pull on the joint at ``time`` on
    the desired trajectory (a stuck drive that helps gravity: the harder case) [N·m]."""
    import mujoco

    from ftcontrol.arm import load_arm
    from ftcontrol.blocks.reference import build_trajectory
    from ftcontrol.drives import DriveParams
    from ftcontrol.scenario import parse_scenario

    sc = parse_scenario(_scenario(name), name)
    arm = load_arm(sc.model, equip=sc.equip)
    limit = DriveParams.from_model(arm).joint_torque_limit[joint - 1]
    tr = sc.trajectory
    q = build_trajectory(tr.kind, tr.spec, arm).evaluate(np.array([time]))[0]
    d = mujoco.MjData(arm.model)
    d.qpos[: arm.n] = q[0]
    mujoco.mj_forward(arm.model, d)
    pull = -d.qfrc_bias[joint - 1]  # gravity's torque at rest
    return round(float(0.3 * limit * (1.0 if pull >= 0.0 else -1.0)), 3)


def tasks(arms: Sequence[str], times: int, noise: float) -> list[Task]:
    """Every (scenario, type, joint, time, noise) of the sweep."""
    from ftcontrol.arm import load_arm
    from ftcontrol.blocks.supervisor import gravity_moves
    from ftcontrol.scenario import parse_scenario

    out = []
    for name in arms:
        sc = parse_scenario(_scenario(name), name)
        arm = load_arm(sc.model, equip=sc.equip)
        joints = [j + 1 for j in np.flatnonzero(gravity_moves(arm.model, arm.n))]
        for t in np.linspace(0.3, sc.duration - 0.5, times):
            for j in joints:
                for kind in ("free_swing", "stuck"):
                    out.append((name, kind, int(j), round(float(t), 4), noise))
    return out


def summary(rows: list[dict[str, Any]]) -> str:
    """The sweep as a Markdown table, per arm and fault type."""
    lines = [
        "| arm | fault | runs | stray from the plan median / max [rad] | held after: max [ms] "
        "| fell (> 0.05 rad) | held > 100 ms after leaving the plan | first diagnoses "
        "| named 50 ms after the fault |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = collections.defaultdict(list)
    for r in rows:
        groups[(r["arm"], r["type"])].append(r)
    for (arm, kind), rs in groups.items():
        stray = np.array([r["stray_rad"] for r in rs], dtype=float)
        held = [r["held_after_s"] for r in rs]
        never = sum(h is None for h in held)
        late = max((h for h in held if h is not None), default=float("nan"))
        bad = [r for r in rs if r["fell"]]
        named = collections.Counter(str(r["diagnosed_type"]) for r in rs)
        standing = collections.Counter(str(r["named_at_deadline"]) for r in rs)
        lines.append(
            f"| {arm} | {kind} | {len(rs)} | {np.median(stray):.4f} / {stray.max():.4f} | "
            f"{1e3 * late:.0f}{f' ({never} never)' if never else ''} | {len(bad)}"
            + (": " + ", ".join(f"j{r['joint']} {r['time']:.2f} s" for r in bad[:4]) if bad else "")
            + f" | {sum(bool(r['held_late']) for r in rs)}"
            + " | "
            + ", ".join(f"{k} {v}" for k, v in named.most_common())
            + " | "
            + ", ".join(f"{k} {v}" for k, v in standing.most_common())
            + " |"
        )
    return "\n".join(lines)


def sweep(arms: Sequence[str], times: int, noise: float, jobs: int = 2) -> list[dict[str, Any]]:
    """Every run of the sweep (:func:`tasks`), scored (:func:`one_run`), in ``jobs`` processes."""
    work = tasks(arms, times, noise)
    if jobs <= 1:
        return [one_run(t) for t in work]
    with ProcessPoolExecutor(jobs) as pool:
        return list(pool.map(one_run, work, chunksize=4))


def table(times: int = 6) -> str:
    """The README's ``dead_joint`` table: the sweep of :data:`ARMS` at ``times`` fault times
    per joint, noise-free and with 2e-5 rad of encoder noise, one row per arm, type and noise."""
    rows = []
    for noise in (0.0, 2e-5):
        rows += [r | {"arm": f"{r['arm']}, noise {noise:g}"} for r in sweep(ARMS, times, noise)]
    return summary(rows)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--times", type=int, default=24, help="fault times per joint")
    ap.add_argument("--noise", type=float, default=0.0, help="encoder noise [rad]")
    ap.add_argument("--arms", default=",".join(ARMS), help="scenario names, comma-separated")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    rows = sweep(a.arms.split(","), a.times, a.noise, a.jobs)
    print(f"{len(rows)} runs, encoder noise {a.noise:g} rad")
    print(summary(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
