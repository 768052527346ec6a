"""Two methods compared on the same benchmark draws, with paired bootstrap intervals.

Two benchmark folders (``ftcontrol benchmark --out``) of the same seed and run count hold the
same draws: run ``index`` of one is run ``index`` of the other, scored with another method
(a controller, a detector, a supervisor, the classic controller). :func:`compare_folders`
pairs their rows by ``index`` and gives, for every group of :func:`ftcontrol.benchmark.score
.groups` and every :data:`ftcontrol.benchmark.score.MEASURES` figure, the figure of A, of B,
their difference B − A and its 95 % paired bootstrap interval:

* the benchmark's draw indices are resampled with replacement (the same resample for A and
  B: the pairing is kept), and each group's figure is computed again over its members in the
  resample, so that a group's size varies as it would in another benchmark of as many runs;
* the interval is the 2.5th to the 97.5th percentile of the resampled differences (order
  statistics: a difference may be ∞, a stopped or lost run counting as an ∞ steady error);
* ``significant``: the interval excludes 0, i.e. a difference at least this large would be
  unlikely (about 5 %) if both methods scored the same on draws like these.

Each run's part of each figure (:attr:`ftcontrol.benchmark.score.Measure.part`) is computed
once; a resample weighs the runs by how often it drew them, so that every share and mean is
one matrix product and every quantile one cumulative sum.

Per run, :class:`Discordant` counts the faulty draws one method accommodated and the other
did not (McNemar's discordant pairs) with the exact two-sided binomial p-value.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftcontrol.benchmark.score import MEASURE, MEASURES, Measure, faults_of, groups
from ftcontrol.errors import ConfigError
from ftcontrol.scenario import FAULT_TYPES

#: The figures :func:`comparison_table` shows.
MAIN_MEASURES: tuple[str, ...] = (
    "accommodated_pct",
    "isolated_visible_pct",
    "within_goal_pct",
    "recovered_pct",
    "steady_rms_median_mm",
    "false_alarms_per_run",
    "delay_visible_median_ms",
)
#: The confidence of the intervals.
CONFIDENCE = 0.95
#: Fewer runs than this and the statistics are too coarse to tell methods apart: a share near
#: 50 % over all runs is known to ±7 points at best (95 %, binomial normal approximation).
MIN_RUNS = 200
#: An interval needs at least this many draws that count in the figure (of A or B): below, a
#: resample can only repeat the few there are, and the interval collapses onto them.
MIN_COUNTED = 10
#: An interval needs at least this share of the resamples to define the difference (a small
#: group can be empty in a resample; both methods ∞ in one is no difference either).
MIN_DEFINED = 0.5
#: The campaign names of benchmark folders: the same base name is the same scoring (the
#: classic controller's folders add ``_classic``).
BENCHMARK_PREFIX = "fault_benchmark"


@dataclass(frozen=True)
class Side:
    """One of the two folders compared.

    Attributes:
        folder: The folder, as given.
        campaign: Its campaign name (``campaign.json``).
        method: The blocks that ran, from the rows' ``blocks.*`` and ``in.classic`` columns
            (empty: not recorded).
    """

    folder: str
    campaign: str = ""
    method: str = ""

    @property
    def label(self) -> str:
        """The folder, its campaign and method."""
        name = self.folder
        extra = ", ".join(x for x in (self.campaign, self.method) if x)
        return f"{name} ({extra})" if extra else name


@dataclass(frozen=True)
class Figure:
    """One figure of A and B over one group, and its difference.

    Attributes:
        group: The group (:func:`ftcontrol.benchmark.score.groups`).
        measure: The figure's name (:data:`ftcontrol.benchmark.score.MEASURES`).
        unit: Its unit (``%`` for a share: the difference is in percentage points).
        runs: Paired draws in the group (in either folder).
        counted: Of those, the draws that count in the figure (a denominator or a value, in A
            or B); fewer than :data:`MIN_COUNTED`: no interval.
        a, b: The figure of A and of B (None: nothing to count; may be ∞).
        diff: B − A (None: no finite difference, a figure None or ∞).
        lo, hi: The 95 % paired bootstrap interval of ``diff`` (None: none; a bound may be ±∞).
        significant: The interval excludes 0.
        defined: Resamples that defined the difference (of all resamples).
    """

    group: str
    measure: str
    unit: str
    runs: int
    counted: int
    a: float | None
    b: float | None
    diff: float | None
    lo: float | None
    hi: float | None
    significant: bool
    defined: int

    @property
    def half_width(self) -> float | None:
        """Half the interval's width (None: no finite interval)."""
        if self.lo is None or self.hi is None or not math.isfinite(self.hi - self.lo):
            return None
        return 0.5 * (self.hi - self.lo)


