"""Each real erratum of docs/errata.md, decided by a check that can tell printed from correct.

The printed form is coded here exactly as printed (OCR damage removed, nothing else); the test
shows it disagrees with the truth (Pinocchio, or finite differences) by far more than
round-off, while ftcontrol's corrected form agrees to round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import ftcontrol
from ftcontrol.locked_ik import locked_joint2_ik
from ftcontrol.verify import _fd


@pytest.fixture(scope="module")
def setup(scara):
    hand = ftcontrol.AnalyticDynamics(scara.params)
    ref = ftcontrol.PinocchioDynamics.from_mjcf(scara.path)
    rng = np.random.default_rng(7)
    states = [tuple(rng.uniform(-2, 2, 3) for _ in range(4)) for _ in range(50)]
    return scara.params, hand, ref, states


def _terms(p, q):
    l1, l2 = p.length[:2]
    lc2, lc3 = p.com[1], p.com[2]
    s2, c2, s3, c3 = math.sin(q[1]), math.cos(q[1]), math.sin(q[2]), math.cos(q[2])
    s23, c23 = math.sin(q[1] + q[2]), math.cos(q[1] + q[2])
    return dict(
        yb=l1 * l2 * s2,
        yB=l1 * l2 * c2,
        yc=l2 * lc3 * s3,
        yC=l2 * lc3 * c3,
        yd=l1 * lc3 * s23,
        yD=l1 * lc3 * c23,
        ya=l1 * lc2 * s2,
        yA=l1 * lc2 * c2,
    )


def _worst_rel(pairs) -> float:
    return max(float(np.max(np.abs(a - b)) / np.max(np.abs(b))) for a, b in pairs)


def _y13(p, q, qd, Q, Qd, *, sign_q2=-1.0, two_c=2.0, two_d=2.0, a3_qd3=True) -> float:
    """Y13 (link 3's column, row 1) term by term as eq. 43/117 print it; the keywords are the
    printed defects (eq. 117: sign_q2=+1, two_c=two_d=1, a3_qd3=False; eq. 43: a3_qd3=False)
    and their defaults the corrected form."""
    t = _terms(p, q)
    a3, lc3 = p.izz_per_mass[2], p.com[2]
    l1, l2 = p.length[:2]
    bd, cd = t["yb"] + t["yd"], t["yc"] + t["yd"]
    return (
        -(bd * qd[1] + cd * qd[2]) * Q[0]
        - bd * (qd[0] + qd[1]) * Q[1]
        + sign_q2 * cd * qd[2] * Q[1]
        - cd * (qd[0] + qd[1] + qd[2]) * Q[2]
        + (a3 + l1**2 + l2**2 + lc3**2 + 2 * t["yB"] + two_c * t["yC"] + two_d * t["yD"]) * Qd[0]
        + (a3 + l2**2 + lc3**2 + t["yB"] + 2 * t["yC"] + t["yD"]) * Qd[1]
        + ((a3 if a3_qd3 else 0.0) + lc3**2 + t["yC"] + t["yD"]) * Qd[2]
    )


def _y23(p, q, qd, Q, Qd, *, qd3_length: float) -> float:
    """Y23 (link 3's column, row 2) term by term as eq. 120 prints it, with the length whose
    square stands in the Q̇3 term given (printed: l2; correct: lc3)."""
    t = _terms(p, q)
    a3, lc3, l2 = p.izz_per_mass[2], p.com[2], p.length[1]
    return (
        ((t["yb"] + t["yd"]) * qd[0] - t["yc"] * qd[2]) * Q[0]
        - t["yc"] * qd[2] * Q[1]
        - t["yc"] * (qd[0] + qd[1] + qd[2]) * Q[2]
        + (a3 + l2**2 + lc3**2 + t["yB"] + 2 * t["yC"] + t["yD"]) * Qd[0]
        + (a3 + l2**2 + lc3**2 + 2 * t["yC"]) * Qd[1]
        + (a3 + qd3_length**2 + t["yC"]) * Qd[2]
    )


def _against_pinocchio(setup, row: int, form) -> float:
    """Worst relative error of ``form(p, q, qd, Q, Qd)`` against Pinocchio's Y[row, 2]."""
    p, _, ref, states = setup
    return _worst_rel(
        (np.array(form(p, *s)), np.array(ref.mass_regressor(*s)[row, 2])) for s in states
    )


def test_eq43_y13_needs_i3zz_over_m3_in_the_qdot3_term(setup) -> None:
    """Printed: (l_c3² + y_C + y_D) Q̇3. Correct: (I_3zz/m_3 + l_c3² + y_C + y_D) Q̇3."""
    assert _against_pinocchio(setup, 0, _y13) < 1e-12  # the corrected form (measured 1e-14)
    assert _against_pinocchio(setup, 0, lambda *a: _y13(*a, a3_qd3=False)) > 1e-3


def test_eq117_sign_and_factors(setup) -> None:
    """Eq. 117 as printed: +(y_c + y_d) θ̇3 Q2, a single factor 2 on l1 l2 cos θ2 only, and no
    I_3zz/m_3 in the Q̇3 term; eq. 43 has the first two right. Each defect alone is an error,
    and with all three corrected the form agrees with Pinocchio to round-off."""
    printed = {"sign_q2": 1.0, "two_c": 1.0, "two_d": 1.0, "a3_qd3": False}
    assert _against_pinocchio(setup, 0, lambda *a: _y13(*a, **printed)) > 1e-2
    for key, value in printed.items():
        assert _against_pinocchio(setup, 0, lambda *a, k=key, v=value: _y13(*a, **{k: v})) > 1e-3
    assert _against_pinocchio(setup, 0, _y13) < 1e-12


def test_eq120_y23_qdot3_term_has_lc3_squared_not_l2_squared(setup) -> None:
    """Printed: (I_3zz/m_3 + l_2² + l_2 l_c3 cos θ3) Q̇3. Correct: l_c3² (eq. 46 has it)."""
    p = setup[0]
    assert _against_pinocchio(setup, 1, lambda *a: _y23(*a, qd3_length=p.com[2])) < 1e-12
    assert _against_pinocchio(setup, 1, lambda *a: _y23(*a, qd3_length=p.length[1])) > 1e-2


def test_eq69_recipe_must_remove_the_whole_inertia_of_the_other_links(scara) -> None:
    """Eq. 69-72/106-114 set m_k = 0 for k ≠ j. Zeroing the mass but keeping I_kzz leaves
    I_2zz/m_1 + I_3zz/m_1 in Y11; the paper's own result (eq. 74/115) has only I_1zz/m_1."""
    model = ftcontrol.build_pinocchio_model(scara.path)
    q, qd, Q, Qd = np.array([0.1, 0.7, -0.4]), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0])
    only1 = model.copy()
    for k in (2, 3):  # mass to zero, rotational inertia about the COM kept
        inertia = model.inertias[k]
        only1.inertias[k] = pin.Inertia(0.0, inertia.lever, inertia.inertia)
    only1.armature[:] = 0.0
    data = only1.createData()
    y11_printed_recipe = pin.rnea(only1, data, q, qd, Qd)[0] / model.inertias[1].mass
    p = scara.params
    y11_eq115 = p.izz_per_mass[0] + p.com[0] ** 2  # times Q̇1 = 1
    y11_ref = ftcontrol.PinocchioDynamics(model).mass_regressor(q, qd, Q, Qd)[0, 0]
    assert y11_ref == pytest.approx(y11_eq115, rel=1e-12)
    assert y11_printed_recipe - y11_eq115 == pytest.approx((p.izz[1] + p.izz[2]) / p.mass[0])


