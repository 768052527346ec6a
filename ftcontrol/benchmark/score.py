"""The benchmark's score: every run classified, every injected fault scored.

Each run has exactly one outcome (``outcome`` of its row, :func:`ftcontrol.benchmark.runs
.pair_columns`):

* **tracked**: no stop, and the steady RMS tool-path error (from 0.3 s after the last fault to
  the end, every row) within the run's goal, max(2 mm, 1.5 × the same window's error of the
  method's own fault-free twin);
* **degraded**: no stop, beyond the goal but within 20 mm;
* **stopped rightly**: a safe stop, and the rest of the path left what the arm reaches with
  the joints held in truth (:mod:`ftcontrol.benchmark.oracle`);
* **stopped needlessly**: a safe stop the path did not need;
* **lost**: the run diverged or failed, or went on beyond 20 mm of the path without stopping.

A fault is *accommodated* when its run ended tracked or stopped rightly: a fault before or
after a needless stop is not. Its isolation (the diagnosis of its joint in force 50 ms later
names its type: a revision in time counts) is scored from the instant it became visible in
the plant's readings (:mod:`ftcontrol.benchmark.oracle`); faults that never did are counted
apart. Onset-based figures stay beside them, and
:func:`score_onset` keeps the old definitions whole.

Every figure is a :class:`Measure`: per run a part (a numerator and a denominator, or values),
summed over the runs; :mod:`ftcontrol.benchmark.stats` resamples the same parts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftcontrol.benchmark.draws import RMS_GOAL_MM
from ftcontrol.metrics import DEAD_STRAY_RAD
from ftcontrol.scenario import FAULT_TYPES

# -- the score --------------------------------------------------------------------------------


def _pct(a: int, b: int) -> float | None:
    return 100.0 * a / b if b else None


def _quantile(x: list[float], q: float) -> float | None:
    return float(np.quantile(x, q)) if x else None


def _faults(row: Mapping[str, Any]) -> list[dict[str, Any]]:
    return json.loads(row.get("faults_json") or "[]")


def score_onset(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The benchmark's score *by the old definitions* (before the paired runs: faults after a
    safe stop left out, isolation from the onset, recovery into the fixed 1 mm band, the RMS
    over the runs that did not stop), kept so that the change of yardstick can be shown; from
    its table (:func:`ftcontrol.campaign.result_row` rows).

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
        # the old definition: the first diagnosis in time (rows recorded before revisions
        # counted hold "isolated" alone)
        isolated = sum(1 for f in faults if f.get("isolated_first", f["isolated"]))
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


def score_table_onset(s: Mapping[str, Any], label: str = "") -> str:
    """:func:`score_onset` as a Markdown table (one row per fault type, then all)."""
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


# -- the score: paired, every fault -----------------------------------------------------------

#: Stands for ∞ in a quantile's interpolation.
BIG = 1e300
OUTCOMES = ("tracked", "degraded", "stopped_rightly", "stopped_needlessly", "lost")


def outcome(row: Mapping[str, Any]) -> str:
    """The run's outcome (a row without one, which failed before it was scored: lost)."""
    value = row.get("outcome")
    return value if value in OUTCOMES else "lost"


def faults_of(row: Mapping[str, Any], kind: str | None = None) -> list[dict[str, Any]]:
    """The run's injected faults (``faults_json``), those of type ``kind`` only if given."""
    return [f for f in _faults(row) if kind is None or f["type"] == kind]


def _faulty_moving(row: Mapping[str, Any], kind: str | None) -> bool:
    """A faulty run (of a fault of ``kind``) whose path stayed within reach: the runs whose
    tracking is scored (a needless stop and a lost run included)."""
    return bool(faults_of(row, kind)) and outcome(row) != "stopped_rightly"


def _share(num: Any, den: Any) -> tuple[float, float]:
    return float(num), float(den)


