"""Write a :class:`~ftcontrol.result.SimResult` as one table, one row per physics step:
Parquet (:func:`write_timeseries_parquet`, the run's default) or CSV (on request).

Parquet: plain column names (``q.joint1``: the field, a dot, the joint's name), float64
exact, flags as booleans; every field carries its unit and a description in its metadata
(``unit``, ``description``), the file the scenario, arm, time step and the residual's unit
(:func:`read_timeseries_parquet` returns the columns and units).

The ``residual.*`` columns are in the unit the run's detector declares
(:attr:`SimResult.residual_unit <ftcontrol.result.SimResult>`, "N·m" for the bundled one).
A run without rows (a block failed in its first step) gives the header and no rows.

CSV: the first line is the header (no comment character, so spreadsheets and
``pandas.read_csv`` read it as column names); every name carries its unit in brackets, e.g.
``q.joint1 [rad]``. Floats are written with ``%.10g`` by default (``digits``; 17 round-trips a
float64 exactly); ``saturated.*`` columns are 0/1 integers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftcontrol.result import SimResult, check_result

__all__ = [
    "read_timeseries_csv",
    "read_timeseries_parquet",
    "timeseries_columns",
    "timeseries_fields",
    "write_timeseries_csv",
    "write_timeseries_parquet",
]

#: The per-joint series after t, in column order (each a field of SimResult and a
#: :data:`FIELD_DOCS` key).
_JOINT_SERIES = ("q", "qd", "q_meas", "qd_est", "q_des", "qd_des", "qdd_des")

#: Each column prefix's unit and description: the one source of both tables' units (the CSV
#: header writes them in ASCII, :func:`_ascii`).
FIELD_DOCS: dict[str, tuple[str, str]] = {
    "t": ("s", "time at the start of the physics step"),
    "q": ("rad", "joint angle: the plant's truth (MuJoCo's qpos)"),
    "qd": ("rad/s", "joint speed: the plant's truth (MuJoCo's qvel)"),
    "q_meas": ("rad", "encoder reading, what the controller sees"),
    "qd_est": ("rad/s", "the controller's speed estimate (difference quotient, filtered)"),
    "q_des": ("rad", "planned joint trajectory"),
    "qd_des": ("rad/s", "planned joint speed"),
    "qdd_des": ("rad/s²", "planned joint acceleration"),
    "x": ("m", "tool point position, world frame (the end_effector site)"),
    "x_des": ("m", "the tool path the task follows, world frame"),
    "tau_cmd": ("N·m", "joint torque commanded, after the supervisor's allocation"),
    "tau_applied": ("N·m", "joint torque the drive applied (its lag, limit and faults)"),
    "saturated": ("", "the drive at its peak torque or its bus voltage"),
    "phi_hat": ("kg", "the controller's estimate of the link mass"),
    "q_ref": ("rad", "the reference the controller tracks (replanned after a fault)"),
    # the unit of a run is its detector's (SimResult.residual_unit): this is the bundled one's
    "residual": ("N·m", "the fault detector's residual, less its baseline"),
    "reachable": ("", "the path's target is reachable with the locked joints"),
}

_REACHABLE = "reachable"
_INT_FMT = "%d"


def _is_flag(name: str) -> bool:
    """Columns written as 0/1 and read back as bool."""
    return name.startswith("saturated.") or name == _REACHABLE


def _check_name(name: str) -> str:
    """A joint or parameter name usable inside a CSV header cell, or ValueError."""
    if any(c in name for c in ',"\n\r'):
        raise ValueError(f"name {name!r} contains a character that breaks the CSV header")
    return name


def _unit(result: SimResult, key: str) -> str:
    """The unit of a :data:`FIELD_DOCS` key in ``result``: the residual's is its detector's.

    Raises:
        ValueError: The residual's unit contains a character that breaks the CSV header.
    """
    if key == "residual":
        unit = str(result.residual_unit)
        if any(c in unit for c in ',"[]\n\r'):
            raise ValueError(f"residual unit {unit!r} contains a character that breaks the CSV "
                             "header (a comma, quote, bracket or newline)")  # fmt: skip
        return unit
    return FIELD_DOCS[key][0]


def _ascii(unit: str) -> str:
    """A unit as the CSV header writes it: ``rad/s2``, ``N m``."""
    return unit.replace("²", "2").replace("·", " ")


def _series(result: SimResult) -> list[tuple[str, str, str, np.ndarray]]:
    """Every column in order, as (name, :data:`FIELD_DOCS` key, the joint's, axis' or
    parameter's name or "", (T,) values), shapes and names checked."""
    n_rows = len(result.t)
    joints = [_check_name(j) for j in result.joint_names]
    params = [_check_name(p) for p in result.param_names]
    out: list[tuple[str, str, str, np.ndarray]] = []
    seen: set[str] = set()

    def add(name: str, key: str, which: str, values: np.ndarray) -> None:
        if name in seen:
            raise ValueError(f"duplicate CSV column {name!r}")
        seen.add(name)
        out.append((name, key, which, values))

    def block(field: str, width: int) -> np.ndarray:
        arr = np.asarray(getattr(result, field))
        if arr.shape != (n_rows, width):
            raise ValueError(f"{field} has shape {arr.shape}, expected {(n_rows, width)}")
        return arr

    def per_joint(field: str, dtype: type = float) -> None:
        arr = block(field, len(joints)).astype(dtype)
        for i, j in enumerate(joints):
            add(f"{field}.{j}", field, j, arr[:, i])

    add("t", "t", "", np.asarray(result.t, dtype=float))
    for field in _JOINT_SERIES:
        per_joint(field)
    dims = np.asarray(result.x).shape[1] if np.ndim(result.x) == 2 else 2
    if dims not in (2, 3):
        raise ValueError(f"x has {dims} coordinates, expected 2 (planar) or 3 (spatial)")
    x, x_des = block("x", dims), block("x_des", dims)
    for i, a in enumerate("xyz"[:dims]):
        add(f"x.{a}", "x", a, x[:, i])
    for i, a in enumerate("xyz"[:dims]):
        add(f"x_des.{a}", "x_des", a, x_des[:, i])
    per_joint("tau_cmd")
    per_joint("tau_applied")
    per_joint("saturated", bool)
    phi_hat = block("phi_hat", len(params))
    for i, p in enumerate(params):
        add(f"phi_hat.{p}", "phi_hat", p, phi_hat[:, i])
    per_joint("q_ref")
    per_joint("residual")
    reachable = np.asarray(result.reachable)
    if reachable.shape != (n_rows,):
        raise ValueError(f"reachable has shape {reachable.shape}, expected {(n_rows,)}")
    add(_REACHABLE, "reachable", "", reachable.astype(bool))
    return out


def timeseries_columns(result: SimResult) -> dict[str, np.ndarray]:
    """The columns of the CSV table, in order: header name (with unit) → (T,) array.

    Columns (``<field>.<joint>``, ``<field>.<axis>``, ``<field>.<parameter>``: the field of
    :class:`~ftcontrol.result.SimResult`, then the model's joint name, the axis or the
    parameter's name): ``t [s]``; per joint ``q.<j> [rad]``, ``qd.<j> [rad/s]``,
    ``q_meas.<j> [rad]``, ``qd_est.<j> [rad/s]``, ``q_des.<j> [rad]``, ``qd_des.<j> [rad/s]``,
    ``qdd_des.<j> [rad/s2]``; ``x.x [m]``, ``x.y [m]`` (and ``x.z``), ``x_des.x [m]``,
    ``x_des.y [m]``; per joint ``tau_cmd.<j> [N m]``, ``tau_applied.<j> [N m]``,
    ``saturated.<j>`` (bool); per parameter ``phi_hat.<p> [kg]``; per joint ``q_ref.<j> [rad]``
    (the reference tracked) and ``residual.<j> [<unit>]`` (the fault detector's, in its
    ``residual_unit``: ``[N m]`` for the bundled one); ``reachable`` (bool).

    Raises:
        ValueError: A series does not have len(t) rows or the expected width, a name contains
            a comma, quote or newline, or two columns would get the same name.
    """
    out = {}
    for name, key, _, values in _series(result):
        unit = _unit(result, key)
        out[f"{name} [{_ascii(unit)}]" if unit else name] = values
    return out


def timeseries_fields(result: SimResult) -> list[tuple[str, str, str, np.ndarray]]:
    """The table's columns as (name, unit, description, (T,) values), in order: the names of
    :func:`timeseries_columns` without their bracketed units; the unit and description from
    :data:`FIELD_DOCS` (a joint's, an axis' or a parameter's name added to it; the residual's
    unit the result's ``residual_unit``)."""
    out = []
    for name, key, which, values in _series(result):
        unit, doc = _unit(result, key), FIELD_DOCS[key][1]
        if key in ("x", "x_des"):
            doc = f"{doc}, {which}"
        elif which:
            doc = f"{doc}: {which}"
        out.append((name, unit, doc, values))
    return out


def write_timeseries_parquet(result: SimResult, path: Path) -> Path:
    """Write the time series of ``result`` to ``path`` as Parquet: float64 columns (flags as
    booleans), each field's ``unit`` and ``description`` in its metadata, and the run's
    ``scenario``, ``arm``, ``timestep_s`` and ``residual_unit`` in the file's. Parent
    directories are created.

    Returns:
        ``path``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    check_result(result, "write_timeseries_parquet")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields, arrays = [], []
    for name, unit, doc, values in timeseries_fields(result):
        flag = _is_flag(name)
        arr = pa.array(np.asarray(values, dtype=bool if flag else float))
        meta = {"unit": unit, "description": doc}
        fields.append(pa.field(name, arr.type, metadata=meta))
        arrays.append(arr)
    meta = {
        "scenario": str(result.scenario.get("name", "")),
        "arm": result.arm_name,
        "timestep_s": repr(float(result.dt)),
        "residual_unit": str(result.residual_unit),
    }
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
    pq.write_table(table, path, compression="zstd")
    return path


def read_timeseries_parquet(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read a file written by :func:`write_timeseries_parquet`.

    Returns:
        (columns: name → (T,) array, float64 or bool; units: name → unit).
    """
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:  # pyarrow's errors name no file
        raise ValueError(f"{path}: not a readable Parquet file ({exc})") from exc
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
    return cols, units


def write_timeseries_csv(result: SimResult, path: Path, digits: int = 10) -> Path:
    """Write the time series of ``result`` to ``path`` as CSV (columns: :func:`timeseries_columns`).

    Units: time [s], angles [rad], speeds [rad/s], accelerations [rad/s²], positions [m],
    torques [N·m], masses [kg], residuals [the detector's ``residual_unit``]; ``saturated.*``
    is 0/1. Floats with ``digits`` significant
    digits (17: every float64 exactly). Parent directories are created.

    Returns:
        ``path``.
    """
    check_result(result, "write_timeseries_csv")
    if not 1 <= digits <= 17:
        raise ValueError(f"digits = {digits}: give 1 to 17 significant digits")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = timeseries_columns(result)
    names = list(cols)
    fmt = [_INT_FMT if _is_flag(name) else f"%.{digits}g" for name in names]
    table = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
    np.savetxt(path, table, fmt=fmt, delimiter=",", header=",".join(names), comments="")
    return path


def read_timeseries_csv(path: Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_timeseries_csv`: column name (with unit) → (T,) array.

    Values are float64 (units as in the header), except ``saturated.*`` and ``reachable``,
    which come back as bool.
    """
    with Path(path).open(encoding="utf-8") as fh:
        lines = fh.read().splitlines()
    if not lines:
        raise ValueError(f"{path}: empty file, no header")
    names = lines[0].split(",")
    rows = [line for line in lines[1:] if line.strip()]
    if rows:
        table = np.loadtxt(rows, delimiter=",", dtype=float, ndmin=2)
    else:
        table = np.zeros((0, len(names)))
    if table.shape[1] != len(names):
        raise ValueError(f"{path}: {table.shape[1]} columns of data, {len(names)} names")
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(names):
        col = table[:, i].copy()
        out[name] = col.astype(bool) if _is_flag(name) else col
    return out
