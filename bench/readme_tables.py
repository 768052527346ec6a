"""The README's measured tables, regenerated from the scenarios at this commit.

    .venv/bin/python bench/readme_tables.py [--only NAME ...]          # print them
    .venv/bin/python bench/readme_tables.py --check [--only NAME ...]  # README up to date?
    .venv/bin/python bench/readme_tables.py --write [--timings] [--only NAME ...]
    .venv/bin/python bench/readme_tables.py --list                     # names and sources

Each measured table of ``README.md`` (``--readme PATH``: another file) sits between two
markers, ``<!-- table: NAME -->`` and ``<!-- /table -->``, a blank line closing the table
before the second; :data:`TABLES` says which function measures it. ``--check`` measures
every table (or those of ``--only``) and exits 1 with a unified diff when a committed one
differs; ``--write`` replaces the committed tables with what it measured (only the marked
regions change). Every number here is seeded and reproduces exactly at its printed
precision, except the **timing** tables (marked ``<!-- table: NAME, timing -->``: µs per
step, wall times, throughput, ratios of timings), which depend on the machine's speed and
load: ``--check`` skips them and ``--write`` keeps them unless ``--timings`` is given (run it
on an otherwise idle machine). A measured table may hold a timing cell (the nominal run's run
time): it is kept from the committed table unless ``--timings``.

Exit status: 0 (up to date, or written), 1 (``--check``: a table differs), 2 (the markers
are missing, repeated, unknown or misnamed; an unknown ``--only`` name). ``--check`` takes
about 35 s with a warm Numba cache on 2 cores (the fault benchmark's 240 runs and the lock
campaign's 72 most of it); ``--write --timings`` about 6 minutes more (the campaign
throughput's 200 + 400 runs per path).
"""

from __future__ import annotations

import argparse
import difflib
import functools
import re
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
README = ROOT / "README.md"
SCENARIOS = ROOT / "scenarios"
if str(BENCH) not in sys.path:  # the other bench scripts, imported as modules
    sys.path.insert(0, str(BENCH))

#: A cell that is a timing: measured with ``--timings``, else kept from the committed table.
TIMING = "\x00timing\x00"
#: What stands in a timing cell that has no committed value to keep.
UNMEASURED = "(not measured: `--write --timings`)"

START = re.compile(r"^(?P<indent>[ \t]*)<!-- table: (?P<name>[\w-]+)(?P<timing>, timing)? -->\s*$")
END = re.compile(r"^[ \t]*<!-- /table -->\s*$")


@dataclass(frozen=True)
class Table:
    """One measured table of the README.

    Attributes:
        name: Its marker's name.
        source: Where its numbers come from (script or module, function).
        build: Measures it: ``build(timings)`` returns the Markdown table (no indent, no
            trailing newline); a cell that is a timing is :data:`TIMING` unless ``timings``.
        timing: The whole table is timings (µs, wall times, throughput): left out of
            ``--check``, and of ``--write`` without ``--timings``.
    """

    name: str
    source: str
    build: Callable[[bool], str]
    timing: bool = False


class MarkerError(Exception):
    """The README's table markers do not match :data:`TABLES`."""


# --- the measurements --------------------------------------------------------------------------


def _words(items: Sequence[str]) -> str:
    """``1``, ``1 and 2``, ``1, 2 and 3``."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _fraction_words(x: float) -> str:
    """The initial masses' fraction of the true ones, in words."""
    words = {0.5: "half the true values", 1.0: "the true values", 2.0: "twice the true values"}
    return words.get(round(x, 6), f"{x:g} times the true values")


