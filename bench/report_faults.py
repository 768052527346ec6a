"""Fault-tolerance report: the issue's goals, measured, as Markdown tables.

    .venv/bin/python bench/report_faults.py

Part 1 runs the six lock scenarios of ``scenarios/`` (joint 1, 2 or 3 locked at 0.5 s, classic
and fault-tolerant) and reports detection and diagnosis delays, recovery time (back within
1 mm of the path for 0.2 s), post-fault RMS and maximum Cartesian error, the steady RMS (from
0.3 s after the fault), the unreachable fraction and the post-fault torque peaks. Part 2 runs
one fault of every type on the nominal scenario and reports what the detector concluded. This
is a report, not a test: it asserts nothing.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from ftcontrol.blocks import ACCOMMODATIONS
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario, parse_scenario
from ftcontrol.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

#: Cases of every fault type (those of tests/test_faults.py), on scara_nominal.
FAULT_CASES = [
    {"joint": 2, "type": "lock", "time": 0.5},
    {"joint": 1, "type": "free_swing", "time": 0.5},
    {"joint": 2, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.3},
    {"joint": 3, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.2},
    {"joint": 1, "type": "loss_of_effectiveness", "time": 0.5, "effectiveness": 0.5},
    {"joint": 2, "type": "stuck", "time": 0.5, "torque": 10.0},
    {"joint": 3, "type": "stuck", "time": 1.0, "torque": -4.0},
    {"joint": 2, "type": "encoder_bias", "time": 0.5, "bias": 0.01},
    {"joint": 2, "type": "encoder_frozen", "time": 0.5},
    {"joint": 3, "type": "encoder_frozen", "time": 0.5},
]


def _mm(x: float | None) -> str:
    return "– (stopped)" if x is None else f"{x:.2f} mm"


def _ms(x: float | None) -> str:
    return "–" if x is None else f"{1e3 * x:.0f}"


def lock_table() -> str:
    rows = [
        "| scenario | detection [ms] | diagnosis [ms] | recovery [s] | RMS after [mm] | max after "
        "[mm] | steady RMS [mm] | unreachable | torque peaks after [N·m] | safe stop | "
        "false alarms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for joint in (2, 1, 3):
        for mode in ("classic", "ft"):
            name = f"scara_lock{joint}_{mode}"
            m = compute_metrics(simulate(load_scenario(SCENARIOS / f"{name}.toml")))["faults"]
            first = next((d for d in m["diagnoses"] if not d["false_alarm"]), None)
            det = first["detection_delay_s"] if first else None
            dia = first["diagnosis_delay_s"] if first else None
            rec = m["recovery_time_s"]
            after, steady = m["after"], m["steady"]
            peaks = ", ".join(f"{x:.1f}" for x in after["torque_peak_nm"])
            unreachable = 100 * after["unreachable_fraction"]
            rows.append(
                f"| `{name}` | {_ms(det)} | {_ms(dia)} | {'never' if rec is None else f'{rec:.2f}'}"
                f" | {after['cartesian_rms_error_mm']:.2f} | {after['cartesian_max_error_mm']:.1f}"
                f" | {_mm(steady.get('cartesian_rms_error_mm'))} | {unreachable:.0f} %"
                f" | {peaks} | {'yes' if m['safe_stop'] else 'no'} | {m['false_alarms']} |"
            )
    return "\n".join(rows)


def fault_table() -> str:
    base = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())
    rows = [
        "| fault | detected after [ms] | diagnosed as | parameter: first / final | then | "
        "accommodation at the end | steady RMS [mm] | false alarms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case in FAULT_CASES:
        data = copy.deepcopy(base)
        data["faults"] = [case]
        data["reconfiguration"] = {"enabled": True}
        r = simulate(parse_scenario(data, "report"))
        m = compute_metrics(r)["faults"]
        first = next((d for d in m["diagnoses"] if not d["false_alarm"]), None)
        value = {k: v for k, v in case.items() if k not in ("joint", "type", "time")}
        label = f"joint {case['joint']} {case['type']}" + (f" {value}" if value else "")
        mode = ACCOMMODATIONS[r.mode[-1, case["joint"] - 1]]
        steady = "– (stopped)" if m["safe_stop"] else _mm(m["steady"].get("cartesian_rms_error_mm"))
        if first is None:
            rows.append(
                f"| {label} | not detected | – | – | – | {mode} | {steady} | {m['false_alarms']} |"
            )
            continue
        own = [d for d in r.diagnoses if d["joint"] == case["joint"] - 1]
        then = ", ".join(f"{d['type']} at {d['diagnosed_at']:.3f} s" for d in own[1:]) or "–"
        rows.append(
            f"| {label} | {_ms(first['detection_delay_s'])} | {first['type']}"
            f"{'' if first['correct'] else ' (wrong)'} | {first['parameter']:.4g} / "
            f"{own[0]['final_parameter']:.4g} | {then} | {mode} | {steady} | "
            f"{m['false_alarms']} |"
        )
    return "\n".join(rows)


def main() -> None:
    print("## Locks at 0.5 s, classic and fault-tolerant\n")
    print(lock_table())
    print("\n## One fault of every type (scara_nominal, fault-tolerant controller)\n")
    print(fault_table())


if __name__ == "__main__":
    main()
