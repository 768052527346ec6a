"""Write a :class:`~ftcontrol.result.SimResult` as one table, one row per physics step:
Parquet (:func:`write_timeseries_parquet`, the run's default) or CSV (on request).

Parquet: plain column names (``q_joint1``), float64 exact, flags as booleans; every field
carries its unit and a description in its metadata (``unit``, ``description``), the file the
scenario, arm and time step (:func:`read_timeseries_parquet` returns them).

CSV: the first line is the header (no comment character, so spreadsheets and
``pandas.read_csv`` read it as column names); every name carries its unit in brackets, e.g.
``q_joint1 [rad]``. Floats are written with ``%.10g`` by default (``digits``; 17 round-trips a
float64 exactly); ``saturated_*`` columns are 0/1 integers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftcontrol.result import SimResult

__all__ = [
    "read_timeseries_csv",
    "read_timeseries_parquet",
    "timeseries_columns",
    "timeseries_fields",
    "write_timeseries_csv",
    "write_timeseries_parquet",
]

#: Per-joint series: (field of SimResult, column prefix, unit).
_JOINT_SERIES = (
    ("q", "q", "rad"),
    ("qd", "qd", "rad/s"),
    ("q_meas", "q_meas", "rad"),
    ("qd_est", "qd_est", "rad/s"),
    ("q_des", "q_des", "rad"),
    ("qd_des", "qd_des", "rad/s"),
    ("qdd_des", "qdd_des", "rad/s2"),
)

#: Each column prefix's unit as the Parquet metadata states it, and its description.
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
    "residual": ("N·m", "the fault detector's residual, less its baseline"),
    "reachable": ("", "the path's target is reachable with the locked joints"),
}

_SATURATED_PREFIX = "saturated_"
_REACHABLE = "reachable"
_INT_FMT = "%d"


def _is_flag(name: str) -> bool:
    """Columns written as 0/1 and read back as bool."""
    return name.startswith(_SATURATED_PREFIX) or name == _REACHABLE


def _check_name(name: str) -> str:
    """A joint or parameter name usable inside a CSV header cell, or ValueError."""
    if any(c in name for c in ',"\n\r'):
        raise ValueError(f"name {name!r} contains a character that breaks the CSV header")
    return name


def timeseries_columns(result: SimResult) -> dict[str, np.ndarray]:
    """The columns of the CSV table, in order: header name (with unit) → (T,) array.

    Columns: ``t [s]``; per joint ``q_<j> [rad]``, ``qd_<j> [rad/s]``, ``q_meas_<j> [rad]``,
    ``qd_est_<j> [rad/s]``, ``q_des_<j> [rad]``, ``qd_des_<j> [rad/s]``,
    ``qdd_des_<j> [rad/s2]``; ``x [m]``, ``y [m]``, ``x_des [m]``, ``y_des [m]``; per joint
    ``tau_cmd_<j> [N m]``, ``tau_applied_<j> [N m]``, ``saturated_<j>`` (bool); per parameter
    ``phi_hat_<p> [kg]``; per joint ``q_ref_<j> [rad]`` (the reference tracked) and
    ``residual_<j> [N m]`` (the fault detector's); ``reachable`` (bool).

    Raises:
        ValueError: A series does not have len(t) rows or the expected width, a name contains
            a comma, quote or newline, or two columns would get the same name.
    """
    n_rows = len(result.t)
    joints = [_check_name(j) for j in result.joint_names]
    params = [_check_name(p) for p in result.param_names]
    cols: dict[str, np.ndarray] = {}

    def add(name: str, values: np.ndarray) -> None:
        if name in cols:
            raise ValueError(f"duplicate CSV column {name!r}")
        cols[name] = values

    def block(field: str, width: int) -> np.ndarray:
        arr = np.asarray(getattr(result, field))
        if arr.shape != (n_rows, width):
            raise ValueError(f"{field} has shape {arr.shape}, expected {(n_rows, width)}")
        return arr

    add("t [s]", np.asarray(result.t, dtype=float))
    for field, prefix, unit in _JOINT_SERIES:
        arr = block(field, len(joints))
        for i, j in enumerate(joints):
            add(f"{prefix}_{j} [{unit}]", arr[:, i])
    dims = np.asarray(result.x).shape[1] if np.ndim(result.x) == 2 else 2
    if dims not in (2, 3):
        raise ValueError(f"x has {dims} coordinates, expected 2 (planar) or 3 (spatial)")
    x, x_des = block("x", dims), block("x_des", dims)
    axes = "xyz"[:dims]
    for i, a in enumerate(axes):
        add(f"{a} [m]", x[:, i])
    for i, a in enumerate(axes):
        add(f"{a}_des [m]", x_des[:, i])
    tau_cmd, tau_applied = block("tau_cmd", len(joints)), block("tau_applied", len(joints))
    saturated = block("saturated", len(joints)).astype(bool)
    for i, j in enumerate(joints):
        add(f"tau_cmd_{j} [N m]", tau_cmd[:, i])
    for i, j in enumerate(joints):
        add(f"tau_applied_{j} [N m]", tau_applied[:, i])
    for i, j in enumerate(joints):
        add(f"{_SATURATED_PREFIX}{j}", saturated[:, i])
    phi_hat = block("phi_hat", len(params))
    for i, p in enumerate(params):
        add(f"phi_hat_{p} [kg]", phi_hat[:, i])
    for field, prefix, unit in (("q_ref", "q_ref", "rad"), ("residual", "residual", "N m")):
        arr = block(field, len(joints))
        for i, j in enumerate(joints):
            add(f"{prefix}_{j} [{unit}]", arr[:, i])
    reachable = np.asarray(result.reachable)
    if reachable.shape != (n_rows,):
        raise ValueError(f"reachable has shape {reachable.shape}, expected {(n_rows,)}")
    add(_REACHABLE, reachable.astype(bool))
    return cols


def timeseries_fields(result: SimResult) -> list[tuple[str, str, str, np.ndarray]]:
    """The table's columns as (name, unit, description, (T,) values), in order: the names of
    :func:`timeseries_columns` without their bracketed units; the unit and description from
    :data:`FIELD_DOCS` (a joint's, an axis' or a parameter's name added to it)."""
    out = []
    for header, values in timeseries_columns(result).items():
        name = header.split(" [")[0]
        prefix = _prefix(name, result)
        unit, doc = FIELD_DOCS[prefix]
        which = name[len(prefix) + 1 :] if name != prefix else ""
        if prefix in ("x", "x_des"):
            which = name.split("_")[0]
            doc = f"{doc}, {which}"
        elif which:
            doc = f"{doc}: {which}"
        out.append((name, unit, doc, values))
    return out


def _prefix(name: str, result: SimResult) -> str:
    """The :data:`FIELD_DOCS` key of a column name."""
    if name in ("t", "reachable"):
        return name
    if name in ("x", "y", "z"):
        return "x"
    if name in ("x_des", "y_des", "z_des"):
        return "x_des"
    for key in sorted(FIELD_DOCS, key=len, reverse=True):  # q_meas before q
        for what in (*result.joint_names, *result.param_names):
            if name == f"{key}_{what}":
                return key
    raise ValueError(f"column {name!r} has no documented prefix")


def write_timeseries_parquet(result: SimResult, path: Path) -> Path:
    """Write the time series of ``result`` to ``path`` as Parquet: float64 columns (flags as
    booleans), each field's ``unit`` and ``description`` in its metadata, and the run's
    ``scenario``, ``arm`` and ``timestep_s`` in the file's. Parent directories are created.

    Returns:
        ``path``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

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
    torques [N·m], masses [kg]; ``saturated_*`` is 0/1. Floats with ``digits`` significant
    digits (17: every float64 exactly). Parent directories are created.

    Returns:
        ``path``.
    """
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

    Values are float64 (units as in the header), except ``saturated_*`` and ``reachable``,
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
