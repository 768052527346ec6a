"""Detectability limits of the bundled detector, measured: the smallest fault of each kind it
catches on the paper's nominal run.

    .venv/bin/python bench/detectability.py [SCENARIO]

On ``SCENARIO`` (default ``scenarios/scara_nominal.toml``), with the fault-tolerant
controller, every joint in turn gets

* a loss of effectiveness k = 0.95 … 0.1 at 0.5 s and at 1.5 s,
* an encoder bias of 1 count … 0.02 rad (either sign) at 0.5 s,
* a stuck torque of ±50 % of the drive's limit at 0.5 s lasting 1 ms … 200 ms (an intermittent
  fault, ``duration``),

and the table says, per joint, the weakest one *detected* (a diagnosis on that joint after the
fault and within 0.3 s) and the weakest *isolated* (the right type within 50 ms; for a loss of
effectiveness, every k that was). A loss of
effectiveness also gets the torque its joint carried when it came, |τ_j| [N·m], against the
threshold θ_j: its residual is (1 − k) τ_j, seen once it exceeds θ_j. This is a measurement,
not a test: it asserts nothing; the limits hold for this scenario (its torques and speeds).
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import parse_scenario, read_scenario_data
from ftcontrol.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
K_VALUES = (0.95, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)
DURATIONS_MS = (1, 2, 5, 10, 20, 50, 100, 200)
#: A diagnosis later than this after the fault does not count as catching it [s].
HORIZON = 0.3
DEFAULT = ROOT / "scenarios" / "scara_nominal.toml"


def _outcome(base: dict, fault: dict) -> tuple[bool, bool, object]:
    data = copy.deepcopy(base)
    data["faults"] = [fault]
    data.setdefault("reconfiguration", {})["enabled"] = True
    r = simulate(parse_scenario(data, "detectability"))
    m = compute_metrics(r)["faults"]
    j = fault["joint"] - 1
    t_f = fault["time"]
    own = [d for d in r.diagnoses if d["joint"] == j and 0 <= d["detected_at"] - t_f < HORIZON]
    isolated = bool(m["faults"] and m["faults"][0]["isolated"])
    return bool(own), isolated, r


def _weakest(results: list[tuple[object, bool]]) -> str:
    """The last value of an ordered sweep (strongest fault last) from which on every value
    was caught; "none" when the strongest was missed."""
    caught = [v for v, ok in results if ok]
    if not caught:
        return "none"
    first = len(results)
    for i in range(len(results) - 1, -1, -1):
        if not results[i][1]:
            break
        first = i
    return str(results[first][0]) if first < len(results) else "none"


def table(path: str | Path = DEFAULT) -> str:
    """The detectability table of ``path`` (a scenario file) as Markdown (see the module)."""
    base = read_scenario_data(Path(path))
    probe = simulate(parse_scenario(base, "probe"))
    from ftcontrol.arm import load_arm
    from ftcontrol.drives import DriveParams

    arm = load_arm(base["model"])
    limit = DriveParams.from_model(arm).joint_torque_limit
    res = 2 * math.pi / (16384 * 80)  # the bundled encoders' count [rad] (scenario default)
    n = arm.n
    dt = float(probe.t[1] - probe.t[0])
    lines = [
        "| joint | θ_j [N·m] | loss of effectiveness at 0.5 s: weakest k detected / the k "
        "isolated, \\|τ_j\\| [N·m] | at 1.5 s | encoder bias: weakest detected / isolated [rad] "
        "| stuck at ±50 % of the limit: shortest detected [ms] |",  # "\\|": a pipe inside a cell
        "|---|---|---|---|---|---|",
    ]
    theta = None
    for j in range(1, n + 1):
        cells = []
        for t_f in (0.5, 1.5):
            det, iso = [], []
            for k in K_VALUES:
                d, i, r = _outcome(
                    base,
                    {"joint": j, "type": "loss_of_effectiveness", "time": t_f, "effectiveness": k},
                )
                theta = r.thresholds if theta is None else theta
                det.append((k, d))
                iso.append((k, i))
            tau = abs(probe.tau_cmd[round(t_f / dt), j - 1])
            named = ", ".join(str(k) for k, ok in iso if ok) or "none"
            cells.append(f"{_weakest(det)} / {named}, {tau:.1f}")
        det, iso = [], []
        biases = [res * c for c in (1, 2, 4, 8, 16, 64, 256)] + [0.005, 0.01, 0.02]
        for b in biases:
            ok_d = ok_i = True
            for sign in (1.0, -1.0):
                d, i, _ = _outcome(
                    base, {"joint": j, "type": "encoder_bias", "time": 0.5, "bias": sign * b}
                )
                ok_d, ok_i = ok_d and d, ok_i and i
            det.append((f"{b:.2g}", ok_d))
            iso.append((f"{b:.2g}", ok_i))
        cells.append(f"{_weakest(det)} / {_weakest(iso)}")
        stuck = []
        for ms in DURATIONS_MS:
            ok = True
            for sign in (1.0, -1.0):
                d, _, _ = _outcome(
                    base,
                    {
                        "joint": j,
                        "type": "stuck",
                        "time": 0.5,
                        "torque": round(sign * 0.5 * float(limit[j - 1]), 2),
                        "duration": ms / 1e3,
                    },
                )
                ok = ok and d
            stuck.append((ms, ok))
        cells.append(_weakest(stuck))
        lines.append(f"| {j} | {theta[j - 1]:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(path: str = str(DEFAULT)) -> None:
    print(f"## Detectability on `{Path(path).stem}` (fault-tolerant controller)\n")
    print(table(path))
    print(
        "\nA sweep's entry is the weakest fault from which on every stronger one of the sweep "
        "was caught (both signs, for a bias and a stuck torque); `none`: not even the strongest."
    )


if __name__ == "__main__":
    main(*sys.argv[1:2])
