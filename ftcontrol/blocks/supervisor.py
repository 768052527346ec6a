"""The bundled supervisor: what the fault-tolerant controller does about each diagnosis.

Every diagnosis of the detector's table is acted on when it appears, followed when its
parameter is refined, and undone when the detector withdraws it:

* **lock** (any joint, any number of them): the joint's drive is given up and it is held
  (``out.hold``: the reference re-plans around every held joint). On a joint that gravity can
  move (:func:`gravity_moves`: an axis not vertical, or below one that is not) its brake is
  commanded too: a joint that lost its drive at the top of its swing looks locked for a
  moment, and without its drive it would fall; braking a joint that truly locked changes
  nothing. A brake stays: a withdrawn or renamed diagnosis does not release it (while the
  brake holds, nothing the controller sees tells whether the drive works). On a joint gravity
  cannot move, withdrawn: the drive is given back and the reference re-planned without it;
* **free swing**, **stuck**: the joint can no longer follow its command: its brake is commanded
  (the lock equality, engaged by the plant ``brake_delay`` later); from then on it is held like
  a lock;
* **loss of effectiveness** k̂: the command to the joint is divided by max(k̂, 0.2) (≤ 5×),
  with the detector's refined k̂ as it comes;
* **encoder bias** b̂: b̂ is subtracted from the joint's readings (the observer restarts);
* **encoder frozen**: nothing the controller sees tells where the joint is: its brake is
  commanded and the arm is brought to a **safe stop**;
* **safe stop**, also when the task is no longer feasible — the path's target has stayed out
  of reach of the arm with its held joints for ``stop_after`` (two locks on a 3R arm, one on a
  2R) with nothing of the path ahead back in reach (``rejoin`` is −1: the reference's
  look-ahead found no reachable point left):
  every joint comes to rest along a quintic within ``stop_time`` (longer when a joint is
  fast: peak deceleration ≤ ``stop_acceleration``), then every brake is commanded. While
  the path is out of reach only for a while (``rejoin`` ≥ 0), it waits: the reference
  holds at the boundary of the reach and rejoins the path where it comes back.

With ``enabled = false`` it does nothing: the classic controller. It acts on the diagnosis
table, the measurements, the reference and the nominal data sheets only. What it does for each
joint is written in ``mode`` (:data:`ftcontrol.blocks.ACCOMMODATIONS`), logged with the run.

It commands the other blocks only through its outputs (``brake``, ``hold``, ``hold_angle``,
``stop``, ``mode``, ``correction``, ``restart``, ``tau_sent``, ``enabled``). State record: ``S``
float64 rows ``SU_*`` (one column per joint), ``I`` int64 entries ``SI_*``, ``C`` the halt's
settings ``SC_*``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks.protocol import (
    ACC_BRAKING,
    ACC_COMPENSATED,
    ACC_HELD,
    ACC_NONE,
    ACC_SAFE_STOP,
    DG_DIAGNOSED,
    DG_PARAM,
    DG_TYPE,
    F_ENCODER_BIAS,
    F_ENCODER_FROZEN,
    F_FREE_SWING,
    F_LOCK,
    F_LOSS_OF_EFFECTIVENESS,
    F_NONE,
    F_STUCK,
    Field,
    Nominal,
    Param,
    Supervisor,
)

(
    SU_HANDLED,  # diagnosis step acted on (−1: none)
    SU_TYPE,  # fault code acted on (F_NONE: none)
    SU_K,  # k̂ in use (a loss of effectiveness)
    SU_BIAS,  # correction applied to the readings [rad]
    SU_HOLD_AT,  # tick from which the commanded brake holds (−1: none)
    SU_MODE,  # ACC_* of the joint
    SU_BRAKE,  # 1: brake commanded
    SU_GRAVITY,  # 1: gravity can move the joint (a lock diagnosis brakes it)
    SU_ROWS,
) = range(9)
(
    SI_ENABLED,  # reconfigure at all
    SI_BRAKE_TICKS,  # control ticks from a brake command until it surely holds
    SI_STOP_AFTER,  # ticks out of reach before a safe stop
    SI_UNREACH,  # consecutive ticks out of reach
    SI_STOP_TICK,  # tick the safe stop began (−1: none)
    SI_STOP_END,  # tick its halt ends (every brake is then commanded)
    SI_RESTART,  # 1: the residuals restart next tick (the loop was reconfigured)
    SI_ROWS,
) = range(8)
(
    SC_STOP_TIME,  # shortest halt [s]
    SC_STOP_ACC,  # largest deceleration of a halt [rad/s²]
    SC_TC,  # control period [s]
    SC_ROWS,
) = range(4)


@njit(cache=True)
def _on_read(clock, inp, state, params, out):
    S, I = state.S[:], state.I[:]
    diag = inp.diagnosis[:]
    tick = clock.tick
    rebased = 1.0 if I[SI_RESTART] == 1 else 0.0
    I[SI_RESTART] = 0
    if I[SI_STOP_TICK] >= 0 and tick >= I[SI_STOP_END]:
        # a safe stop has ended, every brake holds the arm: the brakes, not the drives, carry
        # its weight, so a residual of the drives' model means nothing; it is held at zero
        rebased = 1.0
    if I[SI_ENABLED] == 1:
        for j in range(diag.shape[0]):
            step = diag[j, DG_DIAGNOSED]
            if diag[j, DG_TYPE] == F_ENCODER_BIAS and step >= 0.0 and step != S[SU_HANDLED, j]:
                S[SU_HANDLED, j] = step
                S[SU_TYPE, j] = F_ENCODER_BIAS
                S[SU_MODE, j] = ACC_COMPENSATED
                out.correction[j] = diag[j, DG_PARAM]  # the estimator subtracts it from now on
                S[SU_BIAS, j] = diag[j, DG_PARAM]
                rebased = 1.0
    out.restart = rebased


@njit(cache=True)
def _start_stop(S, I, C, q, v, tick, out):
    """Bring the arm to rest: T = max(stop_time, 1.5 max|v| / stop_acceleration)."""
    if I[SI_STOP_TICK] >= 0:
        return
    vmax = 0.0
    for j in range(q.shape[0]):
        vmax = max(vmax, abs(v[j]))
    T = max(C[SC_STOP_TIME], 1.5 * vmax / C[SC_STOP_ACC])
    out.stop = T  # the reference halts (final)
    I[SI_STOP_TICK] = tick
    I[SI_STOP_END] = tick + math.ceil(T / C[SC_TC])
    for j in range(q.shape[0]):
        S[SU_MODE, j] = ACC_SAFE_STOP
        out.mode[j] = ACC_SAFE_STOP


@njit(cache=True)
def _undo(S, I, j, out):
    """Undo what was done for joint j's diagnosis (it was withdrawn or changed)."""
    acted = S[SU_TYPE, j]
    if S[SU_BRAKE, j] > 0.5:
        return  # a brake stays: the joint is held whatever the new evidence says
    if acted == F_LOCK:
        out.hold[j] = -1.0  # the reference re-plans without it
        I[SI_RESTART] = 1
    S[SU_TYPE, j] = F_NONE
    S[SU_K, j] = 1.0
    if S[SU_MODE, j] != ACC_SAFE_STOP:
        S[SU_MODE, j] = ACC_NONE


