"""Analysing a campaign: ``write_analysis`` and ``ftcontrol analyze`` on real campaign tables."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import PathCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.text import Text

import ftcontrol
from ftcontrol.campaign import BLOCKS_KEY, load_campaign, run_campaign
from ftcontrol.reach import REACHABLE_MARGIN, reach_margin
from ftcontrol.writers.analysis import (
    ANALYSIS_FILES,
    CampaignResults,
    _geometry,
    figure_distributions,
    figure_fault_tolerance_map,
    figure_lock_angle_map,
    load_results,
    path_reach_fraction,
    summary_table,
    workspace_reach_fraction,
    write_analysis,
)
from tests.conftest import PNG_SIGNATURE, campaign_files, cli

NO_FAULT = """
[grid]
controller = ["classic", "fault_tolerant"]
"""


def _campaign(tmp: Path, body: str, name: str) -> Path:
    """Run a campaign of 1 s SCARA runs in ``tmp``; its output directory."""
    c = load_campaign(campaign_files(tmp, body, name))
    report = run_campaign(c, tmp / "out", jobs=2)
    assert report.failed == 0
    return tmp / "out"


@pytest.fixture(scope="module")
def locks(tiny_locks: Path) -> Path:
    """A real 6-run campaign: each joint locks at 0.5 s, classic and fault-tolerant."""
    return tiny_locks / "out"


def _table_rows(summary: str) -> list[list[str]]:
    """The data rows of the Markdown table in ``summary``, as cells."""
    lines = [ln for ln in summary.splitlines() if ln.startswith("|")]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]


def _analyze(*args: str) -> subprocess.CompletedProcess[str]:
    return cli("analyze", *args)


def test_the_four_files_of_a_lock_campaign(locks: Path) -> None:
    written = write_analysis(locks)
    out = locks / "analysis"
    assert written == [out / name for name in ANALYSIS_FILES]
    for path in written[:3]:
        assert path.read_bytes()[:8] == PNG_SIGNATURE  # what they draw: the next test
    summary = written[3].read_text()
    assert "# Campaign tiny" in summary
    assert "signature: `" in summary and "6 in the table" in summary
    rows = _table_rows(summary)
    # one row per (fault type, controller), no redundancy column: the axis is not used
    assert [r[:3] for r in rows] == [["lock", "classic", "3"], ["lock", "fault_tolerant", "3"]]
    for r in rows:
        assert r[3] == "0"  # failed
        assert r[4] == "100" and r[5] == "100"  # detected, diagnosis correct [%]
    head = summary.splitlines()[[ln.startswith("|") for ln in summary.splitlines()].index(True)]
    rms = head.strip("|").split("|").index(" median post-fault RMS [mm] ")
    classic, ft = (float(r[rms]) for r in rows)
    assert ft * 5 < classic  # the fault-tolerant controller follows the path again
    assert "Maps" not in summary  # nothing skipped


def _points(ax: Any) -> list[tuple[float, float]]:
    """Every scattered point of ``ax``, sorted, rounded to 1e-9."""
    pts = [
        (round(float(x), 9), round(float(y), 9))
        for c in ax.collections
        if isinstance(c, PathCollection)
        for x, y in np.asarray(c.get_offsets())
    ]
    return sorted(pts)


def test_the_figures_draw_the_rows_of_the_table(locks: Path) -> None:
    """Each figure scatters the campaign's own rows, read here from results.parquet with
    pyarrow (not through the analysis module): where each joint locked, at what angle and
    time, and the detection delays."""
    rows = pq.read_table(locks / "results.parquet").to_pylist()
    cr = load_results(locks)
    geo = _geometry(cr)
    assert not isinstance(geo, str), geo

    fmap = [a for a in figure_fault_tolerance_map(cr, geo).axes if a.get_label() != "<colorbar>"]
    amap = figure_lock_angle_map(cr, geo).axes
    for j in (1, 2, 3):
        mine = [r for r in rows if r["in.fault_joint"] == j]
        ft = [r for r in mine if r["in.controller"] == "fault_tolerant"]
        assert len(mine) == 2 and len(ft) == 1
        # the map shows the fault-tolerant run, at the tool position when the joint locked
        want = [(round(r["fault_x_m"], 9), round(r["fault_y_m"], 9)) for r in ft]
        assert _points(fmap[j - 1]) == want, j
        # the angle map: both runs, at (lock angle, fault time)
        want = sorted((round(r["fault_joint_angle_rad"], 9), 0.5) for r in mine)
        assert _points(amap[3 + (j - 1)]) == want, j

    dist = figure_distributions(cr).axes
    delays_ms = sorted(round(1e3 * r["detection_delay_s"], 9) for r in rows)
    assert sorted(y for _, y in _points(dist[0])) == delays_ms
    after = sorted(round(r["after_cartesian_rms_error_mm"], 9) for r in rows)
    assert sorted(y for _, y in _points(dist[2])) == after


def test_failed_rows_are_counted_and_skipped(locks: Path, tmp_path: Path) -> None:
    """A row as run_one writes it for a run that raised: inputs, status, error, no metrics."""
    camp = tmp_path / "camp"
    shutil.copytree(locks, camp, ignore=shutil.ignore_patterns("analysis"))
    table = pq.read_table(camp / "results.parquet")
    rows = table.to_pylist()
    failed = {k: None for k in table.column_names} | {
        "run_id": "f" * 12,
        "index": len(rows),
        "in.fault_type": "lock",
        "in.fault_time": 0.5,
        "in.fault_joint": 2,
        "in.controller": "fault_tolerant",
        "in.seed": 1,
        "status": "failed",
        "error": "RuntimeError: the solver gave up\nTraceback ...",
        "wall_time_s": 0.1,
    }
    pq.write_table(
        pa.Table.from_pylist([*rows, failed], schema=table.schema), camp / "results.parquet"
    )
    written = write_analysis(camp, tmp_path / "analysis")
    assert [p.name for p in written] == list(ANALYSIS_FILES)
    summary = written[-1].read_text()
    rows_md = _table_rows(summary)
    assert [r[:4] for r in rows_md] == [
        ["lock", "classic", "3", "0"],
        ["lock", "fault_tolerant", "4", "1"],
    ]
    assert rows_md[1][4] == "100"  # detection rate over the runs that ran
    assert "1 run(s) failed (no metrics)" in summary and "the solver gave up" in summary


def test_a_campaign_without_faults_skips_the_maps(locks: Path, tmp_path: Path) -> None:
    out = _campaign(tmp_path, NO_FAULT, "tiny_nominal")
    write_analysis(locks, tmp_path / "a")  # a lock campaign's analysis there before: its maps
    said: list[str] = []
    written = write_analysis(out, tmp_path / "a", say=said.append)
    assert [p.name for p in written] == ["distributions.png", "summary.md"]
    # the last analysis' maps would be read as this campaign's: removed, and said
    assert not (tmp_path / "a" / "fault_tolerance_map.png").exists()
    assert said == [
        "removed the last analysis' fault_tolerance_map.png, lock_angle_map.png "
        "(not written this time)"
    ]
    assert written[0].read_bytes()[:8] == PNG_SIGNATURE
    summary = written[1].read_text()
    assert "Maps (fault_tolerance_map.png, lock_angle_map.png) skipped: no fault axis" in summary
    rows = _table_rows(summary)
    assert [r[:4] for r in rows] == [
        ["none", "classic", "1", "0"],
        ["none", "fault_tolerant", "1", "0"],
    ]
    assert all(r[5] == "—" for r in rows)  # no fault: nothing to detect
    assert all(float(r[-2]) > 0 for r in rows)  # the whole run's RMS is there
    # the figure shows what fault-free runs have: their error and their drives' saturation
    fig = figure_distributions(load_results(out))
    assert _no_data_texts(fig) == []
    assert [ax.get_title() for ax in _panels(fig)] == [
        "Cartesian RMS error, whole run",
        "drive saturation (joint1)",
    ]


def test_the_maps_are_the_reach_margins() -> None:
    """The vectorised heat map and path curve agree with ftcontrol.reach.reach_margin."""
    arm = ftcontrol.load_arm("scara_3dof")
    l = np.asarray(arm.params.length, dtype=float)
    rng = np.random.default_rng(0)
    tol = REACHABLE_MARGIN[3]  # the same definition as the campaign's locked_arm_reach_fraction
    for joint in range(3):
        lo, hi = arm.model.jnt_range[joint]
        xs, ys, frac = workspace_reach_fraction(l, joint, (lo, hi), grid=21, angles=12)
        thetas = lo + (np.arange(12) + 0.5) * (hi - lo) / 12
        for _ in range(20):
            i, k = rng.integers(21, size=2)
            x, y = xs[k], ys[i]
            if np.hypot(x, y) > l.sum():
                assert np.isnan(frac[i, k])
                continue
            expect = np.mean([reach_margin(l, joint, th, x, y) >= tol for th in thetas])
            assert frac[i, k] == pytest.approx(expect)
        path = rng.uniform(-0.6, 0.6, (30, 2))
        got = path_reach_fraction(l, joint, thetas[:3], path)
        expect = [
            np.mean([reach_margin(l, joint, th, x, y) >= tol for x, y in path]) for th in thetas[:3]
        ]
        np.testing.assert_allclose(got, expect)


def test_cli_analyze_prints_the_table_and_the_files(locks: Path, tmp_path: Path) -> None:
    res = _analyze(str(locks), "--out", str(tmp_path / "a"))
    assert res.returncode == 0, res.stderr
    assert "tiny: 6 runs, signature" in res.stdout
    assert "| lock | classic | 3 | 0 |" in res.stdout
    for name in ANALYSIS_FILES:
        assert str(tmp_path / "a" / name) in res.stdout
        assert (tmp_path / "a" / name).is_file()


@pytest.mark.parametrize("missing", ["results.parquet", "campaign.json", "directory"])
def test_cli_analyze_without_a_campaign_exits_2(locks: Path, tmp_path: Path, missing: str) -> None:
    camp = tmp_path / "camp"
    if missing != "directory":
        camp.mkdir()
        for name in ("results.parquet", "campaign.json"):
            if name != missing:
                shutil.copy(locks / name, camp / name)
    res = _analyze(str(camp))
    assert res.returncode == 2
    assert f"ftcontrol analyze: error: {str(camp)!r}" in res.stderr
    what = "does not exist" if missing == "directory" else f"has no {missing}"
    assert what in res.stderr
    assert res.stdout == ""
    assert not (camp / "analysis").exists()


def _camp_copy(locks: Path, tmp_path: Path) -> Path:
    camp = tmp_path / "camp"
    shutil.copytree(locks, camp, ignore=shutil.ignore_patterns("analysis"))
    return camp


def _tree(folder: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


@pytest.mark.parametrize(
    ("name", "content", "says"),
    [
        ("campaign.json", b"{garbage", "not JSON"),
        ("campaign.json", b"[1]", "got a JSON list"),
        ("results.parquet", b"PAR1" + bytes(64), "cannot be read as a campaign's table"),
        ("results.parquet", None, "no column 'index', 'status' (its columns: x)"),
    ],
)
def test_a_campaign_file_that_is_no_campaigns_is_named(
    locks: Path, tmp_path: Path, name: str, content: bytes | None, says: str
) -> None:
    """Which file, and what is wrong with it: a campaign.json that is not JSON or not an
    object, a table that is not Parquet or not a campaign's (its missing columns); refused
    before anything is written (by the API and the CLI, exit status 2)."""
    camp = _camp_copy(locks, tmp_path)
    if content is None:
        pq.write_table(pa.table({"x": [1.0, 2.0]}), camp / name)
    else:
        (camp / name).write_bytes(content)
    before = _tree(camp)
    with pytest.raises(ftcontrol.ConfigError, match=re.escape(str(camp / name))) as err:
        write_analysis(camp)
    assert says in str(err.value)
    res = _analyze(str(camp))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert name in res.stderr and says in res.stderr
    assert _tree(camp) == before


def test_an_out_below_a_file_is_refused_before_any_work(locks: Path, tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ftcontrol.ConfigError, match=r"notes\.txt'?, a file, not a folder"):
        write_analysis(locks, tmp_path / "notes.txt" / "a")
    res = _analyze(str(locks), "--out", str(tmp_path / "notes.txt" / "a"))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "notes.txt" in res.stderr and res.stdout == ""
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_users_file_named_analysis_is_kept(locks: Path, tmp_path: Path) -> None:
    camp = _camp_copy(locks, tmp_path)
    (camp / "analysis").write_text("my notes")
    with pytest.raises(ftcontrol.ConfigError, match=r"analysis' is a file, not a folder.*--out"):
        write_analysis(camp)
    res = _analyze(str(camp))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert (camp / "analysis").read_text() == "my notes"


def test_the_analysis_records_what_it_writes_and_never_writes_over_a_users_file(
    locks: Path, tmp_path: Path
) -> None:
    """Its files go in the folder's manifest: a second analysis replaces them; a user's own
    file of one of its names (or one of its files the user changed) is refused, before any
    figure is drawn, and kept; a user's other files stay."""
    from ftcontrol.writers import manifest

    out = tmp_path / "a"
    written = write_analysis(locks, out)
    assert set(manifest.read(out)) == {p.name for p in written} == set(ANALYSIS_FILES)
    (out / "mine.txt").write_text("mine")
    write_analysis(locks, out)  # its own files: replaced
    (out / "summary.md").write_text("my own summary")  # changed since ftcontrol wrote it
    before = _tree(out)
    with pytest.raises(ftcontrol.ConfigError, match=r"summary\.md' is not ftcontrol's"):
        write_analysis(locks, out)
    assert _tree(out) == before
    other = tmp_path / "b"
    other.mkdir()
    (other / "distributions.svg").write_text("<svg>mine</svg>")  # never recorded
    with pytest.raises(ftcontrol.ConfigError, match=r"distributions\.svg' is not ftcontrol's"):
        write_analysis(locks, other, fmt="svg")
    assert (other / "distributions.svg").read_text() == "<svg>mine</svg>"
    assert sorted(p.name for p in other.iterdir()) == ["distributions.svg"]  # nothing drawn
    write_analysis(locks, other)  # png: no name of the user's in the way
    assert (other / "distributions.svg").read_text() == "<svg>mine</svg>"
    # another format replaces the last analysis' figures (its own: recorded), not the user's
    (out / "summary.md").unlink()  # the user's edit, moved away
    write_analysis(locks, out, fmt="pdf")
    assert not list(out.glob("*.png")) and len(list(out.glob("*.pdf"))) == 3
    assert (out / "mine.txt").read_text() == "mine"


