"""The arm's visible geometry, read from the compiled MuJoCo model, and its pose at given rows.

What a viewer needs to draw the real arm: every visible geom's shape in the frame of its body
(:func:`visual_geoms`), and the bodies' world poses, the joints' anchors and the tool at each
drawn row of a run (:func:`pose_rows`, MuJoCo's own forward kinematics). Plain numpy data:
:mod:`ftcontrol.writers.rerun_writer` turns it into rerun archetypes.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: Geom groups drawn: those MuJoCo's viewer shows by default (menagerie arms put their
#: collision geoms in group 3).
VISIBLE_GROUPS = (0, 1, 2)

#: Shapes drawn, by ``mjtGeom`` (planes, height fields and SDFs are scenery, not the arm).
SHAPES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}

# MuJoCo's default geom colour: a geom left at it takes its material's colour.
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class GeomShape:
    """One visible geom, in the frame of its body.

    Attributes:
        name: The geom's name, or ``geom<id>`` when it has none.
        geom: Geom id.
        body: Id of the body it is attached to (0: the world).
        kind: ``sphere``, ``capsule``, ``ellipsoid``, ``cylinder``, ``box`` or ``mesh``.
        size: MuJoCo's ``geom_size`` [m], (3,): radius (sphere); radius, half-length
            (capsule, cylinder); half-sizes (ellipsoid, box); unused for a mesh.
        pos: The geom's origin in the body frame [m], (3,).
        quat: The geom's orientation in the body frame, (4,) (w, x, y, z).
        rgba: Colour, (4,) in [0, 1] (the material's where the geom keeps the default).
        vertices: A mesh's vertices in the body frame [m], (V, 3); None for a primitive.
        faces: A mesh's triangles, (F, 3) vertex indices; None for a primitive.
    """

    name: str
    geom: int
    body: int
    kind: str
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    rgba: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z), (4,)."""
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def _rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    rgba = np.array(model.geom_rgba[g], dtype=np.float32)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = np.array(model.mat_rgba[mat], dtype=np.float32)
    return rgba


def visual_geoms(model: mujoco.MjModel) -> list[GeomShape]:
    """Every geom a viewer should draw: a group in :data:`VISIBLE_GROUPS`, a shape in
    :data:`SHAPES`, not fully transparent. A mesh's vertices are moved into its body's frame
    (MuJoCo keeps them in the geom's frame)."""
    out: list[GeomShape] = []
    for g in range(model.ngeom):
        kind = SHAPES.get(int(model.geom_type[g]))
        rgba = _rgba(model, g)
        if kind is None or int(model.geom_group[g]) not in VISIBLE_GROUPS or rgba[3] <= 0.0:
            continue
        pos = np.array(model.geom_pos[g], dtype=float)
        quat = np.array(model.geom_quat[g], dtype=float)
        vertices = faces = None
        if kind == "mesh":
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            local = np.asarray(model.mesh_vert[v0 : v0 + nv], dtype=float)
            vertices = local @ quat_to_mat(quat).T + pos
            faces = np.array(model.mesh_face[f0 : f0 + nf], dtype=np.uint32)
        out.append(
            GeomShape(
                name=model.geom(g).name or f"geom{g}",
                geom=g,
                body=int(model.geom_bodyid[g]),
                kind=kind,
                size=np.array(model.geom_size[g], dtype=float),
                pos=pos,
                quat=quat,
                rgba=rgba,
                vertices=vertices,
                faces=faces,
            )
        )
    return out


@dataclass(frozen=True)
class Poses:
    """The arm at R drawn rows, from MuJoCo's forward kinematics (world frame).

    Attributes:
        body_pos: Every body's origin [m], (R, nbody, 3).
        body_quat: Every body's orientation, (R, nbody, 4) (w, x, y, z).
        anchors: The n joints' anchors [m], (R, n, 3).
        tool: The tool site [m], (R, 3).
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    anchors: np.ndarray
    tool: np.ndarray


def pose_rows(model: mujoco.MjModel, q: np.ndarray, tool_site: int) -> Poses:
    """Pose the model at each row of joint angles ``q`` [rad or m], (R, n), n = ``njnt``
    (hinges and slides, one qpos each), with ``mj_kinematics``.

    Raises:
        ValueError: ``q`` is not (R, njnt).
    """
    q = np.asarray(q, dtype=float)
    n = model.njnt
    if q.ndim != 2 or q.shape[1] != n:
        raise ValueError(f"q must be (R, {n}) for this model (njnt = {n}), got {q.shape}")
    d = mujoco.MjData(model)
    adr = np.asarray(model.jnt_qposadr[:n])
    rows = len(q)
    body_pos = np.empty((rows, model.nbody, 3))
    body_quat = np.empty((rows, model.nbody, 4))
    anchors = np.empty((rows, n, 3))
    tool = np.empty((rows, 3))
    for k in range(rows):
        d.qpos[adr] = q[k]
        mujoco.mj_kinematics(model, d)
        body_pos[k] = d.xpos
        body_quat[k] = d.xquat
        anchors[k] = d.xanchor[:n]
        tool[k] = d.site_xpos[tool_site]
    return Poses(body_pos, body_quat, anchors, tool)
