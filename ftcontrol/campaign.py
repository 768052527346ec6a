"""Campaigns: a base scenario expanded over named axes into many runs, run in parallel, and
gathered in one table.

A campaign file (TOML)::

    name = "lock_sweep"
    base = "../scenarios/scara_nominal.toml"   # relative to this file
    seed = 7           # the random samples and every run's seed derive from it
    max_runs = 500     # more needs confirmation (--yes)

    [fixed]            # set in every run
    fault_type = "lock"

    [grid]             # the Cartesian product of these
    fault_joint = [1, 2, 3]
    controller = ["classic", "fault_tolerant"]

    [random]           # `samples` seeded draws of these, the same for every grid point
    samples = 4
    fault_time = { uniform = [0.3, 2.5] }

expands to 3 × 2 × 4 = 24 runs. The draws (and each run's seed) are shared by all grid
points, so that a classic and a fault-tolerant run meet the same fault: comparisons are
paired. The axes are named (:data:`AXES`); each run's scenario is
validated before anything starts. :func:`run_one` is a plain function of plain data, so a
local process pool or a Dask cluster can run it; it never raises: a run that fails is a row
with its error. Rows are appended to ``rows.jsonl`` as runs finish and gathered in
``results.parquet`` at the end; running the campaign again skips the rows it has.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol._cache import code_fingerprint
from ftcontrol.errors import ConfigError, FtcontrolError
from ftcontrol.metrics import joints_from_one
from ftcontrol.scenario import FAULT_PARAMETER, FAULT_TYPES, read_scenario_data

#: Most runs one task carries (fewer tasks: less scheduling per run).
CHUNK = 4
#: A campaign's runs beyond this need ``--yes`` (unless the file sets max_runs).
DEFAULT_MAX_RUNS = 1000
CONTROLLERS = ("classic", "fault_tolerant")
REDUNDANCY = ("paper", "fault_tolerant")


def _fault(data: dict[str, Any]) -> dict[str, Any]:
    faults = data.setdefault("faults", [{}])
    if not faults:
        faults.append({})
    return faults[0]


def _scale_gains(data: dict[str, Any], factor: float) -> None:
    ctl = data.setdefault("controller", {})
    for key in ("kv", "kp", "kd"):
        if key in ctl:
            ctl[key] = (np.asarray(ctl[key], dtype=float) * factor).tolist()


#: Where a campaign's parameter tables of block kinds travel in a run's base data (popped by
#: :func:`build_scenario`): ``[blocks."<kind>"]`` in the campaign file.
BLOCKS_KEY = "__blocks__"


def _set_kind(section: str) -> Callable[[dict[str, Any], Any], None]:
    """An axis that swaps the block of a scenario section (``controller``, ``fdi``) for
    another kind: the base's table when it is of that kind, else the campaign's
    ``[blocks."<kind>"]`` parameters (or the kind's defaults)."""

    def apply(data: dict[str, Any], kind: str) -> None:
        old = data.get(section, {})
        if old.get("kind", "momentum" if section == "fdi" else None) == kind:
            return
        params = data.get(BLOCKS_KEY, {}).get(kind, {})
        keep = {"enabled": old["enabled"]} if "enabled" in old else {}
        data[section] = keep | {"kind": kind} | dict(params)

    return apply


def _set_redundancy(data: dict[str, Any], value: str) -> None:
    if value == "fault_tolerant":
        data["trajectory"] = {"kind": "fault_tolerant_redundancy", "base": data["trajectory"]}


@dataclass(frozen=True)
class Axis:
    """A quantity a campaign varies: its type, allowed values and how it changes a scenario."""

    name: str
    kind: type
    description: str
    apply: Callable[[dict[str, Any], Any], None]
    choices: tuple[str, ...] = ()


AXES: dict[str, Axis] = {
    a.name: a
    for a in (
        Axis(
            "fault_joint",
            int,
            "joint that fails, counted from 1",
            lambda d, v: _fault(d).__setitem__("joint", v),
        ),
        Axis(
            "fault_type",
            str,
            "type of the fault",
            lambda d, v: _fault(d).__setitem__("type", v),
            FAULT_TYPES,
        ),
        Axis(
            "fault_time",
            float,
            "time of the fault [s]",
            lambda d, v: _fault(d).__setitem__("time", v),
        ),
        Axis(
            "fault_value",
            float,
            "the fault type's parameter: effectiveness, torque [N·m] or "
            "bias [rad] (ignored by types without one)",
            lambda d, v: _fault(d).__setitem__("_value", v),
        ),
        Axis(
            "mass_factor",
            float,
            "initial mass estimates as a fraction of the true masses",
            lambda d, v: (
                d.setdefault("controller", {}).pop("initial_masses", None),
                d["controller"].__setitem__("mass_factor", v),
            ),
        ),
        Axis(
            "payload",
            float,
            "payload mass of the plant [kg]",
            lambda d, v: d.setdefault("plant", {}).__setitem__("payload_mass", v),
        ),
        Axis("gain_scale", float, "factor on the controller's K_v (K_p, K_d)", _scale_gains),
        Axis(
            "controller",
            str,
            "classic (no reconfiguration) or fault_tolerant",
            lambda d, v: d.setdefault("reconfiguration", {}).__setitem__(
                "enabled", v == "fault_tolerant"
            ),
            CONTROLLERS,
        ),
        Axis(
            "redundancy",
            str,
            "the paper's joint trajectory, or the same path resolved to "
            "stay reachable after any single lock",
            _set_redundancy,
            REDUNDANCY,
        ),
        Axis(
            "controller_kind",
            str,
            "the controller: a bundled kind or a plug-in's import path; its parameters from "
            'the base scenario (same kind) or the campaign\'s [blocks."<kind>"] table',
            _set_kind("controller"),
        ),
        Axis(
            "detector_kind",
            str,
            "the fault detector ([fdi] kind): a bundled kind or a plug-in's import path, "
            "parameters as for controller_kind",
            _set_kind("fdi"),
        ),
        Axis(
            "noise_std",
            float,
            "encoder noise [rad]",
            lambda d, v: d.setdefault("sensors", {}).__setitem__("noise_std", v),
        ),
        Axis(
            "seed",
            int,
            "the run's seed (default: derived from the campaign seed)",
            lambda d, v: d.__setitem__("seed", v),
        ),
    )
}


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: plain, picklable data.

    Attributes:
        index: Position in the expansion.
        run_id: Stable identifier (hash of the values and the seed).
        values: Axis name → value.
        scenario: The run's scenario, as data (``parse_scenario`` input).
    """

    index: int
    run_id: str
    values: dict[str, Any]
    scenario: dict[str, Any]


def _draw(spec: Any, rng: np.random.Generator, axis: Axis, where: str) -> Any:
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ConfigError(
            f"{where} must be one of {{uniform = [a, b]}}, {{integers = [a, b]}}, "
            f"{{choice = [...]}}, got {spec!r}"
        )
    ((kind, arg),) = spec.items()

    def numbers(kinds: tuple[type, ...]) -> tuple[Any, Any]:
        ok = (
            isinstance(arg, list)
            and len(arg) == 2
            and all(isinstance(a, kinds) and not isinstance(a, bool) for a in arg)
            and all(math.isfinite(a) for a in arg)
        )
        what = "two integers" if kinds == (int,) else "two finite numbers"
        if not ok:
            raise ConfigError(f"{where}: {kind} takes [low, high], {what}; got {arg!r}")
        if arg[0] > arg[1]:
            raise ConfigError(
                f"{where}: {kind} = {arg!r} has low > high; write [{arg[1]}, {arg[0]}]"
            )
        return arg[0], arg[1]

    if kind == "uniform":
        lo, hi = numbers((int, float))
        return float(rng.uniform(float(lo), float(hi)))
    if kind == "integers":
        lo, hi = numbers((int,))
        return int(rng.integers(lo, hi + 1))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"{where}: choice takes a non-empty list of values, got {arg!r}")
        return arg[int(rng.integers(len(arg)))]
    raise ConfigError(
        f"{where}: unknown distribution {kind!r}; one of uniform = [a, b], integers = [a, b], "
        "choice = [...]"
    )


def _check_value(axis: Axis, value: Any, where: str) -> Any:
    if axis.kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        value = float(value)
    if axis.kind is int and isinstance(value, float) and value.is_integer():
        value = int(value)
    if not isinstance(value, axis.kind) or (isinstance(value, bool) and axis.kind is not bool):
        raise ConfigError(f"{where} = {value!r} must be {axis.kind.__name__}")
    if axis.choices and value not in axis.choices:
        raise ConfigError(f"{where} = {value!r} is not one of: {', '.join(axis.choices)}")
    return value


def _axis(name: str, where: str) -> Axis:
    if name not in AXES:
        raise ConfigError(f"{where}: unknown axis {name!r}; axes: {', '.join(AXES)}")
    return AXES[name]


def build_scenario(base: dict[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario data of one run: ``base`` with every axis value applied."""
    data = copy.deepcopy(base)
    for name, value in values.items():
        AXES[name].apply(data, value)
    data.pop(BLOCKS_KEY, None)
    for f in data.get("faults", []):
        value = f.pop("_value", None)
        key = FAULT_PARAMETER.get(f.get("type", ""))
        if value is not None and key is not None:
            f[key] = value
    return data


@dataclass(frozen=True)
class Campaign:
    """A validated campaign (see the module docstring)."""

    name: str
    source: str
    base_data: dict[str, Any]
    seed: int
    max_runs: int
    fixed: dict[str, Any]
    grid: dict[str, list[Any]]
    random: dict[str, Any]
    samples: int
    runs: list[RunSpec] = field(default_factory=list)

    @property
    def signature(self) -> str:
        """Hash of the expanded runs: two campaigns with the same one are the same campaign."""
        ids = json.dumps([r.run_id for r in self.runs])
        return hashlib.sha256(f"{self.name}\n{ids}".encode()).hexdigest()[:16]


def _expand(c: Campaign) -> list[RunSpec]:
    names = list(c.grid)
    points: list[dict[str, Any]] = [{}]
    for name in names:
        points = [p | {name: v} for p in points for v in c.grid[name]]
    # common random numbers: every grid point gets the same draws (and the same run seed), so
    # that grid points (controllers, trajectories...) are compared on the same faults
    rng = np.random.default_rng(c.seed)
    draws = [
        {name: _draw(spec, rng, AXES[name], f"random.{name}") for name, spec in c.random.items()}
        | (
            {}
            if "seed" in c.random
            else {"seed": int(np.random.SeedSequence([c.seed, k]).generate_state(1)[0])}
        )
        for k in range(c.samples)
    ]
    runs = []
    for point in points:
        for draw in draws:
            values = dict(c.fixed) | point | draw
            if "seed" in c.fixed or "seed" in point:
                values["seed"] = (dict(c.fixed) | point)["seed"]
            index = len(runs)
            run_id = hashlib.sha1(json.dumps(values, sort_keys=True).encode()).hexdigest()[:12]
            runs.append(RunSpec(index, run_id, values, build_scenario(c.base_data, values)))
    return runs


def load_campaign(path: str | Path, *, allow_large: bool = False) -> Campaign:
    """Read, validate and expand a campaign file; every run's scenario is validated too.

    Raises:
        ConfigError: An unknown key or axis, a bad value or distribution, no runs, more runs
            than ``max_runs`` without ``allow_large``, or a run whose scenario is invalid (the
            error names the run and its values).
    """
    from ftcontrol.scenario import _Table, parse_scenario, read_toml

    path = Path(path)
    raw = read_toml(path, "campaign file")
    top = _Table(raw, "", doc="campaign")
    name = top.string("name", path.stem)
    base_rel = top.string("base", required=True)
    seed = top.integer("seed", 0, minimum=0)
    max_runs = top.integer("max_runs", DEFAULT_MAX_RUNS, minimum=1)
    base_data = read_scenario_data(path.parent / base_rel)
    blocks = top.table("blocks")
    for key in list(blocks.data):
        if not isinstance(blocks.data[key], Mapping):
            raise ConfigError(f"blocks.{key} must be a table of that kind's parameters")
        blocks.used.add(key)
    if blocks.data:
        base_data[BLOCKS_KEY] = dict(blocks.data)
    fixed = {}
    ft = top.table("fixed")
    for key in list(ft.data):
        fixed[key] = _check_value(_axis(key, "fixed"), ft.data[key], f"fixed.{key}")
        ft.used.add(key)
    grid: dict[str, list[Any]] = {}
    gt = top.table("grid")
    for key in list(gt.data):
        values = gt.data[key]
        axis = _axis(key, "grid")
        if not isinstance(values, list):
            raise ConfigError(f"grid.{key} must be a list of values, got {values!r}")
        if not values:
            raise ConfigError(f"grid.{key} is empty: the campaign would expand to no runs")
        grid[key] = [_check_value(axis, v, f"grid.{key}") for v in values]
        gt.used.add(key)
    rt = top.table("random")
    samples = rt.integer("samples", 1)
    random: dict[str, Any] = {}
    for key in list(rt.data):
        if key == "samples":
            continue
        _axis(key, "random")
        random[key] = rt.data[key]
        rt.used.add(key)
    top.finish()
    both = (set(fixed) & set(grid)) | (set(fixed) & set(random)) | (set(grid) & set(random))
    if both:
        raise ConfigError(f"axis {sorted(both)[0]!r} is set in more than one of fixed/grid/random")
    if samples < 1:
        raise ConfigError(f"random.samples = {samples}: the campaign would expand to no runs")
    size = samples * math.prod(len(v) for v in grid.values())
    if size > max_runs and not allow_large:  # before expanding: a million runs cost 3 GB
        raise ConfigError(
            f"campaign {name!r} expands to {size} runs, more than max_runs = {max_runs}; "
            "pass --yes (or raise max_runs in the file) to run them"
        )
    c = Campaign(name, str(path), base_data, seed, max_runs, fixed, grid, random, samples)
    runs = _expand(c)
    for r in runs:
        for name_, value in r.values.items():
            _check_value(AXES[name_], value, f"run {r.index}: {name_}")
    if len(runs) > max_runs and not allow_large:
        raise ConfigError(
            f"campaign {name!r} expands to {len(runs)} runs, more than max_runs = {max_runs}; "
            "pass --yes (or raise max_runs in the file) to run them"
        )
    from ftcontrol.sim import check_run_cost

    for r in runs:
        try:
            sc = parse_scenario(r.scenario, f"{name}#{r.index}")
            if not allow_large:
                check_run_cost(sc)
        except FtcontrolError as exc:
            raise ConfigError(
                f"run {r.index} ({r.values}) is not a valid scenario: {exc}"
            ) from None
    object.__setattr__(c, "runs", runs)
    return c


# -- one run --------------------------------------------------------------------------------


def _flatten(prefix: str, value: Any, out: dict[str, Any], names: tuple[str, ...] = ()) -> None:
    if isinstance(value, list) and names and len(value) == len(names):
        for n, v in zip(names, value, strict=True):
            out[f"{prefix}.{n}"] = v
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out[f"{prefix}.{i + 1}"] = v
    else:
        out[prefix] = value


#: Every column of ``results.parquet``: its unit (empty: none, a count or a flag) and what it
#: holds. A column ``<prefix>.<name>`` (a joint's, a mass's, a campaign axis') takes its
#: prefix's entry.
RESULT_COLUMNS: dict[str, tuple[str, str]] = {
    "run_id": ("", "the run's id: a hash of its resolved scenario"),
    "index": ("", "the run's place in the campaign, from 0"),
    "in": ("", "the campaign axis' value this run took (the scenario key it sets)"),
    "status": ("", "ok, diverged or failed"),
    "error": ("", "why the run diverged or failed (empty: it did not)"),
    "wall_time_s": ("s", "wall time of the run, metrics included"),
    "cartesian_rms_error_mm": ("mm", "RMS tool-path error, whole run"),
    "cartesian_max_error_mm": ("mm", "largest tool-path error, whole run"),
    "final_cartesian_rms_error_mm": ("mm", "RMS tool-path error over the last 20 % of the run"),
    "saturated_fraction": ("", "fraction of the steps the joint's drive was saturated"),
    "mass_relative_error": ("", "final (estimate − true) / true of the link mass"),
    "outside_joint_range": (
        "",
        "the desired trajectory left a joint's range, run by simulation.outside_joint_range",
    ),
    "false_alarms": ("", "detections on a joint with no fault"),
    "n_faults": ("", "faults injected"),
    "faults_json": ("", "the faults injected and what became of them, as JSON (joints from 1)"),
    "diagnoses_withdrawn": ("", "diagnoses the detector withdrew"),
    "safe_stop_s": ("s", "when the supervisor's safe stop began (empty: none)"),
    "steady_reachable_fraction": ("", "part of the steady window the target was reachable"),
    "detected": ("", "the first fault was detected"),
    "detection_delay_s": ("s", "from the first fault to its detection"),
    "diagnosis_delay_s": ("s", "from the first fault to its diagnosis"),
    "diagnosed_type": ("", "the first fault's diagnosis (a fault type)"),
    "diagnosis_correct": ("", "that diagnosis names the fault injected"),
    "after_cartesian_rms_error_mm": ("mm", "RMS tool-path error from the first fault on"),
    "after_cartesian_max_error_mm": ("mm", "largest tool-path error from the first fault on"),
    "steady_cartesian_rms_error_mm": (
        "mm",
        "RMS tool-path error of the steady window after the fault",
    ),
    "recovery_time_s": ("s", "from the fault to the last entry into the recovery band"),
    "after_unreachable_fraction": (
        "",
        "part of the time after the first fault the target was out of reach of the arm "
        "with its held joints",
    ),
    "after_torque_peak_nm": ("N·m", "largest |applied torque| of the joint after the fault"),
    "locked_arm_reach_fraction": (
        "",
        "part of the rest of the path the arm with the locked joint can reach (geometry)",
    ),
    "fault_joint_angle_rad": ("rad", "the faulty joint's angle at the fault"),
    "fault_x_m": ("m", "tool position at the fault, x"),
    "fault_y_m": ("m", "tool position at the fault, y"),
    "fault_z_m": ("m", "tool position at the fault, z (empty: a planar arm)"),
}


def column_doc(name: str) -> tuple[str, str]:
    """(unit, description) of a ``results.parquet`` column (:data:`RESULT_COLUMNS`)."""
    if name in RESULT_COLUMNS:
        return RESULT_COLUMNS[name]
    prefix, _, which = name.partition(".")
    if prefix in RESULT_COLUMNS and which:
        unit, doc = RESULT_COLUMNS[prefix]
        return unit, f"{doc}: {which}"
    return "", ""


def result_row(result: Any, metrics: dict[str, Any]) -> dict[str, Any]:
    """The metrics of one run as flat columns (units in the names)."""
    joints = tuple(result.joint_names)
    row: dict[str, Any] = {}
    for key in ("cartesian_rms_error_mm", "cartesian_max_error_mm"):
        row[key] = metrics["tracking"].get(key)
    row["final_cartesian_rms_error_mm"] = metrics["final_window"].get("cartesian_rms_error_mm")
    row["outside_joint_range"] = bool(metrics["run"].get("outside_joint_range", False))
    _flatten("saturated_fraction", metrics["torques"]["saturated_fraction"], row, joints)
    _flatten(
        "mass_relative_error",
        metrics["parameters"]["final_relative_error"],
        row,
        tuple(result.param_names),
    )
    f = metrics.get("faults", {})
    first = next((d for d in f.get("diagnoses", []) if not d["false_alarm"]), None)
    row["false_alarms"] = f.get("false_alarms", 0)
    row["n_faults"] = len(f.get("faults", []))
    row["faults_json"] = json.dumps(joints_from_one(f.get("faults", [])))
    row["diagnoses_withdrawn"] = sum(
        1 for d in f.get("diagnoses", []) if d.get("ended") == "withdrawn"
    )
    stop = f.get("safe_stop") if f else None
    row["safe_stop_s"] = stop["started_s"] if stop else None
    row["steady_reachable_fraction"] = f.get("steady", {}).get("reachable_fraction") if f else None
    row["detected"] = first is not None
    row["detection_delay_s"] = first["detection_delay_s"] if first else None
    row["diagnosis_delay_s"] = first["diagnosis_delay_s"] if first else None
    row["diagnosed_type"] = first["type"] if first else None
    row["diagnosis_correct"] = bool(first["correct"]) if first else False
    for key, src in (
        ("after_cartesian_rms_error_mm", ("after", "cartesian_rms_error_mm")),
        ("after_cartesian_max_error_mm", ("after", "cartesian_max_error_mm")),
        ("steady_cartesian_rms_error_mm", ("steady", "cartesian_rms_error_mm")),
    ):
        row[key] = f.get(src[0], {}).get(src[1]) if f else None
    row["recovery_time_s"] = f.get("recovery_time_s") if f else None
    row["after_unreachable_fraction"] = (
        f.get("after", {}).get("unreachable_fraction") if f else None
    )
    peaks = f.get("after", {}).get("torque_peak_nm") if f else None
    _flatten("after_torque_peak_nm", peaks if peaks else [None] * len(joints), row, joints)
    # where the fault hit: the locked angle and the tool's position then (fault maps), and
    # for a lock the part of the rest of the path the reduced arm could reach, whatever the
    # controller did (geometry: ftcontrol.reach)
    row["locked_arm_reach_fraction"] = None
    if result.faults:
        fault = result.faults[0]
        k = min(int(np.searchsorted(result.t, fault["time"] - 1e-12)), len(result.t) - 1)
        angle = float(result.q[k, fault["joint"]])
        row["fault_joint_angle_rad"] = angle
        row["fault_x_m"], row["fault_y_m"] = (float(v) for v in result.x[k][:2])
        planar = np.shape(result.x)[1] == 2
        row["fault_z_m"] = None if planar else float(result.x[k][2])
        # the reduced planar arm's geometry; a spatial arm has none (its reachability is the
        # re-planned reference's: after_unreachable_fraction)
        if fault["type"] == "lock" and planar and result.n in (2, 3):
            from ftcontrol.reach import REACHABLE_MARGIN, reach_margins

            later = result.x_des[k:]
            margins = reach_margins(
                result.link_lengths, fault["joint"], angle, later[:, 0], later[:, 1]
            )[0]
            row["locked_arm_reach_fraction"] = float(np.mean(margins >= REACHABLE_MARGIN[result.n]))
    else:
        row["fault_joint_angle_rad"] = row["fault_x_m"] = row["fault_y_m"] = None
        row["fault_z_m"] = None
    return row


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Run one campaign run and return its row; never raises (a failure is a row too)."""
    from ftcontrol.errors import SimulationDiverged
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    row: dict[str, Any] = {"run_id": spec.run_id, "index": spec.index}
    row |= {f"in.{k}": v for k, v in spec.values.items()}
    start = time.perf_counter()
    try:
        sc = parse_scenario(spec.scenario, f"run {spec.index}")
        try:
            result = simulate(sc, allow_large=True)  # its cost checked when it was loaded
            row["status"] = "ok"
            row["error"] = ""
        except SimulationDiverged as exc:
            result = exc.result
            row["status"] = "diverged"
            row["error"] = str(exc)
        row |= result_row(result, compute_metrics(result))
    except Exception as exc:  # a failed run is a row, not the end of the campaign
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"
    row["wall_time_s"] = time.perf_counter() - start
    return row


# -- the table ------------------------------------------------------------------------------


class ResultTable:
    """The rows of one campaign in ``DIR``: appended to ``rows.jsonl`` as runs finish (one
    line each, cheap and append-only: an interruption keeps every finished row), gathered into
    ``results.parquet`` by :meth:`compact`."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.journal = out / "rows.jsonl"
        self.final = out / "results.parquet"
        self._fh: Any = None

    def rows(self) -> list[dict[str, Any]]:
        """Every row written so far (gathered and journal), one per run id, in run order."""
        import pyarrow.parquet as pq

        rows: list[dict[str, Any]] = []
        if self.final.exists():
            rows.extend(pq.read_table(self.final).to_pylist())
        if self.journal.exists():
            for line in self.journal.read_text().splitlines():
                if line.strip():
                    try:
                        rows.append(json.loads(line))
                    except json.JSONDecodeError:
                        break  # a line cut short by a kill: the run is simply redone
        seen: dict[str, dict[str, Any]] = {r["run_id"]: r for r in rows}
        return sorted(seen.values(), key=lambda r: r["index"])

    def done(self) -> set[str]:
        """Run ids with a row."""
        return {r["run_id"] for r in self.rows()}

    def append(self, row: dict[str, Any]) -> None:
        """Write one row now (one line, flushed)."""
        if self._fh is None:
            self.out.mkdir(parents=True, exist_ok=True)
            self._fh = self.journal.open("a")
        self._fh.write(json.dumps(row, allow_nan=True) + "\n")
        self._fh.flush()

    def compact(self) -> Path:
        """Gather every row into ``results.parquet`` and remove the journal."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self._fh is not None:
            self._fh.close()
            self._fh = None
        rows = self.rows()
        if rows:
            names: list[str] = []
            for r in rows:
                names += [k for k in r if k not in names]
            table = pa.Table.from_pylist([{k: r.get(k) for k in names} for r in rows])
            fields = []
            for f in table.schema:
                unit, doc = column_doc(f.name)
                fields.append(f.with_metadata({"unit": unit, "description": doc}))
            table = table.cast(pa.schema(fields, metadata=table.schema.metadata))
            tmp = self.out / ".results.parquet.tmp"
            pq.write_table(table, tmp)
            tmp.rename(self.final)
        self.journal.unlink(missing_ok=True)
        return self.final


def run_many(specs: list[RunSpec]) -> list[dict[str, Any]]:
    """:func:`run_one` on each spec (one task carries a few runs: less overhead per run)."""
    return [run_one(s) for s in specs]


def _chunks(todo: list[RunSpec], workers: int) -> list[list[RunSpec]]:
    """Runs in chunks of up to 4, at least 4 chunks a worker, so that the last ones balance."""
    size = max(1, min(CHUNK, len(todo) // (4 * max(workers, 1))))
    return [todo[i : i + size] for i in range(0, len(todo), size)]


#: What a campaign (and ``ftcontrol benchmark``) writes into its ``--out``: all that
#: ``--overwrite`` removes, with the analysis's files in ``analysis/``.
CAMPAIGN_FILES = (
    "campaign.json",
    "rows.jsonl",
    "results.parquet",
    ".results.parquet.tmp",
    "score.json",
    "score.md",
)


def _meta(c: Campaign) -> dict[str, Any]:
    return {
        "name": c.name,
        "signature": c.signature,
        "code": code_fingerprint(),
        "runs": len(c.runs),
        "source": c.source,
        "axes": {"fixed": c.fixed, "grid": c.grid, "random": c.random, "samples": c.samples},
        "base_scenario": c.base_data,
    }


def check_output(c: Campaign, out: Path, overwrite: bool) -> None:
    """Refuse an output directory that holds another campaign (unless ``overwrite``).

    Raises:
        ConfigError: ``out`` is a file, or holds files but not this campaign's table.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} exists and is not a directory")
    meta = out / "campaign.json"
    if not out.is_dir() or not any(out.iterdir()):
        return
    if meta.is_file():
        other = json.loads(meta.read_text())
        same = other.get("signature") == c.signature
        if same and other.get("code") == code_fingerprint() and not overwrite:
            return  # the same campaign by the same code: resume
        if not overwrite:
            if same:
                raise ConfigError(
                    f"--out {str(out)!r} holds this campaign's rows, written by other ftcontrol "
                    "code (or models) than this: they would be stale; pass --overwrite to run "
                    "it again, or choose another directory"
                )
            raise ConfigError(
                f"--out {str(out)!r} holds campaign {other.get('name')!r} ({other.get('runs')} "
                f"runs), not this one ({c.name!r}, {len(c.runs)} runs); choose another directory "
                "or pass --overwrite"
            )
    elif not overwrite:
        raise ConfigError(
            f"--out {str(out)!r} is not empty and holds no campaign; choose another directory "
            "or pass --overwrite"
        )
    from ftcontrol.writers.formats import ANALYSIS_FILES, FORMATS, with_format

    for name in CAMPAIGN_FILES:  # only what a campaign writes: anything else stays
        (out / name).unlink(missing_ok=True)
    for name in {n for fmt in FORMATS for n in with_format(ANALYSIS_FILES, fmt)}:
        (out / "analysis" / name).unlink(missing_ok=True)


@dataclass
class CampaignReport:
    """What a campaign run did."""

    total: int
    skipped: int
    done: int
    failed: int
    wall_time_s: float
    table: Path


class CampaignProgress:
    """Runs done, failed and the time left, on stderr (one line redrawn, or a line every 10 %
    when stderr is not a terminal)."""

    def __init__(self, total: int, stream: Any = None) -> None:
        import sys

        self.total = total
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self.next_tenth = 1  # the next line at done ≥ next_tenth × total / 10 (integers: exact)

    def __call__(self, done: int, failed: int) -> None:
        elapsed = time.perf_counter() - self.start
        frac = done / self.total if self.total else 1.0
        eta = elapsed * (1 - frac) / frac if frac > 0 else math.inf
        text = (
            f"runs {done}/{self.total} done, {failed} failed, "
            f"{'?' if not math.isfinite(eta) else f'{eta:.0f} s'} left"
        )
        if self.tty:
            self.stream.write("\r" + text)
        elif 10 * done >= self.next_tenth * self.total or done == self.total:
            self.stream.write(f"ftcontrol campaign: {text}\n")
            while 10 * done >= self.next_tenth * self.total and self.next_tenth <= 10:
                self.next_tenth += 1
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


def run_campaign(
    c: Campaign,
    out: Path,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    connect_timeout: float = 10.0,
) -> CampaignReport:
    """Run every run of a campaign not yet in ``out``'s table; rows are written as runs end.

    The local pool starts its workers with ``forkserver``: a script that calls this must
    guard its top level with ``if __name__ == "__main__":``, as any multiprocessing code.

    Args:
        c: The campaign (:func:`load_campaign`).
        out: Output directory (``campaign.json``, ``results.parquet``).
        jobs: Local processes (default: every core); ignored with ``scheduler``.
        scheduler: Address of a Dask distributed scheduler to run on instead.
        overwrite: Replace another campaign's table in ``out``.
        progress: Called with (runs done, runs failed) after each run.
        connect_timeout: Bounded wait for the scheduler [s].

    Raises:
        ConfigError: ``out`` holds another campaign; the scheduler cannot be reached (nothing
            is started then).
        KeyboardInterrupt: Interrupted; every finished row is kept.
    """
    import os

    check_output(c, out, overwrite)
    client = None
    if scheduler is not None:
        client = connect_scheduler(scheduler, connect_timeout)
    out.mkdir(parents=True, exist_ok=True)
    (out / "campaign.json").write_text(json.dumps(_meta(c), indent=2) + "\n")
    table = ResultTable(out)
    have = table.done()
    todo = [r for r in c.runs if r.run_id not in have]
    done = len(c.runs) - len(todo)
    failed = sum(1 for r in table.rows() if r["status"] != "ok")
    start = time.perf_counter()

    def finish(row: dict[str, Any]) -> None:
        nonlocal done, failed
        table.append(row)
        done += 1
        failed += row["status"] != "ok"
        if progress is not None:
            progress(done, failed)

    try:
        if client is not None:
            from distributed import as_completed

            workers = max(1, len(client.scheduler_info().get("workers", {})))
            futures = client.map(run_many, _chunks(todo, workers), pure=False)
            try:
                for fut in as_completed(futures):
                    for row in fut.result():
                        finish(row)
            finally:
                client.cancel(futures)
                client.close()
        elif todo:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor
            from concurrent.futures import as_completed as done_as

            workers = min(jobs or os.cpu_count() or 1, len(todo))
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["ftcontrol.campaign", "ftcontrol.sim"])
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                pending = [pool.submit(run_many, chunk) for chunk in _chunks(todo, workers)]
                try:
                    for fut in done_as(pending):
                        for row in fut.result():
                            finish(row)
                except BaseException:
                    for f in pending:
                        f.cancel()
                    raise
    finally:  # also when interrupted: every finished row goes into the table
        path = table.compact()
        report = CampaignReport(
            len(c.runs),
            len(c.runs) - len(todo),
            done,
            failed,
            time.perf_counter() - start,
            path,
        )
    return report


def connect_scheduler(address: str, timeout: float) -> Any:
    """A Dask client of the scheduler at ``address``, or ConfigError after ``timeout`` s.

    Raises:
        ConfigError: Dask distributed is not installed (the ``cluster`` extra), or the
            scheduler does not answer in time.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--scheduler needs Dask distributed: pip install 'ftcontrol[cluster]'"
        ) from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s ({exc}); "
            "nothing was started"
        ) from None
