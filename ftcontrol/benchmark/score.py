"""The benchmark's score."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from ftcontrol.benchmark.draws import RMS_GOAL_MM
from ftcontrol.scenario import FAULT_TYPES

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
