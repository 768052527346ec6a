"""A plug-in that fails in a run, as a user meets it on the command line: never a traceback.

A block failing in a step (here: raising in ``compute``) ends ``ftcontrol run`` with exit
status 1 and the rows before the failing step written, marked incomplete; one refused
before the run (an import path that does not import, a hook of the wrong shape) with exit
status 2 and nothing written or removed; SIGTERM and SIGINT end a run whose Python plug-in
sleeps, with status 143 / 130 and whole files. The plug-ins are a module written into the
test's folder, the command's working directory (where scenarios find plug-ins).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np
import pytest

from ftcontrol.blocks import Controller, Param
from ftcontrol.result import SimResult
from ftcontrol.writers import manifest
from ftcontrol.writers.timeseries import read_timeseries_parquet

ROOT = Path(__file__).parents[1]
SCENARIO = ROOT / "scenarios" / "planar_2dof_nominal.toml"
STEPS = 1000  # 1 s at the scenario's 1 ms step
#: Generous: the machine is shared, and a fresh Numba cache compiles the closed loop first.
TIMEOUT_S = 600.0

PLUGINS = '''
"""Controllers that fail (tests/test_plugin_failures.py)."""

from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import ClassVar

from numba import njit

from ftcontrol.blocks import Controller, Param

READS = {"compute": ("q", "v", "q_ref", "qd_ref")}


def _pd(inp, out) -> None:
    out.tau[:] = 100.0 * (inp.q_ref - inp.q) + 10.0 * (inp.qd_ref - inp.v)


class FailAt(Controller):
    params: ClassVar[dict[str, Param]] = {"fail_at": Param("integer", 0, minimum=0)}
    reads: ClassVar[dict[str, tuple[str, ...]]] = READS

    def compute(self, clock, inp, state, params, out) -> None:
        if clock.step >= params.fail_at:
            raise RuntimeError("the torque sensor is gone")
        _pd(inp, out)


class SleepAt(Controller):
    """Sleeps (an hour) in compute at step sleep_at, after touching ./sleeping."""

    params: ClassVar[dict[str, Param]] = {"sleep_at": Param("integer", 0, minimum=0)}
    reads: ClassVar[dict[str, tuple[str, ...]]] = READS

    def compute(self, clock, inp, state, params, out) -> None:
        if clock.step == params.sleep_at:
            Path("sleeping").touch()
            time.sleep(3600.0)
        _pd(inp, out)


class WrongSignature(Controller):
    reads: ClassVar[dict[str, tuple[str, ...]]] = READS

    def compute(self, clock, inp, out) -> None:
        out.tau[:] = 0.0


# libc's write, called from the native hook to tell the test it spins (no Python runs there)
_write = ctypes.CDLL(None).write
_write.argtypes = (ctypes.c_int, ctypes.c_void_p, ctypes.c_size_t)
_write.restype = ctypes.c_ssize_t


@njit  # not cached: the address of libc's write is the process's own
def _spin(clock, inp, state, params, out):
    if clock.step >= params.spin_at and params.mark_fd >= 0:
        _write(params.mark_fd, out.tau.ctypes.data, 1)
    x = 0.0
    while clock.step >= params.spin_at:  # never returns (x saturates, never below 0)
        x += 1.0
        if x < 0.0:
            break
    for j in range(out.tau.shape[0]):
        out.tau[j] = 100.0 * (inp.q_ref[j] - inp.q[j]) + 10.0 * (inp.qd_ref[j] - inp.v[j])


class SpinAt(Controller):
    """Numba: loops for ever in compute from step spin_at, inside the native callback, after
    writing a byte to the file descriptor mark_fd."""

    params: ClassVar[dict[str, Param]] = {
        "spin_at": Param("integer", 0, minimum=0),
        "mark_fd": Param("integer", -1),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = READS
    compute = staticmethod(_spin)
'''


def _scenario(folder: Path, name: str, controller: str, **values: Any) -> Path:
    """A 1 s run of the planar 2R arm with the controller ``ftc_failing:<controller>``, and
    the plug-ins' module beside it."""
    module = folder / "ftc_failing.py"
    if not module.exists():  # written once: a new mtime would void Numba's cache of _spin
        module.write_text(PLUGINS)
    keys = "".join(f"{k} = {v}\n" for k, v in values.items())
    path = folder / f"{name}.toml"
    path.write_text(
        f'extends = "{SCENARIO.as_posix()}"\nname = "{name}"\nduration = 1.0\n'
        f'[controller]\nkind = "ftc_failing:{controller}"\n{keys}'
    )
    return path


def _cli(folder: Path, *args: str, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ftcontrol.cli", *args],
        capture_output=True,
        text=True,
        check=False,
        cwd=folder,
        timeout=timeout,
    )


def _no_traceback(res: subprocess.CompletedProcess[str] | tuple[str, str]) -> None:
    out, err = (res.stdout, res.stderr) if not isinstance(res, tuple) else res
    assert "Traceback" not in err and "Traceback" not in out, err


