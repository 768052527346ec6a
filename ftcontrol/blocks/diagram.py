"""The diagram: the blocks of one run, wired by the signals they declare, and the step that
runs them.

Data flow at each control tick (every ``decimation``-th physics step), in this order; each
hook reads copies of the signals it declared (:attr:`ftcontrol.blocks.Block.reads`) and writes
its own outputs:

1. plant → **encoders** (simulator side): ``y``, ``w``;
2. **detector.read** → ``diagnosis``;
3. **supervisor.on_read** → ``correction``, ``restart``;
4. **estimator** (``y``, ``w``, ``correction``) → ``q``, ``v``;
5. **reference.step** (``task``) → ``q_ref``, ``qd_ref``, ``qdd_ref``, ``reachable``;
6. **controller.compute** → ``tau``;
7. **supervisor.allocate** (``tau``) → ``tau_sent``, ``enabled`` (without it: τ as is);
8. **controller.update** → ``masses``;
9. **detector.update** → ``residual``, ``diagnosis``;
10. **supervisor.on_diagnosis** → ``brake``, ``mode``, ``hold``, ``hold_angle``, ``stop``;
11. **reference.replan** (``hold``, ``hold_angle``, ``stop``, ``q``, ``v``) → the reference;
12. **plant.actuate** (``tau_sent``, through the actuator faults) → MuJoCo's ``ctrl``,

and every physics step the plant's brakes act on ``brake`` and the logger writes a row. Steps
2, 9, 10 and 11 run only with the detector enabled. :func:`build` checks the wiring (every
signal read has one writer) and makes the records; :func:`step_source` writes the step as
Python source, run as one Numba-compiled native MuJoCo callback when every hook is
Numba-compiled (no Python per physics step; the native machinery is in
:mod:`ftcontrol.blocks.native`), and as a Python callback otherwise. The deciding blocks are
given only the controller's side of the signals: the plant's state, the encoders' faults and
MuJoCo's data never enter their calls.
"""

from __future__ import annotations

import inspect
import keyword
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numba import njit

from ftcontrol.blocks.logger import log_drive_output, log_row
from ftcontrol.blocks.plant import IX_ADR, actuate, brake
from ftcontrol.blocks.protocol import (
    DG_TYPE,
    FAULT_NAMES,
    ROLE_HOOKS,
    SIGNALS,
    STATUS_BAD_CODE,
    STATUS_BAD_JOINT,
    Block,
    Param,
    PluginError,
    block_name,
    check_declarations,
    is_native,
    new_record,
    record_dtype,
    resolve_shape,
)
from ftcontrol.blocks.reference import RI_MODE
from ftcontrol.blocks.sensors import read_encoders

# -- the loop's own integers ------------------------------------------------------------------
(
    LP_STEP,  # next physics step k
    LP_DECIM,  # physics steps per control tick
    LP_FDI,  # 1: the detector runs
    LP_STATUS,  # 0 running; else the STATUS_* of a failed step (the loop then stops)
    LP_STATUS_STEP,  # the step that failed
    LP_HOOK,  # the hook that failed (index into Diagram.calls)
    LP_DETAIL,  # the output field (index into the hook's checked fields), or the _status code
    LP_ROWS,
) = range(8)
STATUS_OK, STATUS_NONFINITE, STATUS_CODE, STATUS_CONTRACT, STATUS_EXCEPTION, STATUS_RETURNED = (
    range(6)
)

#: The roles of a diagram, in the order their records are laid out.
PARTS = ("encoders", "task", "estimator", "reference", "controller", "detector", "supervisor")
#: The hooks of a tick, in order: (role, hook, runs only with the detector enabled).
SCHEDULE = (
    ("detector", "read", True),
    ("supervisor", "on_read", False),
    ("estimator", "estimate", False),
    ("reference", "step", False),
    ("controller", "compute", False),
    ("supervisor", "allocate", False),
    ("controller", "update", False),
    ("detector", "update", True),
    ("supervisor", "on_diagnosis", True),
    ("reference", "replan", True),
)
#: The simulator's parts write these (they are no deciding block's).
SOURCE_SIGNALS = {"encoders": ("y", "w"), "task": ("task",)}


