"""Static figures of a :class:`~ftcontrol.result.SimResult` (PNG, PDF or SVG; headless).

The figures are :class:`matplotlib.figure.Figure` objects drawn on their own Agg canvas, never
through ``pyplot``: importing or using this module does not change the user's backend and
registers no global figure, so nothing leaks.

Figures (numbers as in the paper): joint angles (fig. 4), Cartesian path and error (fig. 5),
joint torques (fig. 6), the adapted parameters and the fault detector's residuals. Each is
titled by what it shows and the scenario ("Joint angles — scara_lock2_ft"), its panels lettered
(a), (b), ... at their top left, and says "INCOMPLETE: ..." in its title when the run stopped
early.

Events (:data:`EVENT_STYLES`): the fault, its detection, diagnosis, the reconfiguration, a safe
stop and a false alarm (a detection or diagnosis on a joint without a fault, as
:func:`ftcontrol.metrics.fault_metrics` decides) each have a colour, a line style and a marker.
They are vertical lines across the time panels and, since they fall within a few ms of each
other at the scale of a run, also markers on an *events strip* above the panels: one row per
kind, the first of each labelled with its delay from the fault ("detected +2 ms"). A run
without events has no strip.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import LogFormatter

from ftcontrol.result import Event, SimResult, check_result
from ftcontrol.writers.formats import DPI, RUN_FIGURES, check_format

__all__ = [
    "EVENT_STYLES",
    "EventMark",
    "event_marks",
    "figure_cartesian",
    "figure_joints",
    "figure_parameters",
    "figure_residuals",
    "figure_torques",
    "plain_log_colorbar",
    "plain_log_ticks",
    "plot_cartesian",
    "plot_joints",
    "plot_parameters",
    "plot_residuals",
    "plot_torques",
    "write_figures",
]

#: Figure width [in]; height is ``ROW_HEIGHT`` per subplot row [in].
WIDTH = 10.0
ROW_HEIGHT = 2.2

#: The event kinds the figures mark, in the order of the legends and of the events strip's
#: rows (top to bottom): colour, line style (vertical lines), marker (strip and path) and
#: legend label. A false alarm is a detection or diagnosis on a joint without a fault
#: (:func:`event_marks`).
EVENT_STYLES: dict[str, dict[str, Any]] = {
    "fault": {"color": "tab:red", "linestyle": "-", "marker": "X", "label": "fault"},
    "detection": {"color": "tab:orange", "linestyle": "--", "marker": "v", "label": "detection"},
    "diagnosis": {"color": "tab:brown", "linestyle": ":", "marker": "D", "label": "diagnosis"},
    "reconfiguration": {
        "color": "tab:green",
        "linestyle": "-.",
        "marker": "^",
        "label": "reconfiguration",
    },
    "safe_stop": {
        "color": "black",
        "linestyle": (0, (8, 3)),
        "marker": "s",
        "label": "safe stop",
    },
    "false_alarm": {
        "color": "magenta",
        "linestyle": (0, (3, 1, 1, 1, 1, 1)),
        "marker": "o",
        "hollow": True,
        "label": "false alarm (no fault on that joint)",
    },
}

#: Reference drawn dashed on top of the actual (solid) curve, so both stay visible.
_DES_STYLE: dict[str, object] = {"color": "black", "linestyle": "--", "linewidth": 1.2, "zorder": 3}
_ACT_STYLE: dict[str, object] = {"color": "tab:blue", "linestyle": "-", "linewidth": 1.4}
#: The reference recomputed after a reconfiguration (q_ref where it differs from q_des).
_REF_STYLE: dict[str, object] = {
    "color": "tab:purple",
    "linestyle": ":",
    "linewidth": 2.0,
    "zorder": 3.5,
}
_LEGEND_OUTSIDE: dict[str, object] = {
    "loc": "upper left",
    "bbox_to_anchor": (1.01, 1.0),
    "borderaxespad": 0.0,
    "fontsize": "small",
}

#: Colours of the parameter curves: none of the event colours (red, orange, brown, green,
#: black, magenta).
_PARAM_COLORS = (
    "tab:blue",
    "tab:purple",
    "tab:cyan",
    "tab:olive",
    "tab:gray",
    "navy",
    "teal",
)

#: Height of one row of the events strip [in], and its margin [in].
STRIP_ROW = 0.2
STRIP_PAD = 0.3


# --- helpers -----------------------------------------------------------------------------------


def _new_figure(width: float, height: float) -> Figure:
    """A Figure on its own Agg canvas (not known to pyplot)."""
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _scenario_name(result: SimResult) -> str:
    return str(result.scenario.get("name") or result.arm_name or "unnamed scenario")


def _suptitle(fig: Figure, result: SimResult, what: str) -> None:
    """Title ``<What> — <scenario>``, plus a red INCOMPLETE line if the run stopped early."""
    title = f"{what} — {_scenario_name(result)}"
    if result.complete:
        suptitle(fig, title)
        return
    note = textwrap.shorten(f"INCOMPLETE: {result.message or 'run stopped early'}", width=110)
    suptitle(fig, f"{title}\n{note}", color="tab:red")


def suptitle(fig: Figure, text: str, **kwargs: Any) -> None:
    """``fig``'s title, 0.1 in below its top edge whatever its height (at matplotlib's default
    2 % of the height, a tall figure's tight layout would let the first panel's title run
    into it)."""
    fig.suptitle(text, y=1.0 - 0.1 / fig.get_figheight(), **kwargs)


def panel_letters(axes: Sequence[Axes]) -> None:
    """Bold (a), (b), ... at the top left of each of ``axes`` (their left title), in order."""
    for k, ax in enumerate(axes):
        ax.set_title(f"({chr(ord('a') + k)})", loc="left", fontweight="bold", fontsize="medium")


class _PlainLogFormatter(LogFormatter):
    """Log-axis tick labels as plain numbers (0.1, 1, 10, 4), not 10⁻¹ or 4×10⁰; which ticks
    are labelled is :class:`~matplotlib.ticker.LogFormatter`'s choice (minor ones only when
    the axis spans few decades)."""

    def __call__(self, x: float, pos: int | None = None) -> str:
        if not super().__call__(x, pos):
            return ""
        return np.format_float_positional(float(x), precision=6, unique=True, trim="-")


def plain_log_ticks(axis: Any) -> None:
    """Plain-number tick labels on a log ``axis`` (an ``ax.xaxis``/``ax.yaxis``; call after
    ``set_yscale("log")``, which resets them)."""
    axis.set_major_formatter(_PlainLogFormatter())
    axis.set_minor_formatter(_PlainLogFormatter(labelOnlyBase=False, minor_thresholds=(1, 0.5)))


def plain_log_colorbar(cb: Any) -> Any:
    """:func:`plain_log_ticks` for a colour bar of a log norm (set through the colour bar, which
    would reset its axis' formatters otherwise); returns ``cb``."""
    cb.formatter = _PlainLogFormatter()
    cb.minorformatter = _PlainLogFormatter(labelOnlyBase=False, minor_thresholds=(1, 0.5))
    return cb


# --- events ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EventMark:
    """One event as the figures mark it.

    Attributes:
        t: Time [s].
        kind: A key of :data:`EVENT_STYLES`.
        joint: The joint (0-based), if any.
        text: Its label on the events strip ("detected +2 ms").
        event: The kind of the :class:`~ftcontrol.result.Event` it marks (``detection`` or
            ``diagnosis`` for a false alarm).
        delay: Time from the fault it answers [s] (None: no fault before it).
    """

    t: float
    kind: str
    joint: int | None
    text: str
    event: str = ""
    delay: float | None = None


def _ms(seconds: float) -> str:
    return f"+{1e3 * seconds:.3g} ms"


def _joint_name(result: SimResult, j: Any) -> str:
    if isinstance(j, int | np.integer) and 0 <= int(j) < result.n:
        return result.joint_names[int(j)]
    return "" if j is None else f"joint {j}"


def _verdicts(result: SimResult) -> dict[tuple[str, Any, float], dict[str, Any]]:
    """The diagnoses of :func:`ftcontrol.metrics.fault_metrics` (each marked ``false_alarm``
    or not, with its delays), by the event they produced: (``detection``, joint, detected_at)
    and (``diagnosis``, joint, diagnosed_at)."""
    if not result.faults and not result.diagnoses:
        return {}
    from ftcontrol.metrics import fault_metrics

    try:
        entries = fault_metrics(result).get("diagnoses") or []
    except (KeyError, TypeError, ValueError, IndexError):  # a hand-made or truncated result
        return {}
    out: dict[tuple[str, Any, float], dict[str, Any]] = {}
    for d in entries:
        j = d.get("joint")
        if d.get("detected_at") is not None and not d.get("revises"):
            out.setdefault(("detection", j, round(float(d["detected_at"]), 9)), d)
        if d.get("diagnosed_at") is not None:
            out.setdefault(("diagnosis", j, round(float(d["diagnosed_at"]), 9)), d)
    return out


def _no_fault_by_then(result: SimResult, e: Event) -> bool:
    """The rule of :func:`ftcontrol.metrics.fault_metrics` for an event it has no diagnosis
    of: no fault injected on the event's joint at or before it."""
    if e.joint is None:
        return False
    return not any(
        f.get("joint") == e.joint and float(f.get("time", math.inf)) <= e.t + 1e-9
        for f in result.faults
    )


def is_false_alarm(result: SimResult, e: Event, verdicts: dict | None = None) -> bool:
    """A detection or diagnosis event of a diagnosis that :func:`ftcontrol.metrics.fault_metrics`
    counts as a false alarm (its joint had no fault at its detection)."""
    if e.kind not in ("detection", "diagnosis"):
        return False
    verdicts = _verdicts(result) if verdicts is None else verdicts
    d = verdicts.get((e.kind, e.joint, round(float(e.t), 9)))
    if d is not None:
        return bool(d.get("false_alarm"))
    return _no_fault_by_then(result, e)


def _last_fault_before(result: SimResult, t: float, joint: int | None = None) -> float | None:
    times = [
        e.t
        for e in result.events_of("fault")
        if e.t <= t + 1e-9 and (joint is None or e.joint == joint)
    ]
    return max(times) if times else None


def event_marks(result: SimResult) -> list[EventMark]:
    """The events of :data:`EVENT_STYLES` kinds, in time order: faults, detections,
    diagnoses, reconfigurations, safe stops; a detection or diagnosis that
    :func:`ftcontrol.metrics.fault_metrics` counts as a false alarm is a ``false_alarm``.

    Each mark's text times it from the fault it answers (the delays of the metrics for
    detections and diagnoses, else from the last fault before it): "detected +2 ms"."""
    verdicts = _verdicts(result)
    faults = {(f.get("joint"), round(float(f.get("time", math.nan)), 9)): f for f in result.faults}
    out: list[EventMark] = []
    for e in result.events:
        name = _joint_name(result, e.joint)
        if e.kind == "fault":
            f = faults.get((e.joint, round(float(e.t), 9)), {})
            what = " ".join(p for p in (name, str(f.get("type", ""))) if p)
            text = f"fault: {what} @ {e.t:.3f} s"
            out.append(EventMark(e.t, "fault", e.joint, text, "fault"))
        elif e.kind in ("detection", "diagnosis"):
            d = verdicts.get((e.kind, e.joint, round(float(e.t), 9)), {})
            false = bool(d["false_alarm"]) if d else _no_fault_by_then(result, e)
            verb = "detected" if e.kind == "detection" else "diagnosed"
            if e.kind == "diagnosis" and d.get("type"):
                verb += f" {d['type']}"
            if false:
                if e.kind == "detection":
                    text = f"false alarm: {name} {verb} @ {e.t:.3f} s"
                elif d.get("detected_at") is not None:
                    text = f"{verb} {_ms(e.t - float(d['detected_at']))}"
                else:
                    text = f"false alarm: {name} {verb} @ {e.t:.3f} s"
                out.append(EventMark(e.t, "false_alarm", e.joint, text, e.kind))
                continue
            delay = d.get(f"{e.kind}_delay_s")
            if delay is None:
                t_f = _last_fault_before(result, e.t, e.joint)
                delay = None if t_f is None else e.t - t_f
            when = f"@ {e.t:.3f} s" if delay is None else _ms(float(delay))
            out.append(
                EventMark(
                    e.t,
                    e.kind,
                    e.joint,
                    f"{verb} {when}",
                    e.kind,
                    None if delay is None else float(delay),
                )
            )
        elif e.kind in ("reconfiguration", "safe_stop"):
            t_f = _last_fault_before(result, e.t)
            when = f"@ {e.t:.3f} s" if t_f is None else _ms(e.t - t_f)
            verb = "reconfigured" if e.kind == "reconfiguration" else "safe stop"
            if e.kind == "reconfiguration" and name:
                verb += f" ({name})"
            delay = None if t_f is None else e.t - t_f
            out.append(EventMark(e.t, e.kind, e.joint, f"{verb} {when}", e.kind, delay))
    return sorted(out, key=lambda m: m.t)


def _kinds(marks: Sequence[EventMark]) -> list[str]:
    """The kinds of ``marks``, in the order of :data:`EVENT_STYLES`."""
    present = {m.kind for m in marks}
    return [k for k in EVENT_STYLES if k in present]


def event_handle(kind: str, *, line: bool = True, color: Any = None) -> Line2D:
    """A legend entry for ``kind``: its line style and marker (``line=False``: marker only),
    in its colour or ``color``."""
    st = EVENT_STYLES[kind]
    c = st["color"] if color is None else color
    return Line2D(
        [],
        [],
        color=c,
        linestyle=st["linestyle"] if line else "none",
        linewidth=1.2,
        marker=st["marker"],
        ms=7,
        mfc="white" if st.get("hollow") else c,
        mec=c if st.get("hollow") else "black",
        mew=1.6 if st.get("hollow") else 0.6,
        label=st["label"],
    )


def event_markers(
    ax: Axes, kind: str, x: Any, y: Any, *, ms: float, zorder: float, color: Any = None
) -> None:
    """``kind``'s marker (as :func:`event_handle` draws it) at the points (x, y)."""
    h = event_handle(kind, line=False, color=color)
    ax.plot(
        x,
        y,
        linestyle="none",
        marker=h.get_marker(),
        ms=ms,
        color=h.get_color(),
        mfc=h.get_markerfacecolor(),
        mec=h.get_markeredgecolor(),
        mew=h.get_markeredgewidth(),
        zorder=zorder,
    )


def _event_entries(marks: Sequence[EventMark]) -> list[tuple[Line2D, str]]:
    return [(event_handle(k), EVENT_STYLES[k]["label"]) for k in _kinds(marks)]


def _mark_events(ax: Axes, marks: Sequence[EventMark]) -> None:
    """Vertical lines at ``marks``, in their kind's colour and line style (no legend label:
    :func:`_event_entries` makes one per kind)."""
    for m in marks:
        st = EVENT_STYLES[m.kind]
        ax.axvline(
            m.t,
            color=st["color"],
            linestyle=st["linestyle"],
            linewidth=1.1,
            alpha=0.85,
            zorder=1.5,
        )


def strip_height(rows: int) -> float:
    """Height [in] of an events strip of ``rows`` rows (0: no strip)."""
    return STRIP_ROW * rows + STRIP_PAD if rows else 0.0


def draw_strip_row(
    ax: Axes,
    row: float,
    marks: Sequence[EventMark],
    text: str,
    t_span: tuple[float, float],
    *,
    color: Any = None,
    nested: bool = False,
) -> None:
    """One row of an events strip: a marker per mark (its kind's, in ``color`` if given) at
    height ``row``, and ``text`` beside the cluster (right of the row's last mark, or left of
    its first when that is near the right end). ``nested``: kinds of several rows share the
    row, each next kind's marker smaller and on top, so that a cluster of them stays
    legible."""
    for k, kind in enumerate(_kinds(marks)):
        st = EVENT_STYLES[kind]
        ts = [m.t for m in marks if m.kind == kind]
        c = st["color"] if color is None else color
        ax.plot(
            ts,
            [row] * len(ts),
            linestyle="none",
            marker=st["marker"],
            ms=max(11.0 - 1.8 * k, 4.0) if nested else 7,
            color=c,
            mfc="white" if st.get("hollow") else c,
            mec=c if st.get("hollow") else "black",
            mew=1.6 if st.get("hollow") else 0.6,
            zorder=3 + 0.01 * k,
        )
    if not text or not marks:
        return
    t0, t1 = t_span
    last, first = max(m.t for m in marks), min(m.t for m in marks)
    right = t1 <= t0 or last <= t0 + 0.7 * (t1 - t0)
    ax.annotate(
        text,
        (last if right else first, row),
        xytext=(7 if right else -7, 0),
        textcoords="offset points",
        ha="left" if right else "right",
        va="center",
        fontsize="x-small",
        color="0.15",
        zorder=4,
    )


def _style_strip(ax: Axes, rows: int, label: str = "events") -> None:
    ax.set_ylim(-0.7, rows - 0.3)
    ax.set_yticks([])
    ax.set_facecolor("0.965")
    ax.set_ylabel(label, fontsize="small", rotation=0, ha="right", va="center")
    ax.grid(True, axis="x", alpha=0.3)
    ax.tick_params(axis="x", labelbottom=False)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)