@dataclass(frozen=True)
class Discordant:
    """Faulty draws (of a group's fault type) accommodated by one method and not the other.

    Attributes:
        group: The group.
        pairs: Faulty draws in the group.
        both, neither: Accommodated by both, by neither.
        a_only, b_only: Accommodated by A and not B, by B and not A.
        p_value: Exact two-sided binomial test (McNemar's) of ``a_only`` vs ``b_only``.
    """

    group: str
    pairs: int
    both: int
    a_only: int
    b_only: int
    neither: int
    p_value: float


@dataclass(frozen=True)
class Comparison:
    """Two benchmark folders compared (:func:`compare_folders`).

    Attributes:
        a, b: The folders.
        seed: The benchmark's seed (None: not recorded in the folders; the draws match).
        runs: Paired runs.
        resamples: Bootstrap resamples.
        bootstrap_seed: Seed of the resampling.
        figures: Group → measure → :class:`Figure`.
        discordant: Group → :class:`Discordant` (groups with faulty draws).
        confidence: The intervals' confidence.
        arms: The arms the benchmark drew (``in.bench.arms``; empty: not recorded).
    """

    a: Side
    b: Side
    seed: int | None
    runs: int
    resamples: int
    bootstrap_seed: int
    figures: dict[str, dict[str, Figure]]
    discordant: dict[str, Discordant] = field(default_factory=dict)
    confidence: float = CONFIDENCE
    arms: str = ""

    def figure(self, group: str, measure: str) -> Figure:
        """The figure of ``measure`` over ``group``."""
        return self.figures[group][measure]

    def to_dict(self) -> dict[str, Any]:
        """As JSON data (``compare.json``; ∞ as JSON's ``Infinity``, as ``score.json``)."""
        return {
            "a": asdict(self.a),
            "b": asdict(self.b),
            "seed": self.seed,
            "runs": self.runs,
            "resamples": self.resamples,
            "bootstrap_seed": self.bootstrap_seed,
            "confidence": self.confidence,
            "arms": self.arms,
            "significant": "the paired bootstrap interval of B − A excludes 0",
            "figures": {
                g: {
                    m: {k: v for k, v in asdict(f).items() if k not in ("group", "measure")}
                    for m, f in ms.items()
                }
                for g, ms in self.figures.items()
            },
            "discordant": {
                g: {k: v for k, v in asdict(d).items() if k != "group"}
                for g, d in self.discordant.items()
            },
        }


# -- the folders ------------------------------------------------------------------------------


def _read_folder(folder: Path) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """A benchmark folder's ``campaign.json``, rows and ``score.json`` (empty: none).

    Raises:
        ConfigError: Not a folder, no ``campaign.json`` or no table, not a benchmark's.
    """
    from ftcontrol.campaign import ResultTable, read_meta

    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise ConfigError(f"--compare: {str(folder)!r} {what}: give a benchmark's --out folder")
    if not (folder / "campaign.json").is_file():
        raise ConfigError(
            f"--compare: {str(folder)!r} has no campaign.json: not a benchmark's --out folder"
        )
    meta = read_meta(folder / "campaign.json", whole=True)
    name = str(meta.get("name"))
    if meta.get("source") != "ftcontrol.benchmark" or not name.startswith(BENCHMARK_PREFIX):
        raise ConfigError(
            f"--compare: {str(folder)!r} holds campaign {name!r} (source "
            f"{meta.get('source')!r}), not a benchmark's (ftcontrol benchmark --out)"
        )
    if not any((folder / n).is_file() for n in ("results.parquet", "rows.jsonl")):
        raise ConfigError(
            f"--compare: {str(folder)!r} has no results.parquet (nor rows.jsonl): no run of "
            "its benchmark has finished"
        )
    rows = ResultTable(folder).rows()
    extra: dict[str, Any] = {}
    try:  # written by the command that scored it (the seed since it records it): optional
        data = json.loads((folder / "score.json").read_text(encoding="utf-8"))
        extra = data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        pass
    return meta, rows, extra