def test_a_spatial_arms_lock_campaign_gets_a_lock_time_map(tmp_path: Path) -> None:
    """The 7-DOF arm with the pose task: joint 1 (tolerated: the arm waits while the pose is
    out of reach, then rejoins it) and joint 4 (the pose stays out of reach for good: a safe
    stop) locking at 0.6 s, fault-tolerant: the map shows each run at (lock time, joint), the
    safe stop as a cross; the planar reach maps are skipped with the reason."""
    scenarios = Path(__file__).parents[1] / "scenarios"
    (tmp_path / "base.toml").write_text(
        f'extends = "{(scenarios / "panda_nominal.toml").as_posix()}"\nduration = 1.6\n'
        '[reconfiguration]\nenabled = true\ntask = "pose"\n'
    )
    (tmp_path / "camp.toml").write_text(
        'name = "panda_tiny"\nbase = "base.toml"\nseed = 2\n[fixed]\nfault_type = "lock"\n'
        "[grid]\nfault_joint = [1, 4]\nfault_time = [0.6]\n"
    )
    report = run_campaign(load_campaign(tmp_path / "camp.toml"), tmp_path / "out", jobs=1)
    assert report.failed == 0
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    written = write_analysis(tmp_path / "out")
    assert [p.name for p in written] == [
        "fault_tolerance_map.png",
        "distributions.png",
        "summary.md",
    ]
    assert "lock_angle_map.png skipped" in written[-1].read_text()
    cr = load_results(tmp_path / "out")
    from ftcontrol.writers.analysis import figure_lock_time_map

    (ax,) = [a for a in figure_lock_time_map(cr, 7).axes if a.get_label() != "<colorbar>"]
    stopped = sorted((r["in.fault_time"], r["in.fault_joint"]) for r in rows if r["safe_stop_s"])
    kept = sorted((r["in.fault_time"], r["in.fault_joint"]) for r in rows if not r["safe_stop_s"])
    assert stopped and kept
    assert {j for _, j in stopped} == {4} and {j for _, j in kept} == {1}
    pts = sorted((round(x, 9), round(y)) for x, y in _points_raw(ax))
    assert pts == sorted([(round(t, 9), j) for t, j in stopped + kept])


