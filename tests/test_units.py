"""What a run records of its blocks: the detector's residual unit reaches every output (events,
time series, figure, recording, metrics), the result names the blocks that ran, and a run
whose block fails in its very first step still gives a whole (empty) result."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from rerun.chunk import RrdReader

from ftcontrol.blocks import Controller, Param, PluginError
from ftcontrol.errors import ConfigError
from ftcontrol.metrics import compute_metrics, write_metrics
from ftcontrol.result import SimResult, synthetic_result
from ftcontrol.scenario import parse_scenario, read_scenario_data
from ftcontrol.sim import prepare, run, simulate
from ftcontrol.writers.compare import blocks_lines, write_comparison
from ftcontrol.writers.plots import figure_residuals, write_figures
from ftcontrol.writers.rerun_writer import write_recording
from ftcontrol.writers.timeseries import (
    read_timeseries_csv,
    read_timeseries_parquet,
    write_timeseries_csv,
    write_timeseries_parquet,
)

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT))  # the examples package, as `ftcontrol run` finds it from the root

from examples.detectors import StallDetector  # noqa: E402

#: The plug-in detector's path, as a scenario names it.
RAD_KIND = "tests.test_units:RadStall"


class RadStall(StallDetector):
    """The example stall detector, declaring its statistic in radians (as a detector whose
    residual is an angle would): nothing in the outputs may say N·m for it."""

    residual_unit = "rad"


def _scenario(duration: float = 0.6, **over) -> dict:
    """The paper's joint-2 lock (at 0.5 s) with the rad-declaring stall detector."""
    data = read_scenario_data(ROOT / "examples" / "scara_lock2_stall_detector.toml")
    data["fdi"] = data["fdi"] | {"kind": RAD_KIND}
    data["duration"] = duration
    return data | over


@pytest.fixture(scope="module")
def rad_run() -> SimResult:
    """One run with the rad detector: it detects and diagnoses the lock."""
    r = simulate(parse_scenario(_scenario()))
    assert [(d["joint"], d["type"]) for d in r.diagnoses] == [(1, "lock")]
    return r


# -- the residual's unit ------------------------------------------------------------------------


def test_the_detectors_unit_is_the_results_and_survives_a_save(rad_run, tmp_path) -> None:
    """Catches: ``residual_unit`` not filled from the detector, or not saved / loaded."""
    assert rad_run.residual_unit == "rad"
    rad_run.save(tmp_path / "result.npz")
    back = SimResult.load(tmp_path / "result.npz")
    assert back.residual_unit == "rad"
    assert back.blocks == rad_run.blocks


def test_an_old_result_without_the_unit_loads_as_newton_metres(tmp_path) -> None:
    """Catches: a result.npz saved before the fields existed no longer loading."""
    path = tmp_path / "old.npz"
    synthetic_result(duration=0.05).save(path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    del meta["residual_unit"], meta["blocks"]
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
    old = SimResult.load(path)
    assert old.residual_unit == "N·m" and old.blocks == {}
    assert compute_metrics(old)["blocks"] == {}


def test_the_detection_event_is_in_the_detectors_unit(rad_run) -> None:
    """Catches: "N·m" hard-coded in the detection text."""
    (det,) = rad_run.events_of("detection")
    theta = rad_run.thresholds[1]
    assert f"residual beyond {theta:.2f} rad" in det.message, det.message
    assert not any("N·m" in e.message for e in rad_run.events if e.kind == "detection")


def test_the_time_series_carry_the_detectors_unit(rad_run, tmp_path) -> None:
    """Catches: the residual columns' unit taken from the fixed field table (N·m)."""
    _, units = read_timeseries_parquet(write_timeseries_parquet(rad_run, tmp_path / "ts.parquet"))
    for j in rad_run.joint_names:
        assert units[f"residual.{j}"] == "rad"
        assert units[f"tau_cmd.{j}"] == "N·m"  # the torques keep theirs
    import pyarrow.parquet as pq

    meta = pq.read_schema(tmp_path / "ts.parquet").metadata
    assert meta[b"residual_unit"].decode() == "rad"
    header = read_timeseries_csv(write_timeseries_csv(rad_run, tmp_path / "ts.csv"))
    for j in rad_run.joint_names:
        assert f"residual.{j} [rad]" in header
        assert f"residual.{j} [N m]" not in header


def test_a_unit_that_breaks_the_csv_header_is_refused(tmp_path) -> None:
    from dataclasses import replace

    r = replace(synthetic_result(duration=0.05), residual_unit="N,m")
    with pytest.raises(ValueError, match="residual unit 'N,m'"):
        write_timeseries_csv(r, tmp_path / "ts.csv")


def test_the_residual_figure_is_labelled_in_the_detectors_unit(rad_run) -> None:
    """Catches: the figure's y-label and threshold title fixed at N·m."""
    fig = figure_residuals(rad_run)
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel().startswith("residual")]
    assert labels == ["residual ρ [rad]"] * rad_run.n
    titles = [ax.get_title() for ax in fig.axes if "threshold" in ax.get_title()]
    assert titles and all("rad)" in t and "N·m" not in t for t in titles)


