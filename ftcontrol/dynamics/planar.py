"""Hand-derived dynamics of the planar 2R and 3R arms (paper, section 3 and appendices A-D).

These are the closed forms of the paper, with the errata of ``docs/errata.md`` applied, written
once as Numba kernels: the controller calls the same functions from MuJoCo's control callback
that the tests and ``ftcontrol verify`` check against Pinocchio and MuJoCo.

Conventions (shapes for a chain of n joints):

* ``l, lc, m, izz, ipm, arm`` are ``(n,)`` arrays: link length [m], centre-of-mass distance
  [m], link mass [kg], I_izz about the centre of mass [kg·m²], I_izz/m_i [m²], rotor armature
  [kg·m²] (see :class:`ftcontrol.params.PlanarChainParams`).
* ``q, qd`` are joint angles [rad] and speeds [rad/s]; ``Q, Qd`` are the Slotine–Li reference
  velocity Q = q̇_d + Λe [rad/s] and its derivative Q̇ = q̈_d + Λė [rad/s²] (eq. 65-68, 104-105).
* M is ``(n, n)`` [kg·m²]; Vm is ``(n, n)`` [kg·m²/s] with Vm q̇ the Coriolis and centrifugal
  torque [N·m]; ∂M/∂q is ``(n, n, n)`` with ``dM[k, i, j] = ∂M_ij/∂q_k``; the mass regressor Y
  is ``(n, n)`` [N·m/kg] with Y φ = M Q̇ + Vm Q for φ = the link masses (armature excluded).

Every kernel writes into ``out`` and returns nothing, so the control loop allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# ----------------------------------------------------------------------------------------
# 2R: appendix A (eq. 64), section 3.1.1 (eq. 32), appendix B (eq. 74-81)
# ----------------------------------------------------------------------------------------


@njit(cache=True)
def sign(x):
    """sign(x) of the Coulomb term F_c sign(q̇): ±1, and 0 at exactly 0 (no dead zone)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True)
def mass_matrix_2r(l, lc, m, izz, arm, q, out):
    """M(q) of the 2R arm, eq. 64 plus the rotor armature on the diagonal."""
    c2 = math.cos(q[1])
    a = m[1] * l[0] * lc[1]
    m22 = izz[1] + m[1] * lc[1] ** 2
    m12 = m22 + a * c2
    out[0, 0] = izz[0] + m[0] * lc[0] ** 2 + m22 + m[1] * l[0] ** 2 + 2.0 * a * c2 + arm[0]
    out[0, 1] = m12
    out[1, 0] = m12
    out[1, 1] = m22 + arm[1]


@njit(cache=True)
def mass_matrix_derivative_2r(l, lc, m, q, out):
    """∂M/∂q of the 2R arm, ``out[k, i, j] = ∂M_ij/∂q_k``; M depends on q2 only."""
    s2 = math.sin(q[1])
    h = m[1] * l[0] * lc[1] * s2
    out[:] = 0.0
    out[1, 0, 0] = -2.0 * h
    out[1, 0, 1] = -h
    out[1, 1, 0] = -h


@njit(cache=True)
def coriolis_matrix_2r(l, lc, m, q, qd, out):
    """Vm(q, q̇) of the 2R arm in closed form, eq. 32 (the Christoffel form of eq. 26-27)."""
    h = m[1] * l[0] * lc[1] * math.sin(q[1])
    out[0, 0] = -h * qd[1]
    out[0, 1] = -h * (qd[0] + qd[1])
    out[1, 0] = h * qd[0]
    out[1, 1] = 0.0


@njit(cache=True)
def regressor_2r(l, lc, ipm, q, qd, Q, Qd, out):
    """Mass regressor Y of the 2R arm, eq. 74-77 / 80-81 (y_a, y_A of eq. 78-79)."""
    ya = l[0] * lc[1] * math.sin(q[1])
    yA = l[0] * lc[1] * math.cos(q[1])
    k2 = ipm[1] + lc[1] ** 2
    out[0, 0] = (ipm[0] + lc[0] ** 2) * Qd[0]
    out[0, 1] = (
        l[0] ** 2 * Qd[0]
        + k2 * (Qd[0] + Qd[1])
        + yA * (2.0 * Qd[0] + Qd[1])
        - ya * (Q[0] * qd[1] + Q[1] * (qd[0] + qd[1]))
    )
    out[1, 0] = 0.0
    out[1, 1] = ya * qd[0] * Q[0] + yA * Qd[0] + k2 * (Qd[0] + Qd[1])


# ----------------------------------------------------------------------------------------
# 3R: section 3.2 (eq. 39), appendix C (eq. 82-103), appendix D (eq. 115-129)
# ----------------------------------------------------------------------------------------