def _points_raw(ax: Any) -> list[tuple[float, float]]:
    return [
        (float(x), float(y))
        for c in ax.collections
        if isinstance(c, PathCollection)
        for x, y in np.asarray(c.get_offsets())
    ]


def test_cli_analyze_writes_vector_figures_on_request(locks: Path, tmp_path: Path) -> None:
    """--format svg: the same files as SVG documents (the summary still Markdown)."""
    import xml.etree.ElementTree as ET

    res = _analyze(str(locks), "--out", str(tmp_path / "a"), "--format", "svg")
    assert res.returncode == 0, res.stderr
    for name in ANALYSIS_FILES:
        path = tmp_path / "a" / (name.replace(".png", ".svg"))
        assert path.is_file(), path
        if path.suffix == ".svg":
            assert ET.parse(path).getroot().tag.endswith("svg")
    assert not list((tmp_path / "a").glob("*.png"))


# --- what the figures show, as a reader sees them ----------------------------------------------


def _no_data_texts(fig: Figure) -> list[str]:
    return [t.get_text() for t in fig.findobj(Text) if "no data" in t.get_text().lower()]


def _panels(fig: Figure) -> list[Axes]:
    """The panels of ``fig`` (not its colour bars), top to bottom, left to right."""
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    return sorted(axes, key=lambda a: (-round(a.get_position().y1, 2), a.get_position().x0))


