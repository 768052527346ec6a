"""Dynamics of any serial chain (``ftcontrol.dynamics.serial``) against MuJoCo, Pinocchio,
finite differences and identities, on seeded random spatial chains and the bundled arms.

Random chains (:func:`random_chain_xml`) hold what real arms have and the planar ones do not:
hinge axes in every direction, slide joints, joint anchors off the body origin, nonzero joint
``ref`` (qpos0), welded child bodies with their own inertia, full (non-diagonal) inertias,
gravity in any direction. Tolerance 1e-12 relative: three implementations of the same exact
equations agree to round-off (measured ≤ 2e-14); a wrong term (a missing ω × Iω, a transposed
rotation, the wrong anchor) is off by 1e-3 or more.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import ftcontrol
from ftcontrol.dynamics.mjdyn import MujocoDynamics
from ftcontrol.dynamics.pinocchio import PinocchioDynamics
from ftcontrol.dynamics.serial import SerialDynamics, serial_chain
from ftcontrol.errors import ModelStructureError
from ftcontrol.verify import _fd

RTOL = 1e-12
SEEDS = range(12)


def random_chain_xml(seed: int, n: int | None = None, slides: bool = True) -> str:
    """A seeded random serial chain of ``n`` (2…7) joints on a tilted base, with gravity."""
    rng = np.random.default_rng(seed)
    n = n or int(rng.integers(2, 8))

    def vec(scale: float) -> str:
        return " ".join(f"{x:.17g}" for x in rng.normal(size=3) * scale)

    def quat() -> str:
        q = rng.normal(size=4)
        return " ".join(f"{x:.17g}" for x in q / np.linalg.norm(q))

    def inertia() -> str:
        s = rng.uniform(0.001, 0.02, 3)  # second moments of a mass distribution: physical
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        i = rot @ np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]]) @ rot.T
        return " ".join(f"{x:.17g}" for x in (i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))

    xml = [
        f'<mujoco model="chain{seed}"><compiler angle="radian"/>'
        f'<option gravity="{vec(5.0)}"/><worldbody>',
        f'<body name="base" pos="{vec(0.2)}" quat="{quat()}">',
    ]
    for j in range(n):
        kind = "slide" if slides and rng.random() < 0.25 else "hinge"
        xml.append(f'<body name="link{j}" pos="{vec(0.3)}" quat="{quat()}">')
        xml.append(
            f'<joint name="joint{j}" type="{kind}" axis="{vec(1.0)}" pos="{vec(0.1)}" '
            f'ref="{rng.uniform(-0.5, 0.5):.17g}" armature="{rng.uniform(0, 0.1):.17g}"/>'
        )
        mass = rng.uniform(0.2, 5)
        xml.append(f'<inertial pos="{vec(0.1)}" mass="{mass:.17g}" fullinertia="{inertia()}"/>')
        if rng.random() < 0.4:  # a welded body: its inertia belongs to this link
            mass = rng.uniform(0.1, 1)
            xml.append(
                f'<body name="welded{j}" pos="{vec(0.2)}" quat="{quat()}"><inertial '
                f'pos="{vec(0.05)}" mass="{mass:.17g}" fullinertia="{inertia()}"/></body>'
            )
    xml.append('<site name="end_effector"/>' + "</body>" * (n + 1) + "</worldbody></mujoco>")
    return "".join(xml)


def _chains() -> list[tuple[str, mujoco.MjModel]]:
    out = [(f"random{s}", mujoco.MjModel.from_xml_string(random_chain_xml(s))) for s in SEEDS]
    out += [(name, ftcontrol.load_arm(name).model) for name in ftcontrol.available_models()]
    return out


CHAINS = _chains()


@pytest.fixture(scope="module", params=CHAINS, ids=[c[0] for c in CHAINS])
def chain(request: pytest.FixtureRequest):
    name, model = request.param
    return (
        model,
        SerialDynamics.from_model(model, name),
        MujocoDynamics(model),
        PinocchioDynamics.from_mujoco(model),
    )


def _states(model: mujoco.MjModel, count: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = model.nv
    for _ in range(count):
        yield (
            model.qpos0 + rng.uniform(-2.0, 2.0, n),
            rng.uniform(-3.0, 3.0, n),
            rng.uniform(-3.0, 3.0, n),
            rng.uniform(-10.0, 10.0, n),
        )


def _close(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * max(1.0, float(np.abs(b).max())))


def test_mass_matrix_and_bias_match_mujoco(chain) -> None:
    model, sd, mj, _ = chain
    for q, v, _, _ in _states(model):
        _close(sd.mass_matrix(q), mj.mass_matrix(q))
        _close(sd.coriolis_matrix(q, v) @ v + sd.gravity(q), mj.bias(q, v))


def test_christoffel_c_gravity_and_both_regressors_match_pinocchio(chain) -> None:
    """Pinocchio built from MuJoCo's compiled fields: its computeCoriolisMatrix is the
    Christoffel C; its regressors (the paper's recipe, the standard one polarized)."""
    model, sd, _, pd = chain
    for q, v, Q, Qd in _states(model):
        _close(sd.coriolis_matrix(q, v), pd.coriolis_matrix(q, v))
        _close(sd.gravity(q), pd.gravity(q))
        _close(sd.regressor_mass(q, v, Q, Qd), pd.mass_regressor(q, v, Q, Qd))
        _close(sd.regressor_mass(q, v, Q, Qd), pd.mass_regressor_from_standard(q, v, Q, Qd))
        # standard parameters: Y π + armature Q̇ is the Slotine–Li torque, Pinocchio's RNEA at Q = v
        tau = sd.regressor_standard(q, v, v, Qd) @ sd.chain.P.ravel() + sd.chain.armature * Qd
        _close(tau, pd.inverse_dynamics(q, v, Qd))
        _close(
            sd.slotine_li(q, v, Q, Qd),
            pd.mass_matrix(q) @ Qd + pd.coriolis_matrix(q, v) @ Q + pd.gravity(q),
        )


def test_the_link_masses_are_mujocos_bodies_merged(chain) -> None:
    model, sd, _, _ = chain
    assert sd.chain.mass.sum() == pytest.approx(float(model.body_subtreemass[1]), rel=1e-14)


def test_mdot_minus_2c_is_skew_and_g_is_the_potentials_gradient(chain) -> None:
    """Ṁ from finite differences of MuJoCo's M; G = ∂U/∂q with U MuJoCo's potential energy."""
    model, sd, mj, _ = chain
    m2 = model.__copy__()
    m2.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d2 = mujoco.MjData(m2)

    def potential(q: np.ndarray) -> float:
        d2.qpos[:] = q
        mujoco.mj_kinematics(m2, d2)
        mujoco.mj_comPos(m2, d2)
        mujoco.mj_energyPos(m2, d2)
        return float(d2.energy[0])

    n = model.nv
    for q, v, _, _ in _states(model, 6):
        mdot = _fd(lambda h, q=q, v=v: mj.mass_matrix(q + h * v))
        nmat = mdot - 2.0 * sd.coriolis_matrix(q, v)
        np.testing.assert_allclose(nmat + nmat.T, 0.0, atol=1e-8 * max(1.0, np.abs(mdot).max()))
        grad = np.array(
            [
                _fd(lambda h, q=q, k=k: np.array([potential(q + h * np.eye(n)[k])]))[0]
                for k in range(n)
            ]
        )
        np.testing.assert_allclose(sd.gravity(q), grad, atol=1e-8 * max(1.0, np.abs(grad).max()))


def test_the_mass_regressor_is_linear_in_the_masses(chain) -> None:
    """Scale each link's mass and inertia (its welded bodies with it, c held): the regressor
    does not change, and Y m' is the scaled arm's torque (its chain read from its own
    compiled model)."""
    model, sd, _, _ = chain
    per_link = np.random.default_rng(7).uniform(0.5, 2.0, model.njnt)
    factor = np.ones(model.nbody)
    for b in range(1, model.nbody):
        a = b
        while a != 0 and model.body_jntnum[a] == 0:
            a = int(model.body_parentid[a])
        if a != 0:
            factor[b] = per_link[int(model.body_jntadr[a])]
    scaled = model.__copy__()
    scaled.body_mass[:] = model.body_mass * factor
    scaled.body_inertia[:] = model.body_inertia * factor[:, None]
    other = SerialDynamics.from_model(scaled)
    np.testing.assert_allclose(other.chain.mass, sd.chain.mass * per_link, rtol=1e-14)
    for q, v, Q, Qd in _states(model, 6):
        y = sd.regressor_mass(q, v, Q, Qd)
        _close(y, other.regressor_mass(q, v, Q, Qd))
        _close(y @ other.chain.mass, other.slotine_li(q, v, Q, Qd) - other.chain.armature * Qd)


_MASS = '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (f'<body><freejoint name="float"/>{_MASS}</body>', "joint float is free"),
        (f'<body><joint name="ball" type="ball"/>{_MASS}</body>', "joint ball is ball"),
        (
            f'<body name="a"><joint name="j0" axis="0 0 1"/>{_MASS}'
            f'<body name="f1"><joint name="j1" axis="1 0 0"/>{_MASS}</body>'
            f'<body name="f2"><joint name="j2" axis="1 0 0"/>{_MASS}</body></body>',
            "joint j2 .*hangs from link j0",
        ),
    ],
)
def test_what_is_not_a_serial_chain_is_refused_by_name(body: str, match: str) -> None:
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{body}</worldbody></mujoco>")
    with pytest.raises(ModelStructureError, match=match):
        serial_chain(model, "x.xml")


