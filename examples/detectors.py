"""User-written detectors, run from a scenario by import path: two small tests for locked joints.

:class:`StallDetector` — a stall test.

Joint j is diagnosed **locked** when, over the last ``window`` seconds, its measured angle moved
less than ``stop`` while its reference moved more than 5 ``stop`` and its command pushed after
the reference harder than ``fraction`` of the drive's limit, for ``confirm`` ticks in a row.
Its statistic (the residual the figures show) is the command pushing a joint that does not
move [N·m], compared with θ = fraction · N τ_peak. It knows nothing of the other fault types:
a deliberately small detector, to show the protocol (Numba, so that the loop stays native).

:class:`TrackingDetector` — a tracking-error test. Its statistic is the tracking error
|e_j| = |q_d,j − q_j| [rad], against θ_j (``theta``). Joint j is diagnosed **locked** at its
angle when |e_j| > θ_j while its speed estimate stays below ``still`` for ``confirm`` ticks in a
row; a diagnosed joint that then moves faster than ``still`` for ``confirm`` ticks was not
locked: the diagnosis is withdrawn. θ must sit above the controller's own error while a joint
is slow (the tracking is worst where the reference turns round): measured 4.9 mrad on the
SCARA's nominal run, 0.2 mrad with examples/spatial.py:Passivity on the 7-DOF arm.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks import (
    F_LOCK,
    Detector,
    Field,
    Nominal,
    Param,
    diagnose,
    diagnosed,
    withdraw,
)

H = 64  # ring buffer length [ticks]: the longest window


@njit(cache=True)
def _update(clock, inp, state, params, out):
    s, p, tick = state, params, clock.tick
    for j in range(inp.q.shape[0]):
        s.hq[tick % H, j] = inp.q[j]
        s.href[tick % H, j] = inp.q_ref[j]
        out.residual[j] = 0.0
        if tick < p.ticks or diagnosed(out.diagnosis[:], j):
            continue
        lo = hi = inp.q[j]
        for i in range(1, p.ticks + 1):
            lo = min(lo, s.hq[(tick - i) % H, j])
            hi = max(hi, s.hq[(tick - i) % H, j])
        moved = inp.q_ref[j] - s.href[(tick - p.ticks) % H, j]
        # held still while the reference moves away and the drive pushes after it
        if hi - lo < p.stop and abs(moved) > 5.0 * p.stop and moved * inp.tau_sent[j] > 0.0:
            out.residual[j] = abs(inp.tau_sent[j])
        if out.residual[j] > p.theta[j]:
            s.count[j] += 1.0
            if s.count[j] >= p.confirm:
                diagnose(out, clock, j, F_LOCK, inp.q[j])
        else:
            s.count[j] = 0.0


class StallDetector(Detector):
    """Diagnoses a lock from a stall: angle still, reference moving, drive pushing."""

    params: ClassVar[dict[str, Param]] = {
        "window": Param("number", 0.01, positive=True, doc="stall window [s]"),
        "stop": Param("number", 1e-4, positive=True, doc="a joint moving less has stopped [rad]"),
        "fraction": Param("number", 0.1, positive=True, doc="push, as a fraction of N τ_peak"),
        "confirm": Param("integer", 5, minimum=1, doc="ticks in a row"),
    }
    constants: ClassVar[dict[str, Field]] = {
        "theta": Field(unit="N·m", doc="the thresholds θ"),
        "ticks": Field((), "tick", "the window in control ticks", "int64"),
    }
    state: ClassVar[dict[str, Field]] = {
        "hq": Field((H, "n"), "rad", "the last H measured angles"),
        "href": Field((H, "n"), "rad", "the last H references"),
        "count": Field(unit="tick", doc="ticks in a row beyond θ"),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"update": ("q", "q_ref", "tau_sent")}
    residual_unit = "N·m"
    update = staticmethod(_update)

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        self.ticks = math.ceil(params["window"] / nominal.control_period)
        if self.ticks >= H:
            raise ValueError(f"window {params['window']} s is more than {H - 1} control periods")
        limit = np.where(np.isfinite(nominal.torque_limit), nominal.torque_limit, 1e3)
        self.thresholds = params["fraction"] * limit

    def setup(self, params: Any, state: Any) -> None:
        params.theta = self.thresholds
        params.ticks = max(2, self.ticks)


@njit(cache=True)
def _tracking_update(clock, inp, state, params, out):
    for j in range(inp.q.shape[0]):
        out.residual[j] = abs(inp.q_ref[j] - inp.q[j])
        still = abs(inp.v[j]) < params.still
        if diagnosed(out.diagnosis[:], j):
            # a locked joint does not move: count the ticks it does, to withdraw the lock
            hit = not still
        else:
            hit = still and out.residual[j] > params.theta[j]
        state.count[j] = state.count[j] + 1.0 if hit else 0.0
        if state.count[j] >= params.confirm:
            state.count[j] = 0.0
            if diagnosed(out.diagnosis[:], j):
                withdraw(out, j)
            else:
                diagnose(out, clock, j, F_LOCK, inp.q[j])  # its parameter: the lock angle


class TrackingDetector(Detector):
    """Diagnoses a lock from the tracking error of a joint that has stopped (module docstring)."""

    params: ClassVar[dict[str, Param]] = {
        "theta": Param("vector", 0.01, positive=True, doc="threshold θ on |q_d − q| [rad]"),
        "still": Param("number", 0.01, positive=True, doc="a joint slower is still [rad/s]"),
        "confirm": Param("integer", 5, minimum=1, doc="ticks in a row"),
    }
    state: ClassVar[dict[str, Field]] = {"count": Field(unit="tick", doc="ticks in a row")}
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"update": ("q", "v", "q_ref")}
    residual_unit = "rad"
    update = staticmethod(_tracking_update)

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        theta = params.get("theta", self.params["theta"].default)
        # the scenario gives (n,); a caller of the Python API may give one number
        self.thresholds = np.broadcast_to(np.asarray(theta, dtype=float), (nominal.n,)).copy()