def _letters(fig: Figure) -> list[str]:
    return [a.get_title(loc="left") for a in _panels(fig)]


def price_like() -> CampaignResults:
    """The rows of ``campaigns/redundancy_price.toml`` (the nominal run on the paper's and on
    the lock-tolerant trajectory; no fault, no controller axis), as results.parquet holds them."""
    base = {"name": "scara_nominal", "controller": {"kind": "adaptive"}}
    meta = {
        "name": "redundancy_price",
        "runs": 2,
        "axes": {"grid": {"redundancy": ["paper", "fault_tolerant"]}},
        "base_scenario": base,
    }
    rows = []
    for k, (red, rms, sat) in enumerate((("paper", 4.0, 0.061), ("fault_tolerant", 5.64, 0.106))):
        rows.append(
            {
                "index": k,
                "in.redundancy": red,
                "status": "ok",
                "cartesian_rms_error_mm": rms,
                "saturated_fraction.joint1": sat,
                "saturated_fraction.joint2": 0.0,
                "saturated_fraction.joint3": 0.0,
                "false_alarms": 0,
                "detected": False,
                "detection_delay_s": None,
                "recovery_time_s": None,
                "after_cartesian_rms_error_mm": None,
                "locked_arm_reach_fraction": None,
                "fault_x_m": None,
            }
        )
    return CampaignResults(Path("redundancy_price"), meta, rows)