@dataclass
class Part:
    """One block of the diagram with its records (1-element structured arrays; the record
    itself is ``a[0]``).

    Attributes:
        role: Its role (``controller``, ``detector``, ``supervisor``, ``estimator``,
            ``reference``, or the simulator's ``encoders`` and ``task``).
        block: The block (None for the simulator's parts).
        params, state, out: Its parameter, state and output records.
        writes: The signals in ``out``, by the hook that writes them.
    """

    role: str
    block: Block | None
    params: np.ndarray
    state: np.ndarray
    out: np.ndarray
    writes: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.role if self.block is None else f"{self.role} {block_name(self.block)!r}"


@dataclass
class Call:
    """One hook call of a tick: which block, which hook, its input record and its wires.

    Attributes:
        role, hook: The block's role and the hook's name.
        fn: The function called (a Numba dispatcher, or a Python callable).
        inp: The input record (1-element structured array).
        wires: Per input field, (the writer's role, the signal).
        checked: The output fields this hook writes that are checked finite after it.
        fdi: Runs only with the detector enabled.
    """

    role: str
    hook: str
    fn: Any
    inp: np.ndarray
    wires: tuple[tuple[str, str, str], ...]
    checked: tuple[str, ...]
    fdi: bool


@dataclass
class Diagram:
    """The wired blocks of one run: parts (records), the tick's calls, the signals' writers."""

    n: int
    parts: dict[str, Part]
    calls: list[Call]
    writers: dict[str, str]
    clock: np.ndarray

    @property
    def native(self) -> bool:
        """Whether every hook is Numba-compiled (the step then runs as a native callback)."""
        return all(is_native(c.fn) for c in self.calls)

    def call_name(self, i: int) -> str:
        c = self.calls[i]
        return f"{self.parts[c.role].name}: {c.hook}"

    def signal_unit(self, name: str) -> str:
        """A signal's unit (a plug-in's own from its declaration)."""
        part = self.parts[self.writers[name]]
        if part.block is not None and name in type(part.block).outputs:
            return type(part.block).outputs[name].unit
        return SIGNALS[name].unit


def field_name(key: str) -> str:
    """The record field of a parameter key: the key, or ``key_`` for a Python keyword
    (``lambda`` is read as ``params.lambda_``)."""
    return key + "_" if keyword.iskeyword(key) else key


def _param_fields(spec: Mapping[str, Param], n: int) -> dict[str, tuple[tuple[int, ...], str]]:
    """Record fields of a parameter declaration: a vector (n,) float, a number a float, an
    integer an int, a bool a bool, a string with choices the index of its choice (without:
    left out, the block reads it from ``self.config``)."""
    out: dict[str, tuple[tuple[int, ...], str]] = {}
    for raw, p in spec.items():
        key = field_name(raw)
        if p.type == "vector":
            out[key] = ((n,), "float64")
        elif p.type == "number":
            out[key] = ((), "float64")
        elif p.type == "integer":
            out[key] = ((), "int64")
        elif p.type == "bool":
            out[key] = ((), "bool")
        elif p.type == "string" and p.choices:
            out[key] = ((), "int64")
    return out


