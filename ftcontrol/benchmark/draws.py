"""The fault benchmark: many seeded, randomised runs that score a controller and a detector.

:func:`benchmark_runs` draws ``runs`` scenarios (default 240) from a seed. Each one takes a
bundled arm's nominal scenario (``scenarios/scara_nominal.toml`` for 80 % of the runs,
``scenarios/planar_2dof_nominal.toml`` for the rest) and draws

* the fault: none (20 % of the runs), or one of the six types on a random joint at a random
  time in [0.4, 2.0] s, with its parameter (effectiveness 0.1–0.7, a stuck torque of 20–60 %
  of the drive's limit of either sign, a bias of ±0.005–0.03 rad), followed in 15 % of the
  faulty SCARA runs by a lock of another joint 0.3–0.8 s later;
* the trajectory: the scenario's quintic (40 %), a minimum-jerk move to a random goal
  (30 %), or sinusoids of random amplitude and frequency (30 %), drawn again while it is
  beyond the drives' reach (:mod:`ftcontrol.demand`);
* the initial mass estimates: 0.2–3× the nominal (log-uniform);
* the plant: in half the runs an unmodelled payload of up to half the last link's mass;
* the encoders: in half the runs white noise of up to 2e-5 rad;
* the control period: 0.5, 1 or 2 ms.

The same draws serve every controller and detector scored (paired comparisons). The runs go
through the campaign machinery (:func:`ftcontrol.campaign.run_campaign`: parallel, resumable);
:func:`score` reads the table and computes the score (isolation accuracy, detection delays,
false alarms, post-fault RMS, recovery, safe stops), overall and per fault type.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.errors import ConfigError
from ftcontrol.scenario import FAULT_TYPES, new_spelling, read_scenario_data

#: Default number of runs.
DEFAULT_RUNS = 240
#: Fault-free share of the runs.
FAULT_FREE = 0.2
#: The post-fault steady RMS goal [mm] (wherever the path stays reachable).
RMS_GOAL_MM = 2.0
#: The isolation deadline [s].
ISOLATION_DEADLINE_S = 0.05


def scenarios_dir() -> Path:
    """The bundled scenarios: ``scenarios/`` of a checkout, or the copy in a wheel."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "scenarios", here / "_scenarios"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"no scenarios folder beside {here}")


#: The base scenario of each arm, and its share of the runs.
BASES = {
    "scara_3dof": ("scara_nominal.toml", 0.8),
    "planar_2dof": ("planar_2dof_nominal.toml", 0.2),
}


def _arm_facts(model: str) -> dict[str, Any]:
    from ftcontrol.arm import load_arm
    from ftcontrol.drives import DriveParams

    arm = load_arm(model)
    return {
        "n": arm.n,
        "limit": DriveParams.from_model(arm).joint_torque_limit,
        "range": arm.model.jnt_range[: arm.n].copy(),
        "payload": float(arm.model.body("payload").mass[0]),
        "last_mass": float(arm.params.mass[-1]),
    }


def _trajectory(rng: np.random.Generator, base: Mapping[str, Any], n: int, T: float) -> dict:
    """The run's trajectory table, drawn around the base's quintic (its start and spread)."""
    way = np.asarray(base["waypoints"], dtype=float)
    start, lo, hi = way[0], way.min(axis=0), way.max(axis=0)
    centre, spread = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = rng.uniform()
    if u < 0.4:
        return dict(base)
    if u < 0.7:
        goal = centre + spread * rng.uniform(-1.0, 1.0, n)
        return {
            "kind": "minimum_jerk",
            "start": start.tolist(),
            "goal": goal.tolist(),
            "duration": float(rng.uniform(1.0, 2.5)),
        }
    freq = float(rng.uniform(0.2, 0.8))
    amp = spread * rng.uniform(0.3, 0.9, n)
    return {
        "kind": "sinusoids",
        "center": centre.tolist(),
        "amplitudes": [amp.tolist()],
        "frequencies": [freq],
        "phases": [rng.uniform(0.0, 2.0 * math.pi, n).tolist()],
        "ramp": 0.5,
        "length": T,
    }


#: The finest control period a benchmark run draws [s]: a trajectory within the drives at
#: its instants is within them at every coarser period's (a subset of them).
FINEST_PERIOD = 0.0005
#: Draws of a run's trajectory before giving up on one within the drives' reach.
MAX_TRAJECTORY_DRAWS = 50


