"""Figures and a table of a campaign's results (the output directory of ``ftcontrol campaign``).

:func:`write_analysis` reads ``results.parquet`` and ``campaign.json`` and writes:

* ``fault_tolerance_map.png`` — per joint j, over the plane, the fraction of lock angles θ
  (uniform over the joint's range) for which a point stays within reach of the arm with joint
  j locked at θ (:mod:`ftcontrol.reach`): how much of the workspace survives a random lock of
  that joint. The nominal path is drawn on top, and the campaign's lock runs of that joint as
  points where the tool was at the fault, coloured by the fault-tolerant controller's RMS
  error after it (log scale), shaped by the redundancy resolution;
* ``lock_angle_map.png`` — per joint, the fraction of the whole nominal path within reach as
  a function of the lock angle θ (top), and the lock runs at (θ, fault time) coloured by the
  fraction of the rest of the path that stayed reachable (bottom), on the nominal joint
  trajectories q_j(t): which lock angles hurt, and when the arm passes through them;
* ``distributions.png`` — per fault type × controller (× redundancy), the two controllers side
  by side in the same colours throughout (with other axes that vary, a box per combination of
  their values, e.g. per controller_kind × detector_kind, a colour each), a panel per measure
  the runs have: detection delay and recovery time (runs whose fault happened), post-fault RMS
  error (without faults: the whole run's), the share of the path the locked arm still reaches
  (lock runs) and, in a campaign without faults, the time the most saturated drive was
  saturated; a measure no run has is left out (the figure shrinks);
* ``summary.md`` — one row per group with the counts, rates, medians and percentiles: per
  fault type, controller, redundancy (with that axis) and value of every other axis that varies
  across the runs (controller_kind, detector_kind, supervisor_kind, gain_scale...; not the
  fault's joint, time and seed, nor a ``[random]`` axis: the sample the rates are over).

The maps need lock runs of a planar 2- or 3-joint arm; without them they are skipped and
``summary.md`` says why (as it says why ``distributions.png`` is, when every run failed).
Failed runs count in the table (column ``failed``) but have no metrics to plot. A run
without a fault, in a campaign without a controller axis, is grouped under its controller's
kind (``adaptive``): it had nothing to reconfigure around, whatever ``[reconfiguration]``
says. The figures are :class:`~matplotlib.figure.Figure` objects on their own Agg canvas
(never ``pyplot``), as in :mod:`ftcontrol.writers.plots`: titled "<what> — <campaign>", their
panels lettered, log axes labelled in plain numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from ftcontrol.blocks.reference import build_trajectory
from ftcontrol.errors import ConfigError, FtcontrolError
from ftcontrol.reach import REACHABLE_MARGIN, reach_margins
from ftcontrol.writers.formats import ANALYSIS_FILES, DPI, FORMATS, check_format, with_format
from ftcontrol.writers.plots import _save as plots_save
from ftcontrol.writers.plots import panel_letters, plain_log_colorbar, plain_log_ticks

__all__ = [
    "ANALYSIS_FILES",
    "CampaignResults",
    "figure_distributions",
    "figure_fault_tolerance_map",
    "figure_lock_angle_map",
    "load_results",
    "path_reach_fraction",
    "plot_distributions",
    "plot_fault_tolerance_map",
    "plot_lock_angle_map",
    "summary_markdown",
    "summary_rows",
    "workspace_reach_fraction",
    "write_analysis",
]

#: The files :func:`write_analysis` writes, in order (the maps only with lock runs).

#: One colour per controller, in every figure.
CONTROLLER_COLORS = {"classic": "tab:orange", "fault_tolerant": "tab:blue"}
CONTROLLER_LABELS = {"classic": "classic controller", "fault_tolerant": "fault-tolerant controller"}
#: Colours of the other controllers (a fault-free run's controller kind, a plug-in), in order.
_OTHER_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")


def controller_colors(ctrls: Iterable[str]) -> dict[str, str]:
    """A colour per controller of ``ctrls``: :data:`CONTROLLER_COLORS`', else the next of
    the other colours."""
    out: dict[str, str] = {}
    k = 0
    for c in ctrls:
        if c in CONTROLLER_COLORS:
            out[c] = CONTROLLER_COLORS[c]
        elif c not in out:
            out[c] = _OTHER_COLORS[k % len(_OTHER_COLORS)]
            k += 1
    return out


def controller_label(c: str) -> str:
    """``fault-tolerant controller``, ``adaptive controller``, ..."""
    return CONTROLLER_LABELS.get(c, f"{c} controller")


#: One marker per redundancy resolution, in every figure.
REDUNDANCY_MARKERS = {"paper": "o", "fault_tolerant": "D"}
REDUNDANCY_LABELS = {"paper": "paper's trajectory", "fault_tolerant": "fault-tolerant redundancy"}
#: Grid of the workspace heat map (per axis) and lock angles per joint.
MAP_GRID = 200
MAP_ANGLES = 90

_GROUP_COLUMNS = ("fault type", "controller", "redundancy")
#: Axes that never add a group of their own: the first three have their columns above; a run's
#: fault joint, fault time and seed are where and when its fault hit, the sample the rates and
#: medians are over (the maps show them one by one).
_NOT_GROUPED = frozenset(
    {"fault_type", "controller", "redundancy", "fault_joint", "fault_time", "seed"}
)


# --- the data ---------------------------------------------------------------------------------


@dataclass
class CampaignResults:
    """A campaign's table and description, as read from its output directory.

    Attributes:
        directory: The directory read.
        meta: ``campaign.json`` (name, signature, runs, source, axes, base_scenario).
        rows: One dict per run of ``results.parquet``, in run order.
        axes: Every axis the campaign names or its rows have (``in.<axis>`` columns).
        group_axes: The axes beyond fault type, controller and redundancy that the summary and
            the box plots group by (:meth:`_group_axes`).
    """

    directory: Path
    meta: dict[str, Any]
    rows: list[dict[str, Any]]
    axes: set[str] = field(init=False)
    group_axes: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        ax = self.meta.get("axes", {})
        names = {k for part in ("fixed", "grid", "random") for k in (ax.get(part) or {})}
        names |= {k[3:] for r in self.rows for k in r if k.startswith("in.")}
        self.axes = names
        self.group_axes = self._group_axes()

    @property
    def name(self) -> str:
        return str(self.meta.get("name") or self.directory.name)

    @property
    def base(self) -> dict[str, Any]:
        return self.meta.get("base_scenario") or {}

    def _base_fault(self) -> dict[str, Any]:
        faults = self.base.get("faults") or [{}]
        return faults[0] if faults else {}

    def fault_type(self, row: dict[str, Any]) -> str | None:
        """The run's fault type (None: no fault)."""
        value = row.get("in.fault_type", self._base_fault().get("type"))
        return None if value is None else str(value)

    def fault_joint(self, row: dict[str, Any]) -> int | None:
        """The joint that failed, counted from 1 (None: no fault)."""
        value = row.get("in.fault_joint", self._base_fault().get("joint"))
        return None if value is None else int(value)

    def fault_time(self, row: dict[str, Any]) -> float | None:
        """When the fault happened [s] (None: no fault)."""
        value = row.get("in.fault_time", self._base_fault().get("time"))
        return None if value is None else float(value)

    def controller(self, row: dict[str, Any]) -> str:
        """``classic`` or ``fault_tolerant``: the controller axis' value, or without one, for a
        run with a fault, the base scenario's (reconfiguration on or off). A run without a
        fault and without a controller axis never had anything to reconfigure around: it is
        its controller's kind (``adaptive``, or the ``controller_kind`` axis' value)."""
        if row.get("in.controller") is not None:
            return str(row["in.controller"])
        if self.fault_type(row) is None:
            kind = row.get("in.controller_kind") or (self.base.get("controller") or {}).get("kind")
            return str(kind or "nominal")
        table = self.base.get("supervisor") or self.base.get("reconfiguration") or {}
        enabled = table.get("enabled", True)  # [supervisor]; before it, [reconfiguration]
        return "fault_tolerant" if enabled else "classic"

    def redundancy(self, row: dict[str, Any]) -> str | None:
        """``paper`` or ``fault_tolerant`` with a redundancy axis, else None."""
        value = row.get("in.redundancy")
        return None if value is None else str(value)

    def _group_axes(self) -> tuple[str, ...]:
        """:attr:`group_axes`: the other axes whose value varies across the runs
        (``controller_kind``, ``detector_kind``, ``gain_scale``...): each adds a column to the
        summary and a box to the box plots. Not a ``[random]`` axis (a draw per run: the
        sample, as the fault's joint, time and seed are); the kind axes first, then in the
        campaign module's order."""
        from ftcontrol.campaign import AXES, KIND_AXES

        random = set((self.meta.get("axes") or {}).get("random") or {})
        varying = [
            a
            for a in self.axes - _NOT_GROUPED - random
            if len({_cell_value(r.get(f"in.{a}")) for r in self.rows}) > 1
        ]
        order = [*KIND_AXES, *AXES]
        return tuple(sorted(varying, key=lambda a: (order.index(a) if a in order else 99, a)))

    @property
    def group_columns(self) -> tuple[str, ...]:
        """The names of :meth:`group`'s parts: the summary's first columns."""
        base = _GROUP_COLUMNS if self.has_groups_of_redundancy else _GROUP_COLUMNS[:2]
        return (*base, *self.group_axes)

    def group(self, row: dict[str, Any]) -> tuple[str, ...]:
        """(fault type, controller[, redundancy], *the values of :attr:`group_axes`): the rows
        of the summary and the boxes."""
        key = (self.fault_type(row) or "none", self.controller(row))
        if "redundancy" in self.axes:
            key += (self.redundancy(row) or "paper",)
        return key + tuple(_cell_value(row.get(f"in.{a}")) for a in self.group_axes)

    def groups(self) -> dict[tuple[str, ...], list[dict[str, Any]]]:
        """The rows by :meth:`group`, groups sorted (controllers and redundancies as listed in
        the campaign module: classic first, paper first; another axis' values as its grid
        lists them)."""
        order = {"classic": 0, "fault_tolerant": 1, "paper": 0}
        grid = (self.meta.get("axes") or {}).get("grid") or {}
        listed = [[_cell_value(v) for v in grid.get(a) or []] for a in self.group_axes]
        n = len(self.group_columns) - len(self.group_axes)

        def rank(key: tuple[str, ...]) -> list[tuple[int, str]]:
            head = [(order.get(v, 9), v) for v in key[:n]]
            return head + [
                (values.index(v) if v in values else len(values), v)
                for v, values in zip(key[n:], listed, strict=True)
            ]

        out: dict[tuple[str, ...], list[dict[str, Any]]] = {}
        for r in self.rows:
            out.setdefault(self.group(r), []).append(r)
        return dict(sorted(out.items(), key=lambda kv: rank(kv[0])))

    def variant(self, key: tuple[str, ...]) -> tuple[str, ...]:
        """What ran in the group ``key`` (of :meth:`group`): its controller and the values of
        :attr:`group_axes` (a box of its own, in a colour of its own)."""
        return (key[1], *key[len(key) - len(self.group_axes) :])

    def variant_label(self, variant: tuple[str, ...], sep: str = ", ") -> str:
        """``fault-tolerant controller``; with other axes their values, ``controller_kind =
        adaptive, detector_kind = momentum`` (joined by ``sep``), after the controller only
        where it varies and is not the controller_kind's value (a fault-free run's)."""
        if not self.group_axes:
            return controller_label(variant[0])
        values = dict(zip(self.group_axes, variant[1:], strict=True))
        parts = [f"{a} = {v}" for a, v in values.items()]
        ctrls = {self.controller(r) for r in self.rows}
        if len(ctrls) > 1 and variant[0] != values.get("controller_kind"):
            parts.insert(0, controller_label(variant[0]))
        return sep.join(parts)

    @property
    def has_groups_of_redundancy(self) -> bool:
        return "redundancy" in self.axes