def test_a_fault_free_campaign_shows_its_measures_and_no_empty_panel() -> None:
    """redundancy_price: no fault, so no detection, recovery or reach panel (each said "no
    data" before: 3 of 4 panels), but the whole run's error and the drives' saturation; the
    runs are labelled by their controller (adaptive), not by a reconfiguration mode they never
    used."""
    cr = price_like()
    fig = figure_distributions(cr)
    assert _no_data_texts(fig) == []
    panels = _panels(fig)
    assert [a.get_title() for a in panels] == [
        "Cartesian RMS error, whole run",
        "drive saturation (joint1)",
    ]
    assert _letters(fig) == ["(a)", "(b)"]
    assert fig.get_suptitle().startswith("Outcome distributions — redundancy_price")
    assert [a.get_ylabel() for a in panels] == [
        "Cartesian RMS error, whole run [mm]",
        "time saturated [%]",
    ]
    ys = [sorted(round(float(y), 9) for _, y in _points(a)) for a in panels]
    assert ys == [[4.0, 5.64], [6.1, 10.6]]
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["adaptive controller"]
    rows = _table_rows(summary_table(cr))
    assert [r[:3] for r in rows] == [
        ["none", "adaptive", "paper"],
        ["none", "adaptive", "fault_tolerant"],
    ]


