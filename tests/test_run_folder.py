"""The run folder written with worker processes is the one written without them."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftcontrol.errors import ConfigError, OutputError
from ftcontrol.result import synthetic_result
from ftcontrol.writers import manifest
from ftcontrol.writers.plots import FIGURES, write_figures
from ftcontrol.writers.run_folder import OutputWorkers, write_run
from tests.conftest import with_lock


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_workers_write_the_same_folder(tmp_path: Path) -> None:
    """Same files, the figures byte for byte (PNG, no timestamp), the recording readable
    with the same entities: no figure dropped or drawn twice by the split, nothing lost."""
    from rerun.chunk import RrdReader

    r = with_lock(synthetic_result(duration=0.5), 1, 0.2)
    lines: list[str] = []
    with OutputWorkers() as workers:
        assert workers.enabled  # fork exists here: the parallel path is the one tested
        par = write_run(r, tmp_path / "par", None, workers=workers, report=lines.append)
    ser = write_run(r, tmp_path / "ser", None)
    a, b = _files(tmp_path / "par"), _files(tmp_path / "ser")
    assert set(a) == set(b)
    assert {f"figures/{n}.png" for n in FIGURES} <= set(a)
    for name in a:
        if name.endswith(".png"):
            assert a[name] == b[name], name
    assert sorted(p.relative_to(tmp_path / "par").as_posix() for p in par) == sorted(
        p.relative_to(tmp_path / "ser").as_posix() for p in ser
    )

    def entities(path: Path) -> set[str]:
        return {c.entity_path for c in RrdReader(path).stream()}

    assert entities(tmp_path / "par" / "recording.rrd") == entities(
        tmp_path / "ser" / "recording.rrd"
    )
    assert any("in a worker" in line for line in lines)


def test_a_failing_figure_is_named_and_the_data_files_stay(tmp_path: Path, monkeypatch) -> None:
    """A worker's failure reaches the caller naming the figures it was drawing; result.npz,
    metrics and the time series were written before."""
    import ftcontrol.writers.plots as plots

    def broken(result: object, path: Path, dpi: float) -> Path:
        raise RuntimeError("no ink")

    monkeypatch.setitem(plots.FIGURES, "torques", broken)  # forked workers inherit it
    r = synthetic_result(duration=0.2)
    with (
        OutputWorkers(recording=False) as workers,
        pytest.raises(OutputError, match=r"could not write figures/torques\.png: no ink"),
    ):
        write_run(r, tmp_path, None, rerun=False, workers=workers)
    for name in ("result.npz", "metrics.json", "timeseries.parquet"):
        assert (tmp_path / name).is_file(), name


def test_the_figures_drawn_are_the_figures_named() -> None:
    """The light list the CLI cleans up and splits by (no matplotlib) is the drawn one."""
    from ftcontrol.writers.formats import RUN_FIGURES

    assert tuple(FIGURES) == RUN_FIGURES


def test_only_some_figures(tmp_path: Path) -> None:
    r = synthetic_result(duration=0.2)
    written = write_figures(r, tmp_path, only=("residuals", "joints"))
    assert [p.name for p in written] == ["joints.png", "residuals.png"]  # FIGURES order
    with pytest.raises(ValueError, match=r"unknown figure .joint.: one of joints"):
        write_figures(r, tmp_path, only=("joint",))


def test_no_workers_without_fork_or_outputs(monkeypatch) -> None:
    import multiprocessing

    assert not OutputWorkers(figures=False, recording=False).enabled
    assert not OutputWorkers(jobs=1).enabled
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    assert not OutputWorkers().enabled


def test_a_write_that_fails_leaves_the_old_file_and_no_part(tmp_path: Path) -> None:
    """Killed or failing half-way, an output is the previous file or nothing: never a
    truncated one (the .part beside it is removed)."""
    from ftcontrol.writers.run_folder import atomically

    path = tmp_path / "metrics.json"
    path.write_text("old")

    def half(part: Path) -> None:
        part.write_text("half")
        raise KeyboardInterrupt  # as a Ctrl-C in the middle of the write

    def files() -> list[str]:
        return sorted(p.name for p in tmp_path.iterdir() if p.name != manifest.MANIFEST)

    with pytest.raises(KeyboardInterrupt):
        atomically(tmp_path, path, half)
    assert path.read_text() == "old"
    assert files() == ["metrics.json"] and manifest.read(tmp_path) == {}

    def whole(part: Path) -> None:  # while it is written, both names are recorded as ours
        assert manifest.read(tmp_path) == {"metrics.json.part": None, "metrics.json": None}
        part.write_text("new")

    atomically(tmp_path, path, whole)
    assert path.read_text() == "new" and files() == ["metrics.json"]
    assert set(manifest.read(tmp_path)) == {"metrics.json"}
    # a user's file of the .part's name is refused, and kept
    (tmp_path / "metrics.json.part").write_text("mine")
    with pytest.raises(ConfigError, match=r"metrics\.json\.part' is not ftcontrol's"):
        atomically(tmp_path, path, whole)
    assert (tmp_path / "metrics.json.part").read_text() == "mine"


def test_a_recording_that_fails_leaves_no_file(tmp_path: Path, monkeypatch) -> None:
    import ftcontrol.writers.rerun_writer as rw

    def broken(*_: object) -> None:
        raise RuntimeError("no disk")

    monkeypatch.setattr(rw, "_send_events", broken)
    with pytest.raises(RuntimeError, match="no disk"):
        rw.write_recording(synthetic_result(duration=0.1), tmp_path / "recording.rrd")
    assert list(tmp_path.iterdir()) == []


def test_a_file_interrupted_after_its_rename_is_still_ftcontrols(
    tmp_path: Path, monkeypatch
) -> None:
    """Catches: a Ctrl-C (or a kill) between the rename and the record leaving a whole file
    that the record does not list, which the next --overwrite would refuse as the user's."""
    from ftcontrol.writers.run_folder import atomically

    def interrupted(path: Path) -> str:  # the hash of the renamed file: just after the rename
        raise KeyboardInterrupt

    monkeypatch.setattr(manifest, "_digest", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomically(tmp_path, tmp_path / "metrics.json", lambda p: p.write_text("{}"))
    monkeypatch.undo()
    assert (tmp_path / "metrics.json").read_text() == "{}"
    assert manifest.plan_clear(tmp_path, ["metrics.json"]) == ["metrics.json"]


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_figure_that_fails_half_written_leaves_no_file(
    tmp_path: Path, monkeypatch, jobs: int
) -> None:
    """Catches: a truncated figure under its final name (drawn in place), unlisted in the
    record, so that the next --overwrite refuses it; the others and the data files kept."""
    import ftcontrol.writers.plots as plots

    def half(result: object, path: Path, dpi: float) -> Path:
        Path(path).write_bytes(b"\x89PNG half")
        raise RuntimeError("out of ink")

    monkeypatch.setitem(plots.FIGURES, "torques", half)  # forked workers inherit it
    r = synthetic_result(duration=0.2)
    with (
        OutputWorkers(recording=False, jobs=jobs) as workers,
        pytest.raises(OutputError, match=r"could not write figures/torques\.png: out of ink"),
    ):
        write_run(r, tmp_path, None, rerun=False, workers=workers)
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert figures == ["cartesian.png", "joints.png", "parameters.png", "residuals.png"]
    listed = manifest.read(tmp_path)
    assert not [k for k in listed if "torques" in k or ".part" in k], listed
    s = manifest.survey(tmp_path, [f"figures/{n}" for n in figures])
    assert not s.foreign and not s.changed


def test_a_result_without_rows_writes_the_data_files_and_says_what_it_skips(
    tmp_path: Path,
) -> None:
    """A plug-in that failed at step 0 leaves a result of 0 rows. Catches: the figures or the
    recording failing on it (an OutputError, exit status 1 for the wrong reason)."""
    import dataclasses

    from ftcontrol.result import TIME_SERIES_FIELDS

    r = synthetic_result(duration=0.2)
    empty = dataclasses.replace(
        r, **{k: getattr(r, k)[:0] for k in TIME_SERIES_FIELDS}, complete=False,
        message="controller 'x': compute() raised RuntimeError at t = 0.0000 s (step 0)",
    )  # fmt: skip
    lines: list[str] = []
    with OutputWorkers() as workers:
        written = write_run(empty, tmp_path, {"name": "x"}, csv=True, report=lines.append,
                            workers=workers)  # fmt: skip
    names = sorted(p.relative_to(tmp_path).as_posix() for p in written)
    assert names == ["metrics.json", "result.npz", "scenario.toml", "timeseries.csv",
                     "timeseries.parquet"]  # fmt: skip
    assert not (tmp_path / "figures").exists() and not (tmp_path / "recording.rrd").exists()
    skipped = [line for line in lines if line.startswith("skipping")]
    assert skipped == [
        "skipping figures/, recording.rrd: the result has no rows (the run stopped at its "
        "first step)"
    ]
    assert set(manifest.read(tmp_path)) == set(names)
