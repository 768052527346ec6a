"""Rigid-body dynamics of any serial chain of hinge and slide joints on a fixed base, gravity
included, compiled with Numba for the per-step path (no Python per call).

The chain is read once from MuJoCo's **compiled** model (:func:`serial_chain`): its bodies'
poses at ``qpos0``, joint axes and anchors, masses, centres of mass and inertias (bodies
welded to a link without a joint of their own are merged into it), the rotor armature. Every
per-step quantity then comes from one recursive Newton–Euler pass (:func:`slotine_li`):

* M(q) [kg·m²] (n, n), column j = RNEA(q, 0, e_j) without gravity, armature on the diagonal;
* the Christoffel C(q, q̇) [N·m·s] (n, n): C(q, v) w is the symmetric bilinear form
  Γ(v, w) of the recursion's velocity products, so one pass polarized in (v, w) gives
  C(q, q̇) Q exactly (Ṁ − 2C is then skew-symmetric); column j = C e_j;
* G(q) [N·m] (n,) = RNEA(q, 0, 0) with gravity;
* the Slotine–Li torque M(q) Q̇ + C(q, q̇) Q + G(q) [N·m] (n,) (:func:`slotine_li`), one
  forward pass and one backward (the plain RNEA is its case Q = q̇);
* its regressor in two parameterisations, linear in the inertial parameters:
  :func:`regressor_standard` (n, 10 n), the standard 10 parameters per link
  π = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] in the link frame (inertia
  about the link frame's origin, Pinocchio's order), and :func:`regressor_mass` (n, n), the
  paper's: one mass per link, c and I/m held known (column j = the standard block of link j
  times its parameters per unit mass).

Link frames: link k's frame has the orientation of its MuJoCo body and its origin at joint k's
anchor (so a hinge turns about an axis through the origin); the base is the world frame. The
packed arrays (:class:`SerialChain`): ``K`` (n, 17) the kinematics, ``P`` (n, 10) the standard
parameters, ``armature`` (n,), ``gravity`` (3,) [m/s²] in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from ftcontrol.errors import ModelStructureError, state_vector

# columns of K
K_TYPE = 0  # 0 hinge, 1 slide
K_R = 1  # 1..3: the link origin at q0 in the parent link's frame [m]
K_E = 4  # 4..12: the link's orientation at q0 in the parent's frame, row-major
K_AXIS = 13  # 13..15: the joint axis in the link frame (unit)
K_Q0 = 16  # qpos0 [rad or m]
K_COLS = 17
N_STD = 10  # standard parameters per link
HINGE, SLIDE = 0, 1


@dataclass(frozen=True)
class SerialChain:
    """A serial chain read from a compiled model, packed for the compiled functions.

    Attributes:
        joint_names: Joint names, base to tip, (n,).
        body_names: The MuJoCo body that carries each joint, (n,).
        K: Kinematics, (n, 17) (columns ``K_*``).
        P: Standard inertial parameters of each link in its frame, (n, 10) [kg, kg·m, kg·m²].
        armature: Rotor inertia at each joint [kg·m² or kg], (n,).
        damping: Viscous friction at each joint [N·m·s/rad], (n,) (actuator damping included).
        frictionloss: Coulomb friction at each joint [N·m], (n,).
        stiffness: Joint spring stiffness [N·m/rad], (n,); springref its rest angle, (n,).
        gravity: Gravity in the world frame [m/s²], (3,).
        tool: The ``end_effector`` site in the last link's frame [m], (3,) (zeros without one).
        has_tool: The model has an ``end_effector`` site on the last link.
        merged: For each link, the welded bodies merged into it, (n,) tuples of names.
    """

    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    K: np.ndarray
    P: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    frictionloss: np.ndarray
    stiffness: np.ndarray
    springref: np.ndarray
    gravity: np.ndarray
    tool: np.ndarray
    has_tool: bool
    merged: tuple[tuple[str, ...], ...]

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def mass(self) -> np.ndarray:
        """Link masses [kg], (n,) (welded bodies included)."""
        return self.P[:, 0].copy()

    @property
    def unit_params(self) -> np.ndarray:
        """Each link's standard parameters per unit mass, (n, 10) (the paper's parameterisation
        holds these known and estimates the masses)."""
        m = self.P[:, 0]
        out = np.zeros_like(self.P)
        nz = m > 0.0
        out[nz] = self.P[nz] / m[nz, None]
        return out


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def _vec_to_std(m: float, c: np.ndarray, i_c: np.ndarray) -> np.ndarray:
    """[m, m c, I_o] with I_o = I_c + m (|c|² E − c cᵀ), the inertia about the frame origin."""
    i_o = i_c + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])


def serial_chain(model: mujoco.MjModel, label: str = "model") -> SerialChain:
    """Read the serial chain of a compiled model (every joint of it is on the chain).

    Args:
        model: Compiled MuJoCo model.
        label: How to name the model in error messages (its file, usually).

    Raises:
        ModelStructureError: A joint is neither a hinge nor a slide, a body carries more than
            one joint, the joints do not form one chain from the fixed base (a branch, a
            floating body), naming the joint or body and what is supported.
    """
    n = model.njnt
    if n == 0:
        raise ModelStructureError(f"{label}: no joints")
    for j in range(n):
        t = int(model.jnt_type[j])
        if t not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            kind = mujoco.mjtJoint(t).name.removeprefix("mjJNT_").lower()
            what = "a floating body" if kind == "free" else f"a {kind} joint"
            raise ModelStructureError(
                f"{label}: joint {_name(model, mujoco.mjtObj.mjOBJ_JOINT, j)} is {kind} "
                f"({what}); a serial chain has hinge and slide joints only"
                + (" (ftcontrol.equip leaves free bodies out of the arm)" if kind == "free" else "")
            )
    bodies = [int(b) for b in model.jnt_bodyid]
    if len(set(bodies)) != n:
        twice = next(b for b in bodies if bodies.count(b) > 1)
        raise ModelStructureError(
            f"{label}: body {_name(model, mujoco.mjtObj.mjOBJ_BODY, twice)} carries more than "
            "one joint; a serial chain has one joint per body"
        )
    # chain order: each joint's body descends from the previous joint's body
    order = sorted(range(n), key=lambda j: bodies[j])
    if order != list(range(n)):
        raise ModelStructureError(f"{label}: joints are not numbered base to tip")

    def jointed_ancestor(b: int) -> int:
        """Index of the link whose body is b or b's nearest jointed ancestor (-1: the base)."""
        while b != 0:
            if b in bodies:
                return bodies.index(b)
            b = int(model.body_parentid[b])
        return -1

    for j in range(n):
        parent = jointed_ancestor(int(model.body_parentid[bodies[j]]))
        if parent != j - 1:
            what = "the fixed base" if parent == -1 else f"link {model.joint(parent).name}"
            raise ModelStructureError(
                f"{label}: joint {model.joint(j).name} (body "
                f"{_name(model, mujoco.mjtObj.mjOBJ_BODY, bodies[j])}) hangs from {what}, not "
                f"from the previous joint's link: not a serial chain (a branch, e.g. gripper "
                "fingers; ftcontrol.equip welds them)"
            )
    # poses at qpos0 (the compiled model's reference configuration)
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    K = np.zeros((n, K_COLS))
    R = [data.xmat[bodies[j]].reshape(3, 3).copy() for j in range(n)]
    A = [data.xanchor[j].copy() for j in range(n)]
    for j in range(n):
        Rp = np.eye(3) if j == 0 else R[j - 1]
        Ap = np.zeros(3) if j == 0 else A[j - 1]
        K[j, K_TYPE] = (
            HINGE if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) else SLIDE
        )
        K[j, K_R : K_R + 3] = Rp.T @ (A[j] - Ap)
        K[j, K_E : K_E + 9] = (Rp.T @ R[j]).ravel()
        axis = np.array(model.jnt_axis[j], dtype=float)
        K[j, K_AXIS : K_AXIS + 3] = axis / np.linalg.norm(axis)
        K[j, K_Q0] = model.qpos0[model.jnt_qposadr[j]]
    # inertial parameters: every body with mass goes to its nearest jointed ancestor's link
    P = np.zeros((n, N_STD))
    merged: list[list[str]] = [[] for _ in range(n)]
    for b in range(1, model.nbody):
        link = jointed_ancestor(b)
        if link < 0 or model.body_mass[b] == 0.0:
            continue
        m = float(model.body_mass[b])
        Rb = data.xmat[b].reshape(3, 3)
        Ri = np.empty(9)
        mujoco.mju_quat2Mat(Ri, model.body_iquat[b])
        Ri = Ri.reshape(3, 3)
        # into link `link`'s frame (origin at its anchor)
        Rl, Al = R[link], A[link]
        c_world = data.xpos[b] + Rb @ model.body_ipos[b]
        c = Rl.T @ (c_world - Al)
        rot = Rl.T @ Rb @ Ri
        i_c = rot @ np.diag(model.body_inertia[b]) @ rot.T
        P[link] += _vec_to_std(m, c, i_c)
        if b != bodies[link]:
            merged[link].append(_name(model, mujoco.mjtObj.mjOBJ_BODY, b))
    from ftcontrol.params import END_EFFECTOR_SITE, joint_armature, joint_damping

    tool = np.zeros(3)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, END_EFFECTOR_SITE)
    has_tool = site >= 0
    if has_tool:
        on = jointed_ancestor(int(model.site_bodyid[site]))
        if on != n - 1:
            raise ModelStructureError(
                f"{label}: site {END_EFFECTOR_SITE!r} is on body "
                f"{_name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.site_bodyid[site]))}, which "
                f"moves with joint {model.joint(on).name if on >= 0 else 'none (the base)'}, "
                f"not with the last joint {model.joint(n - 1).name}: put the tool site on the "
                "last link or a body welded to it"
            )
        tool = R[n - 1].T @ (data.site_xpos[site] - A[n - 1])
    dof = [int(model.jnt_dofadr[j]) for j in range(n)]
    return SerialChain(
        joint_names=tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(n)),
        body_names=tuple(_name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies),
        K=K,
        P=P,
        armature=np.asarray(joint_armature(model))[dof].copy(),
        damping=np.asarray(joint_damping(model))[dof].copy(),
        frictionloss=np.array(model.dof_frictionloss[dof], dtype=float),
        stiffness=np.array(model.jnt_stiffness, dtype=float),
        springref=np.array([model.qpos_spring[model.jnt_qposadr[j]] for j in range(n)]),
        gravity=np.array(model.opt.gravity, dtype=float),
        tool=tool,
        has_tool=has_tool,
        merged=tuple(tuple(m) for m in merged),
    )