def test_the_controller_of_a_run_is_what_it_was_configured_to_do() -> None:
    cr = price_like()
    fault = {**cr.rows[0], "in.fault_type": "lock", "in.fault_joint": 2, "in.fault_time": 0.5}
    assert cr.controller(cr.rows[0]) == "adaptive"  # no fault: nothing to reconfigure around
    assert cr.controller(fault) == "fault_tolerant"  # reconfiguration on, the default
    off = CampaignResults(
        cr.directory,
        {**cr.meta, "base_scenario": {**cr.base, "reconfiguration": {"enabled": False}}},
        cr.rows,
    )
    assert off.controller(fault) == "classic"
    assert cr.controller({**cr.rows[0], "in.controller": "classic"}) == "classic"  # the axis


def test_a_campaign_whose_runs_all_failed_gets_no_distributions(tmp_path: Path) -> None:
    import json

    cr = price_like()
    rows = [
        {"index": r["index"], "in.redundancy": r["in.redundancy"], "status": "failed",
         "error": "RuntimeError: boom", "cartesian_rms_error_mm": None}
        for r in cr.rows
    ]  # fmt: skip
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "results.parquet")
    (tmp_path / "campaign.json").write_text(json.dumps(cr.meta))
    with pytest.raises(ValueError, match="no run of redundancy_price has metrics"):
        figure_distributions(load_results(tmp_path))
    written = write_analysis(tmp_path)
    assert [p.name for p in written] == ["summary.md"]
    assert "distributions.png skipped: no run has metrics" in written[0].read_text()


def _tick_texts(fig: Figure) -> list[str]:
    """Every tick label of every log axis of ``fig`` (colour bars included), drawn."""
    fig.canvas.draw()
    out = []
    for ax in fig.axes:
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == "log":
                out += [t.get_text() for t in axis.get_ticklabels(which="both") if t.get_text()]
    return out


