"""Comparing runs: ``write_comparison`` on synthetic results, ``ftcontrol compare`` on real runs."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.text import Text

from ftcontrol import cli as ftcli
from ftcontrol.metrics import compute_metrics
from ftcontrol.result import TIME_SERIES_FIELDS, Event, SimResult, synthetic_result
from ftcontrol.writers.compare import (
    COMPARE_FILES,
    _distinct_references,
    _is_false_alarm,
    _use_log,
    comparison_rows,
    comparison_table,
    figure_compare_cartesian,
    figure_compare_error,
    figure_compare_joints,
    figure_compare_torques,
    write_comparison,
)
from ftcontrol.writers.plots import EVENT_STYLES
from tests.conftest import PNG_SIGNATURE, cli, with_lock

ROOT = Path(__file__).parents[1]
SCENARIO = ROOT / "scenarios" / "planar_2dof_nominal.toml"
FAULT_T = 0.4


def faulty_result(n: int = 3) -> SimResult:
    """The synthetic result with joint 2 (0-based 1) locking at ``FAULT_T``, detected,
    diagnosed and reconfigured: q_ref differs from q_des from the reconfiguration on, and the
    arm drifts off the path after the fault."""
    r = with_lock(synthetic_result(n=n), 1, FAULT_T)
    x = r.x.copy()
    x[r.t >= FAULT_T] += 0.05 * (r.t[r.t >= FAULT_T, None] - FAULT_T)
    alarm = Event(0.7, "detection", "joint1: residual beyond threshold (false alarm)", joint=0)
    return dataclasses.replace(
        r,
        scenario={**r.scenario, "name": "synthetic_fault", "reconfiguration": {"enabled": True}},
        x=x,
        events=sorted([*r.events, alarm], key=lambda e: e.t),
        diagnoses=[
            *r.diagnoses,
            {  # a false alarm: no fault on joint 1 (0-based 0)
                "joint": 0,
                "detected_at": 0.7,
                "diagnosed_at": 0.71,
                "type": "unknown",
                "parameter": 0.0,
            },
        ],
    )


def _assert_outputs(paths: list[Path], out: Path) -> None:
    assert [p.name for p in paths] == list(COMPARE_FILES)
    for p in paths:
        assert p.parent == out and p.is_file(), p
        if p.suffix == ".png":
            data = p.read_bytes()
            assert data[:8] == PNG_SIGNATURE, p  # what they draw: test_the_figures_draw_*


# --- write_comparison ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [3, 2])
def test_write_comparison_writes_five_files(tmp_path: Path, n: int) -> None:
    results = [synthetic_result(n=n), faulty_result(n=n)]
    out = tmp_path / "cmp"
    paths = write_comparison(results, ["plain", "faulty"], out)
    _assert_outputs(paths, out)
    table = (out / "comparison.md").read_text()
    header = next(line for line in table.splitlines() if line.startswith("| metric"))
    assert header == "| metric | plain | faulty |"
    for row in (
        "| controller |",
        "| Cartesian RMS error [mm] |",
        "| Cartesian max error [mm] |",
        "| fault injected | none | joint2 lock @ 0.4 s |",
        "| detection delay [ms] | — | joint2 5 |",
        "| post-fault Cartesian RMS error [mm] |",
        "| reconfiguration | none | @ 0.415 s, around joint2 |",
    ):
        assert row in table, row
    assert "joint1 unknown @ 0.71 s" in table  # the false alarm


def _curves(ax: Any) -> list[np.ndarray]:
    """The (k, 2) data of every line in ``ax``."""
    return [np.column_stack([ln.get_xdata(), ln.get_ydata()]) for ln in ax.get_lines()]


def _drawn(ax: Any, x: np.ndarray, y: np.ndarray) -> int:
    """How many lines of ``ax`` draw exactly the points (x, y) (NaN where not drawn)."""
    want = np.column_stack([x, y]).astype(float)
    return sum(c.shape == want.shape and np.allclose(c, want, equal_nan=True) for c in _curves(ax))


def test_the_figures_draw_every_runs_data() -> None:
    """Each comparison figure draws each run's own signal, not another run's or the desired
    one; expected values from the result's arrays (the error from its definition)."""
    ok, bad = synthetic_result(), faulty_result()
    # every signal differs between the runs and from the desired one, so a swap would show
    ok = dataclasses.replace(ok, q=ok.q + 0.01, tau_applied=0.9 * ok.tau_applied)
    bad = dataclasses.replace(
        bad, q=bad.q - 0.02 * bad.t[:, None], tau_applied=bad.tau_applied + 0.3
    )
    assert not np.allclose(ok.x, bad.x)
    runs, labels = [ok, bad], ["ok", "bad"]

    path_ax = figure_compare_cartesian(runs, labels).axes[0]
    for r in runs:
        assert _drawn(path_ax, r.x[:, 0], r.x[:, 1]) >= 1 or (
            # drawn in two pieces, faint before the fault and strong after it
            sum(_drawn(path_ax, r.x[m, 0], r.x[m, 1]) for m in (r.t <= FAULT_T, r.t >= FAULT_T))
            == 2
        )
    assert _drawn(path_ax, ok.x_des[:, 0], ok.x_des[:, 1]) == 1  # the shared desired path, once

    err_fig = figure_compare_error(runs, labels, error_scale="linear")
    (err_ax,) = [a for a in err_fig.axes if a.get_ylabel().startswith("Cartesian error")]
    for r in runs:
        e_mm = 1e3 * np.sqrt(((r.x - r.x_des) ** 2).sum(axis=1))
        assert _drawn(err_ax, r.t, e_mm) == 1

    joint_axes = [a for a in figure_compare_joints(runs, labels).axes if a.get_lines()]
    torque_axes = [a for a in figure_compare_torques(runs, labels).axes if a.get_lines()]
    assert len(joint_axes) == len(torque_axes) == ok.n
    for i in range(ok.n):
        assert _drawn(joint_axes[i], ok.t, ok.q_des[:, i]) == 1
        for r in runs:
            assert _drawn(joint_axes[i], r.t, r.q[:, i]) == 1
            assert _drawn(torque_axes[i], r.t, r.tau_applied[:, i]) == 1
        levels = {
            float(y)
            for ln in torque_axes[i].get_lines()
            if len(set(np.atleast_1d(ln.get_ydata()).tolist())) == 1
            for y in np.atleast_1d(ln.get_ydata())[:1]
        }
        lim = float(ok.tau_limit[i])
        if np.isfinite(lim):
            assert {lim, -lim} <= levels, (i, levels)


