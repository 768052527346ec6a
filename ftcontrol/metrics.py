"""Metrics of a run, computed from its :class:`~ftcontrol.result.SimResult`.

Everything is plain data (floats, lists, dicts) so that it can be written as JSON and compared
between runs. Units are in the key names (``_rad``, ``_mm``, ``_nm`` for N·m, ``_kg``, ``_s``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.result import SimResult


def _rms(x: np.ndarray, axis: int | None = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def _floats(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.atleast_1d(x)]


def tracking_metrics(r: SimResult, rows: slice = slice(None)) -> dict[str, Any]:
    """RMS and maximum joint and Cartesian errors over a window of rows."""
    e = r.q_des[rows] - r.q[rows]
    ex = np.linalg.norm(r.x[rows] - r.x_des[rows], axis=1)
    if len(ex) == 0:
        return {}
    return {
        "joint_rms_error_rad": _floats(_rms(e)),
        "joint_max_error_rad": _floats(np.max(np.abs(e), axis=0)),
        "cartesian_rms_error_mm": 1e3 * float(_rms(ex, None)),
        "cartesian_max_error_mm": 1e3 * float(np.max(ex)),
    }


def torque_metrics(r: SimResult, rows: slice = slice(None)) -> dict[str, Any]:
    """Peak applied torque per joint, its ratio to the limit, and the time saturated."""
    tau = r.tau_applied[rows]
    if len(tau) == 0:
        return {}
    peak = np.max(np.abs(tau), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isfinite(r.tau_limit), peak / r.tau_limit, 0.0)
    return {
        "torque_peak_nm": _floats(peak),
        "torque_peak_over_limit": _floats(ratio),
        "saturated_fraction": _floats(np.mean(r.saturated[rows], axis=0)),
    }


#: Recovery: back within this distance of the path [mm] ...
RECOVERY_BAND_MM = 1.0
#: ... and staying there this long [s].
RECOVERY_DWELL_S = 0.2
#: The steady window starts this long after the fault [s].
STEADY_AFTER_S = 0.3


def recovery_time(t: np.ndarray, err_mm: np.ndarray, t_fault: float) -> float | None:
    """Time from the fault [s] until the error [mm] enters :data:`RECOVERY_BAND_MM` and stays
    there for :data:`RECOVERY_DWELL_S`; None if it never does (within the run)."""
    k = int(np.searchsorted(t, t_fault - 1e-12))
    inside = err_mm[k:] <= RECOVERY_BAND_MM
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    need = max(1, round(RECOVERY_DWELL_S / dt))
    run = 0
    for i, ok in enumerate(inside):
        run = run + 1 if ok else 0
        if run >= need:
            return float(t[k + i - need + 1] - t_fault)
    return None


def fault_metrics(r: SimResult) -> dict[str, Any]:
    """What the faults did and what the detector made of them.

    Returns:
        ``{}`` without faults or detections; else ``injected`` (the truth), ``diagnoses`` (each
        with its detection and diagnosis delays and whether joint and type are right),
        ``false_alarms`` (detections on a joint with no fault on it before), ``missed`` (faults
        never detected), and for the first fault the windows ``before`` and ``after`` it
        (tracking and torques), ``recovery_time_s`` (:func:`recovery_time`),
        ``steady`` (tracking from :data:`STEADY_AFTER_S` after the fault) and
        ``unreachable_fraction`` (of the rows after the fault).
    """
    if not r.faults and not r.diagnoses:
        return {}
    diagnoses = []
    false_alarms = 0
    for dg in r.diagnoses:
        prior = [
            f for f in r.faults if f["joint"] == dg["joint"] and f["time"] <= dg["detected_at"]
        ]
        entry = dict(dg)
        if prior:
            f = prior[-1]
            entry["fault_time"] = f["time"]
            entry["detection_delay_s"] = dg["detected_at"] - f["time"]
            entry["diagnosis_delay_s"] = (
                dg["diagnosed_at"] - f["time"] if dg["diagnosed_at"] is not None else None
            )
            entry["correct"] = dg["type"] == f["type"]
            entry["false_alarm"] = False
        else:
            entry["false_alarm"] = True
            entry["correct"] = False
            false_alarms += 1
        diagnoses.append(entry)
    detected = {(d["joint"]) for d in diagnoses if not d["false_alarm"]}
    missed = [f for f in r.faults if f["joint"] not in detected and f["time"] <= r.t[-1]]
    out: dict[str, Any] = {
        "injected": list(r.faults),
        "diagnoses": diagnoses,
        "false_alarms": false_alarms,
        "missed": missed,
    }
    if not r.faults:
        return out
    t_f = min(f["time"] for f in r.faults)
    k = int(np.searchsorted(r.t, t_f - 1e-12))
    before, after = slice(0, k), slice(k, None)
    ex = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)
    recovery = recovery_time(r.t, ex, t_f)
    steady = slice(int(np.searchsorted(r.t, t_f + STEADY_AFTER_S)), None)
    out.update(
        {
            "first_fault_s": t_f,
            "before": tracking_metrics(r, before) | torque_metrics(r, before),
            "after": tracking_metrics(r, after) | torque_metrics(r, after),
            "recovery_band_mm": RECOVERY_BAND_MM,
            "recovery_dwell_s": RECOVERY_DWELL_S,
            "recovery_time_s": recovery,
            "steady": {"from_s": t_f + STEADY_AFTER_S} | tracking_metrics(r, steady),
            "unreachable_fraction": (
                float(np.mean(~r.reachable[k:])) if len(r.reachable) > k else 0.0
            ),
        }
    )
    return out


def compute_metrics(r: SimResult) -> dict[str, Any]:
    """All metrics of a run.

    Returns:
        A dict with ``run`` (name, model, controller, duration, steps, complete, message,
        wall time, real-time factor, seed), ``tracking`` and ``torques`` over the whole run
        and ``final_window`` (the last 20 % of it), ``parameters`` (final estimates against
        the true masses), ``faults`` (:func:`fault_metrics`) and ``events``.
    """
    duration = float(r.t[-1] + r.dt) if len(r.t) else 0.0
    tail = slice(int(0.8 * len(r.t)), None)
    final = r.phi_hat[-1] if len(r.phi_hat) else np.full(r.n, math.nan)
    err = final - r.phi_true
    return {
        "run": {
            "name": r.scenario.get("name", ""),
            "model": r.arm_name,
            "controller": r.scenario.get("controller", {}).get("kind", ""),
            "duration_s": duration,
            "steps": len(r.t),
            "complete": r.complete,
            "message": r.message,
            "wall_time_s": r.wall_time,
            "real_time_factor": duration / r.wall_time if r.wall_time > 0 else math.inf,
            "seed": r.seed,
        },
        "tracking": tracking_metrics(r),
        "torques": torque_metrics(r),
        "final_window": {"from_s": float(r.t[tail][0]) if len(r.t) else 0.0}
        | tracking_metrics(r, tail),
        "parameters": {
            "names": list(r.param_names),
            "true_kg": _floats(r.phi_true),
            "initial_kg": _floats(r.phi_hat[0]) if len(r.phi_hat) else [],
            "final_kg": _floats(final),
            "final_error_kg": _floats(err),
            "final_relative_error": _floats(err / r.phi_true),
        },
        "faults": fault_metrics(r),
        "events": [
            {"t": e.t, "kind": e.kind, "message": e.message, "joint": e.joint} for e in r.events
        ],
    }


def write_metrics(r: SimResult, path: str | Path) -> Path:
    """Write :func:`compute_metrics` as JSON; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(compute_metrics(r), indent=2, allow_nan=True) + "\n")
    return path
