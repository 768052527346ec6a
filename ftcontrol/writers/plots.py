"""Static figures of a :class:`~ftcontrol.result.SimResult` (PNG, matplotlib, headless).

The figures are :class:`matplotlib.figure.Figure` objects drawn on their own Agg canvas, never
through ``pyplot``: importing or using this module does not change the user's backend and
registers no global figure, so nothing leaks.

Figures (numbers as in the paper): joint angles (fig. 4), Cartesian path and error (fig. 5),
joint torques (fig. 6), the adapted parameters and the fault detector's residuals. Each marks
the ``fault``, ``detection``, ``diagnosis`` and ``reconfiguration`` events as vertical lines, and
says "INCOMPLETE: ..." in its title when the run stopped early.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from ftcontrol.result import Event, SimResult

__all__ = [
    "plot_cartesian",
    "plot_joints",
    "plot_parameters",
    "plot_residuals",
    "plot_torques",
    "write_figures",
]

DPI = 120
#: Figure width [in]; height is ``ROW_HEIGHT`` per subplot row [in].
WIDTH = 10.0
ROW_HEIGHT = 2.2

#: Event kinds drawn as vertical lines, with their style.
EVENT_STYLES: dict[str, dict[str, object]] = {
    "fault": {"color": "tab:red", "linestyle": "-"},
    "detection": {"color": "tab:orange", "linestyle": "--"},
    "diagnosis": {"color": "tab:brown", "linestyle": ":"},
    "reconfiguration": {"color": "tab:green", "linestyle": "-."},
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

#: Colours of the parameter curves: none of the event colours (red, orange, brown, green).
_PARAM_COLORS = (
    "tab:blue",
    "tab:purple",
    "tab:cyan",
    "tab:pink",
    "tab:olive",
    "tab:gray",
    "black",
)


# --- helpers -----------------------------------------------------------------------------------


def _new_figure(width: float, height: float) -> Figure:
    """A Figure on its own Agg canvas (not known to pyplot)."""
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _scenario_name(result: SimResult) -> str:
    return str(result.scenario.get("name") or result.arm_name or "unnamed scenario")


def _suptitle(fig: Figure, result: SimResult, what: str) -> None:
    """Title ``<scenario> — <what>``, plus a red INCOMPLETE line if the run stopped early."""
    title = f"{_scenario_name(result)} — {what}"
    if result.complete:
        fig.suptitle(title)
        return
    note = textwrap.shorten(f"INCOMPLETE: {result.message or 'run stopped early'}", width=110)
    fig.suptitle(f"{title}\n{note}", color="tab:red")


def _marked_events(result: SimResult) -> dict[str, list[Event]]:
    """The events drawn as vertical lines, by kind (kinds without events left out)."""
    out: dict[str, list[Event]] = {}
    for kind in EVENT_STYLES:
        events = result.events_of(kind)
        if events:
            out[kind] = events
    return out


def _event_label(kind: str, events: Sequence[Event]) -> str:
    times = ", ".join(f"{e.t:.3g}" for e in events[:3])
    more = ", …" if len(events) > 3 else ""
    return f"{kind} @ {times}{more} s"


def _mark_events(ax: Axes, result: SimResult, *, label: bool) -> None:
    """Vertical lines at the event times of :data:`EVENT_STYLES`; legend labels if ``label``."""
    for kind, events in _marked_events(result).items():
        for k, ev in enumerate(events):
            ax.axvline(
                ev.t,
                linewidth=1.2,
                alpha=0.9,
                zorder=1.5,
                label=_event_label(kind, events) if (label and k == 0) else "_nolegend_",
                **EVENT_STYLES[kind],  # type: ignore[arg-type]
            )


def _time_axes(fig: Figure, rows: int) -> list[Axes]:
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return list(axes)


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


def _figure_legend(axes: Sequence[Axes]) -> None:
    """One legend, right of the first axes, with the distinct entries of all ``axes``."""
    entries: dict[str, object] = {}
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        for h, lab in zip(handles, labels, strict=True):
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


#: The figure formats every writer takes (the file's suffix names it): raster PNG, vector PDF
#: and SVG.
FORMATS = ("png", "pdf", "svg")


def check_format(fmt: str, dpi: float) -> None:
    """ValueError naming the format or resolution and what is allowed."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r} is not one of {', '.join(FORMATS)}")
    if not (isinstance(dpi, int | float) and math.isfinite(dpi) and 10 <= dpi <= 1200):
        raise ValueError(f"figure resolution {dpi!r} dpi: give 10 to 1200")