def test_one_run_and_an_incomplete_run(tmp_path: Path) -> None:
    _assert_outputs(
        write_comparison([faulty_result()], ["only"], tmp_path / "one"), tmp_path / "one"
    )
    stopped = dataclasses.replace(faulty_result(), complete=False, message="diverged")
    paths = write_comparison([synthetic_result(), stopped], ["a", "b"], tmp_path / "two")
    _assert_outputs(paths, tmp_path / "two")
    assert "| complete | yes | no |" in (tmp_path / "two" / "comparison.md").read_text()


def test_false_alarms_are_told_from_detections() -> None:
    r = faulty_result()
    detections = r.events_of("detection")
    assert [_is_false_alarm(r, e) for e in detections] == [False, True]
    assert _is_false_alarm(synthetic_result(), detections[0])  # no fault at all


def test_a_run_that_stopped_early_shares_the_reference() -> None:
    full = faulty_result()
    stopped = dataclasses.replace(
        full, **{k: getattr(full, k)[:450] for k in TIME_SERIES_FIELDS}, complete=False
    )
    # drawn once, from the run that has it whole
    assert _distinct_references([stopped, full], "x_des") == [1]
    assert _distinct_references([full, stopped], "q_des") == [0]
    other = dataclasses.replace(full, x_des=full.x_des + 0.01)
    assert _distinct_references([full, other, stopped], "x_des") == [0, 1]


