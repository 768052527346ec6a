"""The ``ftcontrol`` command line.

Exit status: 0 on success, 1 when a check or run fails (a run that diverged or whose plug-in
failed in a step writes what it computed, marked incomplete), 2 on bad input (the message
names what is wrong and what is allowed; nothing is written), 128 + the signal's number when
interrupted: 130 for SIGINT (Ctrl-C), 143 for SIGTERM (:class:`Interrupted`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ftcontrol.errors import ConfigError, FtcontrolError, OutputError, SimulationDiverged
from ftcontrol.result import SimResult
from ftcontrol.writers.manifest import check_writable_dir
from ftcontrol.writers.run_folder import RUN_FILES, OutputWorkers, write_run
from ftcontrol.writers.viewer import VIEWER_TIMEOUT_S

#: The longest --viewer-timeout and --connect-timeout [s]: an hour (beyond, a wait is a hang;
#: and the system's timers overflow near 2^31 ms).
MAX_TIMEOUT_S = 3600.0
#: How long the main thread may take to act on SIGINT or SIGTERM before a watchdog thread
#: ends the process [s] (:class:`_Interrupts`).
INTERRUPT_GRACE_S = 3.0
#: How long an interrupted command may take to clean up and end before the watchdog ends
#: the process [s]: a plug-in that swallows the interrupt, a campaign's worker stuck in one.
INTERRUPT_CLEANUP_S = 20.0


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised in the main thread by :class:`_Interrupts`' handler: a
    KeyboardInterrupt, so that every cleanup written for Ctrl-C (MuJoCo's callback removed,
    half-written files removed, a campaign's finished rows kept) runs for SIGTERM too."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def interrupt_status(exc: BaseException) -> int:
    """The exit status of an interrupted command: 128 + the signal (130 for a plain
    KeyboardInterrupt, as a shell reports Ctrl-C)."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


def _signal_name(exc: BaseException) -> str:
    return signal.Signals(getattr(exc, "signum", signal.SIGINT)).name


class _Interrupts:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread while a command runs;
    a second signal ends the process at once (status 128 + N).

    Python runs signal handlers only between bytecodes of the main thread. A plug-in written
    in Python (sleeping, looping, waiting) is interrupted there, inside MuJoCo's callback,
    and the exception leaves ``mj_step``. A Numba hook that never returns keeps the main
    thread inside the native callback (in ``mj_step``, the GIL released): no handler ever
    runs there, and nothing can unwind it. A watchdog thread is therefore told of every
    signal (``signal.set_wakeup_fd``) and, when the main thread has not taken it within
    :data:`INTERRUPT_GRACE_S`, or the command has not ended within
    :data:`INTERRUPT_CLEANUP_S` (a plug-in that catches the interrupt and goes on, a
    campaign waiting for its worker stuck in a plug-in), says so, kills the command's worker
    processes and ends the process with ``os._exit`` (no cleanup; every output is written
    under a recorded temporary name and renamed when whole, so whole files stay whole).
    Without it a handled SIGTERM would leave such a process running until SIGKILL.

    Outside the main thread (``main`` called from a thread) it does nothing.
    """

    def __init__(self, command: str) -> None:
        self.command = command
        self.active = threading.current_thread() is threading.main_thread()
        self.received = 0  # signals the watchdog read from the wakeup fd
        self.taken = 0  # signals the main thread's handler ran for
        self.old: dict[int, Any] = {}

    def __enter__(self) -> _Interrupts:
        if not self.active:
            return self
        self.r, self.w = os.pipe()
        os.set_blocking(self.w, False)  # set_wakeup_fd's requirement
        for sig in (signal.SIGINT, signal.SIGTERM):
            self.old[sig] = signal.signal(sig, self._handler)
        self.old_fd = signal.set_wakeup_fd(self.w, warn_on_full_buffer=False)
        self.thread = threading.Thread(target=self._watch, name="ftcontrol-interrupts", daemon=True)
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.active:
            return
        signal.set_wakeup_fd(self.old_fd)
        for sig, handler in self.old.items():
            signal.signal(sig, handler)
        os.close(self.w)  # the watchdog reads the end of the pipe and returns
        self.thread.join(1.0)
        os.close(self.r)

    def _handler(self, signum: int, _frame: object) -> None:
        self.taken += 1
        if self.taken > 1:  # the first is being handled (or was swallowed): end now
            self._end(signum, "a second signal")
        raise Interrupted(signum)

    def _watch(self) -> None:
        first: tuple[float, int] | None = None  # when the first signal came, and which
        while True:
            if select.select([self.r], [], [], None if first is None else 0.05)[0]:
                try:
                    data = os.read(self.r, 64)
                except OSError:
                    return
                if not data:  # the command ended (__exit__ closed the pipe)
                    return
                for signum in data:
                    if signum in (signal.SIGINT, signal.SIGTERM):  # not another handler's
                        self.received += 1
                        first = first or (time.monotonic(), signum)
            if first is None:
                continue
            waited = time.monotonic() - first[0]
            if self.taken < self.received and waited > INTERRUPT_GRACE_S:
                self._end(
                    first[1],
                    f"the main thread did not return from native code within "
                    f"{INTERRUPT_GRACE_S:g} s (a Numba plug-in that does not return?)",
                )
            if waited > INTERRUPT_CLEANUP_S:
                self._end(first[1], f"the command did not end within {INTERRUPT_CLEANUP_S:g} s")

    def _end(self, signum: int, why: str) -> None:
        """End the process now: the command's worker processes first (they would outlive it)."""
        try:
            name = signal.Signals(signum).name
            sys.stderr.write(
                f"ftcontrol {self.command}: interrupted ({name}); {why}: ending the process "
                "without cleaning up (whole files stay whole; --overwrite removes the rest)\n"
            )
            sys.stderr.flush()
            for child in multiprocessing.active_children():
                child.kill()
        finally:
            os._exit(128 + signum)