@njit(cache=True)
def _hold(out, j, tick, angle):
    """Hold joint j at ``angle`` [rad] from this tick: the reference re-plans around it."""
    out.hold[j] = tick
    out.hold_angle[j] = angle


@njit(cache=True)
def _on_diagnosis(clock, inp, state, params, out):
    S, I, C = state.S[:], state.I[:], state.C[:]
    q, v, diag = inp.q[:], inp.v[:], inp.diagnosis[:]
    tick = clock.tick
    n = diag.shape[0]
    if I[SI_ENABLED] == 0:
        return
    stopping = I[SI_STOP_TICK] >= 0
    for j in range(n):
        if stopping:
            break  # a safe stop is final: later diagnoses change nothing
        step = diag[j, DG_DIAGNOSED]
        code = diag[j, DG_TYPE] if step >= 0.0 else F_NONE
        if code == F_ENCODER_BIAS:
            continue  # acted on in on_read, before the speed estimate
        acted = S[SU_TYPE, j]
        if code == acted and (code == F_NONE or step == S[SU_HANDLED, j]):
            if code == F_LOSS_OF_EFFECTIVENESS:
                S[SU_K, j] = diag[j, DG_PARAM]  # the refined estimate
            continue
        if acted != F_NONE:
            _undo(S, I, j, out)
        S[SU_HANDLED, j] = step
        if code == F_NONE or S[SU_BRAKE, j] > 0.5:
            continue
        S[SU_TYPE, j] = code
        if code == F_LOCK:
            if not stopping:
                _hold(out, j, tick, q[j])
            S[SU_MODE, j] = ACC_HELD
            I[SI_RESTART] = 1
            if S[SU_GRAVITY, j] > 0.5:
                S[SU_BRAKE, j] = 1.0  # held already: no second re-plan when it engages
        elif code == F_FREE_SWING or code == F_STUCK or code == F_ENCODER_FROZEN:
            S[SU_BRAKE, j] = 1.0
            S[SU_HOLD_AT, j] = tick + I[SI_BRAKE_TICKS]
            S[SU_MODE, j] = ACC_BRAKING
            if code == F_ENCODER_FROZEN:
                _start_stop(S, I, C, q, v, tick, out)
                stopping = True
        elif code == F_LOSS_OF_EFFECTIVENESS:
            S[SU_K, j] = diag[j, DG_PARAM]
            S[SU_MODE, j] = ACC_COMPENSATED
    held = 0
    for j in range(n):  # a commanded brake holds: re-plan around the held joint
        if S[SU_HOLD_AT, j] >= 0.0 and tick >= S[SU_HOLD_AT, j]:
            S[SU_HOLD_AT, j] = -1.0
            if not stopping:
                _hold(out, j, tick, q[j])
                S[SU_MODE, j] = ACC_HELD
            I[SI_RESTART] = 1
        if out.hold[j] >= 0.0:
            held += 1
    # the task is no longer feasible: stop, unless the path comes back into reach later (the
    # reference then holds at the boundary of the reach and rejoins the path where it returns)
    if held > 0 and inp.reachable < 0.5:
        if inp.rejoin < 0.0:  # nothing of the path ahead comes back into reach
            I[SI_UNREACH] += 1
    else:
        I[SI_UNREACH] = 0
    if not stopping and I[SI_UNREACH] >= I[SI_STOP_AFTER]:
        _start_stop(S, I, C, q, v, tick, out)
    if I[SI_STOP_TICK] >= 0 and tick >= I[SI_STOP_END]:
        for j in range(n):  # at rest: every brake holds the arm
            S[SU_BRAKE, j] = 1.0
    for j in range(n):
        out.brake[j] = S[SU_BRAKE, j]
        out.mode[j] = S[SU_MODE, j]


