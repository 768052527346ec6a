"""Cost of one closed-loop step against a bare ``mj_step`` of the same model, in one process.

    .venv/bin/python bench/bench_closed_loop.py [SCENARIO] [--repeats N]

What is timed, per physics step (median of the repeats):

* ``bare rollout`` — the same model copy, from the same start, replaying the run's own motor
  commands with ``mujoco.rollout`` (native loop, no Python per step): the cost of the physics
  alone along the same motion (friction and limits active the same way).
* ``bare mj_step(nstep)`` — the same model stepped natively with its commands held at zero.
* ``closed loop`` — :func:`ftcontrol.sim.run`: MuJoCo's control callback calling the Numba
  kernel (sensors, control law, adaptation, drive command, logging) every step.
* ``kernel alone`` — the kernel called from a Python loop, without MuJoCo.

It prints each cost, the ratios to the bare rollout, and the real-time factor of the scenario.
This is a benchmark, not a test: nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from ftcontrol import sim
from ftcontrol.control import kernel as kn
from ftcontrol.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _median(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/scara_nominal.toml"))
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)

    # closed loop (the first run also compiles or loads the kernel)
    sim.simulate(sc)
    results = []

    def closed() -> float:
        loop = sim.prepare(sc)
        r = sim.run(loop)
        results.append((loop, r))
        return r.wall_time / loop.steps

    t_closed = _median(closed, args.repeats)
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

    t_rollout = _median(bare_rollout, args.repeats)
    q_end = bare_rollout.final[1 : 1 + m.nq]  # FULLPHYSICS: time, qpos, ...

    def bare_nstep() -> float:
        d = mujoco.MjData(m)
        d.qpos[:] = r.q[0]
        start = time.perf_counter()
        mujoco.mj_step(m, d, steps)
        return (time.perf_counter() - start) / steps

    t_nstep = _median(bare_nstep, args.repeats)

    def kernel_alone() -> float:
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        loop.I[kn.I_STEP] = 0
        args_ = (d.sensordata, d.qvel, d.actuator_force, d.ctrl, loop.W, loop.I, loop.ref, loop.log)
        step = kn.physics_step
        start = time.perf_counter()
        for _ in range(steps):
            step(*args_)
        return (time.perf_counter() - start) / steps

    t_kernel = _median(kernel_alone, args.repeats)

    us = 1e6
    print(
        f"scenario {sc.name}: {steps} steps of {m.opt.timestep * 1e3:g} ms, "
        f"control every {sc.simulation.control_period * 1e3:g} ms, median of {args.repeats}"
    )
    print(f"  replay check: rollout ends {np.max(np.abs(q_end - r.q[-1])):.1e} rad from the run")
    rows = [
        ("bare rollout (same motion)", t_rollout),
        ("bare mj_step(nstep), at rest", t_nstep),
        ("closed loop", t_closed),
        ("kernel alone (no MuJoCo)", t_kernel),
    ]
    for name, t in rows:
        print(f"  {name:30s} {t * us:7.2f} µs/step   ratio to bare rollout {t / t_rollout:5.2f}")
    print(f"  real-time factor of the closed loop: {sc.simulation.timestep / t_closed:.0f}")


if __name__ == "__main__":
    main()