# --- compiled kernels ---------------------------------------------------------------------------


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _joint_transform(K, j, qj, Rs, rs):
    """Joint j's rotation (child → parent coordinates) into Rs[j] and the child origin in the
    parent frame into rs[j], at the angle qj. Rows are indexed, not sliced: a slice is a new
    array object, whose reference counting cost as much as the arithmetic here."""
    d = qj - K[j, K_Q0]
    x, y, z = K[j, K_AXIS], K[j, K_AXIS + 1], K[j, K_AXIS + 2]
    if K[j, K_TYPE] == HINGE and x == 0.0 and y == 0.0 and z == 1.0:
        # the common case (a link frame with its z on the axis): Rot_z, a third of the work
        c, s = math.cos(d), math.sin(d)
        for a in range(3):
            e0, e1, e2 = K[j, K_E + 3 * a], K[j, K_E + 3 * a + 1], K[j, K_E + 3 * a + 2]
            Rs[j, a, 0] = e0 * c + e1 * s
            Rs[j, a, 1] = e1 * c - e0 * s
            Rs[j, a, 2] = e2
            rs[j, a] = K[j, K_R + a]
    elif K[j, K_TYPE] == HINGE:
        c, s = math.cos(d), math.sin(d)
        C = 1.0 - c
        r00, r01, r02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
        r10, r11, r12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
        r20, r21, r22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
        for a in range(3):
            e0, e1, e2 = K[j, K_E + 3 * a], K[j, K_E + 3 * a + 1], K[j, K_E + 3 * a + 2]
            Rs[j, a, 0] = e0 * r00 + e1 * r10 + e2 * r20
            Rs[j, a, 1] = e0 * r01 + e1 * r11 + e2 * r21
            Rs[j, a, 2] = e0 * r02 + e1 * r12 + e2 * r22
            rs[j, a] = K[j, K_R + a]
    else:
        for a in range(3):
            e0, e1, e2 = K[j, K_E + 3 * a], K[j, K_E + 3 * a + 1], K[j, K_E + 3 * a + 2]
            Rs[j, a, 0], Rs[j, a, 1], Rs[j, a, 2] = e0, e1, e2
            rs[j, a] = K[j, K_R + a] + (e0 * x + e1 * y + e2 * z) * d


@njit(cache=True)
def _kinematics(K, q, Rs, rs):
    """Every joint's R (child → parent coordinates) (n, 3, 3) and r (n, 3) at q."""
    for j in range(q.shape[0]):
        _joint_transform(K, j, q[j], Rs, rs)


