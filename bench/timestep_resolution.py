"""How the physics step changes a run's answer, with the drives' electrical dynamics on: the
measurement behind the scenario check that refuses a step longer than 2 L/R of the fastest
drive (:data:`ftcontrol.scenario.MAX_STEP_PER_TIME_CONSTANT`).

    .venv/bin/python bench/timestep_resolution.py [SCENARIO] [--duration 1.0]

Each step runs the scenario (default: the planar arm's nominal one) for ``--duration`` s with
the control period equal to the step and the velocity filter's cutoff at most 0.4 / step (below
its Nyquist frequency). Steps the check refuses are run all the same, through
``dataclasses.replace`` of a parsed scenario (what ``simulate`` takes, unchecked for this), to
show what they would give. Prints the RMS tool-path error of each, and its change against the
finest step.
"""

from __future__ import annotations

import argparse
import dataclasses
import tomllib
from pathlib import Path

from ftcontrol.drives import DriveParams
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import MAX_STEP_PER_TIME_CONSTANT, parse_scenario
from ftcontrol.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
STEPS = (0.0005, 0.001, 0.002, 0.004, 0.008)
DEFAULT = ROOT / "scenarios" / "planar_2dof_nominal.toml"


def table(scenario: str | Path = DEFAULT, duration: float = 1.0) -> str:
    """The markdown table (module docstring) of ``scenario`` run for ``duration`` s."""
    import ftcontrol

    path = Path(scenario).resolve()
    rows = []
    for dt in STEPS:
        data = tomllib.loads(path.read_text())
        data["duration"] = duration
        data["simulation"] = {**data.get("simulation", {}), "timestep": 0.0005,
                              "control_period": 0.0005}  # fmt: skip
        data["sensors"] = {**data.get("sensors", {}), "velocity_cutoff": min(150.0, 0.4 / dt)}
        sc = parse_scenario(data, source=str(path))  # checked at the finest step
        sim = dataclasses.replace(sc.simulation, timestep=dt, control_period=dt)
        r = simulate(dataclasses.replace(sc, simulation=sim))
        rows.append((dt, compute_metrics(r)["tracking"]["cartesian_rms_error_mm"]))
    arm = ftcontrol.load_arm(sc.model, equip=sc.equip)
    tau = DriveParams.from_model(arm).time_constant
    fastest = float(tau[tau > 0].min())
    lines = [
        f"| step [ms] | step / (L/R = {1e3 * fastest:g} ms) | RMS path error [mm] | change "
        "| the check |",
        "|---|---|---|---|---|",
    ]
    ref = rows[0][1]
    for dt, rms in rows:
        ok = dt <= MAX_STEP_PER_TIME_CONSTANT * fastest * (1 + 1e-9)
        lines.append(
            f"| {1e3 * dt:g} | {dt / fastest:.3g} | {rms:.3f} | {100 * (rms / ref - 1):+.1f} % "
            f"| {'runs' if ok else 'refused'} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--duration", type=float, default=1.0)
    args = ap.parse_args()
    print(table(args.scenario, args.duration))


if __name__ == "__main__":
    main()
