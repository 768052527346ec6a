"""Numba's cache: named by the code's fingerprint, so that a change anywhere compiles afresh."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from ftcontrol._cache import code_fingerprint

PROBE = (
    "import ftcontrol, numba.core.config as c, ftcontrol._cache as k; "
    "print(c.CACHE_DIR); print(k.code_fingerprint())"
)


def _probe(env: dict[str, str]) -> list[str]:
    full = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"} | env
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env=full, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_the_cache_is_named_by_the_code_and_old_ones_are_pruned(tmp_path: Path) -> None:
    root = tmp_path / "ftcontrol"
    old = root / "numba-0123456789abcdef"
    recent = root / "numba-fedcba9876543210"
    mine = root / "notes"  # not a cache ftcontrol made: kept
    for d in (old, recent, mine):
        d.mkdir(parents=True)
    week = 8 * 24 * 3600
    os.utime(old, (old.stat().st_atime - week, old.stat().st_mtime - week))
    cache_dir, fp = _probe({"XDG_CACHE_HOME": str(tmp_path)})
    assert fp == code_fingerprint() and len(fp) == 16
    assert Path(cache_dir) == root / f"numba-{fp}" and Path(cache_dir).is_dir()
    assert not old.exists() and recent.is_dir() and mine.is_dir()


def test_a_cache_dir_the_user_set_is_left_alone(tmp_path: Path) -> None:
    cache_dir, _ = _probe({"NUMBA_CACHE_DIR": str(tmp_path / "mine")})
    assert Path(cache_dir) == tmp_path / "mine"


def test_the_fingerprint_follows_every_source_file(tmp_path: Path) -> None:
    import importlib.util
    import shutil

    src = Path(__file__).parents[1]
    shutil.copytree(
        src / "ftcontrol", tmp_path / "ftcontrol", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copytree(src / "models", tmp_path / "models")

    def fingerprint() -> str:
        spec = importlib.util.spec_from_file_location(
            "cache_copy", tmp_path / "ftcontrol" / "_cache.py"
        )
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod.code_fingerprint()

    first = fingerprint()
    assert first == code_fingerprint()  # the copy is the same code
    with open(tmp_path / "ftcontrol" / "blocks" / "reference.py", "a") as f:
        f.write("# a change in a module other functions call\n")
    second = fingerprint()
    assert second != first
    (tmp_path / "models" / "scara_3dof" / "scara_3dof.xml").write_text("<mujoco/>")
    third = fingerprint()
    assert third not in (first, second)
    # a writer holds no compiled code: editing a figure does not recompile the loop
    with open(tmp_path / "ftcontrol" / "writers" / "plots.py", "a") as f:
        f.write("# a figure's change\n")
    assert fingerprint() == third


def test_the_writers_hold_no_compiled_code() -> None:
    """What the fingerprint leaves out must not define or feed compiled code: no Numba in
    it, and no compiled module imports it."""
    import re

    from ftcontrol._cache import NOT_COMPILED

    uses_numba = re.compile(r"^\s*(import numba|from numba)|@(numba\.)?(njit|cfunc|jit)\b", re.M)
    src = Path(__file__).parents[1] / "ftcontrol"
    left_out = [src / p for p in NOT_COMPILED]
    assert all(p.exists() for p in left_out)
    for p in left_out:
        for f in [p] if p.is_file() else p.rglob("*.py"):
            assert not uses_numba.search(f.read_text()), f
    modules = [
        p.relative_to(src.parent).with_suffix("").as_posix().replace("/", ".") for p in left_out
    ]
    for f in src.rglob("*.py"):
        text = f.read_text()
        if uses_numba.search(text):
            for module in modules:
                assert module not in text, f"{f} imports {module}"


_MANGLE = """
import sys
import numba
import numpy as np
import ftcontrol  # noqa: F401  (names records by layout)
from numba.core.funcdesc import default_mangler

if sys.argv[1] == "after_others":  # this process makes other record types first
    for k in range(5):
        numba.from_dtype(np.dtype([("z%d" % k, "<f8")]))
r4 = numba.from_dtype(np.dtype([("q", "<f8", (4,)), ("t", "<f8")]))
r6 = numba.from_dtype(np.dtype([("q", "<f8", (6,)), ("t", "<f8")]))
print(default_mangler("hook", [r4]), default_mangler("hook", [r6]))
"""


def test_a_records_compiled_name_is_its_layout_in_every_process() -> None:
    """Numba names a function of a record by a counter of the process that made the record's
    type: cached code of two different records, compiled in two processes, could carry one
    name, and the first loaded then ran for both (the plain arm's run after the UR5e's in one
    process wrote a non-finite torque, then corrupted the heap). With ftcontrol imported, two
    fresh interpreters that make record types in different orders name each record alike, and
    a 4-joint and a 6-joint layout apart."""
    names = [
        subprocess.run(
            [sys.executable, "-c", _MANGLE, order], capture_output=True, text=True, check=True
        ).stdout.split()
        for order in ("first", "after_others")
    ]
    assert names[0] == names[1], names
    assert names[0][0] != names[0][1], names
