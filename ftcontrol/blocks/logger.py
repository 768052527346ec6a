"""The logger: one row per physics step of everything a run's result holds.

It is the recorder, on the simulator's side: it reads the truth (MuJoCo's state, the drives'
output) beside the controller's signals. Row k: column 0 the time, then one block of n columns
per name in :data:`LOG_BLOCKS` (block b of joint j at column 1 + b·n + j), then one column
"reachable".
"""

from __future__ import annotations

from numba import njit

from ftcontrol.blocks.plant import IX_ACT, IX_ADR, PL_CTRL, PL_GEAR, PL_K, PL_ROK, PL_TPEAK, PL_VMAX

LOG_BLOCKS = (
    "q",
    "qd",
    "q_meas",
    "qd_est",
    "tau_cmd",
    "tau_applied",
    "saturated",
    "phi_hat",
    "residual",
    "q_ref",
    "diagnosis",
    "detected_step",
    "diagnosis_param",
    "mode",
)
(
    L_Q,
    L_QD,
    L_QMEAS,
    L_QDEST,
    L_TAU_CMD,
    L_TAU_APPLIED,
    L_SAT,
    L_PHI,
    L_RESIDUAL,
    L_QREF,
    L_DIAG,  # the diagnosis held for the joint: fault code (0: none)
    L_DIAG_DET,  # the physics step its detection began (−1: none)
    L_DIAG_PARAM,  # its parameter
    L_MODE,  # what the supervisor does for the joint (ACC_* code)
    L_REACHABLE,  # not a block: the single columns after them
) = range(len(LOG_BLOCKS) + 1)
L_REFMODE = L_REACHABLE + 1  # the reference's mode (MODE_* of ftcontrol.blocks.reference)


def log_width(n: int) -> int:
    """Columns of the log (see :func:`log_columns`)."""
    return 1 + L_REACHABLE * n + 2


def log_columns(n: int) -> dict[str, slice]:
    """Column slice of each logged quantity."""
    cols: dict[str, slice] = {"t": slice(0, 1)}
    for b, name in enumerate(LOG_BLOCKS):
        cols[name] = slice(1 + b * n, 1 + (b + 1) * n)
    cols["reachable"] = slice(1 + L_REACHABLE * n, 2 + L_REACHABLE * n)
    cols["ref_mode"] = slice(2 + L_REACHABLE * n, 3 + L_REACHABLE * n)
    return cols


@njit(cache=True)
def log_drive_output(k, act_force, pl, idx, log):
    """The drives' output of step k − 1, known once MuJoCo has stepped it."""
    if k == 0:
        return
    n = pl.shape[1]
    c_sat = 1 + L_SAT * n
    for j in range(n):
        f = act_force[idx[IX_ACT, j]]
        log[k - 1, 1 + L_TAU_APPLIED * n + j] = f * pl[PL_GEAR, j]
        if abs(f) >= pl[PL_TPEAK, j] * (1.0 - 1e-9):
            log[k - 1, c_sat + j] = 1.0


@njit(cache=True)
def log_row(k, dt, sd, qvel, pl, idx, q, v, tau, masses, residual, q_ref, reachable, ref_mode,
            diag, mode, log):  # fmt: skip
    """Row k: the state at the start of step k, the command held during it, and the diagnosis
    table and the supervisor's modes after this step's tick."""
    n = pl.shape[1]
    c_sat = 1 + L_SAT * n
    log[k, 0] = k * dt
    for j in range(n):
        log[k, 1 + L_Q * n + j] = sd[idx[IX_ADR, j]]
        log[k, 1 + L_QD * n + j] = qvel[j]
        log[k, 1 + L_QMEAS * n + j] = q[j]
        log[k, 1 + L_QDEST * n + j] = v[j]
        log[k, 1 + L_TAU_CMD * n + j] = tau[j]
        # driver voltage v = (R/K) τ_m + K ω_m beyond its clamp: voltage-saturated
        volt = pl[PL_ROK, j] * pl[PL_CTRL, j] + pl[PL_K, j] * pl[PL_GEAR, j] * qvel[j]
        if abs(volt) > pl[PL_VMAX, j]:
            log[k, c_sat + j] = 1.0
        log[k, 1 + L_PHI * n + j] = masses[j]
        log[k, 1 + L_RESIDUAL * n + j] = residual[j]
        log[k, 1 + L_QREF * n + j] = q_ref[j]
        done = diag[j, 1] >= 0.0  # DG_DIAGNOSED
        log[k, 1 + L_DIAG * n + j] = diag[j, 2] if done else 0.0  # DG_TYPE
        log[k, 1 + L_DIAG_DET * n + j] = diag[j, 0] if done else -1.0  # DG_DETECTED
        log[k, 1 + L_DIAG_PARAM * n + j] = diag[j, 3] if done else 0.0  # DG_PARAM
        log[k, 1 + L_MODE * n + j] = mode[j]
    log[k, 1 + L_REACHABLE * n] = reachable
    log[k, 2 + L_REACHABLE * n] = ref_mode
