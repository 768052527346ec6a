"""The benchmark's runs as a campaign, each a *paired* run.

Every campaign task of the benchmark runs :func:`run_pair`: the drawn scenario, and for each
of its faults a *reference run*, the same draw with only the faults before that one (for the
first fault: the draw without faults, its *fault-free twin*). Same seed, same noise draws:
the two differ by that fault alone. The references give

* each fault's visibility (:func:`ftcontrol.benchmark.oracle.visible_at`), and
* the goal and the recovery band of the run, relative to the method's own fault-free run
  (:func:`pair_columns`).

A reference run is kept in :func:`twin_cache_dir`, named by a hash of its scenario and of the
simulation's code: computed once, then read back by every benchmark that runs the same
scenario (a rerun, a larger ``--runs`` of the same seed, another folder, a method whose
scenario without faults is the same).
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.benchmark.draws import DEFAULT_RUNS, arm_bases, draw_scenario
from ftcontrol.campaign import BLOCKS_KEY, Campaign, RunSpec, build_scenario, run_with_result
from ftcontrol.errors import ConfigError


def benchmark_runs(
    seed: int = 0,
    runs: int = DEFAULT_RUNS,
    *,
    controller: str | None = None,
    detector: str | None = None,
    supervisor: str | None = None,
    classic: bool = False,
    blocks: Mapping[str, Mapping[str, Any]] | None = None,
    arms: Sequence[str] | None = None,
) -> Campaign:
    """The benchmark's runs as a campaign (for :func:`ftcontrol.campaign.run_campaign`).

    Args:
        seed: Seed of every draw (and of each run's own seed).
        runs: Number of runs (≥ 1).
        controller, detector, supervisor: Kinds to score instead of the bases' (a bundled
            name or a plug-in's ``module:Class``), with parameters from ``blocks[kind]`` (or
            the kind's defaults).
        classic: Score the classic controller (no reconfiguration).
        blocks: Parameter tables by kind.
        arms: Draw only these arms (labels of :data:`ftcontrol.benchmark.draws.BASES`, their
            shares rescaled); None: every arm.

    Raises:
        ConfigError: A bad count, kind or parameter table; every run's scenario is validated.
    """
    from ftcontrol.scenario import parse_scenario

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"--runs must be a whole number ≥ 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--seed must be a whole number ≥ 0, got {seed!r}")
    arm_bases(arms)  # a bad arm refused before anything is drawn
    values: dict[str, Any] = {}
    if controller is not None:
        values["controller_kind"] = controller
    if detector is not None:
        values["detector_kind"] = detector
    if supervisor is not None:
        values["supervisor_kind"] = supervisor
    specs = []
    tables = {k: dict(v) for k, v in (blocks or {}).items()}
    used: set[str] = set()
    for i in range(runs):
        data, drawn = draw_scenario(seed, i, arms)
        data["seed"] = int(np.random.SeedSequence([seed, i]).generate_state(1)[0] % 2**31)
        data[BLOCKS_KEY] = copy.deepcopy(tables)
        scenario = build_scenario(data, values)
        # a table for the kind a section already has tunes that block (the base's own keys
        # are overridden); one for a swapped-in kind was applied by build_scenario
        for section, default in (
            ("controller", None),
            ("fdi", "momentum"),
            ("supervisor", "reconfigure"),
        ):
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
        run_values["bench.arms"] = ",".join(arm_bases(arms))  # a folder of other arms differs
        run_id = hashlib.sha1(json.dumps(scenario, sort_keys=True).encode()).hexdigest()[:12]
        specs.append(RunSpec(i, run_id, run_values, scenario, PAIR_RUNNER))
    unused = sorted(set(tables) - used)
    if unused:
        ran = (
            f"controller: {controller or 'adaptive'}, detector: {detector or 'momentum'}, "
            f"supervisor: {supervisor or 'reconfigure'}"
        )
        raise ConfigError(
            f"--params: blocks.{unused[0]!r} is not the kind of any block the benchmark runs "
            f"({ran}); name it with --controller, --detector or --supervisor"
        )
    # v2: paired runs and their columns (a folder of the unpaired benchmark is another campaign)
    name = "fault_benchmark_v2" + ("_classic" if classic else "")
    return Campaign(name, "ftcontrol.benchmark", {}, seed, runs, {}, {}, {}, runs, specs)


# -- the paired run ---------------------------------------------------------------------------

#: What each benchmark task runs (:attr:`ftcontrol.campaign.RunSpec.runner`).
PAIR_RUNNER = "ftcontrol.benchmark.runs:run_pair"
#: The steady window starts this long after the last fault [s] (as :mod:`ftcontrol.metrics`).
STEADY_AFTER_S = 0.3
#: A fault-free run's steady window starts here [s]: the earliest a faulty draw's can (its
#: faults come from 0.4 s on).
FAULT_FREE_STEADY_FROM_S = 0.7
#: The goal and the recovery band relative to the fault-free twin: this many times its error.
TWIN_FACTOR = 1.5
#: The twin's error is taken as its largest over ± this much of each instant [s] (a faulty
#: run passes a corner of the path a little earlier or later than its twin).
TWIN_WINDOW_S = 0.025
#: A run that neither stops nor keeps its steady RMS error within this [mm] has left the path.
LOST_MM = 20.0
#: The run outcomes, in the order the score lists them.
OUTCOMES = ("tracked", "degraded", "stopped_rightly", "stopped_needlessly", "lost")


def twin_cache_dir() -> Path:
    """Where reference runs are kept: ``<cache root>/bench-twins/<code fingerprint>``
    (:func:`ftcontrol._cache.cache_root`): a change to the simulation's code starts afresh."""
    from ftcontrol._cache import cache_root, code_fingerprint

    return cache_root() / "bench-twins" / code_fingerprint()


def _sorted_faults(data: Mapping[str, Any]) -> list[dict[str, Any]]:
    return sorted(data.get("faults", []), key=lambda f: float(f["time"]))


def reference_run(scenario: Mapping[str, Any], before: int) -> dict[str, Any]:
    """The run of ``scenario`` with only its first ``before`` faults (in time order), from the
    cache or run now: ``t`` [s] (T,), ``y`` the readings [rad] (T, n), ``err_mm`` the tool-path
    error [mm] (T,), ``status``, ``safe_stop_s`` (NaN: none), ``cached`` (read back)."""
    data = copy.deepcopy(dict(scenario))
    data["faults"] = _sorted_faults(scenario)[:before]
    key = hashlib.sha1(json.dumps(data, sort_keys=True, default=repr).encode()).hexdigest()[:20]
    path = twin_cache_dir() / f"{key}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                out = {k: z[k] for k in z.files}
            out["status"] = str(out["status"])
            out["cached"] = True
            return out
        except (OSError, ValueError, KeyError):  # a torn or foreign file: run it again
            pass
    row, result = run_with_result(RunSpec(-1, key, {}, data))
    if result is None or len(result.t) == 0:
        out = {"t": np.zeros(0), "y": np.zeros((0, 0)), "err_mm": np.zeros(0)}
    else:
        out = {
            "t": result.t,
            "y": result.q_meas,
            "err_mm": 1e3 * np.linalg.norm(result.x - result.x_des, axis=1),
        }
    stop = row.get("safe_stop_s")
    out |= {
        "status": np.array(row["status"]),
        "safe_stop_s": np.array(np.nan if stop is None else stop),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    # whole or not at all: two workers may write the same twin; the last rename wins
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, **out)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    out["status"] = str(out["status"])
    out["cached"] = False
    return out


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else None


def _running_max(x: np.ndarray, half: int) -> np.ndarray:
    """max of x over [i − half, i + half], (T,)."""
    if half <= 0 or len(x) == 0:
        return x
    from numpy.lib.stride_tricks import sliding_window_view

    padded = np.pad(x, half, mode="edge")
    return sliding_window_view(padded, 2 * half + 1).max(axis=1)


def pair_columns(
    row: Mapping[str, Any],
    result: Any,
    refs: list[dict[str, Any]],
    injected: list[Mapping[str, Any]],
) -> dict[str, Any]:
    """The paired columns of a benchmark run (see :data:`PAIR_COLUMNS`), and its faults'
    entries (``faults_json``) with their visibility and accommodation.

    Args:
        row: The run's row (:func:`ftcontrol.campaign.result_row`).
        result: Its :class:`ftcontrol.result.SimResult` (None: it failed before its first step).
        refs: Its reference runs (:func:`reference_run`), one per fault in time order.
        injected: Its scenario's faults (the data: joints from 1), every one scored, those
            the run did not reach (it ended before them) too.
    """
    from ftcontrol.arm import load_arm
    from ftcontrol.benchmark.draws import RMS_GOAL_MM
    from ftcontrol.benchmark.oracle import path_in_reach, reading_floor, stop_needed, visible_at
    from ftcontrol.metrics import (
        ISOLATION_DEADLINE_S,
        RECOVERY_BAND_MM,
        recovery_time,
        standing_type,
    )

    out: dict[str, Any] = dict.fromkeys(PAIR_COLUMNS)
    # every injected fault, in time order: the row lists only those the run reached
    listed = {(f["joint"], f["type"], round(float(f["time"]), 9)): f
              for f in json.loads(row.get("faults_json") or "[]")}  # fmt: skip
    faults = []
    for f in sorted(injected, key=lambda f: float(f["time"])):
        key = (int(f["joint"]), str(f["type"]), round(float(f["time"]), 9))
        entry = listed.get(key)
        if entry is None:  # the run ended (diverged, failed) before it
            entry = {"joint": key[0], "type": key[1], "time": key[2], "reached": False,
                     "after_safe_stop": False, "diagnosed_type": None, "correct": False,
                     "isolated": False, "detection_delay_s": None,
                     "diagnosis_delay_s": None}  # fmt: skip
        else:
            entry = dict(entry) | {"reached": True}
        entry |= {"visible_at_s": None, "detectable": False, "isolated_from_visible": False,
                  "diagnosis_delay_from_visible_s": None}  # fmt: skip
        faults.append(entry)
    scenario = result.scenario if result is not None else {}
    ok = row.get("status") == "ok" and result is not None and len(result.t) > 1
    if result is not None and len(result.t):
        arm = load_arm(scenario["model"], equip=scenario.get("equip"))
        floor = reading_floor(scenario, arm)
        out["reading_floor_rad"] = float(np.max(floor))
        for f, ref in zip(faults, refs, strict=True):
            if not f["reached"]:
                continue
            tv = visible_at(result.t, result.q_meas, ref["t"], ref["y"], f["time"], floor)
            f["visible_at_s"] = tv
            f["detectable"] = tv is not None
            delay = f.get("diagnosis_delay_s")
            if tv is not None and delay is not None:
                f["diagnosis_delay_from_visible_s"] = delay - (tv - f["time"])
                # the diagnosis in force at the deadline (a revision in time counts)
                at = min(tv + ISOLATION_DEADLINE_S, float(result.t[-1]))
                named = standing_type(result.diagnoses, f["joint"] - 1, f["time"], at)  # from 1
                f["isolated_from_visible"] = named == f["type"]
    twin = refs[0] if refs else None
    out["twin_status"] = None if twin is None else twin["status"]
    out["twin_cached"] = None if twin is None else bool(twin["cached"])
    stop = row.get("safe_stop_s")
    if not ok:
        outcome = "lost"  # diverged, or a block failed: the run did not finish
    elif stop is not None:
        needed, worst, held = stop_needed(result, float(stop), arm)
        out["stop_needed"] = bool(needed)
        out["stop_reach_gap_mm"] = 1e3 * worst
        out["held_joints"] = json.dumps([j + 1 for j in held])
        outcome = "stopped_rightly" if needed else "stopped_needlessly"
    else:
        t = result.t
        err = 1e3 * np.linalg.norm(result.x - result.x_des, axis=1)
        t_last = max((float(f["time"]) for f in result.faults), default=None)
        start = FAULT_FREE_STEADY_FROM_S if t_last is None else t_last + STEADY_AFTER_S
        a = int(np.searchsorted(t, start - 1e-12))
        # rows whose target the arm with its held joints cannot reach are not tracking: the
        # arm waits at the boundary of its reach (the truth's reach, as for a needed stop)
        inside, _ = path_in_reach(result, float(t[a]), arm) if a < len(t) else (None, [])
        keep = np.ones(len(t) - a, dtype=bool) if inside is None else inside
        out["off_path_truth_s"] = float(np.count_nonzero(~keep)) * float(result.dt)
        out["steady_rms_mm"] = _rms(err[a:][keep])
        goal = RMS_GOAL_MM
        usable = twin is not None and twin["status"] == "ok" and len(twin["t"]) == len(t)
        if usable:
            half = round(TWIN_WINDOW_S / float(t[1] - t[0]))
            e_twin = _running_max(np.asarray(twin["err_mm"]), half)
            out["twin_steady_rms_mm"] = _rms(np.asarray(twin["err_mm"])[a:][keep])
            goal = max(RMS_GOAL_MM, TWIN_FACTOR * (out["twin_steady_rms_mm"] or 0.0))
            band = np.maximum(RECOVERY_BAND_MM, TWIN_FACTOR * e_twin)
            out["recovery_rel_s"] = recovery_time(t, err, t_last, None, band)
            out["recovered_rel"] = out["recovery_rel_s"] is not None
        out["goal_mm"] = goal
        rms = out["steady_rms_mm"]
        if rms is None or rms > LOST_MM:
            outcome = "lost"  # left the path without stopping
        else:
            outcome = "tracked" if rms <= goal else "degraded"
    out["outcome"] = outcome
    for f in faults:
        f["accommodated"] = outcome in ("tracked", "stopped_rightly")
    out["faults_json"] = json.dumps(faults)
    return out


#: The columns :func:`run_pair` adds to a benchmark run's row: (unit, what it holds).
PAIR_COLUMNS: dict[str, tuple[str, str]] = {
    "outcome": ("", "the run's outcome: " + ", ".join(OUTCOMES)),
    "steady_rms_mm": (
        "mm",
        "RMS tool-path error from 0.3 s after the last fault to the end, every row whose "
        "target the arm with the joints held in truth reaches (a fault-free run: every row "
        f"from {FAULT_FREE_STEADY_FROM_S} s); empty after a stop",
    ),
    "off_path_truth_s": (
        "s",
        "no stop: the time in that window the target was out of the truth's reach (the rows "
        "left out of steady_rms_mm)",
    ),
    "twin_steady_rms_mm": ("mm", "the same window's RMS error of the fault-free twin"),
    "goal_mm": ("mm", "the run's goal: max(2 mm, 1.5 × the twin's steady RMS error)"),
    "recovery_rel_s": (
        "s",
        "from the last fault to the time after which the error stays within max(1 mm, 1.5 × "
        "the twin's error) to the end (empty: never; after a stop: none)",
    ),
    "recovered_rel": ("", "recovery_rel_s was reached"),
    "stop_needed": (
        "",
        "after a safe stop: no stretch of 0.2 s (REJOIN_MIN_S) of the rest of the path is within "
        "what the arm with its held joints reaches (the truth: ftcontrol.benchmark.oracle)",
    ),
    "stop_reach_gap_mm": ("mm", "after a safe stop: the farthest path point out of that reach"),
    "held_joints": ("", "after a safe stop: the joints held in truth (JSON, from 1)"),
    "reading_floor_rad": ("rad", "one encoder count + 3σ of noise, the largest of the joints"),
    "twin_status": ("", "the fault-free twin's status (empty: a fault-free draw)"),
    "twin_cached": ("", "the fault-free twin was read from the cache"),
    "faults_json": (
        "",
        "the faults injected and what became of them, as JSON (joints from 1), with "
        "reached (false: the run ended before it), visible_at_s, detectable, "
        "diagnosis_delay_from_visible_s, isolated_from_visible, accommodated; every injected "
        "fault",
    ),
}


def run_pair(spec: RunSpec) -> dict[str, Any]:
    """Run one benchmark draw and its reference runs; its row with :data:`PAIR_COLUMNS`.
    Never raises (a failure is a row, as :func:`ftcontrol.campaign.run_one`'s)."""
    import time
    import traceback

    row, result = run_with_result(spec)
    start = time.perf_counter()
    try:
        n_faults = len(spec.scenario.get("faults", []))
        refs = [reference_run(spec.scenario, i) for i in range(n_faults)]
        row |= pair_columns(row, result, refs, list(spec.scenario.get("faults", [])))
    except Exception as exc:  # the pair's scoring failed: say so in the row, keep the run
        row["status"] = "failed"
        row["outcome"] = "lost"
        row["error"] = (row.get("error") or "") + (
            f"\npaired scoring: {type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"
        )
    row["wall_time_s"] = row.get("wall_time_s", 0.0) + time.perf_counter() - start
    return row
