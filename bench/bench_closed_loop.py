"""Cost of one closed-loop step against a bare ``mj_step`` of the same model, in one process.

    .venv/bin/python bench/bench_closed_loop.py [SCENARIO] [--repeats N]

What is timed, per physics step (median of the repeats):

* ``bare rollout`` — the same model copy, from the same start, replaying the run's own motor
  commands with ``mujoco.rollout`` (native loop, no Python per step): the cost of the physics
  alone along the same motion (friction and limits active the same way).
* ``bare mj_step(nstep)`` — the same model stepped natively with its commands held at zero.
* ``closed loop`` — :func:`ftcontrol.sim.run` (each repeat right after a bare rollout, the
  ratio also given as the median of the paired repeats' ratios, robust to a drift of the
  machine's speed; and with the detector switched off): the diagram of blocks (encoders, speed
  estimate, reference, controller, detector, supervisor, drive command, logging) installed as
  MuJoCo's control callback: native (a compiled ``cfunc``) when every block is Numba-compiled.
* ``blocks alone`` — the same compiled diagram step called from a compiled loop, without
  MuJoCo: the blocks' own cost per step; with the detector off, and the controller alone.

``--against REV`` also times the code of another commit (before a change) in the same run: the
two scripts run alternately in subprocesses (``--rounds`` pairs, each of ``--repeats``), the
older from a temporary ``git worktree`` of REV (removed afterwards), and it prints each cost
before and after with the median of the paired rounds' ratios, and the machine's load.

Where the bare replay cannot reproduce the run (a fault changes the plant: a lock's active
equality constraint, which only the closed loop pays for), it says so instead of a ratio.

It prints each cost, the ratios to the bare rollout, and the real-time factor of the scenario.
This is a benchmark, not a test: nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout
from numba import njit

from ftcontrol import sim
from ftcontrol.blocks import diagram as dg
from ftcontrol.scenario import load_scenario, parse_scenario, read_scenario_data
from ftcontrol.sim import prepare

ROOT = Path(__file__).resolve().parents[1]


def _median(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


@dataclass(frozen=True)
class ClosedLoopTiming:
    """What :func:`measure` timed on one scenario: costs per physics step [s], medians.

    Attributes:
        scenario: The scenario's name.
        steps: Physics steps of one run.
        timestep, control_period: The physics step and the control period [s].
        repeats: Repeats of each measurement (the medians are over them).
        native: Whether the callback is the compiled ``cfunc`` (else Python).
        replay_gap: Largest |q| difference [rad] between the bare replay's end and the run's.
        locked: The scenario locks a joint (its replay cannot reproduce the run).
        comparable: The replay reproduces the run (no lock, gap < 1 mrad): ratios are valid.
        bare_rollout, bare_nstep, closed, closed_nofdi, blocks, blocks_nofdi: Per-step
            costs [s] (see the module's docstring); ``nan`` where not measured.
        paired_ratio: Median of the paired repeats' closed / bare ratios [-].
    """

    scenario: str
    steps: int
    timestep: float
    control_period: float
    repeats: int
    native: bool
    replay_gap: float
    locked: bool
    comparable: bool
    bare_rollout: float
    bare_nstep: float
    closed: float
    closed_nofdi: float
    blocks: float
    blocks_nofdi: float
    paired_ratio: float

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall time of the closed loop [-]."""
        return self.timestep / self.closed


def _compiled_step(diagram: dg.Diagram):
    """The diagram's step as the native callback runs it, compiled to be called from a loop."""
    scope = dg.step_globals() | {f"H{i}": c.fn for i, c in enumerate(diagram.calls)}
    exec(dg.step_source(diagram, native=True), scope)
    return njit(scope["step"])


def measure(
    scenario: str | Path, repeats: int = 7, duration: float | None = None
) -> ClosedLoopTiming:
    """Time one closed-loop step of ``scenario`` (a scenario file) against the bare physics.

    Args:
        scenario: Path of the scenario file.
        repeats: Repeats of each measurement (≥ 1); each closed-loop repeat follows a bare
            rollout, so that a drift of the machine's speed falls on both.
        duration: Run the scenario for this long instead [s] (a smoke run: the figures of a
            short run are not the scenario's).
    """
    sc = load_scenario(scenario)
    if duration is not None:
        sc = parse_scenario(read_scenario_data(scenario) | {"duration": duration}, sc.name)

    # closed loop (the first run also compiles or loads the kernel)
    sim.simulate(sc)
    results = []

    def closed(fdi: bool = True) -> float:
        loop = sim.prepare(sc)
        if not fdi:  # the detector's own cost in the real loop
            loop.arrays["L"][dg.LP_FDI] = 0
        r = sim.run(loop)
        results.append((loop, r))
        return r.wall_time / loop.steps

    closed()
    loop, r = results[-1]
    m = loop.model
    steps = loop.steps

    # bare physics along the same motion: replay the motor commands of the run
    ctrl = np.zeros((steps, m.nu))
    ctrl[:, loop.arm.actuator_of_joint] = r.tau_cmd / loop.drives.gear
    d0 = mujoco.MjData(m)
    d0.qpos[:] = r.q[0]
    mujoco.mj_forward(m, d0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d0, state0, spec)
    dr = mujoco.MjData(m)

    def bare_rollout() -> float:
        start = time.perf_counter()
        states, _ = rollout.rollout(m, dr, state0, ctrl[None])
        wall = time.perf_counter() - start
        bare_rollout.final = states[0, -1]
        return wall / steps

    # the closed loop and its bare replay alternate, so that a drift of the machine's speed
    # (a shared host) falls on both: the ratio is the median of the paired repeats' ratios
    runs = [(closed(), bare_rollout(), closed(fdi=False)) for _ in range(repeats)]
    t_closed = statistics.median(c for c, _, _ in runs)
    t_rollout = statistics.median(b for _, b, _ in runs)
    t_closed_nofdi = statistics.median(c for _, _, c in runs)
    paired_ratio = statistics.median(c / b for c, b, _ in runs)
    q_end = bare_rollout.final[1 : 1 + m.nq]  # FULLPHYSICS: time, qpos, ...

    def bare_nstep() -> float:
        d = mujoco.MjData(m)
        d.qpos[:] = r.q[0]
        start = time.perf_counter()
        mujoco.mj_step(m, d, steps)
        return (time.perf_counter() - start) / steps

    t_nstep = _median(bare_nstep, repeats)

    @njit
    def _repeat(step, reps, L, args):
        for _ in range(reps):
            L[0] = 0
            step(*args)

    native = loop.native

    def blocks_alone(fdi: bool) -> float:
        if not native:
            return float("nan")
        lp = prepare(sc)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        lp.arrays["L"][dg.LP_FDI] = int(fdi)
        args_ = (
            d.sensordata,
            d.qvel,
            d.actuator_force,
            d.ctrl,
            d.qpos,
            d.eq_active,
            lp.model.eq_data,
            *lp.arrays.values(),
            *(a[0] for _, a in dg.record_names(lp.diagram)),
        )
        step = _compiled_step(lp.diagram)
        _repeat(step, 1, lp.arrays["L"], args_)  # compile
        start = time.perf_counter()
        _repeat(step, steps, lp.arrays["L"], args_)
        return (time.perf_counter() - start) / steps

    t_blocks = _median(lambda: blocks_alone(True), repeats)
    t_blocks_nofdi = _median(lambda: blocks_alone(False), repeats)
    gap = float(np.max(np.abs(q_end - r.q[-1])))
    locked = any(f.type == "lock" for f in sc.faults)
    return ClosedLoopTiming(
        scenario=sc.name,
        steps=steps,
        timestep=float(m.opt.timestep),
        control_period=float(sc.simulation.control_period),
        repeats=repeats,
        native=native,
        replay_gap=gap,
        locked=locked,
        comparable=not locked and gap < 1e-3,  # the same motion, to within a milliradian
        bare_rollout=t_rollout,
        bare_nstep=t_nstep,
        closed=t_closed,
        closed_nofdi=t_closed_nofdi,
        blocks=t_blocks,
        blocks_nofdi=t_blocks_nofdi,
        paired_ratio=paired_ratio,
    )


#: The printed rows parsed back from a subprocess (this script's output, of either commit).
_ROW = re.compile(r"^  (bare rollout \(same motion\)|closed loop|closed loop, detector off|"
                  r"blocks alone \(no MuJoCo\)|blocks alone, detector off)\s+([0-9.]+) µs/step",
                  re.MULTILINE)  # fmt: skip
_PAIRED = re.compile(r"median of \d+ paired repeats: ([0-9.]+)")


def _costs(cmd: list[str], cwd: Path, env: dict[str, str]) -> dict[str, float]:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=1800)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (in {cwd}) failed:\n{out.stderr[-2000:]}")
    costs = {name: float(x) for name, x in _ROW.findall(out.stdout)}
    m = _PAIRED.search(out.stdout)
    costs["paired ratio"] = float(m.group(1)) if m else float("nan")
    return costs