def _seed(meta: Mapping[str, Any], extra: Mapping[str, Any]) -> int | None:
    for source in (meta, extra):
        seed = source.get("seed")
        if isinstance(seed, int) and not isinstance(seed, bool):
            return seed
    return None


def _method(rows: Sequence[Mapping[str, Any]]) -> str:
    """The method, as the rows say: the blocks that ran (``blocks.<role>.kind`` where
    recorded, else the kinds swapped in, ``in.<role>_kind``) and whether it reconfigured."""
    parts = []
    for role in ("controller", "detector", "supervisor"):
        kinds = {r.get(f"blocks.{role}.kind") or r.get(f"in.{role}_kind") for r in rows} - {None}
        if kinds:
            parts.append(f"{role} {'/'.join(sorted(map(str, kinds)))}")
    classic = {bool(r["in.classic"]) for r in rows if r.get("in.classic") is not None}
    if classic:
        parts.append("classic (no reconfiguration)" if classic == {True} else "fault-tolerant")
    return ", ".join(parts)


def _scoring(name: str) -> str:
    """A benchmark campaign's scoring: its name without the method's suffix."""
    return name.removesuffix("_classic")


def _draw_of(row: Mapping[str, Any]) -> dict[str, Any]:
    """What a run drew: its ``in.bench.*`` columns (arm, trajectory, masses, payload, noise,
    period, fault types). Not its ``faults_json``: a run that diverged lists no fault after
    its last row, so the same draw's lists differ between methods."""
    return {k: v for k, v in row.items() if k.startswith("in.bench.")}


def check_pairs(
    rows_a: Sequence[Mapping[str, Any]],
    rows_b: Sequence[Mapping[str, Any]],
    name_a: str = "A",
    name_b: str = "B",
) -> None:
    """Refuse rows that are not the same draws: the same indices, and for each index the same
    ``in.bench.*`` columns (arm, fault types, masses...).

    Raises:
        ConfigError: Naming both, the first index that differs and the values.
    """

    def by_index(rows: Sequence[Mapping[str, Any]], name: str) -> dict[Any, Mapping[str, Any]]:
        out: dict[Any, Mapping[str, Any]] = {}
        for r in rows:
            if r.get("index") in out:
                raise ConfigError(f"--compare: {name} has two rows of draw {r.get('index')}")
            out[r.get("index")] = r
        return out

    by_a, by_b = by_index(rows_a, name_a), by_index(rows_b, name_b)
    only = sorted(set(by_a) ^ set(by_b))
    if only:
        k = only[0]
        where, other = (name_a, name_b) if k in by_a else (name_b, name_a)
        raise ConfigError(
            f"--compare: the draws differ: {where} has draw {k}, {other} has not ({len(only)} "
            "such draws); compare benchmarks of the same seed and runs"
        )
    for k in sorted(by_a):
        da, db = _draw_of(by_a[k]), _draw_of(by_b[k])
        if da == db:
            continue
        keys = [key for key in sorted(set(da) | set(db)) if da.get(key) != db.get(key)]
        key = "in.bench.model" if "in.bench.model" in keys else keys[0]
        raise ConfigError(
            f"--compare: the draws differ: draw {k} has {key} = {da.get(key)!r} in {name_a} and "
            f"{db.get(key)!r} in {name_b}; compare benchmarks of the same seed (and code)"
        )


