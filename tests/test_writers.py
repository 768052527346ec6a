"""The figure and CSV writers over a SimResult (real matplotlib on Agg, real files)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text

from ftcontrol.metrics import fault_metrics
from ftcontrol.result import TIME_SERIES_FIELDS, Event, SimResult, synthetic_result
from ftcontrol.writers.plots import (
    EVENT_STYLES,
    _detector_off,
    _where_changed,
    event_marks,
    figure_cartesian,
    figure_joints,
    figure_parameters,
    figure_residuals,
    figure_torques,
    plot_residuals,
    write_figures,
)
from ftcontrol.writers.timeseries import (
    read_timeseries_csv,
    read_timeseries_parquet,
    timeseries_columns,
    write_timeseries_csv,
    write_timeseries_parquet,
)
from tests.conftest import PNG_SIGNATURE, with_lock

FIGURES = ["joints.png", "cartesian.png", "torques.png", "parameters.png", "residuals.png"]
TIME_SERIES = TIME_SERIES_FIELDS  # every one of them is a CSV column


def _faulty(result: SimResult) -> SimResult:
    """``result`` with a fault, its detection and reconfiguration, stopped early."""
    events = [
        *result.events,
        Event(0.3, "fault", "joint 2 locked", joint=1),
        Event(0.35, "detection", "lock detected", joint=1),
        Event(0.4, "reconfiguration", "switched to the locked-joint controller", joint=1),
    ]
    events.sort(key=lambda e: e.t)
    return dataclasses.replace(
        result, events=events, complete=False, message="diverged: |qd| > 1e3 rad/s"
    )


def _diagnosed(result: SimResult) -> SimResult:
    """``result`` with joint 2 (0-based 1) locking at 0.3 s (:func:`tests.conftest.with_lock`)."""
    return with_lock(result, 1, 0.3, ref_shift=0.2)


def _first_rows(result: SimResult, rows: int) -> SimResult:
    """``result`` cut to its first ``rows`` time steps (a run that stopped there)."""
    return dataclasses.replace(result, **{k: getattr(result, k)[:rows] for k in TIME_SERIES})


def _assert_pngs(paths: list[Path], out_dir: Path) -> None:
    assert [p.name for p in paths] == FIGURES
    for p in paths:
        assert p.parent == out_dir
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE, p  # what they draw: the figure_* tests below


@pytest.mark.parametrize("n", [3, 2])
def test_write_figures_makes_five_valid_pngs(tmp_path: Path, n: int) -> None:
    paths = write_figures(synthetic_result(n=n), tmp_path / "fig")
    _assert_pngs(paths, tmp_path / "fig")


@pytest.mark.parametrize("n", [3, 2])
def test_write_figures_renders_an_incomplete_run_with_a_fault(tmp_path: Path, n: int) -> None:
    result = _faulty(synthetic_result(n=n))
    assert result.events_of("fault") and not result.complete
    paths = write_figures(result, tmp_path)
    _assert_pngs(paths, tmp_path)


def test_write_figures_on_a_run_that_stopped_after_one_row(tmp_path: Path) -> None:
    r = synthetic_result()
    _assert_pngs(write_figures(_first_rows(_faulty(r), 1), tmp_path), tmp_path)


@pytest.mark.parametrize("n", [3, 2])
def test_figures_of_a_diagnosed_and_reconfigured_run(tmp_path: Path, n: int) -> None:
    paths = write_figures(_diagnosed(synthetic_result(n=n)), tmp_path)
    _assert_pngs(paths, tmp_path)


def test_residuals_png_with_the_detector_on_and_off(tmp_path: Path) -> None:
    r = _diagnosed(synthetic_result())
    on = plot_residuals(r, tmp_path / "on" / "residuals.png")
    assert on == tmp_path / "on" / "residuals.png"
    variants = {
        "inf": dataclasses.replace(r, thresholds=np.full(r.n, np.inf)),
        "zeros": dataclasses.replace(r, residual=np.zeros_like(r.residual), diagnoses=[]),
        # a result saved before the detector existed: no residual, no thresholds, no q_ref
        "old": dataclasses.replace(
            r, residual=np.zeros((0, 0)), thresholds=np.zeros(0), q_ref=np.zeros((0, 0))
        ),
    }
    assert not _detector_off(r)
    for name, variant in variants.items():
        assert _detector_off(variant), name  # the title says "fault detector off"
        path = plot_residuals(variant, tmp_path / name / "residuals.png")
        assert path.read_bytes()[:8] == PNG_SIGNATURE, name
    # the old result still gets every figure
    _assert_pngs(write_figures(variants["old"], tmp_path / "old_all"), tmp_path / "old_all")


def test_q_ref_is_drawn_only_where_it_differs_from_q_des() -> None:
    r = _diagnosed(synthetic_result())
    assert _where_changed(r.q_des, r.q_des) is None
    assert _where_changed(np.zeros((0, 0)), r.q_des) is None
    shown = _where_changed(r.q_ref, r.q_des)
    assert shown is not None and shown.shape == r.q_des.shape
    differs = np.abs(r.q_ref - r.q_des) > 1e-9
    k = int(np.argmax(differs[:, 1]))
    # NaN before the change but for the row before it (where the dotted curve joins q_des)
    assert np.all(np.isnan(shown[: k - 1, 1]))
    assert shown[k - 1, 1] == r.q_ref[k - 1, 1] == r.q_des[k - 1, 1]
    np.testing.assert_array_equal(shown[k:, 1], r.q_ref[k:, 1])
    assert np.all(np.isnan(shown[:, 2]))  # joint 3 never differs


def test_plotting_does_not_touch_pyplot_or_the_backend(tmp_path: Path) -> None:
    # The backend is only ever chosen through pyplot (even matplotlib.get_backend() imports
    # it), so "pyplot never imported" means "the user's backend is untouched".
    code = (
        "import sys\n"
        "from ftcontrol.result import synthetic_result\n"
        "from ftcontrol.writers.plots import write_figures\n"
        f"write_figures(synthetic_result(duration=0.1), {str(tmp_path)!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(FIGURES)


@pytest.mark.parametrize("n", [3, 2])
def test_csv_round_trip_is_exact(tmp_path: Path, n: int) -> None:
    r = _faulty(synthetic_result(n=n))
    path = write_timeseries_csv(r, tmp_path / "out" / "run.csv", digits=17)
    assert path == tmp_path / "out" / "run.csv"
    back = read_timeseries_csv(path)
    expected = timeseries_columns(r)
    assert list(back) == list(expected)
    for name, col in expected.items():
        assert len(back[name]) == len(r.t)
        assert back[name].dtype == col.dtype, name
        assert np.array_equal(back[name], col), name
    # The columns are the SimResult fields themselves, not a transformation of them.
    j = r.joint_names
    assert np.array_equal(back["t [s]"], r.t)
    assert np.array_equal(back[f"q.{j[-1]} [rad]"], r.q[:, -1])
    assert np.array_equal(back[f"qdd_des.{j[0]} [rad/s2]"], r.qdd_des[:, 0])
    assert np.array_equal(back["x_des.y [m]"], r.x_des[:, 1])
    assert np.array_equal(back[f"tau_applied.{j[0]} [N m]"], r.tau_applied[:, 0])
    assert np.array_equal(back[f"saturated.{j[0]}"], r.saturated[:, 0])
    assert np.array_equal(back[f"phi_hat.{r.param_names[-1]} [kg]"], r.phi_hat[:, -1])


def test_csv_by_default_keeps_ten_significant_digits(tmp_path: Path) -> None:
    r = _faulty(synthetic_result(n=3))
    back = read_timeseries_csv(write_timeseries_csv(r, tmp_path / "run.csv"))
    for name, col in timeseries_columns(r).items():
        np.testing.assert_allclose(back[name], col, rtol=6e-10, atol=1e-300, err_msg=name)
    exact = read_timeseries_csv(write_timeseries_csv(r, tmp_path / "x.csv", digits=17))
    assert any(not np.array_equal(back[k], exact[k]) for k in back)  # 10 digits do round
    with pytest.raises(ValueError, match="digits = 0"):
        write_timeseries_csv(r, tmp_path / "bad.csv", digits=0)


@pytest.mark.parametrize("n", [3, 2])
def test_parquet_time_series_reads_back_exact_with_units(tmp_path: Path, n: int) -> None:
    """The Parquet table holds the CSV's columns, float64 exact, under plain names; each
    field's unit and description are in its own metadata, read here with pyarrow directly."""
    import pyarrow.parquet as pq

    r = _faulty(synthetic_result(n=n))
    path = write_timeseries_parquet(r, tmp_path / "ts.parquet")
    cols, units = read_timeseries_parquet(path)
    expected = timeseries_columns(r)
    assert list(cols) == [k.split(" [")[0] for k in expected]
    for header, col in expected.items():
        name = header.split(" [")[0]
        assert cols[name].dtype == col.dtype and np.array_equal(cols[name], col), name
    schema = pq.read_schema(path)
    meta = {f.name: {k.decode(): v.decode() for k, v in f.metadata.items()} for f in schema}
    j = r.joint_names[0]
    assert meta["t"]["unit"] == "s" and meta[f"q.{j}"]["unit"] == "rad"
    assert meta[f"qd_est.{j}"]["unit"] == "rad/s" and meta[f"qdd_des.{j}"]["unit"] == "rad/s²"
    assert meta[f"tau_applied.{j}"]["unit"] == "N·m" and meta["x.x"]["unit"] == "m"
    assert meta[f"phi_hat.{r.param_names[0]}"]["unit"] == "kg"
    assert meta[f"saturated.{j}"]["unit"] == "" and cols[f"saturated.{j}"].dtype == bool
    assert all(m["description"] for m in meta.values())
    assert j in meta[f"q_meas.{j}"]["description"]
    assert "encoder" in meta[f"q_meas.{j}"]["description"]
    assert units == {name: m["unit"] for name, m in meta.items()}
    assert schema.metadata[b"timestep_s"] == repr(float(r.dt)).encode()


