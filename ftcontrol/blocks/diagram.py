"""The diagram: the blocks of one run, wired, and the control callback that steps them.

Data flow at each control tick (every ``decimation``-th physics step), in this order:

1. plant → **encoders** (simulator side): the readings y [rad];
2. **detector.read** (y, last speed estimate) → diagnosis table;
3. **supervisor.on_read** (diagnoses) → corrections to the speed estimator;
4. **speed estimator** (y, corrections) → q, v;
5. **reference** (table, or replanned around a locked joint) → q_ref, q̇_ref, q̈_ref;
6. **controller.compute** (q, v, reference) → τ;
7. **supervisor.allocate** (τ) → τ sent, joints enabled;
8. **controller.update** (τ sent, enabled) → its estimates (the link masses it believes);
9. **detector.update** (q, v, q_ref, τ sent, masses) → residual, diagnosis table;
10. **supervisor.on_diagnosis** (diagnoses, q, v) → may replan the reference;
11. **plant.actuate** (τ sent, through the actuator faults) → MuJoCo's ``ctrl``,

and every physics step the logger writes a row. :func:`make_step` writes that wiring once; it
runs as one Numba-compiled native MuJoCo callback when every block's step functions are
Numba-compiled (no Python per physics step), and as a Python callback otherwise. The deciding
blocks (controller, detector, supervisor) are given only the controller's side of the signals:
the plant's state, the encoders' faults and MuJoCo's data never enter their calls.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import os
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import carray, cfunc, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from ftcontrol.blocks import logger as lg
from ftcontrol.blocks.plant import IX_ADR, actuate, brake
from ftcontrol.blocks.protocol import DG_TYPE, FAULT_NAMES, PluginError, is_native
from ftcontrol.blocks.reference import RF_Q, RF_QD, RF_QDD, RI_MODE, reference_step
from ftcontrol.blocks.sensors import ES_Q, ES_V, estimate, read_encoders

# -- the loop's own integers ------------------------------------------------------------------
(
    LP_STEP,  # next physics step k
    LP_DECIM,  # physics steps per control tick
    LP_FDI,  # 1: the detector runs
    LP_REACH,  # 1: the last tick's reference was reachable
    LP_STATUS,  # 0 running; else the STATUS_* of a failed step (the loop then stops)
    LP_STATUS_STEP,  # the step that failed
    LP_ROWS,
) = range(7)
STATUS_OK, STATUS_TORQUE, STATUS_RESIDUAL, STATUS_DIAGNOSIS, STATUS_EXCEPTION = range(5)
#: What a failed step did, by status.
STATUS_TEXT = {
    STATUS_TORQUE: "the controller's torque command is not finite",
    STATUS_RESIDUAL: "the detector's residual is not finite",
    STATUS_DIAGNOSIS: f"the detector wrote a fault code outside 0…{len(FAULT_NAMES) - 1}",
    STATUS_EXCEPTION: "it raised",
}
# -- the signals between blocks (rows of one array; none is the plant's truth) -----------------
(
    SIG_Y,  # encoder readings [rad]
    SIG_W,  # exact speed (ideal sensors) [rad/s]
    SIG_TAU,  # torque command [N·m]
    SIG_ENABLED,  # 1: the joint is driven
    SIG_MASSES,  # the controller's link masses [kg]
    SIG_RESIDUAL,  # the detector's statistic [N·m]
    SIG_BRAKE,  # 1: the supervisor commands the joint's brake
    SIG_MODE,  # what the supervisor does for the joint (ACC_*)
    SIG_ROWS,
) = range(9)
N_FAULTS = len(FAULT_NAMES)


def make_step(
    ctl_compute: Callable,
    ctl_update: Callable,
    det_read: Callable,
    det_update: Callable,
    sup_on_read: Callable,
    sup_on_diagnosis: Callable,
    sup_allocate: Callable,
) -> Callable:
    """The closed loop's physics step over the given block functions (not compiled)."""

    def step(sd, qvel, act_force, ctrl, qpos, eq_active, eq_data, L, clock, pl, idx, enc, noise,
             est, sig, ref_f, ref_i, table, ctl, det, diag, sup, log):  # fmt: skip
        if L[LP_STATUS] != 0:
            return
        k = L[LP_STEP]
        dt = clock[0]
        lg.log_drive_output(k, act_force, pl, idx, log)
        brake(k, sig[SIG_BRAKE], pl, idx, qpos, eq_active, eq_data)  # the plant's brakes
        tau = sig[SIG_TAU]
        masses = sig[SIG_MASSES]
        residual = sig[SIG_RESIDUAL]
        if k % L[LP_DECIM] == 0:
            tick = k // L[LP_DECIM]
            row = table[k]
            y, w, enabled = sig[SIG_Y], sig[SIG_W], sig[SIG_ENABLED]
            n = y.shape[0]
            read_encoders(sd, qvel, idx[IX_ADR], noise[k], enc, y, w)  # plant side ends here
            fdi = L[LP_FDI] == 1
            if fdi:
                det_read(k, tick, y, est[ES_V], diag, det)
            rebased = sup_on_read(k, tick, diag, sup, est)
            estimate(tick, y, w, est)
            L[LP_REACH] = 1 if reference_step(tick, row, ref_f, ref_i) else 0
            q, v = est[ES_Q], est[ES_V]
            ctl_compute(k, k * dt, q, v, ref_f[RF_Q], ref_f[RF_QD], ref_f[RF_QDD], ctl, tau)
            for j in range(n):
                if not math.isfinite(tau[j]):
                    L[LP_STATUS], L[LP_STATUS_STEP] = STATUS_TORQUE, k
                    return
            sup_allocate(tau, enabled, sup)
            ctl_update(k, k * dt, q, v, tau, enabled, ctl, masses)
            if fdi:
                det_update(k, tick, q, v, ref_f[RF_Q], tau, masses, rebased, diag, residual, det)
                for j in range(n):
                    if not math.isfinite(residual[j]):
                        L[LP_STATUS], L[LP_STATUS_STEP] = STATUS_RESIDUAL, k
                        return
                    c = diag[j, DG_TYPE]
                    if not (c >= 0 and c < N_FAULTS and c == math.floor(c)):
                        L[LP_STATUS], L[LP_STATUS_STEP] = STATUS_DIAGNOSIS, k
                        return
                sup_on_diagnosis(
                    k, tick, q, v, diag, sup, (ref_f, ref_i), row, sig[SIG_BRAKE], sig[SIG_MODE]
                )
            actuate(tau, pl, idx, ctrl)
        lg.log_row(k, dt, sd, qvel, pl, idx, est[ES_Q], est[ES_V], tau, masses, residual,
                   ref_f[RF_Q], float(L[LP_REACH]), float(ref_i[RI_MODE]), diag, sig[SIG_MODE],
                   log)  # fmt: skip
        L[LP_STEP] = k + 1

    return step


