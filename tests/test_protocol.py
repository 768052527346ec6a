"""The plug-in protocol (issue 22): wiring refused before the run, inputs a block cannot
corrupt, failures in a step reported by block, hook and step with the rows before it, the
detector's contract with the supervisor, and the native step's cache.

The Numba plug-ins are in :mod:`tests.protocol_plugins` (their steps cached across sessions);
the Python ones here. Every scenario is the SCARA's (one control tick a physics step)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np
import pytest

from ftcontrol.blocks import (
    ACC_HELD,
    ACC_NONE,
    F_LOCK,
    Controller,
    Detector,
    Field,
    Param,
    PluginError,
    Signal,
    diagnose,
)
from ftcontrol.scenario import parse_scenario
from ftcontrol.sim import prepare, run
from tests.protocol_plugins import FaultyAdaptive, ScriptedDetector, UndefinedGlobal

ROOT = Path(__file__).parents[1]
NOMINAL = tomllib.loads((ROOT / "scenarios" / "scara_nominal.toml").read_text())
FIELDS = ("q", "qd_est", "tau_cmd", "tau_applied", "phi_hat", "residual", "q_ref", "mode")


def _scenario(duration: float = 0.6, **over: Any):
    return parse_scenario(NOMINAL | {"duration": duration} | over)


def _gains() -> dict[str, Any]:
    return parse_scenario(NOMINAL).controller.params


def _faulty(mode: str, at: int = 0):
    return lambda nominal: FaultyAdaptive(nominal, _gains() | {"mode": mode, "at": at})


def _scripted(script: str, **params: Any):
    defaults = {k: p.default for k, p in ScriptedDetector.params.items()}
    return lambda nominal: ScriptedDetector(nominal, defaults | {"script": script} | params)


def _same(a, b) -> None:
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


# -- wiring, refused before the run -----------------------------------------------------------


class ReadsTorque(Controller):
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q", "torque")}

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 0.0


class Effort(Controller):
    """Publishes its command as a signal of its own, ``effort``."""

    outputs: ClassVar[dict[str, Signal]] = {"effort": Signal(unit="N·m", doc="the command")}
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q", "q_ref")}

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 50.0 * (inp.q_ref - inp.q)
        out.effort[:] = out.tau


class EffortWatcher(Detector):
    """Reads the controller's own signal; also declares one of the same name (a clash)."""

    seen: ClassVar[list] = []
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"update": ("effort", "tau")}

    def __init__(self, nominal, params) -> None:
        super().__init__(nominal, params)
        self.thresholds = np.ones(nominal.n)

    def update(self, clock, inp, state, params, out) -> None:
        EffortWatcher.seen.append((np.array(inp.effort), np.array(inp.tau)))
        out.residual[:] = 0.0


class EffortClash(EffortWatcher):
    outputs: ClassVar[dict[str, Signal]] = {"effort": Signal(unit="N·m")}


def test_a_signal_nobody_writes_is_refused_naming_the_reader_and_the_signal() -> None:
    """Bug caught: a typo'd signal read as zeros all run long (or a KeyError mid-run)."""
    with pytest.raises(PluginError) as exc:
        prepare(_scenario(), controller=lambda nom: ReadsTorque(nom, {}))
    text = str(exc.value)
    assert "controller 'tests.test_protocol:ReadsTorque': compute reads signal 'torque'" in text
    assert "which no block writes" in text and "tau_sent" in text  # the signals listed


def test_a_signal_two_blocks_write_is_refused_naming_both() -> None:
    """Bug caught: two plug-ins declaring one output, the later silently winning."""
    with pytest.raises(PluginError) as exc:
        prepare(
            _scenario(),
            controller=lambda nom: Effort(nom, {}),
            detector=lambda nom: EffortClash(nom, {}),
        )
    text = str(exc.value)
    assert "signal 'effort' is written by both" in text
    assert "controller 'tests.test_protocol:Effort'" in text
    assert "detector 'tests.test_protocol:EffortClash'" in text


def test_a_plugins_own_signal_reaches_its_reader_in_the_same_tick() -> None:
    """Bug caught: a wire copied from the wrong block's record, or a tick late."""
    EffortWatcher.seen.clear()
    run(
        prepare(
            _scenario(0.05),
            controller=lambda nom: Effort(nom, {}),
            detector=lambda nom: EffortWatcher(nom, {}),
        )
    )
    assert len(EffortWatcher.seen) == 50
    assert any(np.any(e != 0.0) for e, _ in EffortWatcher.seen)
    for effort, tau in EffortWatcher.seen:
        np.testing.assert_array_equal(effort, tau)


