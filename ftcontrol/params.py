"""Physical parameters of a planar revolute chain, read from a compiled MuJoCo model.

The MJCF is the single source of truth: nothing here repeats a number. A *link* is the rigid
body moved by joint i and not by joint i+1: every MuJoCo body whose nearest jointed ancestor
(itself included) carries joint i. A tool or payload welded to the last link is therefore
part of link n, exactly as Pinocchio merges fixed bodies into their parent joint.

The hand-derived equations (paper, section 3 and appendices A-D) assume

* n hinge joints about +z, each body holding one, chained parent to child;
* gravity along z only, so G(q) = 0 in the plane;
* at q = 0 the chain is straight along world +x: joint i+1 and the centre of mass of link i
  lie on the x-axis of link i (no lateral offset);

and :func:`planar_chain_params` raises :class:`~ftcontrol.errors.NotPlanarChainError`,
saying which assumption fails, otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ftcontrol.errors import ModelStructureError, NotPlanarChainError

#: Name of the site that marks the end-effector (the point the Cartesian path is about).
END_EFFECTOR_SITE = "end_effector"

# Geometric tolerance [m] for "on the link axis" and "axis is +z": the models are written
# with exact zeros, so anything above round-off is a modelling choice the equations miss.
_GEOM_TOL = 1e-9


@dataclass(frozen=True)
class PlanarChainParams:
    """Parameters of an n-link planar revolute chain, all arrays of shape ``(n,)``.

    Attributes:
        joint_names: Names of the joints, base to tip.
        length: l_i [m], distance from joint i to joint i+1; for the last link, from joint n to
            the end-effector site.
        com: l_ci [m], distance from joint i to the centre of mass of link i.
        mass: m_i [kg], mass of link i (bodies welded to it included).
        izz: I_izz [kg·m²], moment of inertia of link i about the vertical axis through its
            centre of mass.
        armature: [kg·m²], rotor inertia reflected through the gear, N_i² J_mi.
        damping: [N·m·s/rad], viscous friction at the joint.
        frictionloss: [N·m], Coulomb friction at the joint.
    """

    joint_names: tuple[str, ...]
    length: np.ndarray
    com: np.ndarray
    mass: np.ndarray
    izz: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    frictionloss: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def izz_per_mass(self) -> np.ndarray:
        """I_izz / m_i [m²], held known by the mass-parameterised regressor, shape ``(n,)``."""
        return self.izz / self.mass

    def with_masses(self, mass: np.ndarray) -> PlanarChainParams:
        """The same chain with other link masses, I_izz/m_i and l_ci held fixed.

        This is the paper's parameterisation: the inertia of a link scales with its mass.
        """
        mass = np.asarray(mass, dtype=float)
        if mass.shape != (self.n,):
            raise ValueError(f"mass must have shape ({self.n},), got {mass.shape}")
        return PlanarChainParams(
            self.joint_names,
            self.length,
            self.com,
            mass.copy(),
            self.izz_per_mass * mass,
            self.armature,
            self.damping,
            self.frictionloss,
        )


def link_bodies(model: mujoco.MjModel) -> list[list[int]]:
    """Body ids of each link: for joint i, every body whose nearest jointed ancestor holds it.

    Returns:
        One list of body ids per joint, in joint order.
    """
    owner = {int(model.jnt_bodyid[j]): j for j in range(model.njnt)}
    links: list[list[int]] = [[] for _ in range(model.njnt)]
    for b in range(1, model.nbody):
        a = b
        while a != 0 and a not in owner:
            a = int(model.body_parentid[a])
        if a != 0:
            links[owner[a]].append(b)
    return links


def planar_chain_params(model: mujoco.MjModel, label: str = "model") -> PlanarChainParams:
    """Read the parameters of the hand-derived equations from a compiled model.

    Args:
        model: Compiled MuJoCo model.
        label: How to name the model in error messages (its file, usually).

    Raises:
        NotPlanarChainError: The model breaks one of the assumptions in the module docstring.
        ModelStructureError: The model has no ``end_effector`` site.
    """
    n = model.njnt
    if n == 0:
        raise NotPlanarChainError(label, "it has no joints")
    for j in range(n):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            kind = mujoco.mjtJoint(model.jnt_type[j]).name.removeprefix("mjJNT_").lower()
            raise NotPlanarChainError(label, f"joint {_name(model, j)} is {kind}, not a hinge")
    if model.nq != n or model.nv != n:
        raise NotPlanarChainError(label, f"nq={model.nq}, nv={model.nv} but {n} joints")
    if np.any(model.qpos0 != 0.0):
        raise NotPlanarChainError(label, "a joint has a nonzero ref (qpos0 must be 0)")
    bodies = [int(b) for b in model.jnt_bodyid]
    if len(set(bodies)) != n:
        raise NotPlanarChainError(label, "a body carries more than one joint")
    for j in range(1, n):
        a = bodies[j]
        while a not in (0, bodies[j - 1]):
            a = int(model.body_parentid[a])
        if a != bodies[j - 1]:
            raise NotPlanarChainError(
                label, f"joint {_name(model, j)} is not below joint {_name(model, j - 1)}"
            )
    g = model.opt.gravity
    if abs(g[0]) > _GEOM_TOL or abs(g[1]) > _GEOM_TOL:
        raise NotPlanarChainError(label, f"gravity {g.tolist()} has a component in the plane")

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # at qpos0 = 0: the straight reference configuration
    for j in range(n):
        if np.linalg.norm(data.xaxis[j] - np.array([0.0, 0.0, 1.0])) > _GEOM_TOL:
            raise NotPlanarChainError(
                label, f"joint {_name(model, j)} axis is {data.xaxis[j].tolist()}, not +z"
            )

    try:
        ee = model.site(END_EFFECTOR_SITE).id
    except KeyError:
        raise ModelStructureError(
            f"{label} has no site named {END_EFFECTOR_SITE!r}; ftcontrol needs it to know "
            "which point of the last link follows the Cartesian path"
        ) from None

    anchors = [data.xanchor[j, :2].copy() for j in range(n)] + [data.site_xpos[ee, :2].copy()]
    length = np.zeros(n)
    com = np.zeros(n)
    mass = np.zeros(n)
    izz = np.zeros(n)
    for j, members in enumerate(link_bodies(model)):
        axis = anchors[j + 1] - anchors[j]
        if abs(axis[1]) > _GEOM_TOL or axis[0] <= 0.0:
            what = "the end-effector site" if j == n - 1 else f"joint {_name(model, j + 1)}"
            raise NotPlanarChainError(
                label,
                f"{what} is not on the +x axis of link {j + 1} at q = 0 (offset {axis.tolist()})",
            )
        length[j] = axis[0]
        m_b = model.body_mass[members]
        mass[j] = m_b.sum()
        if mass[j] <= 0.0:
            raise NotPlanarChainError(label, f"link {j + 1} has no mass")
        c = (m_b[:, None] * data.xipos[members]).sum(axis=0) / mass[j]
        rel = c[:2] - anchors[j]
        if abs(rel[1]) > _GEOM_TOL:
            raise NotPlanarChainError(
                label, f"the centre of mass of link {j + 1} is {rel[1]:.3g} m off its axis"
            )
        com[j] = rel[0]
        # Composite inertia about the vertical axis through c: rotate each principal inertia
        # to the world, then parallel-axis shift by the horizontal distance only.
        for b, mb in zip(members, m_b, strict=True):
            r_mat = data.ximat[b].reshape(3, 3)
            inertia = r_mat @ np.diag(model.body_inertia[b]) @ r_mat.T
            d = data.xipos[b, :2] - c[:2]
            izz[j] += inertia[2, 2] + mb * float(d @ d)

    return PlanarChainParams(
        joint_names=tuple(_name(model, j) for j in range(n)),
        length=length,
        com=com,
        mass=mass,
        izz=izz,
        armature=joint_armature(model),
        damping=joint_damping(model),
        frictionloss=model.dof_frictionloss.copy(),
    )


def _actuator_reflected(model: mujoco.MjModel, per_actuator: np.ndarray) -> np.ndarray:
    """Sum a per-actuator quantity times gear² onto the dofs of joint-transmission actuators."""
    out = np.zeros(model.nv)
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
            dof = model.jnt_dofadr[model.actuator_trnid[a, 0]]
            out[dof] += per_actuator[a] * model.actuator_gear[a, 0] ** 2
    return out


def joint_armature(model: mujoco.MjModel) -> np.ndarray:
    """Rotor inertia at each dof [kg·m²], shape ``(nv,)``: joint armature plus actuator
    armature reflected through its gear (MuJoCo adds both to M)."""
    return model.dof_armature + _actuator_reflected(model, model.actuator_armature)


def joint_damping(model: mujoco.MjModel) -> np.ndarray:
    """Linear viscous friction at each dof [N·m·s/rad], shape ``(nv,)``: joint damping plus
    actuator damping reflected through its gear."""
    return model.dof_damping + _actuator_reflected(model, model.actuator_damping)


def _name(model: mujoco.MjModel, joint: int) -> str:
    return model.joint(joint).name or f"#{joint}"
