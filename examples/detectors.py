"""A user-written detector, run from a scenario by import path: a stall test for locked joints.

Joint j is diagnosed **locked** when, over the last ``window`` seconds, its measured angle moved
less than ``stop`` while its reference moved more than 5 ``stop`` and its command pushed after
the reference harder than ``fraction`` of the drive's limit, for ``confirm`` ticks in a row.
Its statistic (the residual the figures show) is the command pushing a joint that does not
move [N·m], compared with θ = fraction · N τ_peak. It knows nothing of the other fault types:
a deliberately small detector, to show the protocol (Numba, so that the loop stays native).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks import F_LOCK, Detector, Field, Nominal, Param, diagnose, diagnosed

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