def test_a_corrupt_parquet_file_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "ts.parquet"
    bad.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match=r"ts\.parquet"):
        read_timeseries_parquet(bad)


def test_csv_header_has_units_and_one_row_per_step(tmp_path: Path) -> None:
    r = synthetic_result(n=2)
    path = write_timeseries_csv(r, tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert len(lines) == 1 + len(r.t)
    assert header[0] == "t [s]"
    for name in (
        "q.joint1 [rad]",
        "qd.joint2 [rad/s]",
        "q_meas.joint1 [rad]",
        "qd_est.joint1 [rad/s]",
        "q_des.joint2 [rad]",
        "qd_des.joint1 [rad/s]",
        "qdd_des.joint2 [rad/s2]",
        "x.x [m]",
        "x.y [m]",
        "x_des.x [m]",
        "x_des.y [m]",
        "tau_cmd.joint1 [N m]",
        "tau_applied.joint2 [N m]",
        "saturated.joint1",
        "phi_hat.m2 [kg]",
        "q_ref.joint1 [rad]",
        "residual.joint2 [N m]",
        "reachable",
    ):
        assert name in header
    flags = [h for h in header if h.startswith("saturated.") or h == "reachable"]
    assert all("[" in h for h in header if h not in flags)
    # t, 7 joint series, x/y/x_des/y_des, 3 torque-ish, φ̂, q_ref and residual, reachable
    assert len(header) == 1 + 7 * 2 + 4 + 3 * 2 + 2 + 2 * 2 + 1
    sat = header.index("saturated.joint1")
    assert {line.split(",")[sat] for line in lines[1:]} == {"0", "1"}


def test_csv_of_an_empty_run_has_only_the_header(tmp_path: Path) -> None:
    r = synthetic_result()
    back = read_timeseries_csv(write_timeseries_csv(_first_rows(r, 0), tmp_path / "empty.csv"))
    assert list(back) == list(timeseries_columns(r))
    assert all(len(v) == 0 for v in back.values())


def test_csv_rejects_a_name_that_breaks_the_header(tmp_path: Path) -> None:
    r = synthetic_result(n=2)
    bad = dataclasses.replace(r, joint_names=("a,b", "c"))
    with pytest.raises(ValueError, match="a,b"):
        write_timeseries_csv(bad, tmp_path / "bad.csv")


# -- what the figures draw (their artists' data, not their bytes) ---------------------------


def _line(ax, label: str):
    lines = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(lines) == 1, (label, [ln.get_label() for ln in ax.get_lines()])
    return lines[0]


def test_the_torque_figure_draws_the_applied_and_the_commanded_torque() -> None:
    from ftcontrol.writers.plots import figure_torques

    r = synthetic_result(n=3)
    fig = figure_torques(r)
    axes = [ax for ax in fig.axes if ax.get_lines()]
    assert len(axes) == r.n
    for i, ax in enumerate(axes):
        np.testing.assert_array_equal(_line(ax, "applied").get_ydata(), r.tau_applied[:, i])
        np.testing.assert_array_equal(_line(ax, "commanded").get_ydata(), r.tau_cmd[:, i])
        np.testing.assert_array_equal(_line(ax, "applied").get_xdata(), r.t)
        ys = {float(y) for ln in ax.get_lines() for y in np.atleast_1d(ln.get_ydata())[:1]}
        assert {r.tau_limit[i], -r.tau_limit[i]} <= ys  # the ± limit lines


def test_the_joint_and_cartesian_figures_draw_the_real_and_the_desired_motion() -> None:
    from ftcontrol.writers.plots import figure_cartesian, figure_joints

    r = synthetic_result(n=3)
    axes = [ax for ax in figure_joints(r).axes if ax.get_lines()]
    for i, ax in enumerate(axes):
        np.testing.assert_array_equal(_line(ax, "actual $q$").get_ydata(), r.q[:, i])
        np.testing.assert_array_equal(_line(ax, "desired $q_d$").get_ydata(), r.q_des[:, i])
    fig = figure_cartesian(r)
    paths = [ax for ax in fig.axes if ax.get_aspect() == 1.0]
    assert len(paths) == 1
    drawn = {
        ln.get_label(): np.column_stack([ln.get_xdata(), ln.get_ydata()])
        for ln in paths[0].get_lines()
    }
    real = [v for v in drawn.values() if v.shape == r.x.shape and np.allclose(v, r.x)]
    desired = [v for v in drawn.values() if v.shape == r.x.shape and np.allclose(v, r.x_des)]
    assert real and desired
    err = [ax for ax in fig.axes if ax not in paths and ax.get_lines()]
    e_mm = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)
    assert any(np.allclose(ln.get_ydata(), e_mm) for ax in err for ln in ax.get_lines())


