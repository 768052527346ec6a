"""The fault benchmark's leaderboard: every method of :data:`METHODS` on the same seed and draws.

    .venv/bin/python bench/leaderboard.py [--runs 240] [--seed 0] [--jobs N] [--only NAME ...]

Runs ``ftcontrol benchmark`` for each method (the bundled fault-tolerant controller, the
classic one, the computed-torque law given the true link masses as an upper reference for
tracking, and the example plug-ins) into a temporary folder, and records every score
(:func:`ftcontrol.benchmark.score`, the old definitions included) in
``bench/results/leaderboard.json`` with what produced it: the seed, the run count, and
:func:`provenance` (a hash of every source that can move a number). ``bench/readme_tables.py``
renders the README's ``leaderboard`` and ``fault_benchmark`` tables from that file, and
``tests/test_readme_tables.py`` checks that the file's provenance is this commit's: a change
to the code, the models, the scenarios or the examples needs this script run again.

About 20 minutes on 2 idle cores from an empty cache (each method compiles its loop once per
arm), a third of that with the loops cached. Not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "bench" / "results" / "leaderboard.json"
DEFAULT_RUNS = 240
DEFAULT_SEED = 0


@dataclass(frozen=True)
class Method:
    """One leaderboard entry: a name, what it is, and :func:`ftcontrol.benchmark
    .benchmark_runs`' keyword arguments."""

    name: str
    what: str
    kwargs: dict[str, Any] = field(default_factory=dict)


#: The methods, in the leaderboard's order.
METHODS: tuple[Method, ...] = (
    Method("fault-tolerant", "bundled: adaptive + momentum + reconfigure"),
    Method("classic", "adaptive + momentum, no reconfiguration (`--classic`)", {"classic": True}),
    Method(
        "computed torque, true masses",
        "upper reference for tracking: `computed_torque` (K_p = 900 s⁻², K_d = 60 s⁻¹) with "
        "the MJCF's link masses (the payload unmodelled), momentum + reconfigure",
        {
            "controller": "computed_torque",
            "blocks": {"computed_torque": {"kp": 900.0, "kd": 60.0, "mass_factor": 1.0}},
        },
    ),
    Method(
        "StallDetector",
        "`examples.detectors:StallDetector` in place of the momentum detector",
        {"detector": "examples.detectors:StallDetector"},
    ),
    Method(
        "TrackingDetector",
        "`examples.detectors:TrackingDetector` in place of the momentum detector",
        {"detector": "examples.detectors:TrackingDetector"},
    ),
    Method(
        "BrakeHold",
        "`examples.supervisors:BrakeHold` in place of the bundled supervisor",
        {"supervisor": "examples.supervisors:BrakeHold"},
    ),
)


def provenance() -> str:
    """Hash of everything that can move a benchmark number: the simulation's code and models
    (:func:`ftcontrol._cache.code_fingerprint`), the benchmark package, the examples and the
    scenarios (16 hex digits)."""
    from ftcontrol._cache import code_fingerprint

    h = hashlib.sha1(code_fingerprint().encode())
    files = sorted((ROOT / "ftcontrol" / "benchmark").glob("*.py"))
    files += sorted((ROOT / "examples").glob("*.py")) + sorted((ROOT / "scenarios").glob("*.toml"))
    for f in files:
        h.update(f.relative_to(ROOT).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def run_method(m: Method, seed: int, runs: int, out: Path, jobs: int | None) -> dict[str, Any]:
    """One method's benchmark in ``out``: its score and its wall time [s]."""
    from ftcontrol.benchmark import benchmark_runs, score
    from ftcontrol.campaign import ResultTable, run_campaign

    start = time.perf_counter()
    run_campaign(benchmark_runs(seed, runs, **m.kwargs), out, jobs=jobs)
    s = score(ResultTable(out).rows())
    return {"score": s, "wall_time_s": time.perf_counter() - start}


def measure(
    seed: int = DEFAULT_SEED,
    runs: int = DEFAULT_RUNS,
    jobs: int | None = None,
    only: Sequence[str] | None = None,
    say: Any = print,
    keep: Path | None = None,
) -> dict[str, Any]:
    """Every method's score (those named in ``only``, else all), as the record holds it;
    ``keep``: leave each method's benchmark folder there (``<keep>/<index>``, for
    ``ftcontrol benchmark --compare``) instead of in a temporary folder."""
    chosen = [m for m in METHODS if not only or m.name in only]
    unknown = sorted(set(only or ()) - {m.name for m in METHODS})
    if unknown:
        raise SystemExit(f"--only {unknown[0]!r}: not a method; one of {[m.name for m in METHODS]}")
    record: dict[str, Any] = {"seed": seed, "runs": runs, "provenance": provenance(), "methods": []}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) if keep is None else keep
        for m in chosen:
            folder = root / str(METHODS.index(m))
            got = run_method(m, seed, runs, folder, jobs)
            say(f"{m.name}: {runs} runs in {got['wall_time_s']:.0f} s")
            record["methods"].append({"name": m.name, "what": m.what, "kwargs": m.kwargs} | got)
    return record


def load(path: Path = RECORD) -> dict[str, Any]:
    """The recorded leaderboard."""
    return json.loads(path.read_text(encoding="utf-8"))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=DEFAULT_RUNS)
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--only", action="append", metavar="NAME", help="only this method")
    ap.add_argument("--record", type=Path, default=RECORD, help="where to write the record")
    ap.add_argument("--keep", type=Path, help="keep each method's folder in KEEP/<index>")
    a = ap.parse_args(argv)
    from ftcontrol.benchmark.score import to_json

    record = measure(a.seed, a.runs, a.jobs, a.only, keep=a.keep)
    if a.only and a.record.exists():  # keep the other methods' entries
        old = load(a.record)
        if (old["seed"], old["runs"], old["provenance"]) == (a.seed, a.runs, record["provenance"]):
            new = {m["name"]: m for m in record["methods"]}
            order = [m.name for m in METHODS]
            merged = {m["name"]: m for m in old["methods"]} | new
            record["methods"] = [merged[n] for n in order if n in merged]
    a.record.parent.mkdir(parents=True, exist_ok=True)
    a.record.write_text(to_json(record), encoding="utf-8")
    print(f"recorded {len(record['methods'])} methods in {a.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