@dataclass(frozen=True)
class Measure:
    """One figure of the score.

    Attributes:
        name: Its key in ``score.json``.
        kind: ``share`` (100 Σ num / Σ den [%]), ``mean`` (Σ num / Σ den), ``median`` or
            ``p95`` (of the values of every run).
        part: Per run and fault type (None: every fault): ``(num, den)`` for a share or a
            mean, a list of values for a quantile.
        unit: Unit of the figure.
        doc: What it counts.
    """

    name: str
    kind: str
    part: Callable[[Mapping[str, Any], str | None], Any]
    unit: str
    doc: str

    def aggregate(self, parts: list[Any]) -> float | None:
        """The figure from the runs' parts (None: nothing to count)."""
        if self.kind in ("share", "mean"):
            num = sum(p[0] for p in parts)
            den = sum(p[1] for p in parts)
            if not den:
                return None
            return (100.0 if self.kind == "share" else 1.0) * num / den
        values = np.array([v for p in parts for v in p], dtype=float)
        if not len(values):
            return None
        # an interpolation that reaches an infinite value (a path abandoned) is infinite
        finite = np.isfinite(values)
        big = np.where(finite, values, BIG)
        q = float(np.quantile(big, 0.5 if self.kind == "median" else 0.95))
        return q if q <= values[finite].max(initial=-math.inf) else math.inf

    def of(self, rows: list[Mapping[str, Any]], kind: str | None = None) -> float | None:
        """The figure over ``rows``, for faults of type ``kind`` (None: all)."""
        return self.aggregate([self.part(r, kind) for r in rows])


def _delay_visible(r: Mapping[str, Any], k: str | None) -> list[float]:
    return [
        1e3 * f["diagnosis_delay_from_visible_s"]
        for f in faults_of(r, k)
        if f.get("detectable") and f.get("diagnosis_delay_from_visible_s") is not None
    ]


def _drive_lost(r: Mapping[str, Any], k: str | None) -> list[dict[str, Any]]:
    return [f for f in faults_of(r, k) if f.get("reached", True) and "stray_rad" in f]


def _held_in_time(f: Mapping[str, Any]) -> bool:
    return f.get("fell") is False


def _steady(r: Mapping[str, Any], k: str | None) -> list[float]:
    if not _faulty_moving(r, k):
        return []
    if outcome(r) in ("stopped_needlessly", "lost") or r.get("steady_rms_mm") is None:
        return [math.inf]  # the path abandoned: the worst error, not a missing one
    return [float(r["steady_rms_mm"])]


MEASURES: tuple[Measure, ...] = (
    Measure("accommodated_pct", "share",
            lambda r, k: _share(sum(bool(f.get("accommodated")) for f in faults_of(r, k)),
                                len(faults_of(r, k))),
            "%", "faults whose run ended tracked or stopped rightly"),
    Measure("isolated_visible_pct", "share",
            lambda r, k: _share(
                sum(bool(f.get("isolated_from_visible")) for f in faults_of(r, k)),
                sum(bool(f.get("detectable")) for f in faults_of(r, k))),
            "%", "detectable faults whose joint's diagnosis in force 50 ms after they became "
            "visible names their type (a revision in time counts)"),
    Measure("isolated_onset_pct", "share",
            lambda r, k: _share(sum(bool(f.get("isolated")) for f in faults_of(r, k)),
                                len(faults_of(r, k))),
            "%", "faults isolated within 50 ms of their onset (the old figure, every fault)"),
    Measure("right_type_pct", "share",
            lambda r, k: _share(sum(bool(f.get("correct")) for f in faults_of(r, k)),
                                len(faults_of(r, k))),
            "%", "faults whose joint's first diagnosis named their type"),
    Measure("delay_visible_median_ms", "median", _delay_visible, "ms",
            "diagnosis delay from visibility, detectable faults diagnosed"),
    Measure("delay_visible_p95_ms", "p95", _delay_visible, "ms", "its 95th percentile"),
    Measure("detection_delay_median_ms", "median",
            lambda r, k: [1e3 * f["detection_delay_s"] for f in faults_of(r, k)
                          if f.get("detection_delay_s") is not None],
            "ms", "detection delay from the onset"),
    Measure("false_alarms_per_run", "mean",
            lambda r, k: _share(r.get("false_alarms") or 0, 1), "",
            "detections on a joint without a fault, per run"),
    Measure("steady_rms_median_mm", "median", _steady, "mm",
            "steady RMS error of the faulty runs whose path stayed within reach; a needless "
            "stop or a lost run counts as ∞"),
    Measure("steady_rms_p95_mm", "p95", _steady, "mm", "its 95th percentile"),
    Measure("within_goal_pct", "share",
            lambda r, k: _share(_faulty_moving(r, k) and outcome(r) == "tracked",
                                _faulty_moving(r, k)),
            "%", "of those runs, tracked (within max(2 mm, 1.5 × the fault-free twin's))"),
    Measure("recovered_pct", "share",
            lambda r, k: _share(_faulty_moving(r, k) and bool(r.get("recovered_rel")),
                                _faulty_moving(r, k)),
            "%", "of those runs, back for good within max(1 mm, 1.5 × the twin's error)"),
    Measure("recovered_1mm_pct", "share",
            lambda r, k: _share(
                _faulty_moving(r, k) and r.get("safe_stop_s") is None
                and r.get("recovery_time_s") is not None,
                _faulty_moving(r, k)),
            "%", "of those runs, back for good within the fixed 1 mm band"),
    Measure("dead_joint_held_pct", "share",
            lambda r, k: _share(sum(_held_in_time(f) for f in _drive_lost(r, k)),
                                len(_drive_lost(r, k))),
            "%", f"faults that left a joint without its drive (free swing, stuck) after which "
            f"it strayed ≤ {DEAD_STRAY_RAD} rad from its plan before it was held (the "
            "plant's truth, ftcontrol.metrics.joint_hold)"),
    Measure("recovery_median_s", "median",
            lambda r, k: [float(r["recovery_rel_s"])] if _faulty_moving(r, k)
            and r.get("recovery_rel_s") is not None else [],
            "s", "recovery time into the relative band, runs that recovered"),
)  # fmt: skip
MEASURE = {m.name: m for m in MEASURES}