def _fill_params(
    rec: np.ndarray, spec: Mapping[str, Param], values: Mapping[str, Any], where: str
) -> None:
    """The block's parameter values into its params record: absent optional numbers as NaN,
    integers as −1. A scenario's values were validated already; a block built in Python is
    checked here (its keys, required ones, and each value's shape and type).

    Raises:
        PluginError: An unknown key (the valid ones listed), a required key missing, or a value
            that is not of its declared type or shape.
    """
    unknown = sorted(set(values) - set(spec))
    if unknown:
        raise PluginError(
            f"{where}: unknown parameter {', '.join(map(repr, unknown))}; its parameters: "
            f"{', '.join(spec) or '(none)'}"
        )
    r = rec[0]
    for raw, p in spec.items():
        key = field_name(raw)
        v = values.get(raw, p.default)
        if v is None and p.required:
            raise PluginError(f"{where}: missing required parameter {raw!r} ({p.doc})")
        if key not in rec.dtype.names:
            continue
        try:
            if p.type == "string":
                r[key] = p.choices.index(v) if v in p.choices else -1
            elif v is None:
                r[key] = -1 if p.type == "integer" else (False if p.type == "bool" else np.nan)
            elif p.type == "vector":
                r[key] = np.broadcast_to(np.asarray(v, dtype=float), r[key].shape)
            elif p.type in ("number", "integer") and isinstance(v, bool | str):
                raise TypeError(f"a {p.type}, got {v!r}")
            else:
                r[key] = v
        except (TypeError, ValueError) as exc:
            raise PluginError(f"{where}: parameter {raw!r} = {v!r} is not a {p.type} "
                              f"({p.doc}): {exc}") from None  # fmt: skip


def _fields(decl: Mapping[str, Any], n: int, where: str) -> dict[str, tuple[tuple[int, ...], str]]:
    return {k: (resolve_shape(f.shape, n, f"{where}.{k}"), getattr(f, "dtype", "float64"))
            for k, f in decl.items()}  # fmt: skip


def _record(
    fields: dict[str, tuple[tuple[int, ...], str]], inits: Mapping[str, float]
) -> np.ndarray:
    rec = new_record(record_dtype(fields))
    for k, v in inits.items():
        rec[0][k] = v
    return rec


def _check_signature(fn: Any, where: str) -> None:
    """A hook takes (clock, inp, state, params, out): five positional parameters."""
    py = getattr(fn, "py_func", fn)
    try:
        sig = inspect.signature(py).replace(return_annotation=inspect.Signature.empty)
    except (TypeError, ValueError):
        return  # a builtin or C callable: its call will say
    try:
        sig.bind(*range(5))
    except TypeError:
        raise PluginError(
            f"{where}{sig} does not take the hook's five arguments (clock, inp, state, params, out)"
        ) from None


def _block_part(role: str, block: Block, n: int, shapes: dict[str, tuple[int, ...]]) -> Part:
    """A block's records: params (its Param values, then its constants), state, outputs (its
    role's signals, then its own), each field at its declared initial value; then its
    :meth:`~ftcontrol.blocks.Block.setup`."""
    cls = type(block)
    name = f"{role} {block_name(block)!r}"
    check_declarations(cls, name)
    pf = _param_fields(cls.params, n) | _fields(cls.constants, n, f"{name} constants")
    params = _record(pf, {k: f.init for k, f in cls.constants.items()})
    _fill_params(params, cls.params, block.config, name)
    state = _record(
        _fields(cls.state, n, f"{name} state"), {k: f.init for k, f in cls.state.items()}
    )
    writes: dict[str, tuple[str, ...]] = {}
    defined = cls.hooks()
    for hook, spec in ROLE_HOOKS[role].items():
        writes[hook] = spec.writes
    first = defined[0] if defined else next(iter(ROLE_HOOKS[role]))
    for sig_name in cls.outputs:
        hook = cls.writes.get(sig_name, first)
        writes[hook] = (*writes.get(hook, ()), sig_name)
    of: dict[str, tuple[tuple[int, ...], str]] = {}
    inits: dict[str, float] = {}
    for names in writes.values():
        for s in names:
            decl = SIGNALS.get(s) or cls.outputs[s]
            shape = shapes.get(s) or resolve_shape(decl.shape, n, f"{name} outputs.{s}")
            of[s] = (shape, "float64")
            inits[s] = decl.init
    out = _record(of, inits)
    if "diagnosis" in of:
        out[0]["diagnosis"][:, DG_TYPE] = 0.0  # no fault; the steps −1: none
    try:
        block.setup(RecordView(params), RecordView(state))
    except (PluginError, ValueError) as exc:
        if isinstance(exc, PluginError):
            raise
        raise PluginError(f"{name}: setup() raised ValueError: {exc}") from exc
    except Exception as exc:  # the plug-in's own failure, named
        raise PluginError(f"{name}: setup() raised {type(exc).__name__}: {exc}") from exc
    return Part(role, block, params, state, out, writes)