def with_format(names: Sequence[str], fmt: str) -> list[str]:
    """File names with a figure's ``.png`` replaced by ``.fmt`` (other files unchanged)."""
    return [n[: -len(".png")] + f".{fmt}" if n.endswith(".png") else n for n in names]


def _save(fig: Figure, path: Path, dpi: float = DPI, tight: bool = True) -> Path:
    """Write ``fig`` to ``path`` in the format its suffix names (:data:`FORMATS`; ``dpi`` for
    PNG and the raster parts of the vector formats)."""
    path = Path(path)
    check_format(path.suffix.lstrip(".").lower(), dpi)
    path.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
    # vector text stays text (editable, searchable): SVG text elements, PDF TrueType fonts
    # (what journals ask for, not Type 3)
    with rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
        fig.savefig(path, dpi=dpi)
    fig.clear()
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


def figure_joints(result: SimResult) -> Figure:
    """Joint angles (paper fig. 4): per joint, q_des (dashed) and q (solid) [rad] over t [s].

    After a reconfiguration, the reference the controller tracked instead (q_ref, recomputed
    around the locked joint) is drawn dotted where it differs from q_des, as "desired after the
    fault".

    Returns:
        The figure (:func:`plot_joints` writes it).
    """
    n = result.n
    fig = _new_figure(WIDTH, ROW_HEIGHT * n + 0.6)
    axes = _time_axes(fig, n)
    q_ref = _where_changed(result.q_ref, result.q_des)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.q_des[:, i], label="desired $q_d$", **_DES_STYLE)  # type: ignore[arg-type]
        if q_ref is not None and not np.all(np.isnan(q_ref[:, i])):
            ax.plot(result.t, q_ref[:, i], label="desired after the fault", **_REF_STYLE)  # type: ignore[arg-type]
        ax.plot(result.t, result.q[:, i], label="actual $q$", **_ACT_STYLE)  # type: ignore[arg-type]
        _mark_events(ax, result, label=i == 0)
        ax.set_title(result.joint_names[i], fontsize="medium")
        ax.set_ylabel("angle [rad]")
        _set_time_limits(ax, result.t)
    # One legend for all joints: "desired after the fault" is listed if any joint has it.
    _figure_legend(axes)
    _suptitle(fig, result, "joint angles")
    return fig


