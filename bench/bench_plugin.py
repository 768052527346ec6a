"""Per-step cost of a plug-in controller: native (Numba) against pure Python, in one process.

    .venv/bin/python bench/bench_plugin.py [--repeats N]

On ``scara_nominal``: the bundled adaptive law (native callback), the example sliding-mode
plug-in (Numba: native callback), two Numba controllers that only write zero torques, one
reading no signal and one reading five (q, v, q_ref, qd_ref, qdd_ref: the price of the copies
a hook's inputs are), and two pure-Python controllers — one that only writes zero torques (the
cost of the Python path itself) and the example PD with a numpy feed-forward. Median of the
repeats; a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from numba import njit  # noqa: E402

from ftcontrol.blocks import Controller  # noqa: E402
from ftcontrol.scenario import load_scenario, parse_scenario, read_scenario_data  # noqa: E402
from ftcontrol.sim import prepare, run  # noqa: E402


class Zero(Controller):
    """A pure-Python controller that does nothing but write zero torques."""

    def compute(self, clock, inp, state, params, out) -> None:
        out.tau[:] = 0.0


@njit(cache=True)
def _zero(clock, inp, state, params, out):
    for j in range(out.tau.shape[0]):
        out.tau[j] = 0.0


class NativeZero(Controller):
    """A Numba controller that writes zero torques and reads nothing."""

    compute = staticmethod(_zero)


class NativeZeroReads5(NativeZero):
    """The same, declaring five inputs (copied in before every call, read by nothing)."""

    reads = {"compute": ("q", "v", "q_ref", "qd_ref", "qdd_ref")}  # noqa: RUF012


def _per_step(sc, make=None, repeats: int = 7) -> tuple[float, bool]:
    times = []
    for _ in range(repeats + 1):  # the first compiles or loads
        loop = prepare(sc, controller=make)
        r = run(loop)
        times.append(r.wall_time / loop.steps)
    return statistics.median(times[1:]), loop.native


#: The cases, in order: (name, scenario file under the repository, controller factory name).
CASES = (
    ("bundled adaptive", "scenarios/scara_nominal.toml", None),
    ("sliding mode (Numba plug-in)", "examples/scara_sliding_mode.toml", None),
    ("zero torque (Numba), no input", "scenarios/scara_nominal.toml", "native0"),
    ("zero torque (Numba), 5 inputs", "scenarios/scara_nominal.toml", "native5"),
    ("zero torque (Python plug-in)", "scenarios/scara_nominal.toml", "zero"),
    ("PD + feed-forward (Python, numpy)", "examples/scara_python_pd.toml", None),
)


def measure(repeats: int = 7, duration: float | None = None) -> list[tuple[str, float, bool]]:
    """Each case of :data:`CASES`: (name, cost per physics step [s], native callback); with
    ``duration`` [s], each scenario run that long instead (a smoke run)."""
    out = []
    for name, path, make in CASES:
        cls = {"zero": Zero, "native0": NativeZero, "native5": NativeZeroReads5}.get(make)
        factory = None if cls is None else (lambda nom, c=cls: c(nom, {}))
        sc = load_scenario(ROOT / path)
        if duration is not None:
            data = read_scenario_data(ROOT / path) | {"duration": duration}
            sc = parse_scenario(data, sc.name)
        t, native = _per_step(sc, factory, repeats)
        out.append((name, t, native))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--duration", type=float, help="run each scenario this long [s] (a smoke run)")
    a = ap.parse_args()
    cases = measure(a.repeats, a.duration)
    ref = cases[0][1]
    for name, t, native in cases:
        path = "native" if native else "Python"
        print(
            f"  {name:36s} {t * 1e6:7.2f} µs/step  {t / ref:5.2f}× the bundled  ({path} callback)"
        )


if __name__ == "__main__":
    main()