@njit(cache=True)
def _forward(K, Rs, rs, gx, gy, gz, v, Q, Qd, Mo):
    """The forward pass of the Slotine–Li recursion at fixed kinematics: per link j, in its
    frame, ω_v and ω_Q (the angular velocities of the joint speeds v and Q), the acceleration
    terms ω̇ and a (the origin's; gravity as a base acceleration −g) of M Q̇ + C(q, v) Q + G,
    into Mo[j, 0:12] (n, 12).

    The Christoffel term C(q, v) Q is the symmetric bilinear form Γ(v, Q) of the plain Newton–
    Euler velocity products, polarized: ω × z q̇ becomes ½ (ω_v × z Q_j + ω_Q × z v_j),
    ω × (ω × r) becomes ½ (ω_v × (ω_Q × r) + ω_Q × (ω_v × r)) (Niemeyer and Slotine 1991).
    With Q = v it is the plain recursion: M Q̇ + C(q, v) v + G.
    """
    n = v.shape[0]
    wx = wy = wz = 0.0  # ω_v
    ux = uy = uz = 0.0  # ω_Q
    dx = dy = dz = 0.0  # ω̇
    ax, ay, az = -gx, -gy, -gz
    for j in range(n):
        rx, ry, rz = rs[j, 0], rs[j, 1], rs[j, 2]
        # the parent's rigid motion carried to the child origin (parent coordinates):
        # a + ω̇ × r + ½ (ω_v × (ω_Q × r) + ω_Q × (ω_v × r))
        sx, sy, sz = uy * rz - uz * ry, uz * rx - ux * rz, ux * ry - uy * rx  # ω_Q × r
        tx, ty, tz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # ω_v × r
        px = ax + (dy * rz - dz * ry) + 0.5 * ((wy * sz - wz * sy) + (uy * tz - uz * ty))
        py = ay + (dz * rx - dx * rz) + 0.5 * ((wz * sx - wx * sz) + (uz * tx - ux * tz))
        pz = az + (dx * ry - dy * rx) + 0.5 * ((wx * sy - wy * sx) + (ux * ty - uy * tx))
        # into the child's coordinates (Rᵀ)
        cw0 = Rs[j, 0, 0] * wx + Rs[j, 1, 0] * wy + Rs[j, 2, 0] * wz
        cw1 = Rs[j, 0, 1] * wx + Rs[j, 1, 1] * wy + Rs[j, 2, 1] * wz
        cw2 = Rs[j, 0, 2] * wx + Rs[j, 1, 2] * wy + Rs[j, 2, 2] * wz
        cu0 = Rs[j, 0, 0] * ux + Rs[j, 1, 0] * uy + Rs[j, 2, 0] * uz
        cu1 = Rs[j, 0, 1] * ux + Rs[j, 1, 1] * uy + Rs[j, 2, 1] * uz
        cu2 = Rs[j, 0, 2] * ux + Rs[j, 1, 2] * uy + Rs[j, 2, 2] * uz
        cd0 = Rs[j, 0, 0] * dx + Rs[j, 1, 0] * dy + Rs[j, 2, 0] * dz
        cd1 = Rs[j, 0, 1] * dx + Rs[j, 1, 1] * dy + Rs[j, 2, 1] * dz
        cd2 = Rs[j, 0, 2] * dx + Rs[j, 1, 2] * dy + Rs[j, 2, 2] * dz
        ca0 = Rs[j, 0, 0] * px + Rs[j, 1, 0] * py + Rs[j, 2, 0] * pz
        ca1 = Rs[j, 0, 1] * px + Rs[j, 1, 1] * py + Rs[j, 2, 1] * pz
        ca2 = Rs[j, 0, 2] * px + Rs[j, 1, 2] * py + Rs[j, 2, 2] * pz
        zx, zy, zz = K[j, K_AXIS], K[j, K_AXIS + 1], K[j, K_AXIS + 2]
        # ½ (ω_v,in × z Q_j + ω_Q,in × z v_j)
        vj, qj = v[j], Q[j]
        b0 = 0.5 * ((cw1 * zz - cw2 * zy) * qj + (cu1 * zz - cu2 * zy) * vj)
        b1 = 0.5 * ((cw2 * zx - cw0 * zz) * qj + (cu2 * zx - cu0 * zz) * vj)
        b2 = 0.5 * ((cw0 * zy - cw1 * zx) * qj + (cu0 * zy - cu1 * zx) * vj)
        if K[j, K_TYPE] == HINGE:
            wx, wy, wz = cw0 + zx * vj, cw1 + zy * vj, cw2 + zz * vj
            ux, uy, uz = cu0 + zx * qj, cu1 + zy * qj, cu2 + zz * qj
            dx, dy, dz = cd0 + zx * Qd[j] + b0, cd1 + zy * Qd[j] + b1, cd2 + zz * Qd[j] + b2
            ax, ay, az = ca0, ca1, ca2
        else:  # the slide's Coriolis term 2 ω × z ḋ, polarized
            wx, wy, wz = cw0, cw1, cw2
            ux, uy, uz = cu0, cu1, cu2
            dx, dy, dz = cd0, cd1, cd2
            ax = ca0 + zx * Qd[j] + 2.0 * b0
            ay = ca1 + zy * Qd[j] + 2.0 * b1
            az = ca2 + zz * Qd[j] + 2.0 * b2
        Mo[j, 0], Mo[j, 1], Mo[j, 2] = wx, wy, wz
        Mo[j, 3], Mo[j, 4], Mo[j, 5] = ux, uy, uz
        Mo[j, 6], Mo[j, 7], Mo[j, 8] = dx, dy, dz
        Mo[j, 9], Mo[j, 10], Mo[j, 11] = ax, ay, az


