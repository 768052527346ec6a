"""The hand-derived dynamics of a planar arm, as a checked Python API over the kernels.

``τ = M(q) q̈ + Vm(q, q̇) q̇ + G(q) + F(q̇)`` (paper, eq. 1), with M including the rotor armature
and F(q̇) = B q̇ + F_c sign(q̇) the joint friction.

**What does not scale with link mass.** The paper's parameter vector φ holds the link masses
only (I_izz/m_i and l_ci held known). The rotor armature J_i, the viscous friction B_i and the
Coulomb friction F_ci belong to the drives, not the links, so they enter as a *known* term,
read from the MJCF like everything else:

    τ = Y(q, q̇, Q, Q̇) φ + Y_d(Q, Q̇) φ_d,   Y_d = [diag(Q̇) | diag(Q) | diag(sign Q)],
    φ_d = [J; B; F_c]  (shape (3n,)),

written with the reference velocity Q (not q̇) so that the friction compensation keeps the
adaptive law's Lyapunov function non-increasing (rᵀ(sign q̇ − sign Q) F_c ≤ 0 with r = Q − q̇).
``Y_d`` is also returned on its own so that a controller may adapt φ_d as extra parameters.
"""

from __future__ import annotations

import numpy as np

from ftcontrol.dynamics import planar
from ftcontrol.errors import NotPlanarChainError, state_vector
from ftcontrol.params import PlanarChainParams

#: Joint counts with a hand-derived closed form: 2 (section 3.1) and 3 (section 3.2).
SUPPORTED_DOF = (2, 3)


class AnalyticDynamics:
    """Hand-derived M, Vm, G, F and regressors of the planar 2R or 3R arm.

    Args:
        params: Parameters read from the compiled model (:func:`ftcontrol.planar_chain_params`).

    Raises:
        NotPlanarChainError: ``params.n`` has no closed form here (only 2 and 3 do).
    """

    def __init__(self, params: PlanarChainParams) -> None:
        if params.n not in SUPPORTED_DOF:
            raise NotPlanarChainError(
                f"a {params.n}-joint chain",
                f"closed forms exist for {SUPPORTED_DOF} joints only",
            )
        self.params = params
        self.n = params.n
        p = params
        self._l, self._lc, self._m, self._izz = p.length, p.com, p.mass, p.izz
        self._arm, self._ipm = p.armature, p.izz_per_mass

    def _vec(self, name: str, x: np.ndarray) -> np.ndarray:
        return state_vector(name, x, self.n)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) [kg·m²], shape (n, n), rotor armature included (eq. 64 for 2R)."""
        out = np.empty((self.n, self.n))
        planar.mass_matrix(self._l, self._lc, self._m, self._izz, self._arm, self._vec("q", q), out)
        return out

    def mass_matrix_derivative(self, q: np.ndarray) -> np.ndarray:
        """∂M/∂q, shape (n, n, n), ``[k, i, j] = ∂M_ij/∂q_k`` [kg·m²/rad]."""
        out = np.empty((self.n, self.n, self.n))
        planar.mass_matrix_derivative(self._l, self._lc, self._m, self._vec("q", q), out)
        return out

    def mass_matrix_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Ṁ(q, q̇) = Σ_k ∂M/∂q_k q̇_k [kg·m²/s], shape (n, n)."""
        return np.tensordot(self._vec("qd", qd), self.mass_matrix_derivative(q), axes=1)

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Vm(q, q̇) [kg·m²/s] in closed form (eq. 32 for 2R, 95-103 for 3R), shape (n, n)."""
        out = np.empty((self.n, self.n))
        planar.coriolis_matrix(
            self._l, self._lc, self._m, self._vec("q", q), self._vec("qd", qd), out
        )
        return out

    def coriolis_matrix_kronecker(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Vm(q, q̇) [kg·m²/s] by the Kronecker form of eq. 26-27, shape (n, n)."""
        return planar.coriolis_matrix_kronecker(self.mass_matrix_derivative(q), self._vec("qd", qd))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) [N·m], shape (n,): zero, since every axis is vertical (checked on load)."""
        self._vec("q", q)
        return np.zeros(self.n)

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """F(q̇) = B q̇ + F_c sign(q̇) [N·m], shape (n,)."""
        qd = self._vec("qd", qd)
        return self.params.damping * qd + self.params.frictionloss * np.sign(qd)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """τ = M q̈ + Vm q̇ + G + F(q̇) [N·m], shape (n,) (eq. 1)."""
        qdd = self._vec("qdd", qdd)
        return (
            self.mass_matrix(q) @ qdd
            + self.coriolis_matrix(q, qd) @ self._vec("qd", qd)
            + self.gravity(q)
            + self.friction(qd)
        )

    def regressor(self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray) -> np.ndarray:
        """Mass regressor Y(q, q̇, Q, Q̇) [N·m/kg], shape (n, n): Y m = M_links Q̇ + Vm Q.

        M_links is M without the armature, which does not scale with the link masses.
        """
        out = np.empty((self.n, self.n))
        planar.regressor(
            self._l,
            self._lc,
            self._ipm,
            self._vec("q", q),
            self._vec("qd", qd),
            self._vec("Q", Q),
            self._vec("Qd", Qd),
            out,
        )
        return out

    def drive_regressor(self, Q: np.ndarray, Qd: np.ndarray) -> np.ndarray:
        """Y_d(Q, Q̇) = [diag(Q̇) | diag(Q) | diag(sign Q)], shape (n, 3n)."""
        Q, Qd = self._vec("Q", Q), self._vec("Qd", Qd)
        return np.hstack([np.diag(Qd), np.diag(Q), np.diag(np.sign(Q))])

    def drive_parameters(self) -> np.ndarray:
        """φ_d = [J; B; F_c] (armature [kg·m²], viscous [N·m·s/rad], Coulomb [N·m]), (3n,)."""
        p = self.params
        return np.concatenate([p.armature, p.damping, p.frictionloss])
