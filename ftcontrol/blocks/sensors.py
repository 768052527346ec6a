"""Sensors: the encoders (on the plant's side) and the speed estimate (on the controller's).

The boundary of what the controller may know runs through this module:

* :func:`read_encoders` is the physical sensor, on the **plant's** side: it reads the true
  joint angle from MuJoCo's ``jointpos`` sensor and applies what the sensor does to it — the
  injected sensor faults (a bias, a frozen reading), white noise from a seeded table, and the
  quantisation to whole counts. Its state ``enc`` holds those faults: the simulator's truth.
  Its outputs are the readings y [rad] and, for ``ideal`` sensors, the exact speed w [rad/s]
  (an ideal tachometer).
* :func:`estimate` is signal conditioning on the **controller's** side: it subtracts the
  supervisor's correction (a diagnosed bias) and estimates the speed from the difference
  quotient through a first-order filter. Its state ``est`` is the controller's.

Layouts (float64, one column per joint): ``enc`` rows ``EN_*``; ``est`` rows ``ES_*``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks.protocol import Estimator, Field, Nominal

# -- encoder state (plant side) -------------------------------------------------------------
(
    EN_RES,  # resolution at the joint [rad] (0: not quantised)
    EN_NOISY,  # 1: an encoder (noise, counts); 0: an ideal sensor (exact angle and speed)
    EN_BIAS,  # injected bias [rad] (the truth)
    EN_FROZEN_ON,  # 1: the reading is frozen (the truth)
    EN_FROZEN_VAL,  # the frozen reading [rad] (NaN until latched at the first tick after)
    EN_ROWS,
) = range(6)

# -- speed estimator state (controller side) ------------------------------------------------
(
    ES_Q,  # conditioned angle q [rad]
    ES_QPREV,  # previous conditioned angle [rad]
    ES_V,  # estimated speed [rad/s]
    ES_VPREV,  # the speed estimate before the last update [rad/s]
    ES_CORR,  # correction subtracted from the reading (a diagnosed bias) [rad]
    ES_ALPHA,  # pole of the filter exp(−2π f_c T_c) [–]
    ES_TC,  # control period [s]
    ES_IDEAL,  # 1: take the sensor's exact speed w
    ES_ROWS,
) = range(9)


def encoder_state(n: int, resolution: np.ndarray, noisy: bool) -> np.ndarray:
    """A healthy encoder state, (EN_ROWS, n)."""
    enc = np.zeros((EN_ROWS, n))
    enc[EN_RES] = resolution
    enc[EN_NOISY] = 1.0 if noisy else 0.0
    enc[EN_FROZEN_VAL] = np.nan
    return enc


def estimator_state(n: int, control_period: float, cutoff: float, ideal: bool) -> np.ndarray:
    """The speed estimator's initial state, (ES_ROWS, n)."""
    est = np.zeros((ES_ROWS, n))
    est[ES_ALPHA] = math.exp(-2.0 * math.pi * cutoff * control_period)
    est[ES_TC] = control_period
    est[ES_IDEAL] = 1.0 if ideal else 0.0
    return est


@njit(cache=True)
def read_encoders(sd, qvel, adr, noise, enc, y, w):
    """One reading of every encoder (plant side).

    Args:
        sd, qvel: MuJoCo's ``sensordata`` and ``qvel`` (the truth).
        adr: Address of each joint's ``jointpos`` sensor in ``sd``, (n,) int.
        noise: This step's white noise [rad], (n,).
        enc: Encoder state (module docstring), (EN_ROWS, n).
        y: Output, readings [rad], (n,).
        w: Output, the exact speed [rad/s] (n,) (what an ``ideal`` sensor gives).
    """
    n = y.shape[0]
    for j in range(n):
        x = sd[adr[j]] + enc[EN_BIAS, j]
        if enc[EN_NOISY, j] > 0.5:
            x += noise[j]
            res = enc[EN_RES, j]
            if res > 0.0:
                x = res * math.floor(x / res + 0.5)
        if enc[EN_FROZEN_ON, j] > 0.5:
            if math.isnan(enc[EN_FROZEN_VAL, j]):
                enc[EN_FROZEN_VAL, j] = x  # the reading at the fault, from then on
            x = enc[EN_FROZEN_VAL, j]
        y[j] = x
        w[j] = qvel[j]


@njit(cache=True)
def estimate(tick, y, w, est):
    """Conditioned angle and speed estimate from the readings (controller side), in ``est``.

    q = y − correction; v̂ ← α v̂ + (1 − α)(q − q_prev)/T_c (0 at the first tick), or v̂ = w for
    ideal sensors.

    Args:
        tick: Control tick.
        y: Readings [rad], (n,); w: exact speed [rad/s], (n,) (used by ideal sensors only).
        est: Estimator state, (ES_ROWS, n).
    """
    n = y.shape[0]
    for j in range(n):
        x = y[j] - est[ES_CORR, j]
        est[ES_VPREV, j] = est[ES_V, j]
        if est[ES_IDEAL, j] > 0.5:
            est[ES_V, j] = w[j]
        else:
            raw_v = 0.0 if tick == 0 else (x - est[ES_QPREV, j]) / est[ES_TC, j]
            a = est[ES_ALPHA, j]
            est[ES_V, j] = a * est[ES_V, j] + (1.0 - a) * raw_v
        est[ES_QPREV, j] = x
        est[ES_Q, j] = x


@njit(cache=True)
def rebase(est, j, offset):
    """Subtract ``offset`` [rad] from joint j's readings from now on, as if it always had been:
    the previous angle is corrected too, and the speed estimate goes back to its value before
    the step (so that the step leaves no spike)."""
    est[ES_CORR, j] += offset
    est[ES_QPREV, j] -= offset
    est[ES_V, j] = est[ES_VPREV, j]


@njit(cache=True)
def _estimate_hook(clock, inp, state, params, out):
    """The ``estimate`` hook: a new correction of the readings (``inp.correction``, from the
    supervisor) restarts the difference (:func:`rebase`), then :func:`estimate`."""
    e, applied = state.e[:], state.applied[:]
    n = e.shape[1]
    for j in range(n):
        c = inp.correction[j]
        if c != applied[j]:
            rebase(e, j, c - applied[j])
            applied[j] = c
    estimate(clock.tick, inp.y[:], inp.w[:], e)
    for j in range(n):
        out.q[j] = e[ES_Q, j]
        out.v[j] = e[ES_V, j]


class SpeedEstimator(Estimator):
    """The bundled speed estimator (:func:`estimate`): a first-order filtered difference of
    the conditioned angle, or the sensors' exact speed when they are ideal."""

    kind = "filtered_difference"
    estimate = staticmethod(_estimate_hook)
    reads: ClassVar[dict[str, tuple[str, ...]]] = {"estimate": ("y", "w", "correction")}
    state: ClassVar[dict[str, Field]] = {
        "e": Field((ES_ROWS, "n"), "mixed", "rows ES_*"),
        "applied": Field(("n",), "rad", "the correction applied so far"),
    }

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        self._e = estimator_state(
            nominal.n, nominal.control_period, nominal.velocity_cutoff, nominal.ideal_sensors
        )

    def setup(self, params: Any, state: Any) -> None:
        state["e"] = self._e