@njit(cache=True)
def _wrench(P, i, Mo, j, out, r):
    """Add the wrench (f, n) of a body with parameters P[i] (10,), moving as Mo[j]
    (:func:`_forward`), to row r of out (·, 6), in the link frame about its origin:
    f = m a + ω̇ × h + ½ (ω_v × (ω_Q × h) + ω_Q × (ω_v × h)),
    n = I_o ω̇ + ½ (ω_v × I_o ω_Q + ω_Q × I_o ω_v) + h × a.
    Rows are indexed, not sliced: a slice is a new array object, whose reference counting
    costs as much as the arithmetic here."""
    m, hx, hy, hz = P[i, 0], P[i, 1], P[i, 2], P[i, 3]
    xx, xy, yy, xz, yz, zz = P[i, 4], P[i, 5], P[i, 6], P[i, 7], P[i, 8], P[i, 9]
    wx, wy, wz = Mo[j, 0], Mo[j, 1], Mo[j, 2]
    ux, uy, uz = Mo[j, 3], Mo[j, 4], Mo[j, 5]
    dx, dy, dz = Mo[j, 6], Mo[j, 7], Mo[j, 8]
    ax, ay, az = Mo[j, 9], Mo[j, 10], Mo[j, 11]
    s0, s1, s2 = uy * hz - uz * hy, uz * hx - ux * hz, ux * hy - uy * hx  # ω_Q × h
    t0, t1, t2 = wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx  # ω_v × h
    out[r, 0] += m * ax + (dy * hz - dz * hy) + 0.5 * ((wy * s2 - wz * s1) + (uy * t2 - uz * t1))
    out[r, 1] += m * ay + (dz * hx - dx * hz) + 0.5 * ((wz * s0 - wx * s2) + (uz * t0 - ux * t2))
    out[r, 2] += m * az + (dx * hy - dy * hx) + 0.5 * ((wx * s1 - wy * s0) + (ux * t1 - uy * t0))
    i0 = xx * ux + xy * uy + xz * uz  # I ω_Q
    i1 = xy * ux + yy * uy + yz * uz
    i2 = xz * ux + yz * uy + zz * uz
    k0 = xx * wx + xy * wy + xz * wz  # I ω_v
    k1 = xy * wx + yy * wy + yz * wz
    k2 = xz * wx + yz * wy + zz * wz
    out[r, 3] += (
        xx * dx + xy * dy + xz * dz
        + 0.5 * ((wy * i2 - wz * i1) + (uy * k2 - uz * k1)) + (hy * az - hz * ay)
    )  # fmt: skip
    out[r, 4] += (
        xy * dx + yy * dy + yz * dz
        + 0.5 * ((wz * i0 - wx * i2) + (uz * k0 - ux * k2)) + (hz * ax - hx * az)
    )  # fmt: skip
    out[r, 5] += (
        xz * dx + yz * dy + zz * dz
        + 0.5 * ((wx * i1 - wy * i0) + (ux * k1 - uy * k0)) + (hx * ay - hy * ax)
    )  # fmt: skip


@njit(cache=True)
def _down(K, Rs, rs, j, f, r):
    """Carry the wrench in row r of f (·, 6) (link j's coordinates, about its origin) to link
    j − 1's."""
    rx, ry, rz = rs[j, 0], rs[j, 1], rs[j, 2]
    f0, f1, f2, f3, f4, f5 = f[r, 0], f[r, 1], f[r, 2], f[r, 3], f[r, 4], f[r, 5]
    fx = Rs[j, 0, 0] * f0 + Rs[j, 0, 1] * f1 + Rs[j, 0, 2] * f2
    fy = Rs[j, 1, 0] * f0 + Rs[j, 1, 1] * f1 + Rs[j, 1, 2] * f2
    fz = Rs[j, 2, 0] * f0 + Rs[j, 2, 1] * f1 + Rs[j, 2, 2] * f2
    nx = Rs[j, 0, 0] * f3 + Rs[j, 0, 1] * f4 + Rs[j, 0, 2] * f5
    ny = Rs[j, 1, 0] * f3 + Rs[j, 1, 1] * f4 + Rs[j, 1, 2] * f5
    nz = Rs[j, 2, 0] * f3 + Rs[j, 2, 1] * f4 + Rs[j, 2, 2] * f5
    f[r, 0], f[r, 1], f[r, 2] = fx, fy, fz
    f[r, 3] = nx + ry * fz - rz * fy
    f[r, 4] = ny + rz * fx - rx * fz
    f[r, 5] = nz + rx * fy - ry * fx


@njit(cache=True)
def _project(K, j, f, r):
    """Joint j's share of the wrench in row r of f (·, 6) (its link's coordinates): axis·n
    (hinge), axis·f (slide)."""
    o = 3 if K[j, K_TYPE] == HINGE else 0
    return K[j, K_AXIS] * f[r, o] + K[j, K_AXIS + 1] * f[r, o + 1] + K[j, K_AXIS + 2] * f[r, o + 2]


@njit(cache=True)
def _backward(K, Rs, rs, P, Mo, f, out):
    """τ_j = the links' wrenches in the motion Mo (:func:`_forward`) carried down to joint j,
    into out (n,); f scratch (1, 6)."""
    n = out.shape[0]
    for c in range(6):
        f[0, c] = 0.0
    for j in range(n - 1, -1, -1):
        if j < n - 1:
            _down(K, Rs, rs, j + 1, f, 0)
        _wrench(P, j, Mo, j, f, 0)
        out[j] = _project(K, j, f, 0)


@njit(cache=True)
def workspace(n):
    """Scratch of the recursions (for the ``_at`` variants, which then allocate nothing): every
    joint's R (n, 3, 3), r (n, 3), the motion (n, 12), a wrench (1, 6)."""
    return np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 12)), np.empty((1, 6))


@njit(cache=True)
def rnea(K, P, armature, g, q, v, a, out):
    """τ = M(q) a + C(q, v) v + G(q) [N·m or N] (n,), written into ``out``; the armature term
    armature·a included. ``g`` the gravity [m/s²] (3,) (zeros: no gravity)."""
    slotine_li(K, P, armature, g, q, v, v, a, out)


@njit(cache=True)
def mass_matrix(K, P, armature, q, out):
    """M(q) [kg·m²] (n, n), armature included, into ``out`` (one pass per column at fixed
    kinematics)."""
    n = q.shape[0]
    Rs, rs, Mo, f = workspace(n)
    _kinematics(K, q, Rs, rs)
    zero = np.zeros(n)
    e = np.zeros(n)
    col = np.empty(n)
    for j in range(n):
        e[j] = 1.0
        _forward(K, Rs, rs, 0.0, 0.0, 0.0, zero, zero, e, Mo)
        _backward(K, Rs, rs, P, Mo, f, col)
        e[j] = 0.0
        for i in range(n):
            out[i, j] = col[i]
        out[j, j] += armature[j]
    for i in range(n):  # exact symmetry (round-off differs between the two triangles)
        for j in range(i + 1, n):
            s = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = s
            out[j, i] = s


@njit(cache=True)
def gravity(K, P, g, q, out):
    """G(q) [N·m] (n,), into ``out``."""
    n = q.shape[0]
    zero = np.zeros(n)
    slotine_li(K, P, zero, g, q, zero, zero, zero, out)


@njit(cache=True)
def coriolis_times(K, P, q, qd, Q, out):
    """C(q, q̇) Q [N·m] (n,) with the Christoffel C (the polarized recursion, no gravity)."""
    n = q.shape[0]
    zero = np.zeros(n)
    slotine_li(K, P, zero, np.zeros(3), q, qd, Q, zero, out)