# -- titles, panel letters and events, as a reader sees them ----------------------------------

FIGURE_FUNCTIONS = {
    "Joint angles": figure_joints,
    "Cartesian tracking": figure_cartesian,
    "Joint torques": figure_torques,
    "Adapted parameters": figure_parameters,
    "Fault detector residuals": figure_residuals,
}
#: legend label → event kind
KIND_OF_LABEL = {st["label"]: kind for kind, st in EVENT_STYLES.items()}


def _with_false_alarm(r: SimResult, joint: int = 0, at: float = 0.7) -> SimResult:
    """``r`` with a false alarm on ``joint`` (0-based) at ``at`` [s], diagnosed 10 ms later,
    its events as the simulation makes them."""
    name = r.joint_names[joint]
    alarm = [
        Event(at, "detection", f"{name}: residual beyond threshold", joint=joint),
        Event(at + 0.01, "diagnosis", f"{name}: unknown", joint=joint),
    ]
    diag = {"joint": joint, "detected_at": at, "diagnosed_at": at + 0.01, "type": "unknown"}
    return dataclasses.replace(
        r,
        events=sorted([*r.events, *alarm], key=lambda e: e.t),
        diagnoses=[*r.diagnoses, {**diag, "parameter": 0.0}],
    )


def _strip(fig: Figure):
    """The events strip of ``fig`` (its y label is "events"), or None."""
    strips = [ax for ax in fig.axes if ax.get_ylabel() == "events"]
    assert len(strips) <= 1
    return strips[0] if strips else None


