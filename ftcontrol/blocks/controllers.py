"""The bundled controllers: adaptive-inertia (Slotine–Li), computed torque, PD and PD with
gravity compensation.

One implementation of the laws (:func:`control_law`, :func:`adapt`), behind the plug-in protocol
(:class:`ftcontrol.blocks.Controller`): the three classes differ only in their parameters and
in the kind code their state carries. They see the measurements, the reference and the nominal
model, nothing else.

The regressor Y(q, q̇, Q, Q̇) (one mass per link, the paper's parameterisation) comes from the
hand-derived closed forms on a planar arm with vertical axes (:mod:`ftcontrol.dynamics.planar`)
and from the compiled recursive Newton–Euler of any serial chain otherwise, gravity included
(:mod:`ftcontrol.dynamics.serial`); the two agree to 1e-15 where both apply
(tests/test_serial.py).

State record (declared in ``_Bundled.state``): ``W`` float64 (C_ROWS + n, n): the rows ``P_*``
(nominal model, gains), ``A_*`` (the estimates φ̂: one link mass per joint, Γ, the projection
floor), ``S_*`` (this tick's e, ė, Q, Q̇, r), then Y (n rows, scratch); ``I`` int64 entries
``CI_*``; ``K`` (n, 17), ``U`` (n, 10) and ``g`` (3,) the nominal serial chain's kinematics,
parameters per unit mass and gravity; ``Rs``, ``rs``, ``Mo``, ``f`` the regressor's scratch
(:func:`ftcontrol.dynamics.serial.workspace`), so that a tick allocates nothing.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numba import njit

from ftcontrol.blocks.protocol import CheckContext, Controller, Field, Nominal, Param
from ftcontrol.dynamics.planar import regressor, sign
from ftcontrol.dynamics.serial import N_STD, regressor_mass_at, regressor_slotine_li_standard
from ftcontrol.errors import ConfigError

KIND_ADAPTIVE, KIND_COMPUTED_TORQUE, KIND_PD, KIND_PD_GRAVITY = 0, 1, 2, 3

(
    P_L,  # link length l_i [m]
    P_LC,  # COM distance l_ci [m]
    P_IPM,  # I_izz/m_i [m²]
    P_ARM,  # armature [kg·m²]
    P_DAMP,  # viscous friction [N·m·s/rad]
    P_FC,  # Coulomb friction [N·m]
    P_LAMBDA,  # Λ [1/s]
    P_KV,  # K_v [N·m·s/rad]
    P_KP,  # K_p [N·m/rad] (PD) or [1/s²] (computed torque)
    P_KD,  # K_d [N·m·s/rad] (PD) or [1/s] (computed torque)
    P_LIMIT,  # the drive's joint torque limit N τ_peak [N·m]
    A_PHI,  # φ̂ [kg]
    A_GAMMA,  # Γ [kg²/J]
    A_MIN,  # projection floor [kg]
    S_E,  # e = q_d − q [rad]
    S_ED,  # ė [rad/s]
    S_QREF,  # Q [rad/s]
    S_QREFD,  # Q̇ [rad/s²]
    S_R,  # r [rad/s]
    C_TC,  # control period [s]
    C_ROWS,  # first of the n scratch rows of Y
) = range(21)
CI_KIND, CI_KNOWN_DRIVE, CI_ADAPT, CI_FREEZE, CI_SERIAL, CI_ROWS = range(6)


@njit(cache=True)
def _sliding(W):
    """r = Λe + ė, Q = q̇_d + Λe, Q̇ = q̈_d + Λė (eq. 8, 65, 67) into rows S_R, S_QREF, S_QREFD,
    from e, ė in rows S_E, S_ED and the reference's q̈_d in S_QREFD."""
    n = W.shape[1]
    for j in range(n):
        lam = W[P_LAMBDA, j]
        e, ed = W[S_E, j], W[S_ED, j]
        W[S_R, j] = lam * e + ed
        W[S_QREF, j] = W[S_QREF, j] + lam * e
        W[S_QREFD, j] = W[S_QREFD, j] + lam * ed