def _source_part(role: str, shapes: dict[str, tuple[int, ...]]) -> Part:
    empty = new_record(record_dtype({}))
    out = _record({s: (shapes[s], "float64") for s in SOURCE_SIGNALS[role]}, {})
    return Part(role, None, empty, empty.copy(), out, {"": SOURCE_SIGNALS[role]})


def build(blocks: Mapping[str, Block], n: int, task_width: int, dt: float,
          period: float, fdi: bool = True) -> Diagram:  # fmt: skip
    """Wire the blocks of a run from their declarations.

    Args:
        blocks: role → block for ``estimator``, ``reference``, ``controller``, ``detector``,
            ``supervisor``.
        n: Joints. task_width: The task table's row length. dt: Physics step [s].
        period: Control period [s]. fdi: The detector runs.

    Raises:
        PluginError: A declaration is wrong, a hook does not take (clock, inp, state, params,
            out), a signal read is written by no block, or two blocks write one signal (both
            named, with the signal).
    """
    shapes = {s: resolve_shape(sig.shape, n, s) for s, sig in SIGNALS.items()}
    shapes["task"] = (task_width,)
    parts: dict[str, Part] = {r: _source_part(r, shapes) for r in SOURCE_SIGNALS}
    for role in PARTS:
        if role in blocks:
            parts[role] = _block_part(role, blocks[role], n, shapes)
    writers: dict[str, str] = {}
    for role, part in parts.items():
        for names in part.writes.values():
            for s in names:
                if s in writers and writers[s] != role:
                    raise PluginError(
                        f"signal {s!r} is written by both {parts[writers[s]].name} and "
                        f"{part.name}; a signal has one writer"
                    )
                writers[s] = role
    calls: list[Call] = []
    for role, hook, needs_fdi in SCHEDULE:
        part = parts.get(role)
        if part is None or part.block is None:
            continue
        cls = type(part.block)
        if hook not in cls.hooks():
            continue
        fn = getattr(cls, hook)
        if not is_native(fn):
            fn = getattr(part.block, hook)  # a Python method, bound
        where = f"{part.name}: {hook}"
        _check_signature(fn, where)
        names = tuple(cls.reads.get(hook, ()))
        dup = sorted({s for s in names if names.count(s) > 1})
        if dup:
            raise PluginError(f"{where} reads {dup} twice")
        fields: dict[str, tuple[tuple[int, ...], str]] = {}
        wires = []
        for s in names:
            if s not in writers:
                valid = sorted(writers)
                raise PluginError(
                    f"{where} reads signal {s!r}, which no block writes; the signals: "
                    f"{', '.join(valid)}"
                )
            src = parts[writers[s]]
            fields[s] = (src.out.dtype.fields[s][0].shape, "float64")
            wires.append((s, writers[s], s))
        inp = _record(fields, {})
        written = part.writes.get(hook, ())
        calls.append(Call(role, hook, fn, inp, tuple(wires), tuple(written), needs_fdi))
    clock = new_record(
        np.dtype([("step", "<i8"), ("tick", "<i8"), ("t", "<f8"), ("period", "<f8"), ("dt", "<f8")])
    )
    clock[0]["period"] = period
    clock[0]["dt"] = dt
    return Diagram(n, parts, calls, writers, clock)


# -- the step, as source ----------------------------------------------------------------------

#: The plant's and the recorder's arrays, the step's first arguments (MuJoCo's first).
ARRAYS = ("sd", "qvel", "act_force", "ctrl", "qpos", "eq_active", "eq_data", "L", "pl", "idx",
          "enc", "noise", "table", "log")  # fmt: skip


def record_names(d: Diagram) -> list[tuple[str, np.ndarray]]:
    """The step's record arguments, after :data:`ARRAYS`: (variable, 1-element array)."""
    out: list[tuple[str, np.ndarray]] = [("clk", d.clock)]
    for role, part in d.parts.items():
        if part.block is not None:
            out += [(f"{role}_p", part.params), (f"{role}_s", part.state)]
        out.append((f"{role}_o", part.out))
    for i, c in enumerate(d.calls):
        out.append((f"in{i}", c.inp))
    return out