#: The columns the analysis reads of every row (a table without them is no campaign's).
ANALYSIS_COLUMNS = ("index", "status")


def load_results(campaign_dir: Path) -> CampaignResults:
    """Read a campaign's output directory.

    Raises:
        ConfigError: ``campaign_dir`` is not a directory, or has no ``results.parquet`` or
            no ``campaign.json``, or one of them cannot be read or is no campaign's (the
            message names the file: a table without the columns every campaign's has, a
            ``campaign.json`` that is not a JSON object).
    """
    from ftcontrol.campaign import read_meta, read_table

    d = Path(campaign_dir)
    if not d.is_dir():
        what = "is not a directory" if d.exists() else "does not exist"
        raise ConfigError(
            f"{str(d)!r} {what}: expected the --out directory of `ftcontrol campaign`"
        )
    for name in ("results.parquet", "campaign.json"):
        if not (d / name).is_file():
            raise ConfigError(
                f"{str(d)!r} has no {name}: not the --out directory of `ftcontrol campaign`, or "
                "the campaign has not finished a run yet"
            )
    meta = read_meta(d / "campaign.json")
    rows = read_table(d / "results.parquet", ANALYSIS_COLUMNS)
    rows.sort(key=lambda r: r.get("index") or 0)
    return CampaignResults(d, meta, rows)


def _cell_value(value: Any) -> str:
    """An axis' value as a group key and a cell: ``—`` where a row has none."""
    return "—" if value is None else str(value)


def _ok(row: dict[str, Any]) -> bool:
    return row.get("status") != "failed"


def _values(rows: Iterable[dict[str, Any]], key: str, scale: float = 1.0) -> list[float]:
    """The finite values of column ``key`` (times ``scale``) in ``rows``."""
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, bool) or v is None:
            continue
        v = float(v)
        if math.isfinite(v):
            out.append(v * scale)
    return out


def _is_fault_run(row: dict[str, Any]) -> bool:
    """A run that had its fault (so detection and recovery mean something)."""
    return _ok(row) and row.get("fault_x_m") is not None


# --- the summary ------------------------------------------------------------------------------


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if values else None


