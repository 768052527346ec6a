"""Cross-checks of the dynamics: hand-derived vs Pinocchio vs MuJoCo vs finite differences.

:func:`verify_arm` evaluates every check at many seeded random states and returns data
(:class:`CheckResult`); the CLI and the tests read it. A check compares a quantity a against a
reference b at every state and reports

* ``max_abs`` = max over states of ‖a − b‖_∞,
* ``max_rel`` = max over states of ‖a − b‖_∞ / s, where s is the reference's own scale
  (‖b‖_∞, or for a quantity that must vanish, the scale of the terms that cancel),

and passes when ``max_rel ≤ tol``. The tolerance is 1e-9 for closed forms against each other
(they agree to ~1e-15: double-precision round-off on O(1) sums); the finite-difference checks use
a 5-point stencil with step h = 1e-3 rad, whose truncation error h⁴|f⁽⁵⁾|/30 ≈ 3e-14 and
rounding error ≈ ε/h ≈ 2e-13 (relative) also sit far below 1e-9.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ftcontrol.arm import Arm, load_arm
from ftcontrol.dynamics.analytic import AnalyticDynamics
from ftcontrol.dynamics.mjdyn import MujocoDynamics
from ftcontrol.dynamics.pinocchio import PinocchioDynamics
from ftcontrol.errors import FtcontrolError, ModelStructureError, NotPlanarChainError
from ftcontrol.kinematics import forward_kinematics, jacobian
from ftcontrol.params import joint_damping

#: Relative tolerance of every check (see the module docstring for why it is safe).
TOL = 1e-9
#: Finite-difference step [rad] of the 5-point stencil.
FD_STEP = 1e-3
#: Energy check: zero torque, no friction, RK4 at this step [s] for this long [s].
ENERGY_DT, ENERGY_T = 1e-4, 2.0
#: Allowed relative drift of total energy in that run: RK4's error is O(dt⁴) per unit time,
#: ~1e-12 of the energy on the planar arms; 1e-9 leaves room without hiding a real leak (a
#: missing Coriolis term or a wrong armature shows up at 1e-3 or more and does not shrink
#: with the step). On a stiffer arm (fast wrist joints) RK4's own drift exceeds 1e-9: the check
#: then also passes when the drift falls at least ENERGY_CONVERGENCE times as the step halves
#: (measured about 8–16×: the integrator's error, not the dynamics').
ENERGY_TOL = 1e-9
ENERGY_CONVERGENCE = 4.0


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check on one model."""

    model: str
    name: str
    description: str
    max_abs: float
    max_rel: float
    tol: float
    passed: bool
    n_states: int
    skipped: str | None = None


@dataclass
class VerifyReport:
    """All checks of one ``verify`` run."""

    seed: int
    n_states: int
    checks: list[CheckResult] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """True when no check that ran failed."""
        return all(c.passed for c in self.checks if c.skipped is None)

    def to_dict(self) -> dict:
        """Plain data, for ``--json``."""
        return {
            "seed": self.seed,
            "n_states": self.n_states,
            "passed": self.passed,
            "checks": [asdict(c) for c in self.checks],
        }

    def to_json(self) -> str:
        """The report as JSON text."""
        return json.dumps(self.to_dict(), indent=2)

    def to_table(self) -> str:
        """The report as an aligned text table."""
        head = ("model", "check", "max abs err", "max rel err", "tol", "result")
        rows = [head]
        for c in self.checks:
            if c.skipped is not None:
                rows.append((c.model, c.name, "-", "-", "-", f"skipped: {c.skipped}"))
            else:
                rows.append(
                    (
                        c.model,
                        c.name,
                        f"{c.max_abs:.2e}",
                        f"{c.max_rel:.2e}",
                        f"{c.tol:.0e}",
                        "pass" if c.passed else "FAIL",
                    )
                )
        widths = [max(display_width(r[i]) for r in rows) for i in range(len(head))]
        lines = [
            "  ".join(v + " " * (w - display_width(v)) for v, w in zip(r, widths, strict=True))
            for r in rows
        ]
        lines.insert(1, "  ".join("-" * w for w in widths))
        verdict = "all checks pass" if self.passed else "SOME CHECKS FAIL"
        lines.append(f"\n{verdict} ({self.n_states} random states per check, seed {self.seed})")
        return "\n".join(lines)