@pytest.mark.parametrize("scale", ["linear", "log", "auto"])
def test_error_scales(tmp_path: Path, scale: str) -> None:
    paths = write_comparison(
        [synthetic_result(), faulty_result()], ["a", "b"], tmp_path, error_scale=scale
    )
    _assert_outputs(paths, tmp_path)


def test_auto_error_scale_is_log_when_one_run_lost_the_path() -> None:
    small = np.full(100, 0.5)
    assert not _use_log([small, 2.0 * small], "auto")
    assert _use_log([small, np.full(100, 200.0)], "auto")
    assert _use_log([small], "log") and not _use_log([small], "linear")


def test_rows_without_a_faults_section_in_the_metrics() -> None:
    r = faulty_result()
    metrics = compute_metrics(r)
    assert metrics.get("faults"), "this test expects compute_metrics to have a faults section"
    derived = comparison_rows(r, {k: v for k, v in metrics.items() if k != "faults"})
    from_metrics = comparison_rows(r, metrics)
    for row in (
        "fault injected",
        "detection delay [ms]",
        "diagnosis delay [ms]",
        "false alarms",
        "reconfiguration",
        "post-fault Cartesian RMS error [mm]",
        "post-fault Cartesian max error [mm]",
    ):
        assert derived[row] == from_metrics[row], row
    after = r.t >= FAULT_T
    err = 1e3 * np.linalg.norm(r.x[after] - r.x_des[after], axis=1)
    assert derived["post-fault Cartesian max error [mm]"] == f"{np.max(err):.4g}"
    assert derived["detection delay [ms]"] == "joint2 5"
    assert derived["diagnosis delay [ms]"] == "joint2 lock 15"
    assert derived["false alarms"].startswith("1 (joint1 unknown")


def test_table_keeps_rows_of_every_run_in_order() -> None:
    table = comparison_table([synthetic_result(), faulty_result()], ["a", "b"])
    rows = [line.split(" | ")[0].lstrip("| ") for line in table.splitlines()[2:]]
    assert rows.index("fault injected") < rows.index("detection delay [ms]")
    assert rows.index("detection delay [ms]") < rows.index("false alarms")
    assert rows[-1].startswith("time saturated")
    lines = table.splitlines()
    assert lines[1] == "|---|---|---|"
    assert all(line.count(" | ") == 2 for line in [lines[0], *lines[2:]])


def test_write_comparison_rejects_what_it_cannot_compare(tmp_path: Path) -> None:
    a, b = synthetic_result(n=3), synthetic_result(n=2)
    with pytest.raises(ValueError, match="no run"):
        write_comparison([], [], tmp_path)
    with pytest.raises(ValueError, match="1 labels for 2 runs"):
        write_comparison([a, a], ["x"], tmp_path)
    with pytest.raises(ValueError, match="distinct"):
        write_comparison([a, a], ["x", "x"], tmp_path)
    with pytest.raises(ValueError, match="one model"):
        write_comparison([a, b], ["x", "y"], tmp_path)
    with pytest.raises(ValueError, match="error_scale"):
        write_comparison([a], ["x"], tmp_path, error_scale="loglog")
    assert not any(tmp_path.iterdir())


