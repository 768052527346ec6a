"""The fault benchmark: many seeded, randomised runs that score a controller, a detector and a
supervisor, each faulty draw paired with the same draw without its faults.

* :mod:`ftcontrol.benchmark.draws`: what each run draws (arm, trajectory, fault, masses,
  payload, noise, control period) from the seed;
* :mod:`ftcontrol.benchmark.runs`: the runs as a campaign, and the paired run (the faulty draw
  and its fault-free twin) that each campaign task executes;
* :mod:`ftcontrol.benchmark.oracle`: when each injected fault became visible in the plant's own
  signals (the truth), and whether a stop was needed;
* :mod:`ftcontrol.benchmark.score`: each run's outcome, and the score over the runs;
* :mod:`ftcontrol.benchmark.stats`: two benchmark folders of the same seed compared run by run,
  with bootstrap confidence intervals.
"""

from ftcontrol.benchmark import stats
from ftcontrol.benchmark.draws import (
    BASES,
    DEFAULT_RUNS,
    FAULT_FREE,
    draw_scenario,
    scenarios_dir,
)
from ftcontrol.benchmark.runs import benchmark_runs
from ftcontrol.benchmark.score import score, score_onset, score_table, score_table_onset

__all__ = [
    "BASES",
    "DEFAULT_RUNS",
    "FAULT_FREE",
    "benchmark_runs",
    "draw_scenario",
    "scenarios_dir",
    "score",
    "score_onset",
    "score_table",
    "score_table_onset",
    "stats",
]
