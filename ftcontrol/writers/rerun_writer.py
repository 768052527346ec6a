"""A :class:`~ftcontrol.result.SimResult` as a rerun recording (``.rrd`` file or live viewer).

Everything is sent column-wise: one ``send_columns`` per entity, built from numpy arrays, so
the cost does not grow with per-row Python calls (a few ms for a few thousand rows). Time is the
``sim_time`` timeline, a duration in seconds (nanosecond resolution).

Entities (``<joint>`` runs over ``result.joint_names``, ``<param>`` over ``result.param_names``):

- ``joints/<joint>/q``, ``joints/<joint>/q_des``: joint angle and its reference [rad];
- ``joints/<joint>/qd``: joint speed [rad/s];
- ``joints/<joint>/q_ref``: the reference the controller tracked [rad] (q_des until a
  reconfiguration, then recomputed around the locked joint);
- ``torques/<joint>/commanded``, ``torques/<joint>/applied``, ``torques/<joint>/limit_upper``,
  ``torques/<joint>/limit_lower``: torques and the constant ±limit of the drive [N·m];
- ``torques/<joint>/saturated``: 1 while the drive is saturated (torque or voltage), else 0;
- ``cartesian/error``: ‖x − x_des‖ [mm];
- ``cartesian/x``, ``cartesian/x_des``, likewise ``y`` (and ``z`` for a spatial arm): the
  tool's position and its path [mm];
- ``fdi/<joint>/residual``, ``fdi/<joint>/threshold_upper``, ``fdi/<joint>/threshold_lower``:
  the fault detector's residual and its constant ±threshold, in the detector's unit
  (``result.residual_unit``, [N·m] for the bundled one; in the series' names and the view's)
  (the thresholds only when finite: a run without detector has none);
- ``parameters/<param>/estimate``, ``parameters/<param>/true``: adapted parameter and its true
  value (link masses [kg]);
- ``arm/geometry/<body>/<geom>``: the model's visible geoms (groups 0–2: boxes, spheres,
  ellipsoids, cylinders, capsules as rerun's primitives, meshes as ``Mesh3D``), static, in
  their body's frame; ``arm/geometry/<body>``: the body's world pose (``Transform3D``, from
  MuJoCo's forward kinematics at the run's joint angles) at the drawn rows — every
  ``decimate_3d``-th row plus the last [m]. A result whose scenario names no model that loads
  (a synthetic one) has no geometry;
- ``arm/links`` (line strip base joint → joints → tool) and ``arm/joints`` (points at the
  joints' anchors and the tool site, labelled), the skeleton, at the drawn rows [m]; a joint
  with a ``fault`` event is drawn red from the fault time on. Without a model: the planar
  chain from the link lengths, in z = 0;
- ``arm/path_desired``, ``arm/path_real``: line strips of x_des and x [m] up to the time of
  each drawn row (the paths grow with time; at most :data:`MAX_PATH_FRAMES` rows of at most
  :data:`MAX_PATH_POINTS` points, so that the file grows with the run's length, not its
  square), the whole path at the last; a planar arm's at the height of its tool site;
- ``events``: one text-log row per :class:`~ftcontrol.result.Event`, at its time (no entity
  when there are no events).

Every scalar entity has one row per row of ``result.t`` (q_ref and the residual are left out
for a result that lacks them, e.g. one saved before they existed), except the constants (the
±limits and ±thresholds, a parameter's true value): two rows, at the first and the last time,
the same line in the viewer; the series styles (legend name, colour, width) and the 3D colours
and radii are static rows of the same entities.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.error_utils import catch_and_log_exceptions

from ftcontrol.result import Event, SimResult, check_result
from ftcontrol.writers.geometry import Poses, pose_rows, quat_to_mat, visual_geoms

#: Application id of every recording (the viewer groups recordings and blueprints by it).
APPLICATION_ID = "ftcontrol"
#: Name of the timeline; a duration, in seconds.
TIMELINE = "sim_time"
#: The longest a recording waits for a viewer to take its data [s] (rerun's own default is
#: to wait forever when nothing listens).
FLUSH_TIMEOUT_S = 5.0
#: Port of the viewer started by ``spawn=True`` (rerun's default).
SPAWN_PORT = 9876

# Fixed namespace for the deterministic recording ids (uuid5 of scenario name and seed).
_RECORDING_NAMESPACE = uuid.UUID("5f0c6a0e-2f4e-4d52-9a57-0f7c0a77a000")

_RGBA = tuple[int, int, int, int]
_JOINT_COLOR: _RGBA = (70, 130, 230, 255)
_FAULT_COLOR: _RGBA = (230, 40, 40, 255)
_EE_COLOR: _RGBA = (240, 190, 40, 255)
_LINK_COLOR: _RGBA = (190, 190, 200, 255)
_DESIRED_COLOR: _RGBA = (80, 200, 120, 255)
_REAL_COLOR: _RGBA = (100, 160, 255, 255)
_LIMIT_COLOR: _RGBA = (150, 150, 150, 255)
_TRUE_COLOR: _RGBA = (150, 150, 150, 255)
_ERROR_COLOR: _RGBA = (230, 80, 60, 255)
_COMMANDED_COLOR: _RGBA = (250, 150, 40, 255)
_APPLIED_COLOR: _RGBA = (60, 120, 220, 255)
_THRESHOLD_COLOR: _RGBA = (150, 100, 190, 255)
# One hue per joint / parameter (matplotlib's tab10).
_PALETTE: tuple[_RGBA, ...] = (
    (31, 119, 180, 255),
    (255, 127, 14, 255),
    (44, 160, 44, 255),
    (214, 39, 40, 255),
    (148, 103, 189, 255),
    (140, 86, 75, 255),
    (227, 119, 194, 255),
    (127, 127, 127, 255),
    (188, 189, 34, 255),
    (23, 190, 207, 255),
)

#: Text-log level of each event kind (anything else is INFO).
EVENT_LEVELS = {
    "fault": "ERROR",
    "diverged": "ERROR",
    "unreachable": "WARN",
    "saturation": "WARN",
    "detection": "WARN",
    "diagnosis": "WARN",
    "reconfiguration": "WARN",
}


def recording_id(result: SimResult) -> str:
    """The recording id of a result: a UUID5 of its scenario name and seed (deterministic).

    Writing the same scenario and seed twice to one viewer therefore adds to one recording.
    """
    return str(uuid.uuid5(_RECORDING_NAMESPACE, f"{result.scenario.get('name')}\x1f{result.seed}"))


def decimated_rows(num_rows: int, decimate: int) -> np.ndarray:
    """Indices of every ``decimate``-th row of ``num_rows`` plus the last one, (R,) int.

    Raises:
        ValueError: ``decimate`` < 1.
    """
    if decimate < 1:
        raise ValueError(f"decimate_3d must be >= 1, got {decimate}")
    if num_rows == 0:
        return np.zeros(0, dtype=np.intp)
    idx = np.arange(0, num_rows, decimate)
    if idx[-1] != num_rows - 1:
        idx = np.append(idx, num_rows - 1)
    return idx


def chain_points(link_lengths: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Planar forward kinematics of every joint and the end-effector, in the plane z = 0.

    Point i (0-based) of a row is joint i + 1 in the paper's numbering:
    p_i = Σ_{k<i} l_k (cos, sin)(q_1 + … + q_k), so p_0 is the base origin and p_n the
    end-effector.

    Args:
        link_lengths: l_i [m], (n,).
        q: Joint angles [rad], (R, n).

    Returns:
        Points [m], (R, n + 1, 3), z = 0.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    theta = np.cumsum(q, axis=1)
    pts = np.zeros((q.shape[0], q.shape[1] + 1, 3))
    pts[:, 1:, 0] = np.cumsum(link_lengths * np.cos(theta), axis=1)
    pts[:, 1:, 1] = np.cumsum(link_lengths * np.sin(theta), axis=1)
    return pts


def _time_column(t: np.ndarray) -> rr.TimeColumn:
    """``sim_time`` column from times [s], (R,), rounded to the nanosecond."""
    ns = np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _joint_colors(result: SimResult, t_rows: np.ndarray) -> np.ndarray:
    """RGBA of the n joints and the end-effector at the drawn rows, (R, n + 1, 4) uint8.

    A joint with a ``fault`` event (``Event.joint`` set and in range) turns red from the event
    time on; faults naming no joint, or a joint out of range, are only in the event log.
    """
    n = result.n
    colors = np.empty((len(t_rows), n + 1, 4), dtype=np.uint8)
    colors[:, :n] = _JOINT_COLOR
    colors[:, n] = _EE_COLOR
    for e in result.events_of("fault"):
        if e.joint is not None and 0 <= e.joint < n:
            colors[t_rows >= e.t - 1e-9, e.joint] = _FAULT_COLOR
    return colors


def _send_scalar(
    rec: rr.RecordingStream,
    entity: str,
    time: rr.TimeColumn,
    values: np.ndarray,
    *,
    name: str,
    color: _RGBA,
    width: float = 1.5,
) -> None:
    """One scalar series, (T,), in one ``send_columns``, plus its static style."""
    rec.log(entity, rr.SeriesLines(names=name, colors=[color], widths=width), static=True)
    rec.send_columns(
        entity,
        indexes=[time],
        columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)),
    )


def _send_band(
    rec: rr.RecordingStream,
    entity: str,
    time: rr.TimeColumn,
    num_rows: int,
    bound: float,
    *,
    name: str,
    color: _RGBA,
    unit: str = "",
) -> None:
    """A constant ±``bound`` pair as ``{entity}_upper`` and ``{entity}_lower``, thin lines, at
    the first and the last time only (``time``: those two); ``unit`` ends their names."""
    suffix = f" [{unit}]" if unit else ""
    for side, sign in (("upper", 1.0), ("lower", -1.0)):
        _send_scalar(
            rec,
            f"{entity}_{side}",
            time,
            np.full(num_rows, sign * bound),
            name=f"{name} {side}{suffix}",
            color=color,
            width=1.0,
        )


def _send_series(rec: rr.RecordingStream, result: SimResult, time: rr.TimeColumn) -> None:
    """Joint angles and references, torques and limits, Cartesian error, parameters and the
    fault detector's residuals and thresholds (named with ``result.residual_unit``), every
    row."""
    num_rows = len(result.t)
    shape = (num_rows, result.n)
    # a constant needs two rows, the first and the last time, not one per step
    ends = _time_column(result.t[[0, -1]]) if num_rows > 1 else time
    n_ends = min(num_rows, 2)
    has_q_ref = np.shape(result.q_ref) == shape
    has_residual = np.shape(result.residual) == shape
    thresholds = np.asarray(result.thresholds, dtype=float)
    if thresholds.shape != (result.n,):
        thresholds = np.full(result.n, np.nan)
    for i, joint in enumerate(result.joint_names):
        hue = _PALETTE[i % len(_PALETTE)]
        _send_scalar(rec, f"joints/{joint}/q", time, result.q[:, i], name=f"{joint} q", color=hue)
        _send_scalar(
            rec,
            f"joints/{joint}/q_des",
            time,
            result.q_des[:, i],
            name=f"{joint} q_des",
            color=(*hue[:3], 140),
            width=1.0,
        )
        _send_scalar(rec, f"joints/{joint}/qd", time, result.qd[:, i], name=f"{joint} q̇", color=hue)
        if has_q_ref:
            # Lighter than q: q_ref equals q_des until a reconfiguration, then q follows it.
            light = tuple(int(c + 0.5 * (255 - c)) for c in hue[:3])
            _send_scalar(
                rec,
                f"joints/{joint}/q_ref",
                time,
                result.q_ref[:, i],
                name=f"{joint} q_ref",
                color=(*light, 220),  # type: ignore[arg-type]
                width=2.0,
            )
        if has_residual:
            _send_scalar(
                rec,
                f"fdi/{joint}/residual",
                time,
                result.residual[:, i],
                name=f"{joint} residual [{result.residual_unit}]",
                color=hue,
            )
        if np.isfinite(thresholds[i]):
            _send_band(
                rec,
                f"fdi/{joint}/threshold",
                ends,
                n_ends,
                float(thresholds[i]),
                name=f"{joint} threshold",
                color=_THRESHOLD_COLOR,
                unit=result.residual_unit,
            )
        base = f"torques/{joint}"
        _send_scalar(
            rec,
            f"{base}/commanded",
            time,
            result.tau_cmd[:, i],
            name=f"{joint} commanded",
            color=_COMMANDED_COLOR,
        )
        _send_scalar(
            rec,
            f"{base}/applied",
            time,
            result.tau_applied[:, i],
            name=f"{joint} applied",
            color=_APPLIED_COLOR,
        )
        _send_band(
            rec,
            f"{base}/limit",
            ends,
            n_ends,
            float(result.tau_limit[i]),
            name=f"{joint} limit",
            color=_LIMIT_COLOR,
        )
        _send_scalar(
            rec,
            f"{base}/saturated",
            time,
            np.asarray(result.saturated[:, i], dtype=float),
            name=f"{joint} saturated",
            color=_LIMIT_COLOR,
            width=1.0,
        )
    x, x_des = 1e3 * np.asarray(result.x), 1e3 * np.asarray(result.x_des)  # [mm]
    error = np.linalg.norm(x - x_des, axis=1)
    _send_scalar(rec, "cartesian/error", time, error, name="‖x − x_des‖ [mm]", color=_ERROR_COLOR)
    for a, axis in enumerate("xyz"[: x.shape[1]]):
        _send_scalar(
            rec, f"cartesian/{axis}", time, x[:, a], name=f"{axis} [mm]", color=_REAL_COLOR
        )
        _send_scalar(
            rec,
            f"cartesian/{axis}_des",
            time,
            x_des[:, a],
            name=f"{axis}_des [mm]",
            color=_DESIRED_COLOR,
            width=1.0,
        )
    for j, param in enumerate(result.param_names):
        hue = _PALETTE[j % len(_PALETTE)]
        _send_scalar(
            rec,
            f"parameters/{param}/estimate",
            time,
            result.phi_hat[:, j],
            name=f"{param} estimate",
            color=hue,
        )
        _send_scalar(
            rec,
            f"parameters/{param}/true",
            ends,
            np.full(n_ends, float(result.phi_true[j])),
            name=f"{param} true",
            color=_TRUE_COLOR,
            width=1.0,
        )


@dataclass(frozen=True)
class Scene:
    """What the 3D view draws at the drawn rows R, in the world frame [m].

    Attributes:
        points: The joints and the tool, (R, n + 1, 3): the model's joint anchors and tool
            site, or, without a model, the planar chain in z = 0 (:func:`chain_points`).
        offset: Added to ``x`` and ``x_des`` to draw the paths where the tool is, (3,): a
            planar arm's x is in its plane, whose height is the tool site's.
        model: The compiled model whose geoms are drawn, or None (a result without one).
        poses: The model's poses at the rows, or None.
    """

    points: np.ndarray
    offset: np.ndarray
    model: mujoco.MjModel | None = None
    poses: Poses | None = None


def result_model(result: SimResult) -> tuple[mujoco.MjModel, int] | None:
    """The compiled model of the result's scenario (equipped as the scenario says) and its
    tool site, or None when the scenario names no model that loads (e.g. a synthetic result,
    or a file since moved): the arm is then drawn as a stick figure."""
    from ftcontrol.arm import load_arm
    from ftcontrol.errors import FtcontrolError

    try:
        arm = load_arm(
            str(result.scenario.get("model") or result.arm_name),
            equip=result.scenario.get("equip"),
        )
        site = arm.end_effector_site
    except (FtcontrolError, OSError):
        return None
    if arm.model.njnt != result.n:
        return None
    return arm.model, site


def scene_rows(result: SimResult, rows: np.ndarray) -> Scene:
    """The arm at the given rows of ``result`` (see :class:`Scene`)."""
    found = result_model(result) if len(rows) else None
    if found is None:
        return Scene(chain_points(result.link_lengths, result.q[rows]), np.zeros(3))
    model, site = found
    poses = pose_rows(model, result.q[rows], site)
    points = np.concatenate([poses.anchors, poses.tool[:, None]], axis=1)
    x0 = np.zeros(3)
    x0[: np.shape(result.x)[1]] = result.x[rows[0]]
    offset = poses.tool[0] - x0
    if np.shape(result.x)[1] == 3:
        offset[:] = 0.0  # a spatial arm's x is the tool site's world position already
    else:
        offset[:2] = 0.0  # the plane's origin is the base joint's axis; only its height
    return Scene(points, offset, model, poses)


def _send_geometry(rec: rr.RecordingStream, scene: Scene, time: rr.TimeColumn) -> None:
    """The model's visible geoms: each static in its body's frame under
    ``arm/geometry/<body>/<geom>``, each body's world pose a transform at the drawn rows."""
    assert scene.model is not None and scene.poses is not None
    model = scene.model
    bodies = sorted({g.body for g in visual_geoms(model)})
    names = {b: rr.escape_entity_path_part(model.body(b).name or f"body{b}") for b in bodies}
    for g in visual_geoms(model):
        entity = f"arm/geometry/{names[g.body]}/{rr.escape_entity_path_part(g.name)}"
        color = [tuple(round(255 * float(c)) for c in g.rgba)]
        xyzw = g.quat[[1, 2, 3, 0]]
        rot = quat_to_mat(g.quat)
        if g.kind in ("sphere", "ellipsoid"):
            half = np.full(3, g.size[0]) if g.kind == "sphere" else g.size
            arch = rr.Ellipsoids3D(
                half_sizes=[half], centers=[g.pos], quaternions=[xyzw], colors=color,
                fill_mode="solid",
            )  # fmt: skip
        elif g.kind == "box":
            arch = rr.Boxes3D(
                half_sizes=[g.size], centers=[g.pos], quaternions=[xyzw], colors=color,
                fill_mode="solid",
            )  # fmt: skip
        elif g.kind == "cylinder":
            arch = rr.Cylinders3D(
                lengths=[2 * g.size[1]], radii=[g.size[0]], centers=[g.pos],
                quaternions=[xyzw], colors=color, fill_mode="solid",
            )  # fmt: skip
        elif g.kind == "capsule":
            # rerun's capsule runs from its origin along +z; MuJoCo's is centred on the geom
            start = g.pos - rot[:, 2] * g.size[1]
            arch = rr.Capsules3D(
                lengths=[2 * g.size[1]], radii=[g.size[0]], translations=[start],
                quaternions=[xyzw], colors=color, fill_mode="solid",
            )  # fmt: skip
        else:  # mesh, already in the body frame
            assert g.vertices is not None and g.faces is not None
            arch = rr.Mesh3D(
                vertex_positions=g.vertices.astype(np.float32),
                triangle_indices=g.faces,
                vertex_normals=vertex_normals(g.vertices, g.faces).astype(np.float32),
                albedo_factor=color[0],
            )
        rec.log(entity, arch, static=True)
    for b in bodies:
        if b == 0:
            continue  # the world frame is the viewer's
        rec.send_columns(
            f"arm/geometry/{names[b]}",
            indexes=[time],
            columns=rr.Transform3D.columns(
                translation=scene.poses.body_pos[:, b].astype(np.float32),
                quaternion=scene.poses.body_quat[:, b][:, [1, 2, 3, 0]].astype(np.float32),
            ),
        )


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3): the area-weighted sum of the adjacent faces' normals
    (rerun shades a mesh by them); a vertex in no face gets (0, 0, 1)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.intp)
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |n| = 2 · area
    out = np.zeros_like(v)
    for c in range(3):
        np.add.at(out, f[:, c], face_n)
    norm = np.linalg.norm(out, axis=1)
    out[norm == 0.0] = (0.0, 0.0, 1.0)
    norm[norm == 0.0] = 1.0
    return out / norm[:, None]