@njit(cache=True)
def mass_matrix_3r(l, lc, m, izz, arm, q, out):
    """M(q) of the 3R arm plus the rotor armature on the diagonal.

    The paper prints no M for 3 DOF; this is the one from which eq. 82-90 follow, with
    a = m2 l1 lc2 + m3 l1 l2 (cos θ2), b = m3 l2 lc3 (cos θ3), d = m3 l1 lc3 (cos(θ2+θ3)).
    """
    c2 = math.cos(q[1])
    c3 = math.cos(q[2])
    c23 = math.cos(q[1] + q[2])
    a = (m[1] * lc[1] + m[2] * l[1]) * l[0] * c2
    b = m[2] * l[1] * lc[2] * c3
    d = m[2] * l[0] * lc[2] * c23
    m33 = izz[2] + m[2] * lc[2] ** 2
    m22 = izz[1] + m[1] * lc[1] ** 2 + m33 + m[2] * l[1] ** 2 + 2.0 * b
    out[0, 0] = (
        izz[0]
        + m[0] * lc[0] ** 2
        + m22
        - 2.0 * b
        + (m[1] + m[2]) * l[0] ** 2
        + 2.0 * (a + b + d)
        + arm[0]
    )
    out[0, 1] = m22 + a + d
    out[0, 2] = m33 + b + d
    out[1, 1] = m22 + arm[1]
    out[1, 2] = m33 + b
    out[2, 2] = m33 + arm[2]
    out[1, 0] = out[0, 1]
    out[2, 0] = out[0, 2]
    out[2, 1] = out[1, 2]


@njit(cache=True)
def mass_matrix_derivative_3r(l, lc, m, q, out):
    """∂M/∂q of the 3R arm, ``out[k, i, j] = ∂M_ij/∂q_k``; M depends on q2 and q3."""
    sa = (m[1] * lc[1] + m[2] * l[1]) * l[0] * math.sin(q[1])  # c_a + c_b, eq. 91-92
    sb = m[2] * l[1] * lc[2] * math.sin(q[2])  # c_c, eq. 93
    sd = m[2] * l[0] * lc[2] * math.sin(q[1] + q[2])  # c_d, eq. 94
    out[:] = 0.0
    # ∂/∂q2
    out[1, 0, 0] = -2.0 * (sa + sd)
    out[1, 0, 1] = -(sa + sd)
    out[1, 0, 2] = -sd
    # ∂/∂q3
    out[2, 0, 0] = -2.0 * (sb + sd)
    out[2, 0, 1] = -(2.0 * sb + sd)
    out[2, 0, 2] = -(sb + sd)
    out[2, 1, 1] = -2.0 * sb
    out[2, 1, 2] = -sb
    for k in range(1, 3):
        for i in range(3):
            for j in range(i):
                out[k, i, j] = out[k, j, i]


@njit(cache=True)
def coriolis_matrix_3r(l, lc, m, q, qd, out):
    """Vm(q, q̇) of the 3R arm in closed form, eq. 95-103 (c_a..c_d of eq. 91-94)."""
    cab = (m[1] * lc[1] + m[2] * l[1]) * l[0] * math.sin(q[1])  # c_a + c_b
    cc = m[2] * l[1] * lc[2] * math.sin(q[2])
    cd = m[2] * l[0] * lc[2] * math.sin(q[1] + q[2])
    w1 = qd[0]
    w12 = qd[0] + qd[1]
    w123 = w12 + qd[2]
    out[0, 0] = -cab * qd[1] - cc * qd[2] - cd * (qd[1] + qd[2])
    out[0, 1] = -cab * w12 - cc * qd[2] - cd * w123
    out[0, 2] = -(cc + cd) * w123
    out[1, 0] = (cab + cd) * w1 - cc * qd[2]
    out[1, 1] = -cc * qd[2]
    out[1, 2] = -cc * w123
    out[2, 0] = cc * w12 + cd * w1
    out[2, 1] = cc * w12
    out[2, 2] = 0.0


