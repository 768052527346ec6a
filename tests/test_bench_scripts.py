"""The measurement scripts of ``bench/`` run at this commit (what they measure is not asserted
here, except where a script computes a bound with a known structure)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).parents[1] / "bench"


def _run(*args: str) -> str:
    done = subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=600, cwd=BENCH.parent
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.parametrize("script", ["bench_closed_loop.py", "bench_plugin.py"])
def test_the_timing_scripts_run(script: str) -> None:
    """Each runs end to end (its figures are not asserted): one repeat of scenarios cut to
    0.3 s (the whole runs took 80-90 s here, most of it the Python plug-ins' steps)."""
    out = _run(str(BENCH / script), "--repeats", "1", "--duration", "0.3")
    assert "µs/step" in out


def test_the_lock_bound_is_computed_beside_the_run() -> None:
    out = _run(str(BENCH / "lock_bound.py"))
    rows = [line for line in out.splitlines() if re.match(r"\| [13] \|", line)]
    assert len(rows) == 2  # joints 1 and 3, the free ones
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        ratio, t_min = float(cells[1]), float(cells[5])
        assert 0.0 < ratio < 1.0  # the bundled path stays within the drives with joint 2 held
        assert 0.0 < t_min < 100.0  # [ms]
    assert "post-fault RMS" in out
