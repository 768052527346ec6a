"""Stops that wait instead of giving up (issue 24): where the path leaves the reach of the arm
with its held joints only for a while, the reference holds at the boundary and rejoins the path
where it comes back; a safe stop comes only when nothing of the path ahead is in reach.

The reference's look-ahead is checked against an independent solver (MuJoCo's kinematics with
the benchmark oracle's damped least squares and restarts); the closed loop is checked against
the oracle's needed stop, swept over arms, locked joints and fault times.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from ftcontrol.arm import load_arm
from ftcontrol.benchmark.oracle import ToolReach, stop_needed
from ftcontrol.blocks import reference as R
from ftcontrol.metrics import compute_metrics
from ftcontrol.scenario import load_scenario, parse_scenario, read_scenario_data
from ftcontrol.sim import prepare, simulate

SCENARIOS = Path(__file__).parents[1] / "scenarios"
SPATIAL = ("panda_nominal", "ur5e_nominal", "plain_4dof_nominal")
#: A slow minimum-jerk path across the SCARA's workspace (joint 1 locked early: most of it
#: leaves the reduced annulus for good).
MINIMUM_JERK = {
    "kind": "minimum_jerk",
    "start": [0.0, 0.4, 0.3],
    "goal": [1.6, -0.9, 1.2],
    "duration": 2.5,
    "t0": 0.2,
}


def _locked_look_ahead(name: str, seed: int, trials: int):
    """(state, locked joint, its angle, the arm's angles, ahead) for seeded random locks of a
    bundled arm's nominal run, the look-ahead judged from t = 0."""
    loop = prepare(load_scenario(SCENARIOS / f"{name}.toml"))
    st = loop.diagram.parts["reference"].state[0]
    f0, path = st["f"].copy(), st["path"].copy()
    n = f0.shape[1]
    table = loop.arrays["table"]
    rng = np.random.default_rng(seed)
    for _ in range(trials):
        f = f0.copy()
        j = int(rng.integers(n))
        lo, hi = -3.0, 3.0
        if loop.arm.model.jnt_limited[j]:
            lo, hi = (
                max(loop.arm.model.jnt_range[j, 0], lo),
                min(loop.arm.model.jnt_range[j, 1], hi),
            )
        angle = float(rng.uniform(lo, hi))
        f[R.RF_MASK, j], f[R.RF_LOCKED, j] = 1.0, angle
        q = table[0, :n].copy()
        q[j] = angle
        ahead = np.zeros(R.PATH_SAMPLES, dtype=np.int64)
        R.look_ahead(f, path, ahead, q, 0.0)
        yield loop, f, path, j, q, ahead


def test_look_ahead_marks_the_first_reachable_sample_at_or_after_each() -> None:
    """ahead[k] is k where sample k is in reach, else the next one that is (−1: none), on the
    SCARA with a seeded lock: an identity of the backward pass, and samples before t are −1."""
    for _, f, path, _, q, _ in _locked_look_ahead("scara_nominal", 4, 3):
        ahead = np.zeros(R.PATH_SAMPLES, dtype=np.int64)
        t = float(path[300, 0])
        R.look_ahead(f, path, ahead, q, t)
        k0 = R.path_index(path, t)
        assert k0 == 300 and np.all(ahead[:k0] == -1)
        mine = ahead[k0:] == np.arange(k0, R.PATH_SAMPLES)
        for k in range(k0, R.PATH_SAMPLES):
            later = np.flatnonzero(mine[k - k0 :])
            assert ahead[k] == (k + later[0] if len(later) else -1)


@pytest.mark.parametrize("name", ["scara_nominal", "planar_2dof_nominal"])
def test_the_planar_look_ahead_is_the_reach_of_the_true_arm(name: str) -> None:
    """Against MuJoCo's inverse kinematics of the same arm with the same joint held (seeded
    locks, every 16th sample): a sample the look-ahead calls in reach is reached within 0.1 mm (a
    3R arm with one lock: anywhere in its annulus), or within the reach margin of the circle a
    single free joint sweeps (a 2R arm with one lock); and every sample reached in truth on a
    stretch that stays in reach for REJOIN_MIN_S is called in reach (but for a sample at each
    end of a stretch)."""
    seen = {True: 0, False: 0}
    for loop, f, path, j, q, ahead in _locked_look_ahead(name, 11, 5):
        reach = ToolReach(loop.arm, planar=True)
        ks = np.arange(0, R.PATH_SAMPLES, 16)
        errs = reach.reach_errors(q, [j], path[ks, 1:3], seed=0)
        pred = ahead[ks] == ks
        band = 1e-4 if f.shape[1] == 3 else f[R.RF_MARGIN, 0] + 1e-4
        assert np.all(errs[pred] <= band), (j, errs[pred].max())
        # reached in truth (clearly: 0.1 mm inside the band) on a stretch long enough to
        # rejoin (REJOIN_MIN_S), yet called out of reach: at most a sample at each end of it
        truth = errs <= band - (0.0 if f.shape[1] == 3 else 2e-4)
        for a, b in _stretches(truth):
            if path[ks[b - 1], 0] - path[ks[a], 0] < R.REJOIN_MIN_S:
                truth[a:b] = False
        assert np.count_nonzero(truth & ~pred) <= 2 * len(_stretches(truth)), j
        for p in pred:
            seen[bool(p)] += 1
    assert seen[False] and (seen[True] or name == "planar_2dof_nominal")


@pytest.mark.parametrize("name", SPATIAL)
def test_the_spatial_look_ahead_agrees_with_mujoco_inverse_kinematics(name: str) -> None:
    """Six seeded locks of each spatial arm, every 16th sample: where the look-ahead calls a
    sample in reach, MuJoCo's kinematics with the oracle's solver (restarts included, and the
    look-ahead's own second seed, the planned angles) reaches it within the margin plus 1 mm
    (never optimistic); overall they agree on ≥ 85 % of the
    samples (measured: 98 %, 100 %, 88 %: the look-ahead follows the branch the arm is on,
    the oracle's restarts find others, so it may only be pessimistic)."""
    agree = total = 0
    for loop, f, path, j, q, ahead in _locked_look_ahead(name, 3, 6):
        reach = ToolReach(loop.arm, planar=False)
        ks = np.arange(0, R.PATH_SAMPLES, 16)
        errs = reach.reach_errors(q, [j], path[ks, 1:4], seed=0)
        margin = f[R.RF_MARGIN, 0]
        pred = ahead[ks] == ks
        free = np.array([i for i in range(len(q)) if i != j])
        for i in np.flatnonzero(pred & (errs > margin)):  # the look-ahead's second seed
            start = path[ks[i], R.PATH_COLS :].copy()
            start[j] = q[j]
            errs[i] = min(errs[i], reach._solve(start, free, path[ks[i], 1:4])[1])
        assert np.all(errs[pred] <= margin + 1e-3), (name, j, errs[pred].max())
        agree += int(np.sum(pred == (errs <= margin)))
        total += len(ks)
    assert agree / total >= 0.85, agree / total


def _lock_run(data: dict, joint: int, time: float):
    data = copy.deepcopy(data)
    data["faults"] = [{"joint": joint, "type": "lock", "time": time}]
    data["supervisor"] = {"enabled": True}
    sc = parse_scenario(data, f"lock {joint} at {time}")
    return sc, simulate(sc)


def _stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [a, b) of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _check_waits_and_rejoins(sc, r, arm, t_fault: float) -> str:
    """Every safe stop is needed (the oracle: nothing of the path after it is in reach); a run
    that left the reach and did not stop reports its time off the path, and on every stretch
    the target stays in reach for ≥ 0.4 s, the tool is back on the path (≤ 2 mm RMS from
    0.3 s into the stretch: the rejoin bridge has ended)."""
    m = compute_metrics(r)["faults"]
    k = int(np.searchsorted(r.t, t_fault))
    out = ~r.reachable[k:]
    stop = m["safe_stop"]
    if stop is not None:
        needed = stop_needed(r, stop["started_s"], arm)[0]
        assert needed, f"{sc.name}: a needless stop at {stop['started_s']:.3f} s"
        return "stopped"
    assert m["after"]["off_path_s"] == pytest.approx(np.count_nonzero(out) * r.dt)
    if not out.any():
        return "tracked"
    err = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)[k:]
    bridge, dwell = round(0.3 / r.dt), round(0.4 / r.dt)
    for a, b in _stretches(~out):
        if a > 0 and b - a >= dwell:  # a return into reach (not the stretch before leaving)
            rms = float(np.sqrt(np.mean(err[a + bridge : b] ** 2)))
            assert rms <= 2.0, f"{sc.name}: {rms:.1f} mm after rejoining at {r.t[k + a]:.2f} s"
    return "waited"