def test_no_pyplot(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "from ftcontrol.result import synthetic_result\n"
        "from ftcontrol.writers.compare import write_comparison\n"
        "r = synthetic_result(duration=0.1)\n"
        f"write_comparison([r], ['r'], {str(tmp_path)!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


# --- ftcontrol compare --------------------------------------------------------------------------


def _scenario(tmp: Path, name: str, extra: str) -> Path:
    text = SCENARIO.read_text()
    assert "duration = 3.0" in text and 'name = "planar_2dof_nominal"' in text
    text = text.replace("duration = 3.0", "duration = 1.0")
    text = text.replace('name = "planar_2dof_nominal"', f'name = "{name}"')
    path = tmp / f"{name}.toml"
    path.write_text(text + extra)
    return path


LOCK = '\n[[faults]]\njoint = 2\ntype = "lock"\ntime = 0.4\n'


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two real 1 s runs of the planar arm with joint 2 locking at 0.4 s: fault-tolerant
    (reconfiguration on, the default) and classic (off)."""
    tmp = tmp_path_factory.mktemp("runs")
    scenarios = {
        "ft": _scenario(tmp, "planar_lock_ft", LOCK),
        "classic": _scenario(
            tmp, "planar_lock_classic", LOCK + "\n[reconfiguration]\nenabled = false\n"
        ),
    }
    out = {}
    for key, scenario in scenarios.items():
        res = cli("run", str(scenario), "--out", str(tmp / key), "--no-rerun")
        assert res.returncode == 0, res.stderr
        assert (tmp / key / "result.npz").is_file()
        out[key] = tmp / key
    return out


def test_cli_compare_two_real_runs(runs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    res = cli("compare", str(runs["ft"]), str(runs["classic"]), "--out", str(out))
    assert res.returncode == 0, res.stderr
    _assert_outputs([out / name for name in COMPARE_FILES], out)
    assert "| metric | ft | classic |" in res.stdout  # labels: the directory names
    for name in COMPARE_FILES:
        assert str(out / name) in res.stdout
    table = (out / "comparison.md").read_text()
    assert "| reconfiguration enabled | yes | no |" in table
    assert "| fault injected | joint2 lock @ 0.4 s | joint2 lock @ 0.4 s |" in table
    assert "| scenario | planar_lock_ft | planar_lock_classic |" in table


def test_cli_compare_labels_and_overwrite(runs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "comparison.md").write_text("old")
    (out / "notes.txt").write_text("mine")
    args = ["compare", str(runs["ft"]), str(runs["classic"]), "--out", str(out)]
    res = cli(*args, "--labels", "fault-tolerant, classic")
    assert res.returncode == 2 and "is not empty" in res.stderr and "--overwrite" in res.stderr
    assert (out / "comparison.md").read_text() == "old"
    # the user's comparison.md is not ftcontrol's: --overwrite keeps it and refuses
    res = cli(*args, "--labels", "fault-tolerant, classic", "--overwrite")
    assert res.returncode == 2 and "comparison.md" in res.stderr and "not ftcontrol" in res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["comparison.md", "notes.txt"]
    (out / "comparison.md").unlink()
    assert cli(*args, "--overwrite").returncode == 0  # nothing of ftcontrol's yet: none removed
    assert len(list(out.glob("compare_*.png"))) == 4
    res = cli(*args, "--labels", "fault-tolerant, classic", "--overwrite", "--format", "svg")
    assert res.returncode == 0, res.stderr
    assert "| metric | fault-tolerant | classic |" in (out / "comparison.md").read_text()
    assert (out / "notes.txt").read_text() == "mine"  # not one of the outputs: kept
    # the first comparison's figures went (ftcontrol's, another format), the new ones came
    assert not list(out.glob("*.png")) and len(list(out.glob("compare_*.svg"))) == 4


def test_cli_compare_bad_input_exits_2(
    runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # In process (ftcli.main, as the console script calls it): many cases, no interpreter start-up.
    ft, classic = str(runs["ft"]), str(runs["classic"])
    out = tmp_path / "cmp"
    empty = tmp_path / "empty_run"
    empty.mkdir()
    other = tmp_path / "other_model"
    other.mkdir()
    synthetic_result(n=3).save(other / "result.npz")  # joints joint1..joint3, not the planar 2
    cases = [
        ((ft, str(empty)), [str(empty), "no result.npz"]),
        ((ft, str(tmp_path / "nope")), [str(tmp_path / "nope"), "does not exist", "result.npz"]),
        ((ft, classic, "--labels", "a"), ["1 label ", "2 runs"]),
        ((ft, classic, "--labels", "a,b,c"), ["3 labels", "2 runs"]),
        ((ft, classic, "--labels", "a,a"), ["distinct"]),
        ((ft, str(other)), [str(other), "synthetic", "planar_2dof", "one model"]),
        ((ft, ft), ["distinct"]),
    ]
    for args, words in cases:
        assert ftcli.main(["compare", *args, "--out", str(out)]) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("ftcontrol compare: error: "), err
        for w in words:
            assert w in err, (args, w, err)
        assert not out.exists(), args
    with pytest.raises(SystemExit) as exc:  # argparse: at least one RUN_DIR
        ftcli.main(["compare", "--out", str(out)])
    assert exc.value.code == 2 and "RUN_DIR" in capsys.readouterr().err
    assert ftcli.main(["compare", ft, classic, "--out", ft, "--overwrite"]) == 2
    assert "is one of the runs compared" in capsys.readouterr().err
    assert (runs["ft"] / "result.npz").is_file()  # not deleted by --overwrite


def test_the_run_summary_names_detection_and_diagnosis_times() -> None:
    """``ftcontrol run``'s printed summary gives both instants, as the comparison table does."""
    from ftcontrol.cli import _summary

    r = faulty_result()
    text = _summary(r, compute_metrics(r))
    assert (
        "fault on joint2 at 0.400 s: detected after 5 ms, diagnosed lock (right) after 15 ms"
        in text
    )
    assert "FALSE ALARM on joint1: detected at 0.700 s, diagnosed unknown at 0.710 s" in text


def test_write_comparison_in_pdf(tmp_path: Path) -> None:
    paths = write_comparison(
        [synthetic_result(), faulty_result()], ["plain", "faulty"], tmp_path, fmt="pdf", dpi=80
    )
    figures = [p for p in paths if p.suffix != ".md"]
    assert [p.name for p in figures] == [
        "compare_cartesian.pdf", "compare_error.pdf", "compare_joints.pdf", "compare_torques.pdf"
    ]  # fmt: skip
    for p in figures:
        assert p.read_bytes().startswith(b"%PDF-")
    with pytest.raises(ValueError, match="'eps' is not one of png, pdf, svg"):
        write_comparison([synthetic_result()], ["a"], tmp_path / "x", fmt="eps")


# --- four runs, as a reader sees them ----------------------------------------------------------

COMPARE_FIGURES = {
    "End-effector paths": figure_compare_cartesian,
    "Cartesian error": figure_compare_error,
    "Joint angles": figure_compare_joints,
    "Applied joint torques": figure_compare_torques,
}


def four_runs() -> tuple[list[SimResult], list[str]]:
    """A fault-free run; the fault-tolerant lock of joint 2 with a false alarm; the classic
    one (no reconfiguration); joint 3 locking at 0.6 s, reconfigured, then a safe stop. Each
    run's motion a little off the others', so that no two lines have the same data."""
    nominal = synthetic_result()
    nominal = dataclasses.replace(
        nominal, scenario={**nominal.scenario, "reconfiguration": {"enabled": True}}
    )
    ft = faulty_result()
    classic = with_lock(synthetic_result(), 1, FAULT_T)
    classic = dataclasses.replace(
        classic,
        q_ref=classic.q_des,
        events=[e for e in classic.events if e.kind != "reconfiguration"],
        scenario={
            **classic.scenario,
            "name": "synthetic_classic",
            "reconfiguration": {"enabled": False},
        },
    )
    lock3 = with_lock(synthetic_result(), 2, 0.6)
    lock3 = dataclasses.replace(
        lock3,
        events=sorted([*lock3.events, Event(0.8, "safe_stop", "safe stop")], key=lambda e: e.t),
    )
    runs = []
    for k, r in enumerate([nominal, ft, classic, lock3]):
        runs.append(
            dataclasses.replace(
                r, x=r.x + 0.002 * k, q=r.q + 0.01 * k, tau_applied=r.tau_applied + 0.1 * k
            )
        )
    return runs, ["nominal", "ft", "classic", "lock3"]


def _legends(fig: Figure) -> list[Any]:
    return [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends)


def _entries(fig: Figure) -> list[tuple[str, Any]]:
    return [
        (t.get_text(), h)
        for lg in _legends(fig)
        for t, h in zip(lg.get_texts(), lg.legend_handles, strict=True)
    ]


def _dashes(line: Any) -> Any:
    """A line's dash pattern (the public ``get_linestyle`` says "--" for every dashed one)."""
    return getattr(line, "_unscaled_dash_pattern", line.get_linestyle())


def _is_piece_of(xy: np.ndarray, want: np.ndarray) -> bool:
    """``xy`` (N, 2) is a stretch of consecutive rows of ``want`` (T, 2)."""
    if len(xy) < 10 or xy.shape[1:] != want.shape[1:]:
        return False
    for a in np.flatnonzero(np.all(np.isclose(want, xy[0], rtol=0, atol=1e-12), axis=1)):
        if a + len(xy) <= len(want) and np.allclose(xy, want[a : a + len(xy)]):
            return True
    return False


def _series(r: SimResult) -> list[np.ndarray]:
    """What a comparison figure draws of run ``r``: its path, error, q and applied torque."""
    err = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)
    out = [r.x[:, :2], np.column_stack([r.t, err])]
    out += [np.column_stack([r.t, r.q[:, i]]) for i in range(r.n)]
    return out + [np.column_stack([r.t, r.tau_applied[:, i]]) for i in range(r.n)]