def _cmd_verify(args: argparse.Namespace) -> int:
    from ftcontrol.arm import available_models
    from ftcontrol.verify import MAX_STATES, verify

    if not 1 <= args.states <= MAX_STATES:
        raise ConfigError(f"--states {args.states}: give 1 to {MAX_STATES} random states")
    if args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: a seed is an integer ≥ 0")
    models = args.model or available_models()
    report = verify(models, n_states=args.states, seed=args.seed)
    print(report.to_json() if args.json else report.to_table())
    return 0 if report.passed else 1


class _Progress:
    """A progress indicator on stderr, shown once the stepping has lasted ``after`` seconds.

    The clock starts at the first report (fraction 0, when stepping begins), so the one-off
    compilation of the kernel on a fresh install does not count. On a terminal it redraws one
    line; otherwise it prints a line every quarter.
    """

    def __init__(self, duration: float, after: float = 1.0) -> None:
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


def _check_out_dir(
    out: Path, overwrite: bool, writes: Sequence[str], removable: Sequence[str] = ()
) -> list[str]:
    """Refuse ``out`` unless it is writable and empty, or ``overwrite``, and return what
    ``--overwrite`` removes there (:func:`_clear` does): only what ftcontrol wrote
    (:mod:`ftcontrol.writers.manifest`) among ``writes`` (this command's files) and
    ``removable`` (its files in other variants); refused when one of ``writes`` is a file of
    the user's. Nothing is removed here: the caller finishes its own checks first."""
    check_writable_dir(out)
    if not (out.is_dir() and any(out.iterdir())):
        return []
    if not overwrite:
        raise ConfigError(
            f"--out {str(out)!r} is not empty (another run's outputs?); choose an empty "
            "directory or pass --overwrite"
        )
    from ftcontrol.writers import manifest

    for name in writes:  # what a command writes must be writable as such
        path, parent = out / name, (out / name).parent
        if parent != out and parent.exists() and not parent.is_dir():
            raise ConfigError(f"--out: {str(parent)!r} is a file; ftcontrol writes a folder there")
        if path.is_dir():
            raise ConfigError(f"--out: {str(path)!r} is a folder; ftcontrol writes a file there")
    return manifest.plan_clear(out, writes, removable)


def _clear(out: Path, names: list[str]) -> None:
    """Remove ``names`` (from :func:`_check_out_dir`) and say so."""
    from ftcontrol.writers import manifest

    removed = manifest.remove(out, names)
    if removed:
        print(
            f"  --overwrite removed {len(removed)} files ftcontrol wrote: {', '.join(removed)}",
            file=sys.stderr,
        )


def _run_files(args: argparse.Namespace) -> tuple[list[str], list[str]]:
    """What this ``run`` writes into ``--out``, and a run's files in any variant."""
    from ftcontrol.writers.formats import FORMATS, RUN_FIGURES

    writes = ["scenario.toml", "result.npz", "metrics.json", "timeseries.parquet"]
    writes += ["timeseries.csv"] * args.csv + ["recording.rrd"] * (not args.no_rerun)
    if not args.no_figures:
        writes += [f"figures/{n}.{args.fig_format}" for n in RUN_FIGURES]
    from ftcontrol.writers.run_folder import figure_part

    figs = [f"figures/{n}.{fmt}" for fmt in FORMATS for n in RUN_FIGURES]
    removable = [*RUN_FILES, *figs, *map(figure_part, figs)]  # and a killed run's parts
    return writes, removable