def test_a_planar_path_out_of_reach_for_a_while_is_waited_for_and_rejoined() -> None:
    """The SCARA's bundled path and a slow minimum-jerk one, each joint locked at four times
    over the path: no needless stop, the rejoined path tracked within 2 mm; the sweep holds
    runs that waited and runs that stopped rightly (measured: 7 waited, 6 stopped, 11
    tracked throughout)."""
    base = read_scenario_data(SCENARIOS / "scara_nominal.toml")
    slow = copy.deepcopy(base) | {"trajectory": MINIMUM_JERK}
    arm = None
    seen: dict[str, int] = {}
    for data in (base, slow):
        for joint in (1, 2, 3):
            for t in (0.3, 0.7, 1.1, 1.5):
                sc, r = _lock_run(data, joint, t)
                arm = arm or load_arm(sc.model, equip=sc.equip)
                got = _check_waits_and_rejoins(sc, r, arm, t)
                seen[got] = seen.get(got, 0) + 1
    assert seen.get("waited", 0) >= 3 and seen.get("stopped", 0) >= 2, seen


@pytest.mark.parametrize("name", ["panda_nominal", "ur5e_nominal"])
def test_a_spatial_base_lock_waits_for_the_path_to_come_back(name: str) -> None:
    """A lock of the base joint (the path swings round it, out of the locked arm's reach and
    back) at two times: the arm waits at the boundary instead of stopping, reports the time
    off the path, and tracks the path again where it returns (measured: off the path 1.3-2.9
    s, steady RMS over the reachable rows 0.9-1.9 mm)."""
    data = read_scenario_data(SCENARIOS / f"{name}.toml")
    for t in (0.4, 1.2):
        sc, r = _lock_run(data, 1, t)
        arm = load_arm(sc.model, equip=sc.equip)
        got = _check_waits_and_rejoins(sc, r, arm, t)
        assert got in ("waited", "stopped"), got
        if name == "panda_nominal":
            assert got == "waited"