def _copy_lines(c: Call, i: int) -> list[str]:
    lines = []
    for field_name, writer, sig in c.wires:
        src, dst = f"{writer}_o.{sig}", f"in{i}.{field_name}"
        if c.inp.dtype.fields[field_name][0].shape == ():
            lines.append(f"{dst} = {src}")
        else:
            lines.append(f"{dst}[:] = {src}")
    return lines


def _own(fn: Any) -> bool:
    """A hook of ftcontrol's own bundled blocks (not a plug-in's)."""
    return getattr(getattr(fn, "py_func", fn), "__module__", "").startswith("ftcontrol.")


def _call_lines(d: Diagram, i: int, native: bool) -> list[str]:
    c = d.calls[i]
    fail = f"L[LP_STATUS_STEP] = k; L[LP_HOOK] = {i}"
    lines = _copy_lines(c, i)
    if native and _own(c.fn):  # ftcontrol's own hooks raise nothing: no try, whose landing
        # pads cost about a third of the step's compile (10 of 31 s for the SCARA's)
        lines += [f"H{i}(clk, in{i}, {c.role}_s, {c.role}_p, {c.role}_o)"]
    elif native:  # a value returned is refused too: the hook's outputs are in out
        args = f"clk, in{i}, {c.role}_s, {c.role}_p, {c.role}_o"
        lines += ["try:", f"    _r{i} = H{i}({args})", "except Exception:",
                  f"    L[LP_STATUS] = STATUS_EXCEPTION; {fail}", "    return",
                  f"if _r{i} is not None:", f"    L[LP_STATUS] = STATUS_RETURNED; {fail}",
                  "    return"]  # fmt: skip
    else:  # H<i>: the hook on views (Python) or its trampoline on 1-element arrays (Numba);
        # a plug-in's exit() is its failure too
        lines += ["try:", f"    _r = H{i}(*A{i})", "except (Exception, SystemExit) as exc:",
                  f"    ERR[0] = exc; L[LP_STATUS] = STATUS_EXCEPTION; {fail}", "    return",
                  "if _r is not None:",
                  f"    ERR[0] = RETURNED; L[LP_STATUS] = STATUS_EXCEPTION; {fail}",
                  "    return"]  # fmt: skip
    if is_native(c.fn):  # a Numba hook writes the clock it is handed: the next one gets it right
        lines.append("clk.step = k; clk.tick = tick; clk.t = k * dt; clk.period = tc; clk.dt = dt")
    lines += [f"if {c.role}_o._status != 0:",
              f"    L[LP_STATUS] = STATUS_CONTRACT; L[LP_DETAIL] = {c.role}_o._status; {fail}",
              "    return"]  # fmt: skip
    for f_i, name in enumerate(c.checked):
        shape = d.parts[c.role].out.dtype.fields[name][0].shape
        test = (
            f"not math.isfinite({c.role}_o.{name})"
            if shape == ()
            else f"not finite({c.role}_o.{name}[:])"
        )
        lines += [f"if {test}:",
                  f"    L[LP_STATUS] = STATUS_NONFINITE; L[LP_DETAIL] = {f_i}; {fail}",
                  "    return"]  # fmt: skip
    if "diagnosis" in c.checked:
        lines += [f"if not valid_codes({c.role}_o.diagnosis[:]):",
                  f"    L[LP_STATUS] = STATUS_CODE; {fail}", "    return"]  # fmt: skip
    return lines


