"""The closed loop as blocks: the truth stays in the plant, plug-ins run natively or in Python
through the same wiring (bit for bit), the native step comes from a cache that equals the step
compiled afresh, and a plug-in that fails is reported by name with the partial result."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np
import pytest
from numba import njit

from ftcontrol.blocks import Controller, Detector, Param, PluginError
from ftcontrol.blocks import native as nt
from ftcontrol.blocks.controllers import Adaptive
from ftcontrol.campaign import load_campaign, run_one
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario, parse_scenario, read_scenario_data
from ftcontrol.sim import prepare, run, simulate
from tests.protocol_plugins import FaultyAdaptive

ROOT = Path(__file__).parents[1]
SCENARIOS = ROOT / "scenarios"
EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(ROOT))  # the examples package, as `ftcontrol run` finds it from the root
FIELDS = ("q", "tau_cmd", "tau_applied", "phi_hat", "residual", "q_ref", "mode")


def _nominal(**over) -> dict:
    data = tomllib.loads((SCENARIOS / "scara_nominal.toml").read_text())
    data.update(over)
    return data


def _memory(x: Any) -> list[np.ndarray]:
    """The memory a hook's argument exposes: an array, or a record's whole buffer."""
    if isinstance(x, np.ndarray):
        return [x]
    if isinstance(x, float | int | bool):
        return []
    return [np.frombuffer(x.data, dtype=np.uint8)]


class Spy(Adaptive):
    """The bundled adaptive law called from Python methods (so the loop runs the Python path),
    recording every record and input array it is handed."""

    seen: ClassVar[list] = []

    def compute(self, clock, inp, state, params, out) -> None:
        Spy.seen.extend([clock, inp, state, params, out, inp.q, inp.v, inp.q_ref, inp.qd_ref,
                         inp.qdd_ref, state.W, out.tau])  # fmt: skip
        Adaptive.compute(clock, inp, state, params, out)

    def update(self, clock, inp, state, params, out) -> None:
        Spy.seen.extend([clock, inp, state, params, out, inp.tau_sent, inp.enabled, out.masses])
        Adaptive.update(clock, inp, state, params, out)


class SpyDetector(Detector):
    """Records what a detector is handed (every signal it may read); never diagnoses."""

    seen: ClassVar[list] = []
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "read": ("y", "v"),
        "update": ("q", "v", "q_ref", "tau", "tau_sent", "masses", "restart", "task"),
    }

    def __init__(self, nominal, params) -> None:
        super().__init__(nominal, params)
        self.thresholds = np.ones(nominal.n)

    def read(self, clock, inp, state, params, out) -> None:
        SpyDetector.seen.extend([clock, inp, state, params, out, inp.y, inp.v, out.diagnosis])

    def update(self, clock, inp, state, params, out) -> None:
        SpyDetector.seen.extend([clock, inp, out, inp.q, inp.v, inp.q_ref, inp.tau,
                                 inp.tau_sent, inp.masses, inp.restart, inp.task, out.residual,
                                 out.diagnosis])  # fmt: skip


def _faulty() -> dict:
    return _nominal(
        duration=0.3,
        plant={"payload_mass": 1.5},
        faults=[
            {"joint": 1, "type": "stuck", "torque": 3.0, "time": 0.1},
            {"joint": 3, "type": "encoder_bias", "bias": 0.01, "time": 0.2},
        ],
    )


def test_the_deciding_blocks_cannot_reach_the_plants_truth() -> None:
    """Nothing a controller or detector is handed (its records' buffers, every input array)
    shares memory with the plant's state, the encoders' faults, the noise table, the log or
    MuJoCo's data; their nominal model is the MJCF's, not the plant's (which carries a
    payload the controller is not told about)."""
    Spy.seen.clear()
    SpyDetector.seen.clear()
    sc = parse_scenario(_faulty())
    loop = prepare(
        sc,
        controller=lambda nominal: Spy(nominal, sc.controller.params),
        detector=lambda nominal: SpyDetector(nominal, {}),
    )
    nominal = loop.nominal
    assert not loop.native  # Python methods: the Python path
    truth = [loop.arrays[k] for k in ("pl", "idx", "enc", "noise", "log")]
    d = loop.data
    truth += [d.qpos, d.qvel, d.sensordata, d.actuator_force, d.ctrl, d.qfrc_actuator]
    truth += [loop.model.eq_data, loop.model.actuator_gainprm]
    run(loop)
    seen = Spy.seen + SpyDetector.seen
    assert len(seen) > 1000
    memory = {id(a): a for x in seen for a in _memory(x)}
    assert len(memory) > 20  # records and their fields, not just floats
    for a in memory.values():
        assert not any(np.shares_memory(a, t) for t in truth)
    assert not np.array_equal(loop.truth.mass, nominal.params.mass)  # the payload
    np.testing.assert_array_equal(nominal.params.mass, loop.arm.params.mass)
    assert nominal.model is not loop.model


def test_python_and_native_paths_are_one_wiring() -> None:
    """The bundled law run through Python methods (Python callback) gives the native run's
    result bit for bit, faults, detection and reconfiguration included."""
    data = _faulty() | {"faults": [{"joint": 2, "type": "lock", "time": 0.15}]}
    sc = parse_scenario(data)
    native = prepare(sc)
    assert native.native
    a = run(native)
    python = prepare(sc, controller=lambda nominal: Spy(nominal, sc.controller.params))
    assert not python.native
    b = run(python)
    assert [dg["type"] for dg in a.diagnoses] == ["lock"]
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.diagnoses == b.diagnoses


def test_the_cached_native_step_is_the_step_compiled_per_process(monkeypatch) -> None:
    """The bundled blocks' step comes from Numba's on-disk cache (the generated module
    NUMBA_CACHE_DIR/steps/step_<hash>.py); a run with it equals, bit for bit, a run with the
    same step compiled in this process. A hook not importable by name (a class defined in a
    function) has no cached step."""
    sc = parse_scenario(_faulty() | {"faults": [{"joint": 2, "type": "lock", "time": 0.15}]})
    loop = prepare(sc)
    path = nt.cached_step_path(loop.diagram, loop.args())
    assert path is not None and path.parent.name == "steps"
    a = run(loop)
    assert path.is_file()
    module = sys.modules[f"_ftcontrol_{path.stem}"]  # imported from that file
    assert module.__file__ == str(path)
    assert nt._load(nt.module_source(loop.diagram, loop.args(), True)) is module.run
    monkeypatch.setattr(nt, "_load", lambda src: None)  # compiled here, from the same source
    monkeypatch.setattr(nt, "_CALLBACKS", {})
    b = run(prepare(sc))
    assert [d["type"] for d in a.diagnoses] == ["lock"]
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    monkeypatch.undo()

    @njit
    def local(clock, inp, state, params, out):
        for j in range(out.tau.shape[0]):
            out.tau[j] = 0.0

    class Local(Controller):
        compute = staticmethod(local)

    here = prepare(sc, controller=lambda nominal: Local(nominal, {}))
    assert here.native and nt.cached_step_path(here.diagram, here.args()) is None


def test_a_numba_plugin_runs_natively_from_a_scenario() -> None:
    loop = prepare(load_scenario(EXAMPLES / "scara_sliding_mode.toml"))
    assert loop.native
    r = run(loop)
    rms = compute_metrics(r)["tracking"]["cartesian_rms_error_mm"]
    assert rms < 2.1  # 1.5× the 1.42 mm measured on the paper's path (adaptive law: 4.00 mm)


def test_a_python_plugin_controller_runs_from_a_scenario() -> None:
    sc = load_scenario(EXAMPLES / "scara_python_pd.toml")
    assert not prepare(sc).native
    r = simulate(sc)
    assert compute_metrics(r)["tracking"]["cartesian_rms_error_mm"] < 0.8  # 1.5× the 0.52 mm


def test_a_plugin_detector_drives_the_bundled_supervisor() -> None:
    """The stall detector diagnoses the paper's joint-2 lock; the supervisor reconfigures."""
    r = simulate(load_scenario(EXAMPLES / "scara_lock2_stall_detector.toml"))
    assert [(d["joint"], d["type"]) for d in r.diagnoses] == [(1, "lock")]
    assert 0.5 < r.diagnoses[0]["detected_at"] < 0.521  # 1.5× the 14 ms measured
    assert r.events_of("reconfiguration")
    after = r.t > 1.0
    err = np.linalg.norm(r.x[after] - r.x_des[after], axis=1)
    assert np.sqrt(np.mean(err**2)) < 1e-3  # back on the path: 1.5× the 0.68 mm measured


