"""Figure formats and resolution, and the names of the files the writers write: what the
command line checks and cleans up before anything runs, without importing matplotlib (the
figure writers import it; the parser and ``--overwrite`` must not)."""

from __future__ import annotations

import math
from collections.abc import Sequence

#: Figure formats: raster PNG, vector PDF and SVG.
FORMATS = ("png", "pdf", "svg")
#: Default resolution of PNG figures [dots/inch].
DPI = 120
#: Resolutions accepted [dots/inch].
DPI_RANGE = (10, 1200)


def check_format(fmt: str, dpi: float) -> None:
    """ValueError naming the format or resolution and what is allowed."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r} is not one of {', '.join(FORMATS)}")
    lo, hi = DPI_RANGE
    if not (isinstance(dpi, int | float) and math.isfinite(dpi) and lo <= dpi <= hi):
        raise ValueError(f"figure resolution {dpi!r} dpi: give {lo} to {hi}")


def with_format(names: Sequence[str], fmt: str) -> list[str]:
    """File names with a figure's ``.png`` replaced by ``.fmt`` (other files unchanged)."""
    return [n[: -len(".png")] + f".{fmt}" if n.endswith(".png") else n for n in names]


#: The figures of a run (``figures/<name>.<fmt>``), in the order they are drawn
#: (:data:`ftcontrol.writers.plots.FIGURES` draws them).
RUN_FIGURES = ("joints", "cartesian", "torques", "parameters", "residuals")
#: Files written by :func:`ftcontrol.writers.compare.write_comparison` (figures as ``.png``).
COMPARE_FILES = (
    "compare_cartesian.png",
    "compare_error.png",
    "compare_joints.png",
    "compare_torques.png",
    "comparison.md",
)
#: Files written by :func:`ftcontrol.writers.analysis.write_analysis` (figures as ``.png``).
ANALYSIS_FILES = (
    "fault_tolerance_map.png",
    "lock_angle_map.png",
    "distributions.png",
    "summary.md",
)
