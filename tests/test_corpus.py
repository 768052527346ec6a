"""The project's own corpus of bad and borderline input (issue 11), as a hostile but realistic
user types it: every command of the CLI (``tests/corpus/cli.toml``, one ``[[case]]`` a command
line) and the public Python API (:data:`API_CASES` below).

Each case states what must happen, and the harness checks it the same way for every case:

* a **refusal**: exit status 2 (API: the documented exception, an ``FtcontrolError`` unless
  the case says otherwise), no Python traceback, a message that names the key, value or file
  at fault (the case's ``names``, matched without regard to case, ``a|b`` for either) and
  does not begin with a bare "." or ":" (a top-level key printed as ``.duration``), and
  **nothing written**: the case's folder byte for byte as it was (every file and folder,
  snapshotted before and after);
* an **accepted** borderline input: exit status 0 (API: no exception) and the outputs there;
* **ends**: either of the two, whichever the command chooses, or exit status 1 without a
  traceback (an output that failed, said so: e.g. a viewer that nobody listens to);
* **no hang**: every subprocess has a time limit (240 s by default, for a first run that
  compiles Numba's cache; a case that must end quickly states its own); a timed-out case is
  run once more when the code's fingerprint changed meanwhile (a recompile, not a hang);
* **no foreign file deleted**: a case's ``foreign`` files (a user's own, put in ``--out``,
  ``--out/figures``, ``--out/analysis``) must be there afterwards with their content.

The CLI cases run as subprocesses, all in one session fixture, each in its own folder (also
its working directory), without a display, with at most :data:`MEMORY_LIMIT` of address space
(a hostile input must not take the machine down), :data:`WORKERS` at a time (and the cases
with a time limit of their own beside them: they mostly wait). Each does what ``python -m
ftcontrol.cli ARGS`` does, as a child forked from a server that imported ``ftcontrol.cli``
once (:data:`FORK_SERVER`: the second of imports a fresh interpreter pays, paid once instead
of 300 times); ``FTCONTROL_CORPUS_FRESH=1`` starts a fresh interpreter for every case instead
(the same checks, about three times slower). The API cases run in this process. Simulations
are kept short: 0.2 s scenarios that ``extends`` a bundled one.

The cases that fail today are marked ``xfail(strict=True)`` (``xfail = "..."`` in the TOML),
with the class of issue 11 they fall in and what happens now: each fix turns one into an
XPASS, which fails until its mark is removed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ftcontrol
from ftcontrol import FtcontrolError

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
CORPUS = Path(__file__).resolve().parent / "corpus" / "cli.toml"
#: Where the ftcontrol under test lives: the subprocesses import the same one.
PACKAGE_PARENT = Path(ftcontrol.__file__).resolve().parents[1]
TRACEBACK = "Traceback (most recent call last)"
#: Address space of each CLI subprocess [bytes]: a run of the corpus needs under 1 GiB.
MEMORY_LIMIT = 8 * 2**30
#: CLI subprocesses run at a time (most of a refusal's time is the interpreter's start).
WORKERS = 4
#: Time limit of a subprocess that may simulate (a first run compiles Numba's cache) [s].
SLOW = 240.0
#: Time limit of a case that must end quickly: a viewer or scheduler nobody answers for [s].
QUICK = 30.0

#: The classes of issue 11 (and the accepted borderline inputs).
CLASSES = {
    "loss": "data loss",
    "late": "failure found late",
    "tb": "traceback",
    "silent": "silently accepted",
    "hang": "hang or memory",
    "msg": "unclear message",
    "toml": "invalid resolved scenario.toml",
    "ok": "borderline input accepted",
}

#: A 0.2 s run of the planar 2R arm, and of the SCARA (the bundled scenarios, shortened).
PLANAR_BASE = 'extends = "@SCEN/planar_2dof_nominal.toml"\n'
PLANAR = PLANAR_BASE + "duration = 0.2\n"
SCARA = 'extends = "@SCEN/scara_nominal.toml"\nduration = 0.2\n'
#: Run options that skip the slow outputs (for cases about the scenario, not the outputs).
FAST = ("--no-figures", "--no-rerun")
#: A tiny campaign: two 0.2 s runs (a lock of each joint at 0.1 s).
CAMP_HEAD = 'name = "tiny"\nbase = "base.toml"\nseed = 3\n'
CAMP_AXES = '[fixed]\nfault_type = "lock"\nfault_time = 0.1\n\n[grid]\nfault_joint = [1, 2]\n'
CAMP = CAMP_HEAD + CAMP_AXES
CAMP_FILES = {"base.toml": PLANAR, "camp.toml": CAMP}
#: A grid of a million runs (1000 lock times × 1000 mass factors).
MILLION_GRID = (
    CAMP_HEAD
    + '[fixed]\nfault_type = "lock"\n\n[grid]\n'
    + f"fault_time = {[round(1e-4 * k, 4) for k in range(1, 1001)]}\n"
    + f"mass_factor = {[round(0.5 + 1e-4 * k, 4) for k in range(1000)]}\n"
)

#: MJCF files a user may bring: a plain hinge arm, a free-floating base, a ball joint.
PLAIN_XML = """<mujoco>
  <worldbody>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
      <body name="link2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.03" mass="0.8"/>
        <site name="end_effector" pos="0.25 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
FREE_XML = PLAIN_XML.replace(
    '<body name="link1">',
    '<body name="base"><freejoint name="floating"/>'
    '<geom type="box" size="0.05 0.05 0.05" mass="2"/>\n<body name="link1">',
).replace("</worldbody>", "</body></worldbody>")
BALL_XML = PLAIN_XML.replace(
    '<joint name="j2" type="hinge" axis="0 0 1"/>', '<joint name="wrist_ball" type="ball"/>'
)

#: The texts a corpus file names with @NAME.
MACROS = {
    "PLANAR_BASE": PLANAR_BASE,
    "PLANAR": PLANAR,
    "SCARA": SCARA,
    "CAMP_HEAD": CAMP_HEAD,
    "CAMP_AXES": CAMP_AXES,
    "CAMP": CAMP,
    "MILLION_GRID": MILLION_GRID,
    "PLAIN_XML": PLAIN_XML,
    "FREE_XML": FREE_XML,
    "BALL_XML": BALL_XML,
    "LONG": "x" * 300,
}

Content = str | bytes | Callable[[], bytes]


def _subst(text: str) -> str:
    """``text`` with its @MACROS, @SCEN and @ROOT replaced."""
    for _ in range(3):  # the macros hold @SCEN
        text = re.sub(r"@([A-Z_]+)", lambda m: MACROS.get(m[1], m[0]), text)
    return text.replace("@SCEN", SCEN.as_posix()).replace("@ROOT", ROOT.as_posix())


# --- what a case is -----------------------------------------------------------------------


