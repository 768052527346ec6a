"""Is a weak loss of effectiveness seen? A sweep of joints, gains and fault times.

    .venv/bin/python bench/weak_faults.py [--times 6] [--gains 0.3,0.5,0.7] [--noise 2e-5]
                                          [--arms panda_nominal,...]

For each arm's nominal scenario (the fault-tolerant controller, the bundled detector and
supervisor), each joint, each effectiveness k of ``--gains`` and each of ``--times`` fault
times evenly spread over [0.3, T − 0.5] s, a loss of effectiveness, run to 0.4 s after it. The
joint's load is read from the fault-free run of the same scenario and seed (its *twin*): the
RMS of its commanded torque over the 0.1 s after the fault time, in units of the noise floor
σ_ρ (:func:`ftcontrol.blocks.detector.residual_noise`, the residual the
encoders' noise makes) and of the threshold θ. Prints, per arm and load class, how many were
diagnosed on the right joint, named a loss of effectiveness first, within 50 ms of the fault,
and the median delay; and the false alarms of the twins.

A loss is only visible through the torque the drive was told: (k − 1) τ; below 5 σ_ρ it is out
of reach by design (the issue's goal is stated for joints that carry at least that).

Not a test (it asserts nothing): ``tests/test_weak_faults.py`` checks the goal on a coarser
sweep.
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
ARMS = ("panda_nominal", "ur5e_nominal", "plain_4dof_nominal", "scara_nominal")
#: One run: (scenario, joint from 1, effectiveness k (None: the fault-free twin), time [s],
#: noise [rad]).
Task = tuple[str, int, float | None, float, float]
#: Seconds after the fault over which the twin's torque spread is read.
LOAD_WINDOW_S = 0.1
ISOLATION_S = 0.05


def _data(name: str, noise: float) -> dict[str, Any]:
    from ftcontrol.scenario import read_scenario_data

    data = read_scenario_data(ROOT / "scenarios" / f"{name}.toml")
    data.setdefault("sensors", {})["noise_std"] = noise
    data["faults"] = []
    return data


def twin(name: str, noise: float) -> dict[str, Any]:
    """The fault-free run of ``name`` at ``noise``: time [s], commanded torque [N·m] (steps, n),
    thresholds θ and noise floor σ_ρ [N·m] (n,), its false alarms."""
    from ftcontrol.blocks.detector import residual_noise
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import prepare, run

    loop = prepare(parse_scenario(_data(name, noise), f"{name} fault-free"))
    r = run(loop)
    sigma = residual_noise(loop.nominal, 50.0, loop.nominal.q_start)
    alarms = (compute_metrics(r).get("faults") or {}).get("false_alarms", 0)
    return {"t": r.t, "tau": r.tau_cmd, "theta": r.thresholds, "sigma": sigma, "alarms": alarms}


def one_run(task: Task) -> dict[str, Any]:
    """Run ``(scenario, joint, k, time, noise)`` and score its diagnosis of the joint."""
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    name, joint, k, time, noise = task
    data = copy.deepcopy(_data(name, noise))
    data["duration"] = round(time + 0.4, 6)
    data["faults"] = [
        {"joint": joint, "type": "loss_of_effectiveness", "time": time, "effectiveness": k}
    ]
    r = simulate(parse_scenario(data, f"{name}: k = {k} on joint {joint} at {time:.3f} s"))
    m = compute_metrics(r)["faults"]
    f = m["faults"][0]
    return {
        "arm": name,
        "joint": joint,
        "k": k,
        "time": time,
        "noise": noise,
        "named": f.get("diagnosed_type"),
        "delay_s": f.get("diagnosis_delay_s"),
        "false_alarms": m.get("false_alarms", 0),
    }


def tasks(arms: Sequence[str], gains: Sequence[float], times: int, noise: float) -> list[Task]:
    from ftcontrol.scenario import parse_scenario

    """Every (scenario, joint, k, time, noise) of the sweep."""
    out = []
    for name in arms:
        sc = parse_scenario(_data(name, noise), name)
        n = _joints(name)
        for t in np.linspace(0.3, sc.duration - 0.5, times):
            for j in range(1, n + 1):
                for k in gains:
                    out.append((name, j, float(k), round(float(t), 4), noise))
    return out


def _joints(name: str) -> int:
    from ftcontrol.arm import load_arm
    from ftcontrol.scenario import parse_scenario

    sc = parse_scenario(_data(name, 0.0), name)
    return load_arm(sc.model, equip=sc.equip).n


def load_of(tw: dict[str, Any], joint: int, time: float) -> tuple[float, float]:
    """The twin's commanded torque on ``joint`` (from 1) over the load window after
    ``time`` (its RMS), in units of σ_ρ and of θ."""
    sel = (tw["t"] >= time) & (tw["t"] < time + LOAD_WINDOW_S)
    spread = float(np.sqrt(np.mean(tw["tau"][sel, joint - 1] ** 2)))
    sigma = max(float(tw["sigma"][joint - 1]), 1e-12)
    return spread / sigma, spread / float(tw["theta"][joint - 1])


def sweep(
    arms: Sequence[str], gains: Sequence[float], times: int, noise: float, jobs: int = 2
) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Every run of the sweep, scored and with its load, and the twins by arm."""
    work = tasks(arms, gains, times, noise)
    with ProcessPoolExecutor(jobs) as pool:
        twins = dict(zip(arms, pool.map(twin, arms, [noise] * len(arms)), strict=True))
        rows = list(pool.map(one_run, work, chunksize=4))
    for r in rows:
        r["load_sigma"], r["load_theta"] = load_of(twins[r["arm"]], r["joint"], r["time"])
    return rows, twins