def nominal_table(timings: bool) -> str:
    """``scara_nominal`` (seed 1): tracking, saturation, final estimates, false alarms, and
    (a timing) the run's wall time."""
    import numpy as np

    from ftcontrol.arm import load_arm
    from ftcontrol.drives import DriveParams
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import load_scenario
    from ftcontrol.sim import simulate

    sc = load_scenario(SCENARIOS / "scara_nominal.toml")
    r = simulate(sc)
    m = compute_metrics(r)
    tr, fw, par = m["tracking"], m["final_window"], m["parameters"]
    e = np.linalg.norm(r.x - r.x_des, axis=1)
    k = int(np.argmax(e))  # the peak: during a saturation, or how long after one
    where = f"at {r.t[k]:.2f} s"
    if r.saturated[k].any():
        during = [str(j + 1) for j in np.flatnonzero(r.saturated[k])]
        where = f"the peak during joint {_words(during)}'s saturation"
    elif r.saturated[:k].any():
        last = int(np.flatnonzero(r.saturated[:k].any(axis=1))[-1])
        joints = [str(j + 1) for j in np.flatnonzero(r.saturated[last])]
        after = 1e3 * (r.t[k] - r.t[last] - r.dt)
        where += f", {after:.0f} ms after joint {_words(joints)}'s saturation ended"
    duration = m["run"]["duration_s"]
    tail = round(100 * (1 - fw["from_s"] / duration))
    rows = [
        (
            "RMS / max Cartesian error, whole run",
            f"{tr['cartesian_rms_error_mm']:.2f} mm / {tr['cartesian_max_error_mm']:.1f} mm "
            f"({where})",
        ),
        (
            f"RMS Cartesian error, last {tail} % ({fw['from_s']:g}–{duration:g} s)",
            f"{fw['cartesian_rms_error_mm']:.2f} mm",
        ),
    ]
    limit = DriveParams.from_model(load_arm(sc.model)).joint_torque_limit
    calm = []
    for j, frac in enumerate(m["torques"]["saturated_fraction"]):
        if frac == 0:
            calm.append(str(j + 1))
            continue
        first = float(r.t[np.flatnonzero(r.saturated[:, j])[0]])
        ms = 1e3 * float(r.saturated[:, j].sum()) * r.dt
        rows.append(
            (
                f"joint {j + 1} saturated (its drive at {limit[j]:.1f} N·m)",
                f"{100 * frac:.1f} % of the time ({ms:.0f} ms, from {first:.2f} s)",
            )
        )
    if calm:
        rows.append((f"joint{'s' if len(calm) > 1 else ''} {_words(calm)} saturated", "0 %"))
    est = ", ".join(
        f"{name} {f:.2f}{' kg' if i == 0 else ''} ({t:.1f})"
        for i, (name, f, t) in enumerate(
            zip(par["names"], par["final_kg"], par["true_kg"], strict=True)
        )
    )
    factor = statistics.median(
        i / t for i, t in zip(par["initial_kg"], par["true_kg"], strict=True)
    )
    rows.append(("final mass estimates (true)", f"{est}, from {_fraction_words(factor)}"))
    rows.append(("false alarms of the fault detector", str(m["faults"].get("false_alarms", 0))))
    run_time = TIMING
    if timings:
        walls = [r.wall_time] + [simulate(sc).wall_time for _ in range(6)]  # warm: median of 7
        wall = statistics.median(walls)
        run_time = (
            f"{wall:.2f} s for {duration:g} s simulated (real-time factor ≈ {duration / wall:.0f})"
        )
    rows.append(("run time", run_time))
    lines = ["| quantity | value |", "|---|---|"]
    lines += [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(lines)


def timestep_table(timings: bool) -> str:
    """``bench/timestep_resolution.py::table``: the planar arm's nominal run at five steps."""
    import timestep_resolution

    return timestep_resolution.table()


def drive_demand_table(timings: bool) -> str:
    """``bench/drive_demand.py::table``: what the bundled trajectories ask of the drives."""
    import drive_demand

    return drive_demand.table()


def perf_closed_loop_table(timings: bool) -> str:
    """``bench/bench_closed_loop.py`` (median of 7 paired repeats) on both planar nominal
    scenarios: costs per step [µs], the paired ratio, the real-time factor."""
    import bench_closed_loop

    lines = [
        "| scenario | bare rollout | closed loop (native callback) | ratio (paired) | closed "
        "loop, detector off | blocks alone | blocks alone, detector off | real-time factor |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in ("scara_nominal", "planar_2dof_nominal"):
        t = bench_closed_loop.measure(SCENARIOS / f"{name}.toml", repeats=7)
        ratio = f"{t.paired_ratio:.2f}" if t.comparable else "–"
        us = [f"{1e6 * x:.2f} µs" for x in (t.bare_rollout, t.closed)]
        rest = [f"{1e6 * x:.2f} µs" for x in (t.closed_nofdi, t.blocks, t.blocks_nofdi)]
        lines.append(
            f"| `{name}` | " + " | ".join([*us, ratio, *rest, f"{t.real_time_factor:.0f}"]) + " |"
        )
    return "\n".join(lines)


#: ``bench/bench_plugin.py``'s cases as the README names them.
PLUGIN_LABELS = {
    "bundled adaptive": "bundled adaptive",
    "sliding mode (Numba plug-in)": "sliding mode, Numba plug-in (`examples/controllers.py`)",
    "zero torque (Python plug-in)": "zero torque, pure-Python plug-in",
    "PD + feed-forward (Python, numpy)": "PD + nominal feed-forward, pure Python with numpy",
}


def perf_plugin_table(timings: bool) -> str:
    """``bench/bench_plugin.py`` (median of 7): each controller's cost per step [µs]."""
    import bench_plugin

    lines = ["| controller | per step | callback |", "|---|---|---|"]
    for name, t, native in bench_plugin.measure(repeats=7):
        lines.append(
            f"| {PLUGIN_LABELS[name]} | {1e6 * t:.1f} µs | {'native' if native else 'Python'} |"
        )
    return "\n".join(lines)


def lock_scenarios_table(timings: bool) -> str:
    """``bench/report_faults.py::lock_table``: the six SCARA lock scenarios."""
    import report_faults

    return report_faults.lock_table()


def fault_cases_table(timings: bool) -> str:
    """``bench/report_faults.py::fault_table``: one fault of every type on ``scara_nominal``."""
    import report_faults

    return report_faults.fault_table()


def detectability_table(timings: bool) -> str:
    """``bench/detectability.py::table`` on ``scara_nominal``."""
    import detectability

    return detectability.table()


def dead_joint_table(timings: bool) -> str:
    """``bench/dead_joint.py::table``: dead joints on the spatial and equipped arms."""
    import dead_joint

    return dead_joint.table()


def weak_faults_table(timings: bool) -> str:
    """``bench/weak_faults.py::table``: losses of effectiveness on the spatial and equipped
    arms."""
    import weak_faults

    return weak_faults.table()


def thresholds_table(timings: bool) -> str:
    """``bench/weak_faults.py::thresholds_table``: every nominal arm's thresholds and noise
    floor."""
    import weak_faults

    return weak_faults.thresholds_table()


def spatial_verify_table(timings: bool) -> str:
    """``bench/report_spatial.py::verify_table``: the serial chain's verify errors."""
    import report_spatial

    return report_spatial.verify_table()


def spatial_runs_table(timings: bool) -> str:
    """``bench/report_spatial.py::scenario_table``: every bundled spatial scenario."""
    import report_spatial

    return report_spatial.scenario_table()


#: The planar verify table's rows: (label, the checks of ``ftcontrol.verify`` shown).
VERIFY_ROWS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("M: hand vs Pinocchio / MuJoCo", ("M: hand vs Pinocchio", "M: hand vs MuJoCo")),
    (
        "Vm: closed form vs Kronecker / vs Pinocchio C",
        ("Vm: closed form vs Kronecker", "Vm: hand vs Pinocchio C"),
    ),
    ("Vm q̇ vs MuJoCo `qfrc_bias`", ("Vm q̇: hand vs MuJoCo",)),
    ("∂M/∂q vs finite differences", ("dM/dq: hand vs finite differences",)),
    ("Ṁ − 2Vm skew (finite differences)", ("Ṁ − 2Vm skew-symmetric",)),
    ("Y: hand vs Pinocchio recipe", ("Y: hand vs Pinocchio recipe",)),
    ("inverse dynamics vs `mj_inverse`", ("inverse dynamics: hand vs MuJoCo",)),
    ("energy drift, {T:g} s zero torque (relative)", ("energy conserved, zero torque",)),
)  # {T}: the energy check's duration (ftcontrol.verify.ENERGY_T)


def verify_table(timings: bool) -> str:
    """``ftcontrol.verify`` on the planar models (200 states, seed 0): largest relative
    errors of the hand-derived equations."""
    import report_spatial

    from ftcontrol import available_models, load_arm
    from ftcontrol.verify import ENERGY_T, verify

    planar = [m for m in available_models() if load_arm(m).is_planar]
    by = {(c.model, c.name): c for c in verify(planar, n_states=200, seed=0).checks}
    lines = ["| check | " + " | ".join(f"`{a}`" for a in planar) + " |"]
    lines.append("|---|" + "---|" * len(planar))
    for label, names in VERIFY_ROWS:
        cells = [report_spatial._cell([by[(a, n)] for n in names]) for a in planar]
        lines.append(f"| {label.format(T=ENERGY_T)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@functools.cache
def _campaign(path: str) -> Any:
    """Run the campaign file ``path`` (every core) in a temporary folder and read its table
    back (:class:`ftcontrol.writers.analysis.CampaignResults`); once a process."""
    from ftcontrol.campaign import load_campaign, run_campaign
    from ftcontrol.writers.analysis import load_results

    with tempfile.TemporaryDirectory() as tmp:
        run_campaign(load_campaign(ROOT / path), Path(tmp) / "out")
        return load_results(Path(tmp) / "out")


def _leaderboard() -> dict[str, Any]:
    """``bench/results/leaderboard.json``, recorded by ``bench/leaderboard.py`` (its 6 × 240
    runs take too long to measure again here; ``tests/test_readme_tables.py`` checks that the
    record is this commit's)."""
    import leaderboard

    return leaderboard.load()


def _table_only(table: str) -> str:
    return "\n".join(line for line in table.splitlines() if line.startswith("|"))


def fault_benchmark_table(timings: bool) -> str:
    """The bundled method's ``ftcontrol benchmark`` score (seed 0, 240 runs) from the
    leaderboard's record: ``score_table`` without its footer."""
    from ftcontrol.benchmark import score_table

    (entry,) = [m for m in _leaderboard()["methods"] if m["name"] == "fault-tolerant"]
    return _table_only(score_table(entry["score"]))


def fault_benchmark_onset_table(timings: bool) -> str:
    """The same runs by the old definitions (``score_onset``)."""
    from ftcontrol.benchmark import score_table_onset

    (entry,) = [m for m in _leaderboard()["methods"] if m["name"] == "fault-tolerant"]
    return _table_only(score_table_onset(entry["score"]["onset"]))


def leaderboard_table(timings: bool) -> str:
    """One row per method of ``bench/leaderboard.py`` (same seed, same draws)."""
    from ftcontrol.benchmark.score import _num

    rec = _leaderboard()
    lines = [
        "| method | tracked / degraded / stopped rightly / needlessly / lost | accommodated "
        "[%] | isolated ≤ 50 ms of visible [%] | of onset [%] | steady RMS median / p95 [mm] "
        "| within goal [%] | recovered [%] | dead joints held [%] | false alarms / run | "
        "fault-free runs with an alarm |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in rec["methods"]:
        o = m["score"]["overall"]
        c = o["outcomes"]
        lines.append(
            f"| {m['name']} | {c['tracked']} / {c['degraded']} / {c['stopped_rightly']} / "
            f"{c['stopped_needlessly']} / {c['lost']} | {_num(o['accommodated_pct'], '.0f')} | "
            f"{_num(o['isolated_visible_pct'], '.0f')} | {_num(o['isolated_onset_pct'], '.0f')} "
            f"| {_num(o['steady_rms_median_mm'], '.2f')} / {_num(o['steady_rms_p95_mm'], '.1f')} "
            f"| {_num(o['within_goal_pct'], '.0f')} | {_num(o['recovered_pct'], '.0f')} | "
            f"{_num(o.get('dead_joint_held_pct'), '.0f')} | "
            f"{_num(o['false_alarms_per_run'], '.2f')} | {o['fault_free_runs_with_alarm']} of "
            f"{o['fault_free_runs']} |"
        )
    return "\n".join(lines)


_CONTROLLER = {"classic": "classic", "fault_tolerant": "fault-tolerant"}
_TRAJECTORY = {"paper": "paper's", "fault_tolerant": "lock-tolerant"}


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.0f} %"


def lock_sweep_table(timings: bool) -> str:
    """``campaigns/lock_sweep.toml`` (72 runs), its ``summary_rows``: one row per controller
    and trajectory."""
    from ftcontrol.writers.analysis import summary_rows

    cr = _campaign("campaigns/lock_sweep.toml")
    lines = [
        "| controller | trajectory | runs | detected, right type | median detection | median "
        "recovery (never) | median / p95 post-fault RMS | path still reachable | false alarms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for it in summary_rows(cr):
        rec = "–" if it["recovery_s"] is None else f"{it['recovery_s']:.3f} s"
        reach = None if it["path_reachable"] is None else 100 * it["path_reachable"]
        cells = [
            _CONTROLLER[it["controller"]],
            _TRAJECTORY[it["redundancy"]],
            str(it["runs"]),
            f"{_pct(it['detected_pct'])}, {_pct(it['diagnosis_correct_pct'])}",
            f"{it['detection_delay_ms']:.1f} ms",
            f"{rec} ({_pct(it['never_recovered_pct'])})",
            f"{it['rms_after_mm']:.3g} / {it['rms_after_p95_mm']:.3g} mm",
            _pct(reach),
            str(it["false_alarms"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _mm(x: float) -> str:
    return f"{x:.1f}" if x < 100 else f"{x:.0f}"


def lock_sweep_redundancy_table(timings: bool) -> str:
    """``campaigns/lock_sweep.toml`` by locked joint (``summary_rows`` of each joint's runs):
    the mean path still reachable and the fault-tolerant controller's median post-fault RMS,
    paper's → lock-tolerant trajectory."""
    from ftcontrol.writers.analysis import CampaignResults, summary_rows

    cr = _campaign("campaigns/lock_sweep.toml")
    lines = [
        "| joint locked (random time) | path still reachable: paper's → lock-tolerant | "
        "fault-tolerant controller's median post-fault RMS: paper's → lock-tolerant |",
        "|---|---|---|",
    ]
    joints = sorted({j for r in cr.rows if (j := cr.fault_joint(r)) is not None})
    for j in joints:
        rows = [r for r in cr.rows if cr.fault_joint(r) == j]
        items = summary_rows(CampaignResults(cr.directory, cr.meta, rows))
        ft = {it["redundancy"]: it for it in items if it["controller"] == "fault_tolerant"}
        paper, tolerant = ft["paper"], ft["fault_tolerant"]
        lines.append(
            f"| {j} | {100 * paper['path_reachable']:.0f} % → "
            f"{100 * tolerant['path_reachable']:.0f} % | {_mm(paper['rms_after_mm'])} → "
            f"{_mm(tolerant['rms_after_mm'])} mm |"
        )
    return "\n".join(lines)


#: ``bench/bench_campaign.py``'s paths as the README names them, and their fixed cost's note.
CAMPAIGN_LABELS = {
    "in this process": ("in the bench's own process (`run_one` in a loop)", ""),
    "pool, 1 worker": ("local pool, 1 worker (`forkserver`)", " (workers start, load the kernel)"),
    "pool, 2 workers": ("local pool, 2 workers (4 runs a task)", ""),
    "Dask, profiler on": ("Dask `LocalCluster`, profiler on", ""),
    "Dask, profiler off": ("Dask `LocalCluster`, profiler off", ""),
}


def campaign_throughput_table(timings: bool) -> str:
    """``bench/bench_campaign.py --runs 200`` on 2 workers: time per run, runs/s, parallel
    efficiency and fixed cost of each path."""
    import math

    import bench_campaign

    lines = [
        "| path | per run | runs/s | parallel efficiency (2 workers) | fixed cost |",
        "|---|---|---|---|---|",
    ]
    for p in bench_campaign.measure(runs=200, workers=2):
        label, note = CAMPAIGN_LABELS[p.name]
        eff = "–" if p.efficiency is None else f"{100 * p.efficiency:.0f} %"
        fixed = "–" if math.isnan(p.fixed) else f"{p.fixed:.1f} s{note}"
        lines.append(
            f"| {label} | {1e3 * p.per_run:.1f} ms | {1 / p.per_run:.0f} | {eff} | {fixed} |"
        )
    return "\n".join(lines)


#: Every measured table of the README, in the README's order.
TABLES: tuple[Table, ...] = (
    Table("nominal", "readme_tables.py::nominal_table (ftcontrol.metrics)", nominal_table),
    Table("drive_demand", "drive_demand.py::table", drive_demand_table),
    Table("timestep", "timestep_resolution.py::table", timestep_table),
    Table("perf_closed_loop", "bench_closed_loop.py::measure", perf_closed_loop_table, timing=True),
    Table("perf_plugin", "bench_plugin.py::measure", perf_plugin_table, timing=True),
    Table("lock_scenarios", "report_faults.py::lock_table", lock_scenarios_table),
    Table("leaderboard", "leaderboard.py (bench/results/leaderboard.json)", leaderboard_table),
    Table(
        "fault_benchmark",
        "ftcontrol.benchmark::score_table (bench/results/leaderboard.json)",
        fault_benchmark_table,
    ),
    Table(
        "fault_benchmark_onset",
        "ftcontrol.benchmark::score_table_onset (bench/results/leaderboard.json)",
        fault_benchmark_onset_table,
    ),
    Table("fault_cases", "report_faults.py::fault_table", fault_cases_table),
    Table("detectability", "detectability.py::table", detectability_table),
    Table("dead_joint", "dead_joint.py::table", dead_joint_table),
    Table("thresholds", "weak_faults.py::thresholds_table", thresholds_table),
    Table("weak_faults", "weak_faults.py::table", weak_faults_table),
    Table("spatial_verify", "report_spatial.py::verify_table", spatial_verify_table),
    Table("spatial_runs", "report_spatial.py::scenario_table", spatial_runs_table),
    Table("lock_sweep", "ftcontrol.writers.analysis::summary_rows", lock_sweep_table),
    Table(
        "lock_sweep_redundancy",
        "readme_tables.py::lock_sweep_redundancy_table (campaigns/lock_sweep.toml)",
        lock_sweep_redundancy_table,
    ),
    Table(
        "campaign_throughput", "bench_campaign.py::measure", campaign_throughput_table, timing=True
    ),
    Table("verify", "ftcontrol.verify", verify_table),
)


# --- the README's regions ------------------------------------------------------------------------


@dataclass(frozen=True)
class Region:
    """One marked table in a document: lines ``start`` (the opening marker) to ``end`` (the
    closing one), 0-based, and the body between them without its indent."""

    name: str
    timing: bool
    indent: str
    start: int
    end: int
    body: tuple[str, ...]


def regions(text: str) -> dict[str, Region]:
    """The marked tables of ``text`` by name.

    Raises:
        MarkerError: An opening marker without a closing one (or nested), a closing one
            without an opening one, or a name marked twice.
    """
    out: dict[str, Region] = {}
    lines = text.split("\n")
    open_: tuple[int, re.Match[str]] | None = None
    for i, line in enumerate(lines):
        if m := START.match(line):
            if open_ is not None:
                raise MarkerError(f"line {i + 1}: table {m['name']!r} opens inside another")
            open_ = (i, m)
        elif END.match(line):
            if open_ is None:
                raise MarkerError(f"line {i + 1}: <!-- /table --> without an opening marker")
            start, m = open_
            name, indent = m["name"], m["indent"]
            if name in out:
                raise MarkerError(f"line {start + 1}: table {name!r} is marked twice")
            body = tuple(s.removeprefix(indent) for s in lines[start + 1 : i])
            out[name] = Region(name, bool(m["timing"]), indent, start, i, body)
            open_ = None
    if open_ is not None:
        raise MarkerError(f"line {open_[0] + 1}: table {open_[1]['name']!r} is never closed")
    return out


def check_markers(found: dict[str, Region], tables: Iterable[Table] = TABLES) -> None:
    """Every table of ``tables`` marked once, no other marker, timing flags as registered.

    Raises:
        MarkerError: Saying what is wrong.
    """
    known = {t.name: t for t in tables}
    problems = [f"no markers for table {n!r}" for n in known if n not in found]
    problems += [f"unknown table {n!r} (not in TABLES)" for n in found if n not in known]
    for n, r in found.items():
        if n in known and r.timing != known[n].timing:
            want = f"<!-- table: {n}{', timing' if known[n].timing else ''} -->"
            problems.append(f"table {n!r}: its opening marker should read {want}")
    if problems:
        raise MarkerError("; ".join(problems))


def _cells(line: str) -> list[str]:
    """A table row's cells (a ``\\|`` inside a cell does not split it)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def fill_timings(table: str, committed: Sequence[str]) -> list[str]:
    """``table``'s lines with each :data:`TIMING` cell taken from the committed row of the
    same first cell (:data:`UNMEASURED` when there is none)."""
    keep = {}
    for line in committed:
        if line.startswith("|"):
            cells = _cells(line)
            keep[cells[0]] = cells
    out = []
    for line in table.split("\n"):
        if TIMING not in line:
            out.append(line)
            continue
        cells = _cells(line)
        old = keep.get(cells[0])
        for c, cell in enumerate(cells):
            if cell == TIMING:
                cells[c] = old[c] if old is not None and c < len(old) else UNMEASURED
        out.append("| " + " | ".join(cells) + " |")
    return out


def expected_body(t: Table, committed: Sequence[str], timings: bool) -> list[str]:
    """What region ``t`` should hold: the measured table, its timing cells filled from
    ``committed`` unless ``timings``, then a blank line."""
    return [*fill_timings(t.build(timings), committed), ""]


def diff(name: str, committed: Sequence[str], expected: Sequence[str]) -> str:
    """A unified diff of a table, committed → measured (empty when they are equal)."""
    return "".join(
        difflib.unified_diff(
            [f"{s}\n" for s in committed],
            [f"{s}\n" for s in expected],
            f"README.md, table {name} (committed)",
            f"table {name} (measured at this commit)",
            lineterm="\n",
        )
    )


def replace(text: str, found: dict[str, Region], bodies: dict[str, list[str]]) -> str:
    """``text`` with the regions named in ``bodies`` holding those lines (indented)."""
    lines = text.split("\n")
    for name in sorted(bodies, key=lambda n: -found[n].start):  # from the end: indices hold
        r = found[name]
        new = [f"{r.indent}{s}" if s else s for s in bodies[name]]
        lines[r.start + 1 : r.end] = new
    return "\n".join(lines)


def _select(only: Sequence[str] | None, tables: Sequence[Table]) -> list[Table]:
    if not only:
        return list(tables)
    names = [n for item in only for n in item.split(",") if n]
    known = {t.name: t for t in tables}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise MarkerError(f"unknown table(s) {unknown}; known: {', '.join(known)}")
    return [t for t in tables if t.name in names]


def _measure(t: Table, committed: Sequence[str], timings: bool) -> tuple[list[str], float]:
    """:func:`expected_body` and the time it took [s]."""
    start = time.perf_counter()
    body = expected_body(t, committed, timings)
    return body, time.perf_counter() - start


def check(
    only: Sequence[str] | None = None,
    readme: Path = README,
    out: Callable[[str], Any] = print,
    tables: Sequence[Table] = TABLES,
) -> int:
    """``--check``: measure the selected tables (timing tables left out) and compare them with
    ``readme``'s. Returns 0 when every one matches, else 1 (each diff passed to ``out``).

    Raises:
        MarkerError: See :func:`regions` and :func:`check_markers`.
    """
    found = regions(readme.read_text())
    check_markers(found, tables)
    status = 0
    for t in _select(only, tables):
        if t.timing:
            out(f"{t.name}: a timing table, not checked")
            continue
        body = found[t.name].body
        expected, took = _measure(t, body, timings=False)
        d = diff(t.name, body, expected)
        if d:
            out(d)
            status = 1
        out(f"{t.name}: {'DIFFERS' if d else 'up to date'} ({took:.1f} s)")
    return status


def write(
    only: Sequence[str] | None = None,
    timings: bool = False,
    readme: Path = README,
    out: Callable[[str], Any] = print,
    tables: Sequence[Table] = TABLES,
) -> int:
    """``--write``: measure the selected tables (the timing ones only with ``timings``) and
    replace ``readme``'s (re-read after measuring: only the tables change). Returns 0.

    Raises:
        MarkerError: See :func:`regions` and :func:`check_markers`.
    """
    found = regions(readme.read_text())
    check_markers(found, tables)
    bodies = {}
    for t in _select(only, tables):
        if t.timing and not timings:
            out(f"{t.name}: a timing table, kept (--timings measures it)")
            continue
        bodies[t.name], took = _measure(t, found[t.name].body, timings)
        changed = list(found[t.name].body) != bodies[t.name]
        out(f"{t.name}: {'rewritten' if changed else 'unchanged'} ({took:.1f} s)")
    # re-read: someone may have edited the prose while this measured
    text = readme.read_text()
    found = regions(text)
    check_markers(found, tables)
    readme.write_text(replace(text, found, bodies))
    return 0


def show(
    only: Sequence[str] | None = None,
    timings: bool = False,
    readme: Path = README,
    tables: Sequence[Table] = TABLES,
) -> int:
    """Print the selected tables as measured (timing cells as committed unless ``timings``;
    timing tables only with ``timings``). Returns 0."""
    found = regions(readme.read_text()) if readme.exists() else {}
    for t in _select(only, tables):
        if t.timing and not timings:
            print(f"<!-- {t.name}: a timing table (--timings measures it) -->\n")
            continue
        body = found[t.name].body if t.name in found else ()
        print(f"<!-- {t.name}: {t.source} -->")
        print("\n".join(expected_body(t, body, timings)))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module's docstring); returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help="exit 1 with a diff when out of date")
    mode.add_argument("--write", action="store_true", help="rewrite the marked tables")
    mode.add_argument("--list", action="store_true", help="list the tables and their sources")
    ap.add_argument("--timings", action="store_true", help="also measure the timing tables")
    ap.add_argument(
        "--only", action="append", metavar="NAME", help="only this table (repeatable, or a,b)"
    )
    ap.add_argument("--readme", type=Path, default=README, help="the file (default: README.md)")
    a = ap.parse_args(argv)
    if a.check and a.timings:
        ap.error("--check never measures timings (they depend on the machine's speed)")
    try:
        if a.list:
            for t in TABLES:
                print(f"{t.name:24s} {'timing  ' if t.timing else 'measured'}  {t.source}")
            return 0
        if a.check:
            return check(a.only, a.readme)
        if a.write:
            return write(a.only, a.timings, a.readme)
        return show(a.only, a.timings, a.readme)
    except MarkerError as exc:
        print(f"readme_tables: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
