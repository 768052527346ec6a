"""Numba plug-ins the protocol's tests run (tests/test_protocol.py, tests/test_blocks.py).

Kept in a module of their own, importable by name, so that their native steps are cached:
an edit of a test file does not change these plug-ins' sources, hence not their steps' key.
Each misbehaves on request (its ``mode`` parameter) from physics step ``at`` on, so one
compiled step serves every failure a test provokes.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks import (
    DG_TYPE,
    F_LOCK,
    F_LOSS_OF_EFFECTIVENESS,
    F_NONE,
    Controller,
    Detector,
    Nominal,
    Param,
    diagnose,
    refine,
    withdraw,
)
from ftcontrol.blocks.controllers import Adaptive, _compute

#: What :class:`FaultyAdaptive` does after the bundled law from step ``at`` on.
LAW_MODES = ("none", "raise", "nan", "return", "inputs", "clock")
L_NONE, L_RAISE, L_NAN, L_RETURN, L_INPUTS, L_CLOCK = range(len(LAW_MODES))


@njit(cache=True)
def _faulty_compute(clock, inp, state, params, out):
    _compute(clock, inp, state, params, out)  # the bundled adaptive law, untouched
    if clock.step < params.at:
        return None
    m = params.mode
    if m == L_RAISE:
        raise ValueError("the faulty law gave up")
    if m == L_NAN:
        out.tau[0] = np.nan
    elif m == L_RETURN:
        return out.tau[:]  # the old API's habit: the torque returned, not written
    elif m == L_INPUTS:  # scribbles over what it was handed
        for j in range(inp.q.shape[0]):
            inp.q[j] = 0.0
            inp.q_ref[j] = 0.0
            inp.v[j] = 0.0
    elif m == L_CLOCK:
        clock.step = -7
        clock.tick = -7
        clock.t = -1.0
        clock.period = 1.0
        clock.dt = 0.0
    return None


class FaultyAdaptive(Adaptive):
    """The bundled adaptive law (Numba), then the misbehaviour of ``mode`` from step ``at``."""

    params: ClassVar[dict[str, Param]] = {
        **Adaptive.params,
        "mode": Param("string", "none", choices=LAW_MODES, doc="what goes wrong"),
        "at": Param("integer", 0, minimum=0, doc="from this physics step on"),
    }
    compute = staticmethod(_faulty_compute)


@njit(cache=True)
def _undefined_compute(clock, inp, state, params, out):
    # a typo: Numba finds it when it types the hook, as the step is compiled
    for j in range(out.tau.shape[0]):
        out.tau[j] = GAIN_NOT_DEFINED * inp.q[j]  # noqa: F821


class UndefinedGlobal(Controller):
    """A Numba law naming a global that does not exist: it does not compile."""

    reads: ClassVar[dict[str, tuple[str, ...]]] = {"compute": ("q",)}
    compute = staticmethod(_undefined_compute)


#: What :class:`ScriptedDetector` does at steps ``at`` and ``later``.
SCRIPTS = ("withdraw", "refine", "bad_joint", "bad_code", "none_code", "raw_code", "raise")
S_WITHDRAW, S_REFINE, S_BAD_JOINT, S_BAD_CODE, S_NONE_CODE, S_RAW_CODE, S_RAISE = range(
    len(SCRIPTS)
)


@njit(cache=True)
def _scripted_update(clock, inp, state, params, out):
    n = out.residual.shape[0]
    for j in range(n):  # its "residual": the law's torque (the command before the supervisor)
        out.residual[j] = inp.tau[j]
    k, j, s = clock.step, params.joint, params.script
    if k == params.at:
        if s == S_WITHDRAW:
            diagnose(out, clock, j, F_LOCK, inp.q[j])
        elif s == S_REFINE:
            diagnose(out, clock, j, F_LOSS_OF_EFFECTIVENESS, params.first)
        elif s == S_BAD_JOINT:
            diagnose(out, clock, n, F_LOCK, 0.0)  # joints are 0 … n − 1
        elif s == S_BAD_CODE:
            diagnose(out, clock, j, 99, 0.0)
        elif s == S_NONE_CODE:
            diagnose(out, clock, j, F_NONE, 0.0)  # "no fault" is no diagnosis
        elif s == S_RAW_CODE:
            out.diagnosis[j, DG_TYPE] = 99.0  # past the contract functions
        elif s == S_RAISE:
            raise RuntimeError("the scripted detector gave up")
    elif k == params.later:
        if s == S_WITHDRAW:
            withdraw(out, j)
        elif s == S_REFINE:
            refine(out, j, params.second)


class ScriptedDetector(Detector):
    """Never tests anything: diagnoses, refines, withdraws or misbehaves at given steps."""

    params: ClassVar[dict[str, Param]] = {
        "script": Param("string", "withdraw", choices=SCRIPTS, doc="what it does"),
        "joint": Param("integer", 1, minimum=0, doc="the joint it names (0-based)"),
        "at": Param("integer", 200, minimum=0, doc="the first action's physics step"),
        "later": Param("integer", 600, minimum=0, doc="the second action's physics step"),
        "first": Param("number", 0.5, doc="a loss of effectiveness' first k̂"),
        "second": Param("number", 0.8, doc="its refined k̂"),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"update": ("q", "tau")}
    update = staticmethod(_scripted_update)

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        self.thresholds = np.ones(nominal.n)
