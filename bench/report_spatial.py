"""The spatial arms' figures of the README: the serial chain's verify errors per arm, and the
bundled spatial scenarios' tracking and post-lock errors (one run each, seeded).

    .venv/bin/python bench/report_spatial.py [--states 200]

Prints two Markdown tables. Not a test (it asserts nothing); about a minute on 2 cores.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol import SerialDynamics, load_arm
from ftcontrol.scenario import load_scenario
from ftcontrol.sim import simulate
from ftcontrol.verify import _SERIAL_CHECKS, verify

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("panda_7dof", "ur5e_6dof")
CHECKS = (*_SERIAL_CHECKS, "M: Pinocchio vs MuJoCo", "energy conserved, zero torque")


def _orientation_error(sd: SerialDynamics, r: Any, k: int) -> float:
    """The last link's orientation error |½ Σ_c R_c × R_d,c| [rad] at row k."""
    R, Rd = sd.pose(r.q[k])[1], sd.pose(r.q_des[k])[1]
    return float(np.linalg.norm(0.5 * sum(np.cross(R[:, c], Rd[:, c]) for c in range(3))))


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2))) if len(e) else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=200)
    args = ap.parse_args()
    report = verify(ARMS, n_states=args.states, seed=0)
    by = {(c.model, c.name): c for c in report.checks}
    print(f"Largest relative errors ({args.states} states, seed 0):\n")
    print("| check | " + " | ".join(f"`{a}`" for a in ARMS) + " |")
    print("|---|" + "---:|" * len(ARMS))
    for name in CHECKS:
        cells = [f"{by[(a, name)].max_rel:.1e}" for a in ARMS]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print()
    print("| scenario | RMS before the lock [mm] | RMS from 0.5 s after it [mm] | orientation "
          "RMS after it [mrad] | diagnosis (delay) | safe stop | false alarms | saturated "
          "[ms] |")  # fmt: skip
    print("|---|---:|---:|---:|---|---|---:|---|")
    sds = {a: SerialDynamics(load_arm(a).chain) for a in ARMS}
    for path in sorted([*ROOT.glob("scenarios/panda_*.toml"), *ROOT.glob("scenarios/ur5e_*.toml")]):
        r = simulate(load_scenario(path))
        e = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)
        alarms = sum(1 for ev in r.events if ev.kind == "detection" and "FALSE" in ev.message)
        stop = "yes" if any(ev.kind == "safe_stop" for ev in r.events) else "no"
        sat_ms = r.saturated.sum(axis=0) * r.dt * 1e3
        sat = ", ".join(f"j{j + 1} {ms:.0f}" for j, ms in enumerate(sat_ms) if ms > 0) or "–"
        if not r.faults:
            print(
                f"| `{path.stem}` | {_rms(e):.3f} (whole run) | – | – | – | {stop} | {alarms} "
                f"| {sat} |"
            )
            continue
        tf = r.faults[0]["time"]
        diag = ", ".join(
            f"{d['type']} ({1e3 * (d['diagnosed_at'] - tf):.0f} ms)" for d in r.diagnoses
        )
        rows = np.flatnonzero(r.t > tf + 0.5)[::10]
        eo = _rms(np.array([_orientation_error(sds[r.arm_name], r, k) for k in rows]))
        print(
            f"| `{path.stem}` | {_rms(e[r.t < tf]):.3f} | {_rms(e[r.t > tf + 0.5]):.3f} | "
            f"{1e3 * eo:.2f} | {diag} | {stop} | {alarms} | {sat} |"
        )


if __name__ == "__main__":
    main()