def _run_lines(fig: Figure, runs: list[SimResult]) -> list[list[Line2D]]:
    """Per run, every line of ``fig`` that draws that run's own data (whole, or the pieces
    before and after its fault, or the zoom's window)."""
    out: list[list[Line2D]] = [[] for _ in runs]
    series = [_series(r) for r in runs]
    for ax in fig.axes:
        for ln in ax.get_lines():
            xy = np.column_stack([ln.get_xdata(), ln.get_ydata()]).astype(float)
            for k in range(len(runs)):
                if any(_is_piece_of(xy, want) for want in series[k]):
                    out[k].append(ln)
    return out


@pytest.mark.parametrize("what", list(COMPARE_FIGURES))
def test_four_runs_one_legend_entry_each_in_a_style_of_its_own(what: str) -> None:
    """Each run: one legend entry (saying what the run was), one (colour, line style) pair
    that no other run has, the same in its legend entry; the first run widest and lowest, so
    that a run on the same path as another stays visible."""
    runs, labels = four_runs()
    fig = COMPARE_FIGURES[what](runs, labels)
    assert fig.get_suptitle().startswith(
        f"{what} — synthetic, synthetic_fault, synthetic_classic"
    ), fig.get_suptitle()
    entries = _entries(fig)
    mine = [(t, h) for t, h in entries if any(t.startswith(f"{lab} — ") for lab in labels)]
    assert [t.split(" — ")[0] for t, _ in mine] == labels, [t for t, _ in entries]
    assert [t.split(" — ", 1)[1] for t, _ in mine] == [
        "no fault",
        "joint2 lock @ 0.4 s, reconfigured, 1 false alarm",
        "joint2 lock @ 0.4 s, not reconfigured",
        "joint3 lock @ 0.6 s, reconfigured, then safe stop",
    ]
    kinds = [st["label"] for st in EVENT_STYLES.values()]
    others = {  # every other entry: none per run
        "End-effector paths": ["desired path", *kinds],
        "Cartesian error": kinds,
        "Joint angles": ["desired $q_d$", "desired after the fault (dotted, the run's colour)",
                         "fault"],
        "Applied joint torques": [r"$\pm\tau_{max}$", "fault"],
    }[what]  # fmt: skip
    assert sorted(t for t, _ in entries if (t, _) not in mine) == sorted(others)
    if what == "End-effector paths":
        (runs_legend,) = [lg for lg in _legends(fig) if lg.get_title().get_text() == "runs"]
        texts = [t.get_text() for t in runs_legend.get_texts()]
        assert texts == ["desired path", *(t for t, _ in mine)]  # 14 entries before: now 5
    lines = _run_lines(fig, runs)
    styles = []
    for k, (ls, (_, handle)) in enumerate(zip(lines, mine, strict=True)):
        assert ls, labels[k]
        assert len({(ln.get_color(), _dashes(ln)) for ln in ls}) == 1, labels[k]
        color, dashes = ls[0].get_color(), _dashes(ls[0])
        assert (handle.get_color(), _dashes(handle)) == (color, dashes), labels[k]
        styles.append((color, dashes, ls[0].get_linewidth(), ls[0].get_zorder()))
    assert len({c for c, *_ in styles}) == len({d for _, d, *_ in styles}) == 4
    widths, zorders = [w for *_, w, _ in styles], [z for *_, z in styles]
    assert widths == sorted(widths, reverse=True) and len(set(widths)) == 4
    assert zorders == sorted(zorders) and len(set(zorders)) == 4