def _one_line(text: str) -> str:
    """``text`` (a plug-in's exception may span lines) on one line."""
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def _summary(result: SimResult, metrics: dict) -> str:
    tr, tq, par = metrics["tracking"], metrics["torques"], metrics["parameters"]
    run, faults = metrics["run"], metrics["faults"]
    head = (
        f"{run['name']}: {run['controller']} controller on {run['model']}, "
        f"{run['duration_s']:.3g} s simulated in {run['wall_time_s']:.2f} s "
        f"(real-time factor {run['real_time_factor']:.0f})"
        + ("" if run["complete"] else f"  INCOMPLETE: {_one_line(run['message'])}")
    )
    if run["steps"] == 0:  # failed in its first step: no error, torque or estimate to give
        return f"{head}\n  no rows: the run stopped at its first step"
    lines = [
        head,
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
    for dg in faults.get("diagnoses", []):
        name = result.joint_names[dg["joint"]]
        if dg["false_alarm"]:
            when = dg.get("diagnosed_at")
            lines.append(
                f"  FALSE ALARM on {name}: detected at {dg['detected_at']:.3f} s, diagnosed "
                f"{dg['type']}" + (f" at {when:.3f} s" if when is not None else " (not yet)")
            )
            continue
        verdict = "right" if dg["correct"] else "WRONG"
        diag = dg["diagnosis_delay_s"]
        lines.append(
            f"  fault on {name} at {dg['fault_time']:.3f} s: detected after "
            f"{1e3 * dg['detection_delay_s']:.0f} ms, diagnosed {dg['type']} ({verdict})"
            + (f" after {1e3 * diag:.0f} ms" if diag is not None else "")
        )
    for f in faults.get("missed", []):
        lines.append(f"  fault on {result.joint_names[f['joint']]} at {f['time']:.3f} s: MISSED")
    withdrawn = sum(1 for d in faults.get("diagnoses", []) if d.get("ended") == "withdrawn")
    lines.append(
        f"  false alarms: {faults.get('false_alarms', 0)}; diagnoses withdrawn: {withdrawn}"
    )
    after = faults.get("after") or {}
    if after and "cartesian_rms_error_mm" not in after:  # e.g. diverged before the fault
        lines.append("  after the fault: no rows (the run ended before its first fault)")
    elif after:
        rec = faults["recovery_time_s"]
        lines.append(
            f"  after the fault: RMS {faults['after']['cartesian_rms_error_mm']:.3f} mm, max "
            f"{faults['after']['cartesian_max_error_mm']:.3f} mm, recovery "
            + ("never" if rec is None else f"{rec:.3f} s")
            + f" (back within {faults['recovery_band_mm']:g} mm for "
            f"{faults['recovery_dwell_s']:g} s), unreachable "
            f"{100 * faults['after']['unreachable_fraction']:.0f} %"
        )
    return "\n".join(lines)


def _cmd_run(args: argparse.Namespace) -> int:
    from ftcontrol.blocks.protocol import PluginError
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import load_scenario
    from ftcontrol.sim import check_run_cost, prepare, run
    from ftcontrol.writers.viewer import ViewerUnreachable, check_viewer, viewer_url

    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: a seed is an integer ≥ 0")
    if args.output_jobs not in (1, 2):
        raise ConfigError(f"--output-jobs {args.output_jobs}: give 1 or 2")
    if not 0 < args.viewer_timeout <= MAX_TIMEOUT_S:  # NaN too; inf would wait forever
        raise ConfigError(
            f"--viewer-timeout {args.viewer_timeout:g}: give a positive number of seconds up "
            f"to {MAX_TIMEOUT_S:g}"
        )
    if args.connect is not None:
        try:
            viewer_url(args.connect)
        except ValueError as exc:
            raise ConfigError(f"--connect: {exc}") from None
    _check_figure_options(args)
    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, seed=args.seed)
    if not args.yes:
        check_run_cost(scenario)
    out = Path(args.out)
    stale = _check_out_dir(out, args.overwrite, *_run_files(args))  # before anything runs
    if args.connect is not None:  # a viewer that does not answer: found before the run
        try:
            check_viewer(args.connect, args.viewer_timeout)
        except ViewerUnreachable as exc:
            raise ConfigError(
                f"--connect {args.connect}: {exc}; or run without --connect (recording.rrd "
                "opens in a viewer later: rerun recording.rrd)"
            ) from None
    progress = _Progress(scenario.duration)
    status = 0
    # the figures' and the recording's workers import matplotlib and rerun meanwhile
    workers = OutputWorkers(
        figures=not args.no_figures, recording=not args.no_rerun, jobs=args.output_jobs
    )
    with workers:
        # blocks that cannot be built, wired or compiled: refused (exit 2) before --overwrite
        # removes anything; the compiled callback is kept for run() (once per process)
        loop = prepare(scenario)
        loop.callback()
        _clear(out, stale)  # every check passed
        try:
            result = run(loop, progress=progress)
        except (SimulationDiverged, PluginError) as exc:
            progress.close()
            if not isinstance(exc.result, SimResult):
                raise  # no step failed (MuJoCo's callback held elsewhere): a refusal
            result, status = exc.result, 1
            print(
                f"ftcontrol run: {_one_line(str(exc))}; writing what was computed "
                f"({len(result.t)} of {loop.steps} steps, marked incomplete)",
                file=sys.stderr,
            )
        except KeyboardInterrupt as exc:  # SIGINT, SIGTERM (Interrupted): the callback is off
            progress.close()
            print(
                f"ftcontrol run: interrupted ({_signal_name(exc)}) after {loop.step_count} of "
                f"{loop.steps} steps; MuJoCo's control callback was removed, no output written",
                file=sys.stderr,
            )
            return interrupt_status(exc)
        else:
            progress.close()
        data = scenario.to_data()  # every key, defaults included: the folder runs again alone
        written = write_run(
            result,
            out,
            data,
            rerun=not args.no_rerun,
            spawn=args.spawn,
            connect=args.connect,
            csv=args.csv,
            fig_format=args.fig_format,
            dpi=args.dpi,
            figures=not args.no_figures,
            report=lambda line: print(f"  {line}", file=sys.stderr, flush=True),
            workers=workers,
            viewer_timeout=args.viewer_timeout,
        )
    print(_summary(result, compute_metrics(result)))
    names = [p.relative_to(out).parts for p in written]
    shown = dict.fromkeys(
        n[0] + ("/" if len(n) > 1 else "") for n in names if n[0] != "scenario.toml"
    )
    print(f"  outputs: {out}/ ({', '.join(shown)})")
    return status