class NoFields(Controller):
    state: ClassVar[dict] = {"x": 3.0}

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 0.0


class ReadsInAHookItLacks(Controller):
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"update": ("tau_sent",)}

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 0.0


class NotAFieldName(Controller):
    state: ClassVar[dict[str, Field]] = {"_hidden": Field()}

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 0.0


class TwoArgs(Controller):
    def compute(self, clock, inp) -> None:
        pass


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        (NoFields, r"state \['x'\] are not ftcontrol.blocks.Field"),
        (ReadsInAHookItLacks, r"reads\['update'\] is declared but update is not defined"),
        (NotAFieldName, "state name '_hidden' is not an identifier"),
        (TwoArgs, r"compute\(clock, inp\) does not take the hook's five arguments"),
    ],
)
def test_wrong_declarations_are_refused_before_the_run(cls: type, message: str) -> None:
    """Bug caught: a declaration error found as a TypeError or a wrong record mid-run."""
    with pytest.raises(PluginError, match=message) as exc:
        prepare(_scenario(), controller=lambda nom: cls(nom, {}))
    assert f"'tests.test_protocol:{cls.__name__}'" in str(exc.value)


class NoThresholds(Detector):
    def update(self, clock, inp, state, params, out) -> None:
        pass


def test_a_detector_without_thresholds_is_refused_when_built() -> None:
    """Bug caught: the missing θ found after the run, when the result is collected."""
    with pytest.raises(PluginError, match=r"NoThresholds'.*sets self.thresholds"):
        prepare(_scenario(), detector=lambda nom: NoThresholds(nom, {}))


# -- the records a hook is handed --------------------------------------------------------------


class Recorder(Controller):
    """Records its clock, a keyword parameter (``lambda``, read as ``lambda_``) and a state
    field (an accumulator)."""

    seen: ClassVar[list] = []
    params: ClassVar[dict[str, Param]] = {
        "lambda": Param("vector", 2.0),
        "gain": Param("number", 3.0),
    }
    state: ClassVar[dict[str, Field]] = {
        "acc": Field(doc="an accumulator"),
        "count": Field((), dtype="int64", init=10),
    }

    def compute(self, clock, inp, state, params, out) -> None:
        state.count = state.count + 1
        state.acc[:] = params.lambda_ * params.gain + state.acc
        out.tau[:] = 0.0
        Recorder.seen.append((clock.step, clock.tick, clock.t, clock.period, clock.dt,
                              state.count, state.acc.copy()))  # fmt: skip


def test_a_hook_gets_its_clock_params_and_state_by_name() -> None:
    """Two physics steps a tick: the hook runs at even steps, its clock counts steps and ticks
    (t = k·dt), a keyword key is read as ``lambda_``, state keeps its value from tick to
    tick (starting at its ``init``). Bugs caught: a tick counted in steps, a state reset
    every tick."""
    Recorder.seen.clear()
    sc = _scenario(0.01, simulation={"timestep": 0.001, "control_period": 0.002})
    run(prepare(sc, controller=lambda nom: Recorder(nom, {"lambda": [1.0, 2.0, 3.0]})))
    assert len(Recorder.seen) == 5
    for i, (step, tick, t, period, dt, count, data) in enumerate(Recorder.seen):
        assert (step, tick, count) == (2 * i, i, 11 + i)
        assert (t, period, dt) == (step * 0.001, 0.002, 0.001)
        np.testing.assert_array_equal(data, 3.0 * (i + 1) * np.array([1.0, 2.0, 3.0]))


# -- inputs are copies: no block corrupts another's signal ----------------------------------


class WritesItsInput(Controller):
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q",)}
    params: ClassVar[dict[str, Param]] = {
        "what": Param("string", "input", choices=("input", "param", "clock"))
    }

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 0.0
        if self.config["what"] == "input":
            inp.q[:] = 0.0
        elif self.config["what"] == "param":
            params.what = 1
        else:
            clock.t = 0.0


@pytest.mark.parametrize("what", ["input", "param", "clock"])
def test_a_python_hook_writing_what_it_reads_stops_the_run(what: str) -> None:
    """Bug caught: a Python law writing its input, a parameter or the clock in place (the
    estimator's angle, the loop's time base) instead of being told."""
    loop = prepare(_scenario(0.05), controller=lambda nom: WritesItsInput(nom, {"what": what}))
    with pytest.raises(PluginError, match=r"WritesItsInput': compute\(\) raised ValueError:.*"
                       r"\(step 0\)") as exc:  # fmt: skip
        run(loop)
    assert "read-only" in str(exc.value)
    assert len(exc.value.result.t) == 0


