"""Several runs of one model side by side: figures and a Markdown table of their metrics.

Typically the same faulty scenario under the classic adaptive controller and under the
fault-tolerant one (reconfiguration on), and perhaps the nominal run: after actuator 2 locks,
the classic run leaves the Cartesian path while the fault-tolerant one recomputes its joint
references around the locked joint and follows the path again.

Like :mod:`ftcontrol.writers.plots`, the figures are :class:`matplotlib.figure.Figure` objects
on their own Agg canvas, never ``pyplot``, titled by what they show and the scenarios compared,
their panels lettered. Each run has one colour *and* one line style (:data:`RUN_STYLES`) in
every figure, and one legend entry, which says what the run was: its fault and what the
controller did about it ("lock2_ft — joint2 lock @ 0.5 s, reconfigured"; "nominal — no
fault"). Event kinds are told apart by marker (:data:`ftcontrol.writers.plots.EVENT_STYLES`).

Files written by :func:`write_comparison` (:data:`COMPARE_FILES`):

- ``compare_cartesian.png``: the desired path (once) and every run's real path, equal aspect,
  with the fault, detection, diagnosis, reconfiguration, safe stop and false alarm marked on
  each path, and a zoom on the path around the fault;
- ``compare_error.png``: the Cartesian error ‖x − x_des‖ [mm] of every run over t [s] (log
  axis when the runs differ by more than 20x), under an events strip (a row per run: its
  events' markers and their delays from its fault), shading where its target was unreachable;
- ``compare_joints.png``: per joint, the desired q_des (once), each run's q_ref where it
  differs from q_des ("desired after the fault") and each run's q [rad];
- ``compare_torques.png``: per joint, each run's applied torque and the ±limit [N·m];
- ``comparison.md``: one column per run, one row per metric (:func:`comparison_rows`: first the
  blocks that ran, each's kind and parameters), then one line per run naming the blocks that
  ran (:func:`blocks_lines`).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgb, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from ftcontrol.result import Event, SimResult, check_result
from ftcontrol.writers import manifest
from ftcontrol.writers.formats import COMPARE_FILES, DPI, check_format, with_format
from ftcontrol.writers.plots import (
    _DES_STYLE,
    _LEGEND_OUTSIDE,
    EVENT_STYLES,
    ROW_HEIGHT,
    WIDTH,
    EventMark,
    _diagnosis_text,
    _kinds,
    _new_figure,
    _save,
    _style_strip,
    _time_axes,
    _true_intervals,
    _where_changed,
    draw_strip_row,
    event_handle,
    event_marks,
    is_false_alarm,
    panel_letters,
    plain_log_ticks,
    strip_height,
    suptitle,
    symmetric_limits,
)

__all__ = [
    "COMPARE_FILES",
    "RUN_STYLES",
    "blocks_lines",
    "check_comparable",
    "comparison_rows",
    "comparison_table",
    "figure_compare_cartesian",
    "figure_compare_error",
    "figure_compare_joints",
    "figure_compare_torques",
    "plot_compare_cartesian",
    "plot_compare_error",
    "plot_compare_joints",
    "plot_compare_torques",
    "write_comparison",
]

#: Files :func:`write_comparison` writes, in the order it returns them.

#: One colour per run, in order (matplotlib's tab10 without grey; black is the reference) ...
RUN_COLORS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:purple",
    "tab:red",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
)
#: ... and one line style (none of them the dotted "desired after the fault"): with 9 colours
#: and 5 styles, the first 45 runs have distinct (colour, style) pairs.
RUN_LINESTYLES: tuple[Any, ...] = (
    "-",
    (0, (5, 2)),
    (0, (6, 1.5, 1.5, 1.5)),
    (0, (2, 1)),
    (0, (8, 2, 1.5, 2, 1.5, 2)),
)
#: (colour, line style) of the first runs (:func:`_style` gives any run's).
RUN_STYLES = tuple(zip(RUN_COLORS[:5], RUN_LINESTYLES, strict=True))

#: The kinds marked on the Cartesian paths.
_PATH_KINDS = tuple(EVENT_STYLES)

#: The zoom of ``compare_cartesian.png`` spans from this long before the first fault [s] ...
ZOOM_BEFORE_S = 0.05
#: ... to this long after it [s].
ZOOM_AFTER_S = 0.5

#: Lowest bottom of a log error axis [mm].
_LOG_FLOOR_MM = 1e-3


# --- helpers -----------------------------------------------------------------------------------


def _color(k: int) -> str:
    return RUN_COLORS[k % len(RUN_COLORS)]


def _linestyle(k: int) -> Any:
    return RUN_LINESTYLES[k % len(RUN_LINESTYLES)]


def _style(k: int) -> tuple[str, Any]:
    """(colour, line style) of run ``k``: distinct for the first 45 runs."""
    return _color(k), _linestyle(k)


def check_comparable(results: Sequence[SimResult], labels: Sequence[str]) -> None:
    """Raise ValueError unless ``results`` can be compared under ``labels``.

    They can when there is at least one, there is one distinct, non-empty label per result and
    every result is of the same model (same joint names).
    """
    if not results:
        raise ValueError("nothing to compare: no run given")
    if len(labels) != len(results):
        raise ValueError(f"{len(labels)} labels for {len(results)} runs: give one label per run")
    if any(not str(lab).strip() for lab in labels):
        raise ValueError(f"labels must not be empty: {list(labels)}")
    if len(set(labels)) != len(labels):
        raise ValueError(f"labels must be distinct: {list(labels)} (the same run given twice?)")
    for r in results:
        check_result(r, "compare", min_rows=1)
    first = results[0]
    for lab, r in zip(labels, results, strict=True):
        if tuple(r.joint_names) != tuple(first.joint_names):
            raise ValueError(
                f"run {lab!r} is of model {r.arm_name!r} (joints {', '.join(r.joint_names)}) "
                f"but run {labels[0]!r} of {first.arm_name!r} (joints "
                f"{', '.join(first.joint_names)}): compare runs of one model"
            )


def run_description(result: SimResult) -> str:
    """What the run was, from what it did: its first fault and the controller's answer
    ("joint2 lock @ 0.5 s, reconfigured"; "…, not reconfigured"; "…, reconfigured, then safe
    stop"), or "no fault" (whatever the controller was configured to do about one)."""
    faults = sorted(result.faults, key=lambda f: float(f.get("time", math.inf)))
    if not faults:
        what = "no fault"
    else:
        f = faults[0]
        what = f"{_joint(result, f.get('joint'))} {f.get('type', '?')} @ {float(f['time']):.3g} s"
        if len(faults) > 1:
            what += f" (+{len(faults) - 1} more)"
        did = []
        if result.events_of("reconfiguration"):
            did.append("reconfigured")
        if result.events_of("safe_stop"):
            did.append("safe stop")
        what += ", " + (", then ".join(did) if did else "not reconfigured")
    alarms = sum(
        1 for m in event_marks(result) if m.kind == "false_alarm" and m.event != "diagnosis"
    )
    if alarms:
        what += f", {alarms} false alarm" + ("s" if alarms > 1 else "")
    return what


def _legend_label(result: SimResult, label: str) -> str:
    text = f"{label} — {run_description(result)}"
    return text if result.complete else f"{text} (INCOMPLETE)"


def _legend_labels(results: Sequence[SimResult], labels: Sequence[str]) -> list[str]:
    """:func:`_legend_label` of every run."""
    return [_legend_label(r, lab) for r, lab in zip(results, labels, strict=True)]


def _rows_at(t: np.ndarray, times: Sequence[float]) -> list[int]:
    """Row of ``t`` at or just after each time (clipped to the run)."""
    if not len(t):
        return []
    return [int(np.clip(np.searchsorted(t, s - 1e-12), 0, len(t) - 1)) for s in times]


def _is_false_alarm(result: SimResult, event: Event) -> bool:
    """A detection (or diagnosis) that :func:`ftcontrol.metrics.fault_metrics` counts as a
    false alarm: on a joint with no fault injected on it by then."""
    return is_false_alarm(result, event)


def _event_times(result: SimResult, kind: str) -> list[float]:
    return [e.t for e in result.events_of(kind)]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal over the rows both have (a run that stopped early holds a prefix of the other)."""
    if a.shape[1:] != b.shape[1:]:
        return False
    rows = min(len(a), len(b))
    return bool(np.allclose(a[:rows], b[:rows], rtol=0.0, atol=1e-9))


def _distinct_references(results: Sequence[SimResult], field: str) -> list[int]:
    """One run per distinct ``field`` (a reference the runs share), in order of first
    appearance: of runs sharing it, the one with the most rows (so that it is drawn whole)."""
    out: list[int] = []
    for k, r in enumerate(results):
        a = getattr(r, field)
        m = next((m for m, j in enumerate(out) if _same(a, getattr(results[j], field))), None)
        if m is None:
            out.append(k)
        elif len(a) > len(getattr(results[out[m]], field)):
            out[m] = k
    return out


def _kind_proxies(kinds: Sequence[str]) -> list[tuple[Line2D, str]]:
    """Grey legend entries of the event markers (the marker's shape tells the kind; its
    colour, the run's)."""
    out = []
    for kind in kinds:
        h = event_handle(kind, line=False, color="0.55")
        out.append((h, EVENT_STYLES[kind]["label"]))
    return out


def _legend(ax: Axes, extra: Sequence[tuple[Any, str]] = (), **kwargs: Any) -> Any:
    """Legend of ``ax``'s labelled artists (first of each label) followed by ``extra``."""
    entries: dict[str, Any] = {}
    for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
        entries.setdefault(lab, h)
    for h, lab in extra:
        entries.setdefault(lab, h)
    return ax.legend(list(entries.values()), list(entries), **{**_LEGEND_OUTSIDE, **kwargs})


def _mark_faults(ax: Axes, results: Sequence[SimResult]) -> bool:
    """A thin vertical line at each distinct fault time of the runs (the runs' other events
    are on the events strip or the paths); True if there was one."""
    times = sorted({round(s, 9) for r in results for s in _event_times(r, "fault")})
    st = EVENT_STYLES["fault"]
    for s in times:
        ax.axvline(s, color=st["color"], linestyle=st["linestyle"], lw=1.0, alpha=0.7, zorder=1.5)
    return bool(times)


def _fault_entry() -> tuple[Line2D, str]:
    st = EVENT_STYLES["fault"]
    return Line2D([], [], color=st["color"], linestyle=st["linestyle"], lw=1.0), "fault"


def _title(fig: Any, what: str, results: Sequence[SimResult], labels: Sequence[str]) -> None:
    """Title ``<What> — <the scenarios compared>``, plus a red line naming the runs that
    stopped early."""
    names = list(dict.fromkeys(str(r.scenario.get("name") or r.arm_name) for r in results))
    scenarios = ", ".join(names)
    if len(scenarios) > 90:
        scenarios = f"{len(results)} runs of {results[0].arm_name}"
    title = f"{what} — {scenarios}"
    stopped = [lab for r, lab in zip(results, labels, strict=True) if not r.complete]
    if stopped:
        note = textwrap.shorten(f"INCOMPLETE: {', '.join(stopped)}", width=110)
        suptitle(fig, f"{title}\n{note}", color="tab:red")
    else:
        suptitle(fig, title)


def _time_limits(ax: Axes, results: Sequence[SimResult]) -> None:
    ts = [r.t for r in results if len(r.t)]
    if ts:
        lo, hi = min(float(t[0]) for t in ts), max(float(t[-1]) for t in ts)
        if hi > lo:
            ax.set_xlim(lo, hi)


def _t_span(results: Sequence[SimResult]) -> tuple[float, float]:
    ts = [r.t for r in results if len(r.t)]
    if not ts:
        return (0.0, 1.0)
    return min(float(t[0]) for t in ts), max(float(t[-1]) for t in ts)


def _error_mm(result: SimResult) -> np.ndarray:
    return 1e3 * np.linalg.norm(result.x - result.x_des, axis=1)


_VERB = {
    "detection": "detected",
    "diagnosis": "diagnosed",
    "reconfiguration": "reconfigured",
    "safe_stop": "safe stop",
}


def _delay_ms(seconds: float) -> str:
    return f"+{1e3 * seconds:.3g} ms"


def _event_summary(marks: Sequence[EventMark]) -> str:
    """One line of a run's events: ``joint2 lock @ 0.5 s: detected +2 ms, diagnosed +12 ms,
    reconfigured +12 ms; false alarm: joint1 @ 0.7 s`` (the first of each kind; the type
    diagnosed only when it is not the fault's: ``diagnosed stuck (WRONG) +12 ms``)."""
    parts: list[str] = []
    faults = [m for m in marks if m.kind == "fault"]
    fault_type = ""
    if faults:
        what = faults[0].text.removeprefix("fault: ").rsplit(" @ ", 1)[0]
        fault_type = what.split()[-1] if what else ""
        parts.append(f"{what} @ {faults[0].t:.3g} s")
    answers = []
    for kind, verb in _VERB.items():
        first = next((m for m in marks if m.kind == kind), None)
        if first is None:
            continue
        if first.delay is None:
            answers.append(first.text)
            continue
        if kind == "diagnosis":  # the type diagnosed, when it is not the fault's
            words = first.text.split()
            if len(words) > 3 and words[1] != fault_type:
                verb += f" {words[1]} (WRONG)"
        answers.append(f"{verb} {_delay_ms(first.delay)}")
    text = ", ".join(parts)
    if answers:
        text += (": " if text else "") + ", ".join(answers)
    alarms = [m for m in marks if m.kind == "false_alarm" and m.event != "diagnosis"]
    alarms = alarms or [m for m in marks if m.kind == "false_alarm"]
    if alarms:
        a = alarms[0]
        text += ("; " if text else "") + f"false alarm: {_joint_of(a)} @ {a.t:.3g} s"
        if len(alarms) > 1:
            text += f" (+{len(alarms) - 1} more)"
    return text


def _joint_of(mark: EventMark) -> str:
    """The joint a false alarm's text names (``false alarm: joint2 detected @ ...``)."""
    words = mark.text.removeprefix("false alarm: ").split()
    return words[0] if words else "?"


def _draw_runs_strip(
    ax: Axes,
    results: Sequence[SimResult],
    labels: Sequence[str],
    marks: Sequence[Sequence[EventMark]],
) -> list[str]:
    """An events strip with a row per run that has events (first run on top): its events'
    markers (kind's shape and colour, nested where they crowd) and a one-line summary of
    their delays. Returns the kinds drawn."""
    shown = [k for k, m in enumerate(marks) if m]
    span = _t_span(results)
    for row, k in enumerate(shown):
        draw_strip_row(
            ax, len(shown) - 1 - row, marks[k], _event_summary(marks[k]), span, nested=True
        )
    _style_strip(ax, len(shown), label="")
    ax.set_yticks(range(len(shown)), [labels[k] for k in reversed(shown)], fontsize="small")
    for tick, k in zip(ax.get_yticklabels(), reversed(shown), strict=True):
        tick.set_color(_darker(_color(k), 0.8))
    ax.tick_params(axis="y", length=0)
    return sorted({kind for m in marks for kind in _kinds(m)}, key=list(EVENT_STYLES).index)


# --- figures -----------------------------------------------------------------------------------


def _path_width(k: int, count: int) -> float:
    """Line width of run ``k`` of ``count``: the first widest, drawn below the later ones, so
    that paths which coincide (a run back on the desired path) stay visible as nested bands."""
    return 1.6 + 1.4 * (count - 1 - k)


def _curve_width(k: int, count: int) -> float:
    """Line width of run ``k`` of ``count`` in the time plots (the first widest, below)."""
    return 1.2 + 1.0 * (count - 1 - k)


def _darker(color: str, factor: float = 0.55) -> tuple[float, float, float]:
    r, g, b = to_rgb(color)
    return (factor * r, factor * g, factor * b)


def _run_line(k: int, count: int, width: float | None = None) -> dict[str, Any]:
    """The line style of run ``k`` of ``count``: its colour and dashes, the first widest and
    lowest."""
    color, dashes = _style(k)
    return {
        "color": color,
        "linestyle": dashes,
        "linewidth": _curve_width(k, count) if width is None else width,
        "zorder": 2 + k / 100,
    }


def _draw_paths(
    ax: Axes,
    results: Sequence[SimResult],
    labels: Sequence[str],
    marks: Sequence[Sequence[EventMark]],
    window: tuple[float, float] | None = None,
) -> list[tuple[Any, str]]:
    """Desired and real paths of every run on ``ax``, events marked; ``window``: t range [s].

    Returns the legend entries: the desired path(s), then one per run."""

    def rows(t: np.ndarray) -> np.ndarray:
        if window is None:
            return np.ones(len(t), dtype=bool)
        return (t >= window[0]) & (t <= window[1])

    entries: list[tuple[Any, str]] = []
    for m, k in enumerate(_distinct_references(results, "x_des")):
        r = results[k]
        x_des = r.x_des[rows(r.t)]
        label = "desired path" if m == 0 else f"desired path ({labels[k]})"
        (line,) = ax.plot(x_des[:, 0], x_des[:, 1], **_DES_STYLE)  # type: ignore[arg-type]
        entries.append((line, label))
        if len(x_des) and window is None:
            for xy, marker, word in ((x_des[0, :2], "o", "start"), (x_des[-1, :2], "s", "end")):
                ax.plot(*xy, marker, ms=9, mfc="none", mec="black", zorder=4)
                ax.annotate(
                    word,
                    tuple(xy),
                    xytext=(-8, 5),
                    textcoords="offset points",
                    ha="right",
                    fontsize="small",
                    color="0.2",
                )
    count = len(results)
    for k, (r, lab) in enumerate(zip(results, labels, strict=True)):
        x = r.x
        style = _run_line(k, count, _path_width(k, count))
        faults = _event_times(r, "fault")
        t_fault = faults[0] if faults else math.inf
        shown = rows(r.t)
        before = shown & (r.t <= t_fault)
        after = shown & (r.t >= t_fault)
        if before.any():
            alpha = 0.4 if faults else 0.85
            ax.plot(x[before, 0], x[before, 1], alpha=alpha, solid_capstyle="butt", **style)
        if after.any():
            ax.plot(x[after, 0], x[after, 1], alpha=0.85, solid_capstyle="butt", **style)
        entries.append((Line2D([], [], **style), _legend_label(r, lab)))
        for kind in _kinds(marks[k]):
            idx = [i for i in _rows_at(r.t, [m.t for m in marks[k] if m.kind == kind]) if shown[i]]
            if not idx:
                continue
            st = EVENT_STYLES[kind]
            hollow = bool(st.get("hollow"))
            ax.plot(
                x[idx, 0],
                x[idx, 1],
                linestyle="none",
                marker=st["marker"],
                ms=8 + 2.5 * (count - 1 - k),
                mfc="white" if hollow else style["color"],
                mec=style["color"] if hollow else "black",
                mew=2.0 if hollow else 0.8,
                zorder=5 + k / 100,
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    return entries


def figure_compare_cartesian(results: Sequence[SimResult], labels: Sequence[str]) -> Figure:
    """The desired end-effector path (dashed, once) and every run's real path [m].

    Equal aspect. Each run in its colour and line style; on its path, a marker (its kind's
    shape, :data:`~ftcontrol.writers.plots.EVENT_STYLES`, in the run's colour) at its fault,
    detection, diagnosis, reconfiguration, safe stop and false alarm (hollow); start and end
    of the desired path. A run's path is drawn faint before its fault. The first run is the
    widest line, each next one narrower and on top, so that runs on the same path stay
    visible. When a run has a fault, panel (b) zooms on the path from :data:`ZOOM_BEFORE_S`
    before the first fault to :data:`ZOOM_AFTER_S` after it (outlined in panel (a)). Two
    legends: one entry per run (and the desired path), and the event markers.

    Returns:
        The figure (not saved; :func:`plot_compare_cartesian` saves it).
    """
    marks = [event_marks(r) for r in results]
    faults = [s for r in results for s in _event_times(r, "fault")]
    fig = _new_figure(12.5, 10.5 if faults else 7.0)
    if faults:
        ax, zoom = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1.6, 1.0]})
    else:
        ax, zoom = fig.subplots(), None
    entries = _draw_paths(ax, results, labels, marks)
    ax.set_title(
        "whole run" + (" (each path faint before its run's fault)" if faults else ""),
        fontsize="medium",
    )
    kinds = [k for k in _PATH_KINDS if any(k in _kinds(m) for m in marks)]
    if kinds:  # a legend of its own, on the zoom if there is one (each axes' legend is laid
        # out by tight_layout; a second one on the same axes would not be)
        proxies = _kind_proxies(kinds)
        (zoom or ax).legend(
            [h for h, _ in proxies],
            [lab for _, lab in proxies],
            title="events (marker: kind; colour: run)",
            **{**_LEGEND_OUTSIDE, "loc": "lower left", "bbox_to_anchor": (1.01, 0.0)},
        )
        if zoom is None:
            ax.add_artist(ax.get_legend())
    ax.legend([h for h, _ in entries], [lab for _, lab in entries], title="runs", **_LEGEND_OUTSIDE)
    if zoom is not None:
        window = (min(faults) - ZOOM_BEFORE_S, min(faults) + ZOOM_AFTER_S)
        _draw_paths(zoom, results, labels, marks, window)
        zoom.set_title(
            f"around the fault: t = {max(window[0], 0.0):.3g} … {window[1]:.3g} s",
            fontsize="medium",
        )
        pts = [
            xy[(r.t >= window[0]) & (r.t <= window[1])] for r in results for xy in (r.x, r.x_des)
        ]
        pts = [p for p in pts if len(p)]
        if pts:
            allp = np.concatenate(pts)
            lo, hi = allp.min(axis=0), allp.max(axis=0)
            ax.add_patch(
                Rectangle(
                    tuple(lo),
                    *(hi - lo),
                    fill=False,
                    edgecolor="0.3",
                    linestyle="--",
                    linewidth=1.0,
                    zorder=6,
                )
            )
            ax.annotate(
                "zoomed in (b)",
                (float(lo[0]), float(hi[1])),
                xytext=(0, 4),
                textcoords="offset points",
                fontsize="small",
                color="0.3",
            )
        panel_letters([ax, zoom])
    _title(fig, "End-effector paths", results, labels)
    return fig


