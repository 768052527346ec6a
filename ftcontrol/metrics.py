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


#: Recovery: back within this distance of the path [mm] for good ...
RECOVERY_BAND_MM = 1.0
#: ... and shown to stay there at least this long before the window ends [s].
RECOVERY_DWELL_S = 0.2
#: The steady window starts this long after the last fault [s].
STEADY_AFTER_S = 0.3
#: A fault counts as isolated when its diagnosis (right joint, right type) comes this soon [s].
ISOLATION_DEADLINE_S = 0.05


def recovery_time(
    t: np.ndarray,
    err_mm: np.ndarray,
    t_fault: float,
    t_end: float | None = None,
    band_mm: float | np.ndarray = RECOVERY_BAND_MM,
) -> float | None:
    """Time from the fault [s] to the *last* entry of the error [mm] (T,) into the band
    ``band_mm`` [mm] (a number, or one per row (T,): the benchmark's band relative to a
    fault-free run), after which it stays inside to ``t_end`` (default: the end of the run); 0
    when it never left. None when it is outside at ``t_end``, or entered less than
    :data:`RECOVERY_DWELL_S` before it (not shown to stay)."""
    k = int(np.searchsorted(t, t_fault - 1e-12))
    e = len(t) if t_end is None else int(np.searchsorted(t, t_end - 1e-12))
    band = np.broadcast_to(np.asarray(band_mm, dtype=float), np.shape(err_mm))
    inside = err_mm[k:e] <= band[k:e]
    if len(inside) == 0 or not inside[-1]:
        return None
    out = np.flatnonzero(~inside)
    first_in = 0 if len(out) == 0 else int(out[-1]) + 1
    if t[e - 1] - t[k + first_in] < RECOVERY_DWELL_S - 1e-9:
        return None
    return float(t[k + first_in] - t_fault) if len(out) else 0.0


def safe_stop_metrics(r: SimResult) -> dict[str, Any] | None:
    """When the supervisor began a safe stop, when the arm was at rest (every joint slower
    than 0.01 rad/s), and the torques of the halt against the limits; None without one."""
    from ftcontrol.blocks.protocol import ACC_SAFE_STOP

    if len(r.mode) == 0:
        return None
    rows = np.flatnonzero(np.any(r.mode == ACC_SAFE_STOP, axis=1))
    if len(rows) == 0:
        return None
    a = int(rows[0])
    still = np.flatnonzero(np.all(np.abs(r.qd[a:]) < 0.01, axis=1))
    rest = a + int(still[0]) if len(still) else None
    halt = slice(a, rest + 1 if rest is not None else None)
    return {
        "started_s": float(r.t[a]),
        "at_rest_s": float(r.t[rest]) if rest is not None else None,
        "halt_s": float(r.t[rest] - r.t[a]) if rest is not None else None,
        **torque_metrics(r, halt),
    }


#: Fault types that leave a joint without a working drive: it must be held (a lock holds itself).
DRIVE_LOST = ("free_swing", "stuck")
#: A joint is *held* once its true angle stays within this of where it came to rest [rad].
HELD_TOLERANCE_RAD = 1e-3
#: A dead joint has *left its plan* once its true angle is this far from the desired one [rad].
LEFT_PLAN_RAD = 0.005
#: The goal for a dead joint: at most this far from its plan [rad] (beyond it: it *fell*),
#: held within this of leaving it [s].
DEAD_STRAY_RAD = 0.05
DEAD_HOLD_S = 0.1