def _reachable_trajectory(
    rng: np.random.Generator, base: Mapping[str, Any], model: str, n: int, T: float
) -> dict:
    """:func:`_trajectory`, drawn again while it is beyond the drives' reach (the check a
    scenario file gets: :func:`ftcontrol.scenario.drive_reach_excursions`), so that every
    run is one the scenario check accepts."""
    from ftcontrol.arm import load_arm
    from ftcontrol.scenario import _Table, drive_reach_excursions
    from ftcontrol.scenario import _trajectory as trajectory_config

    arm = load_arm(model)
    for _ in range(MAX_TRAJECTORY_DRAWS):
        table = _trajectory(rng, base, n, T)
        cfg = trajectory_config(_Table(copy.deepcopy(table), "trajectory"), n)
        if not drive_reach_excursions(arm, cfg, T, FINEST_PERIOD):
            return table
    raise ConfigError(
        f"benchmark: no trajectory within the drives of {model} in {MAX_TRAJECTORY_DRAWS} draws"
    )


def _fault(rng: np.random.Generator, kind: str, joint: int, time: float, limit: float) -> dict:
    f: dict[str, Any] = {"joint": joint, "type": kind, "time": round(time, 3)}
    if kind == "loss_of_effectiveness":
        f["effectiveness"] = round(float(rng.uniform(0.1, 0.7)), 3)
    elif kind == "stuck":
        f["torque"] = round(float(rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.6) * limit), 2)
    elif kind == "encoder_bias":
        f["bias"] = round(float(rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.03)), 4)
    return f


def draw_scenario(seed: int, index: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run ``index`` of the benchmark of ``seed``: its scenario data and what was drawn."""
    rng = np.random.default_rng([seed, index])
    models = list(BASES)
    model = models[0] if rng.uniform() < BASES[models[0]][1] else models[1]
    base = read_scenario_data(scenarios_dir() / BASES[model][0])
    facts = _arm_facts(model)
    n = facts["n"]
    data = copy.deepcopy(base)
    data["name"] = f"bench_{index:04d}"
    T = float(data["duration"])
    data["trajectory"] = _reachable_trajectory(rng, base["trajectory"], model, n, T)
    mass_factor = float(math.exp(rng.uniform(math.log(0.2), math.log(3.0))))
    ctl = data.setdefault("controller", {})
    ctl.pop("initial_masses", None)
    ctl["mass_factor"] = round(mass_factor, 3)
    payload = None
    if rng.uniform() < 0.5:
        payload = round(facts["payload"] + float(rng.uniform(0.0, 0.5)) * facts["last_mass"], 3)
        data.setdefault("plant", {})["payload_mass"] = payload
    noise = round(float(rng.uniform(0.0, 2e-5)), 7) if rng.uniform() < 0.5 else 0.0
    data.setdefault("sensors", {})["noise_std"] = noise
    tc = float(rng.choice([0.0005, 0.001, 0.002]))
    data["simulation"] = {"timestep": min(0.001, tc), "control_period": tc}
    faults = []
    if rng.uniform() >= FAULT_FREE:
        kind = str(rng.choice(FAULT_TYPES))
        joint = int(rng.integers(1, n + 1))
        t1 = float(rng.uniform(0.4, 2.0))
        faults.append(_fault(rng, kind, joint, t1, float(facts["limit"][joint - 1])))
        if n >= 3 and rng.uniform() < 0.15:
            other = [j for j in range(1, n + 1) if j != joint]
            t2 = t1 + float(rng.uniform(0.3, 0.8))
            if t2 < T - 0.3:
                faults.append(_fault(rng, "lock", int(rng.choice(other)), t2, 0.0))
    data["faults"] = faults
    data = new_spelling(data)  # a base in the old [reconfiguration] spelling
    data.setdefault("supervisor", {})["enabled"] = True
    drawn = {
        "model": model,
        "trajectory": data["trajectory"]["kind"],
        "mass_factor": round(mass_factor, 3),
        "payload_kg": payload,
        "noise_std": noise,
        "control_period": tc,
        "fault_types": [f["type"] for f in faults],
        "fault_free": not faults,
    }
    return data, drawn
