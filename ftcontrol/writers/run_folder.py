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


def _draw(result: SimResult, out_dir: Path, names: tuple[str, ...], fmt: str, dpi: float):
    """Draw the named figures (:data:`~ftcontrol.writers.formats.RUN_FIGURES`) into
    ``out_dir``."""
    from ftcontrol.writers.plots import write_figures

    return write_figures(result, out_dir, fmt, dpi, only=names)


def _record(result: SimResult, path: Path) -> Path | None:
    from ftcontrol.writers.rerun_writer import write_recording

    return write_recording(result, path)


def _stream(conn: Any, result: SimResult, spawn: bool, connect: str | None, timeout: float):
    """In a child: stream ``result`` to the viewer(s), then send back None or the error."""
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
                pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx)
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
    apart from it, whole whatever the viewer does.

    Returns:
        The files written, in the order above.
    """
    from ftcontrol.metrics import write_metrics
    from ftcontrol.scenario import dump_toml
    from ftcontrol.writers.formats import DPI
    from ftcontrol.writers.timeseries import write_timeseries_csv, write_timeseries_parquet

    def step(what: str) -> None:
        if report is not None:
            report(f"writing {what}")

    from ftcontrol.writers import manifest

    dpi = dpi or DPI
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def keep(*paths: Path) -> None:  # recorded as each is whole: --overwrite may remove it
        written.extend(paths)
        manifest.record(out, paths)

    def part(name: str) -> None:  # a .part written outside atomically: recorded first
        manifest.record(out, [out / f"{name}.part"], hashed=False)

    if scenario_data is not None:
        text = dump_toml(scenario_data)
        written.append(atomically(out, out / "scenario.toml", lambda p: p.write_text(text)))
    step("result.npz")  # the whole result first: what was computed is kept
    written.append(atomically(out, out / "result.npz", lambda p: _save_npz(result, p)))
    pool = workers if workers is not None and workers.enabled else None
    record_here = rerun and pool is None
    stream = None
    if spawn or connect is not None:  # first: its child forks before this process uses rerun
        step(f"the stream to the rerun viewer (in a child process, at most {viewer_timeout:g} s)")
        stream = ViewerStream(result, spawn=spawn, connect=connect, timeout=viewer_timeout)
    # tasks for the workers, each figure one, handed out as workers come free (their costs
    # differ by 4x); the one that imported rerun starts with the recording
    queue: list[tuple[str, Callable[..., Any], tuple[Any, ...]]] = []
    if pool is not None and figures:
        from ftcontrol.writers.formats import RUN_FIGURES

        step(f"figures/*.{fig_format} (in 2 worker processes)")
        for name in RUN_FIGURES:
            args = (result, out / "figures", (name,), fig_format, dpi)
            queue.append((f"figures/{name}.{fig_format}", _draw, args))
    if rerun:
        part("recording.rrd")  # rerun writes recording.rrd.part, then renames it
    if pool is not None and rerun:
        step("recording.rrd (in a worker process)")
        queue.insert(
            min(1, len(queue)), ("recording.rrd", _record, (result, out / "recording.rrd"))
        )
    running: dict[Future, tuple[int, str]] = {}
    order = [what for what, _, _ in queue]

    def hand_out(k: int) -> None:
        if queue and pool is not None:
            what, fn, args = queue.pop(0)
            running[pool.submit(k, fn, *args)] = (k, what)

    for k in range(2 if pool is not None else 0):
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
    if figures and pool is None:
        from ftcontrol.writers.plots import write_figures

        step(f"figures/*.{fig_format}")
        keep(*write_figures(result, out / "figures", fig_format, dpi))
    failures: list[tuple[str, BaseException]] = []
    if record_here:
        from ftcontrol.writers.rerun_writer import write_recording

        step("recording.rrd")
        try:
            keep(write_recording(result, out / "recording.rrd"))
        except RuntimeError as exc:  # rerun disabled (RERUN=off)
            failures.append(("recording.rrd", exc))
    done: dict[str, list[Path]] = {}
    while running:
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in finished:
            k, what = running.pop(future)
            try:
                paths = future.result()
            except Exception as exc:  # reported below, with what is missing
                failures.append((what, exc))
            else:
                done[what] = [p for p in (paths if isinstance(paths, list) else [paths]) if p]
                manifest.record(out, done[what])  # now: a run killed later leaves it ours
            hand_out(k)
    for what in order:  # in a fixed order, whichever worker finished first
        written.extend(done.get(what, []))
    if rerun:
        manifest.forget(out, ["recording.rrd.part"])  # renamed, or removed on failure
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
