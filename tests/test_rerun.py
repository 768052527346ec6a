"""The rerun writer, against the real rerun SDK: write a recording, read it back, check it."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from ftcontrol.result import SimResult, synthetic_result
from ftcontrol.writers import rerun_writer
from ftcontrol.writers.rerun_writer import (
    APPLICATION_ID,
    EVENT_LEVELS,
    TIMELINE,
    chain_points,
    decimated_rows,
    recording_id,
    write_recording,
)
from tests.conftest import with_lock

RERUN_CLI = Path(sys.executable).parent / "rerun"
FAULT_T = 0.4
FAULT_JOINT = 2


def faulty_result() -> SimResult:
    """The synthetic result with joint 2 (0-based) locking at ``FAULT_T``: detected, diagnosed,
    and the reference recomputed (q_ref differs from q_des from the reconfiguration on)."""
    return replace(with_lock(synthetic_result(), FAULT_JOINT, FAULT_T, ref_shift=0.1), seed=7)


def old_result() -> SimResult:
    """A result without the fault detector's fields (as saved before they existed)."""
    return replace(
        synthetic_result(duration=0.1),
        q_ref=np.zeros((0, 0)),
        residual=np.zeros((0, 0)),
        thresholds=np.zeros(0),
    )


def scalar_entities(r: SimResult) -> list[str]:
    """Every scalar time-series entity the writer must produce, with a leading ``/``: one
    row per step."""
    out = []
    for j in r.joint_names:
        out += [f"/joints/{j}/q", f"/joints/{j}/q_des", f"/joints/{j}/q_ref", f"/joints/{j}/qd"]
        out += [f"/fdi/{j}/residual"]
        out += [f"/torques/{j}/{s}" for s in ("commanded", "applied", "saturated")]
    out.append("/cartesian/error")
    out += [f"/cartesian/{a}{d}" for a in "xyz"[: np.shape(r.x)[1]] for d in ("", "_des")]
    for p in r.param_names:
        out += [f"/parameters/{p}/estimate"]
    return out


def constant_entities(r: SimResult) -> list[str]:
    """The constants: two rows each, at the first and the last time."""
    out = []
    for j in r.joint_names:
        out += [f"/fdi/{j}/{s}" for s in ("threshold_upper", "threshold_lower")]
        out += [f"/torques/{j}/{s}" for s in ("limit_upper", "limit_lower")]
    out += [f"/parameters/{p}/true" for p in r.param_names]
    return out


class Recording:
    """A written ``.rrd`` read back: temporal chunks per entity, and the static entities."""

    def __init__(self, path: Path) -> None:
        reader = RrdReader(path)
        self.recordings = reader.recordings()
        self.blueprints = reader.blueprints()
        self.temporal: dict[str, list] = defaultdict(list)
        self.static: dict[str, list] = defaultdict(list)
        for chunk in reader.stream():
            (self.static if chunk.is_static else self.temporal)[chunk.entity_path].append(chunk)

    @property
    def entities(self) -> set[str]:
        return set(self.temporal) | set(self.static)

    def rows(self, entity: str) -> int:
        """Rows over the entity's temporal chunks."""
        return sum(c.num_rows for c in self.temporal[entity])

    def column(self, entity: str, name: str) -> list:
        """One column over the entity's temporal chunks, in time order."""
        batches = [c.to_record_batch() for c in self.temporal[entity]]
        batches.sort(key=lambda b: b.column(TIMELINE)[0].value)
        return [v for b in batches for v in b.column(name).to_pylist()]

    def times(self, entity: str) -> np.ndarray:
        """``sim_time`` of the entity's temporal rows [s], sorted."""
        ns = [b.column(TIMELINE) for b in (c.to_record_batch() for c in self.temporal[entity])]
        assert all(pa.types.is_duration(col.type) for col in ns)
        return np.sort(np.concatenate([col.cast(pa.int64()).to_numpy() for col in ns])) * 1e-9


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[SimResult, Path]]:
    """The plain and the faulty result, each written once."""
    tmp = tmp_path_factory.mktemp("rerun")
    out = {}
    for key, r in (("plain", synthetic_result()), ("fault", faulty_result())):
        path = write_recording(r, tmp / f"{key}.rrd")
        out[key] = (r, path)
    return out