def compare_folders(
    dir_a: str | Path, dir_b: str | Path, *, resamples: int = 2000, seed: int = 0
) -> Comparison:
    """Compare the benchmark folders ``dir_a`` (A) and ``dir_b`` (B) draw by draw.

    Args:
        dir_a, dir_b: ``ftcontrol benchmark --out`` folders of the same seed and run count
            (any methods: the classic controller's too).
        resamples: Bootstrap resamples (≥ 1).
        seed: Seed of the resampling.

    Raises:
        ConfigError: Before any computation: a folder that is no benchmark's (no
            ``campaign.json``, no table, another campaign), unfinished, of another scoring
            (campaign version), seed or run count, or whose draws differ; the message names
            both folders and the difference.
    """
    pa, pb = Path(dir_a), Path(dir_b)
    meta_a, rows_a, extra_a = _read_folder(pa)
    meta_b, rows_b, extra_b = _read_folder(pb)
    both = f"{str(pa)!r} (A) and {str(pb)!r} (B)"
    name_a, name_b = str(meta_a["name"]), str(meta_b["name"])
    if _scoring(name_a) != _scoring(name_b):
        raise ConfigError(
            f"--compare: {both} are benchmarks of different scorings ({name_a!r} vs "
            f"{name_b!r}): run both with the same ftcontrol"
        )
    seed_a, seed_b = _seed(meta_a, extra_a), _seed(meta_b, extra_b)
    if seed_a is not None and seed_b is not None and seed_a != seed_b:
        raise ConfigError(
            f"--compare: {both} have different seeds ({seed_a} vs {seed_b}): different draws, "
            "no pairs; run both with the same --seed"
        )
    if meta_a["runs"] != meta_b["runs"]:
        raise ConfigError(
            f"--compare: {both} have different run counts ({meta_a['runs']} vs "
            f"{meta_b['runs']}); run both with the same --runs"
        )
    for p, meta, rows in ((pa, meta_a, rows_a), (pb, meta_b, rows_b)):
        if len(rows) != meta["runs"]:
            raise ConfigError(
                f"--compare: {str(p)!r} holds {len(rows)} of its {meta['runs']} runs "
                f"(interrupted?): run its benchmark again to finish it, then compare {both}"
            )
    check_pairs(rows_a, rows_b, f"{str(pa)!r} (A)", f"{str(pb)!r} (B)")
    return compare_rows(
        rows_a,
        rows_b,
        resamples=resamples,
        seed=seed,
        a=Side(str(pa), name_a, _method(rows_a)),
        b=Side(str(pb), name_b, _method(rows_b)),
        draw_seed=seed_a if seed_a is not None else seed_b,
    )


# -- the statistics ---------------------------------------------------------------------------


def _level(kind: str) -> float:
    """The quantile of a quantile measure's kind (``median``, ``p95``, ``pNN``)."""
    if kind == "median":
        return 0.5
    if kind.startswith("p") and kind[1:].isdigit():
        return int(kind[1:]) / 100.0
    raise ValueError(f"measure kind {kind!r}: not share, mean, median or pNN")


def weighted_quantile(
    values: np.ndarray, owners: np.ndarray, weights: np.ndarray, q: float
) -> np.ndarray:
    """The ``q`` quantile (numpy's default, linear interpolation) of each resample's values.

    Args:
        values: Every run's values, concatenated, (L,); may hold ∞.
        owners: The draw each value belongs to, (L,).
        weights: How often each resample drew each draw, (R, N) counts.
        q: The quantile, in [0, 1].

    Returns:
        (R,): the quantile of the values each repeated as often as its draw was drawn (NaN:
        no value); an interpolation towards ∞ is ∞, an exact order statistic is itself.
    """
    R = weights.shape[0]
    if len(values) == 0:
        return np.full(R, np.nan)
    order = np.argsort(values, kind="stable")
    v = values[order]
    cw = np.cumsum(weights[:, owners[order]], axis=1)  # (R, L) sorted values' cumulative counts
    n = cw[:, -1]
    h = (n - 1) * q
    k_lo = np.floor(h)
    frac = h - k_lo
    k_hi = np.minimum(k_lo + 1, n - 1)
    last = len(v) - 1
    # the k-th (from 0) of the repeated values is the first sorted value whose count exceeds k
    x_lo = v[np.minimum((cw <= k_lo[:, None]).sum(axis=1), last)]
    x_hi = v[np.minimum((cw <= k_hi[:, None]).sum(axis=1), last)]
    with np.errstate(invalid="ignore"):
        out = np.where(frac > 0, x_lo + frac * (x_hi - x_lo), x_lo)
    out = np.where((frac > 0) & np.isinf(x_hi), x_hi, out)
    return np.where(n > 0, out, np.nan)