def test_events_of_four_runs_each_kind_its_own_marker() -> None:
    """On the paths each run's events have their kind's marker, a false alarm hollow and not
    a detection's; the error figure's strip has a row per run with events, each row's text
    its delays; the legend lists the kinds there are."""
    runs, labels = four_runs()
    ft = runs[1]
    fig = figure_compare_cartesian(runs, labels)
    path_ax = fig.axes[0]
    marks = {}
    for ln in path_ax.get_lines():
        if ln.get_linestyle() == "None" and len(np.atleast_1d(ln.get_xdata())):
            for x, y in zip(
                np.atleast_1d(ln.get_xdata()), np.atleast_1d(ln.get_ydata()), strict=True
            ):
                marks[(round(float(x), 9), round(float(y), 9))] = (
                    ln.get_marker(),
                    ln.get_markerfacecolor(),
                )
    at = {t: int(np.searchsorted(ft.t, t - 1e-12)) for t in (0.4, 0.405, 0.7)}
    xy = {t: (round(float(ft.x[i, 0]), 9), round(float(ft.x[i, 1]), 9)) for t, i in at.items()}
    assert marks[xy[0.4]][0] == EVENT_STYLES["fault"]["marker"]
    assert marks[xy[0.405]][0] == EVENT_STYLES["detection"]["marker"]
    assert marks[xy[0.7]] == (EVENT_STYLES["false_alarm"]["marker"], "white")
    assert marks[xy[0.7]][0] != EVENT_STYLES["detection"]["marker"]
    kinds = {t for t, _ in _entries(fig)} & {st["label"] for st in EVENT_STYLES.values()}
    assert kinds == {st["label"] for st in EVENT_STYLES.values()}  # all six are there

    err = figure_compare_error(runs, labels, error_scale="linear")
    (strip,) = [a for a in err.axes if not a.get_ylabel()]
    rows = [t.get_text() for t in strip.get_yticklabels()]
    assert rows == ["lock3", "classic", "ft"]  # bottom to top: the nominal run has no events
    texts = [t.get_text() for t in strip.texts]
    assert texts == [
        "joint2 lock @ 0.4 s: detected +5 ms, diagnosed +15 ms, reconfigured +15 ms; "
        "false alarm: joint1 @ 0.7 s",
        "joint2 lock @ 0.4 s: detected +5 ms, diagnosed +15 ms",
        "joint3 lock @ 0.6 s: detected +5 ms, diagnosed +15 ms, reconfigured +15 ms, "
        "safe stop +200 ms",
    ]
    legend = {t for t, _ in _entries(err)}
    assert {st["label"] for st in EVENT_STYLES.values()} <= legend