def test_plugins_run_in_a_campaign_beside_the_bundled_blocks() -> None:
    c = load_campaign(EXAMPLES / "detectors_vs_bundled.toml")
    kinds = {(r.values["detector_kind"], r.values["controller_kind"]) for r in c.runs}
    assert len(kinds) == 4 and len(c.runs) == 24
    picked = [r for r in c.runs if r.values["fault_joint"] == 2][:4]
    rows = [run_one(r) for r in picked]
    assert {r["status"] for r in rows} == {"ok"}, [r["error"] for r in rows]
    assert all(r["diagnosed_type"] == "lock" for r in rows)
    sliding = [r for r in picked if "SlidingMode" in r.values["controller_kind"]]
    assert sliding and sliding[0].scenario["controller"]["k"] == [8.0, 4.0, 0.5]


# -- bad plug-ins -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("no_such_module_xyz:Ctl", "does not import"),
        ("examples.controllers:Nope", "has no 'Nope'"),
        ("examples.detectors:StallDetector", "is not a controller"),
        ("examples.controllers", "is not one of: adaptive, computed_torque, pd"),
    ],
)
def test_a_bad_plugin_path_is_refused_by_name(kind: str, message: str) -> None:
    data = _nominal(controller={"kind": kind})
    with pytest.raises((PluginError, ValueError), match=message) as exc:
        parse_scenario(data)
    assert kind in str(exc.value)