def _parts(
    m: Measure, rows: Sequence[Mapping[str, Any]], members: set[int], kind: str | None
) -> list[Any]:
    """Each draw's part of ``m`` in a folder's group: nothing for a draw not in it."""
    empty: Any = (0.0, 0.0) if m.kind in ("share", "mean") else []
    return [m.part(r, kind) if i in members else empty for i, r in enumerate(rows)]


def _point(m: Measure, parts: list[Any]) -> float | None:
    """The figure as the score gives it (a quantile touching ∞ is ∞, not NaN)."""
    with np.errstate(invalid="ignore"):  # ∞ − ∞ in numpy's interpolation: NaN, handled here
        x = m.aggregate(parts)
    if x is not None and math.isnan(x):  # numpy's interpolation towards ∞
        values = np.array([v for p in parts for v in p], dtype=float)
        owners = np.zeros(len(values), dtype=int)
        x = float(weighted_quantile(values, owners, np.ones((1, 1)), _level(m.kind))[0])
    return x


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def _interval(d: np.ndarray, confidence: float) -> tuple[float | None, float | None, int]:
    """The percentile interval of the resampled differences ``d`` (NaN: undefined)."""
    ok = d[~np.isnan(d)]
    if len(ok) < MIN_DEFINED * len(d) or len(ok) == 0:
        return None, None, len(ok)
    tail = 0.5 * (1.0 - confidence)
    lo, hi = np.quantile(ok, [tail, 1.0 - tail], method="inverted_cdf")
    return float(lo), float(hi), len(ok)


def _binomial_p(a: int, b: int) -> float:
    """Exact two-sided binomial p-value of ``a`` vs ``b`` successes at p = 1/2."""
    n, k = a + b, min(a, b)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def _accommodated(row: Mapping[str, Any] | None, kind: str | None) -> bool:
    """The run accommodated its faults (of ``kind``): a run without them (failed): no."""
    faults = faults_of(row, kind) if row is not None else []
    return bool(faults) and all(f.get("accommodated") for f in faults)