def display_width(text: str) -> int:
    """Columns ``text`` takes on a terminal: a combining mark (the dot of q̇) takes none, a
    wide character two."""
    import unicodedata

    return sum(
        0 if unicodedata.combining(c) else 2 if unicodedata.east_asian_width(c) in "WF" else 1
        for c in text
    )


@dataclass
class _States:
    q: np.ndarray
    qd: np.ndarray
    Q: np.ndarray
    Qd: np.ndarray
    qdd: np.ndarray


def _random_states(arm: Arm, n_states: int, rng: np.random.Generator) -> _States:
    n = arm.n
    m = arm.model
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.pi)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.pi)
    return _States(
        q=rng.uniform(lo, hi, (n_states, n)),
        qd=rng.uniform(-3.0, 3.0, (n_states, n)),
        Q=rng.uniform(-3.0, 3.0, (n_states, n)),
        Qd=rng.uniform(-20.0, 20.0, (n_states, n)),
        qdd=rng.uniform(-20.0, 20.0, (n_states, n)),
    )


def _fd(f: Callable[[float], np.ndarray], h: float = FD_STEP) -> np.ndarray:
    """Derivative at 0 of a function of one real by the 5-point central stencil."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


class _Checker:
    def __init__(self, model: str, n_states: int) -> None:
        self.model = model
        self.n_states = n_states
        self.results: list[CheckResult] = []

    def compare(
        self,
        name: str,
        description: str,
        pairs: Sequence[tuple[np.ndarray, np.ndarray]]
        | Sequence[tuple[np.ndarray, np.ndarray, float]],
        tol: float = TOL,
    ) -> None:
        """Record a check from (a, b) or (a, b, scale) per state; scale defaults to ‖b‖_∞."""
        max_abs = 0.0
        max_rel = 0.0
        for item in pairs:
            a, b = np.asarray(item[0]), np.asarray(item[1])
            scale = float(item[2]) if len(item) == 3 else float(np.max(np.abs(b)))
            err = float(np.max(np.abs(a - b)))
            max_abs = max(max_abs, err)
            max_rel = max(max_rel, err / max(scale, np.finfo(float).tiny) if err else 0.0)
        self.results.append(
            CheckResult(
                self.model,
                name,
                description,
                max_abs,
                max_rel,
                tol,
                bool(np.isfinite(max_rel) and max_rel <= tol),
                len(pairs),
            )
        )

    def skip(self, name: str, description: str, reason: str) -> None:
        self.results.append(
            CheckResult(self.model, name, description, np.nan, np.nan, TOL, True, 0, reason)
        )


def _energy_drift(
    arm: Arm, mass_matrix: Callable[[np.ndarray], np.ndarray] | None = None, dt: float = ENERGY_DT
) -> tuple[float, float]:
    """Max |E(t) − E(0)| [J] and E(0) [J] with zero torque and no friction (RK4).

    With ``mass_matrix`` (the hand-derived M) the energy is ½ q̇ᵀ M(q) q̇ along MuJoCo's
    trajectory, so the check fails if that M is not the one MuJoCo's motion conserves;
    otherwise it is MuJoCo's own ``energy`` (kinetic + potential).
    """
    m = arm.model.__copy__()
    m.dof_damping[:] = 0.0
    m.dof_frictionloss[:] = 0.0
    m.actuator_damping[:] = 0.0
    m.actuator_dampingpoly[:] = 0.0
    m.opt.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_ACTUATION | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    )
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = dt
    d = mujoco.MjData(m)
    rng = np.random.default_rng(12345)
    d.qvel[:] = rng.uniform(-2.0, 2.0, m.nv)
    mujoco.mj_forward(m, d)

    def energy() -> float:
        if mass_matrix is None:
            return float(d.energy.sum())
        return 0.5 * float(d.qvel @ mass_matrix(d.qpos) @ d.qvel)

    e0 = energy()
    drift = 0.0
    for _ in range(round(ENERGY_T / dt)):
        mujoco.mj_step(m, d)
        drift = max(drift, abs(energy() - e0))
    return drift, e0


def _refuse_non_serial(arm: Arm) -> None:
    """ModelStructureError naming a joint that is neither a hinge nor a slide."""
    m = arm.model
    for j in range(m.njnt):
        if int(m.jnt_type[j]) not in (
            int(mujoco.mjtJoint.mjJNT_HINGE),
            int(mujoco.mjtJoint.mjJNT_SLIDE),
        ):
            kind = mujoco.mjtJoint(int(m.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise ModelStructureError(
                f"{arm.path}: joint {m.joint(j).name or f'#{j}'} is {kind}"
                + (" (a free-floating body, e.g. an object of a scene)" if kind == "free" else "")
                + "; verify checks serial chains of hinge and slide joints: check the arm's own "
                "file, or see what `ftcontrol equip` keeps of it"
            )


def verify_arm(arm: Arm, n_states: int = 200, seed: int = 0) -> list[CheckResult]:
    """Run every check on one arm.

    Hand-derived checks need a planar 2R/3R chain; on any other serial arm they are reported
    as skipped (with the reason) and only the Pinocchio-vs-MuJoCo checks run.

    Args:
        arm: The loaded arm.
        n_states: Random states per check.
        seed: Seed of the random states.
    """
    _refuse_non_serial(arm)
    ck = _Checker(arm.name, n_states)
    rng = np.random.default_rng(seed)
    s = _random_states(arm, n_states, rng)
    pd = PinocchioDynamics.from_mjcf(arm.path)
    mj = MujocoDynamics(arm.model)
    n = arm.n
    damping = joint_damping(arm.model)

    # -- general serial arm: Pinocchio vs MuJoCo --------------------------------------------
    ck.compare(
        "M: Pinocchio vs MuJoCo",
        "crba vs mj_fullM",
        [(pd.mass_matrix(q), mj.mass_matrix(q)) for q in s.q],
    )
    ck.compare(
        "bias: Pinocchio vs MuJoCo",
        "rnea(q, v, 0) vs qfrc_bias",
        [(pd.bias(q, v), mj.bias(q, v)) for q, v in zip(s.q, s.qd, strict=True)],
    )
    ck.compare(
        "inverse dynamics: Pinocchio vs MuJoCo",
        "rnea + B q̇ vs mj_inverse",
        [
            (pd.inverse_dynamics(q, v, a) + damping * v, mj.inverse(q, v, a))
            for q, v, a in zip(s.q, s.qd, s.qdd, strict=True)
        ],
    )
    masses = pd.link_masses()
    ck.compare(
        "Y: recipe vs standard regressor",
        "eq. 69-72/106-114 by Pinocchio vs computeJointTorqueRegressor route",
        [
            (pd.mass_regressor(*x), pd.mass_regressor_from_standard(*x))
            for x in zip(s.q, s.qd, s.Q, s.Qd, strict=True)
        ],
    )
    ck.compare(
        "Y φ = M Q̇ + C Q + G (Pinocchio)",
        "recipe regressor times link masses vs crba, C and G without armature",
        [
            (
                pd.mass_regressor(q, qd, Q, Qd) @ masses,
                (pd.mass_matrix(q) - np.diag(pd.model.armature)) @ Qd
                + pd.coriolis_matrix(q, qd) @ Q
                + pd.gravity(q),
            )
            for q, qd, Q, Qd in zip(s.q, s.qd, s.Q, s.Qd, strict=True)
        ],
    )

    _serial_checks(ck, arm, s, mj)

    # -- hand-derived -----------------------------------------------------------------------
    try:
        params = arm.params
        hand = AnalyticDynamics(params)
    except NotPlanarChainError as exc:
        for name in _HAND_CHECKS:
            ck.skip(name, "hand-derived", exc.reason)
        ck.results.append(_energy_check(arm, None))
        return ck.results
    del params  # read through hand.params from here on

    ck.compare(
        "link parameters: hand vs Pinocchio",
        "m, lc, Izz read from the compiled MJCF vs Pinocchio's merged inertias",
        [
            (
                np.concatenate([hand.params.mass, hand.params.com, hand.params.izz]),
                np.concatenate(
                    [
                        masses,
                        [pd.model.inertias[j].lever[0] for j in range(1, n + 1)],
                        [pd.model.inertias[j].inertia[2, 2] for j in range(1, n + 1)],
                    ]
                ),
            )
        ],
    )
    ck.compare(
        "M: hand vs Pinocchio",
        "eq. 64 (2R) / the 3R M vs crba",
        [(hand.mass_matrix(q), pd.mass_matrix(q)) for q in s.q],
    )
    ck.compare(
        "M: hand vs MuJoCo",
        "vs mj_fullM",
        [(hand.mass_matrix(q), mj.mass_matrix(q)) for q in s.q],
    )
    ck.compare(
        "dM/dq: hand vs finite differences",
        "closed form vs 5-point stencil on mj_fullM",
        [
            (
                hand.mass_matrix_derivative(q)[k],
                _fd(lambda h, q=q, k=k: mj.mass_matrix(q + h * np.eye(n)[k])),
                float(np.max(np.abs(mj.mass_matrix(q)))),
            )
            for q in s.q
            for k in range(n)
        ],
    )
    ck.compare(
        "Vm: closed form vs Kronecker",
        "eq. 32/95-103 vs ½(Ṁ + Uᵀ − U), U = (I⊗q̇ᵀ)∂M/∂q (eq. 26-27)",
        [
            (hand.coriolis_matrix(q, qd), hand.coriolis_matrix_kronecker(q, qd))
            for q, qd in zip(s.q, s.qd, strict=True)
        ],
    )
    ck.compare(
        "Vm: hand vs Pinocchio C",
        "vs computeCoriolisMatrix",
        [
            (hand.coriolis_matrix(q, qd), pd.coriolis_matrix(q, qd))
            for q, qd in zip(s.q, s.qd, strict=True)
        ],
    )
    ck.compare(
        "Vm q̇: hand vs MuJoCo",
        "vs qfrc_bias (G = 0)",
        [
            (hand.coriolis_matrix(q, qd) @ qd + hand.gravity(q), mj.bias(q, qd))
            for q, qd in zip(s.q, s.qd, strict=True)
        ],
    )
    skew = []
    for q, qd in zip(s.q, s.qd, strict=True):
        m_dot = _fd(lambda h, q=q, qd=qd: mj.mass_matrix(q + h * qd))
        nmat = m_dot - 2.0 * hand.coriolis_matrix(q, qd)
        skew.append((nmat + nmat.T, np.zeros((n, n)), float(np.max(np.abs(m_dot)))))
    ck.compare(
        "Ṁ − 2Vm skew-symmetric",
        "(Ṁ − 2Vm) + (Ṁ − 2Vm)ᵀ = 0, Ṁ by finite differences of mj_fullM along q̇",
        skew,
    )
    m_scale = float(np.max(np.abs(mj.mass_matrix(s.q[0]))))
    ck.compare(
        "G: hand vs Pinocchio vs MuJoCo",
        "G = 0 (vertical axes): computeGeneralizedGravity and qfrc_bias(q, 0), scale |M|·9.81",
        [
            (
                np.concatenate([pd.gravity(q), mj.bias(q, np.zeros(n))]),
                np.zeros(2 * n),
                m_scale * 9.81,
            )
            for q in s.q
        ],
    )
    ck.compare(
        "Y φ = M Q̇ + Vm Q: hand",
        "hand Y times the link masses vs hand M (no armature) and Vm",
        [
            (
                hand.regressor(q, qd, Q, Qd) @ hand.params.mass,
                (hand.mass_matrix(q) - np.diag(hand.params.armature)) @ Qd
                + hand.coriolis_matrix(q, qd) @ Q,
            )
            for q, qd, Q, Qd in zip(s.q, s.qd, s.Q, s.Qd, strict=True)
        ],
    )
    ck.compare(
        "Y: hand vs Pinocchio recipe",
        "eq. 74-77/115-123 (errata applied) vs eq. 69-72/106-114 by Pinocchio",
        [
            (hand.regressor(*x), pd.mass_regressor(*x))
            for x in zip(s.q, s.qd, s.Q, s.Qd, strict=True)
        ],
    )
    ck.compare(
        "inverse dynamics: hand vs MuJoCo",
        "M q̈ + Vm q̇ + G + B q̇ vs mj_inverse (constraints off)",
        [
            (
                hand.inverse_dynamics(q, v, a) - hand.params.frictionloss * np.sign(v),
                mj.inverse(q, v, a),
            )
            for q, v, a in zip(s.q, s.qd, s.qdd, strict=True)
        ],
    )
    if mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector") < 0:
        for name in ("FK: hand vs MuJoCo", "Jacobian: hand vs MuJoCo"):
            ck.skip(name, "hand-derived", "no end_effector site")
        ck.results.append(_energy_check(arm, hand.mass_matrix))
        return ck.results
    ee = arm.end_effector_site
    d = mujoco.MjData(arm.model)
    fk_pairs, jac_pairs = [], []
    x = np.empty(2)
    jh = np.empty((2, n))
    jm = np.empty((3, arm.model.nv))
    for q in s.q:
        d.qpos[:] = q
        mujoco.mj_kinematics(arm.model, d)
        mujoco.mj_comPos(arm.model, d)
        forward_kinematics(hand.params.length, q, x)
        fk_pairs.append((x.copy(), d.site_xpos[ee, :2].copy(), float(hand.params.length.sum())))
        jacobian(hand.params.length, q, jh)
        mujoco.mj_jacSite(arm.model, d, jm, None, ee)
        jac_pairs.append((jh.copy(), jm[:2].copy(), float(hand.params.length.sum())))
    ck.compare("FK: hand vs MuJoCo", "planar FK vs end_effector site_xpos", fk_pairs)
    ck.compare("Jacobian: hand vs MuJoCo", "planar J vs mj_jacSite", jac_pairs)
    ck.results.append(_energy_check(arm, hand.mass_matrix))
    return ck.results


def _serial_checks(ck: _Checker, arm: Arm, s: _States, mj: MujocoDynamics) -> None:
    """The serial chain's compiled dynamics (any arm) against MuJoCo and against Pinocchio
    built from MuJoCo's compiled fields (the same physics whatever Pinocchio's parser reads)."""
    from ftcontrol.dynamics.serial import SerialDynamics

    try:
        sd = SerialDynamics(arm.chain)
    except FtcontrolError as exc:
        for name in _SERIAL_CHECKS:
            ck.skip(name, "serial chain", str(exc))
        return
    pm = PinocchioDynamics.from_mujoco(arm.model)
    c = sd.chain
    states = list(zip(s.q, s.qd, s.Q, s.Qd, strict=True))
    ck.compare(
        "M: serial vs MuJoCo",
        "compiled RNEA columns vs mj_fullM",
        [(sd.mass_matrix(q), mj.mass_matrix(q)) for q in s.q],
    )
    ck.compare(
        "C q̇ + G: serial vs MuJoCo",
        "polarized Christoffel C and G vs qfrc_bias",
        [(sd.coriolis_matrix(q, v) @ v + sd.gravity(q), mj.bias(q, v)) for q, v, _, _ in states],
    )
    ck.compare(
        "inverse dynamics + springs: serial vs MuJoCo",
        "RNEA + B q̇ + K (q − q_spring) vs mj_inverse",
        [
            (
                sd.inverse(q, v, a) + c.damping * v + c.stiffness * (q - c.springref),
                mj.inverse(q, v, a),
            )
            for q, v, a in zip(s.q, s.qd, s.qdd, strict=True)
        ],
    )
    ck.compare(
        "C: serial vs Pinocchio (from MuJoCo's fields)",
        "polarized RNEA vs computeCoriolisMatrix",
        [(sd.coriolis_matrix(q, v), pm.coriolis_matrix(q, v)) for q, v, _, _ in states],
    )
    ck.compare(
        "Y (one mass per link): serial vs Pinocchio",
        "compiled regressor vs the paper's recipe (eq. 69-72) by Pinocchio",
        [(sd.regressor_mass(*x), pm.mass_regressor(*x)) for x in states],
    )
    ck.compare(
        "Y π (10 per link): serial vs Pinocchio",
        "standard regressor times π + armature Q̇ vs M Q̇ + C Q + G",
        [
            (
                sd.regressor_standard(q, v, Q, Qd) @ c.P.ravel() + c.armature * Qd,
                pm.mass_matrix(q) @ Qd + pm.coriolis_matrix(q, v) @ Q + pm.gravity(q),
            )
            for q, v, Q, Qd in states
        ],
    )
    ck.compare(
        "p, Cᵀq̇, G (observer): serial vs Pinocchio",
        "O(n) momentum terms vs M q̇, Cᵀ q̇ and G",
        [
            (
                np.concatenate(sd.momentum(q, v)),
                np.concatenate(
                    [pm.mass_matrix(q) @ v, pm.coriolis_matrix(q, v).T @ v, pm.gravity(q)]
                ),
            )
            for q, v, _, _ in states
        ],
    )
    if not c.has_tool:
        ck.skip("tool x, J: serial vs MuJoCo", "serial chain", "no end_effector site")
        return
    d = mujoco.MjData(arm.model)
    ee = arm.end_effector_site
    pairs = []
    jm = np.empty((3, arm.model.nv))
    for q in s.q:
        d.qpos[:] = q
        mujoco.mj_kinematics(arm.model, d)
        mujoco.mj_comPos(arm.model, d)
        mujoco.mj_jacSite(arm.model, d, jm, None, ee)
        x, J, _ = sd.tool(q)
        pairs.append(
            (np.concatenate([x, J.ravel()]), np.concatenate([d.site_xpos[ee], jm.ravel()]))
        )
    ck.compare("tool x, J: serial vs MuJoCo", "tool_kinematics vs site_xpos, mj_jacSite", pairs)


_SERIAL_CHECKS = (
    "M: serial vs MuJoCo",
    "C q̇ + G: serial vs MuJoCo",
    "inverse dynamics + springs: serial vs MuJoCo",
    "C: serial vs Pinocchio (from MuJoCo's fields)",
    "Y (one mass per link): serial vs Pinocchio",
    "Y π (10 per link): serial vs Pinocchio",
    "p, Cᵀq̇, G (observer): serial vs Pinocchio",
    "tool x, J: serial vs MuJoCo",
)


def _energy_check(arm: Arm, mass_matrix: Callable[[np.ndarray], np.ndarray] | None) -> CheckResult:
    drift, e0 = _energy_drift(arm, mass_matrix)
    rel = drift / e0
    what = "½ q̇ᵀ M_hand q̇" if mass_matrix is not None else "MuJoCo energy"
    passed = bool(rel <= ENERGY_TOL)
    how = ""
    if not passed and np.isfinite(rel):
        half, _ = _energy_drift(arm, mass_matrix, ENERGY_DT / 2)
        ratio = drift / half if half > 0 else np.inf
        passed = bool(ratio >= ENERGY_CONVERGENCE)
        how = f"; above {ENERGY_TOL:g}, so the step was halved: the drift fell {ratio:.1f}×"
        how += " (the integrator's error)" if passed else " (not the integrator's: a leak)"
    return CheckResult(
        arm.name,
        "energy conserved, zero torque",
        f"{what} along MuJoCo RK4 (dt {ENERGY_DT} s, {ENERGY_T} s, no friction): max |E − E0| / "
        f"E0{how}",
        drift,
        rel,
        ENERGY_TOL,
        passed,
        1,
    )


_HAND_CHECKS = (
    "link parameters: hand vs Pinocchio",
    "M: hand vs Pinocchio",
    "M: hand vs MuJoCo",
    "dM/dq: hand vs finite differences",
    "Vm: closed form vs Kronecker",
    "Vm: hand vs Pinocchio C",
    "Vm q̇: hand vs MuJoCo",
    "Ṁ − 2Vm skew-symmetric",
    "G: hand vs Pinocchio vs MuJoCo",
    "Y φ = M Q̇ + Vm Q: hand",
    "Y: hand vs Pinocchio recipe",
    "inverse dynamics: hand vs MuJoCo",
    "FK: hand vs MuJoCo",
    "Jacobian: hand vs MuJoCo",
)


#: The most random states a check takes (each state is a few matrices per check).
MAX_STATES = 100_000


def verify(
    models: Sequence[str | Path] | str | Path, n_states: int = 200, seed: int = 0
) -> VerifyReport:
    """Run :func:`verify_arm` on each model (bundled name or MJCF path; one name alone is
    one model).

    Raises:
        ConfigError: No model, ``n_states`` not an integer in 1 … :data:`MAX_STATES`, or a
            seed that is not an integer ≥ 0.
        FtcontrolError: A model cannot be loaded (unknown name, missing file, compile error).
    """
    from ftcontrol.errors import ConfigError

    if isinstance(models, str | Path):
        models = [models]
    if not models:
        raise ConfigError("verify needs at least one model (a bundled name or an MJCF file)")
    if (
        isinstance(n_states, bool)
        or not isinstance(n_states, int)
        or not 1 <= n_states <= MAX_STATES
    ):
        raise ConfigError(f"n_states must be an integer from 1 to {MAX_STATES}, got {n_states!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer ≥ 0, got {seed!r}")
    report = VerifyReport(seed=seed, n_states=n_states)
    arms = [load_arm(m) for m in models]  # load all first: bad input fails before any work
    for arm in arms:
        _refuse_non_serial(arm)
    for arm in arms:
        report.checks.extend(verify_arm(arm, n_states, seed))
    return report
