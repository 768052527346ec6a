"""What the drives allow after the paper's joint-2 lock: the torque the plant needs to follow
the path exactly with joint 2 held, against its drives' limits, and the bound that puts on the
recovery.

    .venv/bin/python bench/lock_bound.py [SCENARIO]

``SCENARIO`` (default ``scenarios/scara_lock2_ft.toml``) locks joint 2 of the 3R arm at
t_f. With joint 2 held at its locked angle θ2*, the arm is a 2R arm (joints 1 and 3), and
the Cartesian path x_d(t) (the scenario's joint trajectory through the forward kinematics)
fixes its joint path θ*(t) by the closed form of eq. 50-63 (corrected), on the elbow branch
of the arm's configuration at the lock. Then, independently of any controller:

1. **Exact tracking needs** τ*(t) = M(θ*) θ̈* + c(θ*, θ̇*) + D θ̇* + F_c sign(θ̇*) on joints 1
   and 3 — M and c from MuJoCo (the plant's own model, true masses and payload), D and F_c its
   damping and friction loss — against what the drive gives: N τ_peak, and less when it
   drives along the motion (its back-EMF, ``DriveParams.torque_speed_limit``). Where |τ*|
   exceeds that, no controller tracks the path exactly.
2. **The switch itself**: at t_f the arm moves with the speeds it had with joint 2 turning;
   the locked arm's path needs θ̇*(t_f). The gap Δ = θ̇*(t_f) − θ̇(t_f) must be closed with the
   error's acceleration at most A_j = Σ_k |M_l⁻¹|_jk τ_max,k + |M_l⁻¹ h_l|_j + |θ̈*_j| (M_l,
   h_l: the locked arm's, at the lock): a double integrator from (0, Δ_j) back to (0, 0)
   takes at least (1 + √2)|Δ_j|/A_j, and its error peaks at no less than Δ_j²/(2 A_j). That is
   a lower bound on the time to exact tracking for any controller within the limits.

It prints both beside the measured run (the error's excursions out of 1 mm). A measurement,
not a test; it holds for this scenario's path and lock time.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import mujoco
import numpy as np

from ftcontrol.arm import load_arm, set_payload
from ftcontrol.blocks.reference import build_trajectory
from ftcontrol.drives import DriveParams
from ftcontrol.locked_ik import OUT_SIZE, locked_joint2_ik, virtual_link
from ftcontrol.scenario import load_scenario
from ftcontrol.sim import simulate
from ftcontrol.trajectory import cartesian_reference

ROOT = Path(__file__).resolve().parents[1]
BAND_MM = 1.0


def _windows(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [
        (float(t[a]), float(t[min(b, len(t) - 1)]))
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def main(path: str = str(ROOT / "scenarios" / "scara_lock2_ft.toml")) -> None:
    sc = load_scenario(path)
    locks = [f for f in sc.faults if f.type == "lock" and f.joint == 1]
    arm = load_arm(sc.model)
    if not locks or arm.n != 3:
        raise SystemExit(f"{path}: needs a lock of joint 2 of a 3-joint arm")
    t_f = locks[0].time
    r = simulate(sc)
    m = arm.model.__copy__()
    if sc.plant.payload_mass is not None:  # as the plant has it
        set_payload(m, sc.plant.payload_mass)
    d = mujoco.MjData(m)
    drives = DriveParams.from_model(arm)
    l = arm.params.length
    k_f = int(np.searchsorted(r.t, t_f))
    after = slice(k_f, None)
    t = r.t[after]
    # the original path: the scenario's joint trajectory through the forward kinematics
    traj = build_trajectory(sc.trajectory.kind, sc.trajectory.spec, arm)
    x, xd, xdd = cartesian_reference(l, *traj.evaluate(t))
    theta2 = float(r.q[k_f, 1])
    _, _, gamma = virtual_link(l[0], l[1], theta2)
    sigma = 1.0 if r.q[k_f, 2] + gamma >= 0.0 else -1.0
    out = np.zeros(OUT_SIZE)
    th = np.zeros((len(t), 6))
    for i in range(len(t)):
        locked_joint2_ik(l[0], l[1], l[2], theta2, sigma, *x[i], *xd[i], *xdd[i], out)
        th[i] = out[:6]
    free = [0, 2]
    lim_peak = drives.joint_torque_limit
    need = np.zeros((len(t), 2))
    avail = np.zeros((len(t), 2))
    for i in range(len(t)):
        d.qpos[:3] = (th[i, 0], theta2, th[i, 1])
        d.qvel[:3] = (th[i, 2], 0.0, th[i, 3])
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        acc = np.array([th[i, 4], 0.0, th[i, 5]])
        v = d.qvel[:3]
        tau = M[:3, :3] @ acc + d.qfrc_bias[:3] + m.dof_damping[:3] * v
        tau += m.dof_frictionloss[:3] * np.sign(v)
        need[i] = tau[free]
        along = drives.gear * drives.torque_speed_limit(v)  # driving along the motion
        cap = np.where(tau * v > 0.0, along, lim_peak)
        avail[i] = cap[free]
    over = np.abs(need) > avail
    # the switch: speed gap and the error's largest acceleration at the lock
    d.qpos[:3] = r.q[k_f]
    d.qvel[:3] = (r.qd[k_f, 0], 0.0, r.qd[k_f, 2])
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Ml = M[np.ix_(free, free)]
    hl = (d.qfrc_bias[:3] + m.dof_damping[:3] * d.qvel[:3])[free]
    Minv = np.linalg.inv(Ml)
    A = np.abs(Minv) @ lim_peak[free] + np.abs(Minv @ hl) + np.abs(th[0, 4:6])
    gap = th[0, 2:4] - r.qd[k_f, free]
    t_min = (1.0 + math.sqrt(2.0)) * np.abs(gap) / A
    peak = gap**2 / (2.0 * A)
    err = 1e3 * np.linalg.norm(r.x[after] - r.x_des[after], axis=1)
    name = Path(path).stem
    print(f"## `{name}`: joint 2 locked at {t_f:g} s (θ2* = {theta2:.4f} rad)\n")
    print("| joint | peak |τ*| / limit | time |τ*| beyond what the drive gives | speed gap at the "
          "lock [rad/s] | error's largest acceleration A [rad/s²] | time to exact tracking ≥ "
          "[ms] | joint error peak ≥ [mrad] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for c, j in enumerate(free):
        ratio = float(np.max(np.abs(need[:, c]) / avail[:, c]))
        frac = 100.0 * float(over[:, c].mean())
        ms = 1e3 * over[:, c].sum() * sc.simulation.timestep
        print(
            f"| {j + 1} | {ratio:.2f} | {frac:.1f} % ({ms:.0f} ms) | {gap[c]:+.3f} | {A[c]:.0f}"
            f" | {1e3 * t_min[c]:.1f} | {1e3 * peak[c]:.2f} |"
        )
    out_of_band = _windows(t, err > BAND_MM)
    infeasible = _windows(t, over.any(axis=1))
    rec = r.t[-1] - t_f if err[-1] > BAND_MM else None
    print(
        f"\nMeasured ({sc.controller.kind} controller): post-fault RMS "
        f"{math.sqrt(float(np.mean(err**2))):.2f} mm, out of {BAND_MM:g} mm over "
        + ", ".join(f"{a:.3f}–{b:.3f} s" for a, b in out_of_band)
        + (" (at the end: not recovered)" if rec is not None else "")
        + ".\nExact tracking beyond the drives' torque over "
        + (", ".join(f"{a:.3f}–{b:.3f} s" for a, b in infeasible) or "no interval")
        + f"; the switch alone keeps the arm off its path for at least "
        f"{1e3 * float(t_min.max()):.1f} ms."
    )


if __name__ == "__main__":
    main(*sys.argv[1:2])