@pytest.fixture(scope="module", params=["plain", "fault"])
def case(request: pytest.FixtureRequest, written) -> tuple[SimResult, Path, Recording]:
    r, path = written[request.param]
    return r, path, Recording(path)


def test_file_written_and_verified(case) -> None:
    _, path, _ = case
    assert path.is_file() and path.stat().st_size > 0
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    proc = subprocess.run(
        [str(RERUN_CLI), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_one_recording_with_ids_and_a_blueprint(case) -> None:
    r, _, rec = case
    assert len(rec.recordings) == 1
    entry = rec.recordings[0]
    assert entry.application_id == APPLICATION_ID
    assert entry.recording_id == recording_id(r)
    assert len(rec.blueprints) == 1
    assert rec.blueprints[0].application_id == APPLICATION_ID


def test_recording_id_is_deterministic() -> None:
    a, b = synthetic_result(), synthetic_result()
    assert recording_id(a) == recording_id(b)
    assert recording_id(replace(a, seed=1)) != recording_id(a)
    other = replace(a, scenario={**a.scenario, "name": "other"})
    assert recording_id(other) != recording_id(a)


def test_every_entity_present(case) -> None:
    r, _, rec = case
    expected = (
        set(scalar_entities(r))
        | set(constant_entities(r))
        | {
            "/arm/links",
            "/arm/joints",
            "/arm/path_desired",
            "/arm/path_real",
            "/events",
        }
    )
    assert expected <= rec.entities, sorted(expected - rec.entities)


def test_scalars_have_every_row_on_sim_time(case) -> None:
    r, _, rec = case
    for entity in scalar_entities(r):
        assert rec.rows(entity) == len(r.t), entity
        for chunk in rec.temporal[entity]:
            assert TIMELINE in chunk.timeline_names
        t = rec.times(entity)
        assert t[0] == pytest.approx(r.t[0], abs=1e-9)
        assert t[-1] == pytest.approx(r.t[-1], abs=1e-9)
        np.testing.assert_allclose(t, r.t, atol=1e-9)
    for entity in constant_entities(r):  # logged once: the first and the last time
        np.testing.assert_allclose(rec.times(entity), r.t[[0, -1]], atol=1e-9)


def test_scalar_values(case) -> None:
    r, _, rec = case
    j, joint = 1, r.joint_names[1]

    def values(entity: str) -> np.ndarray:
        return np.array([v[0] for v in rec.column(entity, "Scalars:scalars")])

    np.testing.assert_allclose(values(f"/joints/{joint}/q"), r.q[:, j])
    np.testing.assert_allclose(values(f"/torques/{joint}/applied"), r.tau_applied[:, j])
    np.testing.assert_allclose(values(f"/torques/{joint}/limit_upper"), r.tau_limit[j])
    np.testing.assert_allclose(values(f"/torques/{joint}/limit_lower"), -r.tau_limit[j])
    err = np.linalg.norm(r.x - r.x_des, axis=1)
    np.testing.assert_allclose(values("/cartesian/error"), 1e3 * err)  # mm, as every figure
    np.testing.assert_allclose(values("/cartesian/x"), 1e3 * r.x[:, 0])
    np.testing.assert_allclose(values("/cartesian/y_des"), 1e3 * r.x_des[:, 1])
    np.testing.assert_allclose(values(f"/joints/{joint}/qd"), r.qd[:, j])
    np.testing.assert_array_equal(values(f"/torques/{joint}/saturated"), r.saturated[:, j])
    p = r.param_names[0]
    np.testing.assert_allclose(values(f"/parameters/{p}/true"), r.phi_true[0])
    for i, name in enumerate(r.joint_names):
        np.testing.assert_allclose(values(f"/joints/{name}/q_ref"), r.q_ref[:, i])
        np.testing.assert_allclose(values(f"/fdi/{name}/residual"), r.residual[:, i])
        np.testing.assert_allclose(values(f"/fdi/{name}/threshold_upper"), r.thresholds[i])
        np.testing.assert_allclose(values(f"/fdi/{name}/threshold_lower"), -r.thresholds[i])


def test_q_ref_departs_from_q_des_after_the_reconfiguration(written) -> None:
    r, path = written["fault"]
    rec = Recording(path)
    joint = r.joint_names[FAULT_JOINT]

    def values(entity: str) -> np.ndarray:
        return np.array([v[0] for v in rec.column(entity, "Scalars:scalars")])

    q_ref, q_des = values(f"/joints/{joint}/q_ref"), values(f"/joints/{joint}/q_des")
    after = r.t >= FAULT_T + 0.015
    assert after.any() and (~after).any()
    np.testing.assert_allclose(q_ref[~after], q_des[~after])
    assert np.all(q_ref[after] == q_ref[after][0])  # held at the locked angle
    assert np.max(np.abs(q_ref[after] - q_des[after])) > 0.1


def test_blueprint_has_a_time_series_view_of_fdi(case) -> None:
    _, path, _ = case
    reader = RrdReader(path)
    views = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            origin = batch.column("ViewBlueprint:space_origin").to_pylist()[0][0]
            views[origin] = batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
    assert views.get("fdi") == "TimeSeries", views
    assert views.get("joints") == "TimeSeries"
    names = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            names.add(batch.column("ViewBlueprint:display_name").to_pylist()[0][0])
    # one unit a view: angles apart from speeds, the path error in mm like every figure
    want = {"Joint angles [rad]", "Joint speeds [rad/s]", "Path error [mm]",
            "Tool position [mm]", "Drive saturated (1)"}  # fmt: skip
    assert want <= names, names


def test_a_result_without_the_detector_fields(tmp_path: Path) -> None:
    r = old_result()
    rec = Recording(write_recording(r, tmp_path / "old.rrd"))
    assert rec.rows("/joints/joint1/q") == len(r.t)
    assert not {e for e in rec.entities if e.startswith("/fdi/") or e.endswith("/q_ref")}


def test_fdi_thresholds_left_out_when_not_finite(tmp_path: Path) -> None:
    r = replace(synthetic_result(duration=0.1), thresholds=np.full(3, np.inf))
    rec = Recording(write_recording(r, tmp_path / "inf.rrd"))
    assert rec.rows("/fdi/joint1/residual") == len(r.t)
    assert not {e for e in rec.entities if "/threshold_" in e}


def test_arm_is_decimated(case) -> None:
    r, _, rec = case
    rows = decimated_rows(len(r.t), 10)
    assert rows[-1] == len(r.t) - 1
    for entity in ("/arm/links", "/arm/joints"):
        assert rec.rows(entity) == len(rows), entity
        np.testing.assert_allclose(rec.times(entity), r.t[rows], atol=1e-9)
    for entity in ("/arm/path_desired", "/arm/path_real"):  # the paths grow at those rows
        np.testing.assert_allclose(rec.times(entity), r.t[rows], atol=1e-9)


def test_arm_geometry_ends_at_x(case) -> None:
    r, _, rec = case
    rows = decimated_rows(len(r.t), 10)
    strips = rec.column("/arm/links", "LineStrips3D:strips")
    pts = np.array([s[0] for s in strips])  # (R, n+1, 3): one strip per row
    assert pts.shape == (len(rows), r.n + 1, 3)
    np.testing.assert_allclose(pts[:, 0], 0.0, atol=1e-7)
    np.testing.assert_allclose(pts[:, -1, :2], r.x[rows], atol=1e-5)
    np.testing.assert_allclose(pts[..., 2], 0.0)


def test_chain_points_is_planar_fk() -> None:
    l = np.array([0.5, 0.3])
    q = np.array([[np.pi / 2, -np.pi / 2]])
    np.testing.assert_allclose(
        chain_points(l, q)[0], [[0, 0, 0], [0, 0.5, 0], [0.3, 0.5, 0]], atol=1e-12
    )


def test_faulty_joint_turns_red(written) -> None:
    r, path = written["fault"]
    rec = Recording(path)
    rows = decimated_rows(len(r.t), 10)
    colors = rec.column("/arm/joints", "Points3D:colors")  # one list of n+1 RGBA per row
    assert len(colors) == len(rows)
    faulty = np.array([c[FAULT_JOINT] for c in colors])
    healthy = np.array([c[0] for c in colors])
    after = r.t[rows] >= FAULT_T
    assert after.any() and (~after).any()
    assert len(set(faulty[after])) == 1 and len(set(faulty[~after])) == 1
    assert faulty[after][0] == 0xE62828FF  # red, packed RGBA
    assert faulty[after][0] != faulty[~after][0]
    assert len(set(healthy)) == 1 and healthy[0] == faulty[~after][0]
    # The plain result has no fault: every joint keeps one colour.
    plain = Recording(written["plain"][1]).column("/arm/joints", "Points3D:colors")
    assert len({c[FAULT_JOINT] for c in plain}) == 1


def test_events_one_row_each(case) -> None:
    r, _, rec = case
    assert rec.rows("/events") == len(r.events)
    np.testing.assert_allclose(rec.times("/events"), sorted(e.t for e in r.events), atol=1e-9)
    texts = rec.column("/events", "TextLog:text")
    assert sorted(t[0] for t in texts) == sorted(f"{e.kind}: {e.message}" for e in r.events)


def test_diagnosis_and_reconfiguration_graded_like_detection(written) -> None:
    _, path = written["fault"]
    rec = Recording(path)
    texts = [t[0] for t in rec.column("/events", "TextLog:text")]
    levels = [lev[0] for lev in rec.column("/events", "TextLog:level")]
    by_kind = {text.split(":", 1)[0]: level for text, level in zip(texts, levels, strict=True)}
    assert by_kind["detection"] == "WARN"
    assert by_kind["diagnosis"] == by_kind["reconfiguration"] == by_kind["detection"]
    assert by_kind["fault"] == "ERROR" and by_kind["start"] == "INFO"
    assert EVENT_LEVELS["diagnosis"] == EVENT_LEVELS["reconfiguration"] == "WARN"


def test_decimation_option(tmp_path: Path) -> None:
    r = synthetic_result(duration=0.1)
    path = write_recording(r, tmp_path / "d.rrd", decimate_3d=7)
    rec = Recording(path)
    assert rec.rows("/arm/links") == len(decimated_rows(len(r.t), 7))
    assert rec.rows("/joints/joint1/q") == len(r.t)


def test_two_writers_do_not_interfere(tmp_path: Path) -> None:
    a = write_recording(synthetic_result(n=2), tmp_path / "a.rrd")
    b = write_recording(synthetic_result(n=3), tmp_path / "b.rrd")
    ra, rb = Recording(a), Recording(b)
    assert "/joints/joint3/q" not in ra.entities and "/joints/joint3/q" in rb.entities
    assert ra.rows("/joints/joint1/q") == rb.rows("/joints/joint1/q")


def test_bad_arguments(tmp_path: Path) -> None:
    r = synthetic_result(duration=0.01)
    with pytest.raises(ValueError, match="path"):
        write_recording(r, None)
    with pytest.raises(ValueError, match="decimate"):
        write_recording(r, tmp_path / "x.rrd", decimate_3d=0)
    assert not (tmp_path / "x.rrd").exists()


def test_the_paths_are_the_real_and_the_desired_one(case) -> None:
    """What the viewer shows as the real path is x, as the desired one x_des: swapped or the
    same, a tracking loss would not be seen."""
    r, _, rec = case
    assert np.max(np.abs(r.x - r.x_des)) > 1e-3  # the two differ in this result
    rows = decimated_rows(len(r.t), 10)  # write_recording's default decimation
    for entity, xy in (("/arm/path_real", r.x), ("/arm/path_desired", r.x_des)):
        strips = rec.column(entity, "LineStrips3D:strips")
        assert len(strips) == len(rows)
        np.testing.assert_allclose(rec.times(entity), r.t[rows], atol=1e-9)
        for k, strip in zip(rows, strips, strict=True):  # the path up to its time: growing
            pts = np.array(strip[0])[:, :2]
            # from the start to row k, in order, every point one of the path's rows (at most
            # MAX_PATH_POINTS of them), the whole path at the last row
            np.testing.assert_allclose(pts[[0, -1]], xy[[0, k]], atol=1e-6)
            assert len(pts) <= rerun_writer.MAX_PATH_POINTS + 1 or k == rows[-1]
            dist = np.linalg.norm(pts[:, None, :] - xy[None, : k + 1], axis=2)
            idx = dist.argmin(axis=1)
            assert np.all(dist[np.arange(len(pts)), idx] < 1e-6) and np.all(np.diff(idx) > 0)
        assert len(np.array(strips[-1][0])) == len(xy)


def test_a_spatial_arm_is_drawn_in_3d(tmp_path: Path) -> None:
    """A 7-DOF run: the arm's points are its joint anchors posed by the model (the first at
    the base's joint, fixed; the last the tool, at x in 3D), the paths are 3D."""
    import tomllib

    import mujoco

    import ftcontrol
    from ftcontrol.scenario import merge, parse_scenario
    from ftcontrol.sim import simulate

    root = Path(__file__).parents[1] / "scenarios"
    data = merge(tomllib.loads((root / "panda_nominal.toml").read_text()), {"duration": 0.5})
    r = simulate(parse_scenario(data, str(root / "panda_nominal.toml")))
    rec = Recording(write_recording(r, tmp_path / "panda.rrd", decimate_3d=10))
    rows = decimated_rows(len(r.t), 10)
    pts = np.array([s[0] for s in rec.column("/arm/links", "LineStrips3D:strips")])
    assert pts.shape == (len(rows), r.n + 1, 3)
    np.testing.assert_allclose(pts[:, -1], r.x[rows], atol=1e-5)
    assert np.ptp(pts[:, -1, 2]) > 0.01  # the tool moves in z: not flattened to a plane
    arm = ftcontrol.load_arm("panda_7dof")
    d = mujoco.MjData(arm.model)
    d.qpos[:] = r.q[rows[-1]]
    mujoco.mj_kinematics(arm.model, d)
    np.testing.assert_allclose(pts[-1, :-1], d.xanchor[: r.n], atol=1e-5)
    path = np.array(rec.column("/arm/path_real", "LineStrips3D:strips")[-1][0])
    np.testing.assert_allclose(path, r.x, atol=1e-6)  # the whole path at the last row


# --- the model's own geometry -------------------------------------------------------------------

#: The recording holds float32 (7 significant digits): a point of an arm within 1.5 m, through
#: a quaternion and a translation, is off by up to a few 1e-7 m; 1e-5 m leaves margin while a
#: wrong convention (quaternion order, a capsule's missed offset) is off by centimetres.
F32_M = 1e-5


def _rotate(quat_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by unit quaternions (x, y, z, w), both (..., 4) and (..., 3): independent of
    MuJoCo's convention, so a (w, x, y, z) written as (x, y, z, w) fails."""
    xyz, w = quat_xyzw[..., :3], quat_xyzw[..., 3:]
    t = 2.0 * np.cross(xyz, v)
    return v + w * t + np.cross(xyz, t)


def _body_poses(rec: Recording, body: str) -> tuple[np.ndarray, np.ndarray]:
    """A body's recorded world translation (R, 3) and quaternion (R, 4), in time order."""
    trans = np.array([v[0] for v in rec.column(f"/arm/geometry/{body}", "Transform3D:translation")])
    quat = np.array([v[0] for v in rec.column(f"/arm/geometry/{body}", "Transform3D:quaternion")])
    return trans, quat


def _static(rec: Recording, entity: str) -> dict[str, list]:
    """The one static row of an entity: component name → its list of instances."""
    (chunk,) = rec.static[entity]
    batch = chunk.to_record_batch()
    return {f.name: batch.column(f.name)[0].as_py() for f in batch.schema if ":" in f.name}


@pytest.fixture(scope="module")
def panda(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimResult, Recording]:
    import tomllib

    from ftcontrol.scenario import merge, parse_scenario
    from ftcontrol.sim import simulate

    root = Path(__file__).parents[1] / "scenarios"
    data = merge(tomllib.loads((root / "panda_nominal.toml").read_text()), {"duration": 0.5})
    r = simulate(parse_scenario(data, str(root / "panda_nominal.toml")))
    path = write_recording(r, tmp_path_factory.mktemp("panda") / "panda.rrd")
    return r, Recording(path)


def test_every_geom_of_the_model_file_is_drawn(panda) -> None:
    """One static shape per geom named in the arm's MJCF (read as XML, not compiled), in
    its body's entity, with the shape's own archetype; the scene's floor plane is not."""
    import xml.etree.ElementTree as ET

    _, rec = panda
    tree = ET.parse(Path(__file__).parents[1] / "models/panda_7dof/panda_7dof.xml")
    expected = {}
    for body in tree.iter("body"):
        for geom in body.findall("geom"):
            expected[f"/arm/geometry/{body.get('name')}/{geom.get('name')}"] = geom
    drawn = {e for e in rec.static if e.startswith("/arm/geometry/")}
    assert drawn == set(expected)
    archetype = {"capsule": "Capsules3D", "cylinder": "Cylinders3D", "box": "Boxes3D"}
    for entity, geom in expected.items():
        kind = geom.get("type") or ("capsule" if geom.get("class") == "link" else "cylinder")
        assert any(k.startswith(archetype[kind] + ":") for k in _static(rec, entity)), entity


def test_the_bodies_move_as_the_run_did(panda) -> None:
    """The tool site carried by its body's recorded pose lands on the run's own tool
    position x at every drawn row."""
    import ftcontrol

    r, rec = panda
    m = ftcontrol.load_arm("panda_7dof").model
    site = m.site("end_effector")
    body = m.body(int(site.bodyid[0])).name
    trans, quat = _body_poses(rec, body)
    rows = decimated_rows(len(r.t), 10)
    assert len(trans) == len(rows)
    np.testing.assert_allclose(rec.times(f"/arm/geometry/{body}"), r.t[rows], atol=1e-9)
    local = np.array(site.pos)
    np.testing.assert_allclose(trans + _rotate(quat, local), r.x[rows], atol=F32_M)
    assert np.ptp(trans, axis=0).max() > 0.01  # it moves


def test_each_shape_sits_where_mujoco_puts_its_geom(panda) -> None:
    """Every drawn capsule, cylinder and box, posed by its body's recorded transform: its
    centre is MuJoCo's geom_xpos and its axis MuJoCo's geom z axis, at the last drawn row
    (rerun's capsule starts at its translation, MuJoCo's is centred: a missed offset fails)."""
    import mujoco

    import ftcontrol

    r, rec = panda
    m = ftcontrol.load_arm("panda_7dof").model
    d = mujoco.MjData(m)
    d.qpos[: r.n] = r.q[-1]
    mujoco.mj_kinematics(m, d)
    checked = 0
    for entity in [e for e in rec.static if e.startswith("/arm/geometry/")]:
        body, geom = entity.split("/")[3:]
        g = m.geom(geom)
        comp = _static(rec, entity)
        trans, quat = (a[-1] for a in _body_poses(rec, body))
        if "Capsules3D:translations" in comp:
            (start,), (length,) = comp["Capsules3D:translations"], comp["Capsules3D:lengths"]
            (q_local,) = comp["Capsules3D:quaternions"]
            axis = _rotate(np.array(q_local), np.array([0.0, 0.0, 1.0]))
            centre = np.array(start) + 0.5 * length * axis
        else:
            prefix = "Cylinders3D" if "Cylinders3D:centers" in comp else "Boxes3D"
            (centre,), (q_local,) = comp[f"{prefix}:centers"], comp[f"{prefix}:quaternions"]
            axis = _rotate(np.array(q_local), np.array([0.0, 0.0, 1.0]))
        world = trans + _rotate(quat, np.array(centre))
        np.testing.assert_allclose(world, d.geom_xpos[g.id], atol=F32_M, err_msg=entity)
        np.testing.assert_allclose(
            _rotate(quat, axis), d.geom_xmat[g.id].reshape(3, 3)[:, 2], atol=F32_M
        )
        checked += 1
    assert checked >= 15


def test_a_planar_arm_is_drawn_where_its_model_is(tmp_path: Path) -> None:
    """The SCARA's skeleton is its joint anchors and tool site (at their heights, not in
    z = 0) and its paths are drawn at the tool's height, ending under the drawn tool."""
    import tomllib

    from ftcontrol.scenario import merge, parse_scenario
    from ftcontrol.sim import simulate

    root = Path(__file__).parents[1] / "scenarios"
    data = merge(tomllib.loads((root / "scara_nominal.toml").read_text()), {"duration": 0.3})
    r = simulate(parse_scenario(data, str(root / "scara_nominal.toml")))
    rec = Recording(write_recording(r, tmp_path / "scara.rrd"))
    pts = np.array([s[0] for s in rec.column("/arm/links", "LineStrips3D:strips")])
    z_tool = 0.45 - 3 * 0.06  # models/scara_3dof: link1 at 0.45, each next body 0.06 lower
    np.testing.assert_allclose(pts[:, -1, 2], z_tool, atol=F32_M)
    np.testing.assert_allclose(pts[:, -1, :2], r.x[decimated_rows(len(r.t), 10)], atol=F32_M)
    np.testing.assert_allclose(pts[:, 0], [[0.0, 0.0, 0.45]] * len(pts), atol=F32_M)
    path = np.array(rec.column("/arm/path_real", "LineStrips3D:strips")[-1][0])
    np.testing.assert_allclose(path[:, :2], r.x, atol=F32_M)
    np.testing.assert_allclose(path[:, 2], z_tool, atol=F32_M)
    assert "/arm/geometry/link3/link3" in rec.static


def test_a_mesh_geom_is_drawn_as_its_mesh(tmp_path: Path) -> None:
    """A mesh geom (an asset of the arm's file, off-centre, at a rotated pose) is drawn as a
    Mesh3D whose vertices, posed by the body's recorded transform, are the file's vertices
    placed by the geom's pos and euler angles and the body's MuJoCo pose."""
    import mujoco

    from ftcontrol.scenario import load_scenario
    from ftcontrol.sim import simulate

    src = Path(__file__).parents[1] / "models/planar_2dof"
    xml = (src / "planar_2dof.xml").read_text()
    verts = np.array([[0.1, 0.0, 0.0], [0.3, 0.0, 0.0], [0.1, 0.2, 0.0], [0.1, 0.0, 0.4]])
    xml = xml.replace(
        "<default>",
        '<asset><mesh name="tet" vertex="' + " ".join(map(str, verts.ravel())) + '"/></asset>'
        "\n  <default>",
        1,
    ).replace(
        '<geom class="link" name="link2"',
        '<geom name="cover" type="mesh" mesh="tet" pos="0.05 0.02 0" euler="0 0 1.5707963267948966"'
        ' rgba="0.9 0.1 0.1 1"/>\n          <geom class="link" name="link2"',
    )
    (tmp_path / "arm.xml").write_text(xml)
    scenario = (Path(__file__).parents[1] / "scenarios/planar_2dof_nominal.toml").read_text()
    scenario = scenario.replace('model = "planar_2dof"', f'model = "{tmp_path / "arm.xml"}"')
    scenario = scenario.replace("duration = 3.0", "duration = 0.2")
    (tmp_path / "s.toml").write_text(scenario)
    r = simulate(load_scenario(tmp_path / "s.toml"))
    rec = Recording(write_recording(r, tmp_path / "mesh.rrd"))
    comp = _static(rec, "/arm/geometry/link2/cover")
    local = np.array(comp["Mesh3D:vertex_positions"])
    assert len(local) == 4 and len(comp["Mesh3D:triangle_indices"]) == 4
    assert len(comp["Mesh3D:vertex_normals"]) == 4
    trans, quat = (a[-1] for a in _body_poses(rec, "link2"))
    world = trans + _rotate(np.broadcast_to(quat, (4, 4)), local)
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "arm.xml"))
    d = mujoco.MjData(m)
    d.qpos[:] = r.q[-1]
    mujoco.mj_kinematics(m, d)
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # euler z 90°
    in_body = verts @ rz.T + [0.05, 0.02, 0.0]
    expected = d.xpos[m.body("link2").id] + in_body @ d.xmat[m.body("link2").id].reshape(3, 3).T
    # the same four points (MuJoCo may store them in another order)
    np.testing.assert_allclose(np.sort(world, axis=0), np.sort(expected, axis=0), atol=F32_M)


def test_a_long_run_s_paths_grow_with_its_length_not_its_square(tmp_path: Path) -> None:
    """The growing paths are drawn at most MAX_PATH_FRAMES times with at most MAX_PATH_POINTS
    points (the whole path at the last row): a 30 s result's recording holds a bounded number
    of path points, where one strip per drawn row of the whole path so far held 45 million
    (a 727 MB file)."""
    r = synthetic_result(n=3, duration=30.0)
    path = write_recording(r, tmp_path / "long.rrd")
    rec = Recording(path)
    for entity in ("/arm/path_real", "/arm/path_desired"):
        strips = rec.column(entity, "LineStrips3D:strips")
        assert len(strips) == rerun_writer.MAX_PATH_FRAMES
        total = sum(len(s[0]) for s in strips)
        assert total <= rerun_writer.MAX_PATH_FRAMES * (rerun_writer.MAX_PATH_POINTS + 1) + len(r.t)
        np.testing.assert_allclose(rec.times(entity)[-1], r.t[-1], atol=1e-9)  # ends at the end
    # 21 MB measured (the scalars and the arm grow with the length); a tenth of the old file
    assert path.stat().st_size < 60e6, path.stat().st_size
