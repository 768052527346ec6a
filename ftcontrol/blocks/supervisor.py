"""The bundled supervisor: what the fault-tolerant controller does about a diagnosis.

* a **lock** (the first one): the reference is recomputed around the locked joint
  (:func:`ftcontrol.blocks.reference.switch_to_lock`) and that joint's drive is given up;
* a **loss of effectiveness** k̂: the command to that joint is divided by max(k̂, 0.2) (≤ 5×);
* an **encoder bias** b̂: b̂ is subtracted from the joint's readings from then on
  (:func:`ftcontrol.blocks.sensors.rebase`), and the detector's observer restarts.

With ``reconfiguration.enabled = false`` it does nothing: the classic controller.
It acts on the diagnosis table, the measurements and the nominal model only.

State: ``(S, I)`` — S float64 rows ``SU_*`` (one column per joint), I int64 entries ``SI_*``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ftcontrol.blocks.protocol import (
    DG_DIAGNOSED,
    DG_PARAM,
    DG_TYPE,
    F_ENCODER_BIAS,
    F_LOCK,
    F_LOSS_OF_EFFECTIVENESS,
    Nominal,
    Supervisor,
)
from ftcontrol.blocks.reference import switch_to_lock
from ftcontrol.blocks.sensors import rebase

SU_HANDLED, SU_COMP, SU_K, SU_ROWS = range(4)  # diagnosis step acted on; compensate; k̂
SI_ENABLED, SI_LOCKED, SI_ROWS = range(3)  # reconfigure at all; the joint given up (−1)


@njit(cache=True)
def _new(diag, S, j):
    """Whether joint j has a diagnosis the supervisor has not acted on yet (and mark it)."""
    step = diag[j, DG_DIAGNOSED]
    if step < 0.0 or step == S[SU_HANDLED, j]:
        return False
    S[SU_HANDLED, j] = step
    return True


@njit(cache=True)
def _on_read(k, tick, diag, state, est):
    S, I = state
    rebased = 0.0
    if I[SI_ENABLED] == 0:
        return rebased
    for j in range(diag.shape[0]):
        if diag[j, DG_TYPE] == F_ENCODER_BIAS and _new(diag, S, j):
            rebase(est, j, diag[j, DG_PARAM])
            rebased = 1.0
    return rebased


@njit(cache=True)
def _on_diagnosis(k, tick, q, v, diag, state, ref, row):
    S, I = state
    if I[SI_ENABLED] == 0:
        return
    ref_f, ref_i = ref
    for j in range(diag.shape[0]):
        if not _new(diag, S, j):
            continue
        kind = diag[j, DG_TYPE]
        if kind == F_LOCK and I[SI_LOCKED] < 0:
            I[SI_LOCKED] = j
            switch_to_lock(ref_f, ref_i, j, q, v, tick, row)
        elif kind == F_LOSS_OF_EFFECTIVENESS:
            S[SU_COMP, j] = 1.0
            S[SU_K, j] = diag[j, DG_PARAM]


@njit(cache=True)
def _allocate(tau, enabled, state):
    S, I = state
    lj = I[SI_LOCKED]
    if lj >= 0:  # the locked joint's drive is given up: no torque, no adaptation from it
        tau[lj] = 0.0
        enabled[lj] = 0.0
    for j in range(tau.shape[0]):
        if S[SU_COMP, j] > 0.5:
            tau[j] /= max(S[SU_K, j], 0.2)  # compensate the lost gain (≤ 5×)


class Reconfigure(Supervisor):
    """The bundled supervisor (the module docstring); its parameters are the
    ``[reconfiguration]`` table's ``enabled`` (the reference's own keys go to the reference)."""

    kind = "reconfigure"

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        n = nominal.n
        S = np.zeros((SU_ROWS, n))
        S[SU_HANDLED] = -1.0
        I = np.zeros(SI_ROWS, dtype=np.int64)
        I[SI_ENABLED] = int(params.get("enabled", True))
        I[SI_LOCKED] = -1
        self._state = (S, I)

    on_read = staticmethod(_on_read)
    on_diagnosis = staticmethod(_on_diagnosis)
    allocate = staticmethod(_allocate)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._state

    @property
    def locked_joint(self) -> int:
        """The joint given up (−1: none)."""
        return int(self._state[1][SI_LOCKED])
