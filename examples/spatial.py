"""A user-written controller for any serial arm (spatial ones with gravity, planar ones too),
through the nominal serial chain (``nominal.chain``), in Numba.

:class:`Passivity` — the passivity-based law of Slotine and Li with fixed (nominal) parameters,
no adaptation:

    e = q_d − q,  q̇_r = q̇_d + Λ e,  q̈_r = q̈_d + Λ ė,  s = q̇_r − q̇ = ė + Λ e,
    τ = M̂(q) q̈_r + Ĉ(q, q̇) q̇_r + Ĝ(q) + B̂ q̇_r + F̂_c sign(q̇_r) + K_d s,

with M̂ (the rotors' armature on its diagonal), the Christoffel Ĉ and Ĝ of the nominal chain
(one Newton–Euler pass: :func:`ftcontrol.dynamics.serial.slotine_li`), and B̂, F̂_c the drives'
viscous and Coulomb friction read from the model (``known_drive``, as the bundled laws do).
With the model exact and Ṁ − 2C skew-symmetric, V = ½ sᵀ M s + eᵀ Λ K_d e has
V̇ = −ėᵀ K_d ė − eᵀ Λ K_d Λ e ≤ 0: e → 0 (the Coulomb term takes sign(q̇_r) for sign(q̇), as
the bundled laws do; the two agree once the joint tracks).

It sees only what the protocol gives it: the signals it reads, the nominal model, its
parameters and its own state. Every array of a tick is in the ``state`` record (scratch), so a
tick allocates nothing.
"""

from __future__ import annotations

from typing import Any, ClassVar

from numba import njit

from ftcontrol.blocks import Controller, Field, Nominal, Param
from ftcontrol.dynamics.planar import sign
from ftcontrol.dynamics.serial import slotine_li_at
from ftcontrol.errors import ConfigError


@njit(cache=True)
def _passivity_compute(clock, inp, state, params, out):
    p, s = params, state
    # record fields as plain arrays ([:]): one compiled law for every arm's n
    q, v, qr, qrd, tau = inp.q[:], inp.v[:], s.qr[:], s.qrd[:], out.tau[:]
    n = q.shape[0]
    for j in range(n):
        qr[j] = inp.qd_ref[j] + p.lambda_[j] * (inp.q_ref[j] - q[j])
        qrd[j] = inp.qdd_ref[j] + p.lambda_[j] * (inp.qd_ref[j] - v[j])
    slotine_li_at(
        p.K[:], p.P[:], p.arm[:], p.g[:], q, v, qr, qrd, tau, s.Rs[:], s.rs[:], s.Mo[:], s.f[:]
    )
    for j in range(n):
        if p.known_drive:
            tau[j] += p.damp[j] * qr[j] + p.fc[j] * sign(qr[j])
        tau[j] += p.kd[j] * (qr[j] - v[j])  # K_d s


class Passivity(Controller):
    """The passivity-based Slotine–Li law on the nominal serial chain (Numba; module docstring)."""

    params: ClassVar[dict[str, Param]] = {
        "lambda": Param("vector", required=True, positive=True, doc="Λ [1/s]"),
        "kd": Param("vector", required=True, positive=True, doc="K_d [N·m·s/rad]"),
        "known_drive": Param(
            "bool", True, doc="add the drives' viscous and Coulomb friction read from the model"
        ),
    }
    constants: ClassVar[dict[str, Field]] = {
        "K": Field(("n", 17), "mixed", "the nominal chain's kinematics (serial.K_* columns)"),
        "P": Field(("n", 10), "mixed", "its standard inertial parameters [kg, kg·m, kg·m²]"),
        "arm": Field(unit="kg·m²", doc="rotor armature"),
        "damp": Field(unit="N·m·s/rad", doc="viscous friction B̂"),
        "fc": Field(unit="N·m", doc="Coulomb friction F̂_c"),
        "g": Field((3,), "m/s²", "gravity in the world frame"),
    }
    state: ClassVar[dict[str, Field]] = {
        "qr": Field(unit="rad/s", doc="q̇_r (scratch)"),
        "qrd": Field(unit="rad/s²", doc="q̈_r (scratch)"),
        "Rs": Field(("n", 3, 3), "–", "each joint's rotation (scratch)"),
        "rs": Field(("n", 3), "m", "each joint's offset (scratch)"),
        "Mo": Field(("n", 12), "mixed", "each link's motion (scratch)"),
        "f": Field((1, 6), "mixed", "a wrench (scratch)"),
    }
    reads: ClassVar[dict[str, tuple[str, ...]]] = {
        "compute": ("q", "v", "q_ref", "qd_ref", "qdd_ref")
    }
    compute = staticmethod(_passivity_compute)

    def __init__(self, nominal: Nominal, params: dict[str, Any]) -> None:
        super().__init__(nominal, params)
        if nominal.chain is None:
            raise ConfigError(f"{nominal.arm_name}: Passivity needs the nominal serial chain")

    def setup(self, params: Any, state: Any) -> None:
        c = self.nominal.chain
        assert c is not None  # checked in __init__
        params.K, params.P, params.g = c.K, c.P, c.gravity
        params.arm, params.damp, params.fc = c.armature, c.damping, c.frictionloss
