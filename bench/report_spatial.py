"""The spatial arms' figures of the README: the serial chain's verify errors per arm, and the
bundled spatial scenarios' tracking and post-lock errors (one run each, seeded).

    .venv/bin/python bench/report_spatial.py [--states 200]

Prints the README's two Markdown tables (:func:`verify_table`, :func:`scenario_table`; also
regenerated into the README by ``bench/readme_tables.py``). Not a test (it asserts nothing);
about 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol import SerialDynamics, load_arm
from ftcontrol.scenario import load_scenario
from ftcontrol.sim import simulate
from ftcontrol.verify import _SERIAL_CHECKS, ENERGY_CONVERGENCE, ENERGY_T, CheckResult, verify

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("panda_7dof", "ur5e_6dof")
ENERGY = "energy conserved, zero torque"
#: The README's rows of the verify table: (label, the checks shown " / "-joined).
VERIFY_ROWS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("M: serial vs MuJoCo", ("M: serial vs MuJoCo",)),
    ("C q̇ + G: serial vs MuJoCo", ("C q̇ + G: serial vs MuJoCo",)),
    (
        "inverse dynamics + springs: serial vs MuJoCo",
        ("inverse dynamics + springs: serial vs MuJoCo",),
    ),
    ("C: serial vs Pinocchio", ("C: serial vs Pinocchio (from MuJoCo's fields)",)),
    (
        "Y, one mass per link / 10 per link: serial vs Pinocchio",
        ("Y (one mass per link): serial vs Pinocchio", "Y π (10 per link): serial vs Pinocchio"),
    ),
    ("p, Cᵀq̇, G (observer): serial vs Pinocchio", ("p, Cᵀq̇, G (observer): serial vs Pinocchio",)),
    ("tool x, J: serial vs MuJoCo", ("tool x, J: serial vs MuJoCo",)),
    (f"energy drift, {ENERGY_T:g} s zero torque (relative)", (ENERGY,)),
)
#: The README's rows of the scenario table: (scenario files shown in one row, a note on them).
#: Every bundled ``panda_*`` and ``ur5e_*`` scenario is in exactly one row.
SCENARIO_ROWS: tuple[tuple[tuple[str, ...], str], ...] = (
    (("panda_nominal",), ""),
    (
        ("panda_start_offset",),
        "started 0.1 rad off on joints 2 and 4; adaptation frozen while saturated",
    ),
    (
        ("panda_lock2_ft", "panda_lock5_ft", "panda_lock6_ft", "panda_lock7_ft"),
        "lock at 1.5 s, position task",
    ),
    (("panda_lock6_classic",), ""),
    (("panda_lock1_ft", "panda_lock3_ft", "panda_lock4_ft"), ""),
    (("panda_pose_lock1_ft",), "joint 1 at 3 s of the half-speed sweep, **pose task**"),
    (("ur5e_nominal",), ""),
    (("ur5e_lock2_ft", "ur5e_lock3_ft", "ur5e_lock4_ft", "ur5e_lock5_ft"), ""),
    (("ur5e_lock6_ft",), ""),
    (("ur5e_lock2_classic",), ""),
    (("ur5e_lock1_ft",), ""),
)


def sci(x: float) -> str:
    """``x`` as the README writes a relative error: two digits, ``1.0e-9`` (not ``e-09``)."""
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _cell(checks: Sequence[CheckResult]) -> str:
    text = " / ".join(sci(c.max_rel) for c in checks)
    energy = checks[-1]
    if energy.name == ENERGY and energy.max_rel > energy.tol and energy.passed:
        text += f" (falls {ENERGY_CONVERGENCE:g}×+ per halved step)"  # passed by convergence
    return text


def verify_table(states: int = 200) -> str:
    """The serial chain's largest relative errors per spatial arm (``verify``, seed 0), as
    the README's Markdown table (indent it yourself)."""
    shown = {name for _, names in VERIFY_ROWS for name in names}
    missing = [c for c in _SERIAL_CHECKS if c not in shown]
    if missing:
        raise SystemExit(f"report_spatial: VERIFY_ROWS shows no row for {missing}")
    report = verify(ARMS, n_states=states, seed=0)
    by = {(c.model, c.name): c for c in report.checks}
    lines = [
        "| check | " + " | ".join(f"`{a}`" for a in ARMS) + " |",
        "|---|" + "---:|" * len(ARMS),
    ]
    for label, names in VERIFY_ROWS:
        cells = [_cell([by[(a, n)] for n in names]) for a in ARMS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _orientation_error(sd: SerialDynamics, r: Any, k: int) -> float:
    """The last link's orientation error |½ Σ_c R_c × R_d,c| [rad] at row k."""
    R, Rd = sd.pose(r.q[k])[1], sd.pose(r.q_des[k])[1]
    return float(np.linalg.norm(0.5 * sum(np.cross(R[:, c], Rd[:, c]) for c in range(3))))


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2))) if len(e) else float("nan")


