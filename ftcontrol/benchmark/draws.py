"""The fault benchmark's draws: what each seeded run randomises, from ``(seed, index)``.

:func:`draw_scenario` gives run ``index`` of the benchmark of ``seed``. Each run takes one arm
of :data:`BASES`, every arm with the same share (a fifth each): the Panda
(``scenarios/panda_nominal.toml``), the UR5e (``ur5e_nominal.toml``), a plain 4-DOF arm file
equipped at load through its scenario's ``[equip]`` table (``plain_4dof_nominal.toml``,
``models/plain_4dof``), the SCARA (``scara_nominal.toml``) and the 2R arm
(``planar_2dof_nominal.toml``). From that base scenario (its gains, drives and sensors) it
draws

* the fault: none (20 % of the runs), or one of the six types on a random joint at a random
  time in [0.4, 2.0] s, with its parameter (effectiveness 0.1–0.7, a stuck torque of 20–60 %
  of that drive's limit of either sign, a bias of ±0.005–0.03 rad), followed in 15 % of the
  faulty runs of an arm of three joints or more by a lock of another joint 0.3–0.8 s later;
* the trajectory: the base's quintic (40 %), a minimum-jerk move from its start to a random
  goal within its waypoints' spread (30 %), or sinusoids about the waypoints' centre of up to
  0.9 of their spread (30 %), drawn again while it leaves a joint's range or is beyond the
  drives' reach (the scenario module's own checks, :func:`ftcontrol.scenario.joint_range_excursions`
  and :func:`ftcontrol.scenario.drive_reach_excursions`);
* the initial mass estimates: 0.2–3× the nominal (log-uniform);
* the plant: in half the runs an unmodelled payload of up to half the last link's mass (its
  bodies welded to it included) on the arm's ``payload`` body; an arm without one (the plain
  arm) draws none;
* the encoders: in half the runs white noise of up to 2e-5 rad;
* the control period: 0.5, 1 or 2 ms.

The same draws serve every controller and detector scored (paired comparisons).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ftcontrol.errors import ConfigError
from ftcontrol.scenario import FAULT_TYPES, new_spelling, read_scenario_data

if TYPE_CHECKING:
    from ftcontrol.arm import Arm

#: Default number of runs.
DEFAULT_RUNS = 240
#: Fault-free share of the runs.
FAULT_FREE = 0.2
#: The post-fault steady RMS goal [mm] (wherever the path stays reachable).
RMS_GOAL_MM = 2.0


def scenarios_dir() -> Path:
    """The bundled scenarios: ``scenarios/`` of a checkout, or the copy in a wheel."""
    here = Path(__file__).resolve().parents[1]  # the ftcontrol package, not this subpackage
    for candidate in (here.parent / "scenarios", here / "_scenarios"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"no scenarios folder beside {here}")


#: The benchmark's arms: a short label → (its base scenario in :func:`scenarios_dir`, its share
#: of the runs). The single table of the arms; the shares sum to 1 (:func:`pick_arm`). A run's
#: first draw u ∈ [0, 1) picks the arm whose interval of consecutive shares holds it, in this
#: order: the SCARA's [0.6, 0.8) and the 2R arm's [0.8, 1) lie where they were when those two
#: were the only arms (SCARA [0, 0.8), 2R [0.8, 1)), so their runs are the old benchmark's
#: runs of the same (seed, index), drawn the same.
BASES: dict[str, tuple[str, float]] = {
    "panda_7dof": ("panda_nominal.toml", 0.2),
    "ur5e_6dof": ("ur5e_nominal.toml", 0.2),
    "plain_4dof": ("plain_4dof_nominal.toml", 0.2),
    "scara_3dof": ("scara_nominal.toml", 0.2),
    "planar_2dof": ("planar_2dof_nominal.toml", 0.2),
}


def pick_arm(u: float, bases: Mapping[str, tuple[str, float]] = BASES) -> str:
    """The label of the arm a run draws from its first uniform draw ``u`` ∈ [0, 1).

    Raises:
        ConfigError: ``bases`` is empty, has a share that is not positive, or its shares do
            not sum to 1.
    """
    weights = [w for _, w in bases.values()]
    if not weights or any(not w > 0 for w in weights) or not math.isclose(sum(weights), 1.0):
        raise ConfigError(
            f"benchmark BASES: the arms' shares must be positive and sum to 1, got "
            f"{dict(zip(bases, weights, strict=True))}"
        )
    edge = 0.0
    for label, w in zip(bases, weights, strict=True):
        edge += w
        if u < edge:
            return label
    return label  # u within rounding of 1: the last arm


@dataclass(frozen=True)
class ArmFacts:
    """What the draws of one arm are relative to.

    Attributes:
        arm: The loaded (equipped) arm.
        limit: Each joint's drive torque limit [N·m], (n,).
        payload: The ``payload`` body's nominal mass [kg]; None: the arm has no such body.
        last_mass: The last link's mass [kg] (bodies welded to it included).
    """

    arm: Arm
    limit: np.ndarray
    payload: float | None
    last_mass: float

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.arm.n


def arm_facts(model: str, equip: Mapping[str, Any] | None = None) -> ArmFacts:
    """The :class:`ArmFacts` of ``model`` (a bundled name or a file), equipped with ``equip``
    (a scenario's ``[equip]`` table) when given."""
    from ftcontrol.arm import load_arm
    from ftcontrol.drives import DriveParams

    arm = load_arm(model, equip=equip)
    try:
        payload: float | None = float(arm.model.body("payload").mass[0])
    except KeyError:
        payload = None
    return ArmFacts(
        arm,
        DriveParams.from_model(arm).joint_torque_limit,
        payload,
        float(arm.chain.mass[-1]),
    )


def _trajectory(rng: np.random.Generator, base: Mapping[str, Any], n: int, T: float) -> dict:
    """The run's trajectory table, drawn around the base's quintic (its start and spread).

    A goal lies within the waypoints' box (per joint, their least to their largest angle), and
    so does a minimum-jerk move to it (monotone per joint) and the sinusoids (centre ± at most
    0.9 of the half-spread): within the joints' ranges wherever the base's waypoints are.
    """
    way = np.asarray(base["waypoints"], dtype=float)
    start, lo, hi = way[0], way.min(axis=0), way.max(axis=0)
    centre, spread = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = rng.uniform()
    if u < 0.4:
        return dict(base)
    if u < 0.7:
        goal = centre + spread * rng.uniform(-1.0, 1.0, n)
        return {
            "kind": "minimum_jerk",
            "start": start.tolist(),
            "goal": goal.tolist(),
            "duration": float(rng.uniform(1.0, 2.5)),
        }
    freq = float(rng.uniform(0.2, 0.8))
    amp = spread * rng.uniform(0.3, 0.9, n)
    return {
        "kind": "sinusoids",
        "center": centre.tolist(),
        "amplitudes": [amp.tolist()],
        "frequencies": [freq],
        "phases": [rng.uniform(0.0, 2.0 * math.pi, n).tolist()],
        "ramp": 0.5,
        "length": T,
    }


#: The finest control period a benchmark run draws [s]: a trajectory within the drives and the
#: joints' ranges at its instants is within them at every coarser period's (a subset of them).
FINEST_PERIOD = 0.0005
#: Draws of a run's trajectory before giving up on one within the ranges and the drives' reach.
MAX_TRAJECTORY_DRAWS = 50


def _reachable_trajectory(
    rng: np.random.Generator, base: Mapping[str, Any], arm: Arm, T: float
) -> dict:
    """:func:`_trajectory`, drawn again while it leaves a limited joint's range or is beyond
    the drives' reach: the checks a scenario file gets
    (:func:`ftcontrol.scenario.joint_range_excursions`,
    :func:`ftcontrol.scenario.drive_reach_excursions`), so that every run is one the scenario
    check accepts.

    Args:
        rng: The run's generator.
        base: The base scenario's ``[trajectory]`` table (a quintic).
        arm: The arm (equipped).
        T: The run's duration [s].

    Raises:
        ConfigError: No draw within both in :data:`MAX_TRAJECTORY_DRAWS`.
    """
    from ftcontrol.scenario import _Table, drive_reach_excursions, joint_range_excursions
    from ftcontrol.scenario import _trajectory as trajectory_config

    for _ in range(MAX_TRAJECTORY_DRAWS):
        table = _trajectory(rng, base, arm.n, T)
        cfg = trajectory_config(_Table(copy.deepcopy(table), "trajectory"), arm.n)
        # the range check first: a fraction of the cost of the drives' inverse dynamics
        if joint_range_excursions(arm, cfg, T, FINEST_PERIOD):
            continue
        if not drive_reach_excursions(arm, cfg, T, FINEST_PERIOD):
            return table
    raise ConfigError(
        f"benchmark: no trajectory within the joints' ranges and the drives of {arm.name} in "
        f"{MAX_TRAJECTORY_DRAWS} draws"
    )


#: Halvings of a drawn payload's extra mass tried before the run goes without it.
PAYLOAD_HALVINGS = 4


def _payload_within_reach(
    facts: ArmFacts, trajectory: Mapping[str, Any], T: float, extra: float
) -> float | None:
    """The payload mass [kg] of a run: the MJCF's plus ``extra`` [kg], halved while the
    trajectory with it is beyond the drives' reach (the plant's truth: an unmodelled payload
    still loads the drives), up to :data:`PAYLOAD_HALVINGS` times; None: none fits, the run
    keeps the MJCF's. No draw is taken, so the draws after it keep their place."""
    import dataclasses

    from ftcontrol.arm import set_payload
    from ftcontrol.scenario import _Table, drive_reach_excursions
    from ftcontrol.scenario import _trajectory as trajectory_config

    cfg = trajectory_config(_Table(copy.deepcopy(dict(trajectory)), "trajectory"), facts.n)
    for _ in range(PAYLOAD_HALVINGS + 1):
        mass = round(float(facts.payload) + extra, 3)
        model = facts.arm.model.__copy__()
        set_payload(model, mass)
        if not drive_reach_excursions(dataclasses.replace(facts.arm, model=model), cfg, T,
                                      FINEST_PERIOD):  # fmt: skip
            return mass
        extra *= 0.5
    return None


def _fault(rng: np.random.Generator, kind: str, joint: int, time: float, limit: float) -> dict:
    """One ``[[faults]]`` table: ``joint`` counted from 1, at ``time`` [s]; a stuck torque of
    20–60 % of the drive's ``limit`` [N·m]."""
    f: dict[str, Any] = {"joint": joint, "type": kind, "time": round(time, 3)}
    if kind == "loss_of_effectiveness":
        f["effectiveness"] = round(float(rng.uniform(0.1, 0.7)), 3)
    elif kind == "stuck":
        f["torque"] = round(float(rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.6) * limit), 2)
    elif kind == "encoder_bias":
        f["bias"] = round(float(rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.03)), 4)
    return f