def test_a_plugins_parameters_are_validated_like_every_key() -> None:
    data = _nominal(controller={"kind": "examples.controllers:SlidingMode", "lambda": 20.0})
    with pytest.raises(ValueError, match="controller: missing required key 'k'"):
        parse_scenario(data)
    data["controller"] |= {"k": 1.0, "gain": 3.0}
    with pytest.raises(ValueError, match="unknown key 'gain'; valid keys: boundary, k, kind"):
        parse_scenario(data)


class Broken(Controller):
    params: ClassVar[dict] = {
        "mode": Param("string", required=True, choices=("shape", "nan", "raise"))
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q",)}

    def compute(self, clock, inp, state, params, out) -> None:
        if clock.step < 50:
            out.tau[:] = 0.0
        elif self.config["mode"] == "shape":
            out.tau[:] = np.zeros(2)
        elif self.config["mode"] == "nan":
            out.tau[:] = np.nan
        else:
            raise RuntimeError("boom")


@pytest.mark.parametrize(
    ("mode", "message"),
    [
        ("shape", r"'tests.test_blocks:Broken': compute\(\) raised ValueError: could not broad"),
        ("nan", r"'tests.test_blocks:Broken': compute wrote a non-finite out.tau at t = 0.0500"),
        ("raise", r"'tests.test_blocks:Broken': compute\(\) raised RuntimeError: boom"),
    ],
)
def test_a_plugin_failing_in_a_step_stops_the_run_with_its_partial_result(mode, message) -> None:
    data = _nominal(duration=0.2, controller={"kind": "tests.test_blocks:Broken", "mode": mode})
    with pytest.raises(PluginError, match=message) as exc:
        simulate(parse_scenario(data))
    assert "(step 50)" in str(exc.value)
    r = exc.value.result
    assert r is not None and not r.complete and len(r.t) == 50  # the steps before it
    assert mujoco.get_mjcb_control() is None  # the callback was removed


def test_a_native_plugin_writing_nan_is_caught_in_the_native_callback() -> None:
    """Named by its import path, not by the scenario's kind it replaced, nor by the bundled
    kind it inherits (a subclass of the adaptive law)."""
    sc = parse_scenario(_nominal(duration=0.1))
    params = sc.controller.params | {"mode": "nan", "at": 20}
    loop = prepare(sc, controller=lambda nom: FaultyAdaptive(nom, params))
    assert loop.native
    with pytest.raises(
        PluginError,
        match=r"controller 'tests.protocol_plugins:FaultyAdaptive': compute wrote a non-finite "
        r"out.tau at t = 0.0200 s \(step 20\)",
    ) as exc:
        run(loop)
    assert len(exc.value.result.t) == 20


def test_a_kind_change_in_extends_replaces_the_table() -> None:
    """A child naming another controller kind does not inherit the base kind's keys."""
    data = read_scenario_data(EXAMPLES / "scara_sliding_mode.toml")
    assert set(data["controller"]) == {"kind", "lambda", "k", "kv", "boundary"}


def test_a_detectors_own_check_refuses_a_window_shorter_than_a_tick() -> None:
    """The momentum detector's cross-checks run when the scenario is validated, not later."""
    data = _nominal(fdi={"window": 0.0005})
    with pytest.raises(ValueError, match=r"fdi.window = 0.0005 s is shorter than one control"):
        parse_scenario(data)


def test_the_sign_of_a_speed_has_no_dead_zone() -> None:
    """F_c sign(·) of the controllers and the detector: any positive speed gives +1."""
    from ftcontrol.dynamics.planar import sign

    assert [sign(x) for x in (1e-9, 0.5, -1e-9, -3.0, 0.0)] == [1.0, 1.0, -1.0, -1.0, 0.0]