@njit(cache=True)
def control_law(kind, known_drive, serial, W, K, U, g, work, q, v, qdes, qddes, qdddes, tau):
    """Joint torque [N·m] of one controller into ``tau`` (n,).

    Args:
        kind: ``KIND_ADAPTIVE``, ``KIND_COMPUTED_TORQUE``, ``KIND_PD`` or ``KIND_PD_GRAVITY``.
        known_drive: Add the known drive term J Q̇ + B Q + F_c sign Q (1) or not (0).
        serial: 1: the regressor of the serial chain (K, U, g), with gravity; 0: the planar
            closed form (rows P_L, P_LC, P_IPM).
        W: The state (module docstring); writes e, ė, Q, Q̇, r and Y into it.
        K, U, g: The nominal serial chain (module docstring).
        work: The serial regressor's scratch (:func:`ftcontrol.dynamics.serial.workspace`).
        q, v: Measured angles [rad] and estimated speeds [rad/s], (n,).
        qdes, qddes, qdddes: Reference q_d, q̇_d, q̈_d, (n,).
        tau: Output, (n,).
    """
    n = q.shape[0]
    P = W
    e, ed, qr, qrd, r = W[S_E], W[S_ED], W[S_QREF], W[S_QREFD], W[S_R]
    for j in range(n):
        e[j] = qdes[j] - q[j]  # eq. 2
        ed[j] = qddes[j] - v[j]  # eq. 3
    Y = W[C_ROWS : C_ROWS + n]
    phi = W[A_PHI]
    if kind == KIND_PD:
        for j in range(n):
            tau[j] = P[P_KP, j] * e[j] + P[P_KD, j] * ed[j]
            r[j] = 0.0
        return
    if kind == KIND_PD_GRAVITY:  # Y(q, q̇, 0, 0) φ̂ = G(q): no inertia, no friction model
        for j in range(n):
            r[j] = 0.0
            qr[j] = 0.0
            qrd[j] = 0.0
        if serial:
            regressor_mass_at(K, U, g, q, v, qr, qrd, Y, *work)
        else:
            regressor(P[P_L], P[P_LC], P[P_IPM], q, v, qr, qrd, Y)
        for i in range(n):
            acc = P[P_KP, i] * e[i] + P[P_KD, i] * ed[i]
            for k in range(n):
                acc += Y[i, k] * phi[k]
            tau[i] = acc
        return
    if kind == KIND_ADAPTIVE:
        for j in range(n):
            qr[j] = qddes[j]
            qrd[j] = qdddes[j]
        _sliding(W)
    else:  # computed torque: M̂ a + V̂m q̇ = Y(q, q̇, q̇, a) φ̂ with a = q̈_d + K_d ė + K_p e
        for j in range(n):
            r[j] = 0.0
            qr[j] = v[j]
            qrd[j] = qdddes[j] + P[P_KD, j] * ed[j] + P[P_KP, j] * e[j]
    if serial:
        regressor_mass_at(K, U, g, q, v, qr, qrd, Y, *work)
    else:
        regressor(P[P_L], P[P_LC], P[P_IPM], q, v, qr, qrd, Y)
    for i in range(n):
        acc = 0.0
        for k in range(phi.shape[0]):
            acc += Y[i, k] * phi[k]
        if known_drive:
            acc += P[P_ARM, i] * qrd[i] + P[P_DAMP, i] * qr[i] + P[P_FC, i] * sign(qr[i])
        if kind == KIND_ADAPTIVE:
            acc += P[P_KV, i] * r[i]  # eq. 20
        tau[i] = acc


