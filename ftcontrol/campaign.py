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
import os
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol._cache import code_fingerprint
from ftcontrol.errors import ConfigError, FtcontrolError
from ftcontrol.metrics import joints_from_one
from ftcontrol.scenario import (
    DEFAULT_SUPERVISOR,
    FAULT_PARAMETER,
    FAULT_TYPES,
    OLD_TABLE,
    new_spelling,
    read_scenario_data,
)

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


def _new_spelling(data: dict[str, Any]) -> None:
    """``data`` in place in the new spelling (an old ``[reconfiguration]`` split into
    ``[supervisor]`` and ``[reference]``), before an axis writes into ``[supervisor]``."""
    if OLD_TABLE in data:
        converted = new_spelling(data)
        data.clear()
        data.update(converted)


#: Per kind axis: the scenario section whose block it swaps, the kind that section has
#: without a ``kind`` key (None: the key is required), and the section's own keys that are
#: not the block's parameters (kept across a swap).
KIND_AXES: dict[str, tuple[str, str | None, tuple[str, ...]]] = {
    "controller_kind": ("controller", None, ()),
    "detector_kind": ("fdi", "momentum", ("enabled",)),
    "supervisor_kind": ("supervisor", DEFAULT_SUPERVISOR, ()),
}


def section_kind(data: Mapping[str, Any], axis: str) -> str | None:
    """The kind of the block a kind axis swaps, as ``data`` (a scenario's) has it."""
    section, default, _ = KIND_AXES[axis]
    table = new_spelling(data).get(section)
    return table.get("kind", default) if isinstance(table, Mapping) else default


def _set_kind(axis: str) -> Callable[[dict[str, Any], Any], None]:
    """An axis that swaps the block of a scenario section (``controller``, ``fdi``,
    ``supervisor``) for another kind: the base's table when it is of that kind, else the
    campaign's ``[blocks."<kind>"]`` parameters (or the kind's defaults)."""
    section, _, own = KIND_AXES[axis]

    def apply(data: dict[str, Any], kind: str) -> None:
        _new_spelling(data)
        if section_kind(data, axis) == kind:
            return
        old = data.get(section, {})
        params = data.get(BLOCKS_KEY, {}).get(kind, {})
        keep = {k: old[k] for k in own if k in old}
        data[section] = keep | {"kind": kind} | dict(params)

    return apply