def against(rev: str, scenario: str, repeats: int, rounds: int) -> None:
    """Before (``rev``) and after (this tree), alternating subprocesses, paired."""
    scen = Path(scenario).resolve()
    rel = scen.relative_to(ROOT) if scen.is_relative_to(ROOT) else scen
    with tempfile.TemporaryDirectory(prefix="ftcontrol-before-") as tmp:
        wt = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(wt),
                        rev], check=True, timeout=120)  # fmt: skip
        try:
            base = dict(os.environ)
            sides = {
                "before": (wt, base | {"PYTHONPATH": str(wt)}),
                "after": (ROOT, base | {"PYTHONPATH": str(ROOT)}),
            }
            runs: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
            print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
            for r in range(rounds + 1):  # round 0 compiles (or loads) each side's kernels
                for side, (cwd, env) in sides.items():
                    script = cwd / "bench" / "bench_closed_loop.py"
                    target = cwd / rel if not rel.is_absolute() else rel
                    c = _costs([sys.executable, str(script), str(target), "--repeats",
                                str(repeats)], cwd, env)  # fmt: skip
                    if r > 0:
                        runs[side].append(c)
            print(f"load average after: {os.getloadavg()[0]:.2f}")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           check=False, timeout=120)  # fmt: skip
    print(f"{rel}: before = {rev}, after = this tree; median of {rounds} paired rounds")
    for name in runs["after"][0]:
        b = statistics.median(x[name] for x in runs["before"])
        a = statistics.median(x[name] for x in runs["after"])
        ratio = statistics.median(y[name] / x[name] for x, y in zip(runs["before"],
                                  runs["after"], strict=True))  # fmt: skip
        unit = "" if name == "paired ratio" else " µs/step"
        print(f"  {name:30s} before {b:7.2f}{unit}  after {a:7.2f}{unit}  after/before {ratio:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/scara_nominal.toml"))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--duration", type=float, help="run the scenario this long [s] (a smoke run)")
    ap.add_argument("--against", metavar="REV", help="also time commit REV (before a change)")
    ap.add_argument("--rounds", type=int, default=5, help="paired rounds with --against")
    args = ap.parse_args()
    if args.against:
        against(args.against, args.scenario, args.repeats, args.rounds)
        return
    t = measure(args.scenario, args.repeats, args.duration)
    us = 1e6
    print(
        f"scenario {t.scenario}: {t.steps} steps of {t.timestep * 1e3:g} ms, "
        f"control every {t.control_period * 1e3:g} ms, median of {t.repeats}"
    )
    print(f"  replay check: rollout ends {t.replay_gap:.1e} rad from the run")
    print(
        f"  callback: {'native (cfunc)' if t.native else 'Python (a block is not Numba-compiled)'}"
    )
    if not t.comparable:
        why = "a lock's equality constraint" if t.locked else "the replay diverges from the run"
        print(f"  no ratio: the bare replay does not reproduce this run ({why})")
    rows = [
        ("bare rollout (same motion)", t.bare_rollout),
        ("bare mj_step(nstep), at rest", t.bare_nstep),
        ("closed loop", t.closed),
        ("closed loop, detector off", t.closed_nofdi),
        ("blocks alone (no MuJoCo)", t.blocks),
        ("blocks alone, detector off", t.blocks_nofdi),
    ]
    for name, x in rows:
        ratio = f"ratio to bare rollout {x / t.bare_rollout:5.2f}" if t.comparable else ""
        print(f"  {name:30s} {x * us:7.2f} µs/step   {ratio}")
    if t.comparable:
        print(
            f"  closed loop / bare rollout, median of {t.repeats} paired repeats: "
            f"{t.paired_ratio:.2f}"
        )
    print(f"  real-time factor of the closed loop: {t.real_time_factor:.0f}")


if __name__ == "__main__":
    main()