@njit(cache=True)
def coriolis_matrix(K, P, q, qd, out):
    """The Christoffel C(q, q̇) [N·m·s] (n, n), into ``out`` (column j = C e_j)."""
    n = q.shape[0]
    Rs, rs, Mo, f = workspace(n)
    _kinematics(K, q, Rs, rs)
    zero = np.zeros(n)
    e = np.zeros(n)
    col = np.empty(n)
    for j in range(n):
        e[j] = 1.0
        _forward(K, Rs, rs, 0.0, 0.0, 0.0, qd, e, zero, Mo)
        e[j] = 0.0
        _backward(K, Rs, rs, P, Mo, f, col)
        for i in range(n):
            out[i, j] = col[i]


@njit(cache=True)
def slotine_li(K, P, armature, g, q, qd, Q, Qd, out):
    """M(q) Q̇ + C(q, q̇) Q + G(q) [N·m] (n,), armature·Q̇ included, into ``out`` (one forward
    pass of the polarized recursion, one backward)."""
    Rs, rs, Mo, f = workspace(q.shape[0])
    slotine_li_at(K, P, armature, g, q, qd, Q, Qd, out, Rs, rs, Mo, f)


@njit(cache=True)
def slotine_li_at(K, P, armature, g, q, qd, Q, Qd, out, Rs, rs, Mo, f):
    """:func:`slotine_li` with its scratch given (:func:`workspace`: Rs (n, 3, 3), rs (n, 3),
    Mo (n, 12), f (1, 6)): no allocation, for a control law's tick."""
    _kinematics(K, q, Rs, rs)
    _forward(K, Rs, rs, g[0], g[1], g[2], qd, Q, Qd, Mo)
    _backward(K, Rs, rs, P, Mo, f, out)
    for j in range(q.shape[0]):
        out[j] += armature[j] * Qd[j]


@njit(cache=True)
def regressor_standard(K, g, q, v, a, out):
    """Y_std(q, v, a) (n, 10 n) with Y_std π = M a + C v + G without the armature, into
    ``out``; π the links' standard parameters stacked (``SerialChain.P.ravel()``)."""
    regressor_slotine_li_standard(K, g, q, v, v, a, out)


@njit(cache=True)
def regressor_slotine_li_standard(K, g, q, qd, Q, Qd, out):
    """Y(q, q̇, Q, Q̇) (n, 10 n): Y π = M Q̇ + C(q, q̇) Q + G without the armature."""
    n = q.shape[0]
    Rs, rs, Mo, f = workspace(n)
    _kinematics(K, q, Rs, rs)
    _forward(K, Rs, rs, g[0], g[1], g[2], qd, Q, Qd, Mo)
    for i in range(n):
        for k in range(N_STD * n):
            out[i, k] = 0.0
    e = np.zeros((1, 10))
    for i in range(n):  # link i's columns, each carried down to the base
        for k in range(10):
            e[0, k] = 1.0
            for c in range(6):
                f[0, c] = 0.0
            _wrench(e, 0, Mo, i, f, 0)
            e[0, k] = 0.0
            for j in range(i, -1, -1):
                out[j, N_STD * i + k] = _project(K, j, f, 0)
                if j > 0:
                    _down(K, Rs, rs, j, f, 0)


@njit(cache=True)
def regressor_mass(K, unit, g, q, qd, Q, Qd, out):
    """The paper's Y(q, q̇, Q, Q̇) (n, n): Y m = M Q̇ + C(q, q̇) Q + G without the armature,
    ``unit`` each link's standard parameters per unit mass (n, 10) (held known). Column j is
    link j's unit-mass wrench carried down the chain."""
    n = q.shape[0]
    regressor_mass_at(K, unit, g, q, qd, Q, Qd, out, *workspace(n))


@njit(cache=True)
def regressor_mass_at(K, unit, g, q, qd, Q, Qd, out, Rs, rs, Mo, f):
    """:func:`regressor_mass` with its scratch given (:func:`workspace`): no allocation."""
    n = q.shape[0]
    _kinematics(K, q, Rs, rs)
    _forward(K, Rs, rs, g[0], g[1], g[2], qd, Q, Qd, Mo)
    for i in range(n):
        for c in range(6):
            f[0, c] = 0.0
        _wrench(unit, i, Mo, i, f, 0)
        for j in range(n - 1, i, -1):
            out[j, i] = 0.0
        for j in range(i, -1, -1):
            out[j, i] = _project(K, j, f, 0)
            if j > 0:
                _down(K, Rs, rs, j, f, 0)


@njit(cache=True)
def momentum_terms(K, P, armature, g, q, qd, p_out, ctq_out, g_out):
    """The terms of a momentum observer, each (n,): the generalized momentum p = M(q) q̇
    [N·m·s] (armature included), Cᵀ(q, q̇) q̇ [N·m] and G(q) [N·m], in O(n), one velocity pass
    (:func:`observer_terms_at`, the detector's per-tick path)."""
    n = q.shape[0]
    Rs = np.empty((n, 3, 3))
    rs = np.empty((n, 3))
    _kinematics(K, q, Rs, rs)
    out = np.empty((3, 1, n))
    observer_terms_at(
        K, Rs, rs, np.ascontiguousarray(P).reshape((1, n, N_STD)),
        np.ascontiguousarray(armature).reshape((1, n)), g, qd, np.ones(1), out[0], out[1],
        out[2], np.empty((n, 9)), np.empty((1, 10)),
    )  # fmt: skip
    for j in range(n):
        p_out[j] = out[0, 0, j]
        ctq_out[j] = out[1, 0, j]
        g_out[j] = out[2, 0, j]