def test_tool_position_jacobian_and_its_rate(chain) -> None:
    """x and J of the ``end_effector`` site against MuJoCo (site_xpos, mj_jacSite); J̇ q̇
    against a finite difference of J q̇ along q̇."""
    model, sd, _, _ = chain
    data = mujoco.MjData(model)
    site = model.site("end_effector").id
    for q, v, _, _ in _states(model, 6):
        x, J, jdqd = sd.tool(q, v)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jac, None, site)
        np.testing.assert_allclose(x, data.site_xpos[site], rtol=0, atol=1e-13)
        np.testing.assert_allclose(J, jac, rtol=0, atol=1e-13)
        rate = _fd(lambda h, q=q, v=v: sd.tool(q + h * v, v)[1] @ v)
        np.testing.assert_allclose(jdqd, rate, rtol=0, atol=1e-9 * max(1.0, np.abs(rate).max()))


def test_the_observers_momentum_and_coriolis_transpose_terms(chain) -> None:
    """p = M q̇ and Cᵀ q̇ (the O(n) kinetic-energy gradient) against MuJoCo's M and
    Pinocchio's Christoffel C, G against MuJoCo's bias at rest, and Cᵀq̇ against a finite
    difference of T = ½ q̇ᵀ M q̇."""
    model, sd, mj, pd = chain
    data = mujoco.MjData(model)
    for q, v, _, _ in _states(model):
        p, ctq, g = sd.momentum(q, v)
        _close(p, mj.mass_matrix(q) @ v)
        _close(ctq, pd.coriolis_matrix(q, v).T @ v)
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(model, data)
        _close(g, data.qfrc_bias)  # at rest the bias is gravity alone
        grad = _fd(
            lambda h, q=q, v=v: np.array(
                [0.5 * v @ mj.mass_matrix(q + h * e) @ v for e in np.eye(model.nv)]
            )
        )
        np.testing.assert_allclose(ctq, grad, rtol=0, atol=1e-8 * max(1.0, np.abs(grad).max()))