def test_a_path_that_never_comes_back_ends_in_a_safe_stop_soon_after_leaving() -> None:
    """Joint 1 of the SCARA locked at 0.3 s on the slow path: the path leaves the reduced
    annulus for good; the supervisor stops within stop_after (50 ms) plus a look-ahead
    sample (5 ms) of the last instant any of it was in reach, and the oracle agrees the stop
    was needed."""
    base = read_scenario_data(SCENARIOS / "scara_nominal.toml") | {"trajectory": MINIMUM_JERK}
    sc, r = _lock_run(base, 1, 0.3)
    arm = load_arm(sc.model)
    stop = compute_metrics(r)["faults"]["safe_stop"]
    assert stop is not None
    needed, _, held = stop_needed(r, stop["started_s"], arm)
    assert needed and held == [0]
    reach = ToolReach(arm, planar=True)
    k = int(np.searchsorted(r.t, 0.31))
    # the last instant in reach: every 5 ms after the lock (the look-ahead's own spacing: a
    # return shorter than that it cannot see either; every unreachable row costs the IK's
    # restarts, 200 s row by row), then row by row after the last sample in reach
    step = max(1, round(0.005 / r.dt))
    rows = np.arange(k, len(r.t), step)
    coarse = reach.reach_errors(r.q[k], [0], r.x_des[rows], seed=0)
    a = int(rows[np.flatnonzero(coarse <= 1e-4)[-1]])
    fine = np.arange(a, min(a + step, len(r.t)))
    errs = reach.reach_errors(r.q[k], [0], r.x_des[fine], seed=0)  # joint 1 held as above
    last_in = float(r.t[fine[np.flatnonzero(errs <= 1e-4)[-1]]])
    assert last_in < stop["started_s"] <= last_in + 0.05 + 0.006
    # the halt: at rest within the limits, then held by the brakes, not by a drive (measured:
    # at rest 0.2 s after it began, no drive saturated; bounds about 2×)
    assert stop["at_rest_s"] is not None and stop["halt_s"] < 0.45
    assert max(stop["saturated_fraction"]) < 0.02
    a = int(np.searchsorted(r.t, stop["at_rest_s"]))
    settled = np.flatnonzero(np.any(np.abs(r.qd[a:]) >= 1e-3, axis=1))
    assert len(settled) == 0 or settled[-1] * r.dt < 0.1  # the brakes' engagement, then still
    assert np.all(r.tau_cmd[a + round(0.1 / r.dt) :] == 0.0)