def step_source(d: Diagram, native: bool) -> str:
    """The closed loop's physics step over the diagram, as the source of ``step(...)``:
    :data:`ARRAYS`, then the records (:func:`record_names`). Its globals: the hooks ``H<i>``
    (``Diagram.calls[i].fn``) and :func:`step_globals`'s names."""
    recs = [name for name, _ in record_names(d)] if native else []
    by_stage: dict[tuple[str, str], int] = {(c.role, c.hook): i for i, c in enumerate(d.calls)}
    body = [
        "if L[LP_STATUS] != 0:",
        "    return",
        "k = L[LP_STEP]",
        "dt = clk.dt",
        "log_drive_output(k, act_force, pl, idx, log)",
        "brake(k, supervisor_o.brake[:], pl, idx, qpos, eq_active, eq_data)",
        "if k % L[LP_DECIM] == 0:",
    ]
    tick = [
        "tick = k // L[LP_DECIM]",
        "clk.step = k",
        "clk.tick = tick",
        "clk.t = k * dt",
        "tc = clk.period",
        "task_o.task[:] = table[k]",
        "read_encoders(sd, qvel, idx[IX_ADR], noise[k], enc, encoders_o.y[:], encoders_o.w[:])",
    ]
    fdi_open = False
    for role, hook, needs_fdi in SCHEDULE:
        i = by_stage.get((role, hook))
        lines: list[str] = []
        if i is not None:
            lines = _call_lines(d, i, native)
        elif (role, hook) == ("supervisor", "allocate"):
            lines = ["supervisor_o.tau_sent[:] = controller_o.tau"]
        if not lines:
            continue
        if needs_fdi and not fdi_open:
            tick.append("if L[LP_FDI] == 1:")
            fdi_open = True
        elif not needs_fdi and fdi_open:
            fdi_open = False
        pad = "    " if needs_fdi else ""
        tick += [pad + ln for ln in lines]
    tick.append("actuate(supervisor_o.tau_sent[:], pl, idx, ctrl)")
    body += ["    " + ln for ln in tick]
    body += [
        "log_row(k, dt, sd, qvel, pl, idx, estimator_o.q[:], estimator_o.v[:],",
        "        supervisor_o.tau_sent[:], controller_o.masses[:], detector_o.residual[:],",
        "        reference_o.q_ref[:], reference_o.reachable, float(reference_s.i[RI_MODE]),",
        "        detector_o.diagnosis[:], supervisor_o.mode[:], log)",
        "L[LP_STEP] = k + 1",
    ]
    head = f"def step({', '.join([*ARRAYS, *recs])}):"
    src = "\n".join([head, *("    " + ln for ln in body), ""])
    return src if native else _unrecord(d, src)


_FIELD = re.compile(r"\b(clk|in\d+|[a-z]+_[pso])\.(\w+)(\[:\])?")


def _unrecord(d: Diagram, src: str) -> str:
    """The Python step's source: each record field ``var.f`` as a view bound once (``var__f``;
    a scalar as ``var__f[0]``), since a numpy record's attribute costs about 4 µs."""
    recs = dict(record_names(d))

    def sub(m: re.Match) -> str:
        var, name = m.group(1), m.group(2)
        scalar = recs[var].dtype.fields[name][0].shape == ()
        # "[:]" kept: ``x[:] = y`` is a copy into the record, ``x = y`` would rebind a local
        return f"{var}__{name}[0]" if scalar else f"{var}__{name}{m.group(3) or ''}"

    return _FIELD.sub(sub, src)


def _views(d: Diagram) -> dict[str, np.ndarray]:
    """Every record field as a view of its buffer, named as :func:`_unrecord` writes them."""
    out = {}
    for var, a in record_names(d):
        for name in a.dtype.names:
            out[f"{var}__{name}"] = a[name] if a.dtype.fields[name][0].shape == () else a[name][0]
    return out


def step_globals() -> dict[str, Any]:
    """The names the step's source uses besides its hooks (each importable by that name from
    :mod:`ftcontrol.blocks.diagram`)."""
    return dict(_HELPERS)


N_FAULTS = len(FAULT_NAMES)


@njit(cache=True)
def finite(a):
    """Every entry of an array is finite."""
    for x in a.ravel():
        if not math.isfinite(x):
            return False
    return True