@njit(cache=True)
def observer_terms_at(K, Rs, rs, Ps, arm, g, qd, active, p, ctq, G, V, H):
    """A momentum observer's terms for S parameter sets of one chain at once, at kinematics
    already computed (:func:`_kinematics`): for each set s with active[s] > 0, p = M q̇
    [N·m·s] (armature arm[s] included), Cᵀ(q, q̇) q̇ [N·m] and G(q) [N·m] into rows s of p, ctq,
    G (S, n). One velocity pass serves every set; a set costs one backward sweep.

    Ps (S, n, 10) the sets' standard parameters, arm (S, n), g the gravity [m/s²] (3,);
    scratch V (n, 9) and H (S, 10). Cᵀq̇ is the gradient of the kinetic energy ∂T/∂q (with the
    Christoffel C, Ṁ = C + Cᵀ and C q̇ = Ṁ q̇ − ½ ∂(q̇ᵀMq̇)/∂q). Turning joint k turns its
    subtree about the screw S_k, and ∂T/∂q_k = −(S_k × v_k) · H_k, with v_k link k's spatial
    velocity and H_k the spatial momentum of the links from k to the tip; p_k = S_k · H_k.
    G_k is the subtree's weight's moment: z_k · (h_k × a_k) (hinge), z_k · m_k a_k (slide), with
    m_k, h_k its mass and first moment about joint k and a_k = −g in link k's frame.
    """
    n = qd.shape[0]
    # per link: ω, the origin's v, and −g, in link coordinates
    wx = wy = wz = 0.0
    vx = vy = vz = 0.0
    ax, ay, az = -g[0], -g[1], -g[2]
    for j in range(n):
        rx, ry, rz = rs[j, 0], rs[j, 1], rs[j, 2]
        px = vx + (wy * rz - wz * ry)
        py = vy + (wz * rx - wx * rz)
        pz = vz + (wx * ry - wy * rx)
        cw0 = Rs[j, 0, 0] * wx + Rs[j, 1, 0] * wy + Rs[j, 2, 0] * wz
        cw1 = Rs[j, 0, 1] * wx + Rs[j, 1, 1] * wy + Rs[j, 2, 1] * wz
        cw2 = Rs[j, 0, 2] * wx + Rs[j, 1, 2] * wy + Rs[j, 2, 2] * wz
        vx = Rs[j, 0, 0] * px + Rs[j, 1, 0] * py + Rs[j, 2, 0] * pz
        vy = Rs[j, 0, 1] * px + Rs[j, 1, 1] * py + Rs[j, 2, 1] * pz
        vz = Rs[j, 0, 2] * px + Rs[j, 1, 2] * py + Rs[j, 2, 2] * pz
        ax, ay, az = (
            Rs[j, 0, 0] * ax + Rs[j, 1, 0] * ay + Rs[j, 2, 0] * az,
            Rs[j, 0, 1] * ax + Rs[j, 1, 1] * ay + Rs[j, 2, 1] * az,
            Rs[j, 0, 2] * ax + Rs[j, 1, 2] * ay + Rs[j, 2, 2] * az,
        )
        zx, zy, zz = K[j, K_AXIS], K[j, K_AXIS + 1], K[j, K_AXIS + 2]
        if K[j, K_TYPE] == HINGE:
            wx, wy, wz = cw0 + zx * qd[j], cw1 + zy * qd[j], cw2 + zz * qd[j]
        else:
            wx, wy, wz = cw0, cw1, cw2
            vx, vy, vz = vx + zx * qd[j], vy + zy * qd[j], vz + zz * qd[j]
        V[j, 0], V[j, 1], V[j, 2], V[j, 3], V[j, 4], V[j, 5] = wx, wy, wz, vx, vy, vz
        V[j, 6], V[j, 7], V[j, 8] = ax, ay, az
    # per set: the subtree's momentum (linear l, angular L about the origin) in H[s, 0:6],
    # its mass and first moment in H[s, 6:10]; link by link, every set (the link's R and r
    # read once)
    S = Ps.shape[0]
    for s in range(S):
        for c in range(10):
            H[s, c] = 0.0
    for j in range(n - 1, -1, -1):
        carry = j < n - 1
        if carry:  # link j + 1's R and r: the subtree's sums into link j's frame
            c = j + 1
            r00, r01, r02 = Rs[c, 0, 0], Rs[c, 0, 1], Rs[c, 0, 2]
            r10, r11, r12 = Rs[c, 1, 0], Rs[c, 1, 1], Rs[c, 1, 2]
            r20, r21, r22 = Rs[c, 2, 0], Rs[c, 2, 1], Rs[c, 2, 2]
            ox, oy, oz = rs[c, 0], rs[c, 1], rs[c, 2]
        w0, w1, w2, u0, u1, u2 = V[j, 0], V[j, 1], V[j, 2], V[j, 3], V[j, 4], V[j, 5]
        ga0, ga1, ga2 = V[j, 6], V[j, 7], V[j, 8]
        zx, zy, zz = K[j, K_AXIS], K[j, K_AXIS + 1], K[j, K_AXIS + 2]
        hinge = K[j, K_TYPE] == HINGE
        if hinge:  # S = (z, 0): S × v = (z × ω, z × v_o)
            a0, a1, a2 = zy * w2 - zz * w1, zz * w0 - zx * w2, zx * w1 - zy * w0
            b0, b1, b2 = zy * u2 - zz * u1, zz * u0 - zx * u2, zx * u1 - zy * u0
        else:  # S = (0, z): S × v = (0, z × ω)
            a0 = a1 = a2 = 0.0
            b0, b1, b2 = zy * w2 - zz * w1, zz * w0 - zx * w2, zx * w1 - zy * w0
        for s in range(S):
            if active[s] <= 0.0:
                continue
            l0, l1, l2, L0, L1, L2 = H[s, 0], H[s, 1], H[s, 2], H[s, 3], H[s, 4], H[s, 5]
            mc, h0, h1, h2 = H[s, 6], H[s, 7], H[s, 8], H[s, 9]
            if carry:
                fx = r00 * l0 + r01 * l1 + r02 * l2
                fy = r10 * l0 + r11 * l1 + r12 * l2
                fz = r20 * l0 + r21 * l1 + r22 * l2
                L0, L1, L2 = (
                    r00 * L0 + r01 * L1 + r02 * L2 + oy * fz - oz * fy,
                    r10 * L0 + r11 * L1 + r12 * L2 + oz * fx - ox * fz,
                    r20 * L0 + r21 * L1 + r22 * L2 + ox * fy - oy * fx,
                )
                l0, l1, l2 = fx, fy, fz
                h0, h1, h2 = (
                    r00 * h0 + r01 * h1 + r02 * h2 + mc * ox,
                    r10 * h0 + r11 * h1 + r12 * h2 + mc * oy,
                    r20 * h0 + r21 * h1 + r22 * h2 + mc * oz,
                )
            m, hx, hy, hz = Ps[s, j, 0], Ps[s, j, 1], Ps[s, j, 2], Ps[s, j, 3]
            xx, xy, yy = Ps[s, j, 4], Ps[s, j, 5], Ps[s, j, 6]
            xz, yz, zz_ = Ps[s, j, 7], Ps[s, j, 8], Ps[s, j, 9]
            l0 += m * u0 + (w1 * hz - w2 * hy)
            l1 += m * u1 + (w2 * hx - w0 * hz)
            l2 += m * u2 + (w0 * hy - w1 * hx)
            L0 += xx * w0 + xy * w1 + xz * w2 + (hy * u2 - hz * u1)
            L1 += xy * w0 + yy * w1 + yz * w2 + (hz * u0 - hx * u2)
            L2 += xz * w0 + yz * w1 + zz_ * w2 + (hx * u1 - hy * u0)
            mc += m
            h0 += hx
            h1 += hy
            h2 += hz
            H[s, 0], H[s, 1], H[s, 2], H[s, 3], H[s, 4], H[s, 5] = l0, l1, l2, L0, L1, L2
            H[s, 6], H[s, 7], H[s, 8], H[s, 9] = mc, h0, h1, h2
            if hinge:
                p[s, j] = zx * L0 + zy * L1 + zz * L2 + arm[s, j] * qd[j]
                g0 = h1 * ga2 - h2 * ga1  # h × a
                g1 = h2 * ga0 - h0 * ga2
                g2 = h0 * ga1 - h1 * ga0
                G[s, j] = zx * g0 + zy * g1 + zz * g2
            else:
                p[s, j] = zx * l0 + zy * l1 + zz * l2 + arm[s, j] * qd[j]
                G[s, j] = mc * (zx * ga0 + zy * ga1 + zz * ga2)
            ctq[s, j] = -(a0 * L0 + a1 * L1 + a2 * L2 + b0 * l0 + b1 * l1 + b2 * l2)


