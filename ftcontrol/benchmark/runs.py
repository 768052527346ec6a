"""The benchmark's runs as a campaign."""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from ftcontrol.benchmark.draws import DEFAULT_RUNS, draw_scenario
from ftcontrol.campaign import BLOCKS_KEY, Campaign, RunSpec, build_scenario
from ftcontrol.errors import ConfigError


def benchmark_runs(
    seed: int = 0,
    runs: int = DEFAULT_RUNS,
    *,
    controller: str | None = None,
    detector: str | None = None,
    classic: bool = False,
    blocks: Mapping[str, Mapping[str, Any]] | None = None,
) -> Campaign:
    """The benchmark's runs as a campaign (for :func:`ftcontrol.campaign.run_campaign`).

    Args:
        seed: Seed of every draw (and of each run's own seed).
        runs: Number of runs (≥ 1).
        controller, detector: Kinds to score instead of the bases' (a bundled name or a
            plug-in's ``module:Class``), with parameters from ``blocks[kind]`` (or the kind's
            defaults).
        classic: Score the classic controller (no reconfiguration).
        blocks: Parameter tables by kind.

    Raises:
        ConfigError: A bad count, kind or parameter table; every run's scenario is validated.
    """
    from ftcontrol.scenario import parse_scenario

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"--runs must be a whole number ≥ 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--seed must be a whole number ≥ 0, got {seed!r}")
    values: dict[str, Any] = {}
    if controller is not None:
        values["controller_kind"] = controller
    if detector is not None:
        values["detector_kind"] = detector
    specs = []
    tables = {k: dict(v) for k, v in (blocks or {}).items()}
    used: set[str] = set()
    for i in range(runs):
        data, drawn = draw_scenario(seed, i)
        data["seed"] = int(np.random.SeedSequence([seed, i]).generate_state(1)[0] % 2**31)
        data[BLOCKS_KEY] = copy.deepcopy(tables)
        scenario = build_scenario(data, values)
        # a table for the kind a section already has tunes that block (the base's own keys
        # are overridden); one for a swapped-in kind was applied by build_scenario
        for section, default in (("controller", None), ("fdi", "momentum")):
            kind = scenario.get(section, {}).get("kind", default)
            if kind in tables:
                used.add(kind)
                scenario[section] = scenario.get(section, {}) | copy.deepcopy(tables[kind])
        if classic:
            scenario["supervisor"]["enabled"] = False
        try:
            parse_scenario(scenario, f"benchmark run {i}")
        except ConfigError as exc:
            raise ConfigError(f"benchmark run {i}: {exc}") from None
        run_values = {f"bench.{k}": v for k, v in drawn.items()} | values | {"classic": classic}
        run_id = hashlib.sha1(json.dumps(scenario, sort_keys=True).encode()).hexdigest()[:12]
        specs.append(RunSpec(i, run_id, run_values, scenario))
    unused = sorted(set(tables) - used)
    if unused:
        ran = f"controller: {controller or 'adaptive'}, detector: {detector or 'momentum'}"
        raise ConfigError(
            f"--params: blocks.{unused[0]!r} is not the kind of any block the benchmark runs "
            f"({ran}); name it with --controller or --detector"
        )
    name = "fault_benchmark" + ("_classic" if classic else "")
    return Campaign(name, "ftcontrol.benchmark", {}, seed, runs, {}, {}, {}, runs, specs)