def plot_compare_cartesian(
    results: Sequence[SimResult], labels: Sequence[str], path: Path, dpi: float = DPI
) -> Path:
    """Save :func:`figure_compare_cartesian` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_compare_cartesian(results, labels), path, dpi)


def _use_log(errors: Sequence[np.ndarray], scale: str) -> bool:
    if scale in ("linear", "log"):
        return scale == "log"
    if scale != "auto":
        raise ValueError(f"error_scale must be 'linear', 'log' or 'auto', got {scale!r}")
    finite = [e[np.isfinite(e)] for e in errors]
    finite = [e for e in finite if len(e)]
    if not finite:
        return False
    top = max(float(np.max(e)) for e in finite)
    typical = min(float(np.median(e)) for e in finite)
    # Log when one run's error is more than 20 times another's typical error: on a linear axis
    # the smaller one would be a flat line at zero.
    return top > 20.0 * max(typical, _LOG_FLOOR_MM)


def _shade_unreachable(ax: Axes, intervals: list[tuple[float, float]], color: str) -> None:
    """Shade ``intervals`` [s] full height in ``color``, hatched, as one artist."""
    if not intervals:
        return
    verts = [[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b in intervals]
    ax.add_collection(
        PolyCollection(
            verts,
            transform=ax.get_xaxis_transform(),
            facecolor=to_rgba(color, 0.12),
            edgecolor=to_rgba(color, 0.35),
            hatch="//",
            linewidth=0.0,
            zorder=0.5,
        ),
        autolim=False,
    )


def _log_floor(errors: Sequence[np.ndarray]) -> float:
    """Bottom of a log error axis [mm]: half the 1st percentile of the positive errors (a run
    starting on its path has error 0 at first, which would stretch the axis down forever)."""
    positive = [e[np.isfinite(e) & (e > 0)] for e in errors]
    positive = [e for e in positive if len(e)]
    if not positive:
        return _LOG_FLOOR_MM
    return max(0.5 * float(np.percentile(np.concatenate(positive), 1.0)), _LOG_FLOOR_MM)


def figure_compare_error(
    results: Sequence[SimResult],
    labels: Sequence[str],
    *,
    error_scale: str = "auto",
) -> Figure:
    """The Cartesian error ‖x − x_des‖ [mm] of every run over t [s].

    Each run in its colour and line style, a thin line at every fault. Above, when a run has
    events, an events strip: a row per run with its events' markers (kind's shape and colour)
    and their delays from its fault ("joint2 lock @ 0.5 s: detected +2 ms, ..."). Where a run's
    Cartesian target was beyond the reach of the reconfigured arm (``reachable`` false), the
    background is shaded in its colour, hatched.

    Args:
        error_scale: ``linear``, ``log``, or ``auto``: log when the runs' errors differ by more
            than a factor 20 (e.g. a classic run that lost the path next to one that did not).

    Returns:
        The figure (not saved; :func:`plot_compare_error` saves it).
    """
    errors = [_error_mm(r) for r in results]
    log = _use_log(errors, error_scale)
    floor = _log_floor(errors)
    marks = [event_marks(r) for r in results]
    rows = sum(1 for m in marks if m)
    fig = _new_figure(WIDTH + 3.0, 5.5 + strip_height(rows))
    strip, (ax,) = _time_axes(fig, 1, rows)
    kinds: list[str] = []
    if strip is not None:
        kinds = _draw_runs_strip(strip, results, labels, marks)
    count = len(results)
    unreachable = False
    for k, (r, lab, err) in enumerate(zip(results, labels, errors, strict=True)):
        shown = np.maximum(err, floor) if log else err
        ax.plot(r.t, shown, label=_legend_label(r, lab), **_run_line(k, count))
        reachable = np.asarray(r.reachable, dtype=bool)
        if reachable.shape == r.t.shape:
            intervals = _true_intervals(~reachable, r.t)
            _shade_unreachable(ax, intervals, _color(k))
            unreachable = unreachable or bool(intervals)
    _mark_faults(ax, results)
    if log:
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
        plain_log_ticks(ax.yaxis)
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_ylabel(r"Cartesian error $\|x - x_d\|$ [mm]" + (" (log scale)" if log else ""))
    ax.grid(True, alpha=0.3, which="both" if log else "major")
    _time_limits(ax, results)
    extra: list[tuple[Any, str]] = []
    if unreachable:
        patch = Patch(facecolor="0.9", edgecolor="0.5", hatch="//", linewidth=0.0)
        extra.append((patch, "target unreachable (hatched in the run's colour)"))
    if any(r.events_of("fault") for r in results):
        extra.append(_fault_entry())
    extra += [(event_handle(k, line=False), EVENT_STYLES[k]["label"]) for k in kinds]
    _legend(ax, extra)
    _title(fig, "Cartesian error", results, labels)
    return fig


def plot_compare_error(
    results: Sequence[SimResult],
    labels: Sequence[str],
    path: Path,
    dpi: float = DPI,
    *,
    error_scale: str = "auto",
) -> Path:
    """Save :func:`figure_compare_error` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_compare_error(results, labels, error_scale=error_scale), path, dpi)