def _cmd_compare(args: argparse.Namespace) -> int:

    from ftcontrol.writers.compare import check_comparable, comparison_table, write_comparison

    dirs = [Path(d) for d in args.runs]
    for d in dirs:
        if not d.is_dir():
            what = "is not a directory" if d.exists() else "does not exist"
            raise ConfigError(
                f"{str(d)!r} {what}: expected the --out directory of `ftcontrol run`, with "
                "result.npz in it"
            )
        if not (d / "result.npz").is_file():
            raise ConfigError(
                f"{str(d)!r} has no result.npz: not the output directory of `ftcontrol run`?"
            )
    if args.labels is None:  # the directories' names; where two share one, their paths
        names = [d.resolve().name or str(d) for d in dirs]
        labels = [str(d) if names.count(n) > 1 else n for d, n in zip(dirs, names, strict=True)]
    else:
        labels = [lab.strip() for lab in args.labels.split(",")]
        if len(labels) != len(dirs):
            raise ConfigError(
                f"--labels gives {len(labels)} label{'s' if len(labels) != 1 else ''} "
                f"({', '.join(map(repr, labels))}) for {len(dirs)} runs: give one per run, "
                "comma-separated"
            )
        if not all(labels):
            raise ConfigError(f"--labels {args.labels!r}: a label is empty")
        if len(set(labels)) != len(labels):
            raise ConfigError(f"--labels {args.labels!r}: labels must be distinct")
    out = Path(args.out)
    if out.resolve() in {d.resolve() for d in dirs}:
        raise ConfigError(
            f"--out {str(out)!r} is one of the runs compared; choose another directory"
        )
    results = []
    for d in dirs:
        results.append(SimResult.load(d / "result.npz"))  # a ConfigError naming the file
        if len(results[-1].t) == 0:  # a plug-in that failed at step 0: nothing to draw
            raise ConfigError(
                f"{str(d)!r} holds a run without rows (it stopped at its first step: "
                f"{_one_line(results[-1].message) or 'no message'}); nothing to compare"
            )
    first = results[0]
    for d, r in zip(dirs, results, strict=True):
        if r.joint_names != first.joint_names:
            raise ConfigError(
                f"{str(d)!r} is a run of {r.arm_name} (joints {', '.join(r.joint_names)}) but "
                f"{str(dirs[0])!r} of {first.arm_name} (joints {', '.join(first.joint_names)}): "
                "compare runs of one model"
            )
    try:
        check_comparable(results, labels)  # e.g. one directory given twice: labels repeat
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    _check_figure_options(args)
    from ftcontrol.writers.formats import COMPARE_FILES, FORMATS, with_format

    removable = [n for fmt in FORMATS for n in with_format(COMPARE_FILES, fmt)]
    writes = with_format(COMPARE_FILES, args.fig_format)
    _clear(out, _check_out_dir(out, args.overwrite, writes, removable))  # before writing
    written = write_comparison(
        results, labels, out, error_scale=args.error_scale, fmt=args.fig_format, dpi=args.dpi
    )
    print(comparison_table(results, labels), end="")
    print("  outputs:")
    for path in written:
        print(f"    {path}")
    return 0


#: The most runs ``ftcontrol benchmark`` draws (each is validated before the first starts).
MAX_BENCHMARK_RUNS = 100_000