@njit(cache=True)
def adapt(W, dt, enabled):
    """φ̂ ← max(φ̂ + dt Γ Yᵀ r, φ_min) (eq. 21, explicit Euler at the control rate), for the
    links of driven joints: a link whose joint is given up (held by a lock or a brake) no
    longer moves itself, its mass is barely excited, and its estimate is frozen rather than
    left to drift."""
    n = W.shape[1]
    Y = W[C_ROWS : C_ROWS + n]
    r = W[S_R]
    for k in range(n):
        if enabled[k] < 0.5:
            continue
        g = 0.0
        for i in range(n):
            g += Y[i, k] * r[i]
        val = W[A_PHI, k] + dt * W[A_GAMMA, k] * g
        W[A_PHI, k] = val if val > W[A_MIN, k] else W[A_MIN, k]


@njit(cache=True)
def _compute(clock, inp, state, params, out):
    s = state
    # fields as plain arrays ([:]): the law is compiled once for every arm's n
    control_law(
        s.I[CI_KIND], s.I[CI_KNOWN_DRIVE], s.I[CI_SERIAL], s.W[:], s.K[:], s.U[:], s.g[:],
        (s.Rs[:], s.rs[:], s.Mo[:], s.f[:]), inp.q[:], inp.v[:], inp.q_ref[:], inp.qd_ref[:],
        inp.qdd_ref[:], out.tau[:],
    )  # fmt: skip


@njit(cache=True)
def _give_up(W, tau, enabled):
    """r = 0 for a joint given up (it adapts nothing); whether a command exceeds its drive's
    limit (the adaptation is then frozen, anti-windup, unless asked otherwise)."""
    beyond = False
    for j in range(tau.shape[0]):
        if enabled[j] < 0.5:
            W[S_R, j] = 0.0
        if abs(tau[j]) > W[P_LIMIT, j]:
            beyond = True
    return beyond


@njit(cache=True)
def _update(clock, inp, state, params, out):
    """Adapt on the command sent: a joint given up adapts nothing (r = 0), and φ̂ is frozen
    while a command exceeds its drive's limit (anti-windup) unless asked otherwise."""
    W, I = state.W[:], state.I
    n = W.shape[1]
    beyond = _give_up(W, inp.tau_sent[:], inp.enabled[:])
    if I[CI_ADAPT] == 1 and not (I[CI_FREEZE] == 1 and beyond):
        adapt(W, W[C_TC, 0], inp.enabled[:])
    for j in range(n):
        out.masses[j] = W[A_PHI, j]


_MASSES = {
    "initial_masses": Param("vector", positive=True, doc="link masses to start from [kg]"),
    "mass_factor": Param(
        "number", positive=True, doc="start from this fraction of the nominal masses"
    ),
}
_KNOWN = {
    "known_drive": Param(
        "bool", True, doc="compensate the drives' armature and friction read from the model"
    ),
}


#: What the bundled laws read: the measurements and the reference; after the supervisor, the
#: command sent and the joints still driven.
_READS = {
    "compute": ("q", "v", "q_ref", "qd_ref", "qdd_ref"),
    "update": ("tau_sent", "enabled"),
}
_WORK = {  # the serial chain's recursions' scratch (ftcontrol.dynamics.serial.workspace)
    "Rs": Field(("n", 3, 3), "–", "each joint's rotation"),
    "rs": Field(("n", 3), "m", "each joint's offset"),
    "Mo": Field(("n", 12), "mixed", "each link's motion"),
    "f": Field((1, 6), "mixed", "a wrench"),
}