def test_a_fault_free_comparison_has_no_events_and_claims_no_mode() -> None:
    runs, _ = four_runs()
    nominal = runs[0]
    for figure in COMPARE_FIGURES.values():
        fig = figure([nominal, synthetic_result()], ["nominal", "again"])
        assert not [t for t in fig.findobj(Text) if "no data" in t.get_text().lower()]
        texts = [t for t, _ in _entries(fig)]
        assert "nominal — no fault" in texts
        assert not {st["label"] for st in EVENT_STYLES.values()} & set(texts)
        assert not any("reconfigured" in t or "fault-tolerant" in t for t in texts)
    assert len(figure_compare_error([nominal], ["nominal"]).axes) == 1  # no events: no strip
    rows = comparison_rows(nominal)
    assert rows["reconfiguration enabled"] == "yes (not used: no fault)"
    assert comparison_rows(runs[1])["reconfiguration enabled"] == "yes"


def test_log_error_axis_labels_ticks_as_plain_numbers() -> None:
    runs, labels = four_runs()
    fig = figure_compare_error(runs, labels, error_scale="log")
    fig.canvas.draw()
    (ax,) = [a for a in fig.axes if a.get_ylabel().startswith("Cartesian error")]
    assert ax.get_yscale() == "log"
    shown = [t.get_text() for t in ax.yaxis.get_ticklabels(which="both") if t.get_text()]
    assert len(shown) >= 3
    for text in shown:
        assert "10^" not in text and "times" not in text and "×" not in text, text
        float(text)  # a plain number: 0.1, 1, 10, 4