def arm_bases(arms: Sequence[str] | None = None) -> dict[str, tuple[str, float]]:
    """:data:`BASES`, or only the ``arms`` named (labels of :data:`BASES`), their shares
    rescaled to sum to 1.

    Raises:
        ConfigError: An arm that is not in :data:`BASES` (the valid ones listed), a repeated
            one, or none.
    """
    if arms is None:
        return dict(BASES)
    arms = list(arms)
    bad = [a for a in arms if a not in BASES]
    if bad or not arms or len(set(arms)) != len(arms):
        why = f"{bad[0]!r} is not one" if bad else "give each once, at least one"
        raise ConfigError(f"--arms {','.join(arms)}: {why}; the arms are {', '.join(BASES)}")
    total = sum(BASES[a][1] for a in arms)
    return {a: (BASES[a][0], BASES[a][1] / total) for a in BASES if a in arms}


def draw_scenario(
    seed: int, index: int, arms: Sequence[str] | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run ``index`` of the benchmark of ``seed``: its scenario data and what was drawn;
    ``arms``: draw only those arms (:func:`arm_bases`; None: every arm of :data:`BASES`).

    Returns:
        The scenario data (for :func:`ftcontrol.scenario.parse_scenario`), and the drawn
        values: ``arm`` (the label of :data:`BASES`), ``model`` (the arm's name: a bundled
        model, or the plain file's stem), ``trajectory`` (its kind), ``mass_factor``,
        ``payload_kg`` (None: the MJCF's), ``noise_std`` [rad], ``control_period`` [s],
        ``fault_types``, ``fault_free``.
    """
    rng = np.random.default_rng([seed, index])
    label = pick_arm(float(rng.uniform()), arm_bases(arms))
    base = read_scenario_data(scenarios_dir() / BASES[label][0])
    data = copy.deepcopy(base)
    facts = arm_facts(data["model"], data.get("equip"))
    n = facts.n
    data["name"] = f"bench_{index:04d}"
    T = float(data["duration"])
    data["trajectory"] = _reachable_trajectory(rng, base["trajectory"], facts.arm, T)
    mass_factor = float(math.exp(rng.uniform(math.log(0.2), math.log(3.0))))
    ctl = data.setdefault("controller", {})
    ctl.pop("initial_masses", None)
    ctl["mass_factor"] = round(mass_factor, 3)
    payload = None
    # the coin is drawn for every arm, so that the draws after it keep their place in the stream
    if rng.uniform() < 0.5 and facts.payload is not None:
        extra = float(rng.uniform(0.0, 0.5)) * facts.last_mass
        payload = _payload_within_reach(facts, data["trajectory"], T, extra)
        if payload is not None:
            data.setdefault("plant", {})["payload_mass"] = payload
    noise = round(float(rng.uniform(0.0, 2e-5)), 7) if rng.uniform() < 0.5 else 0.0
    data.setdefault("sensors", {})["noise_std"] = noise
    tc = float(rng.choice([0.0005, 0.001, 0.002]))
    data["simulation"] = {"timestep": min(0.001, tc), "control_period": tc}
    faults = []
    if rng.uniform() >= FAULT_FREE:
        kind = str(rng.choice(FAULT_TYPES))
        joint = int(rng.integers(1, n + 1))
        t1 = float(rng.uniform(0.4, 2.0))
        faults.append(_fault(rng, kind, joint, t1, float(facts.limit[joint - 1])))
        if n >= 3 and rng.uniform() < 0.15:
            other = [j for j in range(1, n + 1) if j != joint]
            t2 = t1 + float(rng.uniform(0.3, 0.8))
            if t2 < T - 0.3:
                faults.append(_fault(rng, "lock", int(rng.choice(other)), t2, 0.0))
    data["faults"] = faults
    data = new_spelling(data)  # a base in the old [reconfiguration] spelling
    data.setdefault("supervisor", {})["enabled"] = True
    drawn = {
        "arm": label,
        "model": facts.arm.name,
        "trajectory": data["trajectory"]["kind"],
        "mass_factor": round(mass_factor, 3),
        "payload_kg": payload,
        "noise_std": noise,
        "control_period": tc,
        "fault_types": [f["type"] for f in faults],
        "fault_free": not faults,
    }
    return data, drawn