def _check_pool_options(args: argparse.Namespace) -> None:
    """--jobs, --scheduler and --connect-timeout of ``campaign`` and ``benchmark``."""

    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be ≥ 1, got {args.jobs} (leave it out: every core)")
    timeout = getattr(args, "connect_timeout", 1.0)
    if not 0 < timeout <= MAX_TIMEOUT_S:  # NaN and inf too
        raise ConfigError(
            f"--connect-timeout must be a positive number of seconds up to {MAX_TIMEOUT_S:g}, "
            f"got {timeout}"
        )
    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None:
        from urllib.parse import urlsplit

        url = scheduler if "://" in scheduler else f"tcp://{scheduler}"
        try:
            parts = urlsplit(url)
            ok = bool(parts.hostname) and parts.port is not None and " " not in scheduler
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(
                f"--scheduler {scheduler!r} is not a scheduler address: give HOST:PORT or "
                "tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)"
            )


def _cmd_campaign(args: argparse.Namespace) -> int:
    from ftcontrol.campaign import CampaignProgress, load_campaign, run_campaign

    _check_pool_options(args)
    out = Path(args.out)
    check_writable_dir(out)
    campaign = load_campaign(args.campaign, allow_large=args.yes)
    progress = CampaignProgress(len(campaign.runs))
    try:
        report = run_campaign(
            campaign,
            out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            overwrite=args.overwrite,
            progress=progress,
            connect_timeout=args.connect_timeout,
        )
    except KeyboardInterrupt as exc:  # SIGINT, SIGTERM (Interrupted)
        progress.close()
        print(
            f"ftcontrol campaign: interrupted ({_signal_name(exc)}); every finished run is kept "
            f"in {out}/results.parquet: run the same command again to resume",
            file=sys.stderr,
        )
        return interrupt_status(exc)
    progress.close()
    where = f"on {args.scheduler}" if args.scheduler else "on the local process pool"
    print(
        f"{campaign.name}: {report.total} runs ({report.skipped} already done), "
        f"{report.done - report.skipped} run {where} in {report.wall_time_s:.1f} s, "
        f"{report.failed} failed; table: {report.table}"
    )
    return 0 if report.failed == 0 else 1


