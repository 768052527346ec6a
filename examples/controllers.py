"""Two user-written controllers, run from a scenario by import path.

* :class:`SlidingMode` — a sliding-mode law with a boundary layer, in Numba (so that the whole
  closed loop still runs as a native MuJoCo callback):
  s = ė + Λ e, τ = M̂(q)(q̈_d + Λ ė) + K tanh(s/φ) + K_v s, with M̂ the nominal mass matrix.
* :class:`PythonPD` — PD with a feed-forward of the nominal inverse dynamics, in plain Python:
  τ = M̂(q_d) q̈_d + V̂m(q_d, q̇_d) q̇_d + K_p e + K_d ė. Simple to write and to debug; the
  loop then runs a Python callback (see the README for the cost per step).

Both see only what the protocol gives them: the measurements, the reference, the nominal
model (``self.nominal``) and their own state.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks import Controller, Nominal, Param
from ftcontrol.dynamics.analytic import AnalyticDynamics
from ftcontrol.dynamics.planar import mass_matrix

# SlidingMode's state: one row each, one column per joint
S_L, S_LC, S_M, S_IZZ, S_ARM, S_LAMBDA, S_K, S_KV, S_PHI, S_SCRATCH = range(10)


@njit(cache=True)
def _sliding_compute(k, t, q, v, q_ref, qd_ref, qdd_ref, state, tau):
    n = q.shape[0]
    M = state[S_SCRATCH : S_SCRATCH + n]
    mass_matrix(state[S_L], state[S_LC], state[S_M], state[S_IZZ], state[S_ARM], q, M)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            a_j = qdd_ref[j] + state[S_LAMBDA, j] * (qd_ref[j] - v[j])
            acc += M[i, j] * a_j
        s = (qd_ref[i] - v[i]) + state[S_LAMBDA, i] * (q_ref[i] - q[i])
        tau[i] = acc + state[S_K, i] * math.tanh(s / state[S_PHI, i]) + state[S_KV, i] * s


class SlidingMode(Controller):
    """Sliding mode with a boundary layer on the nominal model (Numba)."""

    params: ClassVar[dict[str, Param]] = {
        "lambda": Param("vector", required=True, positive=True, doc="Λ [1/s]"),
        "k": Param("vector", required=True, positive=True, doc="switching gain K [N·m]"),
        "kv": Param("vector", 0.0, minimum=0.0, doc="linear gain on s [N·m·s/rad]"),
        "boundary": Param("vector", 0.05, positive=True, doc="boundary layer φ [rad/s]"),
    }
    compute = staticmethod(_sliding_compute)

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        p, n = nominal.params, nominal.n
        st = np.zeros((S_SCRATCH + n, n))
        st[S_L], st[S_LC], st[S_M], st[S_IZZ], st[S_ARM] = (
            p.length, p.com, p.mass, p.izz, p.armature,
        )  # fmt: skip
        st[S_LAMBDA], st[S_K] = params["lambda"], params["k"]
        st[S_KV], st[S_PHI] = params["kv"], params["boundary"]
        self._state = st

    def state(self) -> np.ndarray:
        return self._state


class PythonPD(Controller):
    """PD with the nominal inverse dynamics as feed-forward, in plain Python."""

    params: ClassVar[dict[str, Param]] = {
        "kp": Param("vector", required=True, positive=True, doc="K_p [N·m/rad]"),
        "kd": Param("vector", required=True, positive=True, doc="K_d [N·m·s/rad]"),
    }

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        self.model = AnalyticDynamics(nominal.params)
        self.kp, self.kd = params["kp"], params["kd"]

    def compute(self, k, t, q, v, q_ref, qd_ref, qdd_ref, state, tau) -> np.ndarray:
        ff = self.model.inverse_dynamics(q_ref, qd_ref, qdd_ref)
        return ff + self.kp * (q_ref - q) + self.kd * (qd_ref - v)
