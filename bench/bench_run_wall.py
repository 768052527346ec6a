"""Wall time of ``ftcontrol run`` with every output, as a user runs it (a fresh process each
time, the Numba cache warm), the variants interleaved so that they see the same machine.

    .venv/bin/python bench/bench_run_wall.py [SCENARIO] [--repeats 7]

Variants: all outputs with the figures and the recording in two worker processes (the
default), all outputs in one process (``--output-jobs 1``), and without figures
(``--no-figures``). Prints the median and range of each and the ratios of the medians.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FTCONTROL = Path(sys.executable).parent / "ftcontrol"

VARIANTS: dict[str, tuple[str, ...]] = {
    "all outputs, 2 worker processes": (),
    "all outputs, one process": ("--output-jobs", "1"),
    "no figures": ("--no-figures",),
}


def _once(scenario: str, out: Path, extra: tuple[str, ...]) -> float:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    subprocess.run(
        [str(FTCONTROL), "run", scenario, "--out", str(out), *extra],
        cwd=ROOT,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=600,
    )
    return time.perf_counter() - t0


def measure(
    scenario: str = "scenarios/scara_nominal.toml", repeats: int = 7
) -> dict[str, list[float]]:
    """Wall times [s] of each variant, ``repeats`` each, interleaved (after one warm-up run
    that fills the Numba cache)."""
    times: dict[str, list[float]] = {name: [] for name in VARIANTS}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        _once(scenario, out, ())
        for _ in range(repeats):
            for name, extra in VARIANTS.items():
                times[name].append(_once(scenario, out, extra))
    return times


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default="scenarios/scara_nominal.toml")
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    times = measure(args.scenario, args.repeats)
    first = statistics.median(next(iter(times.values())))
    print(f"`ftcontrol run {args.scenario}` wall time, median of {args.repeats} (range):")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(
            f"  {name:34s} {med:5.2f} s ({min(ts):.2f}–{max(ts):.2f}), {med / first:.2f}× the first"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