@njit(cache=True)
def valid_codes(diag):
    """A diagnosis table's codes are fault codes, its steps whole numbers ≥ −1."""
    for j in range(diag.shape[0]):
        c = diag[j, DG_TYPE]
        if not (c >= 0 and c < N_FAULTS and c == math.floor(c)):
            return False
        for col in range(2):
            s = diag[j, col]
            if s < -1.0 or s != math.floor(s):
                return False
    return True


#: The step's helpers, by the name its source uses (a generated module imports them from here).
_HELPERS = {
    "math": math, "LP_STEP": LP_STEP, "LP_DECIM": LP_DECIM, "LP_FDI": LP_FDI,
    "LP_STATUS": LP_STATUS, "LP_STATUS_STEP": LP_STATUS_STEP, "LP_HOOK": LP_HOOK,
    "LP_DETAIL": LP_DETAIL, "STATUS_NONFINITE": STATUS_NONFINITE, "STATUS_CODE": STATUS_CODE,
    "STATUS_CONTRACT": STATUS_CONTRACT, "STATUS_EXCEPTION": STATUS_EXCEPTION,
    "STATUS_RETURNED": STATUS_RETURNED,
    "log_drive_output": log_drive_output, "log_row": log_row, "IX_ADR": IX_ADR,
    "actuate": actuate, "brake": brake, "RI_MODE": RI_MODE, "read_encoders": read_encoders,
    "finite": finite, "valid_codes": valid_codes,
}  # fmt: skip
STEP_NAMES = tuple(_HELPERS)


#: Why a failed step stopped, by status (the field or code filled in by :func:`failure`).
CONTRACT_TEXT = {
    STATUS_BAD_JOINT: "named a joint that does not exist (diagnose/refine/withdraw/detect)",
    STATUS_BAD_CODE: f"diagnosed a fault code outside 1…{N_FAULTS - 1} (FAULT_NAMES; "
    "withdraw() clears a diagnosis)",
}


def failure_text(d: Diagram, L: np.ndarray, error: BaseException | None) -> str:
    """What a failed step did, naming the block, the hook and the output (empty: none)."""
    status = int(L[LP_STATUS])
    if status == STATUS_OK:
        return ""
    i = int(L[LP_HOOK])
    c = d.calls[i]
    who = d.call_name(i)
    if status == STATUS_NONFINITE:
        return f"{who} wrote a non-finite out.{c.checked[int(L[LP_DETAIL])]}"
    if status == STATUS_CODE:
        return f"{who} wrote a fault code outside 0…{N_FAULTS - 1} (or a step not a whole number)"
    if status == STATUS_CONTRACT:
        return f"{who} {CONTRACT_TEXT.get(int(L[LP_DETAIL]), 'misused a contract function')}"
    if error is RETURNED or status == STATUS_RETURNED:
        return f"{who}() returned a value: a hook writes its outputs into out and returns None"
    if error is not None:
        return f"{who}() raised {type(error).__name__}: {error}"
    return f"{who}() raised an exception in the native loop{_replay(d, i)}"


def _replay(d: Diagram, i: int) -> str:
    """The message of a Numba hook's exception, by calling it again from Python on the inputs it
    failed on (the native callback cannot carry it out)."""
    c = d.calls[i]
    part = d.parts[c.role]
    try:
        c.fn(d.clock[0], c.inp[0], part.state.copy()[0], part.params[0], part.out.copy()[0])
    except Exception as exc:
        return f" ({type(exc).__name__}: {exc}, on replay from Python)"
    return " (it did not raise again on replay from Python)"


class _Returned(Exception):
    pass


#: A Python hook returned a value (kept in ERR by the Python step).
RETURNED = _Returned()