def compare_rows(
    rows_a: Sequence[dict[str, Any]],
    rows_b: Sequence[dict[str, Any]],
    *,
    resamples: int = 2000,
    seed: int = 0,
    measures: Sequence[str] | None = None,
    only: Sequence[str] | None = None,
    a: Side | None = None,
    b: Side | None = None,
    draw_seed: int | None = None,
) -> Comparison:
    """:func:`compare_folders` on rows already read and paired (:func:`check_pairs`).

    Args:
        rows_a, rows_b: The rows of A and B (:func:`ftcontrol.campaign.result_row` with the
            benchmark's paired columns), with the same ``index`` values.
        resamples: Bootstrap resamples (≥ 1).
        seed: Seed of the resampling (a numpy Generator).
        measures: The figures to compare (default: every one of ``MEASURES``).
        only: The groups to compare (default: every one of ``groups``).
        a, b: What A and B are (for the table).
        draw_seed: The benchmark's seed, if known.

    Raises:
        ConfigError: The rows are not the same draws (:func:`check_pairs`), or ``resamples``
            is not a count ≥ 1.
    """
    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 1:
        raise ConfigError(f"resamples must be a whole number ≥ 1, got {resamples!r}")
    check_pairs(rows_a, rows_b)
    ra = sorted(rows_a, key=lambda r: r["index"])
    rb = sorted(rows_b, key=lambda r: r["index"])
    N = len(ra)
    chosen = [MEASURE[n] for n in measures] if measures is not None else list(MEASURES)
    pos = {r["index"]: i for i, r in enumerate(ra)}
    ga, gb = groups(ra), groups(rb)
    names = [g for g in ga if only is None or g in only] + [
        g for g in gb if g not in ga and (only is None or g in only)
    ]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, N, size=(resamples, N)) if N else np.zeros((resamples, 0), int)
    # how often each resample drew each draw: (R, N), the same for A and B (paired)
    weights = (
        np.bincount((draws + N * np.arange(resamples)[:, None]).ravel(), minlength=resamples * N)
        .reshape(resamples, N)
        .astype(float)
    )

    ratio_cols: list[np.ndarray] = []  # num A, den A, num B, den B of every share or mean
    ratio_at: list[tuple[str, Measure, int]] = []
    points: dict[tuple[str, str], tuple[float | None, float | None, int, int]] = {}
    quantiles: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    for g in names:
        rows_ga, rows_gb = ga.get(g, ([], None))[0], gb.get(g, ([], None))[0]
        kind = (ga[g] if g in ga else gb[g])[1]
        in_a = {pos[r["index"]] for r in rows_ga}
        in_b = {pos[r["index"]] for r in rows_gb}
        runs = len(in_a | in_b)
        for m in chosen:
            pa, pb = _parts(m, ra, in_a, kind), _parts(m, rb, in_b, kind)
            if m.kind in ("share", "mean"):
                counted = sum(1 for x, y in zip(pa, pb, strict=True) if x[1] or y[1])
            else:
                counted = sum(1 for x, y in zip(pa, pb, strict=True) if x or y)
            points[g, m.name] = (_point(m, pa), _point(m, pb), runs, counted)
            if m.kind in ("share", "mean"):
                ratio_at.append((g, m, len(ratio_cols)))
                for p in (pa, pb):
                    ratio_cols.append(np.array([x[0] for x in p], dtype=float))
                    ratio_cols.append(np.array([x[1] for x in p], dtype=float))
            else:
                reps = []
                for p in (pa, pb):
                    values = np.array([v for x in p for v in x], dtype=float)
                    owners = np.array([i for i, x in enumerate(p) for _ in x], dtype=int)
                    reps.append(weighted_quantile(values, owners, weights, _level(m.kind)))
                quantiles[g, m.name] = (reps[0], reps[1])
    sums = weights @ np.column_stack(ratio_cols) if ratio_cols else np.zeros((resamples, 0))
    reps_of: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = dict(quantiles)
    with np.errstate(invalid="ignore", divide="ignore"):
        for g, m, c in ratio_at:
            scale = 100.0 if m.kind == "share" else 1.0
            reps_a = np.where(sums[:, c + 1] > 0, scale * sums[:, c] / sums[:, c + 1], np.nan)
            reps_b = np.where(sums[:, c + 3] > 0, scale * sums[:, c + 2] / sums[:, c + 3], np.nan)
            reps_of[g, m.name] = (reps_a, reps_b)

    figures: dict[str, dict[str, Figure]] = {g: {} for g in names}
    for (g, name), (va, vb, runs, counted) in points.items():
        m = MEASURE[name]
        diff = vb - va if va is not None and vb is not None and _finite(vb - va) else None
        lo = hi = None
        defined = 0
        if diff is not None and counted >= MIN_COUNTED:
            reps_a, reps_b = reps_of[g, name]
            with np.errstate(invalid="ignore"):
                d = reps_b - reps_a  # ∞ − ∞: NaN, undefined
            lo, hi, defined = _interval(d, CONFIDENCE)
        significant = lo is not None and hi is not None and (lo > 0 or hi < 0)
        figures[g][name] = Figure(
            g, name, m.unit, runs, counted, va, vb, diff, lo, hi, significant, defined
        )

    discordant: dict[str, Discordant] = {}
    by_a = {r["index"]: r for r in ra}
    by_b = {r["index"]: r for r in rb}
    for g in names:
        kind = (ga[g] if g in ga else gb[g])[1]
        members = {r["index"] for r in ga.get(g, ([], None))[0]}
        members |= {r["index"] for r in gb.get(g, ([], None))[0]}
        faulty = [
            k for k in sorted(members) if faults_of(by_a[k], kind) or faults_of(by_b[k], kind)
        ]
        if not faulty:
            continue
        ya = [_accommodated(by_a[k], kind) for k in faulty]
        yb = [_accommodated(by_b[k], kind) for k in faulty]
        pairs = list(zip(ya, yb, strict=True))
        a_only = sum(x and not y for x, y in pairs)
        b_only = sum(y and not x for x, y in pairs)
        both = sum(x and y for x, y in pairs)
        neither = len(pairs) - both - a_only - b_only
        p = _binomial_p(a_only, b_only)
        discordant[g] = Discordant(g, len(pairs), both, a_only, b_only, neither, p)
    arms = sorted({str(r["in.bench.arms"]) for r in ra if r.get("in.bench.arms")})
    return Comparison(
        a or Side("A"),
        b or Side("B"),
        draw_seed,
        N,
        resamples,
        seed,
        figures,
        discordant,
        arms="; ".join(arms),
    )