def _names(reader: RrdReader, entity: str) -> list[str]:
    """The static series names of an entity of a recording."""
    out = []
    for chunk in reader.stream():
        if chunk.is_static and chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            if "SeriesLines:names" in batch.schema.names:
                out += [n for row in batch.column("SeriesLines:names").to_pylist() for n in row]
    return out


def test_the_recording_names_the_detectors_unit(rad_run, tmp_path) -> None:
    """Catches: the recording's residual series and view labelled N·m."""
    path = write_recording(rad_run, tmp_path / "rad.rrd")
    reader = RrdReader(path)
    j = rad_run.joint_names[1]
    assert _names(reader, f"/fdi/{j}/residual") == [f"{j} residual [rad]"]
    assert _names(reader, f"/fdi/{j}/threshold_upper") == [f"{j} threshold upper [rad]"]
    assert _names(reader, f"/torques/{j}/commanded") == [f"{j} commanded"]
    views = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            views.add(batch.column("ViewBlueprint:display_name").to_pylist()[0][0])
    assert "Fault detector residuals [rad]" in views, views
    assert not any("residuals [N·m]" in v for v in views)


def test_the_bundled_detector_keeps_newton_metres() -> None:
    """The default: the bundled momentum detector's unit, everywhere as before."""
    data = _scenario(duration=0.02, faults=[])
    data["fdi"] = {"kind": "momentum"}
    r = simulate(parse_scenario(data))
    assert r.residual_unit == "N·m"
    assert figure_residuals(r).axes[0].get_ylabel() == "residual ρ [N·m]"
    assert r.blocks["detector"]["kind"] == "momentum"


# -- the blocks that ran ------------------------------------------------------------------------


def test_the_result_names_the_blocks_that_ran(rad_run, tmp_path) -> None:
    """Catches: the blocks not recorded, not JSON-safe, or missing from metrics.json."""
    b = rad_run.blocks
    assert set(b) == {"controller", "detector", "supervisor"}
    assert b["controller"]["kind"] == "adaptive"
    assert b["detector"] == {
        "kind": RAD_KIND,
        "params": {"window": 0.01, "stop": 1e-4, "fraction": 0.1, "confirm": 5},
    }
    assert b["supervisor"]["kind"] == "reconfigure"
    assert b["supervisor"]["params"]["enabled"] is True
    gains = b["controller"]["params"]
    assert any(isinstance(v, list) and len(v) == rad_run.n for v in gains.values()), gains
    json.dumps(b, allow_nan=False)  # plain data: no arrays, no numpy scalars
    data = json.loads(write_metrics(rad_run, tmp_path / "metrics.json").read_text())
    assert data["blocks"]["detector"]["kind"] == RAD_KIND
    assert data["blocks"]["detector"]["params"] == b["detector"]["params"]
    assert data["blocks"]["detector"]["residual_unit"] == "rad"
    np.testing.assert_allclose(data["blocks"]["detector"]["thresholds"], rad_run.thresholds)