def _panels(fig: Figure) -> list:
    """The data panels of ``fig``: every axes but the events strip, top to bottom, left to
    right."""
    axes = [ax for ax in fig.axes if ax is not _strip(fig)]
    return sorted(axes, key=lambda ax: (-round(ax.get_position().y1, 3), ax.get_position().x0))


def _legend_texts(fig: Figure) -> list[str]:
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends)
    return [t.get_text() for lg in legends for t in lg.get_texts()]


def _legend_handles(fig: Figure) -> dict[str, object]:
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends)
    return {
        t.get_text(): h
        for lg in legends
        for t, h in zip(lg.get_texts(), lg.legend_handles, strict=True)
    }


def _event_kinds_in_legend(fig: Figure) -> list[str]:
    return [KIND_OF_LABEL[t] for t in _legend_texts(fig) if t in KIND_OF_LABEL]


def _dashes(line) -> object:
    """A line's dash pattern (the public ``get_linestyle`` says "--" for every dashed one)."""
    return getattr(line, "_unscaled_dash_pattern", line.get_linestyle())


def _dashes_of(kind: str) -> object:
    from matplotlib.lines import Line2D

    return _dashes(Line2D([], [], linestyle=EVENT_STYLES[kind]["linestyle"]))


def _vlines(ax) -> dict[float, list]:
    """Vertical lines of ``ax`` (axvline: x data [t, t]) by their time, rounded to 1e-9."""
    out: dict[float, list] = {}
    for ln in ax.get_lines():
        x = np.atleast_1d(ln.get_xdata())
        if len(x) == 2 and x[0] == x[1] and tuple(ln.get_ydata()) == (0, 1):
            out.setdefault(round(float(x[0]), 9), []).append(ln)
    return out