@njit(cache=True)
def tool_kinematics(K, tool, q, qd, x, J, jdqd):
    """The tool point's position x [m] (3,), its position Jacobian J [m/rad] (3, n) and
    J̇ q̇ [m/s²] (3,), all in the world frame, written into the outputs (:func:`tool_pose`'s
    linear part)."""
    n = q.shape[0]
    R = np.empty((3, 3))
    J6 = np.empty((6, n))
    a6 = np.empty(6)
    tool_pose(K, tool, q, qd, x, R, J6, a6)
    for i in range(3):
        jdqd[i] = a6[i]
        for j in range(n):
            J[i, j] = J6[i, j]


@njit(cache=True)
def tool_pose(K, tool, q, qd, x, Rt, J, jdqd):
    """The tool's pose and its rates, in the world frame, written into the outputs: x [m] (3,)
    the tool point, Rt (3, 3) the last link's orientation (the tool's, up to a constant), J
    (6, n) the Jacobian (rows 0-2 the point's velocity [m/rad], 3-5 the angular velocity
    [rad/rad]) and J̇ q̇ (6,) [m/s², rad/s²]."""
    n = q.shape[0]
    Rw = np.eye(3)  # link orientation in the world
    o = np.zeros(3)  # link origin (joint anchor) in the world
    w = np.zeros(3)  # angular velocity (world)
    zs = np.empty((n, 3))
    os_ = np.empty((n, 3))
    Rs = np.empty((n, 3, 3))
    rs = np.empty((n, 3))
    _kinematics(K, q, Rs, rs)
    Rn = np.empty((3, 3))
    for j in range(n):
        for i in range(3):
            o[i] += Rw[i, 0] * rs[j, 0] + Rw[i, 1] * rs[j, 1] + Rw[i, 2] * rs[j, 2]
        for a in range(3):
            for b in range(3):
                Rn[a, b] = Rw[a, 0] * Rs[j, 0, b] + Rw[a, 1] * Rs[j, 1, b] + Rw[a, 2] * Rs[j, 2, b]
        for a in range(3):
            for b in range(3):
                Rw[a, b] = Rn[a, b]
        ax = K[j, K_AXIS : K_AXIS + 3]
        for i in range(3):
            zs[j, i] = Rw[i, 0] * ax[0] + Rw[i, 1] * ax[1] + Rw[i, 2] * ax[2]
            os_[j, i] = o[i]
    for i in range(3):
        x[i] = o[i] + Rw[i, 0] * tool[0] + Rw[i, 1] * tool[1] + Rw[i, 2] * tool[2]
        for b in range(3):
            Rt[i, b] = Rw[i, b]
    t1 = np.empty(3)
    for j in range(n):
        if K[j, K_TYPE] == HINGE:
            _cross(zs[j], x - os_[j], t1)
            for i in range(3):
                J[i, j] = t1[i]
                J[3 + i, j] = zs[j, i]
        else:
            for i in range(3):
                J[i, j] = zs[j, i]
                J[3 + i, j] = 0.0
    # J̇ q̇ = d/dt(J) q̇: column j's rate is ω_j × z_j × (x − o_j) + z_j × (ẋ − ȯ_j) for a
    # hinge, ω_j × z_j for a slide, ω_j the angular velocity of the link before joint j; the
    # angular rows: ω_j × z_j for a hinge
    xdot = np.zeros(3)
    for j in range(n):
        for i in range(3):
            xdot[i] += J[i, j] * qd[j]
    odot = np.zeros(3)  # velocity of o_j
    dz = np.empty(3)
    for i in range(6):
        jdqd[i] = 0.0
    for j in range(n):
        if j > 0:
            # o_j moves with the links before it: ȯ_j = Σ_{k<j} J_k(o_j) q̇_k
            for i in range(3):
                odot[i] = 0.0
            for k in range(j):
                if K[k, K_TYPE] == HINGE:
                    _cross(zs[k], os_[j] - os_[k], t1)
                    for i in range(3):
                        odot[i] += t1[i] * qd[k]
                else:
                    for i in range(3):
                        odot[i] += zs[k, i] * qd[k]
        _cross(w, zs[j], dz)  # ż_j (z_j turns with the links before joint j)
        if K[j, K_TYPE] == HINGE:
            _cross(dz, x - os_[j], t1)
            t2 = np.empty(3)
            _cross(zs[j], xdot - odot, t2)
            for i in range(3):
                jdqd[i] += (t1[i] + t2[i]) * qd[j]
                jdqd[3 + i] += dz[i] * qd[j]
            for i in range(3):
                w[i] += zs[j, i] * qd[j]
        else:
            for i in range(3):
                jdqd[i] += dz[i] * qd[j]


@njit(cache=True)
def chain_positions(K, tool, q, out):
    """The joints' anchors and the tool point in the world frame [m], (n + 1, 3), at q (for
    drawing the arm)."""
    n = q.shape[0]
    Rw = np.eye(3)
    o = np.zeros(3)
    Rs = np.empty((n, 3, 3))
    rs = np.empty((n, 3))
    _kinematics(K, q, Rs, rs)
    Rn = np.empty((3, 3))
    for j in range(n):
        for i in range(3):
            o[i] += Rw[i, 0] * rs[j, 0] + Rw[i, 1] * rs[j, 1] + Rw[i, 2] * rs[j, 2]
            out[j, i] = o[i]
        for a in range(3):
            for b in range(3):
                Rn[a, b] = Rw[a, 0] * Rs[j, 0, b] + Rw[a, 1] * Rs[j, 1, b] + Rw[a, 2] * Rs[j, 2, b]
        Rw[:, :] = Rn
    for i in range(3):
        out[n, i] = o[i] + Rw[i, 0] * tool[0] + Rw[i, 1] * tool[1] + Rw[i, 2] * tool[2]