def arm_of(row: Mapping[str, Any]) -> str:
    """The arm a benchmark run drew."""
    return str(row.get("in.bench.model") or "?")


def groups(rows: list[dict[str, Any]]) -> dict[str, tuple[list[dict[str, Any]], str | None]]:
    """The score's groups: ``all``, each fault type and ``none``, each arm (``arm:<name>``):
    name → (rows, fault type the faults are filtered to)."""
    out: dict[str, tuple[list[dict[str, Any]], str | None]] = {"all": (rows, None)}
    for kind in FAULT_TYPES:
        out[kind] = ([r for r in rows if faults_of(r, kind)], kind)
    out["none"] = ([r for r in rows if not faults_of(r)], None)
    for arm in sorted({arm_of(r) for r in rows}):
        out[f"arm:{arm}"] = ([r for r in rows if arm_of(r) == arm], None)
    return out


def _never_visible(f: Mapping[str, Any]) -> bool:
    """A fault the run reached that never showed in the readings (one the run did not reach,
    ended before it, is not one)."""
    return f.get("reached", True) and not f.get("detectable")


def _block(rs: list[dict[str, Any]], kind: str | None) -> dict[str, Any]:
    faults = [f for r in rs for f in faults_of(r, kind)]
    counts = {o: sum(1 for r in rs if outcome(r) == o) for o in OUTCOMES}
    assert sum(counts.values()) == len(rs)  # one outcome a run
    out: dict[str, Any] = {
        "runs": len(rs),
        "outcomes": counts,
        "faults": len(faults),
        "detectable": sum(1 for f in faults if f.get("detectable")),
        "never_detectable": sum(1 for f in faults if _never_visible(f)),
        "unreached": sum(1 for f in faults if not f.get("reached", True)),
        "missed": sum(1 for f in faults if f.get("diagnosed_type") is None),
        "fault_free_runs": sum(1 for r in rs if not faults_of(r)),
        "fault_free_runs_with_alarm": sum(
            1 for r in rs if not faults_of(r) and (r.get("false_alarms") or 0) > 0
        ),
    }
    for m in MEASURES:
        out[m.name] = m.of(rs, kind)
    return out


#: What the score counts, as ``score.json`` says it.
DEFINITIONS = {
    "outcomes": "each run exactly one: " + ", ".join(OUTCOMES) + " (ftcontrol.benchmark.score)",
    "visible": "a fault is visible from the first instant the readings differ from its "
    "reference run's (the same draw without it) by more than one encoder count + 3σ of noise "
    "on some joint (ftcontrol.benchmark.oracle)",
    **{m.name: f"{m.doc} [{m.unit}]" if m.unit else m.doc for m in MEASURES},
}


