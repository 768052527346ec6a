"""Campaign throughput: runs per second sequentially, on the local pool, on a Dask LocalCluster.

    .venv/bin/python bench/bench_campaign.py [--runs N] [--workers W]

N runs of the nominal SCARA scenario (3 s simulated each, different seeds) are run

* sequentially, in this process (:func:`ftcontrol.campaign.run_one` in a loop), and on a pool
  of one worker process;
* on the local process pool with W workers (:func:`ftcontrol.campaign.run_campaign`);
* on a Dask ``LocalCluster`` of W single-threaded worker processes (``--scheduler``).

Each pool and cluster path runs a campaign of N and one of 2N runs; the difference over N is
its time per run at steady state (the start-up of the pool, the connection to the scheduler and
the table's compaction cancel), and the rest is its fixed cost. Parallel efficiency = (time per
run of the one-worker pool) / (time per run of W workers) / W: the same measurement on both
sides (a run in this process measured up to 20 % slower than in a worker, which made the
efficiency read above 100 %). The Dask overhead per run is its time per run minus the pool's,
against the one-worker time per run. This is a benchmark, not a test: nothing here asserts a
time.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ftcontrol.campaign import load_campaign, run_campaign, run_one

ROOT = Path(__file__).resolve().parents[1]


def _campaign(tmp: Path, runs: int, offset: int) -> Path:
    path = tmp / f"bench{offset}.toml"
    seeds = ", ".join(str(offset + i) for i in range(runs))
    path.write_text(
        f'name = "bench{offset}"\nbase = "{ROOT / "scenarios" / "scara_nominal.toml"}"\n'
        f"max_runs = {runs}\n[grid]\nseed = [{seeds}]\n"
    )
    return path


@dataclass(frozen=True)
class PathTiming:
    """One path's throughput (:func:`measure`).

    Attributes:
        name: The path (``in this process``, ``pool, 1 worker``, ``pool, W workers``,
            ``Dask, profiler on|off``).
        per_run: Time per run at steady state [s] (the slope between N and 2N runs; in this
            process: the N runs' time over N).
        small: Wall time of the N-run campaign [s] (nan in this process).
        fixed: Fixed cost [s]: the N-run campaign less N runs at steady state (nan in this
            process).
        efficiency: Parallel efficiency [-] against the one-worker pool (None for one worker
            and in this process).
        overhead: Time per run beyond the pool's [s] (Dask only, else None).
    """

    name: str
    per_run: float
    small: float
    fixed: float
    efficiency: float | None = None
    overhead: float | None = None


def measure(runs: int = 40, workers: int | None = None) -> list[PathTiming]:
    """Time ``runs`` and ``2 runs`` runs of ``scara_nominal`` on every path (see the module's
    docstring): in this process, the local pool of 1 and of ``workers`` workers (default every
    core), and a Dask ``LocalCluster`` with its profiler on and off."""
    n, w = runs, workers or os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        small = load_campaign(_campaign(tmp, n, 1000))
        big = load_campaign(_campaign(tmp, 2 * n, 5000))

        run_one(small.runs[0])  # warm: kernel compiled or loaded, model compiled
        start = time.perf_counter()
        for r in small.runs:
            run_one(r)
        seq = time.perf_counter() - start

        def timed(campaign, out, **kw) -> float:
            start = time.perf_counter()
            run_campaign(campaign, tmp / out, **kw)
            return time.perf_counter() - start

        one_small = timed(small, "one_s", jobs=1)
        one_big = timed(big, "one_b", jobs=1)
        pool_small = timed(small, "pool_s", jobs=w)
        pool_big = timed(big, "pool_b", jobs=w)

        import dask
        from distributed import LocalCluster

        dask_times = {}
        for profiler in (True, False):
            # Dask's statistical profiler samples every worker thread every 10 ms; a run holds
            # the GIL in MuJoCo's Python callback, so the sampling slows it (see the README).
            # The workers are new processes: the setting reaches them through the environment
            os.environ["DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED"] = str(profiler)
            with (
                dask.config.set({"distributed.worker.profile.enabled": profiler}),
                LocalCluster(
                    n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0"
                ) as cluster,
            ):
                addr = cluster.scheduler_address
                warm = load_campaign(_campaign(tmp, n, 9000 + 1000 * profiler))
                timed(warm, f"dask_warm{profiler}", scheduler=addr)
                dask_times[profiler] = (
                    timed(small, f"dask_s{profiler}", scheduler=addr),
                    timed(big, f"dask_b{profiler}", scheduler=addr),
                )

    per_run = (one_big - one_small) / n  # the slope: start-up cancels
    pool_run = (pool_big - pool_small) / n
    nan = float("nan")
    out = [
        PathTiming("in this process", seq / n, nan, nan),
        PathTiming("pool, 1 worker", per_run, one_small, one_small - n * per_run),
        PathTiming(
            f"pool, {w} workers",
            pool_run,
            pool_small,
            pool_small - n * pool_run,
            efficiency=per_run / pool_run / w,
        ),
    ]
    for profiler, (d_small, d_big) in dask_times.items():
        run = (d_big - d_small) / n
        out.append(
            PathTiming(
                f"Dask, profiler {'on' if profiler else 'off'}",
                run,
                d_small,
                d_small - n * run,
                efficiency=per_run / run / w,
                overhead=run - pool_run,
            )
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    n, w = args.runs, args.workers
    paths = measure(n, w)
    seq = paths[0].per_run * n
    print(f"scara_nominal runs (3 s simulated each), {w} workers on {os.cpu_count()} cores")
    print(
        f"  in this process, {n} runs: {seq:.2f} s, {n / seq:.1f} runs/s, "
        f"{1e3 * seq / n:.1f} ms a run"
    )
    for p in paths[1:]:
        efficiency = (
            "" if p.efficiency is None else f", parallel efficiency {100 * p.efficiency:5.1f} %"
        )
        print(
            f"  {p.name:18s} {n} runs {p.small:5.2f} s, {2 * n} runs "
            f"{(p.small + n * p.per_run):5.2f} s: {1e3 * p.per_run:5.1f} ms a run "
            f"({1 / p.per_run:5.1f} runs/s){efficiency}, fixed cost {p.fixed:4.2f} s"
        )
        if p.overhead is not None:
            print(
                f"    overhead per run against the pool: {1e3 * p.overhead:+.1f} ms = "
                f"{100 * p.overhead / paths[1].per_run:+.1f} % of a run"
            )


if __name__ == "__main__":
    main()
