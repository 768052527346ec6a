"""The native callback: a diagram's step compiled into one MuJoCo control callback, cached.

The step's source (:func:`ftcontrol.blocks.diagram.step_source`) is written into a generated
module with its hooks imported by name, its records' types and a ``cfunc(void(voidptr))`` that
unpacks every array and record from a context block of addresses (:data:`_CTX`) and calls the
step. The module is written once to ``<NUMBA_CACHE_DIR>/steps/step_<hash>.py`` and imported, so
Numba's on-disk cache keeps the compiled step: the hash covers the source, ftcontrol's code
fingerprint and the source files of every plug-in in the diagram (:func:`plugin_fingerprint`),
so an edit of a plug-in compiles afresh and nothing else does. A hook that cannot be imported
by name (a class defined in a function or in ``__main__``) is compiled per process.

The callback built per process only calls the cached step with :data:`_CTX`'s address.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.util
import inspect
import os
import re
import sys
import sysconfig
import tempfile
import threading
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import cfunc, types
from numba.core import cgutils
from numba.core.errors import NumbaError
from numba.extending import intrinsic

from ftcontrol.blocks.diagram import STEP_NAMES, Diagram, record_names, step_source
from ftcontrol.blocks.protocol import PluginError


@intrinsic
def _ptr(typingctx, addr):
    """An int64 address as a void pointer (for ``numba.carray``)."""
    sig = types.voidptr(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


@intrinsic
def _rec(typingctx, addr, rtype):
    """The record of type ``rtype`` (a Numba Record) at an int64 address."""
    rt = rtype.instance_type
    sig = rt(addr, rtype)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(rt))

    return sig, codegen


#: Slots per entry in the context block: address, then up to three dimensions.
_SLOTS = 4
_MAX_ENTRIES = 128
#: The context block the native callback reads its arrays from (one run at a time per process:
#: MuJoCo's control callback is process-wide anyway). Its address is compiled into the callback.
_CTX = np.zeros(_SLOTS * _MAX_ENTRIES, dtype=np.int64)
_CALLBACKS: dict[Any, Any] = {}
#: Held while a run's callback is installed.
RUN_LOCK = threading.Lock()


def _fill_ctx(arrays: tuple, records: list[np.ndarray]) -> None:
    entries = [*arrays, *records]
    if len(entries) > _MAX_ENTRIES:
        raise PluginError(f"a diagram of {len(entries)} arrays and records is more than "
                          f"{_MAX_ENTRIES}")  # fmt: skip
    for i, a in enumerate(entries):
        if not a.flags.c_contiguous:
            raise PluginError(f"array {i} of the diagram is not C-contiguous")
        _CTX[_SLOTS * i] = a.ctypes.data
        if i < len(arrays):
            _CTX[_SLOTS * i + 1 : _SLOTS * i + 1 + a.ndim] = a.shape


def _import_path(fn: Any) -> tuple[str, str] | None:
    """(module, qualified name) of a Numba function importable by that name, else None."""
    py = getattr(fn, "py_func", None)
    if py is None:
        return None
    mod, name = py.__module__, py.__qualname__
    if mod == "__main__" or "<" in name:
        return None
    try:
        obj: Any = importlib.import_module(mod)
    except Exception:
        return None
    for part in name.split("."):
        obj = getattr(obj, part, None)
    return (mod, name) if obj is fn else None


_OUTSIDE = tuple(
    str(Path(p).resolve())
    for p in {
        sysconfig.get_paths()["purelib"],
        sysconfig.get_paths()["stdlib"],
        sysconfig.get_paths()["platlib"],
    }
)
#: ftcontrol's own sources: in the step's key already (its code fingerprint).
_FTCONTROL = Path(__file__).resolve().parents[1]
#: Per loaded module object, the hash of its source as first read in this process: the code
#: compiled is the code imported, so an edit after that must not key a step compiled from it.
_SOURCES: dict[str, tuple[tuple[int, int], bytes]] = {}


def _module_file(name: str) -> Path | None:
    f = getattr(sys.modules.get(name), "__file__", None)
    return Path(f).resolve() if f else None


def _imported(name: str, path: Path) -> set[str]:
    """The modules a module's source imports (``import a.b``, ``from .c import d``), by name,
    those loaded only (its parent packages included: their ``__init__`` ran too)."""
    mod = sys.modules[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    try:
        tree = ast.parse(path.read_bytes())
    except (OSError, SyntaxError, ValueError):
        return found
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            try:
                base = (
                    importlib.util.resolve_name("." * node.level + (node.module or ""), package)
                    if node.level
                    else node.module
                )
            except (ImportError, ValueError):
                continue
            if base:
                targets = [base, *(f"{base}.{a.name}" for a in node.names)]
        for t in targets:
            parts = t.split(".")
            found.update(".".join(parts[: i + 1]) for i in range(len(parts)))
    found.discard(name)
    return {m for m in found if m in sys.modules and sys.modules[m] is not mod}


def plugin_fingerprint(module: str) -> str:
    """Hash of a plug-in's own sources: its module's file and, transitively, the files of the
    modules they import from the same root folder (the ``sys.path`` entry it was found in),
    so that an edit of a helper it imports counts too. Left out: ftcontrol (in the key by its
    own fingerprint), installed packages (but the plug-in's own) and the standard library, and
    every module the plug-in does not import (whatever else the process happens to have
    loaded), so that the key is the same in any process. Each module's source is read once per
    loaded module."""
    path = _module_file(module) or Path(module)
    roots = [Path(p).resolve() for p in sys.path if p]
    root = max((r for r in roots if path.is_relative_to(r)), key=lambda r: len(r.parts),
               default=path.parent)  # fmt: skip
    files: dict[str, Path] = {}
    top = module.partition(".")[0]
    todo = [module]
    while todo:
        name = todo.pop()
        p = _module_file(name)
        if name in files or p is None or p.suffix != ".py" or not p.is_relative_to(root):
            continue
        own = name.partition(".")[0] == top  # an installed plug-in's package is its own too
        if p.is_relative_to(_FTCONTROL) or (str(p).startswith(_OUTSIDE) and not own):
            continue
        files[name] = p
        todo += _imported(name, p)
    h = hashlib.sha1()
    for name in sorted(files, key=lambda m: files[m].as_posix()):
        h.update(files[name].relative_to(root).as_posix().encode())
        h.update(_source_hash(name, files[name]))
    return h.hexdigest()[:16]


def _source_hash(name: str, path: Path) -> bytes:
    m = sys.modules[name]
    mod = (id(m), id(getattr(m, "__spec__", None)))  # a reload makes a new spec
    known = _SOURCES.get(name)
    if known is None or known[0] != mod:  # first seen, or imported (reloaded) since
        try:
            digest = hashlib.sha1(path.read_bytes()).digest()
        except OSError:
            digest = b"?"
        known = _SOURCES[name] = (mod, digest)
    return known[1]


def _dtype_src(dt: np.dtype) -> str:
    return f"np.dtype({dt.descr!r})"


def module_source(d: Diagram, arrays: tuple, importable: bool) -> str:
    """The generated module: hooks (imported by name, or ``H<i>`` given in its scope), the
    records' types, the step and ``run(ctx)``."""
    from ftcontrol._cache import code_fingerprint

    recs = record_names(d)
    lines = [
        "# Generated by ftcontrol.blocks.native: one diagram step (do not edit).",
        f"# ftcontrol code {code_fingerprint()}",
        "import numba",
        "import numpy as np",
        "from numba import carray, cfunc, njit, types",
        "from ftcontrol.blocks.native import _ptr, _rec",
        f"from ftcontrol.blocks.diagram import {', '.join(STEP_NAMES)}",
    ]
    if importable:
        for i, c in enumerate(d.calls):
            path = _import_path(c.fn)
            assert path is not None
            mod, name = path
            if not mod.startswith("ftcontrol."):
                lines.append(f"# plug-in {mod} sources {plugin_fingerprint(mod)}")
            head, *rest = name.split(".")
            lines.append(f"from {mod} import {head} as _h{i}")
            lines.append(f"H{i} = _h{i}" + "".join(f".{p}" for p in rest))
    for j, (_, a) in enumerate(recs):
        lines.append(f"R{j} = numba.from_dtype({_dtype_src(a.dtype)})")
    lines += ["", "", "@njit", *step_source(d, native=True).splitlines(), ""]
    lines.append(f"@cfunc(types.void(types.voidptr), nopython=True, cache={importable})")
    lines.append("def run(ctx):")
    lines.append(f"    c = carray(ctx, ({_CTX.size},), np.int64)")
    names = []
    for i, a in enumerate(arrays):
        dims = ", ".join(f"c[{_SLOTS * i + 1 + k}]" for k in range(a.ndim))
        np_type = "bool_" if a.dtype == np.bool_ else a.dtype.name
        lines.append(f"    a{i} = carray(_ptr(c[{_SLOTS * i}]), ({dims},), np.{np_type})")
        names.append(f"a{i}")
    for j in range(len(recs)):
        lines.append(f"    r{j} = _rec(c[{_SLOTS * (len(arrays) + j)}], R{j})")
        names.append(f"r{j}")
    lines.append(f"    step({', '.join(names)})")
    return "\n".join(lines) + "\n"


def _load(src: str) -> Any:
    """The generated module's ``run``, from ``<NUMBA_CACHE_DIR>/steps`` (written once,
    atomically); None when no cache directory is writable."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    if not root:
        return None
    name = "step_" + hashlib.sha1(src.encode()).hexdigest()[:16]
    where = Path(root) / "steps"
    path = where / f"{name}.py"
    try:
        if not path.exists():  # never rewritten: a new timestamp invalidates Numba's cache
            where.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(suffix=".py", dir=where)
            try:
                with os.fdopen(fd, "w") as f:
                    f.write(src)
                os.link(tmp, path)  # complete or absent, and never over another's copy
            except FileExistsError:
                pass
            finally:
                os.unlink(tmp)
    except OSError:
        return None
    modname = f"_ftcontrol_{name}"
    if modname not in sys.modules:
        spec = importlib.util.spec_from_file_location(modname, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[modname] = module  # Numba's cache finds the step's globals by this name
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[modname]
            raise
    return sys.modules[modname].run


def cached_step_path(d: Diagram, arrays: tuple) -> Path | None:
    """Where the diagram's generated module is (or would be) cached; None: not cacheable."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    if not root or not all(_import_path(c.fn) for c in d.calls):
        return None
    src = module_source(d, arrays, True)
    return Path(root) / "steps" / f"step_{hashlib.sha1(src.encode()).hexdigest()[:16]}.py"


def native_callback(d: Diagram, arrays: tuple) -> Any:
    """The compiled ``cfunc`` that steps the diagram (built once per process per diagram),
    with :data:`_CTX` filled for ``arrays`` and the diagram's records.

    Raises:
        PluginError: A hook does not compile (Numba's error, with the hook's file and line).

    Returns:
        The cfunc; install its ``.ctypes`` with ``mujoco.set_mjcb_control``.
    """
    records = [a for _, a in record_names(d)]
    _fill_ctx(arrays, records)
    importable = all(_import_path(c.fn) for c in d.calls)
    src = module_source(d, arrays, importable)
    key = (src, tuple(c.fn for c in d.calls))
    if key in _CALLBACKS:
        return _CALLBACKS[key]
    try:
        run = _load(src) if importable else None
        if run is None:  # compiled here: no file to cache it by, its hooks given by name
            here = module_source(d, arrays, False) if importable else src
            scope: dict[str, Any] = {f"H{i}": c.fn for i, c in enumerate(d.calls)}
            exec(compile(here, "<ftcontrol diagram step>", "exec"), scope)
            run = scope["run"]
        cb_src = f"def cb(m, d):\n    run(_ptr({_CTX.ctypes.data}))\n"
        scope = {"_ptr": _ptr, "run": run}
        exec(cb_src, scope)
        cb = cfunc(types.void(types.voidptr, types.voidptr), nopython=True)(scope["cb"])
    except NumbaError as exc:
        raise PluginError(_compile_error(d, exc)) from None
    _CALLBACKS[key] = cb
    return cb


_LOCATION = re.compile(r'File "([^"]+)", line (\d+)')


def _compile_error(d: Diagram, exc: BaseException) -> str:
    """Which hook fails to compile, with Numba's message and the plug-in's file and line."""
    for i, c in enumerate(d.calls):
        part = d.parts[c.role]
        args = (d.clock[0], c.inp[0], part.state[0], part.params[0], part.out[0])
        try:
            c.fn.compile(tuple(numba.typeof(a) for a in args))
        except NumbaError as e:
            return f"{d.call_name(i)} does not compile: {_summary(e, c.fn)}"
    return f"the diagram's step does not compile: {_summary(exc)}"


_UNDEFINED = re.compile(r"name '(\w+)' is not defined")


def _summary(e: BaseException, fn: Any = None) -> str:
    """Numba's message (its first line that is not the pipeline's) and where: the innermost
    location it names outside the installed packages, else (an undefined name: Numba names
    no line) the hook's line using the name, else the hook's definition."""
    text = str(e)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    what = next((ln for ln in lines if not ln.startswith(("Failed in", "During:"))), None)
    what = what or (lines[0] if lines else type(e).__name__)
    locs = [m for m in _LOCATION.finditer(text) if "site-packages" not in m.group(1)]
    if locs:
        where = f"{Path(locs[-1].group(1)).resolve()}:{locs[-1].group(2)}"
    else:
        where = _source_line(fn, _UNDEFINED.search(what))
    return f"{what} at {where}" if where else what


def _source_line(fn: Any, undefined: re.Match | None) -> str:
    py = getattr(fn, "py_func", None)
    try:
        src, first = inspect.getsourcelines(py)
        path = inspect.getsourcefile(py)
    except (TypeError, OSError):
        return ""
    line = first
    if undefined is not None:
        word = re.compile(rf"\b{re.escape(undefined.group(1))}\b")
        line += next((i for i, ln in enumerate(src) if word.search(ln)), 0)
    return f"{path}:{line}"
