"""``ftcontrol run``: outputs written, refused when they must be, and readable back."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import rerun as rr

from ftcontrol.result import SimResult
from tests.conftest import cli

ROOT = Path(__file__).parents[1]
SCENARIO = ROOT / "scenarios" / "planar_2dof_nominal.toml"


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return cli("run", *args, cwd=cwd)


def test_run_writes_every_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = _run(str(SCENARIO), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "Cartesian error: RMS" in res.stdout and "saturated:" in res.stdout
    for name in (
        "metrics.json",
        "timeseries.parquet",
        "recording.rrd",
        "result.npz",
        "scenario.toml",
        "figures/joints.png",
        "figures/cartesian.png",
        "figures/torques.png",
        "figures/parameters.png",
    ):
        assert (out / name).is_file(), name
    assert not (out / "timeseries.csv").exists()  # on request only (--csv)
    # the folder's scenario is the run's, complete: it parses to the same scenario
    import tomllib

    from ftcontrol.scenario import load_scenario, parse_scenario

    written = tomllib.loads((out / "scenario.toml").read_text())
    assert written["fdi"]["observer_gain"] == 50.0  # a default, written out
    a = parse_scenario(written, str(out / "scenario.toml")).to_dict()
    b = load_scenario(SCENARIO).to_dict()
    assert a | {"source": ""} == b | {"source": ""}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["complete"] is True and metrics["run"]["steps"] == 3000
    assert metrics["tracking"]["cartesian_rms_error_mm"] < 1.5  # measured 0.75 mm
    result = SimResult.load(out / "result.npz")
    assert len(result.t) == 3000
    # the recording reads back, with one row per step in a joint angle series
    reader = rr.chunk.RrdReader(str(out / "recording.rrd"))
    rows: dict[str, int] = {}
    for chunk in reader.stream():
        if "sim_time" in chunk.timeline_names:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/joints/joint1/q"] == 3000
    assert "/arm/links" in rows and "/torques/joint2/applied" in rows


def test_a_non_empty_out_dir_is_refused_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("{}")  # the user's, not ftcontrol's
    res = _run(str(SCENARIO), "--out", str(out), "--no-rerun")
    assert res.returncode == 2 and "is not empty" in res.stderr and "--overwrite" in res.stderr
    # --overwrite deletes only what ftcontrol wrote (the folder's manifest lists it)
    res = _run(str(SCENARIO), "--out", str(out), "--no-rerun", "--overwrite")
    assert res.returncode == 2 and "metrics.json" in res.stderr and "not ftcontrol's" in res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]  # nothing written
    assert (out / "metrics.json").read_text() == "{}"
    (out / "metrics.json").unlink()
    res = _run(str(SCENARIO), "--out", str(out), "--no-rerun", "--csv")
    assert res.returncode == 0, res.stderr
    # a user's files stay, in figures/ too; a file of the earlier --csv run goes
    (out / "figures" / "my_notes.txt").write_text("mine")
    (out / "mine.csv").write_text("a,b")
    res = _run(str(SCENARIO), "--out", str(out), "--no-rerun", "--overwrite")
    assert res.returncode == 0, res.stderr
    assert "removed 10 files ftcontrol wrote" in res.stderr and "timeseries.csv" in res.stderr
    assert (out / "figures" / "my_notes.txt").read_text() == "mine"
    assert (out / "mine.csv").read_text() == "a,b"
    assert not (out / "timeseries.csv").exists()
    assert (out / "figures" / "torques.png").is_file()
    assert json.loads((out / "metrics.json").read_text())["run"]["complete"] is True
    # a file of ftcontrol's that the user changed since is theirs now: kept, and refused
    (out / "scenario.toml").write_text((out / "scenario.toml").read_text() + "# my note\n")
    res = _run(str(SCENARIO), "--out", str(out), "--no-rerun", "--overwrite")
    assert res.returncode == 2 and "scenario.toml" in res.stderr and "changed" in res.stderr
    assert (out / "scenario.toml").read_text().endswith("# my note\n")
    assert (out / "figures" / "torques.png").is_file()  # nothing removed on refusal


def test_bad_scenario_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO.read_text().replace('kind = "adaptive"', 'kind = "adaptiv"'))
    out = tmp_path / "run"
    res = _run(str(bad), "--out", str(out))
    assert res.returncode == 2
    assert "controller.kind = 'adaptiv' is not one of: adaptive" in res.stderr
    assert not out.exists()


def test_a_diverging_run_writes_what_it_had_marked_incomplete(tmp_path: Path) -> None:
    text = SCENARIO.read_text().replace("kv = [25.0, 5.0]", "kv = [5e5, 5e5]")
    text += "\n[drives]\nsaturation = false\n"
    bad = tmp_path / "diverge.toml"
    bad.write_text(
        text.replace("control_period = 0.001", "control_period = 0.001\nmax_speed = 20.0")
    )
    out = tmp_path / "run"
    res = _run(str(bad), "--out", str(out), "--no-rerun", cwd=tmp_path)  # MUJOCO_LOG.TXT there
    assert res.returncode == 1, res.stderr
    assert "diverged" in res.stderr and "INCOMPLETE" in res.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["complete"] is False and "diverged" in metrics["run"]["message"]
    result = SimResult.load(out / "result.npz")
    assert not result.complete and 0 < len(result.t) < 3000 and np.all(np.isfinite(result.q))


def test_the_summary_counts_false_alarms(tmp_path: Path) -> None:
    """Thresholds far below the model's own error on a fault-free run raise false alarms, each
    withdrawn (tests/test_faults.py): the printed summary gives the counts the metrics hold."""
    sc = tmp_path / "alarms.toml"
    sc.write_text(
        f'extends = "{(ROOT / "scenarios" / "scara_nominal.toml").as_posix()}"\n'
        'name = "alarms"\n[fdi]\nthresholds = [0.6, 0.4, 0.1]\n'
        "[reconfiguration]\nenabled = true\n"
    )
    res = _run(str(sc), "--out", str(tmp_path / "run"), "--no-rerun")
    assert res.returncode == 0, res.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    fa = metrics["faults"]["false_alarms"]
    withdrawn = sum(1 for d in metrics["faults"]["diagnoses"] if d.get("ended") == "withdrawn")
    assert fa >= 3 and withdrawn >= 3
    assert f"false alarms: {fa}; diagnoses withdrawn: {withdrawn}" in res.stdout
    assert "FALSE ALARM on" in res.stdout


def test_a_spatial_arm_runs_from_the_cli(tmp_path: Path) -> None:
    """`ftcontrol run` on the 7-DOF lock scenario: the summary, the 3D tool columns of the
    time series, the lock diagnosed in metrics.json."""
    res = _run(
        str(ROOT / "scenarios" / "panda_lock6_ft.toml"),
        "--out",
        str(tmp_path / "run"),
        "--no-rerun",
        "--csv",
    )
    assert res.returncode == 0, res.stderr
    assert "fault on joint6 at 1.500 s: detected after 2 ms, diagnosed lock (right)" in res.stdout
    header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"x.x [m]", "x.y [m]", "x.z [m]", "x_des.z [m]"} <= set(header)
    from ftcontrol.writers.timeseries import read_timeseries_parquet

    cols, units = read_timeseries_parquet(tmp_path / "run" / "timeseries.parquet")
    assert units["x.z"] == "m" and units["tau_cmd.joint6"] == "N·m" and len(cols["x.z"]) == 4000
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert [d["type"] for d in metrics["faults"]["diagnoses"]] == ["lock"]
    # joints counted from 1, as the scenario's [[faults]] joint = 6 does
    assert [d["joint"] for d in metrics["faults"]["diagnoses"]] == [6]
    assert [f["joint"] for f in metrics["faults"]["faults"]] == [6]
    assert {e["joint"] for e in metrics["events"] if e["joint"] is not None} == {6}


def test_version_names_ftcontrol_and_the_libraries() -> None:
    import tomllib
    from importlib.metadata import version

    res = cli("--version")
    assert res.returncode == 0
    want = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert res.stdout.startswith(f"ftcontrol {want['project']['version']} (")
    assert f"mujoco {version('mujoco')}" in res.stdout and f"pin {version('pin')}" in res.stdout


def test_figures_in_each_format_and_a_bad_resolution_refused(tmp_path: Path) -> None:
    """--format svg / pdf write vector files of the same figures (read back: an SVG document
    with the joints' names drawn as text, a PDF with a page), png the raster default; --dpi
    outside 10-1200 is refused before anything runs."""
    import xml.etree.ElementTree as ET

    short = tmp_path / "short.toml"
    short.write_text(f'extends = "{SCENARIO.as_posix()}"\nduration = 0.2\n')
    for fmt in ("svg", "pdf", "png"):
        out = tmp_path / fmt
        res = _run(str(short), "--out", str(out), "--no-rerun", "--format", fmt, "--dpi", "60")
        assert res.returncode == 0, res.stderr
        names = sorted(p.name for p in (out / "figures").iterdir())
        stems = ("joints", "cartesian", "torques", "parameters", "residuals")
        assert names == sorted(f"{f}.{fmt}" for f in stems)
        joints = out / "figures" / f"joints.{fmt}"
        if fmt == "svg":
            root = ET.parse(joints).getroot()
            assert root.tag.endswith("svg")
            assert "joint1" in ET.tostring(root, encoding="unicode")  # text kept as text
        elif fmt == "pdf":
            data = joints.read_bytes()
            assert data.startswith(b"%PDF-") and b"/Type /Page" in data
            assert b"/CIDFontType2" in data and b"/Type3" not in data  # TrueType text, editable
        else:
            from PIL import Image

            with Image.open(joints) as im:  # 60 dpi: half the default's pixels across
                assert im.format == "PNG" and abs(im.info["dpi"][0] - 60) < 1
    bad = _run(str(short), "--out", str(tmp_path / "bad"), "--dpi", "5")
    assert bad.returncode == 2 and "--dpi" in bad.stderr and "10 to 1200" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_no_figures_and_progress_while_writing(tmp_path: Path) -> None:
    """--no-figures leaves figures/ out; every output is announced on stderr as it starts,
    the result first (what was computed is on disk before anything that may fail)."""
    short = tmp_path / "short.toml"
    short.write_text(f'extends = "{SCENARIO.as_posix()}"\nduration = 0.2\n')
    out = tmp_path / "run"
    res = _run(str(short), "--out", str(out), "--no-figures")
    assert res.returncode == 0, res.stderr
    assert not (out / "figures").exists() and (out / "recording.rrd").is_file()
    lines = [ln.strip() for ln in res.stderr.splitlines() if ln.strip().startswith("writing")]
    assert lines == [  # the worker starts on the recording as soon as the result is saved
        "writing result.npz", "writing recording.rrd (in a worker process)",
        "writing metrics.json", "writing timeseries.parquet",
    ]  # fmt: skip
    res = _run(str(short), "--out", str(tmp_path / "one"), "--no-figures", "--output-jobs", "1")
    assert res.returncode == 0, res.stderr
    lines = [ln.strip() for ln in res.stderr.splitlines() if ln.strip().startswith("writing")]
    assert lines == [
        "writing result.npz", "writing metrics.json", "writing timeseries.parquet",
        "writing recording.rrd",
    ]  # fmt: skip
    bad = _run(str(short), "--out", str(tmp_path / "bad"), "--output-jobs", "3")
    assert bad.returncode == 2 and "--output-jobs 3: give 1 or 2" in bad.stderr
    assert not (tmp_path / "bad").exists()
    assert "figures/" not in res.stdout