def score(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The benchmark's score from its table (rows of :func:`ftcontrol.benchmark.runs
    .run_pair`).

    Returns:
        ``runs``, ``failed`` (status not ok: lost), ``definitions`` (what each figure
        counts), ``overall``, ``by_type`` (each fault type, and ``none``: the fault-free
        runs), ``by_arm``: each with ``runs``, ``outcomes`` (counts that add up to the runs),
        ``faults``, ``detectable``, ``never_detectable``, ``unreached`` (faults after the run
        ended early: counted, not accommodated), ``missed`` and every
        :data:`MEASURES` figure; ``never_detectable``: those faults (index, arm, type, joint,
        time [s]); ``onset``: :func:`score_onset` of the same rows (the old definitions).
    """
    g = groups(rows)
    out: dict[str, Any] = {
        "runs": len(rows),
        "failed": sum(1 for r in rows if r.get("status") != "ok"),
        "definitions": DEFINITIONS,
        "overall": _block(*g["all"]),
        "by_type": {k: _block(*g[k]) for k in (*FAULT_TYPES, "none")},
        "by_arm": {k[4:]: _block(*v) for k, v in g.items() if k.startswith("arm:")},
    }
    out["never_detectable"] = [
        {
            "index": r.get("index"),
            "arm": arm_of(r),
            "type": f["type"],
            "joint": f["joint"],
            "time_s": f["time"],
        }
        for r in rows
        for f in faults_of(r)
        if _never_visible(f)
    ]
    out["onset"] = score_onset(rows)
    return out


def _num(x: Any, spec: str) -> str:
    if x is None:
        return "–"
    if x == "inf" or (isinstance(x, float) and math.isinf(x)):
        return "∞"
    return format(x, spec)


def score_table(s: Mapping[str, Any], label: str = "") -> str:
    """:func:`score` as Markdown: one row per fault type, per arm, then all."""
    head = (
        "| runs of | runs | tracked / degraded / stopped rightly / needlessly / lost | faults "
        "(never visible) | accommodated [%] | isolated ≤ 50 ms of visible [%] | of onset [%] | "
        "delay from visible median / p95 [ms] | false alarms / run | steady RMS median / p95 "
        "[mm] | within goal [%] | recovered [%] | within 1 mm [%] | dead joints held [%] |"
    )
    lines = [head, "|" + "---|" * 14]
    items = [*s["by_type"].items(), *((f"arm {k}", v) for k, v in s["by_arm"].items()),
             ("all", s["overall"])]  # fmt: skip
    for name, b in items:
        o = b["outcomes"]
        lines.append(
            f"| {name} | {b['runs']} | {o['tracked']} / {o['degraded']} / "
            f"{o['stopped_rightly']} / {o['stopped_needlessly']} / {o['lost']} | "
            f"{b['faults']} ({b['never_detectable']}) | {_num(b['accommodated_pct'], '.0f')} | "
            f"{_num(b['isolated_visible_pct'], '.0f')} | {_num(b['isolated_onset_pct'], '.0f')} | "
            f"{_num(b['delay_visible_median_ms'], '.0f')} / "
            f"{_num(b['delay_visible_p95_ms'], '.0f')} | "
            f"{_num(b['false_alarms_per_run'], '.2f')} | "
            f"{_num(b['steady_rms_median_mm'], '.2f')} / {_num(b['steady_rms_p95_mm'], '.1f')} | "
            f"{_num(b['within_goal_pct'], '.0f')} | {_num(b['recovered_pct'], '.0f')} | "
            f"{_num(b['recovered_1mm_pct'], '.0f')} | {_num(b['dead_joint_held_pct'], '.0f')} |"
        )
    title = f"{label}: " if label else ""
    o = s["overall"]
    foot = (
        f"\n{title}{s['runs']} runs ({s['failed']} failed or diverged: lost); every injected fault "
        f"scored, {o['never_detectable']} of {o['faults']} never visible in the readings; "
        f"fault-free runs with a false alarm: {o['fault_free_runs_with_alarm']} of "
        f"{o['fault_free_runs']}."
    )
    return "\n".join(lines) + "\n" + foot + "\n"


def _plain(x: Any) -> Any:
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"  # strict JSON has no ∞
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def to_json(s: Mapping[str, Any]) -> str:
    """A score (or anything holding one) as strict JSON: ∞ written as the string ``"inf"``."""
    return json.dumps(_plain(s), indent=2, allow_nan=False) + "\n"