def _whole(out: Path) -> None:
    """No half-written file in ``out``, and every file there recorded as ftcontrol's (the next
    ``--overwrite`` removes them instead of refusing them)."""
    if not out.exists():
        return
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    files.discard(manifest.MANIFEST)
    assert not [f for f in files if ".part" in f], files
    s = manifest.survey(out, sorted(files))
    assert not s.foreign and not s.changed, s


@pytest.mark.parametrize("fail_at", [0, 500])
def test_a_plugin_failing_in_a_step_writes_the_rows_before_it_and_exits_1(
    tmp_path: Path, fail_at: int
) -> None:
    """Catches: a traceback (a 0-row result crashing the collection, the metrics, the summary
    or the figures), exit status 2 (the failure taken for a refusal), nothing written."""
    sc = _scenario(tmp_path, f"fail{fail_at}", "FailAt", fail_at=fail_at)
    out = tmp_path / "run"
    res = _cli(tmp_path, "run", sc.name, "--out", "run", "--csv")
    _no_traceback(res)
    assert res.returncode == 1, res.stderr
    where = [ln for ln in res.stderr.splitlines() if "the torque sensor is gone" in ln]
    assert len(where) == 1, res.stderr  # one line, naming the block, the hook and the step
    for part in ("controller 'ftc_failing:FailAt'", "compute()", f"(step {fail_at})"):
        assert part in where[0], where[0]
    assert "INCOMPLETE" in res.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["complete"] is False and metrics["run"]["steps"] == fail_at
    assert f"(step {fail_at})" in metrics["run"]["message"]
    assert "compute()" in metrics["run"]["message"]
    result = SimResult.load(out / "result.npz")
    assert not result.complete and len(result.t) == fail_at
    cols, _ = read_timeseries_parquet(out / "timeseries.parquet")
    assert all(len(v) == fail_at for v in cols.values())
    csv_rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(csv_rows) == fail_at + 1  # the header, then a row a step
    written = tomllib.loads((out / "scenario.toml").read_text())  # the resolved scenario
    assert written["controller"] == {"kind": "ftc_failing:FailAt", "fail_at": fail_at}
    figures = sorted(p.name for p in (out / "figures").glob("*")) if fail_at else []
    if fail_at:  # rows: the figures and the recording too
        assert figures == sorted(f"{n}.png" for n in ("joints", "cartesian", "torques",
                                 "parameters", "residuals"))  # fmt: skip
        assert (out / "recording.rrd").is_file()
    else:  # none: skipped, said in one line
        assert not (out / "figures").exists() and not (out / "recording.rrd").exists()
        note = [ln for ln in res.stderr.splitlines() if "skipping" in ln]
        assert len(note) == 1 and "no rows" in note[0], res.stderr
    _whole(out)


@pytest.mark.parametrize(
    ("kind", "why"),
    [
        ("no_such_module:Controller", "module 'no_such_module' does not import"),
        ("ftc_failing:WrongSignature", "does not take the hook's five arguments"),
    ],
)
def test_a_plugin_refused_before_the_run_exits_2_and_writes_or_removes_nothing(
    tmp_path: Path, kind: str, why: str
) -> None:
    """Catches: a refusal after --overwrite removed the previous run's files (the wiring is
    checked when the run is prepared: before anything is removed), exit status 1, a
    traceback."""
    sc = _scenario(tmp_path, "refused", "FailAt")
    sc.write_text(sc.read_text().replace('"ftc_failing:FailAt"', f'"{kind}"'))
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("{}")  # a previous run's, recorded as ftcontrol's
    manifest.record(out, [out / "metrics.json"])
    res = _cli(tmp_path, "run", sc.name, "--out", "run", "--overwrite")
    _no_traceback(res)
    assert res.returncode == 2, res.stderr
    assert why in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert sorted(p.name for p in out.iterdir()) == [manifest.MANIFEST, "metrics.json"]
    res = _cli(tmp_path, "run", sc.name, "--out", "fresh")
    assert res.returncode == 2 and not (tmp_path / "fresh").exists(), res.stderr