@dataclass(frozen=True)
class SpatialRun:
    """What one spatial scenario's run measured (:func:`measure_run`).

    Attributes:
        name: The scenario's file stem.
        faulted: It injects a fault.
        task: ``position`` or ``pose`` (the reconfiguration's task).
        classic: Reconfiguration off (the classic controller).
        rms_before: Cartesian RMS error before the first fault (the whole run without one) [mm].
        rms_after: Cartesian RMS error from 0.5 s after the fault [mm] (nan: no fault).
        orientation_rms, orientation_max: The last link's orientation error from 0.5 s after
            the fault, RMS and largest, over every tenth row [rad] (nan: no fault).
        diagnoses: Each diagnosis: (type, delay after the fault [s]).
        safe_stop: A safe stop was made.
        false_alarms: Detections reported as false alarms.
        saturated_ms: Time each drive spent saturated, by joint counted from 1 [ms] (only
            the joints that saturated).
    """

    name: str
    faulted: bool
    task: str
    classic: bool
    rms_before: float
    rms_after: float
    orientation_rms: float
    orientation_max: float
    diagnoses: tuple[tuple[str, float], ...]
    safe_stop: bool
    false_alarms: int
    saturated_ms: dict[int, float]


def measure_run(path: Path, sds: dict[str, SerialDynamics] | None = None) -> SpatialRun:
    """Run one spatial scenario and measure it (``sds``: each arm's dynamics, built once)."""
    sc = load_scenario(path)
    r = simulate(sc)
    sds = sds if sds is not None else {}
    if r.arm_name not in sds:
        sds[r.arm_name] = SerialDynamics(load_arm(r.arm_name).chain)
    e = 1e3 * np.linalg.norm(r.x - r.x_des, axis=1)
    alarms = sum(1 for ev in r.events if ev.kind == "detection" and "FALSE" in ev.message)
    stop = any(ev.kind == "safe_stop" for ev in r.events)
    sat_ms = r.saturated.sum(axis=0) * r.dt * 1e3
    sat = {j + 1: float(ms) for j, ms in enumerate(sat_ms) if ms > 0}
    nan = float("nan")
    common = {
        "name": path.stem,
        "task": sc.reference.task,
        "classic": not sc.supervisor.params.get("enabled", True),
        "safe_stop": stop,
        "false_alarms": alarms,
        "saturated_ms": sat,
    }
    if not r.faults:
        return SpatialRun(faulted=False, rms_before=_rms(e), rms_after=nan, orientation_rms=nan,
                          orientation_max=nan, diagnoses=(), **common)  # fmt: skip
    tf = r.faults[0]["time"]
    diag = tuple((str(d["type"]), float(d["diagnosed_at"] - tf)) for d in r.diagnoses)
    rows = np.flatnonzero(r.t > tf + 0.5)[::10]
    eo = np.array([_orientation_error(sds[r.arm_name], r, k) for k in rows])
    return SpatialRun(
        faulted=True,
        rms_before=_rms(e[r.t < tf]),
        rms_after=_rms(e[r.t > tf + 0.5]),
        orientation_rms=_rms(eo),
        orientation_max=float(eo.max()) if len(eo) else nan,
        diagnoses=diag,
        **common,
    )


def _mm(x: float) -> str:
    return f"{x:.3f}" if x < 10 else f"{x:.1f}"