def test_the_observer_terms_of_several_parameter_sets_in_one_sweep(chain) -> None:
    """observer_terms_at (the detector's per-tick call) for three sets at once — the chain,
    the chain with its masses scaled, and an inactive set of garbage — against one set at a
    time through SerialDynamics.momentum; the inactive rows are left as they were."""
    from ftcontrol.dynamics import serial as sr

    model, sd, _, _ = chain
    c = sd.chain
    n = c.n
    scaled = dataclasses.replace(c, P=c.P * np.linspace(0.5, 2.0, n)[:, None])
    Ps = np.stack([c.P, scaled.P, np.full_like(c.P, np.nan)])
    arm = np.stack([c.armature, np.zeros(n), np.zeros(n)])
    for q, v, _, _ in _states(model, 4):
        Rs, rs = np.empty((n, 3, 3)), np.empty((n, 3))
        sr._kinematics(c.K, q, Rs, rs)
        out = np.full((3, 3, n), -7.0)
        sr.observer_terms_at(
            c.K, Rs, rs, Ps, arm, c.gravity, v, np.array([1.0, 1.0, 0.0]), out[0], out[1],
            out[2], np.empty((n, 9)), np.empty((3, 10)),
        )  # fmt: skip
        alone = [sd.momentum(q, v), SerialDynamics(dataclasses.replace(scaled,
                 armature=np.zeros(n))).momentum(q, v)]  # fmt: skip
        for s in range(2):
            for t in range(3):
                _close(out[t, s], alone[s][t])
        assert np.all(out[:, 2] == -7.0)