@pytest.mark.parametrize("n", [3, 2])
def test_titles_say_what_each_figure_shows_and_the_panels_are_lettered(n: int) -> None:
    r = _with_false_alarm(_diagnosed(synthetic_result(n=n)))
    for what, figure in FIGURE_FUNCTIONS.items():
        fig = figure(r)
        title = fig.get_suptitle()
        assert title.startswith(f"{what} — synthetic"), title
        assert ".png" not in title and "plot_" not in title
        panels = _panels(fig)
        letters = [ax.get_title(loc="left") for ax in panels]
        if len(panels) == 1:  # a figure of one panel has no letter
            assert letters == [""], what
        else:
            assert letters == [f"({c})" for c in "abcdefg"[: len(panels)]], (what, letters)
            for ax, letter in zip(panels, letters, strict=True):
                (text,) = [t for t in ax.findobj(Text) if t.get_text() == letter]
                assert text.get_fontweight() == "bold" and text.get_ha() == "left"
                assert text.get_position()[0] == 0.0  # at the axes' left edge, above it
        if what in ("Joint angles", "Joint torques", "Fault detector residuals"):
            # (a) is the first joint, (b) the second, ...: the letters follow the panels' order
            assert [ax.get_title().split()[0] for ax in panels] == list(r.joint_names)
        for ax in panels:  # every axis label has its unit in brackets
            assert "[" in ax.get_ylabel() and ax.get_ylabel().endswith("]"), (what, ax.get_ylabel())
        assert panels[-1].get_xlabel() in ("t [s]", "x [m]"), what
        strip = _strip(fig)
        assert strip is not None and strip.get_title(loc="left") == ""  # not a panel


def test_the_events_strip_tells_events_a_few_ms_apart_from_each_other() -> None:
    """The lock's fault, detection (+5 ms), diagnosis and reconfiguration (+15 ms) are 15 ms
    apart on a 1 s axis: on the strip each kind has its own row, the first of each labelled
    with its delay, and the false alarm its own row and label."""
    r = _with_false_alarm(_diagnosed(synthetic_result()))
    strip = _strip(figure_joints(r))
    rows = {}
    for ln in strip.get_lines():
        if ln.get_marker() not in (None, "None", ""):
            ys = set(np.atleast_1d(ln.get_ydata()).tolist())
            assert len(ys) == 1
            rows[ln.get_marker()] = ys.pop()
    kinds = ["fault", "detection", "diagnosis", "reconfiguration", "false_alarm"]
    assert set(rows) == {EVENT_STYLES[k]["marker"] for k in kinds}
    heights = [rows[EVENT_STYLES[k]["marker"]] for k in kinds]
    assert heights == sorted(heights, reverse=True) and len(set(heights)) == len(kinds)
    texts = [t.get_text() for t in strip.texts]
    assert texts == [
        "fault: joint2 lock @ 0.300 s",
        "detected +5 ms",
        "diagnosed lock +15 ms",
        "reconfigured (joint2) +15 ms",
        "false alarm: joint1 detected @ 0.700 s, diagnosed unknown +10 ms",
    ]