class _Bundled(Controller):
    """The three bundled laws: one state layout, one pair of hooks."""

    code: int = KIND_ADAPTIVE
    compute = staticmethod(_compute)
    update = staticmethod(_update)
    reads = _READS
    state: ClassVar[dict[str, Field]] = {
        "W": Field((f"n + {C_ROWS}", "n"), "mixed", "rows P_*, A_* (φ̂), S_*, then Y (n rows)"),
        "I": Field((CI_ROWS,), "–", "entries CI_*", "int64"),
        "K": Field(("n", 17), "mixed", "the nominal chain's kinematics"),
        "U": Field(("n", 10), "mixed", "its parameters per unit mass"),
        "g": Field((3,), "m/s²", "gravity"),
        **_WORK,
    }

    @classmethod
    def check(cls, params: dict[str, Any], ctx: CheckContext, where: str) -> None:
        if params.get("initial_masses") is not None and params.get("mass_factor") is not None:
            raise ConfigError(f"{where}: give initial_masses or mass_factor, not both")

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        p = nominal.params
        n = nominal.n
        zeros = np.zeros(n)
        W = np.zeros((C_ROWS + n, n))
        chain = nominal.chain
        W[P_ARM], W[P_DAMP], W[P_FC] = nominal.drive_terms()
        if p is not None:
            W[P_L], W[P_LC], W[P_IPM] = p.length, p.com, p.izz_per_mass
        W[P_LAMBDA] = params.get("lambda", zeros)
        W[P_KV] = params.get("kv", zeros)
        W[P_KP] = params.get("kp", zeros)
        W[P_KD] = params.get("kd", zeros)
        W[P_LIMIT] = nominal.torque_limit
        W[A_PHI] = self.initial_masses()
        W[A_GAMMA] = params.get("gamma", zeros)
        W[A_MIN] = params.get("min_mass", 0.01)
        W[C_TC] = nominal.control_period
        I = np.zeros(CI_ROWS, dtype=np.int64)
        I[CI_KIND] = self.code
        I[CI_KNOWN_DRIVE] = int(params.get("known_drive", False))
        I[CI_ADAPT] = int(self.code == KIND_ADAPTIVE)
        I[CI_FREEZE] = int(not params.get("adapt_while_saturated", False))
        I[CI_SERIAL] = int(p is None)
        if chain is not None:
            K, U, g = chain.K.copy(), chain.unit_params, chain.gravity.copy()
        else:  # a planar arm built without its chain (a hand-made Nominal): unused
            K, U, g = np.zeros((n, 17)), np.zeros((n, 10)), np.zeros(3)
        self._arrays = {"W": W, "I": I, "K": K, "U": U, "g": g}

    def setup(self, params: Any, state: Any) -> None:
        for name, a in self._arrays.items():
            state[name] = a

    def initial_masses(self) -> np.ndarray:
        given = self.config.get("initial_masses")
        if given is not None:
            return np.array(given, dtype=float)
        factor = self.config.get("mass_factor")
        nominal = self.nominal.masses()
        return factor * nominal if factor is not None else nominal


class Adaptive(_Bundled):
    """Slotine–Li adaptive inertia: r = Λe + ė, τ = Y(q, q̇, Q, Q̇) φ̂ + Y_d φ_d + K_v r,
    φ̂̇ = Γ Yᵀ r (eq. 8, 20, 21), φ̂ the link masses."""

    kind = "adaptive"
    code = KIND_ADAPTIVE
    params: ClassVar[dict[str, Param]] = {
        "lambda": Param("vector", required=True, positive=True, doc="Λ [1/s]"),
        "kv": Param("vector", required=True, positive=True, doc="K_v [N·m·s/rad]"),
        "gamma": Param("vector", required=True, positive=True, doc="Γ [kg²/J]"),
        **_MASSES,
        **_KNOWN,
        "min_mass": Param("number", 0.01, positive=True, doc="projection floor of φ̂ [kg]"),
        "adapt_while_saturated": Param(
            "bool", False, doc="keep adapting while a command exceeds its drive's limit"
        ),
    }


class ComputedTorque(_Bundled):
    """M̂(q)(q̈_d + K_d ė + K_p e) + V̂m q̇ + F̂ with fixed masses (nominal, or given)."""

    kind = "computed_torque"
    code = KIND_COMPUTED_TORQUE
    params: ClassVar[dict[str, Param]] = {
        "kp": Param("vector", required=True, positive=True, doc="K_p [1/s²]"),
        "kd": Param("vector", required=True, positive=True, doc="K_d [1/s]"),
        **_MASSES,
        **_KNOWN,
    }