def test_verify_refuses_a_scene_with_a_free_body_by_name(tmp_path) -> None:
    path = tmp_path / "scene.xml"
    path.write_text(
        f'<mujoco><worldbody><body name="a"><joint name="j0" axis="0 0 1"/>{_MASS}</body>'
        f'<body name="box" pos="1 0 0"><freejoint name="box_free"/>{_MASS}</body>'
        "</worldbody></mujoco>"
    )
    with pytest.raises(ModelStructureError, match="joint box_free is free"):
        ftcontrol.verify([str(path)], n_states=3)


def test_verify_runs_without_a_tool_site(tmp_path) -> None:
    """The checks that need no end_effector site still run; those that do are skipped."""
    import re

    src = (ftcontrol.models_dir() / "panda_7dof" / "panda_7dof.xml").read_text()
    path = tmp_path / "arm.xml"
    path.write_text(re.sub(r'<site name="end_effector"[^>]*/>', "", src))
    results = ftcontrol.verify([str(path)], n_states=5).checks
    ran = {r.name: r for r in results if r.skipped is None}
    assert "M: serial vs MuJoCo" in ran and all(r.passed for r in ran.values())
    # the names a skip reports are the names the checks run under
    from ftcontrol.verify import _SERIAL_CHECKS

    assert set(_SERIAL_CHECKS) <= {r.name for r in results}
    assert [r.skipped for r in results if r.name == "tool x, J: serial vs MuJoCo"] == [
        "no end_effector site"
    ]


