"""The README's measured tables are what ``bench/readme_tables.py`` measures at this commit
(timing tables aside), and the script's own mechanics: markers, the diff, the rewrite, the
timing cells kept.

The per-table tests run every scenario behind the README's numbers (about 35 s with a warm
Numba cache on 2 cores): a change to the code that moves a number the README quotes fails
here, with the diff; ``.venv/bin/python bench/readme_tables.py --write`` then updates them.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "bench" / "readme_tables.py"
_spec = importlib.util.spec_from_file_location("readme_tables", SCRIPT)
assert _spec is not None and _spec.loader is not None
rt = importlib.util.module_from_spec(_spec)
sys.modules["readme_tables"] = rt
_spec.loader.exec_module(rt)

MEASURED = [t for t in rt.TABLES if not t.timing]


def test_every_measured_table_of_the_readme_is_marked() -> None:
    found = rt.regions(rt.README.read_text())
    rt.check_markers(found)  # each table once, no unknown marker, timing flags as registered
    assert {t.name for t in rt.TABLES if t.timing} == {
        "perf_closed_loop",
        "perf_plugin",
        "campaign_throughput",
    }
    for r in found.values():
        assert r.body[-1] == "", f"{r.name}: a blank line closes the table before its end marker"
        assert r.body[0].startswith("| "), f"{r.name}: the table starts right after its marker"


@pytest.mark.parametrize("table", MEASURED, ids=lambda t: t.name)
def test_the_committed_table_is_what_the_code_measures(table: rt.Table) -> None:
    body = rt.regions(rt.README.read_text())[table.name].body
    d = rt.diff(table.name, body, rt.expected_body(table, body, timings=False))
    assert not d, (
        f"README.md's table {table.name!r} ({table.source}) differs from what this commit "
        f"measures; `.venv/bin/python bench/readme_tables.py --write --only {table.name}` "
        f"rewrites it (then check the prose that quotes it):\n{d}"
    )


def _fake(value: str) -> tuple[rt.Table, ...]:
    """Two tables: one measured (a number, and a timing cell), one a timing table."""

    def measured(timings: bool) -> str:
        wall = "0.5 s" if timings else rt.TIMING
        return f"| quantity | value |\n|---|---|\n| x | {value} |\n| run time | {wall} |"

    return (
        rt.Table("fake", "test", measured),
        rt.Table("fake_speed", "test", lambda timings: "| a |\n|---|\n| 9 µs |", timing=True),
    )


DOC = """# Doc

<!-- table: fake -->
| quantity | value |
|---|---|
| x | 1.0 |
| run time | 7 s |

<!-- /table -->

Prose.

  <!-- table: fake_speed, timing -->
  | a |
  |---|
  | 3 µs |

  <!-- /table -->
"""


def test_check_prints_the_diff_of_a_changed_number_and_write_fixes_it(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(DOC)
    said: list[str] = []
    assert rt.check(readme=readme, out=said.append, tables=_fake("1.0")) == 0
    assert rt.check(readme=readme, out=said.append, tables=_fake("1.1")) == 1
    d = next(s for s in said if s.startswith("---"))
    changed = [line for line in d.splitlines() if line[:1] in "+-" and line[1:3] != line[:1] * 2]
    assert changed == ["-| x | 1.0 |", "+| x | 1.1 |"]  # the timing cell is kept: no diff
    assert "fake_speed: a timing table, not checked" in said

    rt.write(readme=readme, out=said.append, tables=_fake("1.1"))
    text = readme.read_text()
    assert "| x | 1.1 |" in text and "| run time | 7 s |" in text  # timing cell kept
    assert "  | 3 µs |" in text  # a timing table is kept without --timings
    assert text.replace("1.1", "1.0") == DOC  # nothing else changed
    assert rt.check(readme=readme, out=said.append, tables=_fake("1.1")) == 0

    rt.write(timings=True, readme=readme, out=said.append, tables=_fake("1.1"))
    text = readme.read_text()
    assert "| run time | 0.5 s |" in text and "  | 9 µs |" in text  # indent kept


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (DOC.replace("<!-- /table -->\n\nProse", "Prose"), "opens inside another"),
        (DOC.replace("<!-- table: fake -->\n", ""), "without an opening marker"),
        (DOC.replace("fake_speed, timing", "fake_speed"), "should read <!-- table: fake_speed, "),
        (DOC.replace("table: fake -->", "table: other -->"), "no markers for table 'fake'"),
    ],
)
def test_bad_markers_are_refused(tmp_path: Path, doc: str, message: str) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(doc)
    with pytest.raises(rt.MarkerError, match=message):
        rt.check(readme=readme, out=lambda s: None, tables=_fake("1.0"))


def test_the_command_line_exits_1_with_the_diff(tmp_path: Path) -> None:
    """``--check`` on a README whose nominal run was edited by hand: status 1 and the diff;
    an unknown ``--only`` name: status 2."""
    text = rt.README.read_text()
    body = "\n".join(rt.regions(text)["nominal"].body)
    edited = body.replace("| false alarms of the fault detector | 0 |", "| false alarms of the "
                          "fault detector | 3 |")  # fmt: skip
    assert edited != body
    readme = tmp_path / "README.md"
    readme.write_text(text.replace(body, edited))
    run = [sys.executable, str(SCRIPT), "--readme", str(readme)]
    done = subprocess.run([*run, "--check", "--only", "nominal"], capture_output=True, text=True)
    assert done.returncode == 1, done.stderr
    assert "-| false alarms of the fault detector | 3 |" in done.stdout
    assert "+| false alarms of the fault detector | 0 |" in done.stdout
    bad = subprocess.run([*run, "--check", "--only", "nope"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown table" in bad.stderr


def test_the_leaderboard_record_is_this_commits_and_scores_every_fault() -> None:
    """The README's benchmark tables are rendered from ``bench/results/leaderboard.json``
    (its runs take too long to measure again here): the record must come from this commit's
    code, models, scenarios and examples (``bench/leaderboard.py`` run again after any change
    to them), on the default seed and run count, every method of the script in it; and in
    each method's score the outcomes add up to the runs and every fault is counted."""
    import leaderboard

    from ftcontrol.benchmark import DEFAULT_RUNS

    rec = leaderboard.load()
    assert rec["provenance"] == leaderboard.provenance(), (
        "bench/results/leaderboard.json was recorded by other code: run "
        "`.venv/bin/python bench/leaderboard.py`, then `bench/readme_tables.py --write`"
    )
    assert (rec["seed"], rec["runs"]) == (0, DEFAULT_RUNS)
    assert [m["name"] for m in rec["methods"]] == [m.name for m in leaderboard.METHODS]
    for m in rec["methods"]:
        s = m["score"]
        assert s["runs"] == DEFAULT_RUNS, m["name"]
        assert sum(s["overall"]["outcomes"].values()) == DEFAULT_RUNS, m["name"]
        assert sum(b["runs"] for b in s["by_arm"].values()) == DEFAULT_RUNS, m["name"]
        faults = s["overall"]["faults"]
        assert sum(b["faults"] for b in s["by_type"].values()) == faults, m["name"]
        assert s["overall"]["never_detectable"] == len(s["never_detectable"]), m["name"]