def draw_event_strip(ax: Axes, marks: Sequence[EventMark], t_span: tuple[float, float]) -> None:
    """The events strip of one run: a row per kind present (top to bottom in the order of
    :data:`EVENT_STYLES`), markers at every mark, the first of each kind labelled with its
    text (plus how many more there are)."""
    kinds = _kinds(marks)
    for r, kind in enumerate(kinds):
        mine = [m for m in marks if m.kind == kind]
        draw_strip_row(ax, len(kinds) - 1 - r, mine, strip_text(mine), t_span)
    _style_strip(ax, len(kinds))


def strip_text(marks: Sequence[EventMark]) -> str:
    """The label of a strip row of one kind's ``marks``: the first one's text (a false alarm's
    with its diagnosis), and how many more there are."""
    if not marks:
        return ""
    first = marks[0]
    text, count = first.text, len(marks)
    if first.kind == "false_alarm":
        alarms = [m for m in marks if m.event == "detection"] or list(marks)
        count = len(alarms)
        diag = next(
            (m for m in marks[1:] if m.event == "diagnosis" and m.joint == first.joint), None
        )
        if first.event == "detection" and diag is not None:
            text += f", {diag.text}"
    return text + (f"  (+{count - 1} more)" if count > 1 else "")


def _span(t: np.ndarray) -> tuple[float, float]:
    return (float(t[0]), float(t[-1])) if len(t) else (0.0, 1.0)