@pytest.fixture(scope="module")
def lock_run():
    """The bundled adaptive law (native) on joint 2's lock at 0.3 s: detected, held, replanned."""
    sc = _scenario(0.8, faults=[{"joint": 2, "type": "lock", "time": 0.3}])
    return sc, run(prepare(sc))


@pytest.mark.parametrize("mode", ["inputs", "clock"])
def test_a_numba_law_scribbling_on_its_inputs_or_clock_changes_nothing(lock_run, mode) -> None:
    """The adaptive law, then zeroing inp.q, inp.v, inp.q_ref (or writing every clock field)
    in place, gives the law's result bit for bit. Bug caught: inputs handed by reference
    (before, the same writes corrupted the estimator's and the reference's state: the true
    angles ended 3.56 rad apart, with 5 spurious diagnoses), or the step's time base read
    back from a record a hook can write."""
    sc, plain = lock_run
    assert [d["type"] for d in plain.diagnoses] == ["lock"]
    loop = prepare(sc, controller=_faulty(mode))
    assert loop.native
    r = run(loop)
    _same(r, plain)
    np.testing.assert_array_equal(r.t, plain.t)
    assert r.diagnoses == plain.diagnoses


# -- failures in a step ---------------------------------------------------------------------


class Broken(Controller):
    """A Python law failing from step ``at`` on, as ``mode`` says."""

    params: ClassVar[dict[str, Param]] = {
        "mode": Param("string", required=True, choices=("extra", "nan", "raise", "return")),
        "at": Param("integer", 0),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q",)}

    def compute(self, clock, inp, state, params, out):
        out.tau[:] = 0.0
        if clock.step < params.at:
            return None
        mode = self.config["mode"]
        if mode == "extra":  # n + 1 torques
            for j in range(len(inp.q) + 1):
                out.tau[j] = 0.0
        elif mode == "nan":
            out.tau[1] = np.nan
        elif mode == "raise":
            raise RuntimeError("boom")
        else:
            return out.tau.copy()  # the old API's habit: the torque returned
        return None


PY = "controller 'tests.test_protocol:Broken': compute"
NB = "controller 'tests.protocol_plugins:FaultyAdaptive': compute"
DET = "detector 'tests.protocol_plugins:ScriptedDetector': update"
FAILURES = {
    "python n+1 torques": (
        lambda at: {"controller": lambda nom: Broken(nom, {"mode": "extra", "at": at})},
        rf"{PY}\(\) raised IndexError: index 3 is out of bounds",
    ),
    "python nan": (
        lambda at: {"controller": lambda nom: Broken(nom, {"mode": "nan", "at": at})},
        rf"{PY} wrote a non-finite out.tau",
    ),
    "python raise": (
        lambda at: {"controller": lambda nom: Broken(nom, {"mode": "raise", "at": at})},
        rf"{PY}\(\) raised RuntimeError: boom",
    ),
    "python return": (
        lambda at: {"controller": lambda nom: Broken(nom, {"mode": "return", "at": at})},
        rf"{PY}\(\) returned a value: a hook writes its outputs into out",
    ),
    "numba nan": (
        lambda at: {"controller": _faulty("nan", at)},
        rf"{NB} wrote a non-finite out.tau",
    ),
    "numba raise": (
        lambda at: {"controller": _faulty("raise", at)},
        rf"{NB}\(\) raised an exception in the native loop \(ValueError: the faulty law gave "
        r"up, on replay from Python\)",
    ),
    "numba return": (
        lambda at: {"controller": _faulty("return", at)},
        rf"{NB}\(\) returned a value",
    ),
    "diagnose joint n": (
        lambda at: {"detector": _scripted("bad_joint", at=at)},
        rf"{DET} named a joint that does not exist",
    ),
    "diagnose code 99": (
        lambda at: {"detector": _scripted("bad_code", at=at)},
        rf"{DET} diagnosed a fault code outside 1…7",
    ),
    "diagnose no fault": (
        lambda at: {"detector": _scripted("none_code", at=at)},
        rf"{DET} diagnosed a fault code outside 1…7",
    ),
    "code 99 in the table": (
        lambda at: {"detector": _scripted("raw_code", at=at)},
        rf"{DET} wrote a fault code outside 0…7",
    ),
    "numba detector raise": (
        lambda at: {"detector": _scripted("raise", at=at)},
        rf"{DET}\(\) raised an exception in the native loop \(RuntimeError: the scripted "
        r"detector gave up, on replay from Python\)",
    ),
}


@pytest.mark.parametrize("at", [0, 500])
@pytest.mark.parametrize("case", list(FAILURES))
def test_a_failure_in_a_step_names_block_hook_and_step_and_keeps_the_rows(case, at) -> None:
    """Each failure, in the first step or the 500th: a PluginError naming the block, its hook
    and the step (never an IndexError of the result's collection), the rows before it kept,
    the callback removed. Bugs caught: a failure in step 0 crashing the collection of an
    empty result; a wrong torque count, a NaN, a Numba exception (its message lost), a value
    returned instead of written, a contract misused, a code outside FAULT_NAMES going on."""
    blocks, message = FAILURES[case]
    loop = prepare(_scenario(), **blocks(at))
    with pytest.raises(PluginError, match=message) as exc:
        run(loop)
    assert f"at t = {at / 1000:.4f} s (step {at})" in str(exc.value)
    r = exc.value.result
    assert r is not None and not r.complete and len(r.t) == at
    assert r.message == str(exc.value)
    assert mujoco.get_mjcb_control() is None


def test_a_numba_hook_that_does_not_compile_is_named_with_its_file_and_line() -> None:
    """A typo'd global: Numba's typing error becomes a PluginError naming the hook and the
    plug-in's own file:line, before any step (bug caught: Numba's traceback of the generated
    step, naming neither)."""
    loop = prepare(_scenario(), controller=lambda nom: UndefinedGlobal(nom, {}))
    assert loop.native
    with pytest.raises(PluginError) as exc:
        run(loop)
    text = str(exc.value)
    assert "controller 'tests.protocol_plugins:UndefinedGlobal': compute does not compile" in text
    assert "GAIN_NOT_DEFINED" in text
    plugin = ROOT / "tests" / "protocol_plugins.py"
    line = next(
        i for i, s in enumerate(plugin.read_text().splitlines(), 1) if "GAIN_NOT_DEFINED *" in s
    )
    assert f"{plugin}:{line}" in text
    assert mujoco.get_mjcb_control() is None


# -- the detector's contract with the bundled supervisor ------------------------------------


def test_a_withdrawn_lock_gives_the_drive_back_and_replans() -> None:
    """Joint 2 diagnosed locked at step 500 (the paper's instant: its path stays reachable),
    withdrawn at 900: held (no torque sent) from the next tick to 900, the reference
    re-planned around it (the closed form) and then without it; afterwards the law's command
    goes out as it is. Bug caught: a withdrawal the supervisor ignores (the drive never
    given back), or one that undoes the mode but not the reference."""
    det = _scripted("withdraw", joint=1, at=500, later=900)
    r = run(prepare(_scenario(1.2), detector=det))
    law = r.residual[:, 1]  # the scripted detector logs the law's torque as its residual
    assert np.all(r.mode[:500, 1] == ACC_NONE)
    assert np.all(r.mode[500:900, 1] == ACC_HELD)
    assert np.all(r.mode[900:, 1] == ACC_NONE)
    np.testing.assert_array_equal(r.tau_cmd[:501, 1], law[:501])
    assert np.all(r.tau_cmd[501:901, 1] == 0.0)
    np.testing.assert_array_equal(r.tau_cmd[901:, 1], law[901:])
    held = r.q_ref[501:900, 1]
    assert np.all(held == held[0])  # held where it was diagnosed
    assert not np.array_equal(r.q_ref[501:900, 0], r.q_des[501:900, 0])  # the others replanned
    assert np.ptp(r.q_ref[901:, 1]) > 0.01  # free again: it moves
    [d] = r.diagnoses
    assert (d["type"], d["ended"]) == ("lock", "withdrawn")
    assert d["diagnosed_at"] == pytest.approx(0.5) and d["ended_at"] == pytest.approx(0.9)
    assert [e.t for e in r.events_of("withdrawal")] == [d["ended_at"]]
    reconf = [e for e in r.events_of("reconfiguration") if e.joint == 1]
    assert [e.t for e in reconf] == pytest.approx([0.5, 0.9])
    assert "closed form" in reconf[0].message and "held → none" in reconf[1].message


def test_a_refined_loss_of_effectiveness_is_followed() -> None:
    """k̂ = 0.5 diagnosed at step 200, refined to 0.8 at 600: the command sent is the law's
    divided by 0.5, then by 0.8, each from the next tick (bug caught: a refinement the
    supervisor does not follow, keeping the first estimate's 2× gain)."""
    det = _scripted("refine", joint=1, at=200, later=600, first=0.5, second=0.8)
    r = run(prepare(_scenario(1.0), detector=det))
    law, sent = r.residual[:, 1], r.tau_cmd[:, 1]
    np.testing.assert_array_equal(sent[:201], law[:201])
    np.testing.assert_array_equal(sent[201:601], law[201:601] / 0.5)
    np.testing.assert_array_equal(sent[601:], law[601:] / 0.8)
    [d] = r.diagnoses
    assert (d["type"], d["parameter"], d["final_parameter"]) == ("loss_of_effectiveness", 0.5, 0.8)


class PythonLockDetector(Detector):
    """A Python detector calling the contract function: joint 3 locked at step 100."""

    def __init__(self, nominal, params) -> None:
        super().__init__(nominal, params)
        self.thresholds = np.full(nominal.n, 2.0)

    def update(self, clock, inp, state, params, out) -> None:
        out.residual[:] = 0.0
        if clock.step == 100:
            diagnose(out, clock, 2, F_LOCK, 0.25)


def test_a_python_detector_calls_the_contract_functions_too() -> None:
    """Bug caught: records a Python hook gets that the (Numba) contract functions refuse."""
    r = run(prepare(_scenario(0.3), detector=lambda nom: PythonLockDetector(nom, {})))
    [d] = r.diagnoses
    assert (d["joint"], d["type"], d["parameter"]) == (2, "lock", 0.25)
    assert d["diagnosed_at"] == pytest.approx(0.1)
    assert np.all(r.mode[100:, 2] == ACC_HELD)


# -- the native step's cache ----------------------------------------------------------------

PLUGIN = '''
"""A small Numba plug-in package: a PD law whose gains come from a helper module."""
from typing import ClassVar

from numba import njit

from ftcontrol.blocks import Controller
from pf.helper import gains


@njit(cache=True)
def _compute(clock, inp, state, params, out):
    kp, kd = gains()
    for j in range(out.tau.shape[0]):
        out.tau[j] = kp * (inp.q_ref[j] - inp.q[j]) + kd * (inp.qd_ref[j] - inp.v[j])


class PD(Controller):
    reads: ClassVar[dict] = {"compute": ("q", "v", "q_ref", "qd_ref")}
    compute = staticmethod(_compute)
'''
HELPER = """
from numba import njit


@njit(cache=True)
def gains():
    return 400.0, 40.0
"""
DRIVER = """
import json, sys, tomllib
sys.path.insert(0, sys.argv[2])
import bystander  # loaded from the plug-in's root folder, imported by the script alone
from numba.core import event
from ftcontrol.blocks import native
from ftcontrol.scenario import parse_scenario
from ftcontrol.sim import prepare, run

data = tomllib.loads(open(sys.argv[3]).read()) | {"duration": 0.05}
data["controller"] = {"kind": "pf.plug:PD"}
loop = prepare(parse_scenario(data))
path = native.cached_step_path(loop.diagram, loop.args())
out = {"fingerprint": native.plugin_fingerprint("pf.plug"), "step": str(path)}
if sys.argv[1] == "run":
    with event.install_recorder("numba:compile") as rec:
        r = run(loop)
    module = sys.modules["_ftcontrol_" + path.stem]
    out["compiled"] = [e.data["dispatcher"].py_func.__qualname__ for _, e in rec.buffer
                       if e.is_start]
    out["step_cache_hits"] = module.run._cache_hits
    out["rows"] = len(r.t)
print(json.dumps(out))
"""


def _driver(tmp: Path, mode: str) -> dict:
    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp / "cache")}
    done = subprocess.run(
        [sys.executable, str(tmp / "driver.py"), mode, str(tmp / "pkgs"),
         str(ROOT / "scenarios" / "scara_nominal.toml")],
        capture_output=True, text=True, env=env, cwd=tmp, timeout=900, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture
def plugin_package(tmp_path: Path) -> Path:
    """A plug-in package ``pf`` (plug.py importing helper.py, and unused.py it does not
    import) in tmp/pkgs, a module the driver alone imports beside it, and a Numba cache with
    ftcontrol's own functions (copied from this session's) but no step."""
    pkg = tmp_path / "pkgs" / "pf"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "plug.py").write_text(textwrap.dedent(PLUGIN))
    (pkg / "helper.py").write_text(textwrap.dedent(HELPER))
    (pkg / "unused.py").write_text("X = 1\n")
    (tmp_path / "pkgs" / "bystander.py").write_text("Y = 2\n")
    (tmp_path / "driver.py").write_text(textwrap.dedent(DRIVER))
    session = os.environ.get("NUMBA_CACHE_DIR")
    if session and Path(session).is_dir():  # else the first run compiles ftcontrol too
        try:
            shutil.copytree(
                session, tmp_path / "cache", ignore=shutil.ignore_patterns("steps*", "pf_*")
            )
        except shutil.Error:
            pass  # a file another process was replacing: that function compiles afresh
    return tmp_path