def python_step(d: Diagram) -> tuple[Any, list]:
    """The step compiled as plain Python (a Python hook in the diagram), and its error slot.
    It takes :data:`ARRAYS` only: the records' fields are bound in its scope as views."""
    src = step_source(d, native=False)
    err: list = [None]
    scope: dict[str, Any] = step_globals() | {"ERR": err, "RETURNED": RETURNED} | _views(d)
    for i, c in enumerate(d.calls):
        part = d.parts[c.role]
        recs = (d.clock, c.inp, part.state, part.params, part.out)
        if is_native(c.fn):  # on 1-element arrays: a record argument costs ~10 µs to type
            scope[f"H{i}"], scope[f"A{i}"] = trampoline(c.fn), recs
        else:
            views = (RecordView(d.clock, writable=False), RecordView(c.inp, writable=False),
                     RecordView(part.state), RecordView(part.params, writable=False),
                     RecordView(part.out))  # fmt: skip
            scope[f"H{i}"], scope[f"A{i}"] = c.fn, views
    exec(compile(src, "<ftcontrol diagram step>", "exec"), scope)
    return scope["step"], err


_TRAMPOLINES: dict[Any, Any] = {}


def trampoline(fn: Any) -> Any:
    """A Numba hook called on 1-element structured arrays (what Python hands it cheaply)."""
    if fn not in _TRAMPOLINES:

        def call(c, i, s, p, o):
            return fn(c[0], i[0], s[0], p[0], o[0])  # a value returned is refused

        _TRAMPOLINES[fn] = njit(call)
    return _TRAMPOLINES[fn]


class RecordView:
    """A Python hook's view of a record: each field an attribute, an array field a view of the
    record's buffer (read-only when the record is), a scalar field a number; a read-only view
    refuses every write (``ValueError``), a writable one writes through.

    A view passed to a Numba function (a contract function such as :func:`diagnose`, a bundled
    hook) is taken as its record, by reference: Numba reads ``_numba_type_`` and the buffer
    ``data`` (a name no field may take, :data:`ftcontrol.blocks.protocol.RESERVED_FIELDS`)."""

    __slots__ = ("_fields", "_rec", "_scalars", "_writable")

    def __init__(self, rec: np.ndarray, writable: bool = True) -> None:
        fields, scalars = {}, {}
        for name in rec.dtype.names:
            if name.startswith("_"):
                continue
            if rec.dtype.fields[name][0].shape == ():
                scalars[name] = rec[name]
            else:
                v = rec[name][0]
                if not writable:
                    v = v.view()
                    v.flags.writeable = False
                fields[name] = v
        object.__setattr__(self, "_fields", fields)
        object.__setattr__(self, "_scalars", scalars)
        object.__setattr__(self, "_writable", writable)
        object.__setattr__(self, "_rec", rec)

    @property
    def _numba_type_(self) -> Any:
        return numba.from_dtype(self._rec.dtype)

    @property
    def data(self) -> Any:
        """The record's buffer, for Numba (``data`` is no field's name: check_declarations)."""
        return self._rec.data

    def __getattr__(self, name: str) -> Any:
        f = object.__getattribute__(self, "_fields")
        if name in f:
            return f[name]
        sc = object.__getattribute__(self, "_scalars")
        if name in sc:
            return sc[name][0].item()
        raise AttributeError(f"no field {name!r}; the fields: {', '.join([*f, *sc]) or '(none)'}")

    def __setattr__(self, name: str, value: Any) -> None:
        if not self._writable:
            raise ValueError(f"{name!r} is read-only here (an input or a parameter)")
        if name in self._fields:
            self._fields[name][...] = value
        elif name in self._scalars:
            self._scalars[name][0] = value
        else:
            raise AttributeError(
                f"no field {name!r}; the fields: {', '.join([*self._fields, *self._scalars])}"
            )

    __getitem__ = __getattr__  # state["W"] as state.W
    __setitem__ = __setattr__

    def __repr__(self) -> str:
        items = {**self._fields, **{k: v[0] for k, v in self._scalars.items()}}
        return f"RecordView({', '.join(f'{k}={v!r}' for k, v in items.items())})"


@dataclass
class PythonCallback:
    """The diagram stepped from a Python callback (a block written in Python); an exception in
    a hook is kept (``error``) and the loop stops (the run reports it afterwards)."""

    step: Any
    args: tuple
    err: list

    @property
    def error(self) -> BaseException | None:
        return self.err[0]

    def __call__(self, _m: Any, _d: Any) -> None:
        self.step(*self.args)