#: The most points of a growing path drawn at one row (the last row draws it whole).
MAX_PATH_POINTS = 1000
#: The most rows at which the growing paths are drawn (of the arm's drawn rows).
MAX_PATH_FRAMES = 500


def path_rows(rows: np.ndarray) -> np.ndarray:
    """The drawn rows at which the paths grow: all of ``rows`` up to :data:`MAX_PATH_FRAMES`,
    else that many of them evenly spread, the last included."""
    if len(rows) <= MAX_PATH_FRAMES:
        return rows
    return rows[np.unique(np.linspace(0, len(rows) - 1, MAX_PATH_FRAMES).round().astype(int))]


def _prefix(strip: np.ndarray, k: int, stride: int) -> np.ndarray:
    """The path up to row ``k``: every ``stride``-th point and row ``k`` itself."""
    part = strip[: k + 1 : stride]
    return part if k % stride == 0 else np.concatenate([part, strip[k : k + 1]])


def _send_scene(rec: rr.RecordingStream, result: SimResult, rows: np.ndarray, scene: Scene) -> None:
    """The arm (its geoms, and a skeleton of links and joints) and the Cartesian paths so far,
    at the drawn rows."""
    n = result.n
    reach = float(np.sum(result.link_lengths))
    joint_radius = max(0.02 * reach, 1e-3)
    rec.log(
        "arm/links",
        rr.LineStrips3D.from_fields(colors=[_LINK_COLOR], radii=[0.4 * joint_radius]),
        static=True,
    )
    rec.log(
        "arm/joints",
        rr.Points3D.from_fields(
            radii=np.full(n + 1, joint_radius, dtype=np.float32),
            labels=[*result.joint_names, "tool"],
        ),
        static=True,
    )
    if len(rows) == 0:
        return
    time = _time_column(result.t[rows])
    if scene.model is not None:
        _send_geometry(rec, scene, time)
    for entity, xy, color in (
        ("arm/path_desired", result.x_des, _DESIRED_COLOR),
        ("arm/path_real", result.x, _REAL_COLOR),
    ):
        strip = np.zeros((len(xy), 3))
        strip[:, : xy.shape[1]] = xy  # a planar arm's path lies in its plane
        strip = (strip + scene.offset).astype(np.float32)
        rec.log(
            entity, rr.LineStrips3D.from_fields(colors=[color], radii=[0.15 * joint_radius]),
            static=True,
        )  # fmt: skip
        # at each drawn row, the path so far (the viewer shows it growing); bounded, so that
        # the file grows with the run's length, not its square: at most MAX_PATH_FRAMES
        # updates of at most MAX_PATH_POINTS points each, and the whole path at the last
        at = path_rows(rows)
        stride = max(1, math.ceil(len(strip) / MAX_PATH_POINTS))
        parts = [_prefix(strip, k, stride) for k in at[:-1]] + [strip]
        rec.send_columns(
            entity,
            indexes=[_time_column(result.t[at])],
            columns=rr.LineStrips3D.columns(strips=parts),
        )
    pts = scene.points.astype(np.float32)  # (R, n+1, 3)
    rec.send_columns("arm/links", indexes=[time], columns=rr.LineStrips3D.columns(strips=pts))
    colors = _joint_colors(result, result.t[rows])
    rec.send_columns(
        "arm/joints",
        indexes=[time],
        columns=rr.Points3D.columns(
            positions=pts.reshape(-1, 3), colors=colors.reshape(-1, 4)
        ).partition(np.full(len(rows), n + 1)),
    )