@njit(cache=True)
def _allocate(clock, inp, state, params, out):
    S = state.S[:]
    for j in range(inp.tau.shape[0]):
        t = inp.tau[j]
        held = S[SU_TYPE, j] == F_LOCK or S[SU_BRAKE, j] > 0.5
        if held:  # a held joint's drive is given up: no torque, no adaptation from it
            t = 0.0
            out.enabled[j] = 0.0
        elif S[SU_TYPE, j] == F_LOSS_OF_EFFECTIVENESS:
            t /= max(S[SU_K, j], 0.2)  # compensate the lost gain (≤ 5×)
        out.tau_sent[j] = t


def gravity_moves(model: Any, n: int) -> np.ndarray:
    """Which joints gravity can move, from the nominal ``MjModel``, (n,) bool: joint j when
    its axis can tilt — it or an axis before it is not vertical at ``qpos0`` (a vertical axis
    stays vertical as vertical axes turn, and gravity has no moment about it) — and the links
    it carries are not balanced on it at every pose: balanced means that each of their
    centres of mass lies on its axis and every joint they hold turns about that same line (a
    last wrist joint with a symmetric flange). No gravity: none.

    Args:
        model: The nominal compiled model (:attr:`Nominal.model`), whose first ``n`` joints
            are the arm's hinges, base to tip.
        n: Number of the arm's joints.
    """
    import mujoco

    g = np.asarray(model.opt.gravity, dtype=float)
    norm = float(np.linalg.norm(g))
    if norm == 0.0:
        return np.zeros(n, dtype=bool)
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    tilted = np.logical_or.accumulate(np.abs(d.xaxis[:n] @ (g / norm)) < 1.0 - 1e-9)

    def off_axis(j: int, points: np.ndarray) -> bool:
        lever = np.cross(points - d.xanchor[j], d.xaxis[j])
        return bool(np.any(np.linalg.norm(np.atleast_2d(lever), axis=1) > 1e-9))  # [m]

    out = np.zeros(n, dtype=bool)
    for j in range(n):
        root = model.jnt_bodyid[j]
        carried = [b for b in range(model.nbody) if _descends(model, b, root)]
        masses = [b for b in carried if model.body_mass[b] > 0.0]
        held = [k for k in range(model.njnt) if k != j and model.jnt_bodyid[k] in carried]
        unbalanced = off_axis(j, d.xipos[masses]) if masses else False
        for k in held:  # a joint it carries that turns about another line moves its links
            same_line = np.linalg.norm(np.cross(d.xaxis[k], d.xaxis[j])) < 1e-9
            unbalanced = unbalanced or not same_line or off_axis(j, d.xanchor[k])
        out[j] = tilted[j] and unbalanced
    return out