def test_the_second_process_runs_a_numba_plugin_without_compiling(plugin_package) -> None:
    """The first process writes the generated step (steps/step_<hash>.py) and Numba's index
    of it; the second loads the step from that cache and compiles nothing (no Numba compile
    event; the step's cfunc a cache hit). Bug caught: a step key that differs between
    processes (e.g. holding an address or the set of loaded modules), or a step not cached."""
    tmp = plugin_package
    first = _driver(tmp, "run")
    step = Path(first["step"])
    assert step.is_file() and step.parent == tmp / "cache" / "steps"
    assert list((tmp / "cache").rglob(f"{step.stem}*.nbi"))  # Numba's index of its cfunc
    assert "step" in first["compiled"] and first["step_cache_hits"] == 0
    second = _driver(tmp, "run")
    assert second["step"] == first["step"]
    assert second["compiled"] == [] and second["step_cache_hits"] == 1
    assert second["rows"] == first["rows"] == 50


def test_the_step_key_follows_the_plugins_own_sources_only(plugin_package) -> None:
    """Editing the helper the plug-in imports changes its fingerprint and the step's file;
    editing a module of the same folder it does not import (unused.py, or bystander.py the
    process loaded), or a file elsewhere, changes neither. Bug caught: a stale step (the
    helper's edit not in the key), or one recompiled for whatever else the process loaded."""
    tmp = plugin_package
    base = _driver(tmp, "key")
    for edit in (tmp / "pkgs" / "pf" / "unused.py", tmp / "pkgs" / "bystander.py",
                 tmp / "driver.py"):  # fmt: skip
        with open(edit, "a") as f:
            f.write("# an unrelated edit\n")
        assert _driver(tmp, "key") == base, edit
    with open(tmp / "pkgs" / "pf" / "helper.py", "a") as f:
        f.write("# an edit of the helper\n")
    edited = _driver(tmp, "key")
    assert edited["fingerprint"] != base["fingerprint"]
    assert edited["step"] != base["step"]