def _cmd_benchmark(args: argparse.Namespace) -> int:

    from ftcontrol.benchmark import (
        DEFAULT_RUNS,
        benchmark_runs,
        score,
        score_table,
        score_table_onset,
        stats,
    )
    from ftcontrol.benchmark.score import to_json
    from ftcontrol.campaign import CampaignProgress, ResultTable, run_campaign
    from ftcontrol.writers import manifest

    if args.compare is not None:  # two finished benchmarks compared: nothing runs
        given = [
            opt
            for opt, value in (
                ("--runs", args.runs),
                ("--seed", args.seed),
                ("--controller", args.controller),
                ("--detector", args.detector),
                ("--supervisor", args.supervisor),
                ("--params", args.params),
                ("--jobs", args.jobs),
                ("--arms", args.arms),
                ("--classic", args.classic or None),
            )
            if value is not None
        ]
        if given:
            raise ConfigError(
                f"--compare runs no benchmark (it compares the folders' own runs): "
                f"{', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply"
            )
        if args.overwrite and args.out is None:
            raise ConfigError("--overwrite: with --compare it applies to --out; give --out DIR")
        writes = ["compare.md", "compare.json"]
        out_dir = None if args.out is None else Path(args.out)
        clear = [] if out_dir is None else _check_out_dir(out_dir, args.overwrite, writes)
        cmp = stats.compare_folders(*args.compare)  # refused folders: before any resample
        table = stats.comparison_table(cmp)
        if out_dir is not None:
            _clear(out_dir, clear)
            out_dir.mkdir(parents=True, exist_ok=True)
            (out_dir / "compare.md").write_text(table, encoding="utf-8")
            (out_dir / "compare.json").write_text(to_json(cmp.to_dict()), encoding="utf-8")
            manifest.record(out_dir, [out_dir / n for n in writes])  # --overwrite removes them
        print(table, end="")
        widths = stats.interval_summary(cmp)
        print(f"\n{widths}")
        if cmp.runs < stats.MIN_RUNS:
            print(
                f"ftcontrol benchmark: warning: only {cmp.runs} paired runs (the statistics "
                f"need {stats.MIN_RUNS}); {widths}",
                file=sys.stderr,
            )
        if out_dir is not None:
            print(f"  {out_dir / 'compare.md'}, {out_dir / 'compare.json'}")
        return 0
    if args.out is None:
        raise ConfigError(
            "give --out DIR to run the benchmark, or --compare DIR_A DIR_B to compare two "
            "benchmark folders"
        )
    runs = DEFAULT_RUNS if args.runs is None else args.runs
    seed = 0 if args.seed is None else args.seed
    _check_pool_options(args)
    if seed < 0:
        raise ConfigError(f"--seed {seed}: a seed is an integer ≥ 0")
    if not 1 <= runs <= MAX_BENCHMARK_RUNS:
        raise ConfigError(f"--runs {runs}: give 1 to {MAX_BENCHMARK_RUNS} runs")
    check_writable_dir(Path(args.out))
    blocks = {}
    if args.params is not None:
        from ftcontrol.scenario import read_toml

        path = Path(args.params)
        try:  # a folder, a missing file, not UTF-8, not TOML: named
            data = read_toml(path, "file")
        except ConfigError as exc:
            raise ConfigError(f"--params: {exc}") from None
        blocks = data.get("blocks", {})
        if not isinstance(blocks, dict) or set(data) - {"blocks"}:
            raise ConfigError(f'--params {path}: only [blocks."<kind>"] tables are allowed')
    campaign = benchmark_runs(
        seed,
        runs,
        controller=args.controller,
        detector=args.detector,
        supervisor=args.supervisor,
        classic=args.classic,
        blocks=blocks,
        arms=None if args.arms is None else [a.strip() for a in args.arms.split(",")],
    )
    out = Path(args.out)
    few = stats.few_runs_warning(runs)
    if few is not None:  # said before the runs start: the user may rather run more
        print(f"ftcontrol benchmark: {few}", file=sys.stderr)
    progress = CampaignProgress(len(campaign.runs))
    try:
        report = run_campaign(
            campaign, out, jobs=args.jobs, overwrite=args.overwrite, progress=progress
        )
    except KeyboardInterrupt as exc:  # SIGINT, SIGTERM (Interrupted)
        progress.close()
        print(
            f"ftcontrol benchmark: interrupted ({_signal_name(exc)}); run it again to resume",
            file=sys.stderr,
        )
        return interrupt_status(exc)
    progress.close()
    # the seed recorded beside the score: --compare checks it (campaign.json has none)
    s = {"seed": seed, **score(ResultTable(out).rows())}
    label = " ".join(
        x
        for x in (
            args.controller or "adaptive",
            "(classic)" if args.classic else "(fault-tolerant)",
            args.detector or "momentum",
            args.supervisor or "",
        )
        if x
    )
    table = score_table(s, label) + (
        "\nThe same runs by the old definitions (faults after a stop left out, isolation from "
        "the onset, recovery into 1 mm, RMS over the runs that did not stop):\n\n"
        + score_table_onset(s["onset"], label)
    )
    (out / "score.json").write_text(to_json(s), encoding="utf-8")  # ∞ as "inf": strict JSON
    (out / "score.md").write_text(table, encoding="utf-8")
    manifest.record(out, [out / "score.json", out / "score.md"])  # --overwrite removes them
    print(table, end="")
    print(f"  {report.total} runs in {report.wall_time_s:.1f} s; {out / 'score.md'}")
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from ftcontrol.writers.analysis import load_results, summary_table, write_analysis

    directory = Path(args.dir)
    _check_figure_options(args)
    out = Path(args.out) if args.out else None
    if out is not None:  # before anything is read or drawn
        check_writable_dir(out)
    cr = load_results(directory)  # ConfigError (exit 2) naming the directory or the file
    written = write_analysis(
        directory,
        out,
        args.fig_format,
        args.dpi,
        say=lambda line: print(f"  {line}", file=sys.stderr, flush=True),
    )
    print(f"{cr.name}: {len(cr.rows)} runs, signature {cr.meta.get('signature', '?')}")
    print(summary_table(cr), end="")
    print("  outputs:")
    for path in written:
        print(f"    {path}")
    return 0


def _figure_options(p: argparse.ArgumentParser) -> None:
    """--format and --dpi of the figures a command writes."""
    from ftcontrol.writers.formats import DPI, FORMATS

    p.add_argument(
        "--format",
        choices=FORMATS,
        default="png",
        dest="fig_format",
        help="figure format: raster png, or vector pdf or svg (png)",
    )
    p.add_argument(
        "--dpi", type=float, default=DPI, help=f"resolution of png figures [dots/inch] ({DPI})"
    )


def _check_figure_options(args: argparse.Namespace) -> None:
    from ftcontrol.writers.formats import check_format

    try:
        check_format(args.fig_format, args.dpi)
    except ValueError as exc:
        raise ConfigError(f"--dpi: {exc}") from exc


def _version() -> str:
    """ftcontrol's version and those of the libraries whose numbers it prints."""
    from importlib.metadata import PackageNotFoundError, version

    import ftcontrol

    libs = []
    for dist in ("mujoco", "pin", "numba", "rerun-sdk"):
        try:
            libs.append(f"{dist} {version(dist)}")
        except PackageNotFoundError:
            libs.append(f"{dist} (not installed)")
    return f"ftcontrol {ftcontrol.__version__} ({', '.join(libs)})"


