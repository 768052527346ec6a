"""A tiny supervisor plug-in for the tests (``kind = "tests.plugin_supervisor:BrakeDiagnosed"``):
it commands the brake of every joint the detector diagnoses, ``delay`` after the diagnosis,
and gives up the drive of a braked joint. No re-planning, no safe stop. Numba hooks: the
closed loop runs native, as the bundled blocks'."""

from __future__ import annotations

from typing import Any, ClassVar

from numba import njit

from ftcontrol.blocks import ACC_BRAKING, CheckContext, Field, Param, Supervisor, diagnosed
from ftcontrol.errors import ConfigError


@njit(cache=True)
def _on_diagnosis(clock, inp, state, params, out):
    since, braked, diag = state.since[:], state.braked[:], inp.diagnosis[:]
    for j in range(since.shape[0]):
        if since[j] < 0.0 and diagnosed(diag, j):
            since[j] = clock.tick
        if since[j] >= 0.0 and (clock.tick - since[j]) * clock.period >= params.delay - 1e-12:
            braked[j] = 1.0
            out.mode[j] = ACC_BRAKING
        out.brake[j] = braked[j]


@njit(cache=True)
def _allocate(clock, inp, state, params, out):
    for j in range(inp.tau.shape[0]):
        held = state.braked[j] > 0.5
        out.tau_sent[j] = 0.0 if held else inp.tau[j]
        out.enabled[j] = 0.0 if held else 1.0


class BrakeDiagnosed(Supervisor):
    """Brakes each diagnosed joint (whatever the fault), ``delay`` after its diagnosis."""

    params: ClassVar[dict[str, Param]] = {
        "delay": Param("number", 0.0, minimum=0.0, doc="from the diagnosis to the brake [s]"),
    }
    state: ClassVar[dict[str, Field]] = {
        "since": Field(("n",), "tick", "tick of the joint's first diagnosis (−1: none)", init=-1.0),
        "braked": Field(("n",), "–", "1: its brake is commanded"),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "on_diagnosis": ("diagnosis",),
        "allocate": ("tau",),
    }
    on_diagnosis = staticmethod(_on_diagnosis)
    allocate = staticmethod(_allocate)

    @classmethod
    def check(cls, params: dict[str, Any], ctx: CheckContext, where: str) -> None:
        delay = params["delay"]
        if 0.0 < delay < ctx.control_period:
            raise ConfigError(
                f"{where}.delay = {delay} s is shorter than one control period "
                f"({ctx.control_period} s): give 0 (at once) or at least one period"
            )