def test_the_key_is_of_the_code_imported_not_of_the_file_edited_since(tmp_path, monkeypatch):
    """A plug-in edited after its import (not reloaded) keeps its key: the code this process
    compiles is the one it imported; reloaded, the key follows the new source. Bug caught: a
    step compiled from the old code in memory, cached under the new source's key, which a
    fresh process (running the new source) would then load."""
    import importlib

    from ftcontrol.blocks import native

    (tmp_path / "edited_plugin_xyz.py").write_text("GAIN = 1.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("edited_plugin_xyz")
    try:
        first = native.plugin_fingerprint("edited_plugin_xyz")
        (tmp_path / "edited_plugin_xyz.py").write_text("GAIN = 2.0  # edited\n")
        assert native.plugin_fingerprint("edited_plugin_xyz") == first
        importlib.reload(module)
        assert module.GAIN == 2.0
        assert native.plugin_fingerprint("edited_plugin_xyz") != first
    finally:
        del sys.modules["edited_plugin_xyz"]


def test_a_field_named_data_is_refused_naming_the_reserved_names() -> None:
    """``data`` is the attribute Numba reads a Python hook's record view's buffer from: a
    field of that name would be shadowed, so the declaration is refused."""
    from ftcontrol.blocks import Field
    from ftcontrol.blocks.protocol import check_declarations

    class DataField(Controller):
        state = {"data": Field()}  # noqa: RUF012

        def compute(self, clock, inp, state, params, out) -> None:
            out.tau[:] = 0.0

    with pytest.raises(PluginError, match=r"state name 'data' is reserved.*reserved: data"):
        check_declarations(DataField, "controller DataField")
