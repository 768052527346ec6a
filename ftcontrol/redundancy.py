"""Redundancy resolution for fault tolerance: the same Cartesian path, through configurations
from which a lock of any single joint leaves as much of the rest of the path reachable as
possible.

Before any fault the 3R arm has one spare degree of freedom along a planar path: the absolute
angle φ = q1 + q2 + q3 of its last link. Given the path x_d(t) and φ(t), the joint angles follow
in closed form (2R inverse kinematics of the wrist w = x_d − l3 e^{iφ}, on the base trajectory's
elbow branch). The paper's joint trajectory fixes one φ_base(t). :class:`LockTolerantTrajectory`
replaces it by φ_base(t) + δ(t), δ a smooth spline of a few coefficients that starts at rest at
zero (the arm starts where the paper's does), chosen to maximise the **path survival**

    S = mean over joints j and lock times t_l of the fraction of the path after t_l that the
        arm reaches with joint j locked at q_j(t_l) (at least ``margin`` inside; ftcontrol.reach)

minus penalties for leaving the joint ranges and for accelerations beyond 1.5 times the base
trajectory's, by a seeded cross-entropy search. q̇, q̈ come from second-order differences
(``np.gradient``) of the closed-form q on a 1 ms grid; the path is followed exactly (FK(q) = x_d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftcontrol.reach import reach_margins
from ftcontrol.trajectory import Trajectory, cartesian_reference

#: Lock times of the survival objective: this many, evenly over the run.
LOCK_TIMES = 24
#: Path points per second used by the objective.
PATH_RATE = 50.0


def _ik(l: np.ndarray, x: np.ndarray, phi: np.ndarray, elbow: float) -> np.ndarray:
    """Joint angles (T, 3) putting the tool at x (T, 2) with link 3 at absolute angle φ (T,)."""
    w = x - l[2] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    r2 = np.sum(w * w, axis=1)
    c2 = np.clip((r2 - l[0] ** 2 - l[1] ** 2) / (2 * l[0] * l[1]), -1.0, 1.0)
    q2 = elbow * np.arccos(c2)
    q1 = np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(l[1] * np.sin(q2), l[0] + l[1] * np.cos(q2))
    q = np.stack([q1, q2, phi - q1 - q2], axis=1)
    return np.unwrap(q, axis=0)


def _derivatives(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """q̇, q̈ by 5-point central differences (one-sided near the ends)."""
    return np.gradient(q, dt, axis=0, edge_order=2), np.gradient(
        np.gradient(q, dt, axis=0, edge_order=2), dt, axis=0, edge_order=2
    )


def survival(l: np.ndarray, q: np.ndarray, x: np.ndarray, t: np.ndarray, margin: float) -> float:
    """Mean over joints and :data:`LOCK_TIMES` lock times of the fraction of the later path
    within reach (``margin`` inside) of the arm with that joint locked there."""
    step = max(1, round(1.0 / (PATH_RATE * (t[1] - t[0]))))
    xs = x[::step]
    idx = np.linspace(0, len(t) - 1, LOCK_TIMES + 2)[1:-1].astype(int)
    total = 0.0
    for k in idx:
        later = xs[k // step :]
        for j in range(3):
            m = reach_margins(l, j, q[k, j], later[:, 0], later[:, 1])[0]
            total += float(np.mean(m >= margin))
    return total / (3 * len(idx))


@dataclass(frozen=True)
class LockTolerantTrajectory:
    """The base trajectory's Cartesian path through lock-tolerant configurations.

    Args:
        base: A 3-joint trajectory; its image x_d(t) = FK(q_base(t)) is the path.
        lengths: Link lengths [m], (3,).
        ranges: Joint ranges [rad], (3, 2), kept with a 0.1 rad margin.
        knots: Spline knots of δ(t) (the search's dimension).
        margin: Reach margin [m] of the survival objective.
        seed: Seed of the search.
        dt: Grid step [s].
    """

    base: Trajectory
    lengths: np.ndarray
    ranges: np.ndarray
    knots: int = 5
    margin: float = 0.005
    seed: int = 0
    dt: float = 0.001

    def __post_init__(self) -> None:
        l = np.asarray(self.lengths, dtype=float)
        if len(l) != 3:
            raise ValueError(f"lock-tolerant redundancy needs a 3-joint arm, got {len(l)} links")
        t = np.arange(0.0, self.base.duration + 0.5 * self.dt, self.dt)
        qb, qbd, qbdd = self.base.evaluate(t)
        x = cartesian_reference(l, qb, qbd, qbdd)[0]
        phi_b = qb.sum(axis=1)
        elbow = 1.0 if np.mean(qb[:, 1]) >= 0 else -1.0
        acc_base = float(np.max(np.abs(qbdd)))
        lo, hi = np.asarray(self.ranges)[:, 0] + 0.1, np.asarray(self.ranges)[:, 1] - 0.1
        s = t / t[-1]
        centres = np.linspace(0.0, 1.0, self.knots + 1)[1:]
        width = 1.0 / self.knots
        # smooth bumps that vanish with their first two derivatives at s = 0
        ramp = np.clip(s / width, 0.0, 1.0) ** 3 * (
            10 - 15 * np.clip(s / width, 0, 1) + 6 * np.clip(s / width, 0, 1) ** 2
        )
        basis = np.stack([ramp * np.exp(-0.5 * ((s - c) / width) ** 2) for c in centres], axis=1)

        def build(c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            q = _ik(l, x, phi_b + basis @ c, elbow)
            qd, qdd = _derivatives(q, self.dt)
            return q, qd, qdd

        def score(c: np.ndarray) -> float:
            q, _, qdd = build(c)
            pen = np.sum(np.maximum(q - hi, 0) + np.maximum(lo - q, 0)) * self.dt
            pen += max(0.0, float(np.max(np.abs(qdd))) / (1.5 * acc_base) - 1.0)
            return survival(l, q, x, t, self.margin) - 10.0 * pen

        rng = np.random.default_rng(self.seed)
        mean, std = np.zeros(self.knots), np.full(self.knots, 0.8)
        best, best_score = mean.copy(), score(mean)
        for _ in range(12):
            pop = mean + std * rng.standard_normal((24, self.knots))
            scores = np.array([score(c) for c in pop])
            elite = pop[np.argsort(scores)[-6:]]
            mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02
            if scores.max() > best_score:
                best, best_score = pop[int(np.argmax(scores))], float(scores.max())
        q, qd, qdd = build(best)
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_table", (q, qd, qdd))
        object.__setattr__(self, "coefficients", best)
        object.__setattr__(self, "survival", survival(l, q, x, t, self.margin))
        object.__setattr__(self, "base_survival", survival(l, qb, x, t, self.margin))

    @property
    def n(self) -> int:
        return 3

    @property
    def times(self) -> np.ndarray:
        """The grid [s] the trajectory was resolved on (and its survival measured on)."""
        return self._t

    @property
    def duration(self) -> float:
        return self.base.duration

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self._t[0], self._t[-1])
        return tuple(  # type: ignore[return-value]
            np.stack([np.interp(t, self._t, col[:, j]) for j in range(3)], axis=1)
            for col in self._table
        )