# -- the table --------------------------------------------------------------------------------

#: How each unit's figures are written.
_SPEC = {"%": ".1f", "ms": ".0f", "mm": ".2f", "s": ".2f", "": ".2f"}
#: The marker of a significant difference.
MARK = "†"


def _num(x: float | None, spec: str, sign: bool = False) -> str:
    if x is None:
        return "–"
    if math.isinf(x):
        return ("+" if sign and x > 0 else "-" if x < 0 else "") + "∞"
    return format(x, ("+" if sign else "") + spec)


def _cell(f: Figure) -> str:
    spec = _SPEC.get(f.unit, ".2f")
    cell = f"{_num(f.a, spec)} → {_num(f.b, spec)}"
    if f.diff is None:
        return cell + ", no finite Δ" if f.a is not None and f.b is not None else cell
    cell += f", Δ {_num(f.diff, spec, True)}"
    if f.lo is not None:
        cell += f" [{_num(f.lo, spec, True)}, {_num(f.hi, spec, True)}]"
    elif f.counted < MIN_COUNTED:
        cell += f" (n = {f.counted}: no interval)"
    else:  # most resamples left it undefined (a small group, ∞ on both sides)
        cell += " (no interval)"
    return cell + (f" {MARK}" if f.significant else "")


def _ordered(names: Sequence[str]) -> list[str]:
    """Fault types, the fault-free runs, the arms, then all (as the score's table)."""
    order = [*FAULT_TYPES, "none", *sorted(n for n in names if n.startswith("arm:")), "all"]
    return [n for n in order if n in names] + [n for n in names if n not in order]


