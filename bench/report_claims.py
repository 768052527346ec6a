"""The README's prose claims, measured: the numbers its sentences quote.

    .venv/bin/python bench/report_claims.py

* a locked joint's drift: the largest |q_j − q_lock| after the lock's equality constraint
  switches on, over every bundled lock scenario (each scenario's own time step), and on the
  SCARA's joint-2 lock with a 0.5 ms step;
* the unfrozen adaptive law (``adapt_while_saturated = true`` on ``scara_nominal``): the
  largest estimate of each mass against its true value, and the final m2;
* after the SCARA's joint-2 lock: the peak and RMS torque of joints 1 and 3 from the fault on,
  fault-tolerant against classic.

This is a report, not a test: it asserts nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftcontrol.scenario import load_scenario, merge, parse_scenario, read_scenario_data
from ftcontrol.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _drift(r) -> float:
    """Largest drift [rad] of the locked joint from its angle at the lock, after the lock."""
    f = r.faults[0]
    j = int(f["joint"])  # SimResult counts joints from 0
    k = int(np.searchsorted(r.t, f["time"]))
    return float(np.max(np.abs(r.q[k:, j] - r.q[k, j])))


def main() -> None:
    drifts = []
    for path in sorted(SCENARIOS.glob("*lock*.toml")):
        r = simulate(load_scenario(path))
        drifts.append((_drift(r), path.stem, r.dt))
    worst = max(drifts)
    print("Locked joint's drift after the lock, every bundled lock scenario:")
    print(f"  largest {worst[0]:.2e} rad ({worst[1]}, time step {worst[2] * 1e3:g} ms)")
    data = read_scenario_data(SCENARIOS / "scara_lock2_ft.toml")
    fine = simulate(parse_scenario(merge(data, {"simulation": {"timestep": 0.0005}})))
    print(f"  scara_lock2_ft with a 0.5 ms step: {_drift(fine):.2e} rad")

    data = read_scenario_data(SCENARIOS / "scara_nominal.toml")
    r = simulate(parse_scenario(merge(data, {"controller": {"adapt_while_saturated": True}})))
    peak = r.phi_hat.max(axis=0) / r.phi_true
    print("\nscara_nominal with adapt_while_saturated = true:")
    print("  largest estimate / true mass: " + ", ".join(
        f"m{i + 1} {p:.2f}x" for i, p in enumerate(peak)))  # fmt: skip
    print(f"  final m2: {r.phi_hat[-1, 1]:.2f} kg (true {r.phi_true[1]:.2f} kg)")

    print("\nscara_lock2: joints 1 and 3 from the fault on [N·m]")
    for name in ("scara_lock2_classic", "scara_lock2_ft"):
        r = simulate(load_scenario(SCENARIOS / f"{name}.toml"))
        after = r.t >= r.faults[0]["time"]
        tau = r.tau_applied[after]
        rms = np.sqrt(np.mean(tau**2, axis=0))
        peak = np.abs(tau).max(axis=0)
        print(f"  {name}: peak {peak[0]:.1f}, {peak[2]:.2f}; RMS {rms[0]:.1f}, {rms[2]:.2f}")


if __name__ == "__main__":
    main()