def joint_hold(r: SimResult, joint: int, time: float) -> dict[str, float | None]:
    """What joint ``joint`` (an index from 0, as in :class:`SimResult`) did after losing its
    drive at ``time`` [s], from the plant's truth (its true angle q against the desired
    trajectory q_des, the plan before any re-planning):

    * ``held_after_s``: the delay to the instant from which its angle stays within
      :data:`HELD_TOLERANCE_RAD` of that instant's to the end (None: it never settles, or
      settles less than 50 ms before the end, too late to tell);
    * ``stray_rad``: the largest |q − q_des| from the fault to that instant (to the end if
      never held): how far it strayed from its plan before it was held;
    * ``left_plan_after_s``: the delay to the first instant |q − q_des| exceeded
      :data:`LEFT_PLAN_RAD` (None: never, before it was held: a joint carrying no load
      coasts along its plan, and nothing can see that its drive died);
    * ``fell``: it strayed more than :data:`DEAD_STRAY_RAD` from its plan before it was held
      (a joint that coasts along its plan is not falling, however late it is held);
    * ``held_late``: it left its plan and was held more than :data:`DEAD_HOLD_S` after that,
      or never.
    """
    k = int(np.searchsorted(r.t, time - 1e-12))
    q = r.q[k:, joint]
    if len(q) == 0:
        return {"held_after_s": None, "stray_rad": None, "left_plan_after_s": None,
                "fell": None, "held_late": None}  # fmt: skip
    # held from the first row i whose angle's range over q[i:] is within the tolerance
    hi = np.maximum.accumulate(q[::-1])[::-1]  # max of q[i:]
    lo = np.minimum.accumulate(q[::-1])[::-1]
    still = np.flatnonzero((hi - lo) <= HELD_TOLERANCE_RAD)
    held = None
    if len(still) and r.t[-1] - r.t[k + int(still[0])] >= 0.05 - 1e-9:
        held = int(still[0])
    stop = len(q) if held is None else held + 1
    off = np.abs(q[:stop] - r.q_des[k : k + stop, joint])
    left = np.flatnonzero(off > LEFT_PLAN_RAD)
    stray = float(np.max(off))
    held_s = None if held is None else float(r.t[k + held] - time)
    left_s = float(r.t[k + int(left[0])] - time) if len(left) else None
    late = left_s is not None and (held_s is None or held_s - left_s > DEAD_HOLD_S + 1e-9)
    return {
        "held_after_s": held_s,
        "stray_rad": stray,
        "left_plan_after_s": left_s,
        "fell": bool(stray > DEAD_STRAY_RAD),
        "held_late": bool(late),
    }


def standing_type(diagnoses: list[dict], joint: int, since: float, at: float) -> str | None:
    """The diagnosis of ``joint`` in force at time ``at`` [s] among those detected at or after
    ``since`` [s] (a fault's onset): the type of the last one made by then and not yet ended
    (withdrawn or revised), or None.

    Args:
        diagnoses: :attr:`SimResult.diagnoses`, or :func:`fault_metrics`'s ``diagnoses``.
    """
    standing = None
    for dg in diagnoses:
        if dg["joint"] != joint or dg["detected_at"] < since - 1e-12:
            continue
        if dg["diagnosed_at"] > at + 1e-9:
            continue
        ended = dg.get("ended_at")
        if ended is None or ended > at + 1e-9:
            standing = dg["type"]
    return standing


