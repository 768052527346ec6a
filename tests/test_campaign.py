"""Campaigns: expansion, the local pool and Dask, interruption and resumption, the table."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import ftcontrol
from ftcontrol.campaign import load_campaign, run_campaign
from tests.conftest import TINY_LOCKS, campaign_files

ROOT = Path(__file__).parents[1]


def _files(tmp_path: Path, body: str, base_extra: str = "") -> Path:
    return campaign_files(tmp_path, body, base_extra=base_extra)


TINY = TINY_LOCKS


def _comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_expansion_is_the_grid_times_the_samples_and_deterministic(tmp_path: Path) -> None:
    path = _files(
        tmp_path, TINY + "\n[random]\nsamples = 2\nmass_factor = {uniform = [0.4, 0.9]}\n"
    )
    c = load_campaign(path)
    assert len(c.runs) == 3 * 2 * 2
    assert len({r.run_id for r in c.runs}) == len(c.runs)
    again = load_campaign(path)
    assert [r.run_id for r in again.runs] == [r.run_id for r in c.runs]
    assert all(0.4 <= r.values["mass_factor"] <= 0.9 for r in c.runs)
    first = c.runs[0]
    assert first.scenario["faults"] == [{"type": "lock", "time": 0.5, "joint": 1}]
    assert first.scenario["supervisor"]["enabled"] is False  # the controller axis
    assert first.scenario["controller"]["mass_factor"] == first.values["mass_factor"]
    path.write_text(path.read_text().replace("seed = 3", "seed = 4"))
    assert [r.run_id for r in load_campaign(path).runs] != [r.run_id for r in c.runs]


def test_every_grid_point_gets_the_same_draws(tmp_path: Path) -> None:
    """Common random numbers: runs that differ only by a grid value share their random draws
    and their seed, so that grid points are compared on the same faults (paired)."""
    body = TINY + "\n[random]\nsamples = 3\nmass_factor = {uniform = [0.3, 2.5]}\n"
    c = load_campaign(_files(tmp_path, body))
    by_draw: dict[tuple, list[dict]] = {}
    for r in c.runs:
        key = (r.values["mass_factor"], r.values["seed"])
        by_draw.setdefault(key, []).append(r.values)
    assert len(by_draw) == 3  # three draws, not one per run
    points = {tuple(sorted((k, v) for k, v in r.values.items() if k in c.grid)) for r in c.runs}
    for runs in by_draw.values():  # each draw is run at every grid point
        assert {tuple(sorted((k, v) for k, v in x.items() if k in c.grid)) for x in runs} == points
    times = sorted(k[0] for k in by_draw)
    assert len(set(times)) == 3 and all(0.3 <= x <= 2.5 for x in times)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (TINY + "\n[grid2]\n", r"unknown key 'grid2'"),
        ("[grid]\nfault_jiont = [1, 2]\n", r"unknown axis 'fault_jiont'; axes: fault_joint"),
        (
            "[grid]\nfault_joint = []\n",
            r"grid.fault_joint is empty: the campaign would expand "
            r"to no runs",
        ),
        ("[random]\nsamples = 0\n", r"random.samples = 0: the campaign would expand to no runs"),
        (
            "[grid]\ncontroller = ['robust']\n",
            r"grid.controller = 'robust' is not one of: "
            r"classic, fault_tolerant",
        ),
        ("[random]\nfault_time = {normal = [0, 1]}\n", r"unknown distribution 'normal'"),
        (
            '[random]\nfault_time = {uniform = ["a", "b"]}\n',
            r"random.fault_time: uniform takes \[low, high\], two finite numbers; got \['a', 'b'\]",
        ),
        (
            "[random]\nfault_joint = {integers = [3, 1]}\n",
            r"random.fault_joint: integers = \[3, 1\] has low > high; write \[1, 3\]",
        ),
        (
            "[random]\nfault_joint = {integers = [1.5, 3]}\n",
            r"integers takes \[low, high\], two integers",
        ),
        ("[random]\nfault_joint = {choice = []}\n", r"choice takes a non-empty list"),
        ("max_runs = 0\n" + TINY, r"max_runs must be ≥ 1, got 0"),
        ("colour = 1\n" + TINY, r"^campaign: unknown key 'colour'"),
        (
            "[fixed]\nfault_time = 0.5\n[grid]\nfault_time = [0.5]\n",
            r"axis 'fault_time' is set in more than one",
        ),
        ("max_runs = 4\n" + TINY, r"expands to 6 runs, more than max_runs = 4; pass --yes"),
        (
            TINY.replace("fault_time = 0.5", "fault_time = 9.0"),
            r"run 0 .* is not a valid scenario: faults\[0\].time = 9.0 s is outside the run",
        ),
        (
            "[random]\nfault_joint = {uniform = [1, 3]}\n",
            r"random.fault_joint: uniform draws real numbers, fault_joint takes int; "
            r"use integers",
        ),
        (
            "[random]\ncontroller = {choice = ['classic', 'smart']}\n",
            r"random.controller: choice value controller = 'smart' is not one of: classic",
        ),
        ("[blocks]\nadaptive = 3\n" + TINY, r"blocks.adaptive must be a table"),
    ],
)
def test_bad_campaigns_are_named(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(ftcontrol.ConfigError, match=message):
        load_campaign(_files(tmp_path, body))


@pytest.mark.parametrize(
    ("axis", "values"),
    [
        ("fault_joint", "[1, 2, 1]"),
        ("fault_time", "[0.5, 0.5]"),
        ("mass_factor", "[1, 1.0]"),  # the same number, once an integer
        ("controller", '["classic", "classic"]'),
        ("controller_kind", '["adaptive", "adaptive"]'),
    ],
)
def test_a_grid_axis_that_repeats_a_value_is_refused(
    tmp_path: Path, axis: str, values: str
) -> None:
    """A value twice on an axis is the same run twice (one row in the table, since rows are
    one per run id): refused, naming the axis and the value, whichever axis."""
    fixed = "[fixed]\nfault_type = 'lock'\n" + (
        "fault_time = 0.5\n" if axis != "fault_time" else ""
    )
    body = fixed + f"[grid]\n{axis} = {values}\n"
    with pytest.raises(
        ftcontrol.ConfigError, match=rf"^grid\.{axis} = .* repeats .*each value once"
    ):
        load_campaign(_files(tmp_path, body))


def test_every_error_of_a_campaign_file_is_in_one_message(tmp_path: Path) -> None:
    """Not the first error, then the next once it is fixed: every wrong key and value of the
    file at once, named as the file writes them, labelled as the campaign's."""
    path = _files(tmp_path, "")
    path.write_text(
        'name = "tiny"\nseed = -1\ncolour = "blue"\n'  # no base
        '[fixed]\nfault_type = "jam"\n'
        '[grid]\nfault_joint = [1, 1]\ncontroller = ["classic", "smart"]\n'
        '[random]\nsamples = 0\nmass_factor = {uniform = ["a", 1]}\n'
        "payload = {normal = [0, 1]}\n"
    )
    with pytest.raises(ftcontrol.ConfigError) as err:
        load_campaign(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: 9 problems:\n"), msg
    for named in (
        "campaign: missing required key 'base'",
        "seed must be ≥ 0, got -1",
        "campaign: unknown key 'colour'",
        "fixed.fault_type = 'jam' is not one of",
        "grid.fault_joint = [1, 1] repeats 1",
        "grid.controller = 'smart' is not one of: classic, fault_tolerant",
        "random.samples = 0",
        "random.mass_factor: uniform takes [low, high]",
        "random.payload: unknown distribution 'normal'",
    ):
        assert named in msg, named
    assert "scenario:" not in msg


def test_a_base_that_is_the_campaign_itself_is_named(tmp_path: Path) -> None:
    path = _files(tmp_path, TINY)
    path.write_text(path.read_text().replace('base = "base.toml"', 'base = "camp.toml"'))
    with pytest.raises(ftcontrol.ConfigError, match=r"^base = 'camp.toml' is this campaign file"):
        load_campaign(path)


def test_a_run_invalid_against_its_base_names_the_base(tmp_path: Path) -> None:
    """A base that is no scenario (here another campaign file): the runs' error names it."""
    path = _files(tmp_path, TINY)
    (tmp_path / "other.toml").write_text(path.read_text())
    path.write_text(path.read_text().replace('base = "base.toml"', 'base = "other.toml"'))
    with pytest.raises(ftcontrol.ConfigError, match=r"^run 0 .* of base 'other.toml' is not a"):
        load_campaign(path)


def test_a_negative_campaign_seed_is_named(tmp_path: Path) -> None:
    path = _files(tmp_path, TINY)
    path.write_text(path.read_text().replace("seed = 3", "seed = -1"))
    with pytest.raises(ftcontrol.ConfigError, match=r"^seed must be ≥ 0, got -1"):
        load_campaign(path)


def test_a_huge_grid_is_refused_before_it_is_expanded(tmp_path: Path, monkeypatch) -> None:
    """A million runs: refused from the grid's size, without building them (expanding them
    took 50 s and 3.4 GB)."""
    import ftcontrol.campaign as campaign

    def expanded(_: object) -> None:
        raise AssertionError("the runs were expanded before the size was checked")

    monkeypatch.setattr(campaign, "_expand", expanded)
    body = "[grid]\nfault_time = [" + ", ".join(f"{0.1 + k * 1e-4:.4f}" for k in range(1000))
    body += "]\n[random]\nsamples = 1000\nfault_joint = {integers = [1, 3]}\n"
    with pytest.raises(ftcontrol.ConfigError, match="expands to 1000000 runs, more than max_runs"):
        load_campaign(_files(tmp_path, "[fixed]\nfault_type = 'lock'\n" + body))


def test_more_runs_than_the_cap_with_confirmation(tmp_path: Path) -> None:
    assert len(load_campaign(_files(tmp_path, "max_runs = 4\n" + TINY), allow_large=True).runs) == 6


@pytest.fixture(scope="module")
def pool_rows(tiny_locks: Path) -> tuple[Path, list[dict]]:
    return tiny_locks, pq.read_table(tiny_locks / "out" / "results.parquet").to_pylist()


def test_every_results_column_carries_its_unit_and_description(pool_rows) -> None:
    """results.parquet's fields, read with pyarrow: each has a description (a column added
    without one fails here), and the units are the ones its name states."""
    tmp, rows = pool_rows
    schema = pq.read_schema(tmp / "out" / "results.parquet")
    meta = {f.name: {k.decode(): v.decode() for k, v in (f.metadata or {}).items()} for f in schema}
    assert set(meta) == set(rows[0])
    assert all(m.get("description") for m in meta.values()), [
        n for n, m in meta.items() if not m.get("description")
    ]
    assert meta["cartesian_rms_error_mm"]["unit"] == "mm"
    assert meta["detection_delay_s"]["unit"] == "s"
    assert meta["fault_joint_angle_rad"]["unit"] == "rad"
    torque = [n for n in meta if n.startswith("after_torque_peak_nm.")]
    assert torque and all(meta[n]["unit"] == "N·m" for n in torque)
    assert all(meta[n]["description"].endswith(n.split(".", 1)[1]) for n in torque)
    assert meta["status"]["unit"] == ""
    # faults_json counts joints from 1, as the campaign's fault_joint axis does
    for r in rows:
        (fault,) = json.loads(r["faults_json"])
        assert fault["joint"] == r["in.fault_joint"]


#: The unit a column name's last word states (README, "Outputs and their names").
_UNIT_OF_SUFFIX = {"_s": "s", "_mm": "mm", "_m": "m", "_rad": "rad", "_nm": "N·m", "_kg": "kg"}


def _naming_errors(names: list[str], units: dict[str, str], joints, params) -> list[str]:
    """Names breaking the one scheme: ``[in.]<snake_case>[.<joint | parameter | axis>]``,
    the unit in the last word of the base name (or none: a fraction, count or flag)."""
    bad = []
    for name in names:
        base, _, which = name.removeprefix("in.").partition(".")
        if not base.replace("_", "").isalnum() or base != base.lower():
            bad.append(f"{name}: not snake_case")
        if which and not name.startswith("in.") and which not in (*joints, *params, *"xyz"):
            bad.append(f"{name}: {which!r} is no joint, parameter or axis")
        stated = next((u for sfx, u in _UNIT_OF_SUFFIX.items() if base.endswith(sfx)), "")
        if not name.startswith("in.") and stated != units[name]:
            bad.append(f"{name}: the name says {stated!r}, the metadata {units[name]!r}")
    return bad


def test_one_naming_scheme_for_both_tables(pool_rows, tmp_path: Path) -> None:
    """results.parquet and timeseries.parquet name their columns one way: snake_case, the
    unit last, a joint's or a mass's column suffixed by its name after a dot (never its
    index), a window as a prefix."""
    from ftcontrol.result import synthetic_result
    from ftcontrol.writers.timeseries import read_timeseries_parquet, write_timeseries_parquet

    tmp, _ = pool_rows
    schema = pq.read_schema(tmp / "out" / "results.parquet")
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
    joints = ("joint1", "joint2", "joint3")  # the tiny campaign's SCARA
    params = ("m1", "m2", "m3")
    assert _naming_errors(list(units), units, joints, params) == []
    assert {"mass_relative_error.m1", "saturated_fraction.joint1"} <= set(units)
    windows = [n for n in units if n.startswith(("after_", "steady_", "final_"))]
    assert "after_cartesian_rms_error_mm" in windows and "after_unreachable_fraction" in windows
    r = synthetic_result()
    _, ts_units = read_timeseries_parquet(write_timeseries_parquet(r, tmp_path / "ts.parquet"))
    # the time series' units are in metadata, not in names: only the shape of names is checked
    ts_bad = _naming_errors(
        list(ts_units), dict.fromkeys(ts_units, ""), r.joint_names, r.param_names
    )
    assert [b for b in ts_bad if "the name says" not in b] == []
    assert {"q.joint1", "tau_cmd.joint3", "phi_hat.m2", "x.x", "x_des.y"} <= set(ts_units)


def test_a_tiny_campaign_on_the_local_pool(pool_rows) -> None:
    tmp, rows = pool_rows
    assert [r["index"] for r in rows] == list(range(6))
    assert all(r["status"] == "ok" for r in rows)
    # a lock's row says how much of the rest of the path the reduced arm reaches
    assert all(0.0 <= r["locked_arm_reach_fraction"] <= 1.0 for r in rows)
    for r in rows:  # the detector isolated every lock, whichever controller
        assert r["detected"] and r["diagnosed_type"] == "lock" and r["diagnosis_correct"]
    ft = {r["in.fault_joint"]: r for r in rows if r["in.controller"] == "fault_tolerant"}
    classic = {r["in.fault_joint"]: r for r in rows if r["in.controller"] == "classic"}
    # 1 s runs: the 0.5 s after the fault are mostly the switch's transient (measured 4.7 mm
    # against 35 mm); the full 3 s scenario gives 87× (tests/test_faults.py)
    assert ft[2]["after_cartesian_rms_error_mm"] * 5 < classic[2]["after_cartesian_rms_error_mm"]
    assert not (tmp / "out" / "parts").exists()  # gathered into one table


def test_same_file_and_seed_give_the_same_rows(pool_rows, tmp_path: Path) -> None:
    tmp, rows = pool_rows
    c = load_campaign(tmp / "camp.toml")
    run_campaign(c, tmp_path / "again", jobs=1)
    again = pq.read_table(tmp_path / "again" / "results.parquet").to_pylist()
    assert _comparable(again) == _comparable(rows)


def test_an_interrupted_campaign_keeps_its_rows_and_resumes(pool_rows, tmp_path: Path) -> None:
    c = load_campaign(_files(tmp_path, TINY))
    out = tmp_path / "out"
    seen: list[int] = []

    def stop_after_three(done: int, failed: int) -> None:
        seen.append(done)
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(c, out, jobs=2, progress=stop_after_three)
    assert seen == [1, 2, 3]  # one progress call a finished run
    kept = pq.read_table(out / "results.parquet").to_pylist()
    assert len(kept) == 3
    report = run_campaign(c, out, jobs=2)
    assert report.skipped == 3 and report.done == 6
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert sorted(r["run_id"] for r in rows) == sorted(r.run_id for r in c.runs)
    # The resumed table holds what one uninterrupted campaign gives, row for row.
    _, whole = pool_rows
    by_id = sorted(_comparable(rows), key=lambda r: r["run_id"])
    assert by_id == sorted(_comparable(whole), key=lambda r: r["run_id"])


def test_a_run_that_fails_is_a_row_and_the_campaign_goes_on(tmp_path: Path) -> None:
    body = TINY.replace("controller = [", "gain_scale = [1.0, 10000.0]\ncontroller = [")
    extra = "[drives]\nsaturation = false\n[simulation]\nmax_speed = 20.0\n"
    c = load_campaign(_files(tmp_path, body, extra))
    report = run_campaign(c, tmp_path / "out", jobs=2)
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert len(rows) == 12 and report.failed == 6
    bad = [r for r in rows if r["status"] != "ok"]
    assert {r["in.gain_scale"] for r in bad} == {10000.0}
    assert all(r["status"] == "diverged" and "diverged" in r["error"] for r in bad)


def test_the_same_campaign_on_a_dask_local_cluster(pool_rows, tmp_path: Path) -> None:
    import distributed  # in the test extra: a missing one fails here, it is not skipped

    tmp, rows = pool_rows
    c = load_campaign(tmp / "camp.toml")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        report = run_campaign(c, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert report.done == 6 and report.failed == 0
    dask_rows = pq.read_table(tmp_path / "dask" / "results.parquet").to_pylist()
    assert _comparable(dask_rows) == _comparable(rows)


def test_an_unreachable_scheduler_is_a_clear_error_and_nothing_starts(tmp_path: Path) -> None:
    import distributed  # noqa: F401  (the error below comes from it)

    c = load_campaign(_files(tmp_path, TINY))
    out = tmp_path / "out"
    with pytest.raises(
        ftcontrol.ConfigError,
        match=r"cannot reach the Dask scheduler at "
        r"'tcp://127.0.0.1:9' within 1 s",
    ):
        run_campaign(c, out, scheduler="tcp://127.0.0.1:9", connect_timeout=1.0)
    assert not out.exists()


@pytest.fixture
def silent_port() -> Iterator[int]:
    """A port that accepts connections and never answers (not a Dask scheduler)."""
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    srv.settimeout(0.2)
    stop = threading.Event()
    held: list[socket.socket] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield srv.getsockname()[1]
    stop.set()
    thread.join()
    for c in [*held, srv]:
        c.close()


def test_a_scheduler_that_accepts_and_never_answers_is_given_up_in_time(
    silent_port: int,
) -> None:
    """distributed's own timeout bounds the TCP connection, not the handshake after it: a
    peer that accepts and stays silent made Client() wait forever."""
    import time

    import distributed  # noqa: F401  (in the test extra)

    from ftcontrol.campaign import HANDSHAKE_GRACE, connect_scheduler

    address = f"tcp://127.0.0.1:{silent_port}"
    start = time.monotonic()
    with pytest.raises(ftcontrol.ConfigError, match=rf"'{address}' within 1 s .*handshake"):
        connect_scheduler(address, 1.0)
    assert time.monotonic() - start < 1.0 + 3 * HANDSHAKE_GRACE + 1.0


def test_overwrite_removes_nothing_when_the_scheduler_does_not_answer(
    pool_rows, tmp_path: Path, silent_port: int
) -> None:
    """The scheduler is reached before --overwrite removes anything: a refusal then leaves
    the folder as it was."""
    import shutil

    import distributed  # noqa: F401

    tmp, _ = pool_rows
    out = tmp_path / "out"
    shutil.copytree(tmp / "out", out)
    before = _snapshot(out)
    with pytest.raises(ftcontrol.ConfigError, match=r"127\.0\.0\.1"):
        run_campaign(
            load_campaign(tmp / "camp.toml"),
            out,
            scheduler=f"tcp://127.0.0.1:{silent_port}",
            connect_timeout=0.5,
            overwrite=True,
        )
    assert _snapshot(out) == before


def test_another_campaigns_table_is_refused(pool_rows, tmp_path: Path) -> None:
    tmp, _ = pool_rows
    other = load_campaign(_files(tmp_path, TINY.replace("[1, 2, 3]", "[1, 2]")))
    with pytest.raises(
        ftcontrol.ConfigError,
        match=r"holds campaign 'tiny' \(6 runs\), not "
        r"this one \('tiny', 4 runs\)",
    ):
        run_campaign(other, tmp / "out", jobs=1)
    assert len(pq.read_table(tmp / "out" / "results.parquet").to_pylist()) == 6


def test_rows_from_other_code_are_not_resumed_and_overwrite_removes_only_its_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--overwrite removes what ftcontrol wrote (its manifest lists it: the campaign's files,
    the last analysis' in any format) and nothing else: a user's files stay, in analysis/
    too, even one named as an analysis' figure; and it says what it removed."""
    import ftcontrol.campaign as campaign
    from ftcontrol.writers import manifest
    from ftcontrol.writers.analysis import write_analysis

    c = load_campaign(_files(tmp_path, TINY))
    out = tmp_path / "out"
    with monkeypatch.context() as m:  # as if an older ftcontrol had written the rows
        m.setattr(campaign, "code_fingerprint", lambda: "0123456789abcdef")
        run_campaign(c, out, jobs=2)
    assert set(manifest.read(out)) == {"campaign.json", "results.parquet"}  # the journal: gone
    write_analysis(out, fmt="pdf")
    (out / "notes.txt").write_text("mine")
    (out / "analysis" / "mine.pdf").write_text("mine")
    (out / "analysis" / "lock_angle_map.svg").write_text("my own figure, an analysis' name")
    with pytest.raises(ftcontrol.ConfigError, match=r"other ftcontrol code.*stale.*--overwrite"):
        run_campaign(c, out, jobs=1)
    said: list[str] = []
    report = run_campaign(c, out, jobs=2, overwrite=True, say=said.append)
    assert report.skipped == 0 and report.done == 6  # run again, not resumed
    assert (out / "notes.txt").read_text() == "mine"  # not the campaign's: kept
    assert (out / "analysis" / "mine.pdf").is_file()
    assert (out / "analysis" / "lock_angle_map.svg").is_file()
    assert not (out / "analysis" / "distributions.pdf").exists()  # its analysis, any format
    assert not (out / "analysis" / "summary.md").exists()
    (line,) = said
    assert "--overwrite removed" in line
    assert {"campaign.json", "results.parquet", "analysis/distributions.pdf"} <= {
        n.strip() for n in line.split(": ", 1)[1].split(",")
    }
    assert "notes.txt" not in line and "mine.pdf" not in line
    # the same code again: resumed (nothing to do), and --overwrite runs it afresh
    assert run_campaign(c, out, jobs=1).skipped == 6
    assert run_campaign(c, out, jobs=2, overwrite=True, say=said.append).skipped == 0


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file (its bytes) and folder (None) below ``folder``."""
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


def _parquet_of(path: Path, columns: dict) -> None:
    import pyarrow as pa

    pq.write_table(pa.table(columns), path)


#: Ways a campaign's folder is not what it says: each refused on resume, naming the file.
_NOT_A_CAMPAIGNS = {
    "corrupt-campaign-json": ("campaign.json", lambda p: p.write_text("{garbage")),
    "campaign-json-a-list": ("campaign.json", lambda p: p.write_text("[]")),
    "campaign-json-of-wrong-fields": (
        "campaign.json",
        lambda p: p.write_text('{"name": 5, "runs": "x", "signature": "s"}'),
    ),
    "campaign-json-without-fields": ("campaign.json", lambda p: p.write_text('{"a": 1}')),
    "campaign-json-utf16": ("campaign.json", lambda p: p.write_text("{}", encoding="utf-16")),
    "corrupt-results-parquet": ("results.parquet", lambda p: p.write_bytes(b"PAR1" + bytes(99))),
    "a-parquet-of-something-else": ("results.parquet", lambda p: _parquet_of(p, {"x": [1.0]})),
    "a-journal-line-not-a-row": ("rows.jsonl", lambda p: p.write_text('{"x": 1}\n')),
}


@pytest.mark.parametrize("case", sorted(_NOT_A_CAMPAIGNS))
def test_a_resume_of_a_folder_whose_files_are_no_campaigns_is_refused_untouched(
    pool_rows, tmp_path: Path, case: str
) -> None:
    """Resuming (same campaign, no --overwrite) reads campaign.json and the table first: one
    that is not a campaign's is refused with its name, before anything is written."""
    import shutil

    tmp, _ = pool_rows
    out = tmp_path / "out"
    shutil.copytree(tmp / "out", out)
    name, spoil = _NOT_A_CAMPAIGNS[case]
    spoil(out / name)
    before = _snapshot(out)
    with pytest.raises(ftcontrol.ConfigError, match=re.escape(str(out / name))) as err:
        run_campaign(load_campaign(tmp / "camp.toml"), out, jobs=1)
    assert "Traceback" not in str(err.value)
    assert _snapshot(out) == before
    if case == "a-parquet-of-something-else":  # which columns a campaign's table has
        assert "no column 'run_id', 'index', 'status'" in str(err.value)


def test_overwrite_refuses_a_users_file_of_a_name_it_writes_and_removes_nothing(
    pool_rows, tmp_path: Path
) -> None:
    """A file of the user's named as one a campaign writes (not in the manifest) is not
    written over: --overwrite refuses before it removes anything (the campaign's own files,
    which it would remove, stay too); a user's file named analysis is kept (a campaign does
    not write there)."""
    import shutil

    tmp, _ = pool_rows
    out = tmp_path / "out"
    shutil.copytree(tmp / "out", out, ignore=shutil.ignore_patterns("analysis"))
    (out / "score.md").write_text("my notes on the score")
    (out / "analysis").write_text("my analysis notes")
    before = _snapshot(out)
    other = load_campaign(_files(tmp_path, TINY.replace("[1, 2, 3]", "[1, 2]")))
    with pytest.raises(ftcontrol.ConfigError, match=r"score\.md' is not ftcontrol's"):
        run_campaign(other, out, jobs=1, overwrite=True)
    assert _snapshot(out) == before
    (out / "score.md").unlink()
    said: list[str] = []
    run_campaign(other, out, jobs=2, overwrite=True, say=said.append)
    assert (out / "analysis").read_text() == "my analysis notes"
    assert len(pq.read_table(out / "results.parquet")) == 4
    assert said and "results.parquet" in said[0]


def test_a_journal_line_cut_by_a_kill_keeps_the_rows_run_after_it(
    pool_rows, tmp_path: Path
) -> None:
    """A kill can cut the journal's last line short; the rows the resume appends go on lines
    of their own (not glued to the cut one, then skipped with it), and every one is in the
    table."""
    import json
    import shutil

    tmp, whole = pool_rows
    out = tmp_path / "out"
    shutil.copytree(tmp / "out", out)
    kept = [r for r in whole if r["index"] in (0, 3)]
    (out / "results.parquet").unlink()
    journal = "".join(json.dumps(r) + "\n" for r in kept) + '{"run_id": "abc", "ind'
    (out / "rows.jsonl").write_text(journal)
    report = run_campaign(load_campaign(tmp / "camp.toml"), out, jobs=2)
    assert report.skipped == 2 and report.done == 6
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert sorted(r["index"] for r in rows) == list(range(6))
    assert not (out / "rows.jsonl").exists()


CAMPAIGNS = sorted((Path(__file__).parents[1] / "campaigns").glob("*.toml"))


def test_the_bundled_campaigns_are_found() -> None:
    assert {p.stem for p in CAMPAIGNS} >= {"lock_sweep", "redundancy_price"}


@pytest.mark.parametrize("path", CAMPAIGNS, ids=lambda p: p.stem)
def test_every_bundled_campaign_expands_and_validates(path: Path) -> None:
    import math
    import tomllib

    c = load_campaign(path)  # validated every run's scenario and the cap
    data = tomllib.loads(path.read_text())
    grid = data.get("grid", {})
    samples = data.get("random", {}).get("samples", 1)
    assert len(c.runs) == math.prod(len(v) for v in grid.values()) * samples
    assert len({r.run_id for r in c.runs}) == len(c.runs)


def test_the_price_of_the_lock_tolerant_redundancy(tmp_path: Path) -> None:
    """Before any fault the lock-tolerant trajectory saturates joint 1 longer and tracks worse
    (README: 10.6 % against 6.1 %, 5.6 against 4.0 mm)."""
    c = load_campaign(Path(__file__).parents[1] / "campaigns" / "redundancy_price.toml")
    run_campaign(c, tmp_path / "out", jobs=1)
    rows = {
        r["in.redundancy"]: r
        for r in pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    }
    paper, tolerant = rows["paper"], rows["fault_tolerant"]
    assert paper["status"] == tolerant["status"] == "ok"
    assert tolerant["saturated_fraction.joint1"] > paper["saturated_fraction.joint1"]
    assert tolerant["cartesian_rms_error_mm"] > paper["cartesian_rms_error_mm"]


def test_a_resume_runs_exactly_the_missing_runs(pool_rows, tmp_path: Path) -> None:
    """Not the first rows but runs 1 and 4 kept (a pool finishes out of order): the resume
    must run the other four, whatever their place, and the table then equals a whole run."""
    import json
    import shutil

    tmp, whole = pool_rows
    out = tmp_path / "out"
    shutil.copytree(tmp / "out", out)
    kept = [r for r in whole if r["index"] in (1, 4)]
    (out / "results.parquet").unlink()
    (out / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept))
    c = load_campaign(tmp / "camp.toml")
    report = run_campaign(c, out, jobs=2)
    assert report.skipped == 2 and report.done == 6
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(6))
    assert _comparable(sorted(rows, key=lambda r: r["index"])) == _comparable(
        sorted(whole, key=lambda r: r["index"])
    )


def test_integer_draws_cover_their_inclusive_range(tmp_path: Path) -> None:
    from ftcontrol.campaign import AXES, _draw

    rng = np.random.default_rng(0)
    got = {_draw({"integers": [1, 3]}, rng, AXES["fault_joint"], "x") for _ in range(200)}
    assert got == {1, 2, 3}


def test_a_row_counts_withdrawn_and_revised_diagnoses_apart() -> None:
    """Benchmark run 209: a lost gain revised to stuck (a revision, not a withdrawal)."""
    from ftcontrol.benchmark import draw_scenario
    from ftcontrol.campaign import result_row
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    data, _ = draw_scenario(0, 209)
    r = simulate(parse_scenario(data, "bench 209"))
    row = result_row(r, compute_metrics(r))
    ended = [d["ended"] for d in r.diagnoses]
    assert "revised" in ended
    assert row["diagnoses_withdrawn"] == ended.count("withdrawn")
    assert row["locked_arm_reach_fraction"] is None  # a lock's geometry: not for a stuck drive
    # where the fault hit: the joint's angle and the tool's position at the fault's instant
    k = int(np.flatnonzero(np.isclose(r.t, 0.983, atol=1e-9))[0])
    assert row["fault_joint_angle_rad"] == r.q[k, 0]
    assert (row["fault_x_m"], row["fault_y_m"]) == tuple(r.x[k])
    assert row["n_faults"] == 1 and row["false_alarms"] == sum(
        1
        for d in compute_metrics(r)["faults"]["diagnoses"]
        if d["false_alarm"] and not d.get("revises")
    )


def test_a_row_counts_each_withdrawn_false_alarm_and_none_without_a_detector() -> None:
    """Thresholds far below the model's error (tests/test_faults.py): several false alarms,
    each withdrawn, counted once in the row; with the detector off, no section, zero alarms."""
    import copy
    import tomllib

    from ftcontrol.campaign import result_row
    from ftcontrol.metrics import compute_metrics
    from ftcontrol.scenario import parse_scenario
    from ftcontrol.sim import simulate

    base = tomllib.loads((ROOT / "scenarios" / "scara_nominal.toml").read_text())
    data = copy.deepcopy(base)
    data["duration"] = 1.5
    data["fdi"] = {"thresholds": [0.6, 0.4, 0.1]}
    data["reconfiguration"] = {"enabled": True}
    r = simulate(parse_scenario(data, "alarms"))
    row = result_row(r, compute_metrics(r))
    withdrawn = [d for d in r.diagnoses if d["ended"] == "withdrawn"]
    assert len(withdrawn) >= 2
    assert row["diagnoses_withdrawn"] == len(withdrawn)
    assert row["false_alarms"] == compute_metrics(r)["faults"]["false_alarms"] >= 2
    data = copy.deepcopy(base)
    data["duration"] = 0.3
    data["fdi"] = {"enabled": False}
    r = simulate(parse_scenario(data, "quiet"))
    row = result_row(r, compute_metrics(r))
    assert row["false_alarms"] == 0 and row["diagnoses_withdrawn"] == 0 and row["n_faults"] == 0


def test_the_progress_prints_a_line_every_tenth_off_a_terminal(monkeypatch) -> None:
    """A line every tenth; the time left is the elapsed time scaled by what remains (a clock
    of 1 s per run: after 4 of 20, 16 s left)."""
    import io

    from ftcontrol import campaign as cp

    clock = iter(float(k) for k in range(100))
    monkeypatch.setattr(cp.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    progress = cp.CampaignProgress(20, stream=out)
    for done in range(1, 21):
        progress(done, 0)
    lines = out.getvalue().splitlines()
    assert lines[1].endswith("runs 4/20 done, 0 failed, 16 s left")
    assert [ln.split("runs ")[1].split(" done")[0] for ln in lines] == [
        f"{k}/20" for k in range(2, 21, 2)
    ]
    assert lines[-1].endswith("0 failed, 0 s left")


def test_benchmark_params_that_is_a_folder_says_so(tmp_path: Path) -> None:
    from tests.conftest import cli

    (tmp_path / "p").mkdir()
    r = cli("benchmark", "--out", str(tmp_path / "b"), "--params", str(tmp_path / "p"))
    assert r.returncode == 2, r.stderr
    assert "is a folder, not a file" in r.stderr and "does not exist" not in r.stderr
    assert not (tmp_path / "b").exists()


def test_a_benchmark_records_its_score_and_overwrite_removes_it(tmp_path: Path) -> None:
    """score.json and score.md are recorded in the manifest with the table: --overwrite
    removes them (and says so), a user's file beside them stays."""
    from ftcontrol.writers import manifest
    from tests.conftest import cli

    out = tmp_path / "b"
    first = cli("benchmark", "--out", str(out), "--runs", "1", "--jobs", "1")
    assert first.returncode == 0, first.stderr
    assert set(manifest.read(out)) == {"campaign.json", "results.parquet", "score.json", "score.md"}
    (out / "notes.txt").write_text("mine")
    again = cli("benchmark", "--out", str(out), "--runs", "1", "--jobs", "1", "--overwrite")
    assert again.returncode == 0, again.stderr
    assert "--overwrite removed 4 files" in again.stderr and "score.md" in again.stderr
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "score.md").is_file()


# -- the supervisor: its axes, its [blocks] tables --------------------------------------------

PLUGIN = "tests.plugin_supervisor:BrakeDiagnosed"
ONE_LOCK = '[fixed]\nfault_type = "lock"\nfault_time = 0.5\nfault_joint = 2\n'


def test_the_controller_axis_sets_the_supervisor_over_an_old_spelled_base(
    tmp_path: Path,
) -> None:
    """classic / fault_tolerant set [supervisor] enabled; a base in the old [reconfiguration]
    spelling is split into [supervisor] and [reference] first (not refused as both)."""
    old = '[reconfiguration]\nmethod = "jacobian"\nstop_time = 0.3\n'
    c = load_campaign(_files(tmp_path, TINY, base_extra=old))
    assert "reconfiguration" in c.base_data  # the base as its file has it (campaign.json)
    for r in c.runs:
        assert "reconfiguration" not in r.scenario
        enabled = r.values["controller"] == "fault_tolerant"
        assert r.scenario["supervisor"] == {"stop_time": 0.3, "enabled": enabled}
        assert r.scenario["reference"] == {"method": "jacobian"}


def test_a_supervisor_plugin_is_an_axis_with_its_blocks_table(tmp_path: Path) -> None:
    """supervisor_kind swaps the bundled supervisor for a plug-in, its parameters from the
    campaign's [blocks."module:Class"] table; the kind axes go first, so the controller axis
    sets the swapped-in supervisor's switch (not one the swap then drops). A plug-in run runs."""
    from ftcontrol.campaign import run_one

    body = (
        ONE_LOCK + f'[grid]\nsupervisor_kind = ["reconfigure", "{PLUGIN}"]\n'
        f'[blocks."{PLUGIN}"]\ndelay = 0.02\n'
    )
    c = load_campaign(_files(tmp_path, body))
    by_kind = {r.values["supervisor_kind"]: r for r in c.runs}
    assert by_kind[PLUGIN].scenario["supervisor"] == {"kind": PLUGIN, "delay": 0.02}
    assert "supervisor" not in by_kind["reconfigure"].scenario  # the base's: the bundled one
    row = run_one(by_kind[PLUGIN])
    assert row["status"] == "ok", row["error"]
    assert row["diagnosed_type"] == "lock" and row["safe_stop_s"] is None

    # a base with the plug-in: the controller axis (listed first) after the swap back
    base = f'[supervisor]\nkind = "{PLUGIN}"\n'
    body = ONE_LOCK + '[grid]\ncontroller = ["classic"]\nsupervisor_kind = ["reconfigure"]\n'
    (run,) = load_campaign(_files(tmp_path, body, base_extra=base)).runs
    assert run.scenario["supervisor"] == {"kind": "reconfigure", "enabled": False}


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (  # a supervisor plug-in's table: validated by its declaration
            ONE_LOCK + f'[grid]\nsupervisor_kind = ["{PLUGIN}"]\n[blocks."{PLUGIN}"]\ndleay = 1\n',
            r"run 0 .* is not a valid scenario: supervisor: unknown key 'dleay'; valid keys: "
            r"delay, kind",
        ),
        (  # and by its check()
            ONE_LOCK + f'[grid]\nsupervisor_kind = ["{PLUGIN}"]\n'
            f'[blocks."{PLUGIN}"]\ndelay = 0.0001\n',
            r"supervisor.delay = 0.0001 s is shorter than one control period",
        ),
        (  # the classic/fault-tolerant switch of a plug-in that has none
            ONE_LOCK + f'[grid]\nsupervisor_kind = ["{PLUGIN}"]\ncontroller = ["classic"]\n',
            r"supervisor: unknown key 'enabled'; valid keys: delay, kind",
        ),
        (  # a typo'd import path: named, with the kinds the runs swap in
            ONE_LOCK + '[grid]\ndetector_kind = ["momentum", "examples.detectors:StallDetector"]'
            '\n[blocks."examples.detector:StallDetector"]\nwindow = 0.01\n',
            r'blocks."examples.detector:StallDetector" is not the kind of any block the '
            r"campaign's runs swap in .*: examples.detectors:StallDetector$",
        ),
        (  # a table of a kind no axis swaps in
            ONE_LOCK + f'[blocks."{PLUGIN}"]\ndelay = 0.02\n',
            r'blocks."tests.plugin_supervisor:BrakeDiagnosed" is not the kind .*: none: the '
            r"campaign has no controller_kind / detector_kind / supervisor_kind axis",
        ),
        (  # the base's own kind: its parameters are the base's table
            ONE_LOCK + '[blocks."reconfigure"]\nstop_time = 0.3\n',
            r"blocks.\"reconfigure\": 'reconfigure' is the base scenario's own \[supervisor\] "
            r"kind; its parameters are the base's \[supervisor\] table",
        ),
    ],
    ids=["unknown-key", "check", "no-switch", "typo", "no-axis", "base-kind"],
)
def test_a_supervisor_or_blocks_table_in_error_is_named(
    tmp_path: Path, body: str, message: str
) -> None:
    with pytest.raises(ftcontrol.ConfigError, match=message):
        load_campaign(_files(tmp_path, body))