def _set_supervisor_enabled(data: dict[str, Any], value: str) -> None:
    _new_spelling(data)
    data.setdefault("supervisor", {})["enabled"] = value == "fault_tolerant"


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
            "classic (no reconfiguration: supervisor.enabled = false) or fault_tolerant",
            _set_supervisor_enabled,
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
            _set_kind("controller_kind"),
        ),
        Axis(
            "detector_kind",
            str,
            "the fault detector ([fdi] kind): a bundled kind or a plug-in's import path, "
            "parameters as for controller_kind",
            _set_kind("detector_kind"),
        ),
        Axis(
            "supervisor_kind",
            str,
            "the supervisor ([supervisor] kind): reconfigure or a plug-in's import path, "
            "parameters as for controller_kind",
            _set_kind("supervisor_kind"),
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
        runner: ``module:function`` that runs it and returns its row, in the worker (empty:
            :func:`run_one`; the benchmark's paired runs name their own).
    """

    index: int
    run_id: str
    values: dict[str, Any]
    scenario: dict[str, Any]
    runner: str = ""


_DISTRIBUTIONS = "one of {uniform = [a, b]}, {integers = [a, b]}, {choice = [...]}"


def _distribution(spec: Any, where: str) -> tuple[str, Any]:
    """A ``[random]`` entry's (distribution, argument), checked.

    Raises:
        ConfigError: Not a one-entry table of a known distribution, or a bad argument.
    """
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ConfigError(f"{where} must be {_DISTRIBUTIONS}, got {spec!r}")
    ((kind, arg),) = spec.items()
    if kind in ("uniform", "integers"):
        kinds: tuple[type, ...] = (int,) if kind == "integers" else (int, float)
        ok = (
            isinstance(arg, list)
            and len(arg) == 2
            and all(isinstance(a, kinds) and not isinstance(a, bool) for a in arg)
            and all(math.isfinite(a) for a in arg)
        )
        what = "two integers" if kind == "integers" else "two finite numbers"
        if not ok:
            raise ConfigError(f"{where}: {kind} takes [low, high], {what}; got {arg!r}")
        if arg[0] > arg[1]:
            raise ConfigError(
                f"{where}: {kind} = {arg!r} has low > high; write [{arg[1]}, {arg[0]}]"
            )
    elif kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"{where}: choice takes a non-empty list of values, got {arg!r}")
    else:
        raise ConfigError(
            f"{where}: unknown distribution {kind!r}; one of uniform = [a, b], "
            "integers = [a, b], choice = [...]"
        )
    return kind, arg


def _check_distribution(spec: Any, axis: Axis, where: str) -> None:
    """Refuse a ``[random]`` entry whose draws the axis could not take (found before any
    draw, not as a run's wrong value).

    Raises:
        ConfigError: A bad distribution (:func:`_distribution`), a distribution of the wrong
            kind of values for the axis, or a choice the axis does not allow.
    """
    kind, arg = _distribution(spec, where)
    takes = axis.kind.__name__
    if kind == "uniform" and axis.kind is not float:
        instead = "integers = [a, b]" if axis.kind is int else "choice = [...]"
        raise ConfigError(
            f"{where}: uniform draws real numbers, {axis.name} takes {takes}; use {instead}"
        )
    if kind == "integers" and axis.kind is str:
        raise ConfigError(
            f"{where}: integers draws whole numbers, {axis.name} takes {takes}; use choice = [...]"
        )
    if kind == "choice":
        for value in arg:
            _check_value(axis, value, f"{where}: choice value {axis.name}")


def _draw(spec: Any, rng: np.random.Generator, axis: Axis, where: str) -> Any:
    kind, arg = _distribution(spec, where)
    if kind == "uniform":
        return float(rng.uniform(float(arg[0]), float(arg[1])))
    if kind == "integers":
        return int(rng.integers(arg[0], arg[1] + 1))
    return arg[int(rng.integers(len(arg)))]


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
    """The scenario data of one run: ``base`` with every axis value applied, the kind axes
    first (a swapped block's table is then the one the other axes change: the controller
    axis sets the swapped-in supervisor's ``enabled``, mass_factor the controller's)."""
    data = copy.deepcopy(base)
    for name, value in sorted(values.items(), key=lambda item: item[0] not in KIND_AXES):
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


#: A value :func:`load_campaign` could not take (its error is in the list).
_BAD: Any = object()


def _read_base(campaign: Path, base: str) -> dict[str, Any]:
    """The base scenario's data (``base`` relative to the campaign file).

    Raises:
        ConfigError: The base is the campaign file itself, or cannot be read as a scenario
            file; the message names the file.
    """
    path = campaign.parent / base
    if path.resolve() == campaign.resolve():
        raise ConfigError(
            f"base = {base!r} is this campaign file itself ({str(campaign)!r}); base names "
            "the scenario file the campaign's runs vary"
        )
    try:
        return read_scenario_data(path)
    except ConfigError as exc:
        raise ConfigError(f"base = {base!r}: {exc}") from None


def load_campaign(path: str | Path, *, allow_large: bool = False) -> Campaign:
    """Read, validate and expand a campaign file; every run's scenario is validated too.

    Every wrong key and value of the file is reported at once (one ConfigError listing them,
    as for a scenario file); the runs' scenarios are validated after, when the file is right.

    Raises:
        ConfigError: An unknown key or axis, a bad value or distribution, a grid axis that
            repeats a value, no runs, more runs than ``max_runs`` without ``allow_large``, or
            a run whose scenario is invalid (the error names the run, its values and the
            base file).
    """
    from ftcontrol.scenario import _Table, collected, parse_scenario, read_toml

    path = Path(path)
    raw = read_toml(path, "campaign file")
    errors: list[str] = []  # the file's problems, all reported together

    def check(fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)``, or :data:`_BAD` with its ConfigError recorded."""
        try:
            return fn(*args)
        except ConfigError as exc:
            errors.append(str(exc))
            return _BAD

    top = _Table(raw, "", errors, doc="campaign")
    name = top.string("name", path.stem)
    base_rel = top.string("base", required=True)
    seed = top.integer("seed", 0, minimum=0)
    max_runs = top.integer("max_runs", DEFAULT_MAX_RUNS, minimum=1)
    base_data = check(_read_base, path, base_rel) if isinstance(raw.get("base"), str) else _BAD
    blocks = top.table("blocks")
    for key, value in blocks.data.items():
        blocks.used.add(key)
        if not isinstance(value, Mapping):
            errors.append(f"blocks.{key} must be a table of that kind's parameters, got {value!r}")
    fixed: dict[str, Any] = {}
    ft = top.table("fixed")
    for key, value in ft.data.items():
        ft.used.add(key)
        axis = check(_axis, key, "fixed")
        if axis is not _BAD and (v := check(_check_value, axis, value, f"fixed.{key}")) is not _BAD:
            fixed[key] = v
    grid: dict[str, list[Any]] = {}
    sizes: list[int] = []  # every axis' length, also of one in error: the campaign's size
    gt = top.table("grid")
    for key, values in gt.data.items():
        gt.used.add(key)
        axis = check(_axis, key, "grid")
        if not isinstance(values, list):
            errors.append(f"grid.{key} must be a list of values, got {values!r}")
            continue
        if not values:
            errors.append(f"grid.{key} is empty: the campaign would expand to no runs")
            continue
        sizes.append(len(values))
        if axis is _BAD:
            continue
        checked = [check(_check_value, axis, v, f"grid.{key}") for v in values]
        if any(v is _BAD for v in checked):
            continue
        # a value twice is the same run twice (one row: the table keeps one per run id)
        repeated = [v for i, v in enumerate(checked) if v in checked[:i]]
        if repeated:
            errors.append(
                f"grid.{key} = {values!r} repeats {', '.join(map(repr, dict.fromkeys(repeated)))}"
                ": give each value once"
            )
            continue
        grid[key] = checked
    rt = top.table("random")
    samples = rt.integer("samples", 1)
    if samples < 1:
        errors.append(f"random.samples = {samples}: the campaign would expand to no runs")
        samples = 1
    random: dict[str, Any] = {}
    for key, spec in rt.data.items():
        if key == "samples":
            continue
        rt.used.add(key)
        axis = check(_axis, key, "random")
        if axis is not _BAD and check(_check_distribution, spec, axis, f"random.{key}") is None:
            random[key] = spec
    top.finish()
    sections = {"fixed": ft.data, "grid": gt.data, "random": set(rt.data) - {"samples"}}
    for axis_name in sorted({k for keys in sections.values() for k in keys}):
        where = [s for s, keys in sections.items() if axis_name in keys]
        if len(where) > 1:
            errors.append(
                f"axis {axis_name!r} is set in more than one of fixed/grid/random "
                f"({', '.join(f'{s}.{axis_name}' for s in where)}): set it in one"
            )
    size = samples * math.prod(sizes)
    if size > max_runs and not allow_large:  # before expanding: a million runs cost 3 GB
        errors.append(
            f"campaign {name!r} expands to {size} runs, more than max_runs = {max_runs}; "
            "pass --yes (or raise max_runs in the file) to run them"
        )
    if errors:
        raise collected(str(path), errors)
    if blocks.data:
        base_data[BLOCKS_KEY] = dict(blocks.data)
    c = Campaign(name, str(path), base_data, seed, max_runs, fixed, grid, random, samples)
    runs = _expand(c)
    for r in runs:
        for name_, value in r.values.items():
            _check_value(AXES[name_], value, f"run {r.index}: {name_}")
    unused = _unused_blocks(base_data, runs)
    if unused:
        raise collected(str(path), unused)
    from ftcontrol.sim import check_run_cost

    for r in runs:
        try:
            sc = parse_scenario(r.scenario, f"{name}#{r.index}")
            if not allow_large:
                check_run_cost(sc)
        except FtcontrolError as exc:
            raise ConfigError(
                f"run {r.index} ({r.values}) of base {base_rel!r} is not a valid scenario: {exc}"
            ) from None
    object.__setattr__(c, "runs", runs)
    return c


def _unused_blocks(base: dict[str, Any], runs: list[RunSpec]) -> list[str]:
    """Why each ``[blocks."<kind>"]`` table no run applies is refused: its kind is none the
    kind axes swap in (a typo'd import path: silently unused before), or it is the base's
    own (whose parameters are the base's table)."""
    tables = base.get(BLOCKS_KEY, {})
    own = {axis: section_kind(base, axis) for axis in KIND_AXES}
    applied = {
        r.values[axis]
        for r in runs
        for axis in KIND_AXES
        if axis in r.values and r.values[axis] != own[axis]
    }
    valid = ", ".join(sorted(applied)) or (
        f"none: the campaign has no {' / '.join(KIND_AXES)} axis that swaps in another kind"
    )
    out = []
    for kind in tables:
        if kind in applied:
            continue
        axes = [a for a, k in own.items() if k == kind]
        if axes:
            section = KIND_AXES[axes[0]][0]
            out.append(
                f'blocks."{kind}": {kind!r} is the base scenario\'s own [{section}] kind; its '
                f"parameters are the base's [{section}] table (set them there)"
            )
        else:
            out.append(
                f'blocks."{kind}" is not the kind of any block the campaign\'s runs swap in '
                f"(by {' / '.join(KIND_AXES)}): {valid}"
            )
    return out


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
    "beyond_drive_limits": (
        "",
        "the desired trajectory was beyond the drives' reach, run by "
        "simulation.beyond_drive_limits",
    ),
    "false_alarms": ("", "detections on a joint with no fault"),
    "n_faults": ("", "faults injected"),
    "faults_json": ("", "the faults injected and what became of them, as JSON (joints from 1)"),
    "diagnoses_withdrawn": ("", "diagnoses the detector withdrew"),
    "safe_stop_s": ("s", "when the supervisor's safe stop began (empty: none)"),
    "dead_joint_stray_rad": (
        "rad",
        "largest stray from its plan of a joint whose drive was lost (free swing, stuck) "
        "until it was held (ftcontrol.metrics.joint_hold; empty: no such fault)",
    ),
    "dead_joint_held_after_s": (
        "s",
        "longest delay from such a fault to its joint being held (empty: none such, or one "
        "never held)",
    ),
    "dead_joints_fell": (
        "",
        "such joints that strayed beyond 0.05 rad of their plan before they were held "
        "(ftcontrol.metrics.joint_hold)",
    ),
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
    "off_path_s": (
        "s",
        "time the target was out of reach after the first fault, to the end or a safe stop "
        "(the arm waited off the path)",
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
    # the blocks that ran (SimResult.blocks): <role>_kind beside the axis' in.<role>_kind, the
    # parameters as JSON text like faults_json (a dot would name a joint, parameter or axis)
    **{
        f"{role}_{what}": ("", doc.format(role=role))
        for role in ("controller", "detector", "supervisor")
        for what, doc in (
            ("kind", "the {role} that ran: a bundled kind or a plug-in's import path"),
            (
                "params_json",
                "the {role}'s parameters as it ran them, as JSON (sorted keys; a vector's "
                "broadcast to the joints; empty: not recorded)",
            ),
        )
    },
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
    # which blocks ran, with what: a kind axis' value alone does not say a [blocks] table's
    # parameters (and a bundled block's defaults are in no campaign file)
    for role in ("controller", "detector", "supervisor"):
        entry = (getattr(result, "blocks", None) or {}).get(role)
        ran = isinstance(entry, Mapping)
        row[f"{role}_kind"] = str(entry.get("kind")) if ran else None
        row[f"{role}_params_json"] = (
            json.dumps(entry.get("params") or {}, sort_keys=True) if ran else None
        )
    for key in ("cartesian_rms_error_mm", "cartesian_max_error_mm"):
        row[key] = metrics["tracking"].get(key)
    row["final_cartesian_rms_error_mm"] = metrics["final_window"].get("cartesian_rms_error_mm")
    row["outside_joint_range"] = bool(metrics["run"].get("outside_joint_range", False))
    row["beyond_drive_limits"] = bool(metrics["run"].get("beyond_drive_limits", False))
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
    dead = [e for e in f.get("faults", []) if e.get("stray_rad") is not None]
    row["dead_joint_stray_rad"] = max((e["stray_rad"] for e in dead), default=None)
    held = [e["held_after_s"] for e in dead]
    row["dead_joint_held_after_s"] = max(held) if held and None not in held else None
    row["dead_joints_fell"] = sum(bool(e.get("fell")) for e in dead)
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
    row["off_path_s"] = f.get("after", {}).get("off_path_s") if f else None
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
    return run_with_result(spec)[0]


def run_with_result(spec: RunSpec) -> tuple[dict[str, Any], Any]:
    """:func:`run_one`, and the run's :class:`ftcontrol.result.SimResult` (None when it
    failed before its first step); never raises."""
    from ftcontrol.blocks.protocol import PluginError
    from ftcontrol.errors import SimulationDiverged
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    row: dict[str, Any] = {"run_id": spec.run_id, "index": spec.index}
    row |= {f"in.{k}": v for k, v in spec.values.items()}
    start = time.perf_counter()
    result = None
    try:
        sc = parse_scenario(spec.scenario, f"run {spec.index}")
        try:
            result = simulate(sc, allow_large=True)  # its cost checked when it was loaded
            row["status"] = "ok"
            row["error"] = ""
        except (SimulationDiverged, PluginError) as exc:
            if exc.result is None:  # a plug-in refused before the run: no rows to score
                raise
            result = exc.result  # the steps before it, scored like any run's
            row["status"] = "diverged" if isinstance(exc, SimulationDiverged) else "failed"
            row["error"] = str(exc)
        row |= result_row(result, compute_metrics(result))
    except FtcontrolError as exc:  # a deliberate error: its message says it all
        row["status"] = "failed"
        row["error"] = str(exc)
    except Exception as exc:  # a failed run is a row, not the end of the campaign
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"
    row["wall_time_s"] = time.perf_counter() - start
    return row, result


# -- the table ------------------------------------------------------------------------------


#: The columns every campaign's table has (what :meth:`ResultTable.rows` and the analysis
#: read first).
TABLE_COLUMNS = ("run_id", "index", "status")


def read_table(path: Path, columns: Sequence[str] = TABLE_COLUMNS) -> list[dict[str, Any]]:
    """The rows of a campaign's ``results.parquet``.

    Raises:
        ConfigError: It cannot be read as Parquet, or lacks one of ``columns`` (no campaign's
            table); the message names the file and the columns missing.
    """
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
        raise ConfigError(
            f"{str(path)!r} cannot be read as a campaign's table ({exc}); move it away, or "
            "choose another directory"
        ) from None
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise ConfigError(
            f"{str(path)!r} is not a campaign's table: it has no column "
            f"{', '.join(map(repr, missing))} (its columns: "
            f"{', '.join(table.column_names[:8]) or 'none'}"
            f"{', ...' if len(table.column_names) > 8 else ''})"
        )
    return table.to_pylist()


class ResultTable:
    """The rows of one campaign in ``DIR``: appended to ``rows.jsonl`` as runs finish (one
    line each, cheap and append-only: an interruption keeps every finished row), gathered into
    ``results.parquet`` by :meth:`compact`. Both are recorded in ``DIR``'s manifest
    (:mod:`ftcontrol.writers.manifest`): the journal by name (it grows), the table with its
    hash."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.journal = out / "rows.jsonl"
        self.final = out / "results.parquet"
        self._fh: Any = None

    def _gathered(self) -> list[dict[str, Any]]:
        """The rows of ``results.parquet`` (none without one); see :func:`read_table`."""
        return read_table(self.final) if self.final.exists() else []

    def _journaled(self) -> list[dict[str, Any]]:
        """The rows of ``rows.jsonl`` (none without one); a line cut short by a kill is
        skipped (its run is simply done again).

        Raises:
            ConfigError: A whole line that is no campaign row.
        """
        if not self.journal.exists():
            return []
        try:
            # a kill can cut a character short too: that line is skipped as any cut line
            text = self.journal.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise ConfigError(f"{str(self.journal)!r} cannot be read: {exc.strerror}") from None
        rows = []
        for k, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # cut short by a kill (not only the last line: see append)
            if not (isinstance(row, dict) and all(c in row for c in TABLE_COLUMNS)):
                raise ConfigError(
                    f"{str(self.journal)!r}, line {k}, is not a campaign's row (no "
                    f"{'/'.join(TABLE_COLUMNS)}); move the file away, or choose another directory"
                )
            rows.append(row)
        return rows

    def rows(self) -> list[dict[str, Any]]:
        """Every row written so far (gathered and journal), one per run id, in run order.

        Raises:
            ConfigError: ``results.parquet`` or ``rows.jsonl`` is not a campaign's (named).
        """
        rows = self._gathered() + self._journaled()
        seen: dict[str, dict[str, Any]] = {r["run_id"]: r for r in rows}
        return sorted(seen.values(), key=lambda r: r["index"])

    def done(self) -> set[str]:
        """Run ids with a row."""
        return {r["run_id"] for r in self.rows()}

    def append(self, row: dict[str, Any]) -> None:
        """Write one row now (one line, flushed)."""
        if self._fh is None:
            from ftcontrol.writers import manifest

            self.out.mkdir(parents=True, exist_ok=True)
            cut = self.journal.is_file() and _ends_without_newline(self.journal)
            self._fh = self.journal.open("a", encoding="utf-8")
            if cut:  # a line cut short by a kill: the rows after it go on lines of their own
                self._fh.write("\n")
            manifest.record(self.out, [self.journal], hashed=False)
        self._fh.write(json.dumps(row, allow_nan=True) + "\n")
        self._fh.flush()

    def compact(self) -> Path:
        """Gather every row into ``results.parquet`` and remove the journal."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from ftcontrol.writers import manifest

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
            manifest.write_atomically(self.out, self.final, lambda p: pq.write_table(table, p))
        if self.journal.exists():
            self.journal.unlink()
            manifest.forget(self.out, [self.journal.name])
        return self.final


def _ends_without_newline(path: Path) -> bool:
    with path.open("rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            return False
        f.seek(-1, os.SEEK_END)
        return f.read(1) != b"\n"


def run_many(specs: list[RunSpec]) -> list[dict[str, Any]]:
    """Each spec's runner (:func:`run_one` by default) on it, in turn (one task carries a few
    runs: less overhead per run)."""
    import importlib

    def runner(spec: RunSpec) -> Callable[[RunSpec], dict[str, Any]]:
        if not spec.runner:
            return run_one
        module, _, name = spec.runner.partition(":")
        return getattr(importlib.import_module(module), name)

    return [runner(s)(s) for s in specs]


def warm(scenario: dict[str, Any]) -> None:
    """Compile (or load) one run's closed loop into the on-disk cache, and run nothing: the
    workers that run it next load it instead of each compiling it. Never raises (a run that
    cannot be built says so in its own row)."""
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import prepare

    try:
        loop = prepare(parse_scenario(scenario, "warm-up"))
        if loop.native:
            loop.callback()
    except Exception:  # the run itself reports it
        return


def warm_ups(todo: list[RunSpec]) -> list[dict[str, Any]]:
    """One scenario per distinct compiled loop among the runs: its arm and its blocks' kinds
    (the parameters' values do not change what is compiled)."""
    seen: dict[tuple, dict[str, Any]] = {}
    for r in todo:
        data = r.scenario
        key = (repr(data.get("model")), repr(data.get("equip")),
               *(section_kind(data, axis) for axis in KIND_AXES))  # fmt: skip
        seen.setdefault(key, data)
    return list(seen.values())


def _chunks(todo: list[RunSpec], workers: int) -> list[list[RunSpec]]:
    """Runs in chunks of up to 4, at least 4 chunks a worker, so that the last ones balance."""
    size = max(1, min(CHUNK, len(todo) // (4 * max(workers, 1))))
    return [todo[i : i + size] for i in range(0, len(todo), size)]


#: What a campaign (and ``ftcontrol benchmark``) writes into its ``--out``, each recorded in
#: the folder's manifest (:mod:`ftcontrol.writers.manifest`) when written: ``--overwrite``
#: removes what the manifest lists and refuses to run over a user's file of one of these
#: names (the analysis' files in ``analysis/`` have a manifest of their own there).
CAMPAIGN_FILES = (
    "campaign.json",
    "rows.jsonl",
    "results.parquet",
    "score.json",
    "score.md",
)


def _meta(c: Campaign) -> dict[str, Any]:
    return {
        "name": c.name,
        "signature": c.signature,
        "seed": c.seed,
        "code": code_fingerprint(),
        "runs": len(c.runs),
        "source": c.source,
        "axes": {"fixed": c.fixed, "grid": c.grid, "random": c.random, "samples": c.samples},
        "base_scenario": c.base_data,
    }


def read_meta(path: Path, whole: bool = False) -> dict[str, Any]:
    """A campaign's ``campaign.json`` (with ``whole``: its name, signature and run count
    checked too, as a resume or ``--overwrite`` reads them).

    Raises:
        ConfigError: It cannot be read, is not JSON, or is not a JSON object (a campaign's
            ``name``, ``signature``, ``runs``...); the message names the file.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{str(path)!r} cannot be read: {exc.strerror or exc}") from None
    except ValueError as exc:  # not UTF-8, or not JSON
        raise ConfigError(
            f"{str(path)!r} is not a campaign's description (not JSON: {exc}); move it away, "
            "or choose another directory"
        ) from None
    if not isinstance(data, dict):
        raise ConfigError(
            f"{str(path)!r} is not a campaign's description (a JSON object with the "
            f"campaign's name, signature and runs; got a JSON {type(data).__name__}); move it "
            "away, or choose another directory"
        )
    wrong = [
        key
        for key, kind in (("name", str), ("signature", str), ("runs", int))
        if whole and (not isinstance(data.get(key), kind) or isinstance(data.get(key), bool))
    ]
    if wrong:
        raise ConfigError(
            f"{str(path)!r} is not a campaign's description: "
            + ", ".join(f"{k} = {data.get(k)!r}" for k in wrong)
            + " (a campaign's has its name and signature as text, its runs as a count); move "
            "it away, or choose another directory"
        )
    return data


def _holds_nothing(out: Path) -> bool:
    from ftcontrol.writers.manifest import MANIFEST

    return not any(p.name not in (MANIFEST, f"{MANIFEST}.part") for p in out.iterdir())


def check_output(c: Campaign, out: Path, overwrite: bool) -> None:
    """Refuse, before anything runs or is written, an output directory the campaign cannot
    write to: ``out`` is a file, a name the campaign writes is a folder, or ``out`` holds
    files but not this campaign's table (unless ``overwrite``: then :func:`clear_output`
    decides). To resume, the table there must be readable (checked now).

    Raises:
        ConfigError: Any of these, naming the file or folder.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} exists and is not a directory")
    if not out.is_dir():
        return
    for name in CAMPAIGN_FILES:
        if (out / name).is_dir():
            raise ConfigError(
                f"--out: {str(out / name)!r} is a folder; a campaign writes a file there"
            )
    if _holds_nothing(out) or overwrite:
        return
    meta = out / "campaign.json"
    if not meta.is_file():
        raise ConfigError(
            f"--out {str(out)!r} is not empty and holds no campaign; choose another directory "
            "or pass --overwrite (it removes only what ftcontrol wrote there)"
        )
    other = read_meta(meta, whole=True)
    same = other.get("signature") == c.signature
    if same and other.get("code") == code_fingerprint():
        ResultTable(out).rows()  # resume: a table that cannot be read is refused now
        return
    if same:
        raise ConfigError(
            f"--out {str(out)!r} holds this campaign's rows, written by other ftcontrol "
            "code (or models) than this: they would be stale; pass --overwrite to run "
            "it again, or choose another directory"
        )
    raise ConfigError(
        f"--out {str(out)!r} holds campaign {other.get('name', '?')!r} "
        f"({other.get('runs', '?')} runs), not this one ({c.name!r}, {len(c.runs)} runs); "
        "choose another directory or pass --overwrite"
    )


def clear_output(out: Path) -> list[str]:
    """For ``--overwrite``: remove what ftcontrol wrote in ``out`` and in ``out/analysis/``
    (as their manifests list it, unchanged since), nothing else.

    Returns:
        The paths removed, relative to ``out``.

    Raises:
        ConfigError: A file of one of the names a campaign writes (:data:`CAMPAIGN_FILES`)
            is there and is not ftcontrol's (or was changed since); nothing is removed then.
    """
    from ftcontrol.writers import manifest
    from ftcontrol.writers.formats import ANALYSIS_FILES, FORMATS, with_format

    if not out.is_dir():
        return []
    removed = manifest.clear(out, CAMPAIGN_FILES, option="--out")
    analysis = out / "analysis"
    if analysis.is_dir():  # the last campaign's analysis is stale; a file of that name is a user's
        every = {n for fmt in FORMATS for n in with_format(ANALYSIS_FILES, fmt)}
        gone = manifest.clear(analysis, (), removable=sorted(every), option="--out")
        removed += [f"analysis/{n}" for n in gone]
    return removed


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
    say: Callable[[str], None] | None = None,
) -> CampaignReport:
    """Run every run of a campaign not yet in ``out``'s table; rows are written as runs end.

    The local pool starts its workers with ``forkserver``: a script that calls this must
    guard its top level with ``if __name__ == "__main__":``, as any multiprocessing code.

    Args:
        c: The campaign (:func:`load_campaign`).
        out: Output directory (``campaign.json``, ``results.parquet``).
        jobs: Local processes (default: every core); ignored with ``scheduler``.
        scheduler: Address of a Dask distributed scheduler to run on instead.
        overwrite: Run afresh: remove what ftcontrol wrote in ``out`` (its manifest says
            which files; a user's file stays, and one of a name the campaign writes is
            refused), after the checks and the scheduler's connection.
        progress: Called with (runs done, runs failed) after each run.
        connect_timeout: How long the scheduler may take to answer, handshake included [s]
            (:func:`connect_scheduler`).
        say: Where to say what ``overwrite`` removed (default: stderr).

    Raises:
        ConfigError: ``out`` holds another campaign or a user's file in the way, or its table
            cannot be read; the scheduler cannot be reached (nothing is started, removed or
            written then).
        KeyboardInterrupt: Interrupted; every finished row is kept.
    """
    from ftcontrol.writers import manifest

    check_output(c, out, overwrite)
    client = None
    if scheduler is not None:  # before anything is removed or written
        client = connect_scheduler(scheduler, connect_timeout)
    try:
        removed = clear_output(out) if overwrite else []
    except BaseException:
        if client is not None:
            client.close()
        raise
    if removed:
        (say or _to_stderr)(
            f"--overwrite removed {len(removed)} file{'s' if len(removed) != 1 else ''} "
            f"ftcontrol wrote in {out}: {', '.join(removed)}"
        )
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "campaign.json"
    text = json.dumps(_meta(c), indent=2) + "\n"  # whole or not at all: a kill leaves the old
    manifest.write_atomically(out, meta, lambda p: p.write_text(text, encoding="utf-8"))
    table = ResultTable(out)
    rows = table.rows()
    have = {r["run_id"] for r in rows}
    todo = [r for r in c.runs if r.run_id not in have]
    done = len(c.runs) - len(todo)
    failed = sum(1 for r in rows if r.get("status") != "ok")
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
            client.gather(client.map(warm, warm_ups(todo), pure=False))  # compiled once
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
                # each distinct loop compiled once, on every core, before the runs load it
                pending = [pool.submit(warm, data) for data in warm_ups(todo)]
                try:
                    for fut in pending:
                        fut.result()
                    pending = [pool.submit(run_many, chunk) for chunk in _chunks(todo, workers)]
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


def _to_stderr(line: str) -> None:
    import sys

    print(f"  {line}", file=sys.stderr, flush=True)


def _bounded(fn: Callable[[], Any], seconds: float) -> Any:
    """``fn()`` in a thread of its own, given up after ``seconds`` (TimeoutError; the thread,
    a daemon, is left to its wait)."""
    import threading

    result: dict[str, Any] = {}

    def target() -> None:
        try:
            result["value"] = fn()
        except BaseException as exc:  # handed to the caller
            result["error"] = exc

    thread = threading.Thread(target=target, name="ftcontrol-connect", daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        raise TimeoutError(f"no answer within {seconds:g} s")
    if "error" in result:
        raise result["error"]
    return result["value"]


#: Time [s] the scheduler's handshake may take beyond the connection's own timeout: so that
#: a refused connection fails with distributed's own reason, not as a silent peer.
HANDSHAKE_GRACE = 0.25


def _probe_scheduler(address: str, timeout: float) -> None:
    """Open one connection to ``address``, take Dask's handshake and close it, all bounded.

    ``distributed.Client(address, timeout=...)`` does not bound this: its
    ``distributed.comm.core.connect`` retries the TCP connection until the timeout, then
    writes its handshake and awaits the peer's with no timeout, so a peer that accepts the
    connection and never answers (not a Dask scheduler, or one that is stuck) makes the
    client wait forever.

    Raises:
        OSError: The connection failed (nobody listens there, an unknown host...).
        TimeoutError: The peer accepted the connection but sent no handshake in time.
    """
    import asyncio

    from distributed.comm import connect

    async def probe() -> None:
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout + HANDSHAKE_GRACE)
        await comm.close()

    # a loop of its own, in a thread of its own (the caller may be running a loop)
    _bounded(lambda: asyncio.run(probe()), timeout + 2 * HANDSHAKE_GRACE)


def connect_scheduler(address: str, timeout: float) -> Any:
    """A Dask client of the scheduler at ``address``, or ConfigError after ``timeout`` s.

    The scheduler must first answer Dask's handshake within ``timeout`` (+
    :data:`HANDSHAKE_GRACE`; :func:`_probe_scheduler`: distributed's own timeout does not
    cover it); the client then connects, given ``timeout`` again, in a thread given up after
    that time: no step of the connection waits longer.

    Raises:
        ConfigError: Dask distributed is not installed (the ``cluster`` extra), or the
            scheduler does not answer in time (the message names the address).
    """
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--scheduler needs Dask distributed: pip install 'ftcontrol[cluster]'"
        ) from None

    def refuse(why: str) -> ConfigError:
        return ConfigError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s ({why}); "
            "nothing was started"
        )

    try:
        _probe_scheduler(address, timeout)
    except TimeoutError:  # before OSError: TimeoutError is one
        raise refuse(
            "it accepted the connection but did not answer Dask's handshake: is it a Dask "
            "scheduler?"
        ) from None
    except (OSError, ValueError, TypeError) as exc:  # no connection; an address distributed refuses
        raise refuse(str(exc) or type(exc).__name__) from None
    try:
        return _bounded(lambda: Client(address, timeout=timeout), timeout + HANDSHAKE_GRACE)
    except (OSError, TimeoutError) as exc:
        raise refuse(str(exc) or type(exc).__name__) from None
