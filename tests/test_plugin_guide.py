"""docs/plugins.md, the plug-in guide, as a new user meets it: its reference tables are the
code's, and its three plug-ins (a Python controller, a Numba detector, a Numba supervisor) run
from a fresh folder through the command line, alone and in a campaign, and do what it says."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ftcontrol.blocks import SIGNALS, Nominal
from ftcontrol.blocks.protocol import SIGNAL_WRITERS

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "plugins.md"
FTCONTROL = Path(sys.executable).parent / "ftcontrol"


def _table(name: str) -> list[list[str]]:
    """The rows of the guide's table between ``<!-- name: … -->`` and ``<!-- /name -->``."""
    text = GUIDE.read_text()
    body = re.search(rf"<!-- {name}:.*?-->\n(.*?)<!-- /{name} -->", text, re.S)
    assert body, f"no {name} table in {GUIDE}"
    rows = [ln for ln in body.group(1).splitlines() if ln.startswith("|")][2:]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in rows]


def _shape(shape: tuple) -> str:
    inner = ", ".join(str(d) for d in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


def test_the_signals_table_is_the_codes() -> None:
    """Every signal, with its shape, unit, writer and meaning, as ftcontrol.blocks.SIGNALS has
    it (a signal added, renamed or re-documented without the guide fails here)."""
    rows = {r[0].strip("`"): r[1:] for r in _table("signals")}
    assert list(rows) == list(SIGNALS)
    for name, sig in SIGNALS.items():
        assert rows[name] == [_shape(sig.shape), sig.unit, SIGNAL_WRITERS[name], sig.doc], name


def test_the_nominal_table_lists_every_field_with_its_unit() -> None:
    rows = {r[0].strip("`"): r for r in _table("nominal")}
    assert list(rows) == [f.name for f in dataclasses.fields(Nominal)]
    assert all(len(r) == 4 and r[2] and r[3] for r in rows.values())
    doc = Nominal.__doc__ or ""
    for name, r in rows.items():  # the unit the docstring gives, where it gives one
        m = re.search(rf"\n\s+{name}: .*?\[([^\]]+)\]", doc)
        if m and r[2] != "–":
            assert r[2] == m.group(1), name


@pytest.fixture(scope="module")
def guide(tmp_path_factory) -> Path:
    """A fresh folder with the guide's files written out (each code block that opens with
    ``# path``), and the bundled scenarios beside them, as a user's checkout would have."""
    where = tmp_path_factory.mktemp("guide")
    (where / "scenarios").symlink_to(ROOT / "scenarios")
    blocks = re.findall(r"```(?:python|toml)\n(.*?)```", GUIDE.read_text(), re.S)
    written = []
    for body in blocks:
        m = re.match(r"# (\S+\.(?:py|toml))\n", body)
        if m:
            (where / m.group(1)).parent.mkdir(parents=True, exist_ok=True)
            (where / m.group(1)).write_text(body)
            written.append(m.group(1))
    assert set(written) >= {"mylab/ctl.py", "mylab/det.py", "mylab/sup.py", "mylab/detectors.toml"}
    return where


def _ftcontrol(where: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH="")  # the user's folder is found as the working directory
    out = subprocess.run([str(FTCONTROL), *args], cwd=where, env=env, capture_output=True,
                         text=True, timeout=900)  # fmt: skip
    assert "Traceback" not in out.stderr, out.stderr
    return out


def _run(where: Path, name: str) -> dict:
    out = _ftcontrol(where, "run", f"mylab/{name}.toml", "--out", f"runs/{name}", "--no-figures")
    assert out.returncode == 0, out.stderr
    return json.loads((where / "runs" / name / "metrics.json").read_text())


def test_the_python_controller_tracks(guide: Path) -> None:
    m = _run(guide, "damped")
    assert m["blocks"]["controller"]["kind"] == "mylab.ctl:Damped"
    # 18.7 mm measured for plain PD over these 0.5 s (no feed-forward: the SCARA's inertia
    # lags it); a law with the sign of e or ė flipped, or either gain dropped, diverges or
    # tracks several times worse
    assert m["tracking"]["cartesian_rms_error_mm"] < 25.0


def test_the_numba_detector_isolates_the_lock_without_false_alarms(guide: Path) -> None:
    m = _run(guide, "lock2_tracking")
    (fault,) = m["faults"]["faults"]
    assert (fault["joint"], fault["diagnosed_type"], fault["correct"]) == (2, "lock", True)
    assert m["faults"]["false_alarms"] == 0
    # 99 ms measured (a 0.03 rad error, 10 ticks in a row, behind a joint-2 lock at 0.5 s)
    assert fault["diagnosis_delay_s"] < 0.2


def test_the_numba_supervisor_holds_the_locked_joint(guide: Path) -> None:
    m = _run(guide, "lock2_hold")
    assert m["blocks"]["supervisor"]["kind"] == "mylab.sup:HoldLocks"
    (fault,) = m["faults"]["faults"]
    assert fault["correct"]
    # held and re-planned around: 1.76 mm measured after the lock (unheld, the arm drives the
    # locked joint and leaves the path: hundreds of mm)
    assert m["faults"]["after"]["cartesian_rms_error_mm"] < 5.0


def test_the_detector_runs_in_a_campaign_beside_the_bundled_one(guide: Path) -> None:
    out = _ftcontrol(guide, "campaign", "mylab/detectors.toml", "--out", "runs/detectors")
    assert out.returncode == 0, out.stderr
    table = pq.read_table(guide / "runs" / "detectors" / "results.parquet").to_pylist()
    kinds = sorted((r["in.detector_kind"], r["in.fault_joint"]) for r in table)
    assert kinds == [(k, j) for k in ("momentum", "mylab.det:TrackingError") for j in (1, 2)]
    assert all(r["status"] == "ok" and r["diagnosis_correct"] for r in table)
