"""A user-written supervisor, run from a scenario by import path (``[supervisor] kind``).

:class:`BrakeHold` — brake every joint whose actuator is diagnosed faulty, hold it once braked:

* an **actuator** fault diagnosed (``lock``, ``free_swing``, ``stuck``,
  ``loss_of_effectiveness``) → the joint's brake is commanded (``out.brake``; the plant engages
  it ``brake_delay`` later) and its drive given up (``out.tau_sent`` 0, ``out.enabled`` 0);
* once the brake surely holds (``brake_delay`` and a tick later) → the joint is **held** at its
  measured angle (``out.hold``, ``out.hold_angle``: the reference re-plans the other joints
  around it), and the detector's model-based residual restarts on the next tick
  (``out.restart``: the loop has changed);
* ``max_held`` joints held (two by default: a 3R arm then has one left for a 2D task) → a
  **safe stop** (``out.stop``: the arm comes to rest within ``stop_time``), then every brake;
* **encoder** faults (``encoder_bias``, ``encoder_frozen``) and ``unknown`` are ignored: the
  readings are not corrected, nothing is braked. A brake, once commanded, stays (a withdrawn
  diagnosis does not release it).

What it does for each joint is written in ``out.mode`` (``ACC_*``), logged with the run. It
reads the diagnosis table, the measured angles and the law's torque, nothing else (Numba, so
that the loop stays native).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from numba import njit

from ftcontrol.blocks import (
    ACC_BRAKING,
    ACC_HELD,
    ACC_SAFE_STOP,
    DG_TYPE,
    F_FREE_SWING,
    F_LOCK,
    F_LOSS_OF_EFFECTIVENESS,
    F_STUCK,
    Field,
    Nominal,
    Param,
    Supervisor,
    diagnosed,
)


@njit(cache=True)
def _actuator_fault(diag, j):
    """Whether joint j holds a diagnosis of its actuator (not of its encoder, not unknown)."""
    if not diagnosed(diag, j):
        return False
    code = diag[j, DG_TYPE]
    return (
        code == F_LOCK or code == F_FREE_SWING or code == F_STUCK or code == F_LOSS_OF_EFFECTIVENESS
    )


@njit(cache=True)
def _on_read(clock, inp, state, params, out):
    # one tick after a joint is held: the detector's observer restarts on the new loop
    out.restart = 1.0 if state.restart == 1 else 0.0
    state.restart = 0


@njit(cache=True)
def _on_diagnosis(clock, inp, state, params, out):
    s, p, tick = state, params, clock.tick
    q, diag = inp.q[:], inp.diagnosis[:]
    n = q.shape[0]
    stopping = s.stop_tick >= 0
    held = 0
    for j in range(n):
        if s.braked_at[j] < 0.0 and _actuator_fault(diag, j):
            s.braked_at[j] = tick
            out.brake[j] = 1.0
            out.mode[j] = ACC_SAFE_STOP if stopping else ACC_BRAKING
        # no new hold once stopping: the reference's halt is final
        ready = s.braked_at[j] >= 0.0 and tick >= s.braked_at[j] + p.brake_ticks
        if ready and out.hold[j] < 0.0 and not stopping:
            out.hold[j] = tick
            out.hold_angle[j] = q[j]
            out.mode[j] = ACC_HELD
            s.restart = 1
        if out.hold[j] >= 0.0:
            held += 1
    if not stopping and held >= p.max_held:
        out.stop = p.stop_time
        s.stop_tick = tick
        for j in range(n):
            out.mode[j] = ACC_SAFE_STOP
    if s.stop_tick >= 0 and tick >= s.stop_tick + p.stop_ticks:
        for j in range(n):  # at rest: the brakes hold the arm
            out.brake[j] = 1.0
            if s.braked_at[j] < 0.0:
                s.braked_at[j] = tick


@njit(cache=True)
def _allocate(clock, inp, state, params, out):
    for j in range(inp.tau.shape[0]):
        braked = state.braked_at[j] >= 0.0  # its drive is given up: no torque, no adaptation
        out.tau_sent[j] = 0.0 if braked else inp.tau[j]
        out.enabled[j] = 0.0 if braked else 1.0


class BrakeHold(Supervisor):
    """Brake and hold every joint diagnosed with an actuator fault; a safe stop when
    ``max_held`` joints are held (module docstring)."""

    params: ClassVar[dict[str, Param]] = {
        "max_held": Param("integer", 2, minimum=1, doc="this many joints held: a safe stop"),
        "stop_time": Param("number", 0.3, positive=True, doc="the safe stop's halt [s]"),
    }
    constants: ClassVar[dict[str, Field]] = {
        "brake_ticks": Field((), "tick", "from a brake command until it surely holds", "int64"),
        "stop_ticks": Field((), "tick", "the safe stop's halt", "int64"),
    }
    state: ClassVar[dict[str, Field]] = {
        "braked_at": Field(unit="tick", doc="tick the brake was commanded (−1: none)", init=-1.0),
        "stop_tick": Field((), "tick", "tick the safe stop began (−1: none)", "int64", -1),
        "restart": Field((), "–", "1: the residual restarts next tick", "int64"),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "on_diagnosis": ("q", "diagnosis"),
        "allocate": ("tau",),
    }
    on_read = staticmethod(_on_read)
    on_diagnosis = staticmethod(_on_diagnosis)
    allocate = staticmethod(_allocate)

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        tc = nominal.control_period
        # the plant holds the brake brake_delay after the command, a step after it sees it
        self.brake_ticks = math.ceil(nominal.brake_delay / tc) + 1
        stop_time = params.get("stop_time", self.params["stop_time"].default)
        self.stop_ticks = math.ceil(stop_time / tc)

    def setup(self, params: Any, state: Any) -> None:
        params.brake_ticks = self.brake_ticks
        params.stop_ticks = self.stop_ticks