class PD(_Bundled):
    """τ = K_p e + K_d ė."""

    kind = "pd"
    code = KIND_PD
    params: ClassVar[dict[str, Param]] = {
        "kp": Param("vector", required=True, positive=True, doc="K_p [N·m/rad]"),
        "kd": Param("vector", required=True, positive=True, doc="K_d [N·m·s/rad]"),
    }


class PDGravity(_Bundled):
    """τ = K_p e + K_d ė + Ĝ(q), the gravity of the nominal (or given) masses; on a planar
    arm with vertical axes Ĝ = 0 and this is :class:`PD`."""

    kind = "pd_gravity"
    code = KIND_PD_GRAVITY
    params: ClassVar[dict[str, Param]] = {
        "kp": Param("vector", required=True, positive=True, doc="K_p [N·m/rad]"),
        "kd": Param("vector", required=True, positive=True, doc="K_d [N·m·s/rad]"),
        **_MASSES,
    }


@njit(cache=True)
def _compute_standard(clock, inp, state, params, out):
    """τ = Y_std(q, q̇, Q, Q̇) π̂ + known drive + K_v r: the Slotine–Li law in the standard
    parameters (10 per link), the regressor of the serial chain (gravity included)."""
    W, I, K, g, PI, Y = state.W[:], state.I, state.K[:], state.g[:], state.PI[:], state.Y[:]
    q, v, tau = inp.q[:], inp.v[:], out.tau[:]
    n = q.shape[0]
    for j in range(n):
        W[S_E, j] = inp.q_ref[j] - q[j]
        W[S_ED, j] = inp.qd_ref[j] - v[j]
        W[S_QREF, j] = inp.qd_ref[j]
        W[S_QREFD, j] = inp.qdd_ref[j]
    _sliding(W)
    qr, qrd, r = W[S_QREF], W[S_QREFD], W[S_R]
    regressor_slotine_li_standard(K, g, q, v, qr, qrd, Y)
    for i in range(n):
        acc = 0.0
        for c in range(N_STD * n):
            acc += Y[i, c] * PI[c]
        if I[CI_KNOWN_DRIVE]:
            acc += W[P_ARM, i] * qrd[i] + W[P_DAMP, i] * qr[i] + W[P_FC, i] * sign(qr[i])
        tau[i] = acc + W[P_KV, i] * r[i]


@njit(cache=True)
def _update_standard(clock, inp, state, params, out):
    """π̂ ← π̂ + T_c Γ Y_stdᵀ r for the links of driven joints (frozen while a command exceeds
    its drive's limit, unless asked otherwise); each link's mass kept above the floor. The
    masses reported are π̂'s mass entries."""
    W, I, PI, GAM, Y = state.W[:], state.I, state.PI[:], state.GAM[:], state.Y[:]
    enabled = inp.enabled[:]
    n = W.shape[1]
    beyond = _give_up(W, inp.tau_sent[:], enabled)
    if not (I[CI_FREEZE] == 1 and beyond):
        r = W[S_R]
        dt = W[C_TC, 0]
        for link in range(n):
            if enabled[link] < 0.5:
                continue
            for c in range(N_STD * link, N_STD * (link + 1)):
                gsum = 0.0
                for i in range(n):
                    gsum += Y[i, c] * r[i]
                PI[c] += dt * GAM[c] * gsum
            if PI[N_STD * link] < W[A_MIN, link]:
                PI[N_STD * link] = W[A_MIN, link]
    for j in range(n):
        out.masses[j] = PI[N_STD * j]