@dataclass(frozen=True)
class Cli:
    """One command line and what must happen (``tests/corpus/cli.toml`` says what each field
    means): ``files`` and ``foreign`` are written into the case's folder after ``copy``
    (resource → folder) and before ``setup``."""

    id: str
    cls: str
    args: tuple[str, ...]
    expect: str = "refuse"  # refuse | accept | ends
    names: tuple[str, ...] = ()
    files: Mapping[str, Content] = field(default_factory=dict)
    foreign: Mapping[str, str] = field(default_factory=dict)
    copy: Mapping[str, str] = field(default_factory=dict)
    outputs: tuple[str, ...] = ()
    stdout: tuple[str, ...] = ()
    stderr: tuple[str, ...] = ()
    forbid: tuple[str, ...] = ()
    limit: float = SLOW
    simulates: bool = True
    setup: Callable[[Path], None] | None = None
    check: Callable[[Path], None] | None = None


@dataclass(frozen=True)
class Api:
    """One call of the public API and what must happen; ``call`` gets the case's folder."""

    id: str
    cls: str
    call: Callable[[Path], Any]
    expect: str = "refuse"  # refuse | accept | ends
    raises: tuple[type[BaseException], ...] = (FtcontrolError,)
    names: tuple[str, ...] = ()
    files: Mapping[str, Content] = field(default_factory=dict)
    copy: Mapping[str, str] = field(default_factory=dict)
    forbid: tuple[str, ...] = ()
    check: Callable[[Any, Path], None] | None = None


def _param(case: Cli | Api, x: str | None) -> Any:
    marks = []
    if x is not None:
        marks.append(pytest.mark.xfail(strict=True, reason=f"issue 11: {CLASSES[case.cls]}: {x}"))
    return pytest.param(case, id=case.id, marks=marks)


def api(id: str, cls: str, call: Callable[[Path], Any], *, x: str | None = None, **kw: Any) -> Any:
    """An API case; ``x``: it fails today, and how."""
    return _param(Api(id, cls, call, **kw), x)


# --- files and snapshots ------------------------------------------------------------------


def _write(d: Path, files: Mapping[str, Content]) -> None:
    for rel, content in files.items():
        path = d / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            content = content()
        if isinstance(content, str):
            path.write_text(_subst(content), encoding="utf-8")
        else:
            path.write_bytes(content)


#: Written by MuJoCo itself (its warnings) into the working directory, not by ftcontrol.
NOT_OURS = {"MUJOCO_LOG.TXT"}


def _tree(d: Path) -> dict[str, bytes | None]:
    """Every file (its bytes) and folder (None) below ``d``."""
    out: dict[str, bytes | None] = {}
    for p in sorted(d.rglob("*")):
        rel = p.relative_to(d).as_posix()
        if "__pycache__" in p.parts or rel in NOT_OURS:
            continue
        out[rel] = None if p.is_dir() else p.read_bytes()
    return out


def _changes(before: Mapping[str, bytes | None], after: Mapping[str, bytes | None]) -> str:
    new = sorted(set(after) - set(before))
    gone = sorted(set(before) - set(after))
    changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
    kinds = (("written", new), ("removed", gone), ("changed", changed))
    return "; ".join(f"{what}: {', '.join(names[:8])}" for what, names in kinds if names)


def _names_in(text: str, names: tuple[str, ...]) -> list[str]:
    """The names missing from ``text`` (case-insensitive; ``a|b``: either will do)."""
    low = text.casefold()
    return [n for n in names if not any(alt.casefold() in low for alt in n.split("|"))]


# --- inputs built on demand ---------------------------------------------------------------


def _synthetic(n: int = 2) -> Any:
    from ftcontrol.result import synthetic_result

    return synthetic_result(n, duration=0.2)


def _npz(result: Any = None) -> bytes:
    buf = io.BytesIO()
    (result if result is not None else _synthetic()).save(buf)
    return buf.getvalue()


def _npz_of(**arrays: Any) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _random_bytes(seed: int = 0, n: int = 4096) -> bytes:
    return np.random.default_rng(seed).bytes(n)


def _parquet_of(columns: Mapping[str, list[Any]]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.table(dict(columns)), buf)
    return buf.getvalue()


def _utf16(text: str) -> Callable[[], bytes]:
    return lambda: _subst(text).encode("utf-16")


def _inconsistent() -> bytes:
    r = _synthetic()
    return _npz(dataclasses.replace(r, q=r.q[:5]))