class _VersionAction(argparse.Action):
    """``--version``: the versions are looked up only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        print(_version())  # on stdout, as argparse's own version action
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="ftcontrol",
        description="MuJoCo testbed for fault-tolerant adaptive control of redundant arms.",
    )
    parser.add_argument("--version", action=_VersionAction, help="print the versions and exit")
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
        "metrics.json, timeseries.parquet (units in its field metadata; --csv: also "
        "timeseries.csv), figures/*.png, recording.rrd (rerun), result.npz and a "
        "copy of the scenario. Exit status 1 if the simulation diverged or a plug-in failed in "
        "a step (what it computed is written, marked incomplete); 2 if the input or a plug-in "
        "is refused before the run (nothing written); 130 / 143 on SIGINT / SIGTERM.",
    )
    p.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/scara_nominal.toml")
    p.add_argument("--out", required=True, help="output directory (must be empty)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous run's outputs (only files ftcontrol wrote there: "
        ".ftcontrol-written.json lists them)",
    )
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    p.add_argument(
        "--csv", action="store_true", help="also write timeseries.csv (10 significant digits)"
    )
    p.add_argument("--no-figures", action="store_true", help="do not draw figures/ (faster)")
    _figure_options(p)
    p.add_argument(
        "--output-jobs",
        type=int,
        default=2,
        metavar="N",
        help="2: draw the figures and write the recording in two worker processes, started "
        "before the simulation (where the platform can fork); 1: all in this process (2)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="run a scenario estimated beyond 2 GiB of arrays or 600 s of stepping",
    )
    p.add_argument(
        "--spawn",
        action="store_true",
        help="also stream to a spawned rerun viewer (needs a display; given up after "
        "--viewer-timeout)",
    )
    p.add_argument(
        "--connect",
        metavar="ADDR",
        help="also stream to a running rerun viewer, HOST:PORT or rerun+http://HOST:PORT/proxy "
        "(checked before the run: it must answer within --viewer-timeout)",
    )
    p.add_argument(
        "--viewer-timeout",
        metavar="S",
        type=float,
        default=VIEWER_TIMEOUT_S,
        help="timeout [s] for a viewer (--spawn, --connect) to answer, and again to take the "
        f"whole recording ({VIEWER_TIMEOUT_S:g}); when it does not, the run ends with exit "
        "status 1 and recording.rrd is kept",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "campaign",
        help="expand a campaign file into many runs and run them in parallel",
        description="Expand a campaign file (a base scenario and named axes) into runs, run "
        "them on the local process pool or a Dask cluster, and write one row per run to "
        "DIR/results.parquet as they finish. Running it again resumes. Exit status 1 if a run "
        "failed (its row says why).",
    )
    p.add_argument("campaign", help="campaign file (TOML), e.g. campaigns/lock_sweep.toml")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--jobs", type=int, help="local processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler instead")
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="with --scheduler: give up on a scheduler that does not answer within this time, "
        "Dask's handshake included (a port that accepts and never answers too); nothing is "
        "started then (10)",
    )
    p.add_argument("--yes", action="store_true", help="run more runs than the file's max_runs")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="run afresh: remove what ftcontrol wrote in --out (its .ftcontrol-written.json "
        "lists it) and the analysis' files, nothing else; a file of yours of a name it writes "
        "is refused",
    )
    p.set_defaults(func=_cmd_campaign)

    p = sub.add_parser(
        "benchmark",
        help="score a controller and a detector on the randomised fault benchmark",
        description="Run the fault benchmark (ftcontrol.benchmark: seeded random faults of "
        "every type, trajectories, initial mass errors, payloads, noise and control periods, "
        "and fault-free runs, on the planar and the spatial arms), each faulty draw paired with "
        "the same draw without its faults, and write DIR/results.parquet, DIR/score.json and "
        "DIR/score.md (each run's outcome: tracked, degraded, stopped rightly or needlessly, "
        "lost; every fault's accommodation and isolation from when it became visible; false "
        "alarms, steady error, recovery; and the old definitions beside). Running it again "
        "resumes. With --compare DIR_A DIR_B nothing runs: two "
        "benchmark folders of the same seed and runs (two methods on the same draws) are "
        "compared run by run, every figure's difference B − A with its paired bootstrap 95 % "
        "interval (printed; with --out also written to compare.md and compare.json).",
    )
    p.add_argument(
        "--out", help="output directory (required unless --compare; with it: where to write)"
    )
    p.add_argument(
        "--compare",
        nargs=2,
        metavar=("DIR_A", "DIR_B"),
        help="compare two benchmark folders (--out of this command) of the same seed and runs "
        "instead of running one",
    )
    p.add_argument(
        "--runs",
        type=int,
        help="number of runs (240; fewer than 200 are warned of: too coarse to tell methods "
        "apart, ftcontrol.benchmark.stats.MIN_RUNS)",
    )
    p.add_argument("--seed", type=int, help="seed of the draws (0)")
    p.add_argument("--controller", metavar="KIND", help="controller kind or module:Class")
    p.add_argument("--detector", metavar="KIND", help="detector kind or module:Class")
    p.add_argument("--supervisor", metavar="KIND", help="supervisor kind or module:Class")
    p.add_argument("--classic", action="store_true", help="no reconfiguration")
    p.add_argument("--params", metavar="FILE", help='TOML with [blocks."<kind>"] parameter tables')
    p.add_argument(
        "--arms",
        metavar="A,B,...",
        help="draw only these arms (comma-separated labels of ftcontrol.benchmark.BASES, their "
        "shares rescaled; default: every arm)",
    )
    p.add_argument("--jobs", type=int, help="local processes (default: every core)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="run afresh: remove what ftcontrol wrote in --out (its .ftcontrol-written.json "
        "lists it) and the analysis' files, nothing else; a file of yours of a name it writes "
        "is refused",
    )
    p.set_defaults(func=_cmd_benchmark)

    p = sub.add_parser(
        "compare",
        help="compare runs side by side: Cartesian path, error, joints, torques and a table",
        description="Load RUN_DIR/result.npz of each run (the --out of `ftcontrol run`, runs of "
        "one model) and write into --out: compare_cartesian.png, compare_error.png, "
        "compare_joints.png, compare_torques.png and comparison.md (a table of the runs' "
        "metrics, also printed).",
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="output directory of a run")
    p.add_argument("--out", required=True, help="output directory (must be empty)")
    p.add_argument("--overwrite", action="store_true", help="replace previous outputs")
    p.add_argument(
        "--labels",
        metavar="A,B,...",
        help="comma-separated names of the runs, one per RUN_DIR (default: the directory names)",
    )
    p.add_argument(
        "--error-scale",
        choices=("auto", "linear", "log"),
        default="auto",
        help="y axis of compare_error.png (auto: log when the errors differ by more than 20x)",
    )
    _figure_options(p)
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "analyze",
        help="figures and a summary table of a campaign's results",
        description="Read DIR/results.parquet and DIR/campaign.json (the --out of `ftcontrol "
        "campaign`) and write into --out (default DIR/analysis): fault_tolerance_map.png (per "
        "joint, how much of the workspace survives a lock, with the runs' post-fault errors), "
        "lock_angle_map.png (which lock angles hurt), distributions.png (detection, recovery, "
        "post-fault error and reachable path by fault type and controller) and summary.md (the "
        "table, also printed). The maps are skipped when the campaign has no lock runs.",
    )
    p.add_argument("dir", metavar="DIR", help="output directory of `ftcontrol campaign`")
    p.add_argument("--out", help="where to write (default: DIR/analysis)")
    _figure_options(p)
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser(
        "equip",
        help="what ftcontrol adds to a plain arm MJCF (drives, encoders, locks, tool site)",
        description="Read an arm MJCF as model collections ship it and report the arm chain "
        "and what equipping it adds, welds, removes and replaces (the file is not written). A "
        "scenario uses the same options in its [equip] table.",
    )
    p.add_argument("model", metavar="MJCF", help="the arm (or scene) file")
    p.add_argument("--tool", help="site or body of the tool point (default: end_effector site)")
    p.add_argument(
        "--torque-limit",
        type=float,
        help="joint torque limit [N·m] of a joint whose file gives none",
    )
    p.set_defaults(func=_cmd_equip)
    return parser


def _cmd_equip(args: argparse.Namespace) -> int:
    from ftcontrol.arm import resolve_model_path
    from ftcontrol.equip import equip

    if args.torque_limit is not None and not 0 < args.torque_limit < math.inf:
        raise ConfigError(
            f"--torque-limit must be a positive, finite torque [N·m], got {args.torque_limit}"
        )
    done = equip(
        resolve_model_path(args.model), tool=args.tool, default_torque_limit=args.torque_limit
    )
    print(done.report.to_text())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ftcontrol`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    with _Interrupts(args.command):
        try:
            return int(args.func(args))
        except KeyboardInterrupt as exc:  # wherever it landed: its cleanup has run
            print(f"ftcontrol {args.command}: interrupted ({_signal_name(exc)})", file=sys.stderr)
            return interrupt_status(exc)
        except OutputError as exc:  # the work was done; an output is missing
            print(f"ftcontrol {args.command}: error: {exc}", file=sys.stderr)
            return 1
        except FtcontrolError as exc:
            print(f"ftcontrol {args.command}: error: {exc}", file=sys.stderr)
            # a run that failed in a step (its result computed) failed; anything else: refused
            return 1 if getattr(exc, "result", None) is not None else 2


if __name__ == "__main__":
    sys.exit(main())