def _descends(model: Any, body: int, root: int) -> bool:
    """``body`` is ``root`` or one of its descendants in ``model``'s tree."""
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return root == 0


class Reconfigure(Supervisor):
    """The bundled supervisor (the module docstring); its parameters are the
    ``[reconfiguration]`` table's (the reference's own keys go to the reference)."""

    kind = "reconfigure"
    params: ClassVar[dict[str, Param]] = {
        "enabled": Param("bool", True, doc="reconfigure at all (false: the classic controller)"),
        "stop_after": Param(
            "number",
            0.05,
            positive=True,
            doc="out of reach this long, nothing ahead back in reach: a safe stop [s]",
        ),
        "stop_time": Param("number", 0.2, positive=True, doc="shortest safe-stop halt [s]"),
        "stop_acceleration": Param(
            "number", 40.0, positive=True, doc="largest deceleration of a halt [rad/s²]"
        ),
    }

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        n = nominal.n
        get = {k: p.default for k, p in self.params.items()} | dict(params)
        tc = nominal.control_period
        S = np.zeros((SU_ROWS, n))
        S[SU_HANDLED] = -1.0
        S[SU_K] = 1.0
        S[SU_HOLD_AT] = -1.0
        S[SU_GRAVITY] = gravity_moves(nominal.model, n)
        I = np.zeros(SI_ROWS, dtype=np.int64)
        I[SI_ENABLED] = int(get["enabled"])
        # the plant holds the brake brake_delay after the command, a step after it sees it
        I[SI_BRAKE_TICKS] = math.ceil(nominal.brake_delay / tc) + 1
        I[SI_STOP_AFTER] = max(1, round(get["stop_after"] / tc))
        I[SI_STOP_TICK] = -1
        I[SI_STOP_END] = -1
        C = np.zeros(SC_ROWS)
        C[SC_STOP_TIME] = get["stop_time"]
        C[SC_STOP_ACC] = get["stop_acceleration"]
        C[SC_TC] = tc
        self._arrays = {"S": S, "I": I, "C": C}

    on_read = staticmethod(_on_read)
    on_diagnosis = staticmethod(_on_diagnosis)
    allocate = staticmethod(_allocate)
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "on_read": ("diagnosis",),
        "on_diagnosis": ("q", "v", "diagnosis", "reachable", "rejoin"),
        "allocate": ("tau",),
    }
    state: ClassVar[dict[str, Field]] = {
        "S": Field((SU_ROWS, "n"), "mixed", "rows SU_*: what it did for each joint"),
        "I": Field((SI_ROWS,), "–", "entries SI_*", "int64"),
        "C": Field((SC_ROWS,), "mixed", "entries SC_*: the halt's settings"),
    }

    def setup(self, params: Any, state: Any) -> None:
        for name, a in self._arrays.items():
            state[name] = a