def _session(sid: int) -> list[int]:
    """Processes (not zombies) of session ``sid``: the command's workers outliving it."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


def _gone(sid: int, within: float = 10.0) -> bool:
    deadline = time.monotonic() + within
    while _session(sid) and time.monotonic() < deadline:
        time.sleep(0.1)
    return not _session(sid)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@pytest.mark.parametrize(
    ("signum", "group"),
    [(signal.SIGTERM, False), (signal.SIGINT, True)],
    ids=["SIGTERM to the command", "SIGINT to its group (Ctrl-C)"],
)
def test_a_signal_ends_a_run_whose_python_plugin_sleeps(
    tmp_path: Path, signum: int, group: bool
) -> None:
    """Catches: a signal left to its default (SIGINT: a KeyboardInterrupt's traceback; the
    workers' own tracebacks on a Ctrl-C to the group), a run that goes on, workers that
    outlive the command, half-written files, an exit status other than 128 + N."""
    sc = _scenario(tmp_path, "sleeps", "SleepAt", sleep_at=300)
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcontrol.cli", "run", sc.name, "--out", "run"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: Ctrl-C is sent to the group
    )
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not (tmp_path / "sleeping").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the plug-in never reached its step"
            time.sleep(0.1)
        start = time.monotonic()
        (os.killpg if group else os.kill)(proc.pid, signum)
        stdout, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - start
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    _no_traceback((stdout, stderr))
    assert proc.returncode == 128 + signum, stderr
    name = signal.Signals(signum).name
    assert f"interrupted ({name}) after 300 of {STEPS} steps" in stderr, stderr
    assert took < 15.0, took  # measured ~1 s; the rest is the shared machine's slack
    assert _gone(proc.pid), _session(proc.pid)
    _whole(tmp_path / "run")


class _InterruptAt(Controller):
    """A Ctrl-C landing in compute at step 20 (what SIGINT's handler raises there)."""

    params: ClassVar[dict[str, Param]] = {}
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q", "v", "q_ref", "qd_ref")}

    def compute(self, clock, inp, state, params, out) -> None:
        if clock.step == 20:
            raise KeyboardInterrupt
        out.tau[:] = 100.0 * (inp.q_ref - inp.q) + 10.0 * (inp.qd_ref - inp.v)


def test_an_interrupt_in_a_hook_leaves_mujocos_callback_removed() -> None:
    """Catches: the process-wide control callback left installed (the next mj_step of the
    process would call into a finished run) or the run lock left held."""
    from ftcontrol.blocks import native
    from ftcontrol.scenario import load_scenario
    from ftcontrol.sim import prepare, run

    loop = prepare(load_scenario(SCENARIO), controller=lambda nominal: _InterruptAt(nominal, {}))
    with pytest.raises(KeyboardInterrupt):
        run(loop)
    assert loop.step_count == 20
    assert mujoco.get_mjcb_control() is None
    assert native.RUN_LOCK.acquire(blocking=False)
    native.RUN_LOCK.release()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_sigterm_ends_a_run_stuck_in_a_native_plugin(tmp_path: Path) -> None:
    """A Numba hook that never returns holds the main thread inside MuJoCo's native
    callback, where Python never runs a signal handler. Catches: SIGTERM, once handled in
    Python, no longer ending such a process (only SIGKILL would); its workers outliving it.
    The watchdog ends it INTERRUPT_GRACE_S (3 s) after the signal, status 143."""
    import select

    from ftcontrol.cli import INTERRUPT_GRACE_S

    r, w = os.pipe()
    sc = _scenario(tmp_path, "spins", "SpinAt", spin_at=50, mark_fd=w)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "ftcontrol.cli", "run", sc.name, "--out", "run"],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            pass_fds=(w,),
        )
    finally:
        os.close(w)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not select.select([r], [], [], 0.5)[0]:  # compiled, then spinning: a byte
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the plug-in never reached its step"
        start = time.monotonic()
        os.kill(proc.pid, signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - start
    finally:
        os.close(r)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    _no_traceback((stdout, stderr))
    assert proc.returncode == 143, stderr
    assert "did not return from native code" in stderr, stderr
    assert INTERRUPT_GRACE_S <= took < INTERRUPT_GRACE_S + 10.0, took
    assert _gone(proc.pid), _session(proc.pid)
    _whole(tmp_path / "run")


def test_compare_refuses_a_run_without_rows_naming_it(tmp_path: Path) -> None:
    """Catches: ``compare`` of a run that failed at its first step failing in a figure
    without saying which folder."""
    import dataclasses

    from ftcontrol import cli as ftcli
    from ftcontrol.result import TIME_SERIES_FIELDS, synthetic_result

    r = synthetic_result()
    empty = dataclasses.replace(
        r, **{k: getattr(r, k)[:0] for k in TIME_SERIES_FIELDS}, complete=False,
        message="controller 'x': compute() raised RuntimeError at t = 0.0000 s (step 0)",
    )  # fmt: skip
    for name, res in (("full", r), ("empty", empty)):
        (tmp_path / name).mkdir()
        res.save(tmp_path / name / "result.npz")
    args = [str(tmp_path / "full"), str(tmp_path / "empty"), "--out", str(tmp_path / "cmp")]
    assert ftcli.main(["compare", *args]) == 2
    assert not (tmp_path / "cmp").exists()


def test_a_campaign_run_whose_plugin_fails_is_a_row_like_a_diverged_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A campaign's run never raises (its row says why it failed, and the campaign goes on);
    a plug-in failing in a step is recorded as a diverged run is: its one-line message (no
    traceback) and the metrics of the rows before it."""
    from ftcontrol.campaign import RunSpec, run_one
    from ftcontrol.scenario import read_scenario_data

    sc = _scenario(tmp_path, "campaign_run", "FailAt", fail_at=500)
    monkeypatch.chdir(tmp_path)  # where the scenario's plug-in is found
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        row = run_one(RunSpec(0, "r0", {}, read_scenario_data(sc)))
    finally:
        sys.modules.pop("ftc_failing", None)  # another test's folder has its own
    assert row["status"] == "failed"
    assert "(step 500)" in row["error"] and "compute()" in row["error"]
    assert "Traceback" not in row["error"] and "\n" not in row["error"], row["error"]
    assert np.isfinite(row["cartesian_rms_error_mm"])  # the 500 rows' metrics
