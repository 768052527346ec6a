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


def compute_metrics(r: SimResult) -> dict[str, Any]:
    """All metrics of a run.

    Returns:
        A dict with ``run`` (name, model, controller, duration, steps, complete, message,
        wall time, real-time factor, seed), ``tracking`` and ``torques`` over the whole run
        and ``final_window`` (the last 20 % of it), and ``parameters`` (final estimates against
        the true masses).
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
        "events": [
            {"t": e.t, "kind": e.kind, "message": e.message, "joint": e.joint} for e in r.events
        ],
    }


def write_metrics(r: SimResult, path: str | Path) -> Path:
    """Write :func:`compute_metrics` as JSON; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(compute_metrics(r), indent=2, allow_nan=True) + "\n")
    return path