def summary_rows(cr: CampaignResults) -> list[dict[str, Any]]:
    """One dict per group of :meth:`CampaignResults.groups`: the numbers of ``summary.md``
    (None where a group has nothing to measure)."""
    out = []
    for key, rows in cr.groups().items():
        ok = [r for r in rows if _ok(r)]
        faulty = [r for r in rows if _is_fault_run(r)]
        rec = _values(faulty, "recovery_time_s")
        rms = _values(faulty, "after_cartesian_rms_error_mm")
        item: dict[str, Any] = dict(zip(cr.group_columns, key, strict=True))
        item |= {
            "runs": len(rows),
            "failed": sum(r.get("status") != "ok" for r in rows),
            "detected_pct": 100.0 * np.mean([bool(r.get("detected")) for r in faulty])
            if faulty
            else None,
            "diagnosis_correct_pct": 100.0
            * np.mean([bool(r.get("diagnosis_correct")) for r in faulty])
            if faulty
            else None,
            "detection_delay_ms": _median(_values(faulty, "detection_delay_s", 1e3)),
            "recovery_s": _median(rec),
            "never_recovered_pct": 100.0 * (len(faulty) - len(rec)) / len(faulty)
            if faulty
            else None,
            "rms_after_mm": _median(rms),
            "rms_after_p95_mm": float(np.percentile(rms, 95)) if rms else None,
            "path_reachable": float(np.mean(v))
            if (v := _values(faulty, "locked_arm_reach_fraction"))
            else None,
            "rms_run_mm": _median(_values(ok, "cartesian_rms_error_mm")),
            "false_alarms": int(sum(_values(ok, "false_alarms"))),
        }
        out.append(item)
    return out


#: (key of :func:`summary_rows`, column title, format) of the summary table.
_SUMMARY_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("runs", "runs", "d"),
    ("failed", "failed", "d"),
    ("detected_pct", "detected [%]", ".0f"),
    ("diagnosis_correct_pct", "diagnosis correct [%]", ".0f"),
    ("detection_delay_ms", "median detection delay [ms]", ".1f"),
    ("recovery_s", "median recovery [s]", ".3f"),
    ("never_recovered_pct", "never recovered [%]", ".0f"),
    ("rms_after_mm", "median post-fault RMS [mm]", ".3g"),
    ("rms_after_p95_mm", "p95 post-fault RMS [mm]", ".3g"),
    ("path_reachable", "mean path reachable fraction", ".2f"),
    ("rms_run_mm", "median RMS, whole run [mm]", ".3g"),
    ("false_alarms", "false alarms", "d"),
)


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if spec == "d":
        return str(int(value))
    return format(float(value), spec)