# -- the blocks that ran, in the table -----------------------------------------------------------

STALL = "examples.detectors:StallDetector"


def test_the_table_names_the_blocks_each_run_ran_with_their_parameters(tmp_path: Path) -> None:
    """Catches results.parquet not saying what ran: a kind axis' value alone lacks the
    parameters of its [blocks] table and the bundled blocks' defaults, which no campaign file
    holds. Per run and role: the kind that ran, and its parameters as JSON text with sorted
    keys (the plug-in's from the [blocks] table, its other ones the declaration's defaults;
    the bundled controller's gains from the base scenario), each column described."""
    import tomllib

    body = (
        ONE_LOCK + f'[grid]\ndetector_kind = ["momentum", "{STALL}"]\n'
        f'[blocks."{STALL}"]\nconfirm = 8\nstop = 0.0002\n'
    )
    report = run_campaign(load_campaign(_files(tmp_path, body)), tmp_path / "out", jobs=1)
    assert report.failed == 0
    table = pq.read_table(tmp_path / "out" / "results.parquet")
    by_kind = {r["in.detector_kind"]: r for r in table.to_pylist()}
    assert set(by_kind) == {"momentum", STALL}
    stall, momentum = by_kind[STALL], by_kind["momentum"]
    assert stall["detector_kind"] == STALL
    assert momentum["detector_kind"] == "momentum"
    params = json.loads(stall["detector_params_json"])
    assert params == {"confirm": 8, "stop": 0.0002, "window": 0.01, "fraction": 0.1}
    assert "observer_gain" in json.loads(momentum["detector_params_json"])  # its own
    base = tomllib.loads((ROOT / "scenarios" / "scara_nominal.toml").read_text())["controller"]
    for r in by_kind.values():
        assert r["controller_kind"] == "adaptive"
        assert json.loads(r["controller_params_json"])["kv"] == base["kv"]
        assert r["supervisor_kind"] == "reconfigure"
        assert json.loads(r["supervisor_params_json"])["enabled"] is True
        for role in ("controller", "detector", "supervisor"):
            text = r[f"{role}_params_json"]
            assert text == json.dumps(json.loads(text), sort_keys=True)  # sorted keys
    for role in ("controller", "detector", "supervisor"):
        for what in ("kind", "params_json"):
            meta = table.schema.field(f"{role}_{what}").metadata
            assert role in meta[b"description"].decode(), (role, what)
