"""Per-step cost of a plug-in controller: native (Numba) against pure Python, in one process.

    .venv/bin/python bench/bench_plugin.py [--repeats N]

On ``scara_nominal``: the bundled adaptive law (native callback), the example sliding-mode
plug-in (Numba: native callback), and two pure-Python controllers — one that only writes zero
torques (the cost of the Python path itself) and the example PD with a numpy feed-forward.
Median of the repeats; a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ftcontrol.blocks import Controller  # noqa: E402
from ftcontrol.scenario import load_scenario  # noqa: E402
from ftcontrol.sim import prepare, run  # noqa: E402


class Zero(Controller):
    """A pure-Python controller that does nothing but write zero torques."""

    def compute(self, k, t, q, v, q_ref, qd_ref, qdd_ref, state, tau) -> None:
        tau[:] = 0.0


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
    ("zero torque (Python plug-in)", "scenarios/scara_nominal.toml", "zero"),
    ("PD + feed-forward (Python, numpy)", "examples/scara_python_pd.toml", None),
)


def measure(repeats: int = 7) -> list[tuple[str, float, bool]]:
    """Each case of :data:`CASES`: (name, cost per physics step [s], native callback)."""
    out = []
    for name, path, make in CASES:
        factory = (lambda nom: Zero(nom, {})) if make == "zero" else None
        t, native = _per_step(load_scenario(ROOT / path), factory, repeats)
        out.append((name, t, native))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    cases = measure(a.repeats)
    ref = cases[0][1]
    for name, t, native in cases:
        path = "native" if native else "Python"
        print(
            f"  {name:36s} {t * 1e6:7.2f} µs/step  {t / ref:5.2f}× the bundled  ({path} callback)"
        )


if __name__ == "__main__":
    main()