def summary_table(cr: CampaignResults) -> str:
    """The Markdown table of :func:`summary_rows`."""
    keys = list(cr.group_columns)
    head = [*keys, *(title for _, title, _ in _SUMMARY_COLUMNS)]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(keys) + "---:|" * len(_SUMMARY_COLUMNS),
    ]
    for item in summary_rows(cr):
        cells = [str(item[k]) for k in keys]
        cells += [_fmt(item[k], spec) for k, _, spec in _SUMMARY_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _axes_text(cr: CampaignResults) -> str:
    ax = cr.meta.get("axes") or {}
    parts = []
    for k, v in (ax.get("fixed") or {}).items():
        parts.append(f"{k} = {v!r}")
    for k, v in (ax.get("grid") or {}).items():
        parts.append(f"{k} ∈ {v!r}")
    random = ax.get("random") or {}
    for k, v in random.items():
        parts.append(f"{k} ~ {v!r}")
    if random:
        parts.append(f"{ax.get('samples', 1)} sample(s) per grid point")
    return "; ".join(parts) or "none"


def summary_markdown(
    cr: CampaignResults, notes: Sequence[str] = (), files: Sequence[str] = ()
) -> str:
    """``summary.md``: a header (campaign, runs, signature, axes), the table, notes."""
    failed = sum(r.get("status") != "ok" for r in cr.rows)
    planned = cr.meta.get("runs", len(cr.rows))
    lines = [
        f"# Campaign {cr.name}",
        "",
        f"- runs: {len(cr.rows)} in the table"
        + (f" of {planned} planned" if planned != len(cr.rows) else "")
        + f", {failed} failed or diverged",
        f"- signature: `{cr.meta.get('signature', '?')}`",
        f"- source: `{cr.meta.get('source', '?')}`",
        f"- axes: {_axes_text(cr)}",
        "",
        summary_table(cr),
        "Rates, delays, recovery and post-fault errors are over the runs whose fault happened "
        "(failed runs have no metrics; diverged ones count up to the divergence). Recovery: "
        "median over the runs that recovered; *never recovered* is the share that did not. "
        "*Path reachable fraction*: the part of the path after a lock that the reduced arm "
        "could reach at all (geometry, whatever the controller did).",
    ]
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    if files:
        lines += ["", "## Figures", ""] + [f"- [{f}]({f})" for f in files]
    return "\n".join(lines) + "\n"


# --- geometry ---------------------------------------------------------------------------------


@dataclass
class _Geometry:
    lengths: np.ndarray  # (n,) [m]
    ranges: np.ndarray  # (n, 2) [rad]
    t: np.ndarray  # (T,) [s]
    path: np.ndarray  # (T, 2) [m], the nominal Cartesian path
    q: dict[str, np.ndarray]  # redundancy ("paper", "fault_tolerant") → (T, n) [rad]

    @property
    def n(self) -> int:
        return len(self.lengths)


def _geometry(cr: CampaignResults) -> _Geometry | str:
    """The arm and nominal trajectories of the campaign, or why there are none."""
    from ftcontrol import load_arm
    from ftcontrol.campaign import build_scenario
    from ftcontrol.kinematics import forward_kinematics_batch
    from ftcontrol.scenario import parse_scenario

    # campaign.json keeps the base with the campaign's [blocks."<kind>"] tables under
    # campaign.BLOCKS_KEY, no scenario key: build_scenario takes them out, as for every run
    base = build_scenario(cr.base, {})
    try:
        sc = parse_scenario(base, f"{cr.name} base scenario")
        arm = load_arm(sc.model, equip=sc.equip)
    except FtcontrolError as exc:
        return f"the base scenario's arm cannot be loaded ({exc})"
    if not arm.is_planar:
        return SPATIAL
    lengths = np.asarray(arm.params.length, dtype=float)
    if len(lengths) not in REACHABLE_MARGIN:
        return f"{arm.name} has {len(lengths)} joints; the reach maps are for planar 2R and 3R arms"
    ranges = np.array(arm.model.jnt_range, dtype=float).reshape(-1, 2)
    for j in range(len(lengths)):
        if not arm.model.jnt_limited[j] or ranges[j, 1] <= ranges[j, 0]:
            ranges[j] = (-math.pi, math.pi)
    t = np.linspace(0.0, sc.duration, max(2, round(200 * sc.duration) + 1))
    variants = ["paper"]
    if "redundancy" in cr.axes:
        variants = sorted(
            {cr.redundancy(r) or "paper" for r in cr.rows}, key=lambda v: v != "paper"
        )
    qs: dict[str, np.ndarray] = {}
    for v in variants:
        data = base if v != "fault_tolerant" else build_scenario(cr.base, {"redundancy": v})
        try:
            tc = parse_scenario(data, f"{cr.name} ({v})").trajectory
            traj = build_trajectory(tc.kind, tc.spec, arm)
        except (FtcontrolError, ValueError):
            continue
        qs[v] = traj.evaluate(np.clip(t, 0.0, traj.duration))[0]
    if not qs:
        return "the base scenario's trajectory cannot be built"
    path = forward_kinematics_batch(lengths, next(iter(qs.values())))
    return _Geometry(lengths, ranges, t, path, qs)


def workspace_reach_fraction(
    lengths: np.ndarray,
    joint: int,
    joint_range: tuple[float, float],
    *,
    grid: int = MAP_GRID,
    angles: int = MAP_ANGLES,
    tol: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fraction of lock angles for which each point of the plane stays within reach.

    Args:
        lengths: Link lengths [m], (n,), n = 2 or 3.
        joint: The locked joint, 0-based.
        joint_range: Its range [rad]; the lock angles are ``angles`` values uniform over it
            (bin centres).
        grid: Points per axis of the square grid over ±(l1 + … + ln).
        tol: Least reach margin [m] (default :data:`ftcontrol.reach.REACHABLE_MARGIN`).

    Returns:
        x (grid,), y (grid,) [m] and the fraction, (grid, grid) indexed [y, x], NaN beyond
        the full arm's reach.
    """
    lengths = np.asarray(lengths, dtype=float)
    tol = REACHABLE_MARGIN[len(lengths)] if tol is None else tol
    reach = float(lengths.sum())
    xs = np.linspace(-1.05 * reach, 1.05 * reach, grid)
    ys = xs.copy()
    gx, gy = np.meshgrid(xs, ys)
    lo, hi = joint_range
    thetas = lo + (np.arange(angles) + 0.5) * (hi - lo) / angles
    frac = (reach_margins(lengths, joint, thetas, gx, gy) >= tol).mean(axis=0)
    frac[np.hypot(gx, gy) > reach] = np.nan
    return xs, ys, frac


def path_reach_fraction(
    lengths: np.ndarray, joint: int, thetas: np.ndarray, path: np.ndarray, tol: float | None = None
) -> np.ndarray:
    """For each lock angle θ of ``joint`` (0-based), the fraction of ``path`` (T, 2) [m]
    within reach (reach margin ≥ ``tol``, default :data:`ftcontrol.reach.REACHABLE_MARGIN`)."""
    lengths = np.asarray(lengths, dtype=float)
    tol = REACHABLE_MARGIN[len(lengths)] if tol is None else tol
    path = np.asarray(path, dtype=float)
    return (reach_margins(lengths, joint, thetas, path[:, 0], path[:, 1]) >= tol).mean(axis=1)


# --- figures ----------------------------------------------------------------------------------


def _figure(width: float, height: float) -> Figure:
    """A Figure on its own Agg canvas (not known to pyplot), constrained layout."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path, dpi: float = DPI) -> Path:
    return plots_save(fig, path, dpi, tight=False)  # the figures lay out themselves


#: :func:`_geometry`'s answer for a spatial arm: no workspace geometry, the lock-time map.
SPATIAL = "a spatial arm: no planar reach geometry"


def figure_lock_time_map(cr: CampaignResults, n: int) -> Figure:
    """``fault_tolerance_map.png`` of a spatial arm: which joint locking when is tolerated.

    One panel per controller (and value of the other grouped axes,
    :attr:`CampaignResults.group_axes`: a panel per kind): each lock run at (fault time [s],
    joint), coloured by its post-fault RMS error [mm] (log scale, shared); a run the
    fault-tolerant controller ended in a safe stop (the path out of the reduced arm's reach) is
    a black cross.
    """
    variants = sorted(dict.fromkeys(cr.variant(k) for k in cr.groups()), key=_variant_order)
    fig = _figure(5.2 * len(variants) + 1.6, 0.45 * n + 3.0 + 0.3 * len(cr.group_axes))
    axes = fig.subplots(1, len(variants), sharey=True, squeeze=False)[0]
    runs = [r for r in cr.rows if cr.fault_type(r) == "lock" and _is_fault_run(r)]
    rms = [v for v in _values(runs, "after_cartesian_rms_error_mm") if v > 0]
    norm = LogNorm(min(rms), max(max(rms), 1.01 * min(rms))) if rms else None
    points = None
    rng = np.random.default_rng(0)  # a little vertical jitter: runs at one joint stay apart
    for ax, variant in zip(axes, variants, strict=True):
        mine = [r for r in runs if cr.variant(cr.group(r)) == variant]
        label = cr.variant_label(variant, sep="\n")  # a line per part: the panel is narrow
        stopped = [r for r in mine if r.get("safe_stop_s") is not None]
        shown = [
            r
            for r in mine
            if r not in stopped and r.get("after_cartesian_rms_error_mm") is not None
        ]
        if shown and norm is not None:
            points = ax.scatter(
                [cr.fault_time(r) for r in shown],
                [cr.fault_joint(r) + rng.uniform(-0.15, 0.15) for r in shown],
                c=[max(float(r["after_cartesian_rms_error_mm"]), norm.vmin) for r in shown],
                cmap="RdYlGn_r",
                norm=norm,
                s=70,
                edgecolors="black",
                linewidths=0.7,
                zorder=3,
            )
        if stopped:
            ax.scatter(
                [cr.fault_time(r) for r in stopped],
                [cr.fault_joint(r) for r in stopped],
                marker="x",
                color="black",
                s=70,
                zorder=3,
                label="safe stop (path out of reach)",
            )
            ax.legend(loc="upper right", fontsize="small")
        ax.set_title(
            f"{label}: {len(mine)} lock runs" + (
                f", {len(stopped)} safe stops" if stopped else ""
            ),
            fontsize="medium",
        )  # fmt: skip
        ax.set_xlabel("lock time [s]")
        ax.set_yticks(range(1, n + 1), [f"joint {j}" for j in range(1, n + 1)])
        ax.set_ylim(0.4, n + 0.6)
        ax.grid(True, alpha=0.3)
    if points is not None:
        plain_log_colorbar(fig.colorbar(points, ax=list(axes), label="post-fault RMS error [mm]"))
    if len(axes) > 1:
        panel_letters(list(axes))
    fig.suptitle(f"Lock times — {cr.name}\nwhich joint locking when the arm tolerates")
    return fig


def plot_lock_time_map(cr: CampaignResults, n: int, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_lock_time_map` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_lock_time_map(cr, n), path, dpi)


def _lock_rows(cr: CampaignResults, joint: int) -> list[dict[str, Any]]:
    """The lock runs of ``joint`` (counted from 1) that ran, with where the fault hit."""
    return [
        r
        for r in cr.rows
        if cr.fault_type(r) == "lock" and cr.fault_joint(r) == joint and _is_fault_run(r)
    ]


def _has_locks(cr: CampaignResults) -> bool:
    return any(cr.fault_type(r) == "lock" and _is_fault_run(r) for r in cr.rows)


def _scatter_by_redundancy(
    ax: Axes,
    cr: CampaignResults,
    rows: Sequence[dict[str, Any]],
    redundancies: list[str | None],
    x: Callable[[dict[str, Any]], float],
    y: Callable[[dict[str, Any]], float],
    value: Callable[[dict[str, Any]], float | None],
    *,
    cmap: str,
    norm: Normalize | None,
) -> PathCollection | None:
    """Scatter ``rows`` at (x(r), y(r)), one marker shape per redundancy mode, coloured by
    value(r) on ``cmap``/``norm``; a row whose value is None is a black cross.

    Appends the modes drawn to ``redundancies`` (for the legend). Returns the last coloured
    collection (for a colour bar), or None when nothing was coloured.
    """
    points = None
    for red in dict.fromkeys(cr.redundancy(r) for r in rows):
        if red not in redundancies:
            redundancies.append(red)
        sel = [(r, value(r)) for r in rows if cr.redundancy(r) == red]
        valued = [(r, v) for r, v in sel if v is not None]
        rest = [r for r, v in sel if v is None]
        if valued:
            points = ax.scatter(
                [x(r) for r, _ in valued],
                [y(r) for r, _ in valued],
                c=[v for _, v in valued],
                cmap=cmap,
                norm=norm,
                marker=REDUNDANCY_MARKERS.get(red or "paper", "o"),
                s=60,
                edgecolors="black",
                linewidths=0.8,
                zorder=4,
            )
        if rest:
            ax.scatter(
                [x(r) for r in rest],
                [y(r) for r in rest],
                marker="x",
                color="black",
                s=45,
                zorder=4,
            )
    return points


def _redundancy_handles(values: Iterable[str | None]) -> list[Line2D]:
    return [
        Line2D(
            [],
            [],
            linestyle="none",
            marker=REDUNDANCY_MARKERS.get(v or "paper", "o"),
            markerfacecolor="0.85",
            markeredgecolor="black",
            markersize=7,
            label="lock run" if v is None else REDUNDANCY_LABELS.get(v, str(v)),
        )
        for v in values
    ]


def _rms_text(cr: CampaignResults, rows: list[dict[str, Any]]) -> str:
    """'median post-fault RMS: fault-tolerant 2.3 mm, classic 150 mm' over ``rows``."""
    parts = []
    for ctrl in ("fault_tolerant", "classic"):
        v = _values([r for r in rows if cr.controller(r) == ctrl], "after_cartesian_rms_error_mm")
        if v:
            parts.append(f"{ctrl.replace('_', '-')} {np.median(v):.3g} mm")
    return ("median post-fault RMS: " + ", ".join(parts)) if parts else "no post-fault RMS"


def figure_fault_tolerance_map(cr: CampaignResults, geo: _Geometry) -> Figure:
    """``fault_tolerance_map.png`` (see the module docstring)."""
    n = geo.n
    fig = _figure(5.0 * n + 2.0, 6.2)
    axes = fig.subplots(1, n, sharex=True, sharey=True, squeeze=False)[0]
    shown = [
        r
        for j in range(1, n + 1)
        for r in _lock_rows(cr, j)
        if "controller" not in cr.axes or r.get("in.controller") == "fault_tolerant"
    ]
    rms = _values(shown, "after_cartesian_rms_error_mm")
    positive = [v for v in rms if v > 0]
    norm = None
    if positive:
        lo, hi = min(positive), max(positive)
        if hi <= lo * 1.5:
            lo, hi = lo / 2.0, hi * 2.0
        norm = LogNorm(lo, hi)
    cmap_err = "RdYlGn_r"
    reach = float(geo.lengths.sum())
    image = points = None
    redundancies: list[str | None] = []
    for j, ax in enumerate(axes):
        xs, ys, frac = workspace_reach_fraction(geo.lengths, j, tuple(geo.ranges[j]))
        image = ax.imshow(
            100.0 * frac,
            origin="lower",
            extent=(xs[0], xs[-1], ys[0], ys[-1]),
            cmap="Blues",
            vmin=0.0,
            vmax=100.0,
            interpolation="bilinear",
        )
        cs = ax.contour(xs, ys, 100.0 * frac, levels=[25, 50, 75], colors="white", linewidths=0.7)
        ax.clabel(cs, fmt="%.0f %%", fontsize="x-small")
        circle = np.linspace(0, 2 * np.pi, 361)
        ax.plot(reach * np.cos(circle), reach * np.sin(circle), color="0.5", lw=0.8)
        ax.plot(0.0, 0.0, marker="+", color="black", ms=10, mew=1.5)
        ax.plot(geo.path[:, 0], geo.path[:, 1], color="white", lw=4.0, zorder=3)
        ax.plot(
            geo.path[:, 0], geo.path[:, 1], color="black", lw=1.6, zorder=3.1, label="nominal path"
        )
        ax.plot(
            *geo.path[0],
            marker="o",
            ms=7,
            mfc="white",
            mec="black",
            zorder=3.2,
            linestyle="none",
            label="start of the path",
        )
        rows = _lock_rows(cr, j + 1)
        mine = [r for r in shown if r in rows]

        def error_mm(r: dict[str, Any]) -> float | None:
            # Clipped to the colour scale's floor: a zero error has no place on a log scale.
            v = r.get("after_cartesian_rms_error_mm")
            return None if v is None or norm is None else max(float(v), norm.vmin)

        drawn = _scatter_by_redundancy(
            ax,
            cr,
            mine,
            redundancies,
            lambda r: r["fault_x_m"],
            lambda r: r["fault_y_m"],
            error_mm,
            cmap=cmap_err,
            norm=norm,
        )
        points = drawn if drawn is not None else points
        failed = sum(
            1
            for r in cr.rows
            if cr.fault_type(r) == "lock" and cr.fault_joint(r) == j + 1 and not _is_fault_run(r)
        )
        sub = _rms_text(cr, rows)
        runs = "run" if len(mine) == 1 else "runs"
        whose = " of the fault-tolerant controller" if "controller" in cr.axes else ""
        sub += f"\n{len(mine)} lock {runs}{whose} shown"
        if failed:
            sub += f"; {failed} failed, not shown"
        ax.set_title(f"joint {j + 1} locks at a random angle\n{sub}", fontsize="medium")
        ax.set_aspect("equal")
        ax.set_xlim(-1.05 * reach, 1.05 * reach)
        ax.set_ylim(-1.05 * reach, 1.05 * reach)
        ax.set_xlabel("x [m]")
        if j == 0:
            ax.set_ylabel("y [m]")
    assert image is not None
    fig.colorbar(
        image,
        ax=list(axes),
        location="right",
        fraction=0.03,
        pad=0.01,
        label="lock angles θ (over the joint's range)\nafter which the point stays reachable [%]",
    )
    if points is not None:
        who = "fault-tolerant controller" if "controller" in cr.axes else "runs"
        plain_log_colorbar(
            fig.colorbar(
                points,
                ax=list(axes),
                location="right",
                fraction=0.03,
                pad=0.01,
                label=f"post-fault RMS error [mm] ({who}),\nat the tool position when the joint "
                "locked",
            )
        )
    handles, labels = axes[0].get_legend_handles_labels()
    handles += _redundancy_handles(redundancies)
    labels += [h.get_label() for h in handles[len(labels) :]]
    fig.legend(handles, labels, loc="outside lower center", ncols=len(handles), fontsize="small")
    panel_letters(list(axes))
    fig.suptitle(
        f"Fault-tolerance map — {cr.name}\nwhere in the workspace a lock of each joint hurts "
        "(dark: reachable after most locks)"
    )
    return fig


def plot_fault_tolerance_map(
    cr: CampaignResults, geo: _Geometry, path: Path, dpi: float = DPI
) -> Path:
    """Save :func:`figure_fault_tolerance_map` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_fault_tolerance_map(cr, geo), path, dpi)


def figure_lock_angle_map(cr: CampaignResults, geo: _Geometry) -> Figure:
    """``lock_angle_map.png`` (see the module docstring)."""
    n = geo.n
    fig = _figure(4.4 * n + 1.4, 7.2)
    axes = fig.subplots(
        2, n, sharex="col", squeeze=False, gridspec_kw={"height_ratios": [1.0, 2.2]}
    )
    norm = Normalize(0.0, 100.0)
    points = None
    redundancies: list[str | None] = []
    line_styles = {"paper": "-", "fault_tolerant": "--"}
    for j in range(n):
        top, ax = axes[0, j], axes[1, j]
        lo, hi = geo.ranges[j]
        thetas = np.linspace(lo, hi, 361)
        top.plot(
            thetas,
            100.0 * path_reach_fraction(geo.lengths, j, thetas, geo.path),
            color="black",
            lw=1.6,
        )
        top.set_ylim(-3.0, 103.0)
        top.set_title(f"joint {j + 1}", fontsize="medium")
        top.grid(True, alpha=0.3)
        if j == 0:
            top.set_ylabel("nominal path\nwithin reach [%]")
        for v, q in geo.q.items():
            ax.plot(
                q[:, j],
                geo.t,
                color="0.45",
                lw=1.2,
                ls=line_styles.get(v, ":"),
                zorder=2,
                label=f"nominal q{j + 1}(t)"
                + (f", {REDUNDANCY_LABELS.get(v, v)}" if "redundancy" in cr.axes else ""),
            )
            visited = (float(q[:, j].min()), float(q[:, j].max()))
            top.axvspan(*visited, color="0.85", zorder=0)
        rows = [r for r in _lock_rows(cr, j + 1) if r.get("fault_joint_angle_rad") is not None]
        drawn = _scatter_by_redundancy(
            ax,
            cr,
            rows,
            redundancies,
            lambda r: r["fault_joint_angle_rad"],
            cr.fault_time,
            lambda r: (
                None
                if r.get("locked_arm_reach_fraction") is None
                else 100.0 * r["locked_arm_reach_fraction"]
            ),
            cmap="RdYlGn",
            norm=norm,
        )
        points = drawn if drawn is not None else points
        ax.set_xlim(lo, hi)
        ax.set_ylim(0.0, float(geo.t[-1]))
        ax.set_xlabel(f"lock angle θ{j + 1} [rad]")
        ax.grid(True, alpha=0.3)
        if j == 0:
            ax.set_ylabel("fault time [s]")
    if points is not None:
        fig.colorbar(
            points,
            ax=list(axes[1]),
            location="right",
            fraction=0.03,
            pad=0.01,
            label="rest of the path within reach\nafter the lock [%]",
        )
    handles: list[Any] = []
    labels: list[str] = []
    for ax in axes[1]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            lab = lab.replace(f"q{list(axes[1]).index(ax) + 1}(t)", "q_j(t)")
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    handles.append(Patch(color="0.85", label="angles the nominal trajectory visits"))
    handles += _redundancy_handles(redundancies)
    labels += [h.get_label() for h in handles[len(labels) :]]
    fig.legend(
        handles, labels, loc="outside lower center", ncols=min(len(handles), 4), fontsize="small"
    )
    panel_letters([*axes[0], *axes[1]])
    fig.suptitle(
        f"Lock angles — {cr.name}\nwhich lock angles hurt: top, the share of the whole nominal "
        "path the arm still reaches; bottom, the lock runs"
    )
    return fig


def plot_lock_angle_map(cr: CampaignResults, geo: _Geometry, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_lock_angle_map` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_lock_angle_map(cr, geo), path, dpi)


@dataclass
class _Box:
    x: float
    controller: str
    rows: list[dict[str, Any]]
    variant: tuple[str, ...] = ()  # CampaignResults.variant: its colour and legend entry
    width: float = 0.3


def _variant_order(v: tuple[str, ...]) -> tuple[bool, str]:
    return v[0] != "classic", v[0]


def _layout_boxes(cr: CampaignResults) -> tuple[list[_Box], list[tuple[float, str]]]:
    """Box positions: one cluster per (fault type[, redundancy]), a box per controller (and
    value of the other grouped axes, :attr:`CampaignResults.group_axes`) side by side."""
    clusters: dict[tuple[str, ...], dict[tuple[str, ...], list[dict[str, Any]]]] = {}
    n = 3 if cr.has_groups_of_redundancy else 2
    for key, rows in cr.groups().items():
        ckey = (key[0], *key[2:n])
        clusters.setdefault(ckey, {})[cr.variant(key)] = rows
    boxes: list[_Box] = []
    ticks: list[tuple[float, str]] = []
    for i, (ckey, by_variant) in enumerate(clusters.items()):
        variants = sorted(by_variant, key=_variant_order)  # stable: the groups' order within
        step = min(0.4, 0.9 / len(variants))  # a cluster's boxes within its unit of the x axis
        for k, v in enumerate(variants):
            x = i + (k - (len(variants) - 1) / 2) * step
            boxes.append(_Box(x, v[0], by_variant[v], v, 0.75 * step))
        label = ckey[0] if ckey[0] != "none" else "no fault"
        if len(ckey) > 1:
            label += "\n" + REDUNDANCY_LABELS.get(ckey[1], ckey[1])
        ticks.append((float(i), label))
    return boxes, ticks


#: Colours of the boxes when other axes than the controller make them (a box per kind).
_VARIANT_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown",
                   "tab:olive", "tab:cyan", "tab:pink", "tab:red", "tab:gray")  # fmt: skip


def variant_colors(cr: CampaignResults, variants: Sequence[tuple[str, ...]]) -> dict[Any, str]:
    """A colour per variant of ``variants`` (:meth:`CampaignResults.variant`): the
    controller's (:func:`controller_colors`) while the controller alone makes the boxes, else
    one of :data:`_VARIANT_COLORS` each, in order."""
    if not cr.group_axes:
        by_ctrl = controller_colors(v[0] for v in variants)
        return {v: by_ctrl[v[0]] for v in variants}
    return {v: _VARIANT_COLORS[k % len(_VARIANT_COLORS)] for k, v in enumerate(variants)}


def _draw_boxes(
    ax: Axes, boxes: list[_Box], values: list[list[float]], colors: dict[Any, str]
) -> None:
    rng = np.random.default_rng(0)
    for box, vals in zip(boxes, values, strict=True):
        color = colors.get(box.variant, "tab:gray")
        if not vals:
            continue
        ax.boxplot(
            [vals],
            positions=[box.x],
            widths=box.width,
            whis=(0, 100),
            showfliers=False,
            patch_artist=True,
            boxprops={"facecolor": color, "alpha": 0.3, "edgecolor": color},
            medianprops={"color": color, "linewidth": 2.2},
            whiskerprops={"color": color},
            capprops={"color": color},
            manage_ticks=False,
        )
        jitter = rng.uniform(-0.23, 0.23, len(vals)) * box.width  # within the box
        ax.scatter(
            box.x + jitter, vals, s=16, color=color, edgecolors="black", linewidths=0.4, zorder=3
        )


#: The panels of ``distributions.png``: (what, a function drawing it on an axes).
_Panel = tuple[str, Callable[[Axes], None]]
#: (rows, columns) of ``distributions.png`` by its number of panels.
_GRIDS = {1: (1, 1), 2: (1, 2), 3: (1, 3), 4: (2, 2), 5: (2, 3), 6: (2, 3)}


def _saturation(rows: Sequence[dict[str, Any]]) -> tuple[list[float], list[str]]:
    """Per run of ``rows``, the time its most saturated drive was saturated [%], and that
    drive's name (the suffix of its ``saturated_fraction.<joint>`` column)."""
    values, joints = [], []
    for r in rows:
        cols = {
            k.partition(".")[2]: float(v)
            for k, v in r.items()
            if k.startswith("saturated_fraction.") and isinstance(v, int | float) and v == v
        }
        if cols:
            joint = max(cols, key=lambda j: cols[j])
            values.append(100.0 * cols[joint])
            joints.append(joint)
    return values, joints


def _distribution_panels(
    cr: CampaignResults, boxes: list[_Box], colors: dict[Any, str]
) -> list[_Panel]:
    """The panels of ``distributions.png`` that have data, in order: detection delay and
    recovery time (runs whose fault happened), post-fault RMS error (or, without faults, the
    whole run's), the share of the path the locked arm still reaches (lock runs), and, in a
    campaign without faults, the time the most saturated drive was saturated."""
    faulty = [[r for r in b.rows if _is_fault_run(r)] for b in boxes]
    ok = [[r for r in b.rows if _ok(r)] for b in boxes]
    panels: list[_Panel] = []

    def text_color(b: _Box) -> str:
        return colors.get(b.variant, "black")

    if any(faulty):

        def detection(ax: Axes) -> None:
            vals = [_values(rs, "detection_delay_s", 1e3) for rs in faulty]
            _draw_boxes(ax, boxes, vals, colors)
            top = blended_transform_factory(ax.transData, ax.transAxes)
            ax.set_ylabel("detection delay [ms]")
            ax.set_title("fault detection delay", fontsize="medium")
            for b, rs, v in zip(boxes, faulty, vals, strict=True):
                missed = len(rs) - len(v)
                if missed:
                    ax.text(
                        b.x,
                        0.97,
                        f"{missed} missed",
                        transform=top,
                        ha="center",
                        va="top",
                        fontsize="x-small",
                        color=text_color(b),
                    )
            if not any(vals):  # every fault missed: the counts are the panel
                ax.set_ylim(0.0, 1.0)

        def recovery(ax: Axes) -> None:
            vals = [_values(rs, "recovery_time_s") for rs in faulty]
            _draw_boxes(ax, boxes, vals, colors)
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            for b, rs, v in zip(boxes, faulty, vals, strict=True):
                if not rs:
                    continue
                never = len(rs) - len(v)
                style = {"transform": tr, "ha": "center", "color": text_color(b)}
                ax.text(
                    b.x,
                    0.98,
                    f"never\n{never}/{len(rs)}",
                    va="top",
                    fontsize="small",
                    fontweight="bold" if never else "normal",
                    **style,
                )
                if not v:  # nothing recovered: say so where the box would be
                    ax.text(
                        b.x,
                        0.4,
                        "none\nrecovered",
                        va="center",
                        fontsize="medium",
                        fontweight="bold",
                        rotation=90,
                        **style,
                    )
            all_rec = [x for v in vals for x in v]
            ax.set_ylim(0.0, 1.35 * max(all_rec) if all_rec else 1.0)
            ax.set_ylabel("recovery time [s]")
            ax.set_title("recovery time (count: never recovered)", fontsize="medium")

        panels += [("detection", detection), ("recovery", recovery)]

    key, what = "after_cartesian_rms_error_mm", "post-fault RMS error [mm]"
    rms = [[x for x in _values(rs, key) if x > 0] for rs in faulty]
    if not any(rms):  # no fault: the whole run's error
        key, what = "cartesian_rms_error_mm", "Cartesian RMS error, whole run [mm]"
        rms = [[x for x in _values(rs, key) if x > 0] for rs in ok]
    if any(rms):

        def error(ax: Axes) -> None:
            _draw_boxes(ax, boxes, rms, colors)
            flat = [x for v in rms for x in v]
            log = max(flat) > 10.0 * min(flat)
            if log:
                ax.set_yscale("log")
                plain_log_ticks(ax.yaxis)
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            by_cluster: dict[float, dict[str, list[list[float]]]] = {}
            for b, v in zip(boxes, rms, strict=True):
                by_cluster.setdefault(float(round(b.x)), {}).setdefault(b.controller, []).append(v)
            for center, by_ctrl in by_cluster.items():
                # the ratio of one box to one other: not among boxes of several kinds each
                d = {c: vs[0] for c, vs in by_ctrl.items() if len(vs) == 1}
                if key != "cartesian_rms_error_mm" and d.get("classic") and d.get("fault_tolerant"):
                    ratio = np.median(d["classic"]) / np.median(d["fault_tolerant"])
                    how = "lower" if ratio >= 1 else "higher"
                    ratio = max(ratio, 1 / ratio)
                    digits = 0 if ratio >= 10 else 1
                    text = f"fault-tolerant controller:\nmedian {ratio:.{digits}f}× {how}"
                    ax.text(
                        center,
                        0.98,
                        text,
                        transform=tr,
                        ha="center",
                        va="top",
                        fontsize="small",
                        fontweight="bold",
                    )
            if log:
                lo, hi = ax.get_ylim()
                ax.set_ylim(lo, hi * 8.0)
            else:
                ax.set_ylim(0.0, 1.4 * max(flat))
            ax.set_ylabel(what)
            ax.set_title(
                what.replace(" [mm]", "") + (" (log scale)" if log else ""), fontsize="medium"
            )

        panels.append(("error", error))

    reach = [_values(rs, "locked_arm_reach_fraction", 100.0) for rs in faulty]
    if any(reach):

        def reachable(ax: Axes) -> None:
            _draw_boxes(ax, boxes, reach, colors)
            ax.set_ylim(-3.0, 110.0)
            ax.set_ylabel("rest of the path within reach [%]")
            ax.set_title("path reachable after the lock (geometry)", fontsize="medium")

        panels.append(("reachable", reachable))

    if not any(faulty):
        sat = [_saturation(rs) for rs in ok]
        joints = {j for _, js in sat for j in js}
        if any(v for v, _ in sat):

            def saturation(ax: Axes) -> None:
                vals = [v for v, _ in sat]
                _draw_boxes(ax, boxes, vals, colors)
                ax.set_ylim(0.0, 1.25 * max(max(v) for v in vals if v) + 1e-9)
                which = next(iter(joints)) if len(joints) == 1 else "the most saturated joint"
                ax.set_ylabel("time saturated [%]")
                ax.set_title(f"drive saturation ({which})", fontsize="medium")

            panels.append(("saturation", saturation))
    return panels


def figure_distributions(cr: CampaignResults) -> Figure:
    """``distributions.png`` (see the module docstring): one panel per measure the campaign's
    runs have values of (:func:`_distribution_panels`), lettered (a), (b), ...

    Raises:
        ValueError: No run has a value to show (every run failed).
    """
    boxes, ticks = _layout_boxes(cr)
    variants = list(dict.fromkeys(b.variant for b in boxes))
    if not cr.group_axes:  # a box per controller: classic first, as ever
        variants.sort(key=_variant_order)
    colors = variant_colors(cr, variants)
    panels = _distribution_panels(cr, boxes, colors)
    if not panels:
        raise ValueError(f"no run of {cr.name} has metrics to show (all failed?)")
    rows, cols = _GRIDS.get(len(panels), (math.ceil(len(panels) / 3), 3))
    width = cols * max(5.0, 1.9 * len(ticks) + 1.0, 0.6 * len(boxes) + 1.0)
    fig = _figure(width, 4.2 * rows + 1.0)
    grid = fig.subplots(rows, cols, squeeze=False)
    axes = list(grid.flat)
    for ax in axes[len(panels) :]:
        fig.delaxes(ax)
    axes = axes[: len(panels)]
    for ax, (_, draw) in zip(axes, panels, strict=True):
        draw(ax)
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_xticks([x for x, _ in ticks], [lab for _, lab in ticks])
        ax.set_xlim(-0.6, len(ticks) - 0.4)
    if len(axes) > 1:
        panel_letters(axes)
    handles = [Patch(facecolor=colors[v], alpha=0.6, label=cr.variant_label(v)) for v in variants]
    # as many columns as the figure's width holds (a plug-in's import path is long)
    longest = max(len(h.get_label()) for h in handles)
    ncols = max(1, min(len(handles), int(width / (0.085 * longest + 0.7))))
    if not cr.group_axes:  # a controller's label each: one row, as ever
        ncols = len(handles)
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols)
    by = (
        ["fault type"]
        + (["redundancy"] if cr.has_groups_of_redundancy else [])
        + list(cr.group_axes)
    )
    fig.suptitle(
        f"Outcome distributions — {cr.name}\n{len(cr.rows)} runs by "
        + (", ".join(by[:-1]) + " and " + by[-1] if len(by) > 1 else by[0])
        + " (boxes: quartiles and median, whiskers: range, dots: runs)"
    )
    return fig


