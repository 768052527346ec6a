"""Inverse kinematics of the 3R arm around a locked joint 2 (paper, eq. 50-63, corrected).

With joint 2 locked at θ2*, links 1 and 2 form one rigid *virtual link* from joint 1 to
joint 3, of length and angle (relative to link 1)

    l_v = √(l1² + l2² + 2 l1 l2 cos θ2*),   θ_β = atan2(l2 sin θ2*, l1 + l2 cos θ2*),

and link 3 makes the angle φ = θ3 + θ_γ with it, θ_γ = θ2* − θ_β. The arm is then a 2R arm
(l_v, l3) and, for an end-effector target (x, y) with its velocity and acceleration,

    u  = (x² + y² − l_v² − l3²) / (2 l_v l3)                        (eq. 51)
    φ  = σ arccos u,  θ3 = φ − θ_γ                                  (eq. 50/54, σ = ±1)
    v  = l3 sin φ / (l_v + l3 cos φ)                                (eq. 58)
    θ1 = atan2(y, x) − atan2(l3 sin φ, l_v + l3 cos φ) − θ_β       (eq. 57/61)

σ is the elbow branch; the paper prints σ = +1 only. Derivatives follow by the chain rule; the
printed eq. 59, 60 and 62 are wrong (see docs/errata.md) and the forms below are checked
against finite differences in tests/test_locked_ik.py.
"""

from __future__ import annotations

import math

from numba import njit

#: Layout of the output vector of :func:`locked_joint2_ik`.
OUT_THETA1, OUT_THETA3, OUT_DTHETA1, OUT_DTHETA3, OUT_DDTHETA1, OUT_DDTHETA3, OUT_U = range(7)
#: Size of that output vector.
OUT_SIZE = 7


@njit(cache=True)
def virtual_link(l1, l2, theta2):
    """(l_v [m], θ_β [rad], θ_γ [rad]) of links 1-2 frozen at joint-2 angle θ2* [rad]."""
    lv = math.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * math.cos(theta2))
    beta = math.atan2(l2 * math.sin(theta2), l1 + l2 * math.cos(theta2))
    return lv, beta, theta2 - beta


@njit(cache=True)
def locked_joint2_ik(l1, l2, l3, theta2, sigma, x, y, xd, yd, xdd, ydd, out):
    """Joint 1 and 3 positions, speeds and accelerations that put the end-effector at (x, y).

    Args:
        l1, l2, l3: Link lengths [m] (l3 to the end-effector).
        theta2: Locked angle of joint 2 [rad].
        sigma: Elbow branch, +1.0 or −1.0 (sign of φ = θ3 + θ_γ).
        x, y, xd, yd, xdd, ydd: End-effector target [m], velocity [m/s], acceleration [m/s²];
            the target must be reachable: |u| < 1 (see :func:`ftcontrol.locked_ik` callers).
        out: (7,) output: θ1, θ3 [rad], θ̇1, θ̇3 [rad/s], θ̈1, θ̈3 [rad/s²], u.
    """
    lv, beta, gamma = virtual_link(l1, l2, theta2)
    rho2 = x * x + y * y
    u = (rho2 - lv * lv - l3 * l3) / (2.0 * lv * l3)  # eq. 51
    ud = (x * xd + y * yd) / (lv * l3)  # eq. 52
    udd = (xd * xd + yd * yd + x * xdd + y * ydd) / (lv * l3)  # eq. 53
    s = math.sqrt(1.0 - u * u)
    phi = sigma * math.acos(u)  # eq. 50/54 for σ = +1
    phid = -sigma * ud / s  # eq. 55 for σ = +1
    phidd = -sigma * (udd / s + u * ud * ud / (s * s * s))  # eq. 56 for σ = +1
    cphi, sphi = math.cos(phi), math.sin(phi)
    den = lv + l3 * cphi
    v = l3 * sphi / den  # eq. 58
    dv = l3 * (lv * cphi + l3) / (den * den)  # dv/dφ: eq. 59 corrected
    ddv = l3 * sphi * (2.0 * l3 * l3 + l3 * lv * cphi - lv * lv) / (den * den * den)
    vd = dv * phid
    vdd = ddv * phid * phid + dv * phidd  # eq. 60 corrected
    w = 1.0 + v * v
    cross = x * yd - xd * y
    out[OUT_THETA1] = math.atan2(y, x) - math.atan2(l3 * sphi, den) - beta  # eq. 57/61
    out[OUT_THETA3] = phi - gamma
    out[OUT_DTHETA1] = cross / rho2 - vd / w  # eq. 62 corrected
    out[OUT_DTHETA3] = phid
    out[OUT_DDTHETA1] = (
        (x * ydd - xdd * y) / rho2
        + 2.0 * (x * y * (xd * xd - yd * yd) - xd * yd * (x * x - y * y)) / (rho2 * rho2)
        - vdd / w
        + 2.0 * v * vd * vd / (w * w)
    )  # eq. 63
    out[OUT_DDTHETA3] = phidd
    out[OUT_U] = u