def _send_events(rec: rr.RecordingStream, events: list[Event]) -> None:
    """One text-log row per event, at its time: ``"kind: message"``."""
    if not events:
        return
    rec.send_columns(
        "events",
        indexes=[_time_column(np.array([e.t for e in events]))],
        columns=rr.TextLog.columns(
            text=[f"{e.kind}: {e.message}" for e in events],
            level=[EVENT_LEVELS.get(e.kind, "INFO") for e in events],
        ),
    )


def make_blueprint(result: SimResult, scene: Scene | None = None) -> rrb.Blueprint:
    """Viewer layout: the arm in 3D and the event log on the left, the time series on the right.

    Time-series views, one unit each: joint angles and speeds, one torque view per joint
    (commanded, applied, limits), the path error and the tool's position [mm], the drives'
    saturation flags, the fault detector (``fdi/**``: residuals and thresholds, in
    ``result.residual_unit``), parameters.
    The time panel shows ``sim_time``. The 3D view looks at the middle of the drawn arm
    (``scene``; the origin without one) from the front and above.
    """
    reach = float(np.sum(result.link_lengths)) or 1.0
    target = np.zeros(3)
    if scene is not None and len(scene.points):
        pts = scene.points.reshape(-1, 3)
        target = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        reach = max(reach, float(np.max(np.ptp(pts, axis=0))))
    view3d = rrb.Spatial3DView(
        origin="arm",
        name="Arm",
        eye_controls=rrb.EyeControls3D(
            position=tuple(float(v) for v in target + np.array([0.0, -1.6 * reach, 1.4 * reach])),
            look_target=tuple(float(v) for v in target),
            eye_up=(0.0, 0.0, 1.0),
        ),
    )
    joints = result.joint_names
    drawn = ("commanded", "applied", "limit_upper", "limit_lower")  # not the 0/1 flag
    torques = [
        rrb.TimeSeriesView(
            origin=f"torques/{joint}",
            name=f"Torque {joint} [N·m]",
            contents=[f"/torques/{joint}/{s}" for s in drawn],
        )
        for joint in joints
    ]
    axes = "xyz"[: np.shape(result.x)[1]]
    series = rrb.Vertical(
        rrb.Horizontal(
            rrb.TimeSeriesView(
                origin="joints",
                name="Joint angles [rad]",
                contents=[f"/joints/{j}/{s}" for j in joints for s in ("q", "q_des", "q_ref")],
            ),
            rrb.TimeSeriesView(
                origin="joints",
                name="Joint speeds [rad/s]",
                contents=[f"/joints/{j}/qd" for j in joints],
            ),
        ),
        rrb.Horizontal(*torques, name="Torques"),
        rrb.Horizontal(
            rrb.TimeSeriesView(
                origin="cartesian", name="Path error [mm]", contents=["/cartesian/error"]
            ),
            rrb.TimeSeriesView(
                origin="cartesian",
                name="Tool position [mm]",
                contents=[f"/cartesian/{a}{d}" for a in axes for d in ("", "_des")],
            ),
            rrb.TimeSeriesView(
                origin="torques",
                name="Drive saturated (1)",
                contents=[f"/torques/{j}/saturated" for j in joints],
            ),
        ),
        rrb.TimeSeriesView(origin="fdi", name=f"Fault detector residuals [{result.residual_unit}]"),
        rrb.TimeSeriesView(origin="parameters", name="Parameters [kg]"),
    )
    left = rrb.Vertical(
        view3d, rrb.TextLogView(origin="events", name="Events"), row_shares=[3.0, 1.0]
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, series, column_shares=[2.0, 3.0]),
        rrb.TimePanel(timeline=TIMELINE),
    )