# ---- eq. 50-63: inverse kinematics around a locked joint 2 -------------------------------

L = (0.325, 0.275, 0.2)
THETA2 = 1.1


def _phi_path(t: float) -> tuple[float, float, float]:
    """A smooth φ(t) and its derivatives, to test v(φ(t)) of eq. 58-60."""
    return 0.6 + 0.5 * math.sin(2 * t), math.cos(2 * t), -2 * math.sin(2 * t)


def _v(phi: float, lv: float, l3: float) -> float:
    return l3 * math.sin(phi) / (lv + l3 * math.cos(phi))  # eq. 58


def test_eq59_60_printed_derivatives_of_v_are_wrong() -> None:
    from ftcontrol.locked_ik import virtual_link

    lv, _, _ = virtual_link(L[0], L[1], THETA2)
    l3 = L[2]
    t = 0.4
    phi, phid, phidd = _phi_path(t)
    fd1 = float(_fd(lambda h: np.array(_v(_phi_path(t + h)[0], lv, l3)), 1e-3))
    fd2 = float(
        _fd(
            lambda h: np.array(_fd(lambda k: np.array(_v(_phi_path(t + h + k)[0], lv, l3)), 1e-3)),
            1e-3,
        )
    )
    c, s = math.cos(phi), math.sin(phi)
    den = lv + l3 * c
    printed59 = l3 / den * (l3 * s**2 / den + c / den) * phid
    printed60 = (
        l3 * s / den**2 * (2 * l3**2 * s**2 / den + 3 * l3 * c - 1) * phid**2
        + l3 / den * (l3 * s**2 / den + c) * phidd
    )
    dv = l3 * (lv * c + l3) / den**2
    ddv = l3 * s * (2 * l3**2 + l3 * lv * c - lv**2) / den**3
    assert dv * phid == pytest.approx(fd1, rel=1e-8)
    assert ddv * phid**2 + dv * phidd == pytest.approx(fd2, rel=1e-5)  # nested FD: ~1e-7
    assert abs(printed59 - fd1) > 0.1 * abs(fd1)
    assert abs(printed60 - fd2) > 0.1 * abs(fd2)


