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

import hashlib
import importlib
import importlib.util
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
    }  # fmt: skip
)


def plugin_fingerprint(module: str) -> str:
    """Hash of a plug-in's own sources: its module's file and every loaded module from the same
    root folder (the ``sys.path`` entry it was found in; installed packages and the standard
    library left out), so that an edit of a helper it imports counts too."""
    mod = sys.modules[module]
    path = Path(getattr(mod, "__file__", "") or "").resolve()
    roots = [Path(p).resolve() for p in sys.path if p]
    root = max((r for r in roots if path.is_relative_to(r)), key=lambda r: len(r.parts),
               default=path.parent)  # fmt: skip
    files = set()
    for m in list(sys.modules.values()):
        f = getattr(m, "__file__", None)
        if not f:
            continue
        p = Path(f).resolve()
        if p.suffix == ".py" and p.is_relative_to(root) and not str(p).startswith(_OUTSIDE):
            files.add(p)
    files.add(path)
    h = hashlib.sha1()
    for p in sorted(files):
        h.update(p.relative_to(root).as_posix().encode() if p.is_relative_to(root) else b"")
        try:
            h.update(p.read_bytes())
        except OSError:
            h.update(b"?")
    return h.hexdigest()[:16]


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
        if run is None:
            scope: dict[str, Any] = {f"H{i}": c.fn for i, c in enumerate(d.calls)}
            exec(compile(src, "<ftcontrol diagram step>", "exec"), scope)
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
    """Which hook fails to compile, with Numba's first line and the plug-in's file and line."""
    for i, c in enumerate(d.calls):
        part = d.parts[c.role]
        args = (d.clock[0], c.inp[0], part.state[0], part.params[0], part.out[0])
        try:
            c.fn.compile(tuple(numba.typeof(a) for a in args))
        except NumbaError as e:
            return f"{d.call_name(i)} does not compile: {_summary(e)}"
    return f"the diagram's step does not compile: {_summary(exc)}"


def _summary(e: BaseException) -> str:
    text = str(e)
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), type(e).__name__)
    locs = [m for m in _LOCATION.finditer(text) if "site-packages" not in m.group(1)]
    where = f" at {locs[-1].group(1)}:{locs[-1].group(2)}" if locs else ""
    return f"{first}{where}"