# -- the native callback ------------------------------------------------------------------------


@intrinsic
def _ptr(typingctx, addr):
    """An int64 address as a void pointer (for ``numba.carray``)."""
    sig = types.voidptr(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


#: Slots per array in the context block: address, then up to three dimensions.
_SLOTS = 4
_MAX_ARRAYS = 64
#: The context block the native callback reads its arrays from (one run at a time per process:
#: MuJoCo's control callback is process-wide anyway). Its address is compiled into the callback.
_CTX = np.zeros(_SLOTS * _MAX_ARRAYS, dtype=np.int64)
_CALLBACKS: dict[Any, Any] = {}
#: Held while a run's callback is installed.
RUN_LOCK = threading.Lock()


def _flatten(args: tuple) -> tuple[list[np.ndarray], list[Any]]:
    """The arrays of ``args`` in order, and the nesting (None: an array; n: a tuple of n)."""
    flat: list[np.ndarray] = []
    shape: list[Any] = []
    for a in args:
        if isinstance(a, tuple):
            flat.extend(a)
            shape.append(len(a))
        else:
            flat.append(a)
            shape.append(None)
    return flat, shape


def _layout(flat: list[np.ndarray]) -> tuple[tuple[str, int], ...]:
    return tuple((a.dtype.name, a.ndim) for a in flat)


def native_callback(fns: tuple[Callable, ...], args: tuple) -> Any:
    """The compiled ``cfunc`` that steps the diagram (built once per process per set of block
    functions and array layout), with :data:`_CTX` filled for ``args``.

    The step itself (every block inlined, optimised as one module: 6–8 s of LLVM time for a
    spatial arm) is compiled once per code version into Numba's on-disk cache when every
    block function is ftcontrol's own (:func:`_cached_run`); the callback built per process
    then only calls it, with :data:`_CTX`'s address. A plug-in's step is compiled per process:
    Numba's cache would not see a change to the plug-in's own helpers.

    Returns:
        The cfunc; install its ``.ctypes`` with ``mujoco.set_mjcb_control``.
    """
    flat, nest = _flatten(args)
    if len(flat) > _MAX_ARRAYS:
        raise PluginError(f"a diagram of {len(flat)} arrays is more than {_MAX_ARRAYS}")
    layout = _layout(flat)
    key = (fns, layout, tuple(nest))
    for i, a in enumerate(flat):
        if not a.flags.c_contiguous:
            raise PluginError(f"array {i} of the diagram is not C-contiguous")
        _CTX[_SLOTS * i] = a.ctypes.data
        _CTX[_SLOTS * i + 1 : _SLOTS * i + 1 + a.ndim] = a.shape
    if key in _CALLBACKS:
        return _CALLBACKS[key]
    run = _cached_run(fns, layout, tuple(nest))
    if run is None:
        step = njit(make_step(*fns))
        lines = [
            "def cb(m, d):",
            f"    c = carray(_ptr({_CTX.ctypes.data}), ({_CTX.size},), np.int64)",
        ]
        lines += _unpack_lines(layout, tuple(nest))
        scope: dict[str, Any] = {"carray": carray, "_ptr": _ptr, "np": np, "step": step}
    else:
        lines = ["def cb(m, d):", f"    run(_ptr({_CTX.ctypes.data}))"]
        scope = {"_ptr": _ptr, "run": run}
    exec("\n".join(lines), scope)
    cb = cfunc(types.void(types.voidptr, types.voidptr), nopython=True)(scope["cb"])
    _CALLBACKS[key] = cb
    return cb


def _unpack_lines(layout: tuple[tuple[str, int], ...], nest: tuple) -> list[str]:
    """Source lines that build the arrays from the context block ``c`` and call ``step``."""
    lines = []
    for i, (dtype, ndim) in enumerate(layout):
        dims = ", ".join(f"c[{_SLOTS * i + 1 + d}]" for d in range(ndim))
        np_type = "bool_" if dtype == "bool" else dtype
        lines.append(f"    a{i} = carray(_ptr(c[{_SLOTS * i}]), ({dims},), np.{np_type})")
    call, i = [], 0
    for nst in nest:
        if nst is None:
            call.append(f"a{i}")
            i += 1
        else:
            call.append("(" + "".join(f"a{i + t}, " for t in range(nst)) + ")")
            i += nst
    lines.append(f"    step({', '.join(call)})")
    return lines


def _import_path(fn: Callable) -> tuple[str, str] | None:
    """(module, qualified name) of an ftcontrol block function importable by that name."""
    py = getattr(fn, "py_func", None)
    if py is None:
        return None
    mod, name = py.__module__, py.__qualname__
    if not mod.startswith("ftcontrol.") or "<" in name:
        return None
    obj: Any = importlib.import_module(mod)
    for part in name.split("."):
        obj = getattr(obj, part, None)
    return (mod, name) if obj is fn else None


def _cached_run(fns: tuple[Callable, ...], layout: tuple, nest: tuple) -> Any:
    """The diagram's step as a ``cfunc(void(voidptr))`` of the context block's address,
    compiled once into Numba's on-disk cache: its source is written (once, atomically) to
    ``<NUMBA_CACHE_DIR>/steps/step_<hash>.py``, named by the block functions, the layout and
    ftcontrol's code fingerprint, and imported. None when a block function is not ftcontrol's,
    or no cache directory is writable (the caller then compiles per process)."""
    paths = [_import_path(f) for f in fns]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if None in paths or not root:
        return None
    from ftcontrol._cache import code_fingerprint

    imports = [f"from {m} import {n.split('.')[0]} as _m{i}" for i, (m, n) in enumerate(paths)]
    refs = [f"_m{i}" + "".join(f".{p}" for p in n.split(".")[1:]) for i, (_, n) in enumerate(paths)]
    body = _unpack_lines(layout, nest)
    src = "\n".join(
        [
            "# Generated by ftcontrol.blocks.diagram: one diagram step (do not edit).",
            # a change of ftcontrol's code names another file: Numba's cache checks only this
            # file, so a cache directory the user set (not one per code version) stays right
            f"# ftcontrol code {code_fingerprint()}",
            "import numpy as np",
            "from numba import carray, cfunc, njit, types",
            "from ftcontrol.blocks.diagram import _ptr, make_step",
            *imports,
            f"step = njit(make_step({', '.join(refs)}))",
            "",
            "",
            "@cfunc(types.void(types.voidptr), nopython=True, cache=True)",
            "def run(ctx):",
            f"    c = carray(ctx, ({_CTX.size},), np.int64)",
            *body,
            "",
        ]
    )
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


def all_native(fns: tuple[Callable, ...]) -> bool:
    """Whether every block function is Numba-compiled (the loop can then run natively)."""
    return all(is_native(f) for f in fns)


@dataclass
class PythonCallback:
    """The diagram stepped from a Python callback (a block written in Python); an exception in
    a step is kept, with the step, and the loop stops (the run raises it afterwards)."""

    step: Callable
    args: tuple
    L: np.ndarray
    error: BaseException | None = None

    def __call__(self, _m: Any, _d: Any) -> None:
        if self.error is not None:
            return
        try:
            self.step(*self.args)
        except Exception as exc:  # a plug-in's failure: kept and reported, never swallowed
            self.error = exc
            self.L[LP_STATUS] = STATUS_EXCEPTION
            self.L[LP_STATUS_STEP] = self.L[LP_STEP]
