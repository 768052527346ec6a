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
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.campaign import BLOCKS_KEY, Campaign, RunSpec, build_scenario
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


def benchmark_runs(
    seed: int = 0,
    runs: int = DEFAULT_RUNS,
    *,
    controller: str | None = None,
    detector: str | None = None,
    classic: bool = False,
    blocks: Mapping[str, Mapping[str, Any]] | None = None,
) -> Campaign:
    """The benchmark's runs as a campaign (for :func:`ftcontrol.campaign.run_campaign`).

    Args:
        seed: Seed of every draw (and of each run's own seed).
        runs: Number of runs (≥ 1).
        controller, detector: Kinds to score instead of the bases' (a bundled name or a
            plug-in's ``module:Class``), with parameters from ``blocks[kind]`` (or the kind's
            defaults).
        classic: Score the classic controller (no reconfiguration).
        blocks: Parameter tables by kind.

    Raises:
        ConfigError: A bad count, kind or parameter table; every run's scenario is validated.
    """
    from ftcontrol.scenario import parse_scenario

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"--runs must be a whole number ≥ 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--seed must be a whole number ≥ 0, got {seed!r}")
    values: dict[str, Any] = {}
    if controller is not None:
        values["controller_kind"] = controller
    if detector is not None:
        values["detector_kind"] = detector
    specs = []
    tables = {k: dict(v) for k, v in (blocks or {}).items()}
    used: set[str] = set()
    for i in range(runs):
        data, drawn = draw_scenario(seed, i)
        data["seed"] = int(np.random.SeedSequence([seed, i]).generate_state(1)[0] % 2**31)
        data[BLOCKS_KEY] = copy.deepcopy(tables)
        scenario = build_scenario(data, values)
        # a table for the kind a section already has tunes that block (the base's own keys
        # are overridden); one for a swapped-in kind was applied by build_scenario
        for section, default in (("controller", None), ("fdi", "momentum")):
            kind = scenario.get(section, {}).get("kind", default)
            if kind in tables:
                used.add(kind)
                scenario[section] = scenario.get(section, {}) | copy.deepcopy(tables[kind])
        if classic:
            scenario["supervisor"]["enabled"] = False
        try:
            parse_scenario(scenario, f"benchmark run {i}")
        except ConfigError as exc:
            raise ConfigError(f"benchmark run {i}: {exc}") from None
        run_values = {f"bench.{k}": v for k, v in drawn.items()} | values | {"classic": classic}
        run_id = hashlib.sha1(json.dumps(scenario, sort_keys=True).encode()).hexdigest()[:12]
        specs.append(RunSpec(i, run_id, run_values, scenario))
    unused = sorted(set(tables) - used)
    if unused:
        ran = f"controller: {controller or 'adaptive'}, detector: {detector or 'momentum'}"
        raise ConfigError(
            f"--params: blocks.{unused[0]!r} is not the kind of any block the benchmark runs "
            f"({ran}); name it with --controller or --detector"
        )
    name = "fault_benchmark" + ("_classic" if classic else "")
    return Campaign(name, "ftcontrol.benchmark", {}, seed, runs, {}, {}, {}, runs, specs)


# -- the score --------------------------------------------------------------------------------


def _pct(a: int, b: int) -> float | None:
    return 100.0 * a / b if b else None


def _quantile(x: list[float], q: float) -> float | None:
    return float(np.quantile(x, q)) if x else None


def _faults(row: Mapping[str, Any]) -> list[dict[str, Any]]:
    return json.loads(row.get("faults_json") or "[]")