def _time_axes(fig: Figure, rows: int, strip_rows: int = 0) -> tuple[Axes | None, list[Axes]]:
    """``rows`` panels over t [s] sharing the x axis, below an events strip of ``strip_rows``
    rows (none if 0): (strip or None, panels)."""
    height = fig.get_figheight()
    extra = strip_height(strip_rows)
    ratios = [1.0] * rows
    if extra:
        per_row = (height - extra) / rows
        ratios = [extra / per_row, *ratios]
    axes = fig.subplots(
        len(ratios), 1, sharex=True, squeeze=False, gridspec_kw={"height_ratios": ratios}
    )[:, 0]
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if extra:
        return axes[0], list(axes[1:])
    return None, list(axes)


def _set_time_limits(ax: Axes, t: np.ndarray) -> None:
    if len(t) > 1 and t[-1] > t[0]:
        ax.set_xlim(float(t[0]), float(t[-1]))


def _true_intervals(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """[t_start, t_end] [s] of each run of True in ``mask``, widened by half a step each side."""
    mask = np.asarray(mask, dtype=bool)
    if len(mask) == 0 or not mask.any():
        return []
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    half = 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return [
        (max(float(t[a]) - half, float(t[0])), min(float(t[b]) + half, float(t[-1])))
        for a, b in zip(starts, stops, strict=True)
    ]


def _shade(ax: Axes, intervals: list[tuple[float, float]], label: str) -> None:
    """Shade full-height vertical bands over ``intervals`` [s], as one artist."""
    if not intervals:
        return
    verts = [[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b in intervals]
    bands = PolyCollection(
        verts,
        transform=ax.get_xaxis_transform(),
        facecolor="0.6",
        edgecolor="none",
        alpha=0.3,
        zorder=0.5,
        label=label,
    )
    ax.add_collection(bands, autolim=False)


def _figure_legend(axes: Sequence[Axes], extra: Sequence[tuple[Any, str]] = ()) -> None:
    """One legend, right of the first axes, with the distinct entries of all ``axes`` and
    then ``extra``."""
    entries: dict[str, object] = {}
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        for h, lab in zip(handles, labels, strict=True):
            entries.setdefault(lab, h)
    for h, lab in extra:
        entries.setdefault(lab, h)
    axes[0].legend(list(entries.values()), list(entries), **_LEGEND_OUTSIDE)  # type: ignore[arg-type]


def _where_changed(ref: np.ndarray, des: np.ndarray, atol: float = 1e-9) -> np.ndarray | None:
    """``ref`` where it differs from ``des``, NaN elsewhere, (T, n); None if it never differs.

    Each stretch where they differ is widened by one row on both sides, so that the curve of
    ``ref`` starts and ends on the curve of ``des`` instead of beside it. None too when ``ref``
    is missing (an old result without ``q_ref``: shape differs from ``des``).
    """
    ref, des = np.asarray(ref, dtype=float), np.asarray(des, dtype=float)
    if ref.shape != des.shape or ref.size == 0:
        return None
    differs = np.abs(ref - des) > atol
    if not differs.any():
        return None
    shown = differs.copy()
    shown[1:] |= differs[:-1]
    shown[:-1] |= differs[1:]
    return np.where(shown, ref, np.nan)


def _detector_off(result: SimResult) -> bool:
    """True when the run had no fault detector: thresholds not finite, or no residual."""
    thresholds = np.asarray(result.thresholds, dtype=float)
    residual = np.asarray(result.residual, dtype=float)
    return (
        thresholds.size == 0
        or not np.all(np.isfinite(thresholds))
        or residual.size == 0
        or not np.any(residual)
    )


def _diagnosis_text(d: dict) -> str:
    """One diagnosis of ``SimResult.diagnoses`` in a few words: ``lock @ 0.515 s``."""
    if d.get("diagnosed_at") is not None:
        return f"{d.get('type', '?')} @ {float(d['diagnosed_at']):.3g} s"
    if d.get("detected_at") is not None:
        return f"detected @ {float(d['detected_at']):.3g} s, not yet diagnosed"
    return str(d.get("type", "?"))


def _save(fig: Figure, path: Path, dpi: float = DPI, tight: bool = True) -> Path:
    """Write ``fig`` to ``path`` in the format its suffix names (:data:`FORMATS`; ``dpi`` for
    PNG and the raster parts of the vector formats)."""
    path = Path(path)
    check_format(path.suffix.lstrip(".").lower(), dpi)
    path.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
        # laid out once: no layout engine left, so savefig does not lay it out (draw) again
        fig.set_layout_engine(None)
    # vector text stays text (editable, searchable): SVG text elements, PDF TrueType fonts
    # (what journals ask for, not Type 3)
    with rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
        fig.savefig(path, dpi=dpi)
    return path


# --- figures -----------------------------------------------------------------------------------


def symmetric_limits(ax: Axes, value: float, label: str, color: str = "tab:purple") -> None:
    """Dotted horizontal lines at ±value, one legend entry."""
    for sign in (1.0, -1.0):
        ax.axhline(
            sign * value,
            color=color,
            linestyle=":",
            linewidth=1.2,
            label=label if sign > 0 else "_nolegend_",
        )


def _time_figure(
    result: SimResult, rows: int, width: float = WIDTH
) -> tuple[Figure, Axes | None, list[Axes], list[EventMark]]:
    """A figure of ``rows`` time panels under the run's events strip (if it has events)."""
    marks = event_marks(result)
    strip_rows = len(_kinds(marks))
    fig = _new_figure(width, ROW_HEIGHT * rows + 0.6 + strip_height(strip_rows))
    strip, axes = _time_axes(fig, rows, strip_rows)
    if strip is not None:
        draw_event_strip(strip, marks, _span(result.t))
        _set_time_limits(strip, result.t)
    for ax in axes:
        _mark_events(ax, marks)
    return fig, strip, axes, marks


def figure_joints(result: SimResult) -> Figure:
    """Joint angles (paper fig. 4): per joint, q_des (dashed) and q (solid) [rad] over t [s].

    After a reconfiguration, the reference the controller tracked instead (q_ref, recomputed
    around the locked joint) is drawn dotted where it differs from q_des, as "desired after the
    fault". Events as vertical lines and on the events strip above the panels.

    Returns:
        The figure (:func:`plot_joints` writes it).
    """
    fig, _, axes, marks = _time_figure(result, result.n)
    q_ref = _where_changed(result.q_ref, result.q_des)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.q_des[:, i], label="desired $q_d$", **_DES_STYLE)  # type: ignore[arg-type]
        if q_ref is not None and not np.all(np.isnan(q_ref[:, i])):
            ax.plot(result.t, q_ref[:, i], label="desired after the fault", **_REF_STYLE)  # type: ignore[arg-type]
        ax.plot(result.t, result.q[:, i], label="actual $q$", **_ACT_STYLE)  # type: ignore[arg-type]
        ax.set_title(result.joint_names[i], fontsize="medium")
        ax.set_ylabel("angle [rad]")
        _set_time_limits(ax, result.t)
    if len(axes) > 1:
        panel_letters(axes)
    # One legend for all joints: "desired after the fault" is listed if any joint has it.
    _figure_legend(axes, _event_entries(marks))
    _suptitle(fig, result, "Joint angles")
    return fig


def plot_joints(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_joints` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_joints(result), path, dpi)


def figure_cartesian(result: SimResult) -> Figure:
    """Cartesian tracking (paper fig. 5).

    (a): end-effector path in the plane (a spatial arm's: its top view, x–y), desired
    (dashed) and actual (solid) [m], equal aspect, start (circle) and end (square) marked,
    events marked on the actual path with their kind's marker. (b): Cartesian error
    ‖x − x_des‖ [mm] over t [s], events as vertical lines and on the events strip above it.

    Returns:
        The figure (:func:`plot_cartesian` writes it).
    """
    marks = event_marks(result)
    strip_rows = len(_kinds(marks))
    extra = strip_height(strip_rows)
    fig = _new_figure(12.0, 5.2 + extra)
    x, x_des, t = result.x, result.x_des, result.t
    if extra:
        gs = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.25], height_ratios=[extra, 5.2 - 0.8])
        ax_path = fig.add_subplot(gs[:, 0])
        strip = fig.add_subplot(gs[0, 1])
        ax_err = fig.add_subplot(gs[1, 1], sharex=strip)
        draw_event_strip(strip, marks, _span(t))
    else:
        ax_path, ax_err = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})

    ax_path.plot(x_des[:, 0], x_des[:, 1], label="desired", **_DES_STYLE)  # type: ignore[arg-type]
    ax_path.plot(x[:, 0], x[:, 1], label="actual", **_ACT_STYLE)  # type: ignore[arg-type]
    if len(t):
        ax_path.plot(*x_des[0, :2], "o", ms=8, mfc="none", mec="black", label="start")
        ax_path.plot(*x_des[-1, :2], "s", ms=8, mfc="none", mec="black", label="end")
        ax_path.plot(*x[0, :2], "o", ms=4, color="tab:blue")
        ax_path.plot(*x[-1, :2], "s", ms=4, color="tab:blue")
        for kind in _kinds(marks):
            idx = [
                int(np.clip(np.searchsorted(t, m.t), 0, len(t) - 1))
                for m in marks
                if m.kind == kind
            ]
            event_markers(ax_path, kind, x[idx, 0], x[idx, 1], ms=10, zorder=5)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    top = x.ndim == 2 and x.shape[1] == 3  # a spatial arm: its path seen from above
    ax_path.set_title("end-effector path" + (" (top view, x–y)" if top else ""), fontsize="medium")
    ax_path.grid(True, alpha=0.3)
    handles, labels = ax_path.get_legend_handles_labels()
    for h, lab in _event_entries(marks):
        handles.append(h)
        labels.append(lab)
    ax_path.legend(
        handles,
        labels,
        fontsize="small",
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncols=2,
    )

    err_mm = 1000.0 * np.linalg.norm(x - x_des, axis=1)
    ax_err.plot(t, err_mm, color="tab:blue", linewidth=1.4, label=r"$\|x - x_d\|$")
    _mark_events(ax_err, marks)
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel(r"Cartesian error $\|x - x_d\|$ [mm]")
    ax_err.set_title("Cartesian error", fontsize="medium")
    ax_err.set_ylim(bottom=0.0)
    ax_err.grid(True, alpha=0.3)
    _set_time_limits(ax_err, t)
    panel_letters([ax_path, ax_err])
    _suptitle(fig, result, "Cartesian tracking")
    return fig


def plot_cartesian(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_cartesian` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_cartesian(result), path, dpi)


def figure_torques(result: SimResult) -> Figure:
    """Joint torques (paper fig. 6) [N·m] over t [s], one subplot per joint.

    Applied torque (solid), commanded (thin dashed), ±tau_limit (dotted horizontal lines), and
    the intervals where the drive saturated shaded grey; events as in :func:`figure_joints`.

    Returns:
        The figure (:func:`plot_torques` writes it).
    """
    fig, _, axes, marks = _time_figure(result, result.n)
    t = result.t
    for i, ax in enumerate(axes):
        lim = float(result.tau_limit[i])
        _shade(ax, _true_intervals(result.saturated[:, i], t), "saturated")
        ax.plot(
            t, result.tau_cmd[:, i], color="black", linestyle="--", linewidth=0.7, label="commanded"
        )
        ax.plot(t, result.tau_applied[:, i], color="tab:blue", linewidth=1.4, label="applied")
        symmetric_limits(ax, lim, r"$\pm\tau_{max}$")
        ax.set_title(f"{result.joint_names[i]}  (limit ±{lim:.3g} N·m)", fontsize="medium")
        ax.set_ylabel("torque [N·m]")
        _set_time_limits(ax, t)
    if len(axes) > 1:
        panel_letters(axes)
    # One legend for all joints: "saturated" is listed if any joint saturated.
    _figure_legend(axes, _event_entries(marks))
    _suptitle(fig, result, "Joint torques")
    return fig


def plot_torques(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_torques` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_torques(result), path, dpi)


def figure_parameters(result: SimResult) -> Figure:
    """Adapted parameters: phi_hat [kg] over t [s], true values (phi_true) dashed; events as
    in :func:`figure_joints`.

    Returns:
        The figure (:func:`plot_parameters` writes it).
    """
    p = len(result.param_names)
    marks = event_marks(result)
    strip_rows = len(_kinds(marks))
    fig = _new_figure(WIDTH, max(4.5, 3.0 + 0.35 * p) + strip_height(strip_rows))
    strip, (ax,) = _time_axes(fig, 1, strip_rows)
    if strip is not None:
        draw_event_strip(strip, marks, _span(result.t))
    t = result.t
    colors = [_PARAM_COLORS[k % len(_PARAM_COLORS)] for k in range(p)]
    for k, name in enumerate(result.param_names):
        ax.plot(t, result.phi_hat[:, k], color=colors[k], linewidth=1.5, label=f"{name} estimate")
        true = float(result.phi_true[k])
        ax.axhline(
            true,
            color=colors[k],
            linestyle="--",
            linewidth=1.0,
            label=f"{name} true ({true:.3g} kg)",
        )
    _mark_events(ax, marks)
    ax.set_ylabel("mass [kg]")
    ax.set_title("parameter estimates $\\hat\\varphi$", fontsize="medium")
    _set_time_limits(ax, t)
    _figure_legend([ax], _event_entries(marks))
    _suptitle(fig, result, "Adapted parameters")
    return fig


def plot_parameters(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_parameters` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_parameters(result), path, dpi)


def _diagnoses_of(result: SimResult, joint: int) -> list[tuple[dict, bool]]:
    """The diagnoses of ``joint``, each with whether it was a false alarm (:func:`is_false_alarm`
    of the detection it began with)."""
    verdicts = _verdicts(result)
    out = []
    for d in result.diagnoses:
        if d.get("joint") != joint:
            continue
        at = d.get("detected_at")
        e = Event(float(at), "detection", "", joint) if at is not None else None
        out.append((d, e is not None and is_false_alarm(result, e, verdicts)))
    return out


def figure_residuals(result: SimResult) -> Figure:
    """The fault detector: per joint, its residual ρ and the thresholds ±θ over t [s], in
    the detector's unit (``result.residual_unit``: [N·m] for the bundled one).

    The detections and diagnoses of ``result.diagnoses`` are marked on the residual of their
    joint with their kind's marker (a false alarm's as a false alarm; the type diagnosed is in
    the joint's title), and the events as in :func:`figure_joints`. The title says "fault
    detector off" when the thresholds are not finite or the residual is all zeros (the run had
    no detector).

    Returns:
        The figure (:func:`plot_residuals` writes it).
    """
    n = result.n
    fig, _, axes, marks = _time_figure(result, n)
    t = result.t
    residual = np.asarray(result.residual, dtype=float)
    has_residual = residual.shape == (len(t), n)
    thresholds = np.asarray(result.thresholds, dtype=float)
    unit = result.residual_unit
    for i, ax in enumerate(axes):
        if has_residual:
            ax.plot(t, residual[:, i], color="tab:blue", linewidth=1.4, label="residual ρ")
        theta = float(thresholds[i]) if thresholds.shape == (n,) else np.nan
        if np.isfinite(theta):
            symmetric_limits(ax, theta, r"$\pm\theta$ (threshold)")
        mine = [
            m for m in marks if m.joint == i and m.kind in ("detection", "diagnosis", "false_alarm")
        ]
        if mine and len(t):
            for kind in _kinds(mine):
                at = [m.t for m in mine if m.kind == kind]
                k = np.clip(np.searchsorted(t, at), 0, len(t) - 1)
                y = residual[k, i] if has_residual else np.zeros(len(at))
                event_markers(ax, kind, at, y, ms=9, zorder=4)
        found = [
            _diagnosis_text(d) + (" (FALSE ALARM)" if alarm else "")
            for d, alarm in _diagnoses_of(result, i)
        ]
        title = result.joint_names[i]
        if np.isfinite(theta):
            title += f"  (threshold ±{theta:.3g} {unit})"
        if found:
            title += "  — diagnosed: " + ", ".join(found)
        ax.set_title(title, fontsize="medium")
        ax.set_ylabel(f"residual ρ [{unit}]")
        _set_time_limits(ax, t)
    if len(axes) > 1:
        panel_letters(axes)
    _figure_legend(axes, _event_entries(marks))
    what = "Fault detector residuals"
    if _detector_off(result):
        what += " (fault detector off)"
    _suptitle(fig, result, what)
    return fig


def plot_residuals(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_residuals` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_residuals(result), path, dpi)


#: The figures of a run, by name (:data:`~ftcontrol.writers.formats.RUN_FIGURES`, in that
#: order): the function that writes each (its file is ``<name>.<fmt>``).
FIGURES: dict[str, Callable[[SimResult, Path, float], Path]] = {
    "joints": plot_joints,
    "cartesian": plot_cartesian,
    "torques": plot_torques,
    "parameters": plot_parameters,
    "residuals": plot_residuals,
}
FIGURE_FILES = tuple(f"{name}.png" for name in RUN_FIGURES)


def write_figures(
    result: SimResult,
    out_dir: Path,
    fmt: str = "png",
    dpi: float = DPI,
    only: Sequence[str] | None = None,
) -> list[Path]:
    """Write the run's figures (:data:`FIGURES`) into ``out_dir`` (created if missing).

    Args:
        fmt: ``png``, ``pdf`` or ``svg`` (:data:`FORMATS`); dpi: PNG resolution [dots/inch].
        only: The names of the figures to write, in :data:`FIGURES` order (None: all).

    Returns:
        The paths written (``joints``, ``cartesian``, ``torques``, ``parameters``,
        ``residuals``), each with the format's suffix.

    Raises:
        ValueError: An unknown format, a resolution outside 10–1200 dpi, or an unknown
            figure name in ``only``.
    """
    check_result(result, "write_figures", min_rows=1)
    check_format(fmt, dpi)
    unknown = sorted(set(only or ()) - set(FIGURES))
    if unknown:
        raise ValueError(f"unknown figure {unknown[0]!r}: one of {', '.join(FIGURES)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [n for n in FIGURES if only is None or n in only]
    return [FIGURES[n](result, out_dir / f"{n}.{fmt}", dpi) for n in names]