@pytest.mark.parametrize("figure", list(FIGURE_FUNCTIONS.values()), ids=list(FIGURE_FUNCTIONS))
def test_each_event_kind_has_its_own_style_and_legend_entry(figure) -> None:
    """The legend lists the event kinds the run has, and only those, each with its own
    (colour, line style, marker); a false alarm is not drawn like a detection, in the legend
    or on the axes."""
    r = _with_false_alarm(_diagnosed(synthetic_result()))
    fig = figure(r)
    kinds = _event_kinds_in_legend(fig)
    assert kinds == ["fault", "detection", "diagnosis", "reconfiguration", "false_alarm"]
    handles = _legend_handles(fig)
    styles = {
        k: (h.get_color(), h.get_linestyle(), h.get_marker(), h.get_markerfacecolor())
        for k, h in ((KIND_OF_LABEL[t], h) for t, h in handles.items() if t in KIND_OF_LABEL)
    }
    assert len({s[0] for s in styles.values()}) == len(styles)  # colours
    assert len({s[2] for s in styles.values()}) == len(styles)  # markers
    assert styles["false_alarm"][:3] != styles["detection"][:3]
    assert styles["false_alarm"][3] == "white"  # hollow
    # on the time panels, the line at each event has its kind's colour: the false alarm's
    # (0.7 s, a detection event) is the false alarm's, the lock's detection (0.305 s) a
    # detection's
    time_panels = [ax for ax in _panels(fig) if ax.get_xlabel() == "t [s]" or _vlines(ax)]
    assert time_panels
    for ax in time_panels:
        lines = _vlines(ax)
        for t, kind in ((0.3, "fault"), (0.305, "detection"), (0.7, "false_alarm")):
            assert [ln.get_color() for ln in lines[t]] == [EVENT_STYLES[kind]["color"]], t
            assert [_dashes(ln) for ln in lines[t]] == [_dashes_of(kind)], t
        assert {ln.get_color() for ln in lines[0.315]} == {
            EVENT_STYLES["diagnosis"]["color"],
            EVENT_STYLES["reconfiguration"]["color"],
        }


def test_the_legend_lists_only_the_kinds_a_run_has() -> None:
    nominal = synthetic_result()
    only_fault = dataclasses.replace(
        nominal,
        events=sorted(
            [*nominal.events, Event(0.4, "fault", "joint2 locked", 1)], key=lambda e: e.t
        ),
        faults=[{"joint": 1, "type": "lock", "time": 0.4, "value": 0.0}],
    )
    for figure in FIGURE_FUNCTIONS.values():
        fig = figure(nominal)
        assert _event_kinds_in_legend(fig) == []
        assert _strip(fig) is None  # no events: no strip, the figure is its panels
        assert not any(_vlines(ax) for ax in fig.axes)
        assert _event_kinds_in_legend(figure(only_fault)) == ["fault"]


def test_false_alarms_are_the_metrics_false_alarms() -> None:
    """A detection on the joint that locks later (before its fault) is a false alarm, as
    ftcontrol.metrics.fault_metrics counts it; the lock's own detection is not."""
    r = _with_false_alarm(_diagnosed(synthetic_result()), joint=1, at=0.2)  # joint 2 locks at 0.3
    verdicts = {
        (d["joint"], d["detected_at"]): d["false_alarm"] for d in fault_metrics(r)["diagnoses"]
    }
    assert verdicts == {(1, 0.2): True, (1, 0.305): False}
    marks = {(m.joint, round(m.t, 9)): m.kind for m in event_marks(r) if m.event == "detection"}
    assert marks == {(1, 0.2): "false_alarm", (1, 0.305): "detection"}
    # without a diagnosis to go by (a hand-made result), the same rule: no fault by then
    bare = dataclasses.replace(r, diagnoses=[])
    marks = {(m.joint, round(m.t, 9)): m.kind for m in event_marks(bare) if m.event == "detection"}
    assert marks == {(1, 0.2): "false_alarm", (1, 0.305): "detection"}
    title = _panels(figure_residuals(r))[1].get_title()
    assert "unknown @ 0.21 s (FALSE ALARM)" in title and "lock @ 0.315 s" in title
    # detected 5 ms before the fault of its joint, diagnosed 5 ms after it: a false alarm
    # (the metrics go by the detection), its diagnosis too, though the fault came by then
    early = _with_false_alarm(dataclasses.replace(_diagnosed(synthetic_result()), diagnoses=[]),
                              joint=1, at=0.295)  # fmt: skip
    assert [d["false_alarm"] for d in fault_metrics(early)["diagnoses"]] == [True]
    kinds = [(m.event, m.kind) for m in event_marks(early) if m.joint == 1 and m.t < 0.31]
    assert ("detection", "false_alarm") in kinds and ("diagnosis", "false_alarm") in kinds


def test_no_figure_of_a_fault_free_run_says_no_data() -> None:
    for figure in FIGURE_FUNCTIONS.values():
        fig = figure(synthetic_result())
        assert not [t for t in fig.findobj(Text) if "no data" in t.get_text().lower()]
