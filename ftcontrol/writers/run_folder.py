"""The folder of one run (``ftcontrol run --out DIR``): every output, in the order that keeps
what was computed, the slow ones (figures, recording) drawn by worker processes meanwhile.

:func:`write_run` writes the resolved scenario, ``result.npz`` (first: whatever fails later,
the whole result is kept), ``metrics.json``, the time series, the figures and the recording.
With :class:`OutputWorkers` started before the simulation, two forked processes import
matplotlib and rerun while the simulation runs on the other core, then draw the figures and
write the recording while this process writes the data files: the same files, byte for byte
the same figures, in less wall time.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
import warnings
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from ftcontrol.result import SimResult
from ftcontrol.writers.viewer import VIEWER_TIMEOUT_S

#: Files of a run folder besides the figures (which go in ``figures/``).
RUN_FILES = (
    "scenario.toml",
    "result.npz",
    "metrics.json",
    "timeseries.parquet",
    "timeseries.csv",
    "recording.rrd",
)


def atomically(out: Path, path: Path, write: Callable[[Path], Any]) -> Path:
    """``write(part)`` to ``<path>.part``, then renamed and recorded in ``out``'s manifest
    (:func:`ftcontrol.writers.manifest.write_atomically`): a run killed meanwhile leaves the
    previous file or none, never a truncated one."""
    from ftcontrol.writers import manifest

    return manifest.write_atomically(out, path, write)


def _save_npz(result: SimResult, part: Path) -> None:
    with open(part, "wb") as f:  # a file object: numpy would add ".npz" to the name
        result.save(f)


def _warm(modules: tuple[str, ...]) -> None:
    """Import ``modules`` in a worker and draw a small figure with text and mathtext (font
    and parser caches), while the parent simulates."""
    import importlib
    import io

    for name in modules:
        importlib.import_module(name)
    if "ftcontrol.writers.plots" in modules:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(2, 1), dpi=50)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.plot([0, 1], [0, 1], label=r"$q_d$ [rad]")
        ax.set_title("(a)", loc="left", fontweight="bold")
        ax.legend()
        fig.savefig(io.BytesIO(), format="png")


def _child_signals() -> None:
    """In a forked child: Ctrl-C is the parent's to handle (a terminal sends it to the whole
    process group; the parent then shuts the child down, and a child's KeyboardInterrupt
    would print a traceback), SIGTERM ends it at once, and the parent's wakeup fd
    (``ftcontrol.cli``'s watchdog) is not written by the child's signals."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.set_wakeup_fd(-1)


def figure_part(name: str) -> str:
    """The name a figure is drawn to before its rename: ``figures/joints.part.png`` (the
    suffix stays the format's, which the plotting reads)."""
    stem, dot, fmt = name.rpartition(".")
    return f"{stem}.part{dot}{fmt}"


def _draw(result: SimResult, out_dir: Path, names: tuple[str, ...], fmt: str, dpi: float):
    """Draw the named figures (:data:`~ftcontrol.writers.formats.RUN_FIGURES`) into
    ``out_dir``, each to :func:`figure_part`'s name and then renamed: a run killed meanwhile
    leaves no truncated figure."""
    from ftcontrol.result import check_result
    from ftcontrol.writers.formats import check_format
    from ftcontrol.writers.plots import FIGURES

    check_result(result, "write_figures", min_rows=1)
    check_format(fmt, dpi)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        path = out_dir / f"{name}.{fmt}"
        part = out_dir / figure_part(path.name)
        try:
            FIGURES[name](result, part, dpi)
            os.replace(part, path)
        except BaseException:
            part.unlink(missing_ok=True)
            raise
        paths.append(path)
    return paths


def _record(result: SimResult, path: Path) -> Path | None:
    from ftcontrol.writers.rerun_writer import write_recording

    return write_recording(result, path)


def _stream(conn: Any, result: SimResult, spawn: bool, connect: str | None, timeout: float):
    """In a child: stream ``result`` to the viewer(s), then send back None or the error."""
    _child_signals()
    try:
        _stream_here(result, spawn, connect, timeout)
    except BaseException as exc:
        conn.send(f"{type(exc).__name__}: {exc}")
    else:
        conn.send(None)
    finally:
        conn.close()


class ViewerStream:
    """The stream of a run to a rerun viewer (``spawn``, ``connect``), from a child process
    that is ended at a deadline: rerun waits without end on a peer that accepted the
    connection and stopped answering, and a thread stuck there could not be stopped.

    Where the platform has no ``fork``, the stream runs in this process, bounded only by
    rerun's own flush timeout.
    """

    #: What rerun's disconnect may take after a flush that timed out [s].
    _GRACE = 5.0

    def __init__(
        self, result: SimResult, *, spawn: bool, connect: str | None, timeout: float
    ) -> None:
        self.timeout = timeout
        self.deadline = time.monotonic() + timeout
        self.error: str | None = None
        self.proc: Any = None
        if "fork" not in multiprocessing.get_all_start_methods():
            try:
                _stream_here(result, spawn, connect, timeout)
            except RuntimeError as exc:
                self.error = str(exc)
            return
        ctx = multiprocessing.get_context("fork")
        self.conn, child = ctx.Pipe(duplex=False)
        with warnings.catch_warnings():  # see OutputWorkers: the child only sends
            warnings.simplefilter("ignore", DeprecationWarning)
            self.proc = ctx.Process(
                target=_stream, args=(child, result, spawn, connect, timeout), daemon=True
            )
            self.proc.start()
        child.close()

    def pending(self) -> bool:
        """Whether the child has not answered yet."""
        return self.proc is not None and not self.conn.poll(0)

    def left(self) -> float:
        """Seconds [s] :meth:`wait` may still take."""
        return max(self.deadline + self._GRACE - time.monotonic(), 0.0)

    def wait(self) -> str | None:
        """Wait for the stream until the deadline (``timeout`` after it began, and a few
        seconds for rerun to disconnect); None when the viewer took it, else why not."""
        if self.proc is None:
            return self.error
        try:
            answered = self.conn.poll(self.left())
            error = self.conn.recv() if answered else None
        except EOFError:  # the child died without a word
            answered, error = True, f"the streaming process ended (exit {self.proc.exitcode})"
        if not answered:
            error = f"the viewer did not take the data within {self.timeout:g} s"
            self.proc.kill()
        self.proc.join(1.0)
        self.conn.close()
        return error


def _stream_here(result: SimResult, spawn: bool, connect: str | None, timeout: float) -> None:
    from ftcontrol.writers.rerun_writer import write_recording

    write_recording(result, None, spawn=spawn, connect=connect, flush_timeout=timeout)


class OutputWorkers:
    """Two worker processes for a run's figures and recording, started before it simulates.

    ``fork`` children of this process (where the platform has no ``fork``, or ``jobs`` < 2,
    :attr:`enabled` is false and :func:`write_run` writes everything itself). Use as a
    context manager: leaving it shuts the workers down.
    """

    def __init__(self, figures: bool = True, recording: bool = True, jobs: int = 2) -> None:
        self.pools: list[ProcessPoolExecutor] = []
        want = figures or recording
        if not want or jobs < 2 or "fork" not in multiprocessing.get_all_start_methods():
            return
        ctx = multiprocessing.get_context("fork")
        # one pool per worker, so that each warms up the imports its own tasks need
        warm = (
            ("ftcontrol.writers.plots",),
            (
                ("ftcontrol.writers.rerun_writer", "ftcontrol.writers.plots")
                if recording
                else ("ftcontrol.writers.plots",)
            ),
        )
        with warnings.catch_warnings():
            # Python >= 3.12 warns of fork() in a process with threads (numpy's BLAS pool
            # here); the children only import and draw, without BLAS threads or locks held
            warnings.simplefilter("ignore", DeprecationWarning)
            for modules in warm:
                pool = ProcessPoolExecutor(
                    max_workers=1, mp_context=ctx, initializer=_child_signals
                )
                pool.submit(_warm, modules)
                self.pools.append(pool)

    @property
    def enabled(self) -> bool:
        return bool(self.pools)

    def submit(self, k: int, fn: Callable[..., Any], *args: Any) -> Future:
        return self.pools[k % len(self.pools)].submit(fn, *args)

    def close(self) -> None:
        for pool in self.pools:
            pool.shutdown(wait=True, cancel_futures=True)
        self.pools = []

    def __enter__(self) -> OutputWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_run(
    result: SimResult,
    out: Path,
    scenario_data: dict | None,
    *,
    rerun: bool = True,
    spawn: bool = False,
    connect: str | None = None,
    csv: bool = False,
    fig_format: str = "png",
    dpi: float | None = None,
    figures: bool = True,
    report: Callable[[str], None] | None = None,
    workers: OutputWorkers | None = None,
    viewer_timeout: float = VIEWER_TIMEOUT_S,
) -> list[Path]:
    """Every output of a run: the resolved scenario (every key with its value, defaults
    included: :meth:`Scenario.to_data`; the folder runs again on its own), result, metrics,
    time series (Parquet with units; also CSV with ``csv``), figures (unless ``figures`` is
    false), rerun recording (``rerun``; ``spawn``/``connect`` also stream it to a viewer).

    ``report`` gets a line as each output starts (progress). With ``workers`` (enabled), the
    figures and the file recording are written by them, concurrently with the data files.
    The stream to a viewer (``spawn``, ``connect``) goes from a child process of its own,
    ended after ``viewer_timeout`` seconds [s] (:class:`ViewerStream`); the file is written
    apart from it, whole whatever the viewer does. A result without rows (a run that failed
    at its first step) has no figures, recording or stream: ``report`` gets one line saying
    so, and the data files are written all the same.

    Every file is written under a temporary name and renamed when whole, both names
    recorded in ``out``'s manifest first: a run killed or interrupted at any point leaves
    whole files and ``.part`` files, all of them ftcontrol's (``--overwrite`` removes them).

    Returns:
        The files written, in the order above.

    Raises:
        OutputError: A figure, the recording or the stream failed (the message names what is
            missing and what was written).
    """
    from ftcontrol.metrics import write_metrics
    from ftcontrol.scenario import dump_toml
    from ftcontrol.writers.formats import DPI, RUN_FIGURES
    from ftcontrol.writers.timeseries import write_timeseries_csv, write_timeseries_parquet

    def step(what: str) -> None:
        if report is not None:
            report(f"writing {what}")

    from ftcontrol.writers import manifest

    dpi = dpi or DPI
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if len(result.t) == 0:  # nothing to draw or replay: say so once, write the data files
        wanted = {
            "figures/": figures,
            "recording.rrd": rerun,
            "the stream to the rerun viewer": spawn or connect is not None,
        }
        skipped = [what for what, on in wanted.items() if on]
        if skipped and report is not None:
            report(
                f"skipping {', '.join(skipped)}: the result has no rows (the run stopped at "
                "its first step)"
            )
        figures = rerun = spawn = False
        connect = None

    def claim(*names: str) -> None:  # recorded before they exist: a kill leaves them ours
        manifest.record(out, [out / n for n in names], hashed=False)

    def release(*names: str) -> None:  # what is not there (renamed, removed) is not listed
        manifest.forget(out, [n for n in names if not (out / n).exists()])

    if scenario_data is not None:
        text = dump_toml(scenario_data)
        written.append(atomically(out, out / "scenario.toml", lambda p: p.write_text(text)))
    step("result.npz")  # the whole result first: what was computed is kept
    written.append(atomically(out, out / "result.npz", lambda p: _save_npz(result, p)))
    pool = workers if workers is not None and workers.enabled else None
    stream = None
    if spawn or connect is not None:  # first: its child forks before this process uses rerun
        step(f"the stream to the rerun viewer (in a child process, at most {viewer_timeout:g} s)")
        stream = ViewerStream(result, spawn=spawn, connect=connect, timeout=viewer_timeout)
    # the figures and the recording, each a task: (what, its files' names, function, args);
    # each figure one, handed out to the workers as they come free (their costs differ by
    # 4x); the worker that imported rerun starts with the recording
    tasks: list[tuple[str, tuple[str, ...], Callable[..., Any], tuple[Any, ...]]] = []
    if figures:
        for name in RUN_FIGURES:
            what = f"figures/{name}.{fig_format}"
            args = (result, out / "figures", (name,), fig_format, dpi)
            tasks.append((what, (what, figure_part(what)), _draw, args))
    if rerun:  # rerun writes recording.rrd.part, then renames it
        rec = ("recording.rrd", ("recording.rrd", "recording.rrd.part"), _record,
               (result, out / "recording.rrd"))  # fmt: skip
        tasks.insert(min(1, len(tasks)) if pool is not None else len(tasks), rec)
    for _, names, _, _ in tasks:
        claim(*names)
    failures: list[tuple[str, BaseException]] = []
    done: dict[str, list[Path]] = {}

    def finished(what: str, names: tuple[str, ...], paths: Any) -> None:
        done[what] = [p for p in (paths if isinstance(paths, list) else [paths]) if p]
        manifest.record(out, done[what])  # now, hashed: a run killed later leaves it ours
        release(*names)

    running: dict[Future, tuple[int, str, tuple[str, ...]]] = {}
    order = [what for what, _, _, _ in tasks]
    queue = list(tasks) if pool is not None else []

    def hand_out(k: int) -> None:
        if queue and pool is not None:
            what, names, fn, args = queue.pop(0)
            running[pool.submit(k, fn, *args)] = (k, what, names)

    if pool is not None:
        if figures:
            step(f"figures/*.{fig_format} (in 2 worker processes)")
        if rerun:
            step("recording.rrd (in a worker process)")
        for k in range(2):
            hand_out(k)
    step("metrics.json")
    written.append(atomically(out, out / "metrics.json", lambda p: write_metrics(result, p)))
    step("timeseries.parquet")
    parquet = out / "timeseries.parquet"
    written.append(atomically(out, parquet, lambda p: write_timeseries_parquet(result, p)))
    if csv:
        step("timeseries.csv")
        csv_path = out / "timeseries.csv"
        written.append(atomically(out, csv_path, lambda p: write_timeseries_csv(result, p)))
    if pool is None:
        if figures:
            step(f"figures/*.{fig_format}")
        for what, names, fn, args in tasks:
            if fn is _record:
                step("recording.rrd")
            try:
                finished(what, names, fn(*args))
            except (RuntimeError, ValueError, OSError) as exc:  # e.g. rerun disabled (RERUN=off)
                failures.append((what, exc))
                release(*names)
    while running:
        ready, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in ready:
            k, what, names = running.pop(future)
            try:
                paths = future.result()
            except Exception as exc:  # reported below, with what is missing
                failures.append((what, exc))
                release(*names)
            else:
                finished(what, names, paths)
            hand_out(k)
    for what in order:  # in a fixed order, whichever worker finished first
        written.extend(done.get(what, []))
    if stream is not None:
        if stream.pending():
            step(f"waiting for the rerun viewer to take the data (at most {stream.left():.0f} s)")
        error = stream.wait()
        if error is not None:
            failures.append(("the stream to the rerun viewer", RuntimeError(error)))
    if failures:
        from ftcontrol.errors import OutputError

        missing = ", ".join(w for w, _ in failures)
        kept = ", ".join(p.relative_to(out).as_posix() for p in written)
        raise OutputError(
            f"could not write {missing}: {failures[0][1]} (written: {kept})"
        ) from failures[0][1]
    return written