def test_compare_names_each_runs_blocks(rad_run, tmp_path) -> None:
    """Catches: comparison.md not saying which blocks each run had."""
    old = SimResult.load(_saved_without_blocks(rad_run, tmp_path))
    text = blocks_lines([rad_run, old], ["stall", "old"])
    assert text.splitlines() == [
        f"- stall: controller `adaptive`, detector `{RAD_KIND}`, supervisor `reconfigure`",
        "- old: not recorded (a result saved before they were)",
    ]
    write_comparison([rad_run, old], ["stall", "old"], tmp_path / "cmp")
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert f"- stall: controller `adaptive`, detector `{RAD_KIND}`" in md


def _saved_without_blocks(r: SimResult, tmp_path: Path) -> Path:
    from dataclasses import replace

    path = tmp_path / "noblocks.npz"
    replace(r, blocks={}).save(path)
    return path


# -- a run that fails in its first step ---------------------------------------------------------


class Boom(Controller):
    """A plain-Python controller that raises in its first step."""

    params: ClassVar[dict[str, Param]] = {
        "kp": Param("vector", 5.0, positive=True, doc="a gain [N·m/rad]")
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q",)}

    def compute(self, clock, inp, state, params, out) -> None:
        raise RuntimeError("boom at step 0")


@pytest.fixture(scope="module")
def empty_run() -> tuple[PluginError, SimResult]:
    sc = parse_scenario(_scenario())  # its lock at 0.5 s: a fault the run never reaches
    loop = prepare(sc, controller=lambda nominal: Boom(nominal, {}))
    with pytest.raises(PluginError, match="boom at step 0") as exc:
        run(loop)
    r = exc.value.result
    assert isinstance(r, SimResult)
    return exc.value, r


def test_a_failure_at_step_0_gives_an_empty_whole_result(empty_run) -> None:
    """Catches: the IndexError of collecting 0 rows (diagnoses, the last row, the events)."""
    err, r = empty_run
    assert len(r.t) == 0 and r.q.shape == (0, r.n) and r.x.shape[0] == 0
    assert not r.complete and r.message == str(err)
    r.check()
    assert r.diagnoses == []
    assert [e.kind for e in r.events] == ["start", "end", "diverged"]
    assert all(e.t == 0.0 for e in r.events)
    assert not r.events_of("fault")  # the lock at 0.5 s never happened
    assert r.blocks["controller"] == {"kind": "tests.test_units:Boom", "params": {"kp": [5.0] * 3}}


def test_the_data_files_of_an_empty_run_are_written(empty_run, tmp_path) -> None:
    """Catches: metrics or time series refusing (or crashing on) a run of 0 rows."""
    _, r = empty_run
    m = compute_metrics(r)
    assert m["run"]["steps"] == 0 and m["run"]["complete"] is False
    assert m["tracking"] == {} and m["torques"] == {}
    assert m["faults"]["faults"] == [] and m["faults"]["missed"] == []
    data = json.loads(write_metrics(r, tmp_path / "metrics.json").read_text())
    assert data["run"]["message"] == r.message
    cols, units = read_timeseries_parquet(write_timeseries_parquet(r, tmp_path / "ts.parquet"))
    assert len(cols["t"]) == 0 and units[f"residual.{r.joint_names[0]}"] == "rad"
    header = read_timeseries_csv(write_timeseries_csv(r, tmp_path / "ts.csv"))
    assert "t [s]" in header and len(header["t [s]"]) == 0
    r.save(tmp_path / "result.npz")
    back = SimResult.load(tmp_path / "result.npz")
    assert len(back.t) == 0 and back.message == r.message
    with pytest.raises(ConfigError, match="0 rows, and 1 at least are needed"):
        write_figures(r, tmp_path / "figures")