def score(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The benchmark's score from its table (:func:`ftcontrol.campaign.result_row` rows).

    Returns:
        ``overall`` and ``by_type``: runs, failed runs, faults, isolated (right joint and type
        within 50 ms) [%], detection delay median and p95 [ms], false alarms per run (and in
        the fault-free runs), post-fault steady RMS median and p95 [mm] and the share of the
        runs within 2 mm (over the faulty runs that did not stop, on the rows whose target was
        reachable), recovery median [s], safe stops.
    """
    ok = [r for r in rows if r.get("status") == "ok"]
    out: dict[str, Any] = {"runs": len(rows), "failed": len(rows) - len(ok)}

    def block(rs: list[dict[str, Any]], kind: str | None) -> dict[str, Any]:
        faults = []
        for r in rs:
            for f in json.loads(r.get("faults_json") or "[]"):
                if f.get("after_safe_stop"):
                    continue  # the arm was coming to rest under its brakes: not scored
                if kind is None or f["type"] == kind:
                    faults.append(f)
        isolated = sum(1 for f in faults if f["isolated"])
        correct = sum(1 for f in faults if f["correct"])
        delays = [
            1e3 * f["detection_delay_s"] for f in faults if f["detection_delay_s"] is not None
        ]
        faulty = [r for r in rs if r.get("n_faults", 0) > 0]
        moving = [r for r in faulty if r.get("safe_stop_s") is None]
        rms = [
            r["steady_cartesian_rms_error_mm"]
            for r in moving
            if r.get("steady_cartesian_rms_error_mm") is not None
        ]
        rec = [r["recovery_time_s"] for r in moving if r.get("recovery_time_s") is not None]
        free = [r for r in rs if r.get("n_faults", 0) == 0]
        return {
            "runs": len(rs),
            "faults": len(faults),
            "isolated_pct": _pct(isolated, len(faults)),
            "right_type_pct": _pct(correct, len(faults)),
            "missed": sum(1 for f in faults if f["diagnosed_type"] is None),
            "detection_delay_median_ms": _quantile(delays, 0.5),
            "detection_delay_p95_ms": _quantile(delays, 0.95),
            "false_alarms_per_run": float(np.mean([r["false_alarms"] for r in rs])) if rs else None,
            "fault_free_runs": len(free),
            "fault_free_runs_with_alarm": sum(1 for r in free if r["false_alarms"] > 0),
            "steady_rms_median_mm": _quantile(rms, 0.5),
            "steady_rms_p95_mm": _quantile(rms, 0.95),
            "steady_rms_within_goal_pct": _pct(sum(1 for x in rms if x <= RMS_GOAL_MM), len(rms)),
            "recovered_pct": _pct(len(rec), len(moving)),
            "recovery_median_s": _quantile(rec, 0.5),
            "safe_stops": sum(1 for r in faulty if r.get("safe_stop_s") is not None),
        }

    out["overall"] = block(ok, None)
    by_type: dict[str, Any] = {}
    for kind in FAULT_TYPES:
        rs = [r for r in ok if any(f["type"] == kind for f in _faults(r))]
        by_type[kind] = block(rs, kind)
    by_type["none"] = block([r for r in ok if r.get("n_faults", 0) == 0], None)
    out["by_type"] = by_type
    return out


def _fmt(x: Any, spec: str) -> str:
    return "–" if x is None else format(x, spec)


def score_table(s: Mapping[str, Any], label: str = "") -> str:
    """The score as a Markdown table (one row per fault type, then all)."""
    head = (
        "| fault | runs | faults | isolated ≤ 50 ms [%] | right type [%] | missed | detection "
        "median / p95 [ms] | false alarms / run | steady RMS median / p95 [mm] | ≤ 2 mm [%] | "
        "recovered [%] | safe stops |"
    )
    rows = [head, "|" + "---|" * 12]
    items = [*s["by_type"].items(), ("all", s["overall"])]
    for kind, b in items:
        rows.append(
            f"| {kind} | {b['runs']} | {b['faults']} | {_fmt(b['isolated_pct'], '.0f')} | "
            f"{_fmt(b['right_type_pct'], '.0f')} | {b['missed']} | "
            f"{_fmt(b['detection_delay_median_ms'], '.0f')} / "
            f"{_fmt(b['detection_delay_p95_ms'], '.0f')} | "
            f"{_fmt(b['false_alarms_per_run'], '.2f')} | {_fmt(b['steady_rms_median_mm'], '.2f')}"
            f" / {_fmt(b['steady_rms_p95_mm'], '.1f')} | "
            f"{_fmt(b['steady_rms_within_goal_pct'], '.0f')} | {_fmt(b['recovered_pct'], '.0f')}"
            f" | {b['safe_stops']} |"
        )
    title = f"{label}: " if label else ""
    o = s["overall"]
    foot = (
        f"\n{title}{s['runs']} runs ({s['failed']} failed); fault-free runs with a false alarm: "
        f"{o['fault_free_runs_with_alarm']} of {o['fault_free_runs']}."
    )
    return "\n".join(rows) + "\n" + foot + "\n"