def figure_compare_joints(results: Sequence[SimResult], labels: Sequence[str]) -> Figure:
    """Joint angles [rad] over t [s], one panel per joint.

    The scenario's desired q_des (black dashed, once); each run's q_ref (dotted, a darker
    shade of its colour) where it differs from q_des, the "desired after the fault" that a
    reconfigured controller tracked; each run's real q (its colour and line style; the first
    run widest, as in :func:`figure_compare_cartesian`, so that runs on the same curve stay
    visible); a thin line at every fault.

    Returns:
        The figure (not saved; :func:`plot_compare_joints` saves it).
    """
    n = results[0].n
    fig = _new_figure(WIDTH + 3.0, ROW_HEIGHT * n + 0.8)
    _, axes = _time_axes(fig, n)
    refs = _distinct_references(results, "q_des")
    count = len(results)
    names = _legend_labels(results, labels)
    replanned = False
    for i, ax in enumerate(axes):
        for m, k in enumerate(refs):
            label = "desired $q_d$" if m == 0 else f"desired $q_d$ ({labels[k]})"
            ax.plot(results[k].t, results[k].q_des[:, i], label=label, **_DES_STYLE)  # type: ignore[arg-type]
        for k, r in enumerate(results):
            style = _run_line(k, count)
            ax.plot(r.t, r.q[:, i], alpha=0.9, label=names[k], **style)
            q_ref = _where_changed(r.q_ref, r.q_des)
            if q_ref is not None and not np.all(np.isnan(q_ref[:, i])):
                replanned = True
                ax.plot(
                    r.t,
                    q_ref[:, i],
                    color=_darker(style["color"]),
                    linestyle=":",
                    linewidth=2.0,
                    zorder=3.5,
                )
        _mark_faults(ax, results)
        ax.set_title(results[0].joint_names[i], fontsize="medium")
        ax.set_ylabel("angle [rad]")
        _time_limits(ax, results)
    if len(axes) > 1:
        panel_letters(axes)
    extra: list[tuple[Any, str]] = []
    if replanned:
        ref = Line2D([], [], color="0.3", linestyle=":", linewidth=2.0)
        extra.append((ref, "desired after the fault (dotted, the run's colour)"))
    if any(r.events_of("fault") for r in results):
        extra.append(_fault_entry())
    _legend(axes[0], extra)
    _title(fig, "Joint angles", results, labels)
    return fig


