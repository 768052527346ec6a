"""The same dynamic quantities from Pinocchio, built from the same MJCF file.

This path knows nothing of planar arms: it works for any serial chain given as MJCF and is
what the hand-derived equations are checked against. Two independent routes give the mass
regressor:

* the paper's own recipe (eq. 69-72, 106-114): column j is the Slotine–Li torque
  M Q̇ + C Q + G of the arm with every other link's inertia (and the rotor armature) removed,
  divided by m_j;
* the standard regressor (10 parameters per body, ``computeJointTorqueRegressor``) turned into
  the Slotine–Li form by polarization, times each body's parameters divided by its mass.

Shapes: q, v, a and Q, Q̇ are (n,); matrices (n, n); the standard regressor (n, 10n).
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from ftcontrol.errors import state_vector
from ftcontrol.params import joint_armature


class _Pinocchio:
    """``pinocchio``, imported at its first use: a run that never cross-checks does not pay
    its import (about 70 ms)."""

    def __getattr__(self, name: str) -> object:
        import pinocchio

        globals()["pin"] = pinocchio  # later uses go straight to the module
        return getattr(pinocchio, name)


pin = _Pinocchio()


def _inline_includes(path: Path) -> ET.Element:
    """The MJCF tree of ``path`` with every ``<include>`` replaced by the included content.

    Pinocchio's parser does not follow ``<include>``, and ``MjSpec.to_xml`` prints numbers to
    6 significant digits (a rotated inertia then differs from MuJoCo's by 1e-7), so the
    files are merged here, text for text. Repeated top-level sections (an included file's own
    ``<default>``, ``<asset>``, ``<worldbody>`` …) are merged into the first, the only one
    Pinocchio reads (a second ``<default>`` left apart made its parser fail with
    ``unordered_map::at``): the main class's element defaults attribute by attribute, later
    ones winning as in MuJoCo, nested classes appended.
    """
    root = _parse(path)

    def expand(elem: ET.Element, base: Path) -> None:
        for i, child in enumerate(list(elem)):
            if child.tag == "include":
                inc = (base / child.attrib["file"]).resolve()
                inc_root = _parse(inc)
                expand(inc_root, inc.parent)
                elem.remove(child)
                for k, grand in enumerate(list(inc_root)):
                    elem.insert(i + k, grand)
            else:
                expand(child, base)

    expand(root, path.parent)
    for tag in {child.tag for child in root}:
        sections = root.findall(tag)
        for extra in sections[1:]:
            _merge_section(sections[0], extra)
            root.remove(extra)
    return root


def _parse(path: Path) -> ET.Element:
    from ftcontrol.errors import ReferenceModelError

    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ReferenceModelError(f"{path}: cannot be read as MJCF ({exc})") from exc


def _merge_section(first: ET.Element, extra: ET.Element) -> None:
    """Append ``extra``'s children to ``first``; in a ``<default>``, an element default the
    first already has (``<joint>``, ``<geom>`` … of the main class) takes the later
    attributes instead of a second copy."""
    first.attrib.update(extra.attrib)
    for child in list(extra):
        same = first.find(child.tag) if first.tag == "default" and child.tag != "default" else None
        if same is not None:
            same.attrib.update(child.attrib)
        else:
            first.append(child)


def build_pinocchio_model(path: str | Path) -> pin.Model:
    """Build a Pinocchio model from an MJCF file, includes resolved, armature included, and
    MuJoCo's ``<option gravity>`` (which Pinocchio's parser does not read).

    Pinocchio reads joint ``armature`` itself; an actuator's ``armature`` (rotor inertia on the
    motor side) is added reflected through its gear, as MuJoCo does.
    """
    path = Path(path).resolve()
    xml = ET.tostring(_inline_includes(path), encoding="unicode")
    # beside the original, so that relative asset paths still resolve
    where = path.parent if os.access(path.parent, os.W_OK) else None
    fd, tmp = tempfile.mkstemp(suffix=".xml", prefix=".pinocchio_", dir=where)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        try:
            model = pin.buildModelFromMJCF(tmp)
        except (RuntimeError, IndexError, ValueError) as exc:  # its messages name no file
            from ftcontrol.errors import ReferenceModelError

            raise ReferenceModelError(
                f"{path}: Pinocchio's MJCF parser failed ({exc}); "
                "PinocchioDynamics.from_mujoco(model) builds the reference from MuJoCo's "
                "compiled model instead"
            ) from exc
    finally:
        os.unlink(tmp)
    mj = mujoco.MjModel.from_xml_path(str(path))
    model.armature = model.armature + (joint_armature(mj) - mj.dof_armature)
    # the parser keeps Pinocchio's default gravity whatever <option gravity> says
    model.gravity.linear = np.array(mj.opt.gravity, dtype=float)
    return model


def build_pinocchio_from_mujoco(model: mujoco.MjModel) -> tuple[pin.Model, np.ndarray]:
    """A Pinocchio model of a compiled MuJoCo model's serial chain, built from MuJoCo's own
    compiled fields (body poses, joint anchors and axes, body masses and inertias, armature,
    gravity), not from the MJCF text.

    This is the reference where Pinocchio's MJCF parser and MuJoCo's compiler read a file
    differently (inertia from mesh geoms, geom masses set through default classes, repeated
    defaults): both libraries then see the same physics. Joint frames sit at MuJoCo's joint
    anchors with the body's orientation; bodies welded to a link are appended to its joint.

    Returns:
        (model, q0): Pinocchio's q is MuJoCo's q − q0 (q0 = ``qpos0``, a joint's ``ref``).

    Raises:
        ModelStructureError: a joint other than hinge or slide, or not one dof per joint.
    """
    from ftcontrol.errors import ModelStructureError

    pm = pin.Model()
    owner = [0] * model.nbody  # Pinocchio joint each body moves with
    in_owner = [pin.SE3.Identity() for _ in range(model.nbody)]
    for b in range(1, model.nbody):
        p = int(model.body_parentid[b])
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.body_quat[b])
        pose = in_owner[p] * pin.SE3(rot.reshape(3, 3), np.array(model.body_pos[b], dtype=float))
        joints = range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
        if len(joints) > 1:
            raise ModelStructureError(f"body {model.body(b).name!r} carries more than one joint")
        owner[b] = owner[p]
        in_owner[b] = pose
        for j in joints:
            anchor = pin.SE3(np.eye(3), np.array(model.jnt_pos[j], dtype=float))
            axis = np.array(model.jnt_axis[j], dtype=float)
            axis /= np.linalg.norm(axis)
            t = int(model.jnt_type[j])
            if t == int(mujoco.mjtJoint.mjJNT_HINGE):
                jm = pin.JointModelRevoluteUnaligned(*axis)
            elif t == int(mujoco.mjtJoint.mjJNT_SLIDE):
                jm = pin.JointModelPrismaticUnaligned(*axis)
            else:
                kind = mujoco.mjtJoint(t).name.removeprefix("mjJNT_").lower()
                raise ModelStructureError(
                    f"joint {model.joint(j).name!r} is {kind}: only hinge and slide joints "
                    "form a serial chain"
                )
            owner[b] = pm.addJoint(owner[p], jm, pose * anchor, model.joint(j).name)
            in_owner[b] = anchor.inverse()
        if owner[b] == 0 or model.body_mass[b] == 0.0:
            continue  # welded to the world: no joint feels it
        ri = np.empty(9)
        mujoco.mju_quat2Mat(ri, model.body_iquat[b])
        ri = ri.reshape(3, 3)
        inertia = pin.Inertia(
            float(model.body_mass[b]),
            np.array(model.body_ipos[b], dtype=float),
            ri @ np.diag(model.body_inertia[b]) @ ri.T,
        )
        pm.appendBodyToJoint(owner[b], inertia, in_owner[b])
    if pm.nv != model.nv:
        raise ModelStructureError(f"nv = {model.nv} in MuJoCo but {pm.nv} joints were read")
    pm.armature = np.asarray(joint_armature(model), dtype=float).copy()
    pm.gravity.linear = np.array(model.opt.gravity, dtype=float)
    return pm, np.array(model.qpos0, dtype=float)


class PinocchioDynamics:
    """M, C, G, bias and regressors of a serial arm, computed by Pinocchio.

    Args:
        model: A Pinocchio model (see :func:`build_pinocchio_model`).
        q0: Offset between MuJoCo's q and Pinocchio's (Pinocchio's q = q − q0), (n,); zeros
            by default (a model parsed from the MJCF).
    """

    def __init__(self, model: pin.Model, q0: np.ndarray | None = None) -> None:
        self.model = model
        self.q0 = np.zeros(model.nv) if q0 is None else np.asarray(q0, dtype=float)
        self.data = model.createData()
        self.n = model.nv
        # One model per link holding only that link's inertia and no armature: the paper's
        # "m_k = 0 for k ≠ j" of eq. 69-72, applied to the whole inertia of link k.
        self._single: list[tuple[pin.Model, pin.Data]] = []
        for j in range(1, model.njoints):
            mj = model.copy()
            for k in range(1, model.njoints):
                if k != j:
                    mj.inertias[k] = pin.Inertia.Zero()
            mj.armature = np.zeros(model.nv)
            self._single.append((mj, mj.createData()))

    @classmethod
    def from_mjcf(cls, path: str | Path) -> PinocchioDynamics:
        """Build from an MJCF file (the same file MuJoCo loads).

        Warns (``UserWarning``) when Pinocchio's parser reads another inertia than MuJoCo's
        compiler (inertia from mesh geoms, a geom mass set through a default class: M off at
        ``qpos0`` by more than 1e-9 relative): :meth:`from_mujoco` then gives the model of the
        physics MuJoCo simulates.
        """
        out = cls(build_pinocchio_model(path))
        try:
            mj = mujoco.MjModel.from_xml_path(str(path))
        except ValueError:
            return out
        if mj.nv == out.n:
            d = mujoco.MjData(mj)
            d.qpos[:] = mj.qpos0
            mujoco.mj_forward(mj, d)
            m_mj = np.zeros((mj.nv, mj.nv))
            mujoco.mj_fullM(mj, d, m_mj)
            m_pin = out.mass_matrix(np.array(mj.qpos0, dtype=float))
            if np.max(np.abs(m_pin - m_mj)) > 1e-9 * max(1.0, float(np.max(np.abs(m_mj)))):
                import warnings

                warnings.warn(
                    f"{path}: Pinocchio's MJCF parser and MuJoCo's compiler read different "
                    "inertias (mesh inertia or default-class geom masses?); "
                    "PinocchioDynamics.from_mujoco(model) builds the model MuJoCo simulates",
                    stacklevel=2,
                )
        return out

    @classmethod
    def from_mujoco(cls, model: mujoco.MjModel) -> PinocchioDynamics:
        """Build from MuJoCo's compiled model (:func:`build_pinocchio_from_mujoco`)."""
        return cls(*build_pinocchio_from_mujoco(model))

    def _vec(self, name: str, x: np.ndarray) -> np.ndarray:
        x = state_vector(name, x, self.n)
        return x - self.q0 if name == "q" else x

    # -- the matrices --------------------------------------------------------------------

    def link_masses(self) -> np.ndarray:
        """Mass of each link [kg], shape (n,), fixed bodies merged into their parent link."""
        return np.array([self.model.inertias[j].mass for j in range(1, self.model.njoints)])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) [kg·m²] by CRBA, armature included, shape (n, n)."""
        m = pin.crba(self.model, self.data, self._vec("q", q))
        return np.triu(m) + np.triu(m, 1).T

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) [kg·m²/s], the Christoffel-symbol form (the paper's Vm), shape (n, n)."""
        return pin.computeCoriolisMatrix(
            self.model, self.data, self._vec("q", q), self._vec("v", v)
        ).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) [N·m], shape (n,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, self._vec("q", q)).copy()

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v + G(q) [N·m] by RNEA at zero acceleration, shape (n,)."""
        return pin.rnea(
            self.model, self.data, self._vec("q", q), self._vec("v", v), np.zeros(self.n)
        ).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M a + C v + G [N·m] by RNEA (armature included, friction not), shape (n,)."""
        return pin.rnea(
            self.model, self.data, self._vec("q", q), self._vec("v", v), self._vec("a", a)
        ).copy()

    # -- regressors ----------------------------------------------------------------------

    def mass_regressor(
        self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray
    ) -> np.ndarray:
        """Mass regressor by the paper's recipe (eq. 69-72 / 106-114) [N·m/kg], (n, n).

        Column j = (M_j Q̇ + C_j(q, q̇) Q + G_j) / m_j, where the subscript j means the arm
        with only link j's inertia.
        """
        q, qd, Q, Qd = (self._vec(k, x) for k, x in (("q", q), ("qd", qd), ("Q", Q), ("Qd", Qd)))
        y = np.empty((self.n, self.n))
        for j, (mj, dj) in enumerate(self._single):
            mass = mj.inertias[j + 1].mass
            m_mat = pin.crba(mj, dj, q)
            m_mat = np.triu(m_mat) + np.triu(m_mat, 1).T
            c_mat = pin.computeCoriolisMatrix(mj, dj, q, qd)
            g = pin.computeGeneralizedGravity(mj, dj, q)
            y[:, j] = (m_mat @ Qd + c_mat @ Q + g) / mass
        return y

    def standard_parameters(self) -> np.ndarray:
        """The 10 standard parameters of each link, (10n,): m, m·c, I about the joint frame."""
        return np.concatenate(
            [self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)]
        )

    def standard_regressor(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Pinocchio's joint torque regressor, (n, 10n): R π = M a + C(q, v) v + G."""
        return pin.computeJointTorqueRegressor(
            self.model, self.data, self._vec("q", q), self._vec("v", v), self._vec("a", a)
        ).copy()

    def slotine_li_standard_regressor(
        self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray
    ) -> np.ndarray:
        """Standard-parameter regressor of M Q̇ + C(q, q̇) Q + G, (n, 10n), by polarization.

        With h(v) = C(q, v) v bilinear and symmetric (Christoffel form),
        C(q, q̇) Q = ½ [h(q̇ + Q) − h(q̇) − h(Q)]; each h comes from R(q, v, 0) − R(q, 0, 0).
        """
        z = np.zeros(self.n)
        r_acc = self.standard_regressor(q, z, Qd)  # M Q̇ + G
        r_0 = self.standard_regressor(q, z, z)  # G
        h_sum = self.standard_regressor(q, self._vec("qd", qd) + self._vec("Q", Q), z)
        h_qd = self.standard_regressor(q, qd, z)
        h_Q = self.standard_regressor(q, Q, z)
        return r_acc + 0.5 * (h_sum - h_qd - h_Q + r_0)

    def mass_regressor_from_standard(
        self, q: np.ndarray, qd: np.ndarray, Q: np.ndarray, Qd: np.ndarray
    ) -> np.ndarray:
        """Mass regressor through the standard one, (n, n): column j = R_j π_j / m_j."""
        r = self.slotine_li_standard_regressor(q, qd, Q, Qd)
        pi = self.standard_parameters().reshape(-1, 10)
        return np.stack(
            [r[:, 10 * j : 10 * j + 10] @ (pi[j] / pi[j, 0]) for j in range(self.n)], axis=1
        )