def plot_joints(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_joints` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_joints(result), path, dpi)


def figure_cartesian(result: SimResult) -> Figure:
    """Cartesian tracking (paper fig. 5).

    Left: end-effector path in the plane (a spatial arm's: its top view, x–y), desired
    (dashed) and actual (solid) [m], equal aspect, start (circle) and end (square) marked,
    events marked on the actual path. Right: Cartesian error ‖x − x_des‖ [mm] over t [s].

    Returns:
        The figure (:func:`plot_cartesian` writes it).
    """
    fig = _new_figure(12.0, 5.2)
    ax_path, ax_err = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})
    x, x_des, t = result.x, result.x_des, result.t

    ax_path.plot(x_des[:, 0], x_des[:, 1], label="desired", **_DES_STYLE)  # type: ignore[arg-type]
    ax_path.plot(x[:, 0], x[:, 1], label="actual", **_ACT_STYLE)  # type: ignore[arg-type]
    if len(t):
        ax_path.plot(*x_des[0, :2], "o", ms=8, mfc="none", mec="black", label="start")
        ax_path.plot(*x_des[-1, :2], "s", ms=8, mfc="none", mec="black", label="end")
        ax_path.plot(*x[0, :2], "o", ms=4, color="tab:blue")
        ax_path.plot(*x[-1, :2], "s", ms=4, color="tab:blue")
    for kind, events in _marked_events(result).items():
        idx = [int(np.clip(np.searchsorted(t, e.t), 0, len(t) - 1)) for e in events if len(t)]
        if idx:
            ax_path.plot(
                x[idx, 0],
                x[idx, 1],
                "*",
                ms=12,
                color=EVENT_STYLES[kind]["color"],
                label=_event_label(kind, events),
            )
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    top = x.ndim == 2 and x.shape[1] == 3  # a spatial arm: its path seen from above
    ax_path.set_title("end-effector path" + (" (top view, x–y)" if top else ""), fontsize="medium")
    ax_path.grid(True, alpha=0.3)
    ax_path.legend(fontsize="small", loc="best")

    err_mm = 1000.0 * np.linalg.norm(x - x_des, axis=1)
    ax_err.plot(t, err_mm, color="tab:blue", linewidth=1.4, label=r"$\|x - x_d\|$")
    _mark_events(ax_err, result, label=True)
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("Cartesian error [mm]")
    ax_err.set_title("Cartesian error", fontsize="medium")
    ax_err.set_ylim(bottom=0.0)
    ax_err.grid(True, alpha=0.3)
    _set_time_limits(ax_err, t)
    ax_err.legend(fontsize="small", loc="best")

    _suptitle(fig, result, "Cartesian tracking")
    return fig


def plot_cartesian(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_cartesian` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_cartesian(result), path, dpi)


def figure_torques(result: SimResult) -> Figure:
    """Joint torques (paper fig. 6) [N·m] over t [s], one subplot per joint.

    Applied torque (solid), commanded (thin dashed), ±tau_limit (dotted horizontal lines), and
    the intervals where the drive saturated shaded grey.

    Returns:
        The figure (:func:`plot_torques` writes it).
    """
    n = result.n
    fig = _new_figure(WIDTH, ROW_HEIGHT * n + 0.6)
    axes = _time_axes(fig, n)
    t = result.t
    for i, ax in enumerate(axes):
        lim = float(result.tau_limit[i])
        _shade(ax, _true_intervals(result.saturated[:, i], t), "saturated")
        ax.plot(
            t, result.tau_cmd[:, i], color="black", linestyle="--", linewidth=0.7, label="commanded"
        )
        ax.plot(t, result.tau_applied[:, i], color="tab:blue", linewidth=1.4, label="applied")
        symmetric_limits(ax, lim, r"$\pm\tau_{max}$")
        _mark_events(ax, result, label=i == 0)
        ax.set_title(f"{result.joint_names[i]}  (limit ±{lim:.3g} N·m)", fontsize="medium")
        ax.set_ylabel("torque [N·m]")
        _set_time_limits(ax, t)
    # One legend for all joints: "saturated" is listed if any joint saturated.
    _figure_legend(axes)
    _suptitle(fig, result, "joint torques")
    return fig


def plot_torques(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_torques` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_torques(result), path, dpi)


def figure_parameters(result: SimResult) -> Figure:
    """Adapted parameters: phi_hat [kg] over t [s], true values (phi_true) dashed.

    Returns:
        The figure (:func:`plot_parameters` writes it).
    """
    p = len(result.param_names)
    fig = _new_figure(WIDTH, max(4.5, 3.0 + 0.35 * p))
    ax = fig.subplots()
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
    _mark_events(ax, result, label=True)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("mass [kg]")
    ax.set_title("parameter estimates $\\hat\\varphi$", fontsize="medium")
    ax.grid(True, alpha=0.3)
    _set_time_limits(ax, t)
    ax.legend(**_LEGEND_OUTSIDE)  # type: ignore[arg-type]
    _suptitle(fig, result, "adapted parameters")
    return fig


def plot_parameters(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_parameters` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_parameters(result), path, dpi)