@njit(cache=True)
def tool_path(K, tool, q, qd, qdd, x, xd, xdd):
    """Tool position, velocity and acceleration [m, m/s, m/s²] (T, 3) of joint trajectories
    q, q̇, q̈ (T, n): x, J q̇, J q̈ + J̇ q̇."""
    n = q.shape[1]
    J = np.empty((3, n))
    jd = np.empty(3)
    for k in range(q.shape[0]):
        tool_kinematics(K, tool, q[k], qd[k], x[k], J, jd)
        for i in range(3):
            a = 0.0
            b = 0.0
            for j in range(n):
                a += J[i, j] * qd[k, j]
                b += J[i, j] * qdd[k, j]
            xd[k, i] = a
            xdd[k, i] = b + jd[i]


@njit(cache=True)
def tool_pose_path(K, tool, q, qd, qdd, out):
    """The tool's orientation and angular rates along joint trajectories q, q̇, q̈ (T, n):
    out (T, 15) = the last link's R (row-major, 9), ω = J_ω q̇ (3), ω̇ = J_ω q̈ + J̇_ω q̇ (3)
    [rad/s, rad/s²] in the world frame."""
    n = q.shape[1]
    x = np.empty(3)
    R = np.empty((3, 3))
    J = np.empty((6, n))
    a = np.empty(6)
    for k in range(q.shape[0]):
        tool_pose(K, tool, q[k], qd[k], x, R, J, a)
        for i in range(3):
            for b in range(3):
                out[k, 3 * i + b] = R[i, b]
            w = 0.0
            wd = 0.0
            for j in range(n):
                w += J[3 + i, j] * qd[k, j]
                wd += J[3 + i, j] * qdd[k, j]
            out[k, 9 + i] = w
            out[k, 12 + i] = wd + a[3 + i]


# --- Python conveniences (allocate; not for the per-step path) --------------------------------


class SerialDynamics:
    """M, C, G, the Slotine–Li torque and both regressors of a :class:`SerialChain`.

    Shapes: q, q̇, Q, Q̇ (n,); matrices (n, n); the standard regressor (n, 10 n).
    """

    def __init__(self, chain: SerialChain) -> None:
        self.chain = chain
        self.n = chain.n
        self._unit = chain.unit_params

    @classmethod
    def from_model(cls, model: mujoco.MjModel, label: str = "model") -> SerialDynamics:
        return cls(serial_chain(model, label))

    def _v(self, name: str, x: np.ndarray) -> np.ndarray:
        return state_vector(name, x, self.n)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) [kg·m²] (n, n), armature included."""
        c = self.chain
        out = np.empty((self.n, self.n))
        mass_matrix(c.K, c.P, c.armature, self._v("q", q), out)
        return out

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The Christoffel C(q, q̇) [N·m·s] (n, n)."""
        out = np.empty((self.n, self.n))
        coriolis_matrix(self.chain.K, self.chain.P, self._v("q", q), self._v("qd", qd), out)
        return out

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) [N·m] (n,)."""
        out = np.empty(self.n)
        gravity(self.chain.K, self.chain.P, self.chain.gravity, self._v("q", q), out)
        return out

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M a + C v + G [N·m] (n,), armature included (no friction, no springs)."""
        c = self.chain
        out = np.empty(self.n)
        rnea(
            c.K, c.P, c.armature, c.gravity, self._v("q", q), self._v("v", v), self._v("a", a), out
        )
        return out

    def slotine_li(
        self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray
    ) -> np.ndarray:
        """M(q) Q̇ + C(q, q̇) Q + G(q) [N·m] (n,), armature included."""
        c = self.chain
        out = np.empty(self.n)
        slotine_li(
            c.K, c.P, c.armature, c.gravity, self._v("q", q), self._v("qd", qd),
            self._v("Q", Q), self._v("Qd", Qd), out,
        )  # fmt: skip
        return out

    def regressor_standard(
        self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray
    ) -> np.ndarray:
        """Slotine–Li regressor in the standard parameters (n, 10 n): times
        ``chain.P.ravel()`` it gives :meth:`slotine_li` without the armature term."""
        out = np.empty((self.n, N_STD * self.n))
        regressor_slotine_li_standard(
            self.chain.K, self.chain.gravity, self._v("q", q), self._v("qd", qd),
            self._v("Q", Q), self._v("Qd", Qd), out,
        )  # fmt: skip
        return out

    def momentum(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
        """(p = M(q) q̇ [N·m·s], Cᵀ(q, q̇) q̇ [N·m], G(q) [N·m]), each (n,): a momentum
        observer's terms, in O(n) (:func:`momentum_terms`)."""
        p, ctq, g = np.empty(self.n), np.empty(self.n), np.empty(self.n)
        c = self.chain
        q, qd = self._v("q", q), self._v("qd", qd)
        momentum_terms(c.K, c.P, c.armature, c.gravity, q, qd, p, ctq, g)
        return p, ctq, g

    def pose(self, q: np.ndarray, qd: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(x [m] (3,), R (3, 3) of the last link, J (6, n), J̇ q̇ (6,)) in the world frame."""
        q = self._v("q", q)
        qd = np.zeros(self.n) if qd is None else self._v("qd", qd)
        x, R, J, a = np.empty(3), np.empty((3, 3)), np.empty((6, self.n)), np.empty(6)
        tool_pose(self.chain.K, self.chain.tool, q, qd, x, R, J, a)
        return x, R, J, a

    def tool(self, q: np.ndarray, qd: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """(x [m] (3,), J [m/rad] (3, n), J̇ q̇ [m/s²] (3,)) of the ``end_effector`` site."""
        q = self._v("q", q)
        qd = np.zeros(self.n) if qd is None else self._v("qd", qd)
        x, J, jd = np.empty(3), np.empty((3, self.n)), np.empty(3)
        tool_kinematics(self.chain.K, self.chain.tool, q, qd, x, J, jd)
        return x, J, jd

    def regressor_mass(
        self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray
    ) -> np.ndarray:
        """The paper's regressor (n, n): times the link masses it gives :meth:`slotine_li`
        without the armature term."""
        out = np.empty((self.n, self.n))
        regressor_mass(
            self.chain.K, self._unit, self.chain.gravity, self._v("q", q), self._v("qd", qd),
            self._v("Q", Q), self._v("Qd", Qd), out,
        )  # fmt: skip
        return out