def fault_metrics(r: SimResult) -> dict[str, Any]:
    """What the faults did and what the detector and the supervisor made of them.

    Returns:
        ``{}`` without faults or diagnoses; else

        * ``injected`` (the truth) and ``faults``: per injected fault, the first diagnosis
          of its joint detected at or after it — its type, whether it is right, the detection
          and diagnosis delays; ``isolation_delay_s``, the time to the first diagnosis of the
          right type (a revision included), and ``isolated``: the diagnosis in force
          :data:`ISOLATION_DEADLINE_S` after the onset names the right type
          (:func:`standing_type`: a wrong first diagnosis revised in time counts, a right
          one renamed or withdrawn by then does not; ``isolated_first``: the first diagnosis
          named it in time, the definition before revisions counted); for a drive lost
          (:data:`DRIVE_LOST`) also how far the joint strayed and when it was held
          (:func:`joint_hold`);
        * ``diagnoses``: every diagnosis made (withdrawn ones included), each marked
          ``false_alarm`` when its joint had no fault at its detection, ``correct`` when it
          names the joint's last fault;
        * ``false_alarms`` (their count: a withdrawn false alarm still counts), ``missed``;
        * for the first fault, ``before`` and ``after`` (tracking and torques);
        * ``steady``: tracking from :data:`STEADY_AFTER_S` after the last fault, to the end
          or to a safe stop, over the rows whose target the arm could reach
          (``steady_reachable_fraction`` of that window);
        * ``recovery_time_s`` (:func:`recovery_time` after the last fault, to the end or the
          safe stop), ``after.unreachable_fraction`` (rows after the first fault),
          ``after.off_path_s`` (the time [s] the target was out of reach from the first fault
          to the end or the safe stop: the time the arm waited off the path) and
          ``safe_stop`` (:func:`safe_stop_metrics`).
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
        if dg.get("revises"):  # the same alarm, its diagnosis revised: not a new one
            same = [d for d in diagnoses if d["joint"] == dg["joint"]]
            entry["false_alarm"] = bool(same and same[-1]["false_alarm"])
            entry["correct"] = bool(prior) and dg["type"] == prior[-1]["type"]
            diagnoses.append(entry)
            continue
        if prior:
            f = prior[-1]
            entry["fault_time"] = f["time"]
            entry["detection_delay_s"] = dg["detected_at"] - f["time"]
            entry["diagnosis_delay_s"] = dg["diagnosed_at"] - f["time"]
            entry["correct"] = dg["type"] == f["type"]
            entry["false_alarm"] = False
        else:
            entry["false_alarm"] = True
            entry["correct"] = False
            false_alarms += 1
        diagnoses.append(entry)
    stop = safe_stop_metrics(r)
    per_fault = []
    t_last_row = float(r.t[-1]) if len(r.t) else -math.inf  # no rows: no fault happened
    for f in r.faults:
        if f["time"] > t_last_row:
            continue
        later = [d for d in diagnoses if d["joint"] == f["joint"] and d["detected_at"] >= f["time"]]
        first = later[0] if later else None
        entry = {"joint": f["joint"], "type": f["type"], "time": f["time"]}
        # a fault after a safe stop began meets an arm coming to rest under its brakes: not
        # scored as detected or missed
        entry["after_safe_stop"] = bool(stop and f["time"] >= stop["started_s"])
        if first is None:
            entry |= {"diagnosed_type": None, "correct": False, "isolated": False,
                      "isolated_first": False, "detection_delay_s": None,
                      "diagnosis_delay_s": None, "isolation_delay_s": None}  # fmt: skip
        else:
            right = [d for d in later if d["type"] == f["type"]]
            at = min(f["time"] + ISOLATION_DEADLINE_S, t_last_row)
            entry |= {
                "diagnosed_type": first["type"],
                "correct": first["type"] == f["type"],
                "isolated": standing_type(later, f["joint"], f["time"], at) == f["type"],
                # the definition before revisions counted: the first diagnosis, in time
                "isolated_first": first["type"] == f["type"]
                and first["diagnosed_at"] - f["time"] <= ISOLATION_DEADLINE_S + 1e-9,
                "detection_delay_s": first["detected_at"] - f["time"],
                "diagnosis_delay_s": first["diagnosed_at"] - f["time"],
                "isolation_delay_s": right[0]["diagnosed_at"] - f["time"] if right else None,
            }
        if f["type"] in DRIVE_LOST:
            entry |= joint_hold(r, f["joint"], f["time"])
        per_fault.append(entry)
    missed = [f for f in per_fault if f["diagnosed_type"] is None and not f["after_safe_stop"]]
    out: dict[str, Any] = {
        "injected": list(r.faults),
        "faults": per_fault,
        "diagnoses": diagnoses,
        "false_alarms": false_alarms,
        "missed": missed,
    }
    out["safe_stop"] = stop
    if not r.faults:
        return out
    t_f = min(f["time"] for f in r.faults)
    t_last = max(f["time"] for f in r.faults)
    k = int(np.searchsorted(r.t, t_f - 1e-12))
    before, after = slice(0, k), slice(k, None)
    ex = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)
    t_end = stop["started_s"] if stop else None
    recovery = None if stop else recovery_time(r.t, ex, t_last, t_end)
    a = int(np.searchsorted(r.t, t_last + STEADY_AFTER_S))
    b = len(r.t) if t_end is None else int(np.searchsorted(r.t, t_end))
    window = np.arange(a, max(a, b))
    reach = window[r.reachable[window]] if len(window) else window
    steady = {"from_s": t_last + STEADY_AFTER_S}
    if len(reach):
        steady |= tracking_metrics(r, reach)
    steady["reachable_fraction"] = float(len(reach) / len(window)) if len(window) else None
    out.update(
        {
            "first_fault_s": t_f,
            "before": tracking_metrics(r, before) | torque_metrics(r, before),
            "after": tracking_metrics(r, after)
            | torque_metrics(r, after)
            | {
                "unreachable_fraction": (
                    float(np.mean(~r.reachable[k:])) if len(r.reachable) > k else 0.0
                ),
                # time the target was out of reach before a stop (the reference waits at the
                # boundary of the reach; after a stop the arm is at rest, off the path by design)
                "off_path_s": float(np.count_nonzero(~r.reachable[k:b])) * r.dt,
            },
            "recovery_band_mm": RECOVERY_BAND_MM,
            "recovery_dwell_s": RECOVERY_DWELL_S,
            "recovery_time_s": recovery,
            "steady": steady,
        }
    )
    return out


def blocks_metrics(r: SimResult) -> dict[str, Any]:
    """The deciding blocks that ran (:attr:`SimResult.blocks`: per role its ``kind`` and
    ``params``), the detector's with its ``residual_unit`` and ``thresholds`` θ (n,) in that
    unit; {} for a result saved before the blocks were recorded."""
    out = {role: dict(entry) for role, entry in r.blocks.items()}
    if "detector" in out:
        out["detector"]["residual_unit"] = r.residual_unit
        out["detector"]["thresholds"] = _floats(np.asarray(r.thresholds, dtype=float))
    return out


def compute_metrics(r: SimResult) -> dict[str, Any]:
    """All metrics of a run; a run without rows (a block failed in its first step) has
    empty ``tracking``, ``torques`` and ``final_window`` measures, but every section.

    Returns:
        A dict with ``run`` (name, model, controller, duration, steps, complete, message,
        wall time, real-time factor, seed), ``blocks`` (:func:`blocks_metrics`), ``tracking``
        and ``torques`` over the whole run and ``final_window`` (the last 20 % of it),
        ``parameters`` (final estimates against the true masses), ``faults``
        (:func:`fault_metrics`) and ``events``.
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
            # a trajectory run although it leaves a joint's range (an explicit override)
            "outside_joint_range": bool(r.events_of("outside_range")),
            "beyond_drive_limits": bool(r.events_of("beyond_drives")),
        },
        "blocks": blocks_metrics(r),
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


def _is_index(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def joints_from_one(value: Any) -> Any:
    """``value`` with every ``joint`` entry (an index, from 0, as in :class:`SimResult`)
    counted from 1, as scenario files and every file written for users count joints."""
    if isinstance(value, dict):
        return {
            k: (v + 1 if k == "joint" and _is_index(v) else joints_from_one(v))
            for k, v in value.items()
        }
    if isinstance(value, list):
        return [joints_from_one(v) for v in value]
    return value


def write_metrics(r: SimResult, path: str | Path) -> Path:
    """Write :func:`compute_metrics` as JSON, joints counted from 1 (:func:`joints_from_one`;
    not inside ``blocks``: a block's parameter named ``joint`` is written as it was given);
    returns the path. A run without rows is written too (its measures empty)."""
    from ftcontrol.result import check_result

    check_result(r, "write_metrics")
    path = Path(path)
    metrics = compute_metrics(r)
    data = joints_from_one(metrics)
    data["blocks"] = metrics["blocks"]
    path.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    return path