def _grpc_url(address: str) -> str:
    """A rerun gRPC URL from ``rerun+http://host:port/proxy`` (kept) or ``host:port``
    (:func:`ftcontrol.writers.viewer.viewer_url`; ValueError when it is not an address)."""
    from ftcontrol.writers.viewer import viewer_url

    return viewer_url(address)


def _spawn_viewer(rec: rr.RecordingStream) -> str:
    """Start a viewer (rerun's spawn, not yet connected) and return its gRPC URL.

    Uses the ``rerun`` executable next to the running Python when there is one (a virtualenv
    whose ``bin`` is not on ``PATH``), otherwise ``rerun`` from ``PATH``.
    """
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent))
    rr.spawn(port=SPAWN_PORT, connect=False, executable_path=exe, recording=rec)
    return f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"


def write_recording(
    result: SimResult,
    path: str | Path | None,
    *,
    spawn: bool = False,
    connect: str | None = None,
    decimate_3d: int = 10,
    flush_timeout: float = FLUSH_TIMEOUT_S,
) -> Path | None:
    """Write ``result`` as a rerun recording: to a file, a viewer, or both.

    All the sinks asked for receive the same data (rerun's multi-sink ``set_sinks``): a file
    given with ``spawn`` or ``connect`` is written as well. The blueprint (:func:`make_blueprint`)
    is sent with the data. The stream is flushed and disconnected before returning, so the file
    is complete (footer written) and readable at once.

    Args:
        result: What to record.
        path: ``.rrd`` file to write (overwritten), or None for no file.
        spawn: Start a viewer on port :data:`SPAWN_PORT` and stream to it (needs a display).
        connect: Stream to a running viewer or server: a gRPC URL
            (``rerun+http://127.0.0.1:9876/proxy``) or ``host:port``. With ``spawn`` too, both
            receive the data (once if they are the same address).
        decimate_3d: Draw the arm at every ``decimate_3d``-th row (and the last); the time
            series always keep every row.
        flush_timeout: The longest the data may take to reach a viewer [s]. Rerun may wait
            longer on a peer that accepted the connection and stopped answering; ``ftcontrol
            run`` therefore streams from a child process it ends at ``--viewer-timeout``.

    Returns:
        The file written, or None when ``path`` is None.

    Raises:
        ValueError: No sink (``path`` None, ``spawn`` False, ``connect`` None),
            ``decimate_3d`` < 1, or ``connect`` is not an address.
        OutputError: ``path``'s folder cannot be made (a file in the way, no permission).
        RuntimeError: rerun logging is disabled (``RERUN=off`` in the environment), or a
            viewer (``spawn``, ``connect``) could not be reached or did not take the data
            within ``flush_timeout`` (about 10 s more in all, measured: rerun also waits
            on disconnecting). The file, if asked for, is written completely all the same.
    """
    check_result(result, "write_recording")
    if path is None and not spawn and connect is None:
        raise ValueError("write_recording needs a path, spawn=True or connect=ADDR")
    decimated_rows(0, decimate_3d)  # validate before opening anything
    if connect is not None:
        _grpc_url(connect)
    if path is not None:  # rerun's own error would not say which folder is wrong
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            from ftcontrol.errors import OutputError

            raise OutputError(
                f"cannot write the recording {str(path)!r}: {exc.strerror} ({str(exc.filename)!r})"
            ) from None
    name = result.scenario.get("name")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(result))
    if not rec.is_enabled():
        raise RuntimeError("rerun logging is disabled (RERUN=off): nothing written")
    with catch_and_log_exceptions(strict=True):
        urls: list[str] = []
        if spawn:
            urls.append(_spawn_viewer(rec))
        if connect is not None and _grpc_url(connect) not in urls:
            urls.append(_grpc_url(connect))
        sinks: list[rr.GrpcSink | rr.FileSink] = [rr.GrpcSink(u) for u in urls]
        out = None if path is None else Path(path)
        # written beside, then renamed: a run killed meanwhile leaves no file without footer
        part = None if out is None else out.with_name(out.name + ".part")
        if part is not None:
            sinks.append(rr.FileSink(part))
        rec.set_sinks(*sinks)
        sent, late = False, None
        try:
            rows = decimated_rows(len(result.t), decimate_3d)
            scene = scene_rows(result, rows)
            rec.send_blueprint(make_blueprint(result, scene))
            rec.send_recording_name(f"{name} (seed {result.seed})")
            time = _time_column(result.t)
            _send_series(rec, result, time)
            _send_scene(rec, result, rows, scene)
            _send_events(rec, result.events)
            try:  # a file alone is bounded by the disk: no time limit on it
                rec.flush(timeout_sec=flush_timeout if urls else 1e38)
            except RuntimeError as exc:  # a viewer that did not take it: the file is whole
                late = exc
            sent = True
        finally:
            rec.disconnect()
            if part is not None and out is not None:
                if sent and part.exists():
                    os.replace(part, out)
                else:
                    part.unlink(missing_ok=True)
    if late is not None:
        raise RuntimeError(f"the rerun viewer did not take the data: {late}") from late
    return out