def test_log_axes_label_ticks_as_plain_numbers(locks: Path) -> None:
    """The post-fault RMS axis and the error colour bar of the map: 2, 3, 4, 10, 20, not
    2×10⁰ (what matplotlib's log formatter writes on an axis of under two decades)."""
    cr = load_results(locks)
    geo = _geometry(cr)
    assert not isinstance(geo, str), geo
    texts = _tick_texts(figure_distributions(cr)) + _tick_texts(figure_fault_tolerance_map(cr, geo))
    minor = [t for t in texts if t not in ("0.1", "1", "10", "100", "1000")]
    assert minor, texts  # the colour bar spans under two decades: its minor ticks are labelled
    for text in texts:
        assert "10^" not in text and "times" not in text and "×" not in text, text
        float(text)


def test_the_analysis_figures_are_titled_and_lettered(locks: Path) -> None:
    cr = load_results(locks)
    geo = _geometry(cr)
    assert not isinstance(geo, str), geo
    fmap = figure_fault_tolerance_map(cr, geo)
    assert fmap.get_suptitle().startswith("Fault-tolerance map — tiny")
    assert _letters(fmap) == ["(a)", "(b)", "(c)"]
    amap = figure_lock_angle_map(cr, geo)
    assert amap.get_suptitle().startswith("Lock angles — tiny")
    assert _letters(amap) == ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)"]
    dist = figure_distributions(cr)
    assert dist.get_suptitle().startswith("Outcome distributions — tiny")
    assert _letters(dist) == ["(a)", "(b)", "(c)", "(d)"]
    for fig in (fmap, amap, dist):
        assert _no_data_texts(fig) == []
        for ax in fig.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert not label or re.search(r"\[[^\]]+\]", label), label  # [unit]


# --- plug-ins beside the bundled blocks: kind axes and [blocks] tables ---------------------------

SLIDING, STALL = "examples.controllers:SlidingMode", "examples.detectors:StallDetector"
#: Two controllers × two detectors, a plug-in of each with its parameters in a [blocks] table,
#: locks of joints 2 and 3 at 0.5 s: 8 runs, 2 per pair of kinds.
KINDS = f"""
[fixed]
fault_type = "lock"
fault_time = 0.5

[grid]
controller_kind = ["adaptive", "{SLIDING}"]
detector_kind = ["momentum", "{STALL}"]
fault_joint = [2, 3]

[blocks."{SLIDING}"]
lambda = 20.0
k = [8.0, 4.0, 0.5]
kv = [50.0, 25.0, 4.0]

[blocks."{STALL}"]
confirm = 8
"""
#: The pairs of kinds, in the order of the campaign's grid.
PAIRS = [(c, d) for c in ("adaptive", SLIDING) for d in ("momentum", STALL)]


