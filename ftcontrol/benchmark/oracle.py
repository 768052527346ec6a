"""What the truth says about a benchmark run: when each fault became visible, and whether a
safe stop was needed. Only the benchmark's scoring reads this; no deciding block sees it.

**Visibility.** The plant gives out one kind of signal: its encoders' readings y (rad, one per
joint). A fault is *visible* at the first instant t ≥ t_f at which the readings of the faulty
run differ from those of its *reference run* on some joint by more than that encoder's floor

    |y_i(t) − y_ref,i(t)| > c_i + 3 σ_i,

with c_i one count of the encoder at the joint, 2π / (counts · N) (:attr:`DriveParams
.encoder_resolution`; 0 for ideal sensors) and σ_i the scenario's reading noise. The
reference run is the same draw with only the faults that came before this one (for the first
fault: the paired fault-free run). Both runs share their seed, hence their noise draws, so the
difference holds the fault's effect alone: an actuator fault's torque deficit
|τ_applied − τ_healthy| shows there once it has moved a joint (its own, or another through the
coupling) by more than the floor; a sensor fault's reading error shows at once (a bias) or as
the joint moves (a frozen reading).

This is an oracle: it knows the healthy plant's exact response to the same history. A
detector sees the readings and its own commands; until t_v every reading lies within one
count plus three standard deviations of the healthy one, so a detection before t_v rests on
evidence no larger than the encoder's own floor (a guess, or a false alarm that happened to
land on the faulty joint). The floor is per sample: a filter averaging many noisy samples
could in principle resolve less than 3σ, never less than the count of a noise-free encoder.

**A needed stop.** A safe stop is *needed* when no stretch of the rest of the desired tool
path, from the stop on, stays for :data:`REJOIN_MIN_S` in the set the arm can reach with its
held joints (a path that leaves that set for a while and comes back can be waited for at its
boundary and rejoined; stopping then gives the rest of the task up): the held joints are those
a fault leaves without
a working drive or reading (:data:`MUST_HOLD`: a lock holds itself; a free-swinging or stuck
drive and a frozen encoder leave a joint that nothing can servo, so continuing means braking
it), and those whose brake the supervisor engaged on a joint that truly had a fault. A
weakened drive or a biased encoder still serves its joint, and a brake on a healthy joint is
the method's own choice: neither excuses a stop. The check is numerical
inverse kinematics of the true model's tool point on the joints left free, within their
ranges, along the path sampled every :data:`PATH_SAMPLE_S` (warm-started along the path, with
restarts before a point is declared out of reach).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

#: Fault types after which a joint must be held to go on (see the module).
MUST_HOLD = ("lock", "free_swing", "stuck", "encoder_frozen")
#: A path point counts as out of reach beyond this distance of the arm's best [m].
REACH_TOLERANCE_M = 0.002
#: A stretch of the path that stays in reach this long [s] can be waited for and rejoined: a
#: stop is needed only when none of the rest of the path is such a stretch.
REJOIN_MIN_S = 0.2
#: The desired path is checked at this spacing after a stop [s].
PATH_SAMPLE_S = 0.02
#: Noise standard deviations a reading's difference must exceed, besides one count.
NOISE_SIGMAS = 3.0
#: Damped least-squares inverse kinematics: iterations a point, damping [m], restarts.
IK_ITERATIONS = 60
IK_DAMPING = 1e-3
IK_RESTARTS = 6


def reading_floor(scenario: Mapping[str, Any], arm: Any) -> np.ndarray:
    """One encoder count plus :data:`NOISE_SIGMAS` σ of each joint's reading [rad], (n,):
    the smallest difference of two readings that is not the sensor's own (see the module)."""
    from ftcontrol.drives import DriveParams

    sensors = scenario.get("sensors", {})
    n = arm.n
    sigma = np.broadcast_to(np.asarray(sensors.get("noise_std", 0.0), dtype=float), (n,))
    if sensors.get("kind", "encoder") == "ideal" or not sensors.get("quantize", True):
        count = np.zeros(n)
    else:
        count = np.nan_to_num(DriveParams.from_model(arm).encoder_resolution, nan=0.0)
    return count + NOISE_SIGMAS * sigma