#: Generators of binary files (``{ make = "<name>" }`` in the corpus).
MAKERS: dict[str, Callable[[], bytes]] = {
    "npz": _npz,
    "npz-truncated": lambda: _npz()[: len(_npz()) // 2],
    "npz-without-meta": lambda: _npz_of(t=np.zeros(3)),
    "npz-meta-not-json": lambda: _npz_of(meta=np.array("{not json")),
    "npz-meta-a-list": lambda: _npz_of(meta=np.array("[1, 2]")),
    "npz-pickled": lambda: _npz_of(meta=np.array([{"a": 1}], dtype=object)),
    "npz-inconsistent": _inconsistent,
    "npz-three-joints": lambda: _npz(_synthetic(3)),
    "parquet-other": lambda: _parquet_of({"x": [1.0, 2.0]}),
}


def _content(value: Any) -> Content:
    """A corpus file's content: text, or a table naming an encoding or a generator."""
    if isinstance(value, str):
        return value
    ((how, arg),) = value.items()
    if how == "utf16":
        return _utf16(arg)
    if how == "latin1":
        return lambda: _subst(arg).encode("latin-1")
    if how == "bom":
        return lambda: b"\xef\xbb\xbf" + _subst(arg).encode()
    if how == "random":
        return lambda: _random_bytes(arg)
    if how == "make":
        return MAKERS[arg]
    raise ValueError(f"unknown file content {value!r}")


def _drop_tool_site(d: Path) -> None:
    path = d / "arm.xml"
    path.write_text(path.read_text().replace('<site name="end_effector" pos="0.25 0 0"/>', ""))


def _empty_results(d: Path) -> None:
    import pyarrow.parquet as pq

    path = d / "out" / "results.parquet"
    pq.write_table(pq.read_table(path).slice(0, 0), path)


SETUPS: dict[str, Callable[[Path], None]] = {
    "drop-tool-site": _drop_tool_site,
    "remove-campaign-json": lambda d: (d / "out" / "campaign.json").unlink(),
    "empty-results-parquet": _empty_results,
}


def _reparses(d: Path, out: str = "out", scenario: str = "s.toml") -> None:
    """The run folder's resolved scenario.toml reads back (tomllib) and validates to the same
    scenario as the file that was run."""
    from ftcontrol.scenario import load_scenario, parse_scenario

    text = (d / out / "scenario.toml").read_text(encoding="utf-8")
    again = parse_scenario(tomllib.loads(text), str(d / out / "scenario.toml")).to_dict()
    first = load_scenario(d / scenario).to_dict()
    assert again | {"source": ""} == first | {"source": ""}


def _stays_inside(d: Path) -> None:
    """Nothing was written beside the case's folder (a run named with ``..`` in it)."""
    assert [p.name for p in d.parent.iterdir() if p.name.startswith("escape")] == []
    assert [p.name for p in d.parents[1].iterdir() if p.name.startswith("escape")] == []


CHECKS: dict[str, Callable[..., None]] = {
    "reparses": _reparses,
    "reparses-and-stays-inside": lambda d: (_reparses(d), _stays_inside(d)),
}


def _dask() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


# --- the CLI cases (tests/corpus/cli.toml) ------------------------------------------------

#: Each kind's command line, before the case's ``args``.
KINDS = {
    "cli": (),
    "run": ("run", "s.toml", "--out", "out"),
    "campaign": ("campaign", "camp.toml", "--out", "out"),
    "benchmark": ("benchmark", "--out", "out"),
    "analyze": ("analyze", "out"),
}
BASES = {"planar": PLANAR, "planar-base": PLANAR_BASE, "scara": SCARA, "none": ""}
CASE_KEYS = {
    *(f.name for f in dataclasses.fields(Cli)),
    *("kind", "scenario", "base", "full", "campaign", "xfail", "needs", "check_args"),
}


def _bound(fn: Callable[..., None], extra: tuple[str, ...]) -> Callable[[Path], None]:
    def check(d: Path) -> None:
        fn(d, *extra)

    return check


def _cli_case(raw: dict[str, Any]) -> Any:
    """A corpus entry as a :class:`Cli` case (a ``pytest.param``, xfail when it says so)."""
    unknown = set(raw) - CASE_KEYS
    assert not unknown, f"{raw.get('id')}: unknown keys {sorted(unknown)}"
    raw = dict(raw)
    kind = raw.pop("kind", "cli")
    files: dict[str, Content] = {}
    args = list(KINDS[kind])
    if kind == "run":
        files["s.toml"] = BASES[raw.pop("base", "planar")] + raw.pop("scenario", "")
        if not raw.pop("full", False):
            args += FAST
    if kind == "campaign":
        files |= CAMP_FILES | {"camp.toml": raw.pop("campaign", CAMP)}
    if kind == "analyze":
        raw.setdefault("copy", {"campaign": "."})
    files |= {k: _content(v) for k, v in raw.pop("files", {}).items()}
    args += raw.pop("args", [])
    limit = raw.pop("limit", SLOW)
    expect = raw.get("expect", "refuse")
    simulates = raw.pop("simulates", kind in ("cli", "run") or expect != "refuse")
    check = raw.pop("check", None)
    check_args = raw.pop("check_args", [])
    setup = raw.pop("setup", None)
    x = raw.pop("xfail", None)
    raw.pop("needs", None)
    case = Cli(
        args=tuple(args),
        files=files,
        limit=QUICK if limit == "quick" else float(limit),
        simulates=simulates,
        check=None if check is None else _bound(CHECKS[check], tuple(check_args)),
        setup=None if setup is None else SETUPS[setup],
        **{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()},
    )
    assert case.cls in CLASSES, f"{case.id}: class {case.cls!r} is not one of {list(CLASSES)}"
    return _param(case, x)


def _load_corpus() -> list[Any]:
    entries = tomllib.loads(CORPUS.read_text(encoding="utf-8"))["case"]
    ids = [e["id"] for e in entries]
    assert len(ids) == len(set(ids)), "repeated case ids"
    dask = _dask()
    return [_cli_case(e) for e in entries if dask or e.get("needs") != "distributed"]


CLI_CASES = _load_corpus()


# --- running the CLI cases ----------------------------------------------------------------


@dataclass
class Outcome:
    """What one command did."""

    rc: int | None
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool
    before: dict[str, bytes | None] = field(default_factory=dict)
    after: dict[str, bytes | None] = field(default_factory=dict)
    attempts: int = 1


def _env() -> dict[str, str]:
    """The user's environment without a display, importing the ftcontrol under test."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = os.pathsep.join(
        [str(PACKAGE_PARENT), *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])]
    )
    env["MPLBACKEND"] = "Agg"
    return env


def _kill_group(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signal.SIGKILL)


def fresh_cli(args: list[str], cwd: Path, timeout: float) -> Outcome:
    """``ftcontrol ARGS`` in a fresh interpreter (``python -m ftcontrol.cli``), in its own
    process group, with at most :data:`MEMORY_LIMIT` of address space; the group is killed
    after ``timeout`` seconds."""
    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "ftcontrol.cli", *args],
        cwd=cwd,
        env=_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    with contextlib.suppress(OSError, AttributeError):  # before it has imported anything
        import resource

        resource.prlimit(proc.pid, resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    timed_out = False
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        _kill_group(proc.pid)
        try:
            out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            out, err = "", ""
    return Outcome(proc.returncode, out, err, time.perf_counter() - start, timed_out)


#: The fork server: imports ftcontrol.cli (numpy, numba, MuJoCo: most of a command's start-up
#: time) once, then forks a child per command that does what ``python -m ftcontrol.cli ARGS``
#: does after its imports: its own session, the memory limit, stdin from /dev/null, stdout
#: and stderr to files, the case's working directory, environment and ``sys.path[0]``,
#: ``runpy`` of ``ftcontrol.cli`` as ``__main__``, an uncaught exception printed as the
#: interpreter prints it (exit status 1), the interpreter's exit handlers run.
FORK_SERVER = r"""
import atexit, json, os, resource, runpy, select, sys, threading, traceback
import ftcontrol.cli

limit = int(sys.argv[1])
protocol = os.fdopen(os.dup(1), "w", buffering=1)


def child(req):
    code = 1
    try:
        protocol.close()  # the command's own children must not hold the server's pipe
        os.setsid()
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        for fd, path in ((1, req["stdout"]), (2, req["stderr"])):
            f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(f, fd)
            os.close(f)
        os.chdir(req["cwd"])
        os.environ.clear()
        os.environ.update(req["env"])
        sys.path[0] = req["cwd"]
        sys.argv = ["ftcontrol", *req["args"]]
        sys.modules.pop("ftcontrol.cli", None)  # as before `python -m`: not imported yet
        try:
            runpy.run_module("ftcontrol.cli", run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as exc:
            if exc.code is None or isinstance(exc.code, int):
                code = exc.code or 0
            else:
                print(exc.code, file=sys.stderr)
        except BaseException:
            traceback.print_exc()
        threading._shutdown()
        atexit._run_exitfuncs()
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


buf = b""
running = set()
while True:
    ready = select.select([0], [], [], 0.05)[0]
    if ready:
        chunk = os.read(0, 1 << 16)
        if not chunk:
            break
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            req = json.loads(line)
            pid = os.fork()
            if pid == 0:
                child(req)
            running.add(pid)
            protocol.write(json.dumps({"id": req["id"], "pid": pid}) + "\n")
    while running:
        pid, status = os.waitpid(-1, os.WNOHANG)
        if pid == 0:
            break
        running.discard(pid)
        protocol.write(json.dumps({"pid": pid, "rc": os.waitstatus_to_exitcode(status)}) + "\n")
"""


class ForkServer:
    """:data:`FORK_SERVER` in a subprocess; :meth:`run` is :func:`fresh_cli` without the
    start-up cost (one second a command, most of the corpus's time otherwise)."""

    def __init__(self, io_dir: Path) -> None:
        self.io = io_dir
        self.proc = subprocess.Popen(
            [sys.executable, "-c", FORK_SERVER, str(MEMORY_LIMIT)],
            cwd=io_dir,
            env=_env(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,
        )
        self.lock = threading.Lock()
        self.pid: dict[str, int] = {}
        self.rc: dict[int, int] = {}
        self.started: dict[str, threading.Event] = {}
        self.ended: dict[int, threading.Event] = {}
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        import json

        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            msg = json.loads(line)
            with self.lock:
                if "id" in msg:
                    self.pid[msg["id"]] = msg["pid"]
                    self.ended.setdefault(msg["pid"], threading.Event())
                    self.started[msg["id"]].set()
                else:
                    self.rc[msg["pid"]] = msg["rc"]
                    self.ended.setdefault(msg["pid"], threading.Event()).set()

    def run(self, key: str, args: list[str], cwd: Path, timeout: float) -> Outcome:
        import json

        out, err = self.io / f"{key}.out", self.io / f"{key}.err"
        request = {"id": key, "args": args, "cwd": str(cwd), "env": _env(),
                   "stdout": str(out), "stderr": str(err)}  # fmt: skip
        with self.lock:
            self.started[key] = threading.Event()
            assert self.proc.stdin is not None
            self.proc.stdin.write((json.dumps(request) + "\n").encode())
            self.proc.stdin.flush()
        start = time.perf_counter()
        if not self.started[key].wait(30):
            return Outcome(None, "", "the fork server did not start the command", 0.0, True)
        pid = self.pid[key]
        timed_out = not self.ended[pid].wait(timeout)
        if timed_out:
            _kill_group(pid)
            self.ended[pid].wait(10)
        seconds = time.perf_counter() - start
        read = lambda p: p.read_text(errors="replace") if p.exists() else ""  # noqa: E731
        return Outcome(self.rc.get(pid), read(out), read(err), seconds, timed_out)

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            _kill_group(self.proc.pid)


def _fingerprint() -> str:
    from ftcontrol._cache import code_fingerprint

    return code_fingerprint.__wrapped__()


def _prepare(case: Cli, d: Path, res: Path) -> None:
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for name, dest in case.copy.items():
        shutil.copytree(res / name, d / dest, dirs_exist_ok=True)
    _write(d, {**case.files, **case.foreign})
    if case.setup is not None:
        case.setup(d)


Runner = Callable[[str, list[str], Path, float], Outcome]


def _run_case(
    case: Cli, d: Path, res: Path, ports: Mapping[str, int], warm: str, runner: Runner
) -> Outcome:
    args = [
        _subst(a).replace("@DEAD", str(ports["dead"])).replace("@SILENT", str(ports["silent"]))
        for a in case.args
    ]
    attempts = 0
    while True:
        attempts += 1
        _prepare(case, d, res)
        before = _tree(d)
        o = runner(f"{case.id}-{attempts}", args, d, case.limit)
        # a recompile (the code changed since the warm-up), not a hang: once more
        if not (o.timed_out and case.simulates and attempts == 1 and _fingerprint() != warm):
            return dataclasses.replace(o, before=before, after=_tree(d), attempts=attempts)


@contextlib.contextmanager
def _ports() -> Iterator[dict[str, int]]:
    """A port where nothing listens, and one that accepts connections and never answers."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        dead = s.getsockname()[1]
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(64)
    srv.settimeout(0.2)
    stop = threading.Event()
    held: list[socket.socket] = []

    def serve() -> None:
        while not stop.is_set():
            with contextlib.suppress(OSError):
                held.append(srv.accept()[0])

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield {"dead": dead, "silent": srv.getsockname()[1]}
    finally:
        stop.set()
        thread.join()
        for c in [*held, srv]:
            c.close()


def _make_resources(res: Path) -> str:
    """A tiny run, a run with a lock and a tiny campaign's folder, made by the CLI in fresh
    interpreters (the first run also compiles Numba's cache for this code, if need be).
    Returns the code's fingerprint then."""
    lock = PLANAR + '[[faults]]\njoint = 1\ntype = "lock"\ntime = 0.1\n'
    _write(res, {"tiny.toml": PLANAR, "lock.toml": lock, **{f"campaign/{k}": v for k, v in
                 CAMP_FILES.items()}})  # fmt: skip
    warm = _fingerprint()
    first = fresh_cli(["run", "tiny.toml", "--out", "run", "--no-rerun"], res, 600.0)
    assert first.rc == 0, f"the warm-up run failed: {first.stderr[-3000:]}"
    with ThreadPoolExecutor(2) as pool:
        runs = {
            "run_lock": pool.submit(fresh_cli, ["run", "lock.toml", "--out", "run_lock", *FAST],
                                    res, 600.0),
            "campaign": pool.submit(fresh_cli, ["campaign", "camp.toml", "--out", "out",
                                    "--jobs", "1"], res / "campaign", 600.0),
        }  # fmt: skip
        for what, fut in runs.items():
            o = fut.result()
            assert o.rc == 0, f"the {what} resource failed: {o.stderr[-3000:]}"
    return warm


@pytest.fixture(scope="session")
def resources(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The shared inputs (:func:`_make_resources`) and the code's fingerprint then."""
    res = tmp_path_factory.mktemp("corpus_resources")
    return res, _make_resources(res)


@pytest.fixture(scope="session")
def cli_outcomes(
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    resources: tuple[Path, str],
) -> dict[str, tuple[Outcome, Path]]:
    """Every selected CLI case run, :data:`WORKERS` at a time, the quick-limit ones first;
    by the fork server, or in fresh interpreters with ``FTCONTROL_CORPUS_FRESH=1``
    (``FTCONTROL_CORPUS_TIMES=FILE``: each case's seconds written to FILE)."""
    res, warm = resources
    cases = [
        item.callspec.params["case"]
        for item in request.session.items
        if isinstance(getattr(item, "callspec", None) and item.callspec.params.get("case"), Cli)
    ]
    base = tmp_path_factory.mktemp("corpus_cli")
    io_dir = tmp_path_factory.mktemp("corpus_io")
    cases.sort(key=lambda c: c.limit)
    with contextlib.ExitStack() as stack:
        if os.environ.get("FTCONTROL_CORPUS_FRESH") or not hasattr(os, "fork"):
            runner: Runner = lambda _, args, cwd, limit: fresh_cli(args, cwd, limit)  # noqa: E731
        else:
            server = ForkServer(io_dir)
            stack.callback(server.close)
            runner = server.run
        ports = stack.enter_context(_ports())
        # the cases with a time limit of their own mostly wait (a hang until fixed): each gets
        # a thread of its own, the others share WORKERS
        waits = [c for c in cases if c.limit < SLOW]
        waiting = stack.enter_context(ThreadPoolExecutor(max(1, len(waits))))
        pool = stack.enter_context(ThreadPoolExecutor(WORKERS))
        futures = {c.id: ((waiting if c in waits else pool).submit(
                   _run_case, c, base / c.id, res, ports, warm, runner), base / c.id)
                   for c in cases}  # fmt: skip
        outcomes = {k: (f.result(), d) for k, (f, d) in futures.items()}
    if os.environ.get("FTCONTROL_CORPUS_TIMES"):  # where the time goes: seconds per case
        times = {k: round(o.seconds, 2) for k, (o, _) in outcomes.items()}
        Path(os.environ["FTCONTROL_CORPUS_TIMES"]).write_text(
            "".join(f"{t:8.2f}  {k}\n" for k, t in sorted(times.items(), key=lambda kv: -kv[1]))
        )
    return outcomes


@pytest.mark.parametrize("case", CLI_CASES)
def test_cli(case: Cli, cli_outcomes: dict[str, tuple[Outcome, Path]]) -> None:
    o, d = cli_outcomes[case.id]
    tail = f"\n--- stderr (exit {o.rc}, {o.seconds:.1f} s) ---\n{o.stderr[-2500:]}"
    assert not o.timed_out, f"did not end within {case.limit:g} s (a hang){tail}"
    assert TRACEBACK not in o.stderr, f"a Python traceback{tail}"
    if case.expect == "ends" and o.rc == 1:  # an output failed, said so (no traceback)
        pass
    elif case.expect == "refuse" or (case.expect == "ends" and o.rc == 2):
        assert o.rc == 2, f"exit status {o.rc}, expected a refusal (2){tail}"
        missing = _names_in(o.stderr, case.names)
        assert not missing, f"the message does not name {missing}{tail}"
        bad = [
            s for s in (*case.forbid, "error: :", "error: .") if s.casefold() in o.stderr.casefold()
        ]
        assert not bad, f"unclear message ({bad}){tail}"
        assert o.after == o.before, f"a refusal wrote: {_changes(o.before, o.after)}{tail}"
    else:
        assert o.rc == 0, f"exit status {o.rc}, expected 0{tail}"
        missing = [p for p in case.outputs if not (d / p).exists()]
        assert not missing, f"outputs missing: {missing}{tail}"
        assert not _names_in(o.stdout, case.stdout), (
            f"stdout lacks {case.stdout}: {o.stdout[-1500:]}"
        )
        assert not _names_in(o.stderr, case.stderr), f"stderr lacks {case.stderr}{tail}"
        if case.check is not None:
            case.check(d)
    for rel, text in case.foreign.items():
        path = d / rel
        assert path.is_file() and path.read_text() == _subst(text), (
            f"the user's {rel} was removed or changed"
        )


# --- the API cases ------------------------------------------------------------------------


@functools.cache
def _arm(name: str) -> ftcontrol.Arm:
    return ftcontrol.load_arm(name)


@functools.cache
def _hand() -> ftcontrol.AnalyticDynamics:
    return ftcontrol.AnalyticDynamics(_arm("scara_3dof").params)


@functools.cache
def _serial() -> ftcontrol.SerialDynamics:
    return ftcontrol.SerialDynamics(_arm("panda_7dof").chain)


@functools.cache
def _mujoco() -> ftcontrol.MujocoDynamics:
    return ftcontrol.MujocoDynamics(_arm("scara_3dof").model)


@functools.cache
def _pinocchio() -> ftcontrol.PinocchioDynamics:
    return ftcontrol.PinocchioDynamics.from_mjcf(_arm("scara_3dof").path)


def _tiny_data(**over: Any) -> dict[str, Any]:
    from ftcontrol.scenario import read_scenario_data

    return read_scenario_data(SCEN / "planar_2dof_nominal.toml") | {"duration": 0.2} | over


@functools.cache
def _tiny() -> Any:
    from ftcontrol.scenario import parse_scenario

    return parse_scenario(_tiny_data(), "tiny")


def _parse(data: Any) -> Any:
    from ftcontrol.scenario import parse_scenario

    return parse_scenario(data, "api")


def _simulate(scenario: Any) -> Any:
    from ftcontrol.sim import simulate

    return simulate(scenario)


def _tiny_with(**changes: Any) -> Any:
    return dataclasses.replace(_tiny(), **changes)


def _load_result(path: Path) -> Any:
    from ftcontrol.result import SimResult

    return SimResult.load(path)


def _figures(result: Any, out: Path, **kw: Any) -> Any:
    from ftcontrol.writers.plots import write_figures

    return write_figures(result, out, **kw)


def _recording(result: Any, path: Path | None, **kw: Any) -> Any:
    from ftcontrol.writers.rerun_writer import write_recording

    return write_recording(result, path, **kw)


def _comparison(results: list[Any], labels: list[str], out: Path, **kw: Any) -> Any:
    from ftcontrol.writers.compare import write_comparison

    return write_comparison(results, labels, out, **kw)


def _analysis(campaign_dir: Path, out: Path | None = None, **kw: Any) -> Any:
    from ftcontrol.writers.analysis import write_analysis

    return write_analysis(campaign_dir, out, **kw)


def _campaign(path: Path) -> Any:
    from ftcontrol.campaign import load_campaign

    return load_campaign(path)


def _empty_result() -> Any:
    """A result with no rows (a run that stopped at its first step)."""
    from ftcontrol.result import TIME_SERIES_FIELDS

    r = _synthetic()
    return dataclasses.replace(r, **{k: getattr(r, k)[:0] for k in TIME_SERIES_FIELDS})


def _roundtrips(value: Any) -> Callable[[Any, Path], None]:
    """A check that ``dump_toml({"x": value})`` reads back as ``value`` (NaN as NaN)."""

    def check(text: Any, _: Path) -> None:
        back = tomllib.loads(text)["x"]
        if isinstance(value, float) and math.isnan(value):
            assert isinstance(back, float) and math.isnan(back), f"NaN written as {back!r}"
        else:
            assert back == value, f"{value!r} written as {back!r}"

    return check


def _dump(value: Any) -> Callable[[Path], Any]:
    def call(_: Path) -> Any:
        from ftcontrol.scenario import dump_toml

        return dump_toml({"x": value})

    return call


NAN = math.nan
INF = math.inf
Q3 = np.array([0.2, 1.3, -1.0])
Q7 = np.full(7, 0.3)
STRINGS3 = ["0.2", "a", "b"]


def _assert(condition: object, what: object) -> None:
    assert condition, what


def _sim_rows(result: Any, _: Path) -> None:
    assert len(result.t) == 200 and result.complete


def _gains_as_strings() -> dict[str, Any]:
    data = _tiny_data()
    data["controller"] = data["controller"] | {"kv": ["25", "5"]}
    return data


def _numpy_values() -> dict[str, Any]:
    data = _tiny_data(duration=np.float64(0.2), initial_offset=np.array([0.01, 0.0]))
    data["controller"] = data["controller"] | {"kv": np.array([25.0, 5.0])}
    data["trajectory"] = data["trajectory"] | {"times": (0.0, 0.1, 0.2)}
    # small moves: 0.2 rad in 0.1 s would ask joint 1 for twice its drive's peak torque
    data["trajectory"]["waypoints"] = ((0.0, 1.2), (0.05, 1.15), (0.03, 1.2))
    return data


API_SCENARIO = [
    api(
        "api-load-scenario-missing",
        "msg",
        lambda d: _load_scenario(d / "nope.toml"),
        names=("nope.toml",),
    ),
    api(
        "api-load-scenario-folder",
        "msg",
        lambda d: _load_scenario(d / "sub"),
        files={"sub/a.toml": PLANAR},
        names=("director|folder",),
        forbid=("does not exist",),
    ),
    api(
        "api-load-scenario-utf16",
        "tb",
        lambda d: _load_scenario(d / "s.toml"),
        files={"s.toml": _utf16(PLANAR)},
        names=("s.toml",),
    ),
    api(
        "api-load-scenario-random-bytes",
        "tb",
        lambda d: _load_scenario(d / "s.toml"),
        files={"s.toml": lambda: _random_bytes(seed=4)},
        names=("s.toml",),
    ),
    api(
        "api-load-scenario-extends-utf16",
        "tb",
        lambda d: _load_scenario(d / "s.toml"),
        files={"s.toml": 'extends = "b.toml"\n', "b.toml": _utf16(PLANAR)},
        names=("b.toml",),
    ),
    api(
        "api-parse-empty",
        "msg",
        lambda d: _parse({}),
        names=("model",),
    ),
    api(
        "api-parse-not-a-table",
        "msg",
        lambda d: _parse(["model", "planar_2dof"]),
        names=("scenario", "table"),
    ),
    api(
        "api-parse-duration-string",
        "msg",
        lambda d: _parse(_tiny_data(duration="3")),
        names=("duration",),
    ),
    api(
        "api-parse-model-bytes",
        "msg",
        lambda d: _parse(_tiny_data(model=b"planar_2dof")),
        names=("model",),
    ),
    api(
        "api-parse-gains-strings",
        "silent",
        lambda d: _parse(_gains_as_strings()),
        names=("kv",),
    ),
    api(
        "api-parse-seed-negative",
        "silent",
        lambda d: _parse(_tiny_data(seed=-1)),
        names=("seed",),
    ),
    api("api-parse-numpy-and-tuples", "ok", lambda d: _parse(_numpy_values()), expect="accept"),
    api(
        "api-simulate-a-path",
        "msg",
        lambda d: _simulate(str(SCEN / "planar_2dof_nominal.toml")),
        raises=(FtcontrolError, TypeError),
        names=("scenario",),
    ),
    api(
        "api-simulate-a-dict",
        "msg",
        lambda d: _simulate(_tiny_data()),
        raises=(FtcontrolError, TypeError),
        names=("scenario",),
    ),
    api(
        "api-simulate-seed-negative",
        "tb",
        lambda d: _simulate(_tiny_with(seed=-1)),
        names=("seed",),
    ),
    api(
        "api-simulate-duration-huge",
        "hang",
        lambda d: _simulate(_tiny_with(duration=1e9)),
        names=("duration",),
    ),
    api(
        "api-simulate-duration-negative",
        "tb",
        lambda d: _simulate(_tiny_with(duration=-1.0)),
        names=("duration",),
    ),
    api(
        "api-simulate-duration-nan",
        "tb",
        lambda d: _simulate(_tiny_with(duration=NAN)),
        names=("duration",),
    ),
    api("api-simulate-tiny", "ok", lambda d: _simulate(_tiny()), expect="accept", check=_sim_rows),
    api(
        "api-load-campaign-missing",
        "msg",
        lambda d: _campaign(d / "nope.toml"),
        names=("nope.toml",),
    ),
    api(
        "api-load-campaign-folder",
        "msg",
        lambda d: _campaign(d),
        files=CAMP_FILES,
        names=("director|folder",),
        forbid=("does not exist",),
    ),
    api(
        "api-load-campaign-utf16",
        "tb",
        lambda d: _campaign(d / "camp.toml"),
        files={**CAMP_FILES, "camp.toml": _utf16(CAMP)},
        names=("camp.toml",),
    ),
    api(
        "api-load-campaign-seed-negative",
        "tb",
        lambda d: _campaign(d / "camp.toml"),
        files={**CAMP_FILES, "camp.toml": CAMP.replace("seed = 3", "seed = -2")},
        names=("seed",),
    ),
    api(
        "api-load-campaign-integers-reversed",
        "tb",
        lambda d: _campaign(d / "camp.toml"),
        files={
            **CAMP_FILES,
            "camp.toml": CAMP_HEAD + '[fixed]\nfault_type = "lock"\n'
            "fault_time = 0.1\n[random]\nfault_joint = { integers = [2, 1] }\n",
        },
        names=("fault_joint",),
    ),
    api(
        "api-load-campaign-tiny",
        "ok",
        lambda d: _campaign(d / "camp.toml"),
        files=CAMP_FILES,
        expect="accept",
        check=lambda c, _: _assert(len(c.runs) == 2, f"{len(c.runs)} runs"),
    ),
]


def _load_scenario(path: Path) -> Any:
    from ftcontrol.scenario import load_scenario

    return load_scenario(path)


API_MODELS = [
    api(
        "api-load-arm-unknown",
        "msg",
        lambda d: ftcontrol.load_arm("scara_4dof"),
        names=("scara_4dof", "scara_3dof"),
    ),
    api(
        "api-load-arm-missing-file",
        "msg",
        lambda d: ftcontrol.load_arm(d / "nope.xml"),
        names=("nope.xml",),
    ),
    api(
        "api-load-arm-folder-without-scene",
        "msg",
        lambda d: ftcontrol.load_arm(d / "arm"),
        files={"arm/n.txt": "x"},
        names=("arm",),
    ),
    api(
        "api-load-arm-not-xml",
        "msg",
        lambda d: ftcontrol.load_arm(d / "arm.xml"),
        files={"arm.xml": "not xml"},
        names=("arm.xml",),
    ),
    api(
        "api-load-arm-utf16-xml",
        "msg",
        lambda d: ftcontrol.load_arm(d / "arm.xml"),
        files={"arm.xml": _utf16(PLAIN_XML)},
        expect="ends",
        names=("arm.xml",),
    ),
    api("api-load-arm-none", "msg", lambda d: ftcontrol.load_arm(None), names=("None",)),
    api(
        "api-load-arm-equip-a-string",
        "tb",
        lambda d: ftcontrol.load_arm(d / "a.xml", equip="end_effector"),
        files={"a.xml": PLAIN_XML},
        names=("equip",),
    ),
    api(
        "api-load-arm-equip-an-unknown-option",
        "tb",
        lambda d: ftcontrol.load_arm(d / "a.xml", equip={"tol": "end_effector"}),
        files={"a.xml": PLAIN_XML},
        names=("tol", "tool"),
    ),
    api(
        "api-free-joint-chain",
        "msg",
        lambda d: ftcontrol.load_arm(d / "f.xml").chain,
        files={"f.xml": FREE_XML},
        names=("floating",),
    ),
    api(
        "api-verify-unknown",
        "msg",
        lambda d: ftcontrol.verify(["scara_4dof"]),
        names=("scara_4dof",),
    ),
    api(
        "api-verify-a-string-not-a-list",
        "msg",
        lambda d: ftcontrol.verify("planar_2dof", n_states=2),
        expect="ends",
        forbid=("model 'p'",),
    ),
    api(
        "api-verify-nothing",
        "silent",
        lambda d: ftcontrol.verify([], n_states=2),
        names=("model",),
    ),
    api(
        "api-verify-states-zero",
        "tb",
        lambda d: ftcontrol.verify(["planar_2dof"], n_states=0),
        names=("n_states",),
    ),
    api(
        "api-verify-states-float",
        "tb",
        lambda d: ftcontrol.verify(["planar_2dof"], n_states=2.5),
        names=("n_states",),
    ),
    api(
        "api-verify-seed-negative",
        "tb",
        lambda d: ftcontrol.verify(["planar_2dof"], n_states=2, seed=-1),
        names=("seed",),
    ),
    api(
        "api-verify-free-joint",
        "msg",
        lambda d: ftcontrol.verify([d / "f.xml"], n_states=2),
        files={"f.xml": FREE_XML},
        names=("floating",),
        forbid=("shape",),
    ),
    api(
        "api-verify-one-state",
        "ok",
        lambda d: ftcontrol.verify(["planar_2dof"], n_states=1),
        expect="accept",
        check=lambda r, _: _assert(r.passed and r.checks, r.to_table()),
    ),
]

API_DYNAMICS = [
    api(
        "api-hand-wrong-shape",
        "msg",
        lambda d: _hand().mass_matrix(np.zeros(2)),
        names=("q", "(3,)"),
    ),
    api(
        "api-hand-column-vector",
        "msg",
        lambda d: _hand().mass_matrix(np.zeros((3, 1))),
        names=("q",),
    ),
    api("api-hand-none", "msg", lambda d: _hand().mass_matrix(None), names=("q",)),
    api("api-hand-list", "ok", lambda d: _hand().mass_matrix([0.2, 1.3, -1.0]), expect="accept"),
    api(
        "api-hand-integers",
        "ok",
        lambda d: _hand().mass_matrix(np.array([0, 1, -1])),
        expect="accept",
    ),
    api(
        "api-hand-nan",
        "silent",
        lambda d: _hand().mass_matrix(np.array([NAN, 1.3, -1.0])),
        names=("q",),
    ),
    api(
        "api-hand-inf-speed",
        "silent",
        lambda d: _hand().coriolis_matrix(Q3, np.array([INF, 0, 0])),
        names=("qd",),
    ),
    api(
        "api-hand-regressor-nan",
        "silent",
        lambda d: _hand().regressor(Q3, Q3, Q3, np.array([0, NAN, 0])),
        names=("Qd",),
    ),
    api(
        "api-hand-friction-inf",
        "silent",
        lambda d: _hand().friction(np.array([0.0, -INF, 1.0])),
        names=("qd",),
    ),
    api(
        "api-hand-strings",
        "tb",
        lambda d: _hand().mass_matrix(STRINGS3),
        names=("q",),
    ),
    api(
        "api-hand-one-string",
        "tb",
        lambda d: _hand().gravity("0 0 0"),
        names=("q",),
    ),
    api(
        "api-hand-inverse-dynamics-wrong-qdd",
        "msg",
        lambda d: _hand().inverse_dynamics(Q3, Q3, np.zeros(4)),
        names=("qdd",),
    ),
    api(
        "api-hand-drive-regressor-wrong-shape",
        "msg",
        lambda d: _hand().drive_regressor(Q3, np.zeros((3, 3))),
        names=("Qd",),
    ),
    api(
        "api-serial-wrong-shape",
        "msg",
        lambda d: _serial().mass_matrix(np.zeros(6)),
        names=("q", "(7,)"),
    ),
    api(
        "api-serial-nan",
        "silent",
        lambda d: _serial().mass_matrix(np.full(7, NAN)),
        names=("q",),
    ),
    api(
        "api-serial-inf-speed",
        "silent",
        lambda d: _serial().coriolis_matrix(Q7, np.full(7, INF)),
        names=("qd",),
    ),
    api(
        "api-serial-strings",
        "tb",
        lambda d: _serial().gravity(["x"] * 7),
        names=("q",),
    ),
    api(
        "api-serial-tool-wrong-speed",
        "msg",
        lambda d: _serial().tool(Q7, np.zeros(3)),
        names=("qd",),
    ),
    api(
        "api-serial-regressor-wrong-shape",
        "msg",
        lambda d: _serial().regressor_mass(Q7, Q7, Q7, np.zeros((7, 2))),
        names=("(7,)",),
    ),
    api(
        "api-mujoco-wrong-shape", "msg", lambda d: _mujoco().mass_matrix(np.zeros(4)), names=("q",)
    ),
    api(
        "api-mujoco-nan",
        "silent",
        lambda d: _mujoco().mass_matrix(np.array([NAN, 0.0, 0.0])),
        names=("q",),
    ),
    api(
        "api-mujoco-bias-inf",
        "silent",
        lambda d: _mujoco().bias(Q3, np.array([INF, 0.0, 0.0])),
        names=("v",),
    ),
    api(
        "api-mujoco-strings",
        "tb",
        lambda d: _mujoco().mass_matrix(STRINGS3),
        names=("q",),
    ),
    api(
        "api-mujoco-inverse-wrong-acceleration",
        "msg",
        lambda d: _mujoco().inverse(Q3, Q3, np.zeros(2)),
        names=("a",),
    ),
    api(
        "api-pinocchio-missing-file",
        "tb",
        lambda d: ftcontrol.PinocchioDynamics.from_mjcf(d / "nope.xml"),
        names=("nope.xml",),
    ),
    api(
        "api-pinocchio-not-xml",
        "tb",
        lambda d: ftcontrol.PinocchioDynamics.from_mjcf(d / "a.xml"),
        files={"a.xml": "not xml"},
        names=("a.xml",),
    ),
    api(
        "api-pinocchio-wrong-shape",
        "msg",
        lambda d: _pinocchio().gravity(np.zeros(5)),
        names=("q",),
    ),
    api(
        "api-pinocchio-nan",
        "silent",
        lambda d: _pinocchio().mass_matrix(np.array([NAN, 0, 0])),
        names=("q",),
    ),
    api(
        "api-pinocchio-strings",
        "tb",
        lambda d: _pinocchio().bias(STRINGS3, Q3),
        names=("q",),
    ),
]

API_FILES = [
    *(
        api(
            f"api-result-load-{name}",
            "tb",
            lambda d: _load_result(d / "r.npz"),
            files=files,
            names=("r.npz",),
            forbid=("allow_pickle",),  # numpy's advice to unpickle what may be anyone's file
        )
        for name, files in (
            ("missing", {}),
            ("truncated", {"r.npz": lambda: _npz()[:3000]}),
            ("empty", {"r.npz": b""}),
            ("folder", {"r.npz/x.txt": "x"}),
            ("without-meta", {"r.npz": lambda: _npz_of(t=np.zeros(3))}),
            ("meta-not-json", {"r.npz": lambda: _npz_of(meta=np.array("{x"))}),
            ("meta-missing-keys", {"r.npz": lambda: _npz_of(meta=np.array("{}"))}),
        )
    ),
    api(
        "api-result-load-random-bytes",
        "msg",
        lambda d: _load_result(d / "r.npz"),
        files={"r.npz": lambda: _random_bytes(seed=5)},
        names=("r.npz",),
        forbid=("allow_pickle",),
    ),
    api(
        "api-result-load-roundtrip",
        "ok",
        lambda d: _load_result(d / "r.npz"),
        files={"r.npz": _npz},
        expect="accept",
    ),
    api(
        "api-figures-format-jpg",
        "msg",
        lambda d: _figures(_synthetic(), d / "f", fmt="jpg"),
        raises=(ValueError,),
        names=("jpg",),
    ),
    api(
        "api-figures-dpi-zero",
        "msg",
        lambda d: _figures(_synthetic(), d / "f", dpi=0),
        raises=(ValueError,),
        names=("dpi",),
    ),
    api(
        "api-figures-unknown-name",
        "msg",
        lambda d: _figures(_synthetic(), d / "f", only=["torque"]),
        raises=(ValueError,),
        names=("torque",),
    ),
    api(
        "api-figures-below-a-file",
        "late",
        lambda d: _figures(_synthetic(), d / "n.txt" / "f"),
        files={"n.txt": "mine"},
        raises=(FtcontrolError, OSError),
        names=("n.txt",),
    ),
    api(
        "api-figures-of-a-path",
        "tb",
        lambda d: _figures(str(d / "r.npz"), d / "f"),
        files={"r.npz": _npz},
        raises=(FtcontrolError, TypeError),
        names=("SimResult",),
    ),
    api(
        "api-figures-of-no-rows",
        "tb",
        lambda d: _figures(_empty_result(), d / "f"),
        names=("0 rows",),  # a figure needs a row: refused, naming why (SimResult.check)
    ),
    api(
        "api-figures-pdf",
        "ok",
        lambda d: _figures(_synthetic(), d / "f", fmt="pdf", only=["joints"]),
        expect="accept",
        check=lambda paths, _: _assert([p.suffix for p in paths] == [".pdf"], paths),
    ),
    api(
        "api-recording-no-sink",
        "msg",
        lambda d: _recording(_synthetic(), None),
        raises=(ValueError,),
        names=("path",),
    ),
    api(
        "api-recording-decimate-zero",
        "msg",
        lambda d: _recording(_synthetic(), d / "r.rrd", decimate_3d=0),
        raises=(ValueError,),
        names=("decimate",),
    ),
    api(
        "api-recording-below-a-file",
        "late",
        lambda d: _recording(_synthetic(), d / "n.txt/r.rrd"),
        files={"n.txt": "mine"},
        raises=(FtcontrolError,),
        names=("n.txt",),
    ),
    api(
        "api-recording-of-a-path",
        "tb",
        lambda d: _recording(str(d / "r.npz"), d / "r.rrd"),
        files={"r.npz": _npz},
        raises=(FtcontrolError, TypeError),
        names=("SimResult",),
    ),
    api(
        "api-recording-of-no-rows",
        "tb",
        lambda d: _recording(_empty_result(), d / "r.rrd"),
        expect="ends",
        raises=(FtcontrolError, ValueError),
    ),
    api(
        "api-comparison-label-count",
        "msg",
        lambda d: _comparison([_synthetic()], ["a", "b"], d / "c"),
        raises=(ValueError,),
        names=("label",),
    ),
    api(
        "api-comparison-nothing",
        "msg",
        lambda d: _comparison([], [], d / "c"),
        raises=(ValueError,),
        names=("no run",),
    ),
    api(
        "api-comparison-error-scale",
        "msg",
        lambda d: _comparison([_synthetic()], ["a"], d / "c", error_scale="lin"),
        raises=(ValueError,),
        names=("error_scale",),
    ),
    api(
        "api-comparison-format",
        "msg",
        lambda d: _comparison([_synthetic()], ["a"], d / "c", fmt="gif"),
        raises=(ValueError,),
        names=("gif",),
    ),
    api(
        "api-comparison-different-models",
        "msg",
        lambda d: _comparison([_synthetic(2), _synthetic(3)], ["a", "b"], d / "c"),
        raises=(ValueError,),
        names=("one model",),
    ),
    api(
        "api-comparison-labels-not-strings",
        "msg",
        lambda d: _comparison([_synthetic(), _synthetic()], [1, 1], d / "c"),
        raises=(ValueError,),
        names=("distinct",),
    ),
    api("api-analysis-missing", "msg", lambda d: _analysis(d / "nope"), names=("nope",)),
    api(
        "api-analysis-a-file",
        "msg",
        lambda d: _analysis(d / "n.txt"),
        files={"n.txt": "x"},
        names=("n.txt",),
    ),
    api(
        "api-analysis-format",
        "msg",
        lambda d: _analysis(d / "out", fmt="gif"),
        copy={"campaign": "."},
        raises=(ValueError,),
        names=("gif",),
    ),
    api(
        "api-analysis-corrupt-parquet",
        "msg",
        lambda d: _analysis(d / "out"),
        copy={"campaign": "."},
        files={"out/results.parquet": lambda: _random_bytes(seed=6)},
        names=("results.parquet",),
    ),
    api(
        "api-analysis-out-below-a-file",
        "late",
        lambda d: _analysis(d / "out", d / "n.txt/a"),
        copy={"campaign": "."},
        files={"n.txt": "mine"},
        raises=(FtcontrolError, OSError),
        names=("n.txt",),
    ),
    api(
        "api-dump-toml-multiline",
        "toml",
        _dump('a\nb "c" \\ d\n'),
        expect="accept",
        check=_roundtrips('a\nb "c" \\ d\n'),
    ),
    api("api-dump-toml-nan", "toml", _dump(NAN), expect="accept", check=_roundtrips(NAN)),
    api("api-dump-toml-inf", "toml", _dump(-INF), expect="accept", check=_roundtrips(-INF)),
    api(
        "api-dump-toml-control-characters",
        "toml",
        _dump("\x00\x07\x1b[0m\u2028"),
        expect="accept",
        check=_roundtrips("\x00\x07\x1b[0m\u2028"),
    ),
    api(
        "api-dump-toml-odd-key",
        "toml",
        lambda d: _dump_keyed({"a b.c": 1, "ü": 2}),
        expect="accept",
        check=lambda t, _: _assert('"a b.c" = 1' in t, t),
    ),
    api(
        "api-dump-toml-none",
        "toml",
        _dump(None),
        raises=(TypeError, FtcontrolError),
        names=("None",),
    ),
]


def _dump_keyed(data: dict[str, Any]) -> str:
    from ftcontrol.scenario import dump_toml

    text = dump_toml(data)
    assert tomllib.loads(text) == data
    return text


API_CASES = [*API_SCENARIO, *API_MODELS, *API_DYNAMICS, *API_FILES]


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) < 300 else text[:300] + "..."


@pytest.mark.parametrize("case", API_CASES)
def test_api(
    case: Api, tmp_path: Path, request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> None:
    d = tmp_path / "d"
    d.mkdir()
    if case.copy:
        res, _ = request.getfixturevalue("resources")
        for name, dest in case.copy.items():
            shutil.copytree(res / name, d / dest, dirs_exist_ok=True)
    _write(d, case.files)
    cwd = tmp_path / "cwd"  # MuJoCo's log, if any, goes here
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    before = _tree(d)
    expected = ", ".join(e.__name__ for e in case.raises)
    try:
        value = case.call(d)
    except case.raises as exc:
        msg = str(exc)
        assert case.expect != "accept", f"raised {type(exc).__name__}: {msg}"
        missing = _names_in(msg, case.names)
        assert not missing, f"the message does not name {missing}: {msg}"
        assert msg[:1] not in (".", ":", " ", ""), f"unclear message: {msg!r}"
        bad = [s for s in case.forbid if s.casefold() in msg.casefold()]
        assert not bad, f"unclear message ({bad}): {msg}"
        after = _tree(d)
        assert after == before, f"a refusal wrote: {_changes(before, after)}"
        return
    except Exception as exc:  # not the documented error: a traceback for the user
        pytest.fail(f"{type(exc).__name__}: {exc} (expected {expected})")
    assert case.expect != "refuse", f"accepted, returned {_short(value)} (expected {expected})"
    if case.check is not None:
        case.check(value, d)