@pytest.fixture(scope="module")
def kinds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:data:`KINDS` run for real (1 s SCARA runs): its output directory."""
    return _campaign(tmp_path_factory.mktemp("kinds"), KINDS, "kinds")


def _pair(row: dict[str, Any]) -> tuple[str, str]:
    return row["in.controller_kind"], row["in.detector_kind"]


def test_a_campaign_of_kinds_has_a_summary_row_per_pair_of_kinds(kinds: Path) -> None:
    """Catches kind axes pooled into one row (the 24 runs of examples/detectors_vs_bundled.toml
    were one row) or grouped by one of them alone, and rows that name a pair but hold another's
    runs: a row per (controller kind, detector kind) in the grid's order, its run count and
    median post-fault error those of its pair's rows in results.parquet (read here with
    pyarrow); the fault joint (the sample the medians are over) adds no row."""
    rows = pq.read_table(kinds / "results.parquet").to_pylist()
    counts = Counter(_pair(r) for r in rows)
    assert sorted(counts) == sorted(PAIRS) and set(counts.values()) == {2}
    summary = summary_table(load_results(kinds))  # summary.md's, and what the CLI prints
    head = next(ln for ln in summary.splitlines() if ln.startswith("|"))
    titles = [c.strip() for c in head.strip("|").split("|")]
    assert titles[:5] == ["fault type", "controller", "controller_kind", "detector_kind", "runs"]
    rms = titles.index("median post-fault RMS [mm]")
    table = _table_rows(summary)
    assert [r[:5] for r in table] == [
        ["lock", "fault_tolerant", c, d, str(counts[c, d])] for c, d in PAIRS
    ]
    for r in table:
        mine = [x["after_cartesian_rms_error_mm"] for x in rows if _pair(x) == (r[2], r[3])]
        assert r[rms] == format(float(np.median(mine)), ".3g"), r[:4]
    # the medians differ between pairs: rows of pooled runs would not match them all
    assert len({r[rms] for r in table}) > 1


def test_a_campaign_with_blocks_tables_keeps_its_maps(kinds: Path, tmp_path: Path) -> None:
    """Catches the maps dropped for a campaign with [blocks."<kind>"] tables: campaign.json's
    base scenario keeps them under BLOCKS_KEY, and the analysis re-parsed that base as it is
    ("Maps skipped: ... unknown key '__blocks__'"). The maps are written, and the fault
    tolerance map's joint 2 and 3 panels show those joints' lock runs of every pair of kinds,
    at the tool's position when the joint locked."""
    meta = json.loads((kinds / "campaign.json").read_text())
    assert set(meta["base_scenario"][BLOCKS_KEY]) == {SLIDING, STALL}  # what the test is about
    written = write_analysis(kinds, tmp_path / "a")
    assert [p.name for p in written] == list(ANALYSIS_FILES)
    for path in written[:2]:
        assert path.read_bytes()[:8] == PNG_SIGNATURE
    summary = written[-1].read_text()
    assert "skipped" not in summary and BLOCKS_KEY not in summary
    assert "controller_kind ∈ ['adaptive', 'examples.controllers:SlidingMode']" in summary
    cr = load_results(kinds)
    geo = _geometry(cr)
    assert not isinstance(geo, str), geo
    fmap = [a for a in figure_fault_tolerance_map(cr, geo).axes if a.get_label() != "<colorbar>"]
    rows = pq.read_table(kinds / "results.parquet").to_pylist()
    for j in (1, 2, 3):
        mine = [r for r in rows if r["in.fault_joint"] == j]
        assert {_pair(r) for r in mine} == (set(PAIRS) if j > 1 else set())
        assert _points(fmap[j - 1]) == sorted(
            (round(r["fault_x_m"], 9), round(r["fault_y_m"], 9)) for r in mine
        ), j
        assert fmap[j - 1].get_title().startswith(f"joint {j} locks")
        assert f"{len(mine)} lock runs shown" in fmap[j - 1].get_title()


def test_the_box_plots_have_a_box_per_pair_of_kinds(kinds: Path) -> None:
    """Catches boxes keyed by the controller alone (the four pairs' runs in one box, or drawn
    over each other): in the post-fault error panel a box per pair, in a colour of its own
    that the legend names by the pair's kinds, and each box's dots the post-fault errors of
    that pair's runs (results.parquet)."""
    fig = figure_distributions(load_results(kinds))
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == [f"controller_kind = {c}, detector_kind = {d}" for c, d in PAIRS]
    handles = legend.legend_handles
    pair_of = {to_rgb(h.get_facecolor()): p for h, p in zip(handles, PAIRS, strict=True)}
    assert len(pair_of) == 4  # four colours
    (ax,) = [a for a in _panels(fig) if a.get_title().startswith("post-fault RMS error")]
    assert len([p for p in ax.patches if isinstance(p, PathPatch)]) == 4  # the boxes
    rows = pq.read_table(kinds / "results.parquet").to_pylist()
    dots = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert len(dots) == 4
    for c in dots:
        pair = pair_of[to_rgb(c.get_facecolor()[0])]
        want = sorted(round(r["after_cartesian_rms_error_mm"], 9) for r in rows if _pair(r) == pair)
        assert sorted(round(float(y), 9) for _, y in c.get_offsets()) == want, pair
    assert "by fault type, controller_kind and detector_kind" in fig.get_suptitle()
