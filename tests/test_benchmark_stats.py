"""Two benchmark folders compared (ftcontrol.benchmark.stats): the paired bootstrap against
known truth, the refusals, and ``ftcontrol benchmark --compare`` on two real folders."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftcontrol.benchmark import benchmark_runs, stats
from ftcontrol.benchmark.score import MEASURE, MEASURES, groups
from ftcontrol.benchmark.stats import compare_folders, compare_rows, comparison_table
from ftcontrol.errors import ConfigError
from ftcontrol.scenario import FAULT_TYPES

ARMS = ("panda_7dof", "ur5e_6dof", "plain_4dof", "scara_3dof", "planar_2dof")


def _draws(n: int, seed: int = 0, fault_free: float = 0.2) -> list[tuple[str, list[str]]]:
    """n synthetic draws: (arm, fault types), some fault-free, some with a second lock."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        arm = str(ARMS[rng.integers(len(ARMS))])
        kinds = [] if rng.uniform() < fault_free else [str(rng.choice(FAULT_TYPES))]
        if kinds and rng.uniform() < 0.15:
            kinds.append("lock")
        out.append((arm, kinds))
    return out


def _rows(
    draws: Sequence[tuple[str, list[str]]],
    accommodated: Sequence[bool],
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Benchmark rows of ``draws`` (the columns the score's measures read): run i accommodated
    its faults when ``accommodated[i]``; the rest drawn from ``seed`` (a lost run has no
    steady error: ∞)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i, ((arm, kinds), acc) in enumerate(zip(draws, accommodated, strict=True)):
        stop = bool(rng.uniform() < 0.2)
        if not kinds:
            outcome = "tracked"
        elif acc:
            outcome = "stopped_rightly" if stop else "tracked"
        else:
            outcome = "lost" if rng.uniform() < 0.3 else "degraded"
        faults = [
            {
                "type": k,
                "joint": 1 + j,
                "time": 1.0 + 0.5 * j,
                "accommodated": bool(acc),
                "detectable": bool(rng.uniform() < 0.9),
                "isolated_from_visible": bool(rng.uniform() < 0.7),
                "isolated": bool(rng.uniform() < 0.6),
                "correct": bool(rng.uniform() < 0.8),
                "diagnosis_delay_from_visible_s": float(rng.uniform(0.0, 0.1)),
                "detection_delay_s": float(rng.uniform(0.0, 0.05)),
                "diagnosed_type": k,
            }
            for j, k in enumerate(kinds)
        ]
        moving = outcome in ("tracked", "degraded")
        rows.append(
            {
                "run_id": f"run{i:04d}",
                "index": i,
                "status": "ok",
                "in.bench.model": arm,
                "in.bench.fault_types": list(kinds),
                "outcome": outcome,
                "faults_json": json.dumps(faults),
                "steady_rms_mm": float(rng.gamma(2.0, 0.5)) if moving else None,
                "recovered_rel": bool(rng.uniform() < 0.7) if moving else None,
                "recovery_rel_s": float(rng.uniform(0.0, 1.0)) if moving else None,
                "recovery_time_s": float(rng.uniform(0.0, 1.0)) if moving else None,
                "safe_stop_s": 1.5 if outcome == "stopped_rightly" else None,
                "false_alarms": int(rng.poisson(0.2)),
            }
        )
    return rows


def _exact(n: int, share: float, rng: np.random.Generator) -> np.ndarray:
    """n flags, exactly round(share · n) of them true, at random places."""
    flags = np.zeros(n, dtype=bool)
    flags[: round(share * n)] = True
    return rng.permutation(flags)


def _folder(
    path: Path,
    rows: list[dict[str, Any]],
    *,
    name: str = "fault_benchmark_v2",
    runs: int | None = None,
    seed: int | None = None,
) -> Path:
    """A benchmark folder of ``rows``: campaign.json, results.parquet, score.json (with
    ``seed`` when given)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.mkdir(parents=True)
    meta = {"name": name, "signature": "0" * 16, "runs": len(rows) if runs is None else runs}
    meta["source"] = "ftcontrol.benchmark"
    (path / "campaign.json").write_text(json.dumps(meta), encoding="utf-8")
    pq.write_table(pa.Table.from_pylist(rows), path / "results.parquet")
    if seed is not None:
        (path / "score.json").write_text(json.dumps({"seed": seed}), encoding="utf-8")
    return path


# -- (a) the statistics against known truth ---------------------------------------------------


def test_a_large_difference_is_significant_and_its_interval_holds_the_truth() -> None:
    """B accommodates 90 % of the faulty draws, A 40 %, on 200 runs: Δ = +50 points exactly,
    significant, the interval about it; McNemar's discordant pairs say the same."""
    n = 200
    rng = np.random.default_rng(7)
    draws = _draws(n, fault_free=0.0)
    draws = [(arm, kinds[:1]) for arm, kinds in draws]  # one fault a run: a share of runs
    acc_a, acc_b = _exact(n, 0.4, rng), _exact(n, 0.9, rng)
    cmp = compare_rows(_rows(draws, acc_a, 1), _rows(draws, acc_b, 2), resamples=2000, seed=0)
    f = cmp.figure("all", "accommodated_pct")
    assert (f.a, f.b) == pytest.approx((40.0, 90.0))
    assert f.diff == pytest.approx(50.0)
    assert f.significant and 0 < f.lo < 50.0 < f.hi
    assert f.runs == f.counted == n and f.defined == 2000
    d = cmp.discordant["all"]
    assert d.a_only == int(np.sum(acc_a & ~acc_b)) and d.b_only == int(np.sum(acc_b & ~acc_a))
    assert d.both + d.a_only + d.b_only + d.neither == n and d.p_value < 1e-6


def test_an_interval_agrees_with_the_normal_approximation_of_paired_proportions() -> None:
    """Paired shares: d_i = y_B,i − y_A,i, Δ ± 1.96 sd(d)/√n; the bootstrap's percentile
    interval lies within a third of a standard error of it (resampling noise, discreteness)."""
    n = 240
    rng = np.random.default_rng(3)
    draws = [(arm, kinds[:1]) for arm, kinds in _draws(n, 5, fault_free=0.0)]
    acc_a = rng.uniform(size=n) < 0.55
    acc_b = np.where(rng.uniform(size=n) < 0.6, acc_a, rng.uniform(size=n) < 0.7)  # correlated
    cmp = compare_rows(_rows(draws, acc_a, 1), _rows(draws, acc_b, 2), resamples=4000, seed=1)
    f = cmp.figure("all", "accommodated_pct")
    d = 100.0 * (acc_b.astype(float) - acc_a.astype(float))
    se = d.std() / math.sqrt(n)
    assert f.diff == pytest.approx(d.mean())
    assert f.lo == pytest.approx(d.mean() - 1.96 * se, abs=se / 3)
    assert f.hi == pytest.approx(d.mean() + 1.96 * se, abs=se / 3)


def test_the_95_percent_interval_covers_a_null_difference_about_95_percent_of_the_time() -> None:
    """200 datasets where A and B score alike (each run accommodated with 60 %, independently):
    the interval holds the true Δ = 0 in 90-99 % of them."""
    rng = np.random.default_rng(11)
    n, trials = 80, 200
    draws = [(arm, kinds[:1]) for arm, kinds in _draws(n, 2, fault_free=0.0)]
    base_a, base_b = _rows(draws, [True] * n, 1), _rows(draws, [True] * n, 2)
    covered = 0
    for t in range(trials):
        rows = []
        for base in (base_a, base_b):
            flags = rng.uniform(size=n) < 0.6
            rows.append([_accommodate(r, bool(x)) for r, x in zip(base, flags, strict=True)])
        cmp = compare_rows(
            *rows, resamples=200, seed=t, measures=["accommodated_pct"], only=["all"]
        )
        f = cmp.figure("all", "accommodated_pct")
        covered += f.lo <= 0.0 <= f.hi
    assert 0.90 * trials <= covered <= 0.99 * trials


def _accommodate(row: dict[str, Any], acc: bool) -> dict[str, Any]:
    faults = [f | {"accommodated": acc} for f in json.loads(row["faults_json"])]
    return row | {"faults_json": json.dumps(faults), "outcome": "tracked" if acc else "lost"}


def test_identical_folders_differ_by_nothing() -> None:
    """Every figure of A against itself: Δ = 0 and the interval [0, 0], never significant; a
    figure ∞ in both (a lost run's steady error) has no finite difference."""
    n = 120
    draws = _draws(n, 4)
    rows = _rows(draws, np.random.default_rng(0).uniform(size=n) < 0.6, 3)
    cmp = compare_rows(rows, rows, resamples=300, seed=0)
    assert set(cmp.figures) == set(groups(rows))
    intervals = 0
    for ms in cmp.figures.values():
        assert set(ms) == {m.name for m in MEASURES}
        for f in ms.values():
            assert not f.significant
            if f.a is not None and math.isinf(f.a):
                assert f.diff is None and f.lo is None
            if f.diff is not None:
                assert f.diff == 0.0
            if f.lo is not None:
                intervals += 1
                assert f.lo == f.hi == 0.0
    assert intervals > 50
    assert cmp.figure("all", "accommodated_pct").lo == 0.0
    assert cmp.discordant["all"].a_only == cmp.discordant["all"].b_only == 0
    assert cmp.discordant["all"].p_value == 1.0


def test_the_figures_are_the_scores_own() -> None:
    """A's and B's figures are those the score gives each group (Measure.of)."""
    n = 150
    draws = _draws(n, 6)
    rows = _rows(draws, np.random.default_rng(1).uniform(size=n) < 0.5, 4)
    other = _rows(draws, np.random.default_rng(2).uniform(size=n) < 0.7, 5)
    cmp = compare_rows(rows, other, resamples=50, seed=0)
    for which, rs in (("a", rows), ("b", other)):
        for g, (members, kind) in groups(rs).items():
            for m in MEASURES:
                want, got = m.of(members, kind), getattr(cmp.figure(g, m.name), which)
                if want is None or math.isnan(want):  # NaN: numpy's interpolation towards ∞
                    assert got is None if want is None else math.isinf(got)
                else:
                    assert got == pytest.approx(want, rel=1e-12), (g, m.name)


def test_the_weighted_quantile_is_numpys_quantile_of_the_repeated_values() -> None:
    """Each resample's quantile equals np.quantile of its values each repeated as often as
    its draw was drawn, for values of any count per draw (0, 1, several)."""
    rng = np.random.default_rng(0)
    owners = np.array([0, 0, 0, 2, 3, 3, 5, 6, 6, 6, 6])
    values = rng.normal(size=len(owners))
    weights = rng.integers(0, 3, size=(200, 7)).astype(float)
    for q in (0.0, 0.5, 0.95, 1.0):
        got = stats.weighted_quantile(values, owners, weights, q)
        for r in range(len(weights)):
            rep = np.repeat(values, weights[r, owners].astype(int))
            want = np.quantile(rep, q) if len(rep) else np.nan
            assert got[r] == pytest.approx(want, rel=1e-12, nan_ok=True)
    # towards ∞: ∞ (numpy's NaN); an exact order statistic below it: itself
    inf = np.array([1.0, 2.0, math.inf])
    own = np.arange(3)
    assert stats.weighted_quantile(inf, own, np.ones((1, 3)), 0.5)[0] == 2.0
    assert stats.weighted_quantile(inf, own, np.ones((1, 3)), 0.95)[0] == math.inf
    assert stats.weighted_quantile(inf[:2], own[:2], np.ones((1, 2)), 0.5)[0] == 1.5


def test_240_runs_and_2000_resamples_take_seconds() -> None:
    import time

    n = 240
    draws = _draws(n, 8)
    flags = np.random.default_rng(0).uniform(size=(2, n)) < 0.6
    a, b = _rows(draws, flags[0], 1), _rows(draws, flags[1], 2)
    start = time.perf_counter()
    cmp = compare_rows(a, b, resamples=2000, seed=0)
    assert time.perf_counter() - start < 10.0  # about 1 s on one core
    assert len(cmp.figures) == len(groups(a))


def test_the_table_shows_every_group_and_main_measure_and_says_what_significant_means(
    tmp_path: Path,
) -> None:
    n = 60
    draws = _draws(n, 9)
    rng = np.random.default_rng(0)
    a = _folder(tmp_path / "ft", _rows(draws, rng.uniform(size=n) < 0.3, 1), seed=3)
    b = _folder(
        tmp_path / "classic",
        _rows(draws, rng.uniform(size=n) < 0.9, 2),
        name="fault_benchmark_v2_classic",
        seed=3,
    )
    cmp = compare_folders(a, b, resamples=500)
    table = comparison_table(cmp)
    assert cmp.seed == 3 and cmp.runs == n
    assert f"A: {a} (fault_benchmark_v2)" in table and "fault_benchmark_v2_classic" in table
    assert "seed 3" in table and f"{n} paired runs" in table and "500 bootstrap" in table
    for m in stats.MAIN_MEASURES:
        assert m in MEASURE and m in table
    for g in groups(_rows(draws, [True] * n)):
        assert f"| {g} |" in table
    assert "significant: the interval excludes 0" in table
    assert stats.MARK in table  # 30 % against 90 %: significant
    assert json.loads(json.dumps(cmp.to_dict()))["figures"]["all"]["accommodated_pct"]["b"] > 60


def test_the_few_runs_warning_gives_the_normal_approximation() -> None:
    assert stats.few_runs_warning(stats.MIN_RUNS) is None
    text = stats.few_runs_warning(40)
    assert text is not None
    assert f"±{100 * 1.96 * math.sqrt(0.25 / 40):.0f} points over all runs" in text
    per = stats.runs_per_fault_type(40)
    assert f"±{100 * 1.96 * math.sqrt(0.25 / per):.0f} over one fault type" in text
    assert "approximation" in text
    assert stats.share_half_width(0) == 50.0


# -- (b) the refusals -------------------------------------------------------------------------


@pytest.fixture()
def pair(tmp_path: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    n = 30
    draws = _draws(n, 1)
    return _rows(draws, [i % 2 == 0 for i in range(n)], 1), _rows(draws, [True] * n, 2)


def test_different_seeds_are_refused(tmp_path: Path, pair: tuple) -> None:
    a = _folder(tmp_path / "a", pair[0], seed=0)
    b = _folder(tmp_path / "b", pair[1], seed=1)
    with pytest.raises(ConfigError, match=r"different seeds \(0 vs 1\)") as exc:
        compare_folders(a, b)
    assert str(a) in str(exc.value) and str(b) in str(exc.value)


def test_different_run_counts_are_refused(tmp_path: Path, pair: tuple) -> None:
    a = _folder(tmp_path / "a", pair[0])
    b = _folder(tmp_path / "b", pair[1][:20])
    with pytest.raises(ConfigError, match=r"different run counts \(30 vs 20\)") as exc:
        compare_folders(a, b)
    assert str(a) in str(exc.value) and str(b) in str(exc.value)


def test_an_unfinished_folder_is_refused(tmp_path: Path, pair: tuple) -> None:
    a = _folder(tmp_path / "a", pair[0])
    b = _folder(tmp_path / "b", pair[1][:29], runs=30)
    with pytest.raises(ConfigError, match="holds 29 of its 30 runs"):
        compare_folders(a, b)


def test_different_draws_are_refused_naming_the_first_index_and_values(
    tmp_path: Path, pair: tuple
) -> None:
    rows_b = [dict(r) for r in pair[1]]
    rows_b[7]["in.bench.model"] = "other_arm"
    rows_b[9]["in.bench.model"] = "another_arm"
    a = _folder(tmp_path / "a", pair[0])
    b = _folder(tmp_path / "b", rows_b)
    with pytest.raises(ConfigError, match=r"draws differ: draw 7 has in\.bench\.model") as exc:
        compare_folders(a, b)
    assert repr(pair[0][7]["in.bench.model"]) in str(exc.value) and "'other_arm'" in str(exc.value)
    # the fault types, and any in.bench column
    rows_c = [dict(r) for r in pair[1]]
    faulty = next(i for i, r in enumerate(rows_c) if r["in.bench.fault_types"])
    rows_c[faulty]["in.bench.fault_types"] = ["stuck", "lock", "lock"]
    with pytest.raises(ConfigError, match=rf"draw {faulty} has in\.bench\.fault_types"):
        compare_rows(pair[0], rows_c)
    rows_d = [r | {"in.bench.mass_factor": 1.0 + 0.1 * (i == 3)} for i, r in enumerate(pair[1])]
    rows_e = [r | {"in.bench.mass_factor": 1.0} for r in pair[0]]
    with pytest.raises(
        ConfigError, match=r"draw 3 has in\.bench\.mass_factor = 1\.0 in A and 1\.1"
    ):
        compare_rows(rows_e, rows_d)
    with pytest.raises(ConfigError, match="has draw 29, B has not"):
        compare_rows(pair[0], pair[1][:29])


def test_a_folder_that_is_no_benchmarks_is_refused_naming_the_file(
    tmp_path: Path, pair: tuple
) -> None:
    a = _folder(tmp_path / "a", pair[0])
    b = _folder(tmp_path / "b", pair[1])
    (b / "campaign.json").unlink()
    with pytest.raises(ConfigError, match=r"has no campaign\.json") as exc:
        compare_folders(a, b)
    assert str(b) in str(exc.value)
    (b / "campaign.json").write_text((a / "campaign.json").read_text())
    (b / "results.parquet").unlink()
    with pytest.raises(ConfigError, match=r"has no results\.parquet"):
        compare_folders(a, b)
    c = _folder(tmp_path / "c", pair[1], name="lock_sweep")
    with pytest.raises(ConfigError, match=r"'lock_sweep'.*not a benchmark's"):
        compare_folders(a, c)
    d = _folder(tmp_path / "d", pair[1], name="fault_benchmark")  # the unpaired scoring
    with pytest.raises(ConfigError, match="different scorings"):
        compare_folders(a, d)
    with pytest.raises(ConfigError, match="does not exist"):
        compare_folders(a, tmp_path / "nowhere")


# -- (c) two real benchmark folders, through the command --------------------------------------


@pytest.fixture(scope="module")
def real_folders(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The fault-tolerant and the classic controller on the same three draws of seed 0, of
    the 2R arm only (one small arm to compile)."""
    from ftcontrol.campaign import run_campaign

    root = tmp_path_factory.mktemp("bench_pair")
    out = []
    for classic in (False, True):
        c = benchmark_runs(0, 3, classic=classic, arms=("planar_2dof",))
        assert {r.values["bench.model"] for r in c.runs} == {"planar_2dof"}
        folder = root / ("classic" if classic else "ft")
        report = run_campaign(c, folder, jobs=1)
        assert report.failed == 0
        out.append(folder)
    return out[0], out[1]


def test_the_command_compares_two_real_benchmark_folders(
    real_folders: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ftcontrol.campaign import ResultTable
    from ftcontrol.cli import main
    from ftcontrol.writers import manifest

    a, b = real_folders
    cmp = compare_folders(a, b, resamples=200)  # classic against fault-tolerant: allowed
    assert cmp.a.campaign == "fault_benchmark_v2" and cmp.b.campaign.endswith("_classic")
    cmd = [sys.executable, "-m", "ftcontrol", "benchmark", "--compare", str(a), str(b)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for m in stats.MAIN_MEASURES:
        assert m in done.stdout
    for g in groups(ResultTable(a).rows()):
        assert f"| {g} |" in done.stdout
    assert "95 % intervals of B − A of accommodated_pct" in done.stdout
    assert "warning: only" in done.stderr  # three runs: far too few
    # with --out (in this process, quicker): compare.md and compare.json, recorded as ours
    out = tmp_path / "cmp"
    args = ["benchmark", "--compare", str(a), str(b), "--out", str(out)]
    assert main(args) == 0
    shown = capsys.readouterr().out
    assert (out / "compare.md").read_text(encoding="utf-8") in shown
    assert json.loads((out / "compare.json").read_text())["runs"] == cmp.runs
    assert {"compare.md", "compare.json"} <= set(manifest.read(out))
    assert main(args) == 2 and "not empty" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    # refused: a folder without campaign.json, a method option, neither --out nor --compare
    for wrong, says in (
        (["--compare", str(a), str(tmp_path)], "has no campaign.json"),
        (["--compare", str(a), str(b), "--classic"], "--classic does not apply"),
        ([], "give --out DIR"),
    ):
        assert main(["benchmark", *wrong]) == 2
        assert says in capsys.readouterr().err, wrong