def _cells(run: SpatialRun) -> dict[str, str]:
    """One run's cells, by column; ``orientation`` without its suffix (see ``suffix``)."""
    sat = ", ".join(f"j{j} {ms:.0f}" for j, ms in run.saturated_ms.items()) or "none"
    common = {
        "safe stop": "yes" if run.safe_stop else "no",
        "false alarms": str(run.false_alarms),
        "saturated": sat,
    }
    if not run.faulted:
        return {"before": f"{_mm(run.rms_before)} (whole run)", "after": "–",
                "orientation": "–", "suffix": "", "diagnosis": "–", **common}  # fmt: skip
    diagnosis = ", then ".join(f"{t} ({1e3 * d:.0f} ms)" for t, d in run.diagnoses) or "none"
    if run.safe_stop:
        after = orientation = "(stopped)"
        suffix = ""
    elif run.task == "pose" and not run.classic:
        after = _mm(run.rms_after)
        orientation = f"**{1e3 * run.orientation_rms:.2f}**"
        suffix = f" ({1e3 * run.orientation_max:.2f} at worst)"
    else:
        after = _mm(run.rms_after)
        orientation = f"{1e3 * run.orientation_rms:.0f}"
        suffix = "" if run.classic else " (not the task)"
    return {"before": _mm(run.rms_before), "after": after, "orientation": orientation,
            "suffix": suffix, "diagnosis": diagnosis, **common}  # fmt: skip


def _join(values: list[str], sep: str) -> str:
    return values[0] if len(set(values)) == 1 else sep.join(values)


def scenario_table(paths: Sequence[Path] | None = None) -> str:
    """The bundled spatial scenarios' runs (one seeded run each), as the README's Markdown
    table: rows of :data:`SCENARIO_ROWS`, a row of several scenarios listing each one's value
    where they differ.

    Raises:
        SystemExit: A bundled spatial scenario is in no row of :data:`SCENARIO_ROWS`, or a row
            names a scenario that does not exist.
    """
    if paths is None:
        paths = sorted([*ROOT.glob("scenarios/panda_*.toml"), *ROOT.glob("scenarios/ur5e_*.toml")])
    by_name = {p.stem: p for p in paths}
    listed = [n for names, _ in SCENARIO_ROWS for n in names]
    unlisted = sorted(set(by_name) - set(listed))
    unknown = sorted(set(listed) - set(by_name))
    if unlisted or unknown or len(listed) != len(set(listed)):
        raise SystemExit(
            f"report_spatial: SCENARIO_ROWS must list every spatial scenario once "
            f"(not listed: {unlisted}, no such file: {unknown})"
        )
    sds: dict[str, SerialDynamics] = {}
    lines = [
        "| scenario | RMS before the lock [mm] | RMS from 0.5 s after it [mm] | orientation RMS "
        "after it [mrad] | diagnosis (delay) | safe stop | false alarms | drives saturated [ms] |",
        "|---|---:|---:|---:|---|---|---:|---|",
    ]
    for names, note in SCENARIO_ROWS:
        cells = [_cells(measure_run(by_name[n], sds)) for n in names]
        arm = names[0].split("_", 1)[0]
        label = ", ".join([f"`{names[0]}`", *(f"`{n.removeprefix(arm)}`" for n in names[1:])])
        label += f" ({note})" if note else ""
        col = {k: [c[k] for c in cells] for k in cells[0]}
        short = [n.removeprefix(arm + "_") for n in names]  # lock2_ft, lock5_ft: lock2, lock5
        tail = "_" + short[0].rsplit("_", 1)[-1]
        if all(n.endswith(tail) for n in short):
            short = [n.removesuffix(tail) for n in short]
        saturated = (
            col["saturated"][0]
            if len(set(col["saturated"])) == 1
            else "; ".join(f"{s}: {c}" for s, c in zip(short, col["saturated"], strict=True))
        )
        row = [
            label,
            _join(col["before"], ", "),
            _join(col["after"], ", "),
            _join(col["orientation"], ", ") + _join(col["suffix"], ""),
            _join(col["diagnosis"], "; "),
            _join(col["safe stop"], ", "),
            _join(col["false alarms"], ", "),
            saturated,
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--states", type=int, default=200)
    args = ap.parse_args()
    print(f"Largest relative errors ({args.states} states, seed 0):\n")
    print(verify_table(args.states))
    print()
    print(scenario_table())


if __name__ == "__main__":
    main()