def comparison_table(cmp: Comparison) -> str:
    """The comparison as Markdown: a header saying what A and B are, then per group the
    :data:`MAIN_MEASURES` as ``A → B, Δ [lo, hi]`` (significant ones marked :data:`MARK`)
    and the faulty draws accommodated by one method only."""
    shown = [m for m in MAIN_MEASURES if any(m in ms for ms in cmp.figures.values())]
    seed = (
        f"seed {cmp.seed}"
        if cmp.seed is not None
        else "seed not recorded in the folders (their draws match run by run)"
    )
    pct = round(100 * cmp.confidence)
    arms = f"arms {cmp.arms}; " if cmp.arms else ""
    lines = [
        f"A: {cmp.a.label}  ",
        f"B: {cmp.b.label}  ",
        f"{seed}; {arms}{cmp.runs} paired runs; {cmp.resamples} bootstrap resamples (seed "
        f"{cmp.bootstrap_seed}).",
        "",
    ]
    units = {m: MEASURE[m].unit for m in shown}
    head = ["group", "runs", *(f"{m} [{units[m]}]" if units[m] else m for m in shown)]
    head.append("accommodated by A only / B only (p)")
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in _ordered(list(cmp.figures)):
        ms = cmp.figures[g]
        runs = next(iter(ms.values())).runs if ms else 0
        d = cmp.discordant.get(g)
        disc = f"{d.a_only} / {d.b_only} (p = {d.p_value:.2g})" if d else "–"
        cells = [g, str(runs), *(_cell(ms[m]) if m in ms else "–" for m in shown), disc]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Each cell: A → B, Δ = B − A [{pct} % paired bootstrap interval] (percentage points "
        "for a %). The same draws (index) are resampled with replacement for A and B; "
        f"{MARK} significant: the interval excludes 0: were both methods alike on draws like "
        f"these, so clear a difference would come by chance in about {100 - pct} % of "
        f"benchmarks of as many runs (so among this table's many cells, about 1 in "
        f"{round(100 / (100 - pct))} is marked by chance alone where the methods are alike). "
        f"No interval below {MIN_COUNTED} draws counting in a figure. A stopped or lost "
        "run counts as an ∞ steady error: a figure ∞ has no finite Δ. "
        "The last column counts the faulty draws one method accommodated and the other did "
        "not, with McNemar's exact p.",
    ]
    return "\n".join(lines) + "\n"


def share_half_width(n: float, p: float = 0.5) -> float:
    """Half-width [percentage points] of the 95 % interval of a share ``p`` over ``n``
    counts: 1.96·√(p(1−p)/n), the binomial normal approximation (at most 50)."""
    if n <= 0:
        return 50.0
    return min(50.0, 100.0 * 1.96 * math.sqrt(p * (1.0 - p) / n))


def runs_per_fault_type(runs: int) -> float:
    """The expected runs of one fault type among ``runs`` benchmark runs (its first fault)."""
    from ftcontrol.benchmark.draws import FAULT_FREE

    return runs * (1.0 - FAULT_FREE) / len(FAULT_TYPES)


def few_runs_warning(runs: int) -> str | None:
    """The warning for a benchmark of fewer than :data:`MIN_RUNS` runs (None: enough)."""
    if runs >= MIN_RUNS:
        return None
    per = runs_per_fault_type(runs)
    return (
        f"warning: {runs} runs are fewer than the {MIN_RUNS} the statistics need: a share near "
        f"50 % is known to about ±{share_half_width(runs):.0f} points over all runs and "
        f"±{share_half_width(per):.0f} over one fault type (~{per:.0f} runs) (95 % interval, "
        "binomial normal approximation 1.96·√(p(1−p)/n)); differences between methods smaller "
        "than that cannot be told from chance (ftcontrol benchmark --compare gives the paired "
        "intervals)"
    )


def interval_summary(cmp: Comparison, measure: str = "accommodated_pct") -> str:
    """How wide ``measure``'s intervals of B − A are: over all runs, and the widest over one
    fault type (half-widths, in the measure's unit; percentage points for a share)."""
    unit = MEASURE[measure].unit
    what = " points" if unit == "%" else f" {unit}" if unit else ""
    out = []
    f = cmp.figures.get("all", {}).get(measure)
    if f is not None and f.half_width is not None:
        out.append(f"±{f.half_width:.1f}{what} over all runs ({f.counted} counted)")
    typed = [
        cmp.figures[k][measure]
        for k in FAULT_TYPES
        if measure in cmp.figures.get(k, {}) and cmp.figures[k][measure].half_width is not None
    ]
    if typed:
        w = max(typed, key=lambda x: x.half_width or 0.0)
        out.append(f"up to ±{w.half_width:.1f}{what} over one fault type ({w.group}, {w.counted})")
    pct = round(100 * cmp.confidence)
    return f"{pct} % intervals of B − A of {measure}: " + (
        ", ".join(out) if out else f"none (fewer than {MIN_COUNTED} runs count in a group)"
    )