def plot_distributions(cr: CampaignResults, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_distributions` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_distributions(cr), path, dpi)


# --- everything -------------------------------------------------------------------------------


def _check_out(out: Path, default: bool, files: Sequence[str]) -> tuple[str, ...]:
    """Refuse, before anything is drawn, an output folder the analysis cannot write: a file
    there or above it, one that cannot be written, or a file of a name the analysis writes
    that is not ftcontrol's (not in the folder's manifest, or changed since).

    Returns:
        The last analysis' files there, in any format, that ftcontrol wrote and nobody
        changed: replaced, or removed when this analysis does not write them again.
    """
    from ftcontrol.writers import manifest
    from ftcontrol.writers.manifest import check_writable_dir

    if default and out.exists() and not out.is_dir():
        raise ConfigError(
            f"{str(out)!r} is a file, not a folder: `ftcontrol analyze` writes its figures "
            "there; move it away, or write elsewhere with --out"
        )
    check_writable_dir(out, "--out")
    if not out.is_dir():
        return ()
    every = sorted({n for fmt in FORMATS for n in with_format(ANALYSIS_FILES, fmt)})
    return tuple(manifest.plan_clear(out, files, every))  # the last analysis', any format


def write_analysis(
    campaign_dir: Path,
    out: Path | None = None,
    fmt: str = "png",
    dpi: float = DPI,
    say: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write the figures and the summary of a campaign's results (module docstring).

    What it writes is recorded in ``out``'s manifest (:mod:`ftcontrol.writers.manifest`): the
    next analysis there replaces it, a campaign's ``--overwrite`` removes it; a file of the
    user's is never written over (refused, before anything is drawn).

    Args:
        campaign_dir: The ``--out`` directory of ``ftcontrol campaign``.
        out: Where to write (default ``campaign_dir / "analysis"``), created if missing.
        fmt, dpi: The figures' format (``png``, ``pdf``, ``svg``) and PNG resolution.
        say: Where to say which files of the last analysis it removed, that this one does not
            write again (a map this campaign no longer gets); default: not said.

    Returns:
        The paths written, in the order of :data:`ANALYSIS_FILES` (without the maps when the
        campaign has no lock runs of a planar 2R/3R arm; ``summary.md`` says so then).

    Raises:
        ConfigError: ``campaign_dir`` has no ``results.parquet`` or ``campaign.json``, or one
            is no campaign's; ``out`` is a file, below one or cannot be written, or holds a
            user's file of a name the analysis writes.
    """
    from ftcontrol.writers import manifest

    check_format(fmt, dpi)
    cr = load_results(Path(campaign_dir))
    default = out is None
    out = Path(campaign_dir) / "analysis" if out is None else Path(out)
    files = with_format(ANALYSIS_FILES, fmt)
    last = _check_out(out, default, files)
    out.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    written: list[Path] = []
    if not _has_locks(cr):
        what = (
            "no fault axis and no fault in the base scenario"
            if not any(cr.fault_type(r) for r in cr.rows)
            else "no lock run that ran"
        )
        notes.append(f"Maps (fault_tolerance_map.png, lock_angle_map.png) skipped: {what}.")
    else:
        geo = _geometry(cr)
        if geo == SPATIAL:
            n = max(int(cr.fault_joint(r) or 0) for r in cr.rows)
            written.append(plot_lock_time_map(cr, n, out / files[0], dpi))
            notes.append(
                "A spatial arm: fault_tolerance_map.png shows the lock runs by joint and lock "
                "time (no planar reach geometry: lock_angle_map.png skipped)."
            )
        elif isinstance(geo, str):
            notes.append(f"Maps skipped: {geo}.")
        else:
            written.append(plot_fault_tolerance_map(cr, geo, out / files[0], dpi))
            written.append(plot_lock_angle_map(cr, geo, out / files[1], dpi))
    boxes, _ = _layout_boxes(cr)
    if _distribution_panels(cr, boxes, {}):
        written.append(plot_distributions(cr, out / files[2], dpi))
    else:
        notes.append("distributions.png skipped: no run has metrics (every run failed).")
    failed = [r for r in cr.rows if r.get("status") == "failed"]
    if failed:
        first = str(failed[0].get("error") or "").strip().splitlines()
        notes.append(
            f"{len(failed)} run(s) failed (no metrics), e.g. run {failed[0].get('index')}: "
            + (first[0] if first else "no message")
        )
    summary = out / ANALYSIS_FILES[3]
    summary.write_text(summary_markdown(cr, notes, [p.name for p in written]))
    written.append(summary)
    manifest.record(out, written)
    # the last analysis' files this one does not write again would be read as this one's
    stale = [n for n in last if n not in {p.name for p in written}]
    for name in stale:
        (out / name).unlink(missing_ok=True)
    manifest.forget(out, stale)
    if stale and say is not None:
        say(f"removed the last analysis' {', '.join(stale)} (not written this time)")
    return written