# --- which blocks ran ---------------------------------------------------------------------------

PYTHON_PD = "examples.controllers:PythonPD"


@pytest.fixture(scope="module")
def pd_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real 0.6 s run of the planar arm under a plug-in controller (examples/controllers.py:
    PythonPD, plain Python: nothing to compile), joint 2 locking at 0.4 s: its directory."""
    tmp = tmp_path_factory.mktemp("pd")
    text = (
        _scenario(tmp, "planar_lock_pd", LOCK)
        .read_text()
        .replace("duration = 1.0", "duration = 0.6")
    )
    head, rest = text.split("[controller]\n")
    _, tail = rest.split("[sensors]\n")  # the adaptive law's table, replaced whole
    controller = f'[controller]\nkind = "{PYTHON_PD}"\nkp = [400.0, 150.0]\nkd = [40.0, 12.0]\n\n'
    path = tmp / "pd.toml"
    path.write_text(head + controller + "[sensors]\n" + tail)
    res = cli("run", str(path), "--out", str(tmp / "pd"), "--no-rerun", "--no-figures")
    assert res.returncode == 0, res.stderr
    return tmp / "pd"


def _md_row(table: str, label: str) -> list[str]:
    """The cells of the row ``label`` of a Markdown table, after its label."""
    (line,) = [ln for ln in table.splitlines() if ln.startswith(f"| {label} |")]
    return [c.strip() for c in line.strip("|").split("|")][1:]


def test_cli_compare_names_the_blocks_and_their_parameters(
    runs: dict[str, Path], pd_run: Path, tmp_path: Path
) -> None:
    """Catches a comparison that does not say what ran: its table names each run's controller,
    detector and supervisor (a plug-in by its import path, not the scenario's bundled kind)
    and their parameters as they ran: the plug-in's gains from its scenario file, the adaptive
    law's from planar_2dof_nominal.toml, the classic run's supervisor switched off (by its old
    [reconfiguration] table), the detector's defaults no scenario file sets."""
    out = tmp_path / "cmp"
    res = cli("compare", str(runs["ft"]), str(runs["classic"]), str(pd_run), "--out", str(out))
    assert res.returncode == 0, res.stderr
    table = (out / "comparison.md").read_text()
    assert f"| controller | adaptive | adaptive | {PYTHON_PD} |" in res.stdout  # printed too
    assert _md_row(table, "controller") == ["adaptive", "adaptive", PYTHON_PD]
    assert _md_row(table, "detector") == ["momentum"] * 3
    assert _md_row(table, "supervisor") == ["reconfigure"] * 3
    ft, classic, pd = _md_row(table, "controller parameters")
    assert pd == "kp = [400, 150]; kd = [40, 12]"
    assert "lambda = [20, 20]" in ft and "kv = [25, 5]" in ft and ft == classic
    enabled = [s.split(";")[0] for s in _md_row(table, "supervisor parameters")]
    assert enabled == ["enabled = true", "enabled = false", "enabled = true"]
    detectors = _md_row(table, "detector parameters")
    assert all("observer_gain = 50" in d for d in detectors), detectors
    rows = [ln.split(" | ")[0].lstrip("| ") for ln in table.splitlines() if ln.startswith("| ")]
    k = rows.index("scenario")
    assert rows[k + 1 : k + 8] == [  # after the scenario, before the metrics
        "controller",
        "controller parameters",
        "detector",
        "detector parameters",
        "supervisor",
        "supervisor parameters",
        "reconfiguration enabled",
    ]
