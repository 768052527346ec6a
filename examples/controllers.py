"""Two user-written controllers for the planar arms, run from a scenario by import path.

* :class:`SlidingMode` — a sliding-mode law with a boundary layer, in Numba (so that the whole
  closed loop still runs as a native MuJoCo callback):
  s = ė + Λ e, τ = M̂(q)(q̈_d + Λ ė) + K tanh(s/φ) + K_v s, with M̂ the nominal mass matrix.
* :class:`PythonPD` — PD with a feed-forward of the nominal inverse dynamics, in plain Python:
  τ = M̂(q_d) q̈_d + V̂m(q_d, q̇_d) q̇_d + K_p e + K_d ė. Simple to write and to debug; the
  loop then runs a Python callback (see the README for the cost per step).

Both see only what the protocol gives them: the signals they read, the nominal model
(``self.nominal``), their parameters and their own state. For any arm (spatial ones too),
see :mod:`examples.spatial`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from numba import njit

from ftcontrol.blocks import Controller, Field, Nominal, Param
from ftcontrol.dynamics.analytic import AnalyticDynamics
from ftcontrol.dynamics.planar import mass_matrix


@njit(cache=True)
def _sliding_compute(clock, inp, state, params, out):
    p = params
    q, v = inp.q[:], inp.v[:]
    n = q.shape[0]
    M = state.M[:]
    mass_matrix(p.l[:], p.lc[:], p.m[:], p.izz[:], p.arm[:], q, M)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            a_j = inp.qdd_ref[j] + p.lambda_[j] * (inp.qd_ref[j] - v[j])
            acc += M[i, j] * a_j
        s = (inp.qd_ref[i] - v[i]) + p.lambda_[i] * (inp.q_ref[i] - q[i])
        out.tau[i] = acc + p.k[i] * math.tanh(s / p.boundary[i]) + p.kv[i] * s


class SlidingMode(Controller):
    """Sliding mode with a boundary layer on the nominal model (Numba)."""

    params: ClassVar[dict[str, Param]] = {
        "lambda": Param("vector", required=True, positive=True, doc="Λ [1/s]"),
        "k": Param("vector", required=True, positive=True, doc="switching gain K [N·m]"),
        "kv": Param("vector", 0.0, minimum=0.0, doc="linear gain on s [N·m·s/rad]"),
        "boundary": Param("vector", 0.05, positive=True, doc="boundary layer φ [rad/s]"),
    }
    constants: ClassVar[dict[str, Field]] = {
        "l": Field(unit="m", doc="link lengths"),
        "lc": Field(unit="m", doc="COM distances"),
        "m": Field(unit="kg", doc="link masses"),
        "izz": Field(unit="kg·m²", doc="link inertias about their COM"),
        "arm": Field(unit="kg·m²", doc="armatures"),
    }
    state: ClassVar[dict[str, Field]] = {"M": Field(("n", "n"), "kg·m²", "M̂(q), scratch")}
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "compute": ("q", "v", "q_ref", "qd_ref", "qdd_ref")
    }
    compute = staticmethod(_sliding_compute)

    def setup(self, params: Any, state: Any) -> None:
        p = self.nominal.params
        if p is None:
            raise ValueError("SlidingMode uses the planar equations: a planar arm only")
        params.l, params.lc, params.m, params.izz, params.arm = (
            p.length, p.com, p.mass, p.izz, p.armature,
        )  # fmt: skip


class PythonPD(Controller):
    """PD with the nominal inverse dynamics as feed-forward, in plain Python."""

    params: ClassVar[dict[str, Param]] = {
        "kp": Param("vector", required=True, positive=True, doc="K_p [N·m/rad]"),
        "kd": Param("vector", required=True, positive=True, doc="K_d [N·m·s/rad]"),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "compute": ("q", "v", "q_ref", "qd_ref", "qdd_ref")
    }

    def __init__(self, nominal: Nominal, params: dict) -> None:
        super().__init__(nominal, params)
        self.model = AnalyticDynamics(nominal.params)

    def compute(self, clock, inp, state, params, out) -> None:
        ff = self.model.inverse_dynamics(inp.q_ref, inp.qd_ref, inp.qdd_ref)
        out.tau[:] = ff + params.kp * (inp.q_ref - inp.q) + params.kd * (inp.qd_ref - inp.v)