def figure_residuals(result: SimResult) -> Figure:
    """The fault detector: per joint, its residual ρ and the thresholds ±θ [N·m] over t [s].

    The detections and diagnoses of ``result.diagnoses`` are marked on the residual of their
    joint (a triangle at the detection, a star at the diagnosis; the type diagnosed is in the
    joint's title), and the events as vertical lines. The title says "fault detector off" when
    the thresholds are not finite or the residual is all zeros (the run had no detector).

    Returns:
        The figure (:func:`plot_residuals` writes it).
    """
    n = result.n
    fig = _new_figure(WIDTH, ROW_HEIGHT * n + 0.6)
    axes = _time_axes(fig, n)
    t = result.t
    residual = np.asarray(result.residual, dtype=float)
    has_residual = residual.shape == (len(t), n)
    thresholds = np.asarray(result.thresholds, dtype=float)
    for i, ax in enumerate(axes):
        if has_residual:
            ax.plot(t, residual[:, i], color="tab:blue", linewidth=1.4, label="residual ρ")
        theta = float(thresholds[i]) if thresholds.shape == (n,) else np.nan
        if np.isfinite(theta):
            symmetric_limits(ax, theta, r"$\pm\theta$ (threshold)")
        _mark_events(ax, result, label=i == 0)
        found = []
        for d in result.diagnoses:
            if d.get("joint") != i:
                continue
            for key, marker, what in (
                ("detected_at", "v", "detected"),
                ("diagnosed_at", "*", "diagnosed"),
            ):
                at = d.get(key)
                if at is None or not len(t):
                    continue
                k = int(np.clip(np.searchsorted(t, at), 0, len(t) - 1))
                y = residual[k, i] if has_residual else 0.0
                ax.plot(at, y, marker, ms=11, color="black", mfc="gold", zorder=4, label=what)
            found.append(_diagnosis_text(d))
        title = result.joint_names[i]
        if np.isfinite(theta):
            title += f"  (threshold ±{theta:.3g} N·m)"
        if found:
            title += "  — diagnosed: " + ", ".join(found)
        ax.set_title(title, fontsize="medium")
        ax.set_ylabel("residual [N·m]")
        _set_time_limits(ax, t)
    _figure_legend(axes)
    what = "fault detector residuals"
    if _detector_off(result):
        what += " (fault detector off)"
    _suptitle(fig, result, what)
    return fig


def plot_residuals(result: SimResult, path: Path, dpi: float = DPI) -> Path:
    """Save :func:`figure_residuals` to ``path`` (its suffix names the format: png, pdf, svg)."""
    return _save(figure_residuals(result), path, dpi)


#: The files :func:`write_figures` writes.
FIGURE_FILES = ("joints.png", "cartesian.png", "torques.png", "parameters.png", "residuals.png")


def write_figures(
    result: SimResult, out_dir: Path, fmt: str = "png", dpi: float = DPI
) -> list[Path]:
    """Write all five figures into ``out_dir`` (created if missing).

    Args:
        fmt: ``png``, ``pdf`` or ``svg`` (:data:`FORMATS`); dpi: PNG resolution [dots/inch].

    Returns:
        The paths of ``joints``, ``cartesian``, ``torques``, ``parameters``, ``residuals``,
        each with the format's suffix.

    Raises:
        ValueError: An unknown format or a resolution outside 10–1200 dpi.
    """
    check_format(fmt, dpi)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plots = (plot_joints, plot_cartesian, plot_torques, plot_parameters, plot_residuals)
    names = with_format(FIGURE_FILES, fmt)
    return [plot(result, out_dir / name, dpi) for plot, name in zip(plots, names, strict=True)]