def visible_at(
    t: np.ndarray,
    y: np.ndarray,
    t_ref: np.ndarray,
    y_ref: np.ndarray,
    t_fault: float,
    floor: np.ndarray,
) -> float | None:
    """When a fault at ``t_fault`` [s] became visible [s] (see the module), or None.

    Args:
        t, y: The faulty run's times [s] (T,) and readings [rad] (T, n).
        t_ref, y_ref: Its reference run's (the same times, perhaps fewer rows if it ended
            early: the comparison stops where either does).
        t_fault: The fault's onset [s].
        floor: :func:`reading_floor` [rad], (n,).
    """
    rows = min(len(t), len(t_ref))
    k = int(np.searchsorted(t[:rows], t_fault - 1e-12))
    if k >= rows:
        return None
    # a strict excess, with a relative margin: quantised readings differ by whole counts
    excess = np.abs(y[k:rows] - y_ref[k:rows]) > floor * (1.0 + 1e-9) + 1e-15
    hit = np.flatnonzero(np.any(excess, axis=1))
    return float(t[k + hit[0]]) if len(hit) else None


def held_joints(result: Any, t_stop: float) -> list[int]:
    """The joints (0-based) held at ``t_stop`` [s] in truth: those with a fault of
    :data:`MUST_HOLD`, and those the supervisor braked while they truly had a fault (see the
    module)."""
    from ftcontrol.blocks.protocol import ACC_BRAKING, ACC_HELD

    k = min(int(np.searchsorted(result.t, t_stop - 1e-12)), len(result.t) - 1)
    held = set()
    for f in result.faults:
        ended = f.get("duration") is not None and f["time"] + f["duration"] <= t_stop
        if f["time"] > t_stop or ended:
            continue
        if f["type"] in MUST_HOLD:
            held.add(int(f["joint"]))
        elif len(result.mode) and result.mode[k, f["joint"]] in (ACC_BRAKING, ACC_HELD):
            held.add(int(f["joint"]))
    return sorted(held)


class ToolReach:
    """The tool point of an arm's true model with some joints held: what it can reach.

    Args:
        arm: The :class:`ftcontrol.arm.Arm` (its compiled model is not written to).
        planar: Compare in the plane (x, y) only, as a planar arm's results do.
    """

    def __init__(self, arm: Any, planar: bool) -> None:
        self.arm = arm
        self.m = arm.model
        self.d = mujoco.MjData(self.m)
        self.n = arm.n
        self.qadr = self.m.jnt_qposadr[: self.n].copy()
        self.dadr = self.m.jnt_dofadr[: self.n].copy()
        limited = self.m.jnt_limited[: self.n].astype(bool)
        rng = self.m.jnt_range[: self.n]
        self.lo = np.where(limited, rng[:, 0], -np.inf)
        self.hi = np.where(limited, rng[:, 1], np.inf)
        self.site = arm.end_effector_site
        self.dims = 2 if planar else 3
        self._jac = np.zeros((3, self.m.nv))

    def tool(self, q: np.ndarray) -> np.ndarray:
        """Tool point [m] (dims,) at joint angles ``q`` [rad] (n,)."""
        self.d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.site, : self.dims].copy()

    def _solve(
        self, q: np.ndarray, free: np.ndarray, target: np.ndarray
    ) -> tuple[np.ndarray, float]:
        q = q.copy()
        err = np.inf
        for _ in range(IK_ITERATIONS):
            self.d.qpos[self.qadr] = q
            mujoco.mj_kinematics(self.m, self.d)
            mujoco.mj_comPos(self.m, self.d)
            e = target - self.d.site_xpos[self.site, : self.dims]
            err = float(np.linalg.norm(e))
            if err < 1e-5:
                break
            mujoco.mj_jacSite(self.m, self.d, self._jac, None, self.site)
            J = self._jac[: self.dims][:, self.dadr[free]]
            step = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING**2 * np.eye(self.dims), e)
            q[free] = np.clip(q[free] + step, self.lo[free], self.hi[free])
        return q, err

    def path_reach(
        self,
        q0: np.ndarray,
        held: Sequence[int],
        targets: np.ndarray,
        seed: int = 0,
    ) -> tuple[bool, float]:
        """Whether every target [m] (K, dims) is within :data:`REACH_TOLERANCE_M` of the tool
        with the ``held`` joints at their angles in ``q0`` [rad] (n,), and the largest
        distance left [m] (:meth:`reach_errors`)."""
        errs = self.reach_errors(q0, held, targets, seed)
        worst = float(errs.max()) if len(errs) else 0.0
        return worst <= REACH_TOLERANCE_M, worst

    def reach_errors(
        self,
        q0: np.ndarray,
        held: Sequence[int],
        targets: np.ndarray,
        seed: int = 0,
    ) -> np.ndarray:
        """The distance [m] (K,) the tool is left from each target [m] (K, dims) with the
        ``held`` joints at their angles in ``q0`` [rad] (n,). Warm-started from point to
        point; a point missed from there gets :data:`IK_RESTARTS` restarts from seeded random
        angles within the ranges."""
        free = np.array([j for j in range(self.n) if j not in set(held)], dtype=int)
        if len(free) == 0:
            tip = self.tool(q0)
            return np.array([float(np.linalg.norm(tip - x)) for x in targets])
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self.lo), self.lo, -np.pi)
        hi = np.where(np.isfinite(self.hi), self.hi, np.pi)
        q = np.asarray(q0, dtype=float).copy()
        errs = np.zeros(len(targets))
        for i, x in enumerate(targets):
            q_new, err = self._solve(q, free, x)
            for _ in range(IK_RESTARTS if err > REACH_TOLERANCE_M else 0):
                start = q.copy()
                start[free] = rng.uniform(lo[free], hi[free])
                q_try, e_try = self._solve(start, free, x)
                if e_try < err:
                    q_new, err = q_try, e_try
                if err <= REACH_TOLERANCE_M:
                    break
            errs[i] = err
            q = q_new
        return errs


