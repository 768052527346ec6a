"""Analysing a campaign: ``write_analysis`` and ``ftcontrol analyze`` on real campaign tables."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from matplotlib.collections import PathCollection

import ftcontrol
from ftcontrol.campaign import load_campaign, run_campaign
from ftcontrol.reach import REACHABLE_MARGIN, reach_margin
from ftcontrol.writers.analysis import (
    ANALYSIS_FILES,
    _geometry,
    figure_distributions,
    figure_fault_tolerance_map,
    figure_lock_angle_map,
    load_results,
    path_reach_fraction,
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
    after = sorted(round(r["after_rms_error_mm"], 9) for r in rows)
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


def test_a_campaign_without_faults_skips_the_maps(tmp_path: Path) -> None:
    out = _campaign(tmp_path, NO_FAULT, "tiny_nominal")
    written = write_analysis(out, tmp_path / "a")
    assert [p.name for p in written] == ["distributions.png", "summary.md"]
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


def test_the_maps_are_the_reach_margins() -> None:
    """The vectorised heat map and path curve agree with ftcontrol.reach.reach_margin."""
    arm = ftcontrol.load_arm("scara_3dof")
    l = np.asarray(arm.params.length, dtype=float)
    rng = np.random.default_rng(0)
    tol = REACHABLE_MARGIN[3]  # the same definition as the campaign's path_reachable_fraction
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


def test_a_spatial_arms_lock_campaign_gets_a_lock_time_map(tmp_path: Path) -> None:
    """The 7-DOF arm: joint 6 (tolerated) and joint 1 (its loss ends in a safe stop) locking
    at 0.6 s, fault-tolerant: the map shows each run at (lock time, joint), the safe stop as a
    cross; the planar reach maps are skipped with the reason."""
    scenarios = Path(__file__).parents[1] / "scenarios"
    (tmp_path / "base.toml").write_text(
        f'extends = "{(scenarios / "panda_nominal.toml").as_posix()}"\nduration = 1.6\n'
        "[reconfiguration]\nenabled = true\n"
    )
    (tmp_path / "camp.toml").write_text(
        'name = "panda_tiny"\nbase = "base.toml"\nseed = 2\n[fixed]\nfault_type = "lock"\n'
        "[grid]\nfault_joint = [1, 6]\nfault_time = [0.6]\n"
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
    assert {j for _, j in stopped} == {1} and {j for _, j in kept} == {6}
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