def test_pinocchios_parser_is_flagged_where_it_reads_another_inertia(tmp_path) -> None:
    """A geom mass set through a default class: Pinocchio's MJCF parser does not read it the
    way MuJoCo's compiler does; from_mjcf warns, from_mujoco agrees with MuJoCo."""
    path = tmp_path / "arm.xml"
    path.write_text(
        '<mujoco><default><geom mass="3"/></default><worldbody>'
        '<body name="a"><joint name="j0" axis="0 1 0"/>'
        '<geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03"/>'
        '<body name="b" pos="0.4 0 0"><joint name="j1" axis="0 1 0"/>'
        '<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/></body></body>'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_path(str(path))
    with pytest.warns(UserWarning, match="read different inertias"):
        PinocchioDynamics.from_mjcf(path)
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(
        PinocchioDynamics.from_mujoco(model).mass_matrix(q),
        MujocoDynamics(model).mass_matrix(q),
        atol=1e-13,
    )


def test_an_included_files_own_defaults_are_merged_for_pinocchio(tmp_path) -> None:
    """Menagerie style: the arm in an included file with its own <default> section (joint
    damping and armature through a class); Pinocchio's parser reads only the first section, so
    the sections are merged before it parses, and its M then agrees with MuJoCo's."""
    (tmp_path / "arm.xml").write_text(
        '<mujoco><default><default class="arm"><joint armature="0.2" axis="0 1 0"/>'
        "</default></default><worldbody>"
        '<body name="a"><joint name="j0" class="arm"/>'
        '<inertial pos="0.2 0 0" mass="2" diaginertia="0.01 0.02 0.03"/>'
        '<body name="b" pos="0.4 0 0"><joint name="j1" class="arm"/>'
        '<inertial pos="0.15 0 0.01" mass="1" diaginertia="0.01 0.01 0.01"/></body></body>'
        "</worldbody></mujoco>"
    )
    scene = tmp_path / "scene.xml"
    scene.write_text(
        '<mujoco><default><geom rgba="1 0 0 1"/></default><include file="arm.xml"/>'
        '<worldbody><light pos="0 0 3"/></worldbody></mujoco>'
    )
    model = mujoco.MjModel.from_xml_path(str(scene))
    pd = PinocchioDynamics.from_mjcf(scene)
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(pd.mass_matrix(q), MujocoDynamics(model).mass_matrix(q), atol=1e-13)
    assert model.dof_armature[0] == 0.2  # the class applied: the check is not trivially true


@pytest.mark.parametrize(
    "text",
    [
        "<mujoco><worldbody><body><joint type='hinge'/></worldbody></mujoco>",  # not XML
        "<mujoco><worldbody><body><joint class='nosuch'/><geom size='0.1'/></body>"
        "</worldbody></mujoco>",  # Pinocchio's parser raises unordered_map::at
    ],
    ids=["malformed", "parser"],
)
def test_pinocchios_parser_failure_names_the_file(tmp_path, text: str) -> None:
    path = tmp_path / "bad.xml"
    path.write_text(text)
    with pytest.raises(ftcontrol.ReferenceModelError, match=r"bad\.xml"):
        PinocchioDynamics.from_mjcf(path)


def test_the_tool_pose_its_jacobian_and_rates(chain) -> None:
    """The last link's orientation against MuJoCo's xmat, the angular rows of J against
    mj_jacBody, and J̇ q̇ (all 6 rows) against a finite difference of J q̇."""
    model, sd, _, _ = chain
    if not sd.chain.has_tool:
        pytest.skip("no end_effector site")
    data = mujoco.MjData(model)
    body = model.body(sd.chain.body_names[-1]).id
    for q, v, _, _ in _states(model, 6):
        _, R, J, a = sd.pose(q, v)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        jr = np.zeros((3, model.nv))
        mujoco.mj_jacBody(model, data, None, jr, body)
        np.testing.assert_allclose(R, data.xmat[body].reshape(3, 3), atol=1e-13)
        np.testing.assert_allclose(J[3:], jr, atol=1e-13)
        np.testing.assert_allclose(J[:3], sd.tool(q)[1], atol=1e-15)
        rate = _fd(lambda h, q=q, v=v: sd.pose(q + h * v, v)[2] @ v)
        np.testing.assert_allclose(a, rate, rtol=0, atol=1e-9 * max(1.0, np.abs(rate).max()))


def test_the_verify_table_stays_aligned_with_combining_marks() -> None:
    """Names like "C q̇ + G" carry a combining dot: padded by len() the columns shifted."""
    from ftcontrol.verify import display_width

    report = ftcontrol.verify(["panda_7dof"], n_states=3)
    lines = report.to_table().splitlines()
    table = lines[: lines.index("")]
    assert any("q̇" in line for line in table)
    assert len({display_width(line) for line in table}) == 1
    assert len({len(line) for line in table}) > 1  # the marks are there: len() differs
    assert display_width("q̇") == 1 and display_width("M") == 1