#: Load classes: the twin's torque RMS in units of σ_ρ.
CLASSES = ((0.0, 5.0), (5.0, 20.0), (20.0, np.inf))


def summary(rows: list[dict[str, Any]], twins: dict[str, dict[str, Any]]) -> str:
    """The sweep as a Markdown table, per arm, k and load class."""
    lines = [
        "| arm | k | torque RMS / σ_ρ | runs | right joint | named a loss first | "
        "within 50 ms | delay median [ms] | false alarms (runs; twin) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple, list[dict[str, Any]]] = collections.defaultdict(list)
    for r in rows:
        c = next(i for i, (lo, hi) in enumerate(CLASSES) if lo <= r["load_sigma"] < hi)
        groups[(r["arm"], r["k"], c)].append(r)
    for (arm, k, c), rs in sorted(groups.items()):
        lo, hi = CLASSES[c]
        seen = [r for r in rs if r["named"] is not None]
        right = [r for r in seen if r["named"] == "loss_of_effectiveness"]
        fast = [r for r in right if r["delay_s"] <= ISOLATION_S + 1e-9]
        delay = np.median([r["delay_s"] for r in right]) * 1e3 if right else float("nan")
        band = f"≥ {lo:g}" if hi == np.inf else f"{lo:g}–{hi:g}"
        lines.append(
            f"| {arm} | {k:g} | {band} | {len(rs)} | {len(seen)} | {len(right)} | {len(fast)} "
            f"| {delay:.0f} | {sum(r['false_alarms'] for r in rs)}; {twins[arm]['alarms']} |"
        )
    return "\n".join(lines)


def table(times: int = 4, gains: Sequence[float] = (0.3, 0.7), noise: float = 1e-5) -> str:
    """The README's ``weak_faults`` table: the sweep of the spatial and equipped arms of
    :data:`ARMS` at ``times`` fault times per joint, ``gains``, ``noise``."""
    rows, twins = sweep(ARMS[:3], gains, times, noise)
    return summary(rows, twins)


def thresholds_table(arms: Sequence[str] = (*ARMS, "planar_2dof_nominal")) -> str:
    """The README's ``thresholds`` table: per arm, the default thresholds θ_j [N·m] without
    noise and with 2e-5 rad of encoder noise, and the noise floor σ_ρ,j [N·m] at 2e-5 rad
    (:func:`ftcontrol.blocks.detector.residual_noise` at the path's start)."""
    from ftcontrol.blocks.detector import residual_noise
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import prepare

    def fmt(x: np.ndarray) -> str:
        return " / ".join(f"{v:.3g}" for v in x)

    lines = [
        "| arm | θ_j, no noise [N·m] | θ_j, 2e-5 rad [N·m] | σ_ρ,j, 2e-5 rad [N·m] |",
        "|---|---|---|---|",
    ]
    for name in arms:
        quiet = prepare(parse_scenario(_data(name, 0.0), name))
        loud = prepare(parse_scenario(_data(name, 2e-5), name))
        sigma = residual_noise(loud.nominal, 50.0, loud.nominal.q_start)
        lines.append(
            f"| {name} | {fmt(quiet.detector.thresholds)} | {fmt(loud.detector.thresholds)} "
            f"| {fmt(sigma)} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--times", type=int, default=6, help="fault times per joint")
    ap.add_argument("--gains", default="0.3,0.5,0.7", help="effectiveness k, comma-separated")
    ap.add_argument("--noise", type=float, default=0.0, help="encoder noise [rad]")
    ap.add_argument("--arms", default=",".join(ARMS), help="scenario names, comma-separated")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    gains = [float(x) for x in a.gains.split(",")]
    rows, twins = sweep(a.arms.split(","), gains, a.times, a.noise, a.jobs)
    print(f"{len(rows)} runs, encoder noise {a.noise:g} rad")
    print(summary(rows, twins))
    return 0


if __name__ == "__main__":
    sys.exit(main())