@njit(cache=True)
def regressor_3r(l, lc, ipm, q, qd, Q, Qd, out):
    """Mass regressor Y of the 3R arm, eq. 41-49 with the errata (I_3zz/m_3 in Y13's Q̇3 term).

    y_a, y_A (eq. 78-79) and y_b, y_c, y_d, y_B, y_C, y_D (eq. 124-129).
    """
    s2 = math.sin(q[1])
    c2 = math.cos(q[1])
    ya = l[0] * lc[1] * s2
    yA = l[0] * lc[1] * c2
    yb = l[0] * l[1] * s2
    yB = l[0] * l[1] * c2
    yc = l[1] * lc[2] * math.sin(q[2])
    yC = l[1] * lc[2] * math.cos(q[2])
    yd = l[0] * lc[2] * math.sin(q[1] + q[2])
    yD = l[0] * lc[2] * math.cos(q[1] + q[2])
    k2 = ipm[1] + lc[1] ** 2
    k3 = ipm[2] + lc[2] ** 2
    w12 = qd[0] + qd[1]
    w123 = w12 + qd[2]
    out[0, 0] = (ipm[0] + lc[0] ** 2) * Qd[0]
    out[0, 1] = (
        -ya * (qd[1] * Q[0] + w12 * Q[1]) + (k2 + l[0] ** 2 + 2.0 * yA) * Qd[0] + (k2 + yA) * Qd[1]
    )
    out[0, 2] = (
        -(yb + yd) * (qd[1] * Q[0] + w12 * Q[1])
        - (yc + yd) * (qd[2] * (Q[0] + Q[1]) + w123 * Q[2])
        + (k3 + l[0] ** 2 + l[1] ** 2 + 2.0 * (yB + yC + yD)) * Qd[0]
        + (k3 + l[1] ** 2 + yB + 2.0 * yC + yD) * Qd[1]
        + (k3 + yC + yD) * Qd[2]
    )
    out[1, 0] = 0.0
    out[1, 1] = ya * qd[0] * Q[0] + (k2 + yA) * Qd[0] + k2 * Qd[1]
    out[1, 2] = (
        (yb + yd) * qd[0] * Q[0]
        - yc * (qd[2] * (Q[0] + Q[1] + Q[2]) + w12 * Q[2])
        + (k3 + l[1] ** 2 + yB + 2.0 * yC + yD) * Qd[0]
        + (k3 + l[1] ** 2 + 2.0 * yC) * Qd[1]
        + (k3 + yC) * Qd[2]
    )
    out[2, 0] = 0.0
    out[2, 1] = 0.0
    out[2, 2] = (
        yd * qd[0] * Q[0]
        + yc * w12 * (Q[0] + Q[1])
        + (k3 + yC + yD) * Qd[0]
        + (k3 + yC) * Qd[1]
        + k3 * Qd[2]
    )


# ----------------------------------------------------------------------------------------
# Dispatch on n, so that one compiled control kernel serves both arms
# ----------------------------------------------------------------------------------------


@njit(cache=True)
def mass_matrix(l, lc, m, izz, arm, q, out):
    """M(q) [kg·m²] of the 2R or 3R arm, into ``out`` (n, n)."""
    if q.shape[0] == 2:
        mass_matrix_2r(l, lc, m, izz, arm, q, out)
    else:
        mass_matrix_3r(l, lc, m, izz, arm, q, out)


@njit(cache=True)
def coriolis_matrix(l, lc, m, q, qd, out):
    """Vm(q, q̇) [kg·m²/s] of the 2R or 3R arm, into ``out`` (n, n)."""
    if q.shape[0] == 2:
        coriolis_matrix_2r(l, lc, m, q, qd, out)
    else:
        coriolis_matrix_3r(l, lc, m, q, qd, out)


@njit(cache=True)
def mass_matrix_derivative(l, lc, m, q, out):
    """∂M/∂q of the 2R or 3R arm, into ``out`` (n, n, n)."""
    if q.shape[0] == 2:
        mass_matrix_derivative_2r(l, lc, m, q, out)
    else:
        mass_matrix_derivative_3r(l, lc, m, q, out)


@njit(cache=True)
def regressor(l, lc, ipm, q, qd, Q, Qd, out):
    """Mass regressor Y [N·m/kg] of the 2R or 3R arm, into ``out`` (n, n)."""
    if q.shape[0] == 2:
        regressor_2r(l, lc, ipm, q, qd, Q, Qd, out)
    else:
        regressor_3r(l, lc, ipm, q, qd, Q, Qd, out)


def coriolis_matrix_kronecker(dMdq: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Vm by the paper's eq. 26-27: Vm = ½(Ṁ + Uᵀ − U), U = (I ⊗ q̇ᵀ) ∂M/∂q.

    Args:
        dMdq: ∂M/∂q, shape (n, n, n), ``dMdq[k, i, j] = ∂M_ij/∂q_k``. Stacked as in eq. 31/38
            (block k on top of block k+1) it is the (n², n) matrix of eq. 27.
        qd: q̇ [rad/s], shape (n,).

    Returns:
        Vm [kg·m²/s], shape (n, n).
    """
    n = qd.shape[0]
    stacked = dMdq.reshape(n * n, n)  # rows (k, i): the blocks ∂M/∂q_k one above the other
    kron = np.kron(np.eye(n), qd[None, :])  # I ⊗ q̇ᵀ, shape (n, n²), eq. 30/37
    u = kron @ stacked
    m_dot = np.tensordot(qd, dMdq, axes=1)  # Ṁ = Σ_k ∂M/∂q_k q̇_k
    return 0.5 * (m_dot + u.T - u)
