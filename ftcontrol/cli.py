"""The ``ftcontrol`` command line.

Exit status: 0 on success, 1 when a check or run fails, 2 on bad input (the message names
what is wrong and what is allowed; nothing is written).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ftcontrol.errors import ConfigError, FtcontrolError, SimulationDiverged
from ftcontrol.result import SimResult


def _cmd_verify(args: argparse.Namespace) -> int:
    from ftcontrol.arm import available_models
    from ftcontrol.verify import verify

    models = args.model or available_models()
    report = verify(models, n_states=args.states, seed=args.seed)
    print(report.to_json() if args.json else report.to_table())
    return 0 if report.passed else 1


#: Files ``ftcontrol run`` writes into ``--out`` (the figures go in ``figures/``).
RUN_FILES = (
    "scenario.toml",
    "result.npz",
    "metrics.json",
    "timeseries.csv",
    "recording.rrd",
)


class _Progress:
    """A progress indicator on stderr, shown once the stepping has lasted ``after`` seconds.

    The clock starts at the first report (fraction 0, when stepping begins), so the one-off
    compilation of the kernel on a fresh install does not count. On a terminal it redraws one
    line; otherwise it prints a line every quarter.
    """

    def __init__(self, duration: float, after: float = 2.0) -> None:
        self.duration = duration
        self.after = after
        self.start: float | None = None
        self.shown = False
        self.tty = sys.stderr.isatty()
        self.next_quarter = 0.25

    def __call__(self, fraction: float) -> None:
        now = time.perf_counter()
        if self.start is None:
            self.start = now
        elapsed = now - self.start
        if elapsed < self.after or fraction <= 0.0:
            return
        eta = elapsed * (1.0 - fraction) / fraction
        text = (
            f"{100 * fraction:5.1f} %  t = {fraction * self.duration:.2f} s of "
            f"{self.duration:g} s, {eta:.0f} s left"
        )
        if self.tty:
            done = int(30 * fraction)
            sys.stderr.write(f"\r[{'#' * done}{'.' * (30 - done)}] {text}")
            self.shown = True
        elif fraction >= self.next_quarter:
            sys.stderr.write(f"ftcontrol run: {text}\n")
            self.next_quarter += 0.25
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


def _check_out_dir(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise ConfigError(
                f"--out {str(out)!r} is not empty (another run's outputs?); choose an empty "
                "directory or pass --overwrite"
            )
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        if (out / "figures").is_dir():
            shutil.rmtree(out / "figures")


def write_run(
    result: SimResult,
    out: Path,
    source: Path | None,
    *,
    rerun: bool = True,
    spawn: bool = False,
    connect: str | None = None,
) -> list[Path]:
    """Every output of a run: result, metrics, time series, figures, rerun recording."""
    from ftcontrol.metrics import write_metrics
    from ftcontrol.writers.plots import write_figures
    from ftcontrol.writers.timeseries import write_timeseries_csv

    out.mkdir(parents=True, exist_ok=True)
    written = []
    if source is not None:
        shutil.copyfile(source, out / "scenario.toml")
        written.append(out / "scenario.toml")
    result.save(out / "result.npz")
    written.append(out / "result.npz")
    written.append(write_metrics(result, out / "metrics.json"))
    written.append(write_timeseries_csv(result, out / "timeseries.csv"))
    written.extend(write_figures(result, out / "figures"))
    if rerun or spawn or connect:
        from ftcontrol.writers.rerun_writer import write_recording

        rec = write_recording(
            result, out / "recording.rrd" if rerun else None, spawn=spawn, connect=connect
        )
        if rec is not None:
            written.append(rec)
    return written


def _summary(result: SimResult, metrics: dict) -> str:
    tr, tq, par = metrics["tracking"], metrics["torques"], metrics["parameters"]
    run = metrics["run"]
    lines = [
        f"{run['name']}: {run['controller']} controller on {run['model']}, "
        f"{run['duration_s']:.3g} s simulated in {run['wall_time_s']:.2f} s "
        f"(real-time factor {run['real_time_factor']:.0f})"
        + ("" if run["complete"] else f"  INCOMPLETE: {run['message']}"),
        f"  Cartesian error: RMS {tr['cartesian_rms_error_mm']:.3f} mm, "
        f"max {tr['cartesian_max_error_mm']:.3f} mm; over the last 20 %: RMS "
        f"{metrics['final_window']['cartesian_rms_error_mm']:.3f} mm",
        "  saturated: "
        + ", ".join(
            f"{name} {100 * f:.1f} %"
            for name, f in zip(result.joint_names, tq["saturated_fraction"], strict=True)
        ),
        "  masses: "
        + ", ".join(
            f"{n} {f:.3f} kg (true {t:.3f})"
            for n, f, t in zip(par["names"], par["final_kg"], par["true_kg"], strict=True)
        ),
    ]
    return "\n".join(lines)


def _cmd_run(args: argparse.Namespace) -> int:
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import load_scenario
    from ftcontrol.sim import simulate

    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, seed=args.seed)
    out = Path(args.out)
    _check_out_dir(out, args.overwrite)  # before anything runs or is written
    progress = _Progress(scenario.duration)
    status = 0
    try:
        result = simulate(scenario, progress=progress)
    except SimulationDiverged as exc:
        progress.close()
        print(f"ftcontrol run: {exc}; writing what was computed", file=sys.stderr)
        result = exc.result
        status = 1
    else:
        progress.close()
    assert isinstance(result, SimResult)
    write_run(
        result,
        out,
        Path(args.scenario),
        rerun=not args.no_rerun,
        spawn=args.spawn,
        connect=args.connect,
    )
    print(_summary(result, compute_metrics(result)))
    print(
        f"  outputs: {out}/ (metrics.json, timeseries.csv, figures/, "
        f"{'recording.rrd, ' if not args.no_rerun else ''}result.npz)"
    )
    return status


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="ftcontrol",
        description="MuJoCo testbed for fault-tolerant adaptive control of redundant arms.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "verify",
        help="cross-check the hand-derived dynamics against Pinocchio, MuJoCo and finite "
        "differences",
        description="Evaluate M, Vm, G, the regressor Y, inverse dynamics and kinematics by "
        "hand, by Pinocchio and by MuJoCo at random states and compare them. Exit status 1 "
        "when a check fails.",
    )
    p.add_argument(
        "--model",
        action="append",
        metavar="NAME|PATH",
        help="bundled model name or MJCF path (repeatable; default: every bundled model)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--states", type=int, default=200, help="random states per check (200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random states (0)")
    p.set_defaults(func=_cmd_verify)

    p = sub.add_parser(
        "run",
        help="simulate a scenario and write metrics, figures, time series and a rerun recording",
        description="Simulate a scenario file in closed loop and write into --out: "
        "metrics.json, timeseries.csv, figures/*.png, recording.rrd (rerun), result.npz and a "
        "copy of the scenario. Exit status 1 if the simulation diverged (what it computed is "
        "written, marked incomplete).",
    )
    p.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/scara_nominal.toml")
    p.add_argument("--out", required=True, help="output directory (must be empty)")
    p.add_argument("--overwrite", action="store_true", help="replace a previous run's outputs")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    p.add_argument("--spawn", action="store_true", help="also stream to a spawned rerun viewer")
    p.add_argument("--connect", metavar="ADDR", help="also stream to a running rerun viewer")
    p.set_defaults(func=_cmd_run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ftcontrol`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except FtcontrolError as exc:
        print(f"ftcontrol {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