def test_eq62_denominator_is_x2_plus_y2() -> None:
    """Printed: (xẏ − ẋy)/(r² + v²). With r = √(x² + y²) it is off by v²; correct: r²."""
    out = np.empty(7)
    x, y, xd, yd = 0.45, 0.25, -0.1, 0.3
    locked_joint2_ik(*L, THETA2, 1.0, x, y, xd, yd, 0.0, 0.0, out)

    def theta1(h: float) -> np.ndarray:
        o = np.empty(7)
        locked_joint2_ik(*L, THETA2, 1.0, x + h * xd, y + h * yd, xd, yd, 0.0, 0.0, o)
        return np.array(o[0])

    def v_along(h: float) -> np.ndarray:  # v of eq. 58 at the IK's own θ3 (FK-checked below)
        o = np.empty(7)
        locked_joint2_ik(*L, THETA2, 1.0, x + h * xd, y + h * yd, xd, yd, 0.0, 0.0, o)
        return np.array(_v(o[1] + gamma, lv, L[2]))

    from ftcontrol.locked_ik import virtual_link

    lv, _, gamma = virtual_link(L[0], L[1], THETA2)
    fd = float(_fd(theta1, 1e-4))
    assert out[2] == pytest.approx(fd, rel=1e-9)
    # eq. 62 term by term, v̇ by finite differences: only the first denominator differs
    v, vd = float(v_along(0.0)), float(_fd(v_along, 1e-4))
    cross, r2 = x * yd - xd * y, x * x + y * y
    printed = cross / (r2 + v * v) - vd / (1.0 + v * v)
    corrected = cross / r2 - vd / (1.0 + v * v)
    assert corrected == pytest.approx(fd, rel=1e-9)
    assert abs(printed - fd) > 1e-3 * abs(fd)


def test_eq57_arctan_of_y_over_x_loses_the_quadrant() -> None:
    """For a target with x < 0 the printed arctan(y/x) puts the arm on the wrong side."""
    from ftcontrol.kinematics import forward_kinematics

    out = np.empty(7)
    x, y = -0.35, 0.25
    locked_joint2_ik(*L, THETA2, 1.0, x, y, 0.0, 0.0, 0.0, 0.0, out)
    pos = np.empty(2)
    forward_kinematics(np.array(L), np.array([out[0], THETA2, out[1]]), pos)
    np.testing.assert_allclose(pos, [x, y], atol=1e-14)
    theta1_printed = out[0] - math.atan2(y, x) + math.atan(y / x)
    forward_kinematics(np.array(L), np.array([theta1_printed, THETA2, out[1]]), pos)
    assert np.hypot(pos[0] - x, pos[1] - y) > 0.5  # meters: mirrored through the base
