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
from typing import ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks import DG_DETECTED, DG_DIAGNOSED, DG_PARAM, DG_TYPE, Detector, Nominal, Param
from ftcontrol.blocks.protocol import F_LOCK

H = 64  # ring buffer length [ticks]: the longest window
R_THETA, R_STOP, R_COUNT, R_HQ = 0, 1, 2, 3  # rows; then H rows of q, H rows of q_ref
I_WINDOW, I_CONFIRM = 0, 1


@njit(cache=True)
def _update(k, tick, q, v, q_ref, tau, masses, rebased, diag, residual, state):
    W, I = state
    n = q.shape[0]
    m = I[I_WINDOW]
    for j in range(n):
        W[R_HQ + tick % H, j] = q[j]
        W[R_HQ + H + tick % H, j] = q_ref[j]
    for j in range(n):
        residual[j] = 0.0
        if tick < m or diag[j, DG_DIAGNOSED] >= 0.0:
            continue
        lo = hi = q[j]
        for i in range(1, m + 1):
            x = W[R_HQ + (tick - i) % H, j]
            lo = min(lo, x)
            hi = max(hi, x)
        moved = q_ref[j] - W[R_HQ + H + (tick - m) % H, j]
        # held still while the reference moves away and the drive pushes after it
        if hi - lo < W[R_STOP, j] and abs(moved) > 5.0 * W[R_STOP, j] and moved * tau[j] > 0.0:
            residual[j] = abs(tau[j])
        if residual[j] > W[R_THETA, j]:
            W[R_COUNT, j] += 1.0
            if W[R_COUNT, j] >= I[I_CONFIRM]:
                diag[j, DG_DETECTED] = k
                diag[j, DG_DIAGNOSED] = k
                diag[j, DG_TYPE] = F_LOCK
                diag[j, DG_PARAM] = q[j]
        else:
            W[R_COUNT, j] = 0.0


class StallDetector(Detector):
    """Diagnoses a lock from a stall: angle still, reference moving, drive pushing."""

    params: ClassVar[dict[str, Param]] = {
        "window": Param("number", 0.01, positive=True, doc="stall window [s]"),
        "stop": Param("number", 1e-4, positive=True, doc="a joint moving less has stopped [rad]"),
        "fraction": Param("number", 0.1, positive=True, doc="push, as a fraction of N τ_peak"),
        "confirm": Param("integer", 5, minimum=1, doc="ticks in a row"),
    }
    update = staticmethod(_update)

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        n = nominal.n
        ticks = math.ceil(params["window"] / nominal.control_period)
        if ticks >= H:
            raise ValueError(f"window {params['window']} s is more than {H - 1} control periods")
        limit = np.where(np.isfinite(nominal.torque_limit), nominal.torque_limit, 1e3)
        self.thresholds = params["fraction"] * limit
        W = np.zeros((R_HQ + 2 * H, n))
        W[R_THETA] = self.thresholds
        W[R_STOP] = params["stop"]
        I = np.array([max(2, ticks), params["confirm"]], dtype=np.int64)
        self._state = (W, I)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._state