class AdaptiveStandard(Controller):
    """The Slotine–Li adaptive law in the standard parameters (m, m c, I of every link, 10 a
    link) on the regressor of the serial chain: r = Λe + ė, τ = Y_std(q, q̇, Q, Q̇) π̂ + Y_d φ_d
    + K_v r, π̂̇ = Γ Y_stdᵀ r, with Γ = diag(γ_m, γ_h, γ_I) per link for the mass, first
    moments and inertia entries. Starts from the nominal parameters (or all of a link's
    scaled by ``mass_factor``: the same shape, another density)."""

    kind = "adaptive_standard"
    params: ClassVar[dict[str, Param]] = {
        "lambda": Param("vector", required=True, positive=True, doc="Λ [1/s]"),
        "kv": Param("vector", required=True, positive=True, doc="K_v [N·m·s/rad]"),
        "gamma": Param("number", required=True, positive=True, doc="γ_m for the masses [kg²/J]"),
        "gamma_first": Param(
            "number", positive=True, doc="γ_h for the first moments m c [kg²·m²/J] (default γ_m/10)"
        ),
        "gamma_inertia": Param(
            "number", positive=True, doc="γ_I for the inertia entries [kg²·m⁴/J] (default γ_m/100)"
        ),
        "mass_factor": Param(
            "number", positive=True, doc="start from this fraction of every nominal parameter"
        ),
        **_KNOWN,
        "min_mass": Param("number", 0.01, positive=True, doc="floor of each mass estimate [kg]"),
        "adapt_while_saturated": Param(
            "bool", False, doc="keep adapting while a command exceeds its drive's limit"
        ),
    }
    compute = staticmethod(_compute_standard)
    update = staticmethod(_update_standard)
    reads = _READS
    state: ClassVar[dict[str, Field]] = {
        "W": Field((f"n + {C_ROWS}", "n"), "mixed", "rows P_*, A_*, S_* (Y unused)"),
        "I": Field((CI_ROWS,), "–", "entries CI_*", "int64"),
        "K": Field(("n", 17), "mixed", "the nominal chain's kinematics"),
        "g": Field((3,), "m/s²", "gravity"),
        "PI": Field((f"{N_STD} * n",), "mixed", "π̂: the standard parameters, 10 a link"),
        "GAM": Field((f"{N_STD} * n",), "mixed", "Γ's diagonal, 10 a link"),
        "Y": Field(("n", f"{N_STD} * n"), "mixed", "the standard regressor (scratch)"),
    }

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        chain = nominal.chain
        if chain is None:
            raise ConfigError(
                f"{nominal.arm_name}: adaptive_standard needs the nominal serial chain"
            )
        n = nominal.n
        W = np.zeros((C_ROWS + n, n))
        W[P_ARM], W[P_DAMP], W[P_FC] = nominal.drive_terms()
        W[P_LAMBDA] = params["lambda"]
        W[P_KV] = params["kv"]
        W[P_LIMIT] = nominal.torque_limit
        W[A_MIN] = params.get("min_mass", 0.01)
        W[C_TC] = nominal.control_period
        I = np.zeros(CI_ROWS, dtype=np.int64)
        I[CI_KIND] = KIND_ADAPTIVE
        I[CI_KNOWN_DRIVE] = int(params.get("known_drive", True))
        I[CI_ADAPT] = 1
        I[CI_FREEZE] = int(not params.get("adapt_while_saturated", False))
        I[CI_SERIAL] = 1
        factor = params.get("mass_factor") or 1.0
        PI = (factor * chain.P).ravel().copy()
        gm = float(params["gamma"])
        gh = params.get("gamma_first") or gm / 10.0
        gi = params.get("gamma_inertia") or gm / 100.0
        GAM = np.tile(np.array([gm, gh, gh, gh, gi, gi, gi, gi, gi, gi]), n)
        self._arrays = {"W": W, "I": I, "K": chain.K.copy(), "g": chain.gravity.copy(),
                        "PI": PI, "GAM": GAM}  # fmt: skip

    def setup(self, params: Any, state: Any) -> None:
        for name, a in self._arrays.items():
            state[name] = a

    def initial_masses(self) -> np.ndarray:
        return self._arrays["PI"][0::N_STD].copy()


#: The bundled controllers, by the name a scenario uses.
BUNDLED: dict[str, type[Controller]] = {
    c.kind: c for c in (Adaptive, ComputedTorque, PD, PDGravity, AdaptiveStandard)
}