def plot_compare_joints(
    results: Sequence[SimResult], labels: Sequence[str], path: Path, dpi: float = DPI
) -> Path:
    """Save :func:`figure_compare_joints` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_compare_joints(results, labels), path, dpi)


def figure_compare_torques(results: Sequence[SimResult], labels: Sequence[str]) -> Figure:
    """Applied joint torques [N·m] over t [s], one panel per joint, with ±tau_limit.

    Each run in its colour and line style, a thin line at every fault.

    Returns:
        The figure (not saved; :func:`plot_compare_torques` saves it).
    """
    n = results[0].n
    fig = _new_figure(WIDTH + 3.0, ROW_HEIGHT * n + 0.8)
    _, axes = _time_axes(fig, n)
    limits = _distinct_references(results, "tau_limit")
    count = len(results)
    names = _legend_labels(results, labels)
    for i, ax in enumerate(axes):
        for k, r in enumerate(results):
            style = _run_line(k, count)
            ax.plot(r.t, r.tau_applied[:, i], alpha=0.9, label=names[k], **style)
        _mark_faults(ax, results)
        for k in limits:
            lim = float(results[k].tau_limit[i])
            if not np.isfinite(lim):
                continue
            symmetric_limits(ax, lim, r"$\pm\tau_{max}$", color="black")
        lim0 = float(results[0].tau_limit[i])
        ax.set_title(f"{results[0].joint_names[i]}  (limit ±{lim0:.3g} N·m)", fontsize="medium")
        ax.set_ylabel("torque [N·m]")
        _time_limits(ax, results)
    if len(axes) > 1:
        panel_letters(axes)
    _legend(axes[0], [_fault_entry()] if any(r.events_of("fault") for r in results) else [])
    _title(fig, "Applied joint torques", results, labels)
    return fig


def plot_compare_torques(
    results: Sequence[SimResult], labels: Sequence[str], path: Path, dpi: float = DPI
) -> Path:
    """Save :func:`figure_compare_torques` to ``path``
    (its suffix names the format: png, pdf, svg)."""
    return _save(figure_compare_torques(results, labels), path, dpi)


# --- table -------------------------------------------------------------------------------------

#: Rows taken from :func:`ftcontrol.metrics.compute_metrics`, when the metrics have them.
_RUN_ROWS = (
    ("run.controller", "controller"),
    ("run.complete", "complete"),
    ("tracking.cartesian_rms_error_mm", "Cartesian RMS error [mm]"),
    ("tracking.cartesian_max_error_mm", "Cartesian max error [mm]"),
    ("final_window.cartesian_rms_error_mm", "Cartesian RMS error, last 20 % [mm]"),
)
#: Keys of the metrics' ``faults`` section that :func:`_fault_rows` renders itself; any other
#: scalar entry is shown as it is.
_KNOWN_FAULT_KEYS = frozenset(
    {
        "injected",
        "diagnoses",
        "false_alarms",
        "missed",
        "first_fault_s",
        "before",
        "after",
        "recovery_band_mm",
        "recovery_dwell_s",
        "recovery_time_s",
        "steady",
    }
)
_UNITS = {"_mm": "mm", "_ms": "ms", "_s": "s", "_nm": "N·m", "_kg": "kg", "_rad": "rad"}


def _get(data: Any, dotted: str) -> Any:
    for key in dotted.split("."):
        if not isinstance(data, dict) or key not in data:
            return None
        data = data[key]
    return data


def _fmt(value: Any) -> str:
    """A cell: numbers to 4 significant digits, lists joined, None as "—"."""
    if value is None:
        return "—"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return f"{v:.4g}"
    if isinstance(value, list | tuple | np.ndarray):
        return ", ".join(_fmt(v) for v in value) if len(value) else "—"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_fmt(v)}" for k, v in value.items()) or "—"
    return str(value)


def _label_of(key: str) -> str:
    """``recovery_time_s`` → ``recovery time [s]``."""
    for suffix, unit in _UNITS.items():
        if key.endswith(suffix):
            return f"{key[: -len(suffix)].replace('_', ' ')} [{unit}]"
    return key.replace("_", " ")


def _joint(result: SimResult, j: Any) -> str:
    if isinstance(j, int | np.integer) and 0 <= int(j) < result.n:
        return result.joint_names[int(j)]
    return f"joint {j}"


def _derived_fault_metrics(result: SimResult) -> dict[str, Any]:
    """A ``faults`` section computed here, for metrics that have none (same keys, fewer).

    Each injected fault is paired with the first unpaired diagnosis of its joint detected at or
    after it; diagnoses paired with no fault are false alarms. ``after`` is over the rows at or
    after the first fault.
    """
    faults = sorted(result.faults, key=lambda f: float(f["time"]))
    diagnoses = sorted(result.diagnoses, key=lambda d: float(d.get("detected_at") or math.inf))
    if not faults and not diagnoses:
        return {}
    entries = [{**d, "false_alarm": True, "correct": False} for d in diagnoses]
    missed = []
    for f in faults:
        t0 = float(f["time"])
        match = next(
            (
                e
                for e in entries
                if e["false_alarm"]
                and e.get("joint") == f.get("joint")
                and e.get("detected_at") is not None
                and float(e["detected_at"]) >= t0 - 1e-9
            ),
            None,
        )
        if match is None:
            missed.append(f)
            continue
        at = match.get("diagnosed_at")
        match.update(
            fault_time=t0,
            detection_delay_s=float(match["detected_at"]) - t0,
            diagnosis_delay_s=None if at is None else float(at) - t0,
            correct=match.get("type") == f.get("type"),
            false_alarm=False,
        )
    out: dict[str, Any] = {
        "injected": faults,
        "diagnoses": entries,
        "false_alarms": sum(e["false_alarm"] for e in entries),
        "missed": missed,
    }
    if faults and len(result.t):
        t_f = float(faults[0]["time"])
        rows = result.t >= t_f - 1e-12
        err = _error_mm(result)[rows]
        out["first_fault_s"] = t_f
        if len(err):
            tau = np.abs(result.tau_applied[rows])
            out["after"] = {
                "cartesian_rms_error_mm": float(np.sqrt(np.mean(err**2))),
                "cartesian_max_error_mm": float(np.max(err)),
                "torque_peak_nm": [float(v) for v in np.max(tau, axis=0)],
                "saturated_fraction": [float(v) for v in np.mean(result.saturated[rows], axis=0)],
            }
        reachable = np.asarray(result.reachable, dtype=bool)
        if "after" in out and reachable.shape == result.t.shape:
            out["after"]["unreachable_fraction"] = float(np.mean(~reachable[rows]))
    return out


def _fault_rows(result: SimResult, fm: dict[str, Any]) -> dict[str, str]:
    """The fault rows of one run from a ``faults`` section (the metrics' or a derived one)."""
    rows: dict[str, str] = {}
    injected = fm.get("injected") or []
    rows["fault injected"] = (
        "; ".join(
            f"{_joint(result, f.get('joint'))} {f.get('type', '?')} @ {_fmt(f.get('time'))} s"
            for f in injected
        )
        or "none"
    )
    diagnoses = [d for d in fm.get("diagnoses") or [] if isinstance(d, dict)]
    real = [d for d in diagnoses if not d.get("false_alarm")]
    if injected:
        rows["detection delay [ms]"] = (
            "; ".join(
                f"{_joint(result, d.get('joint'))} {_fmt(1e3 * d['detection_delay_s'])}"
                for d in real
                if d.get("detection_delay_s") is not None
            )
            or "not detected"
        )
        diagnosed = []
        for d in real:
            delay = d.get("diagnosis_delay_s")
            what = f"{_joint(result, d.get('joint'))} {d.get('type', '?')}"
            if d.get("correct") is False:
                what += " (wrong type)"
            diagnosed.append(f"{what} {'not yet' if delay is None else _fmt(1e3 * delay)}")
        rows["diagnosis delay [ms]"] = "; ".join(diagnosed) or "not diagnosed"
    false = [d for d in diagnoses if d.get("false_alarm")]
    count = fm.get("false_alarms", len(false))
    rows["false alarms"] = _fmt(count) + (
        " ("
        + "; ".join(f"{_joint(result, d.get('joint'))} {_diagnosis_text(d)}" for d in false)
        + ")"
        if false
        else ""
    )
    if injected:
        missed = fm.get("missed") or []
        rows["faults missed"] = (
            "; ".join(f"{_joint(result, f.get('joint'))} {f.get('type', '?')}" for f in missed)
            or "none"
        )
    reconf = result.events_of("reconfiguration")
    rows["reconfiguration"] = (
        "; ".join(f"@ {e.t:.4g} s, around {_joint(result, e.joint)}" for e in reconf) or "none"
    )
    for key, label in (
        ("after.cartesian_rms_error_mm", "post-fault Cartesian RMS error [mm]"),
        ("after.cartesian_max_error_mm", "post-fault Cartesian max error [mm]"),
    ):
        if _get(fm, key) is not None:
            rows[label] = _fmt(_get(fm, key))
    steady_from, first = _get(fm, "steady.from_s"), fm.get("first_fault_s")
    if _get(fm, "steady.cartesian_rms_error_mm") is not None:
        when = (
            f"from fault + {_fmt(steady_from - first)} s"
            if steady_from is not None and first is not None
            else "steady"
        )
        rows[f"post-fault Cartesian RMS error, {when} [mm]"] = _fmt(
            _get(fm, "steady.cartesian_rms_error_mm")
        )
    if "recovery_time_s" in fm:
        band, dwell = fm.get("recovery_band_mm"), fm.get("recovery_dwell_s")
        label = "recovery time [s]"
        if band is not None and dwell is not None:
            label += f" (back within {_fmt(band)} mm for {_fmt(dwell)} s)"
        value = fm["recovery_time_s"]
        rows[label] = "not recovered" if value is None else _fmt(value)
    names = ", ".join(result.joint_names)
    if _get(fm, "after.torque_peak_nm") is not None:
        rows[f"post-fault peak |τ| [N·m] ({names})"] = _fmt(_get(fm, "after.torque_peak_nm"))
    if _get(fm, "after.saturated_fraction") is not None:
        sat = [100.0 * float(s) for s in _get(fm, "after.saturated_fraction")]
        rows[f"post-fault time saturated [%] ({names})"] = _fmt(sat)
    if _get(fm, "after.unreachable_fraction") is not None:
        unreachable = 100.0 * _get(fm, "after.unreachable_fraction")
        rows["post-fault target unreachable [%]"] = _fmt(unreachable)
    for key, value in fm.items():  # entries added to the metrics later: shown as they are
        if key not in _KNOWN_FAULT_KEYS and not isinstance(value, dict | list):
            rows[_label_of(key)] = _fmt(value)
    return rows


def _reconfiguration_switch(result: SimResult) -> bool | None:
    """The supervisor's ``enabled`` switch: of the block that ran (``result.blocks``), else
    of the scenario's ``[supervisor]`` (or, in an older result, ``[reconfiguration]``)
    table; None when the supervisor has no such switch."""
    tables = [
        (result.blocks.get("supervisor") or {}).get("params"),
        (result.scenario.get("supervisor") or {}).get("params"),
        result.scenario.get("reconfiguration"),
    ]
    for table in tables:
        if isinstance(table, dict):
            return bool(table["enabled"]) if "enabled" in table else None
    return None


def _param_text(value: Any) -> str:
    """A block parameter's value as a scenario file writes it: ``20``, ``[8, 4, 0.5]``,
    ``true``; ``—`` for none (a value the block derives itself, e.g. the thresholds)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_param_text(v) for v in value) + "]"
    if isinstance(value, float) and math.isfinite(value):
        return format(value, ".12g")
    return _fmt(value)


def _blocks_rows(result: SimResult) -> dict[str, str]:
    """Per deciding role that ``result.blocks`` records: its kind (``controller``: a bundled
    kind or a plug-in's ``module:Class``) and its parameters as it ran them (``controller
    parameters``: ``kp = [100, 100, 100]; kv = ...``, or ``none``)."""
    rows: dict[str, str] = {}
    for role in _ROLES:
        entry = result.blocks.get(role)
        if not isinstance(entry, dict):
            continue
        rows[role] = str(entry.get("kind", "?"))
        params = entry.get("params") or {}
        text = "; ".join(f"{k} = {_param_text(v)}" for k, v in params.items())
        rows[f"{role} parameters"] = text or "none"
    return rows


def comparison_rows(result: SimResult, metrics: dict[str, Any] | None = None) -> dict[str, str]:
    """The rows of one run's column: row label → cell text.

    From ``metrics`` (:func:`ftcontrol.metrics.compute_metrics` of ``result`` when None): the
    scenario; the blocks that ran (``result.blocks``: the controller, detector and supervisor,
    each's kind and parameters; a result saved before they were recorded: the scenario's
    controller kind); whether reconfiguration was on, whether the run completed, the
    Cartesian RMS and max error, the RMS over the last 20 %; then the fault rows (fault,
    detection and diagnosis delays, false alarms, reconfiguration, post-fault Cartesian error,
    recovery, post-fault torques) from the metrics' ``faults`` section, or, if they have none,
    from one derived from ``result``; last the peak torques and time saturated of the run.
    """
    if metrics is None:
        from ftcontrol.metrics import compute_metrics

        metrics = compute_metrics(result)
    rows: dict[str, str] = {"scenario": str(result.scenario.get("name") or result.arm_name)}
    blocks = _blocks_rows(result)
    if "controller" not in blocks:  # a result saved before the blocks were recorded
        for key, label in _RUN_ROWS[:1]:
            if _get(metrics, key) is not None:
                rows[label] = _fmt(_get(metrics, key))
    rows.update(blocks)
    switch = _reconfiguration_switch(result)
    if switch is not None:
        enabled = _fmt(switch)
        if switch and not result.events_of("reconfiguration"):
            enabled += " (not used: no fault)" if not result.faults else " (not used)"
        rows["reconfiguration enabled"] = enabled
    for key, label in _RUN_ROWS[1:]:
        if _get(metrics, key) is not None:
            rows[label] = _fmt(_get(metrics, key))
    fm = metrics.get("faults")
    if not isinstance(fm, dict) or (not fm and (result.faults or result.diagnoses)):
        fm = _derived_fault_metrics(result)
    rows.update(_fault_rows(result, fm))
    names = ", ".join(result.joint_names)
    peak = _get(metrics, "torques.torque_peak_nm")
    if peak is not None:
        rows[f"peak |τ| [N·m] ({names})"] = _fmt(peak)
    sat = _get(metrics, "torques.saturated_fraction")
    if sat is not None:
        rows[f"time saturated [%] ({names})"] = _fmt([100.0 * float(s) for s in sat])
    return rows


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def comparison_table(results: Sequence[SimResult], labels: Sequence[str]) -> str:
    """A Markdown table: one column per run, one row per entry of :func:`comparison_rows`.

    Rows that only some runs have show "—" in the others.
    """
    columns = [comparison_rows(r) for r in results]
    keys: list[str] = []  # every column's rows, each new one after its predecessor there
    for col in columns:
        prev: str | None = None
        for k in col:
            if k not in keys:
                keys.insert(0 if prev is None else keys.index(prev) + 1, k)
            prev = k
    lines = [
        "| metric | " + " | ".join(_cell(str(lab)) for lab in labels) + " |",
        "|---|" + "---|" * len(labels),
    ]
    for key in keys:
        cells = [_cell(col.get(key, "—")) for col in columns]
        lines.append(f"| {_cell(key)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The deciding roles, in the order :func:`blocks_lines` names them.
_ROLES = ("controller", "detector", "supervisor")


def blocks_lines(results: Sequence[SimResult], labels: Sequence[str]) -> str:
    """One Markdown list line per run naming the blocks that ran (``SimResult.blocks``):
    ``- ft: controller `adaptive`, detector `momentum`, supervisor `reconfigure```; a run
    saved before the blocks were recorded says so."""
    lines = []
    for lab, r in zip(labels, results, strict=True):
        named = [
            f"{role} `{r.blocks[role].get('kind', '?')}`"
            for role in _ROLES
            if isinstance(r.blocks.get(role), dict)
        ]
        what = ", ".join(named) if named else "not recorded (a result saved before they were)"
        lines.append(f"- {_cell(str(lab))}: {what}")
    return "\n".join(lines) + "\n"


def write_comparison(
    results: list[SimResult],
    labels: list[str],
    out: Path,
    *,
    error_scale: str = "auto",
    fmt: str = "png",
    dpi: float = DPI,
) -> list[Path]:
    """Write the comparison figures and table of ``results`` into ``out`` (created if missing).

    Args:
        results: The runs, of one model (same joint names).
        labels: One distinct name per run (the CLI uses the run directories' names).
        out: Output directory.
        error_scale: Y axis of ``compare_error.png``: ``linear``, ``log`` or ``auto``.
        fmt, dpi: The figures' format (``png``, ``pdf``, ``svg``) and PNG resolution.

    Returns:
        The paths of :data:`COMPARE_FILES` (the figures with the format's suffix), in order.

    Raises:
        ValueError: No result, a label count that differs from the result count, empty or
            repeated labels, results of different models, or a bad ``error_scale``.
    """
    check_comparable(results, labels)
    if error_scale not in ("linear", "log", "auto"):
        raise ValueError(f"error_scale must be 'linear', 'log' or 'auto', got {error_scale!r}")
    check_format(fmt, dpi)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = dict(
        zip(
            ("cartesian", "error", "joints", "torques", "table"),
            with_format(COMPARE_FILES, fmt),
            strict=True,
        )
    )
    written: list[Path] = []

    def keep(path: Path) -> None:  # recorded as each is whole: --overwrite may remove it
        written.append(path)
        manifest.record(out, [path])

    keep(plot_compare_cartesian(results, labels, out / names["cartesian"], dpi))
    keep(plot_compare_error(results, labels, out / names["error"], dpi, error_scale=error_scale))
    keep(plot_compare_joints(results, labels, out / names["joints"], dpi))
    keep(plot_compare_torques(results, labels, out / names["torques"], dpi))
    table = out / names["table"]
    table.write_text(
        "# Comparison\n\n"
        + comparison_table(results, labels)
        + "\nPost-fault rows are over t ≥ the first fault; delays are from the fault injected "
        "to the detector's detection and diagnosis of the same joint; a false alarm is a "
        "detection on a joint with no fault on it.\n"
        + "\n## Blocks that ran\n\n"
        + blocks_lines(results, labels)
    )
    keep(table)
    return written