def stop_needed(result: Any, t_stop: float, arm: Any) -> tuple[bool, float, list[int]]:
    """Whether nothing of the path from ``t_stop`` [s] on is within what the arm with its
    held joints reaches (:func:`held_joints`, at their true angles then): a path that leaves
    the reach for a while and comes back can be waited for and rejoined. (needed, largest
    distance left [m], held joints)."""
    held = held_joints(result, t_stop)
    k = min(int(np.searchsorted(result.t, t_stop - 1e-12)), len(result.t) - 1)
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else PATH_SAMPLE_S
    every = max(1, round(PATH_SAMPLE_S / dt))
    # the desired path to the end of the scenario, not to the end of the (stopped) rows
    targets = np.asarray(result.x_des)[k::every]
    reach = ToolReach(arm, planar=np.shape(result.x)[1] == 2)
    errs = reach.reach_errors(np.asarray(result.q[k]), held, targets, seed=int(result.seed))
    worst = float(errs.max()) if len(errs) else 0.0
    longest = _longest_run(errs <= REACH_TOLERANCE_M)
    span = (longest - 1) * PATH_SAMPLE_S  # [s] from its first sample to its last
    return longest == 0 or span < REJOIN_MIN_S - 1e-9, worst, held


def _longest_run(mask: np.ndarray) -> int:
    """The most consecutive True entries of ``mask``."""
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


def path_in_reach(result: Any, t_from: float, arm: Any) -> tuple[np.ndarray | None, list[int]]:
    """Which rows of ``result`` from ``t_from`` [s] on had their desired tool point within
    what the arm reaches with the joints held in truth at the end of the run
    (:func:`held_joints`, at their true angles then), (rows,) bool, each row judged by the
    path sample (every :data:`PATH_SAMPLE_S`) at or before it; None when no joint is held
    (every row is in reach). And the held joints."""
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    held = held_joints(result, t_end)
    if not held:
        return None, held
    k = min(int(np.searchsorted(result.t, t_from - 1e-12)), len(result.t) - 1)
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else PATH_SAMPLE_S
    every = max(1, round(PATH_SAMPLE_S / dt))
    targets = np.asarray(result.x_des)[k : len(result.t) : every]
    reach = ToolReach(arm, planar=np.shape(result.x)[1] == 2)
    errs = reach.reach_errors(np.asarray(result.q[-1]), held, targets, seed=int(result.seed))
    rows = len(result.t) - k
    return np.repeat(errs <= REACH_TOLERANCE_M, every)[:rows], held
