"""ftcontrol: a MuJoCo testbed for fault-tolerant adaptive control of redundant manipulators.

Public API (see README.md):

* :func:`load_arm`, :func:`available_models` — bundled models by name, or any MJCF by path;
* :class:`AnalyticDynamics` — the paper's hand-derived M, Vm, G, F and regressor Y;
* :class:`SerialDynamics` — M, C, G and both regressors of any serial chain, compiled;
* :class:`PinocchioDynamics` — the same from Pinocchio, for any serial arm;
* :class:`MujocoDynamics` — MuJoCo's M, bias and inverse dynamics at a state;
* :func:`equip` — drives, encoders, locks and a tool site added to a plain arm;
* :func:`verify` — every cross-check, as data.
"""

# ruff: noqa: E402  (Numba's cache is set before any module that compiles is imported)
from ftcontrol._cache import configure_numba_cache

configure_numba_cache()  # before any module compiles (see ftcontrol/_cache.py)

from ftcontrol._records import name_records_by_layout

name_records_by_layout()  # before any module compiles (see ftcontrol/_records.py)

from ftcontrol.arm import (
    Arm,
    available_models,
    engage_lock,
    load_arm,
    models_dir,
    release_lock,
)
from ftcontrol.dynamics import (
    AnalyticDynamics,
    MujocoDynamics,
    PinocchioDynamics,
    SerialChain,
    SerialDynamics,
    build_pinocchio_model,
    serial_chain,
)
from ftcontrol.equip import equip
from ftcontrol.errors import (
    ConfigError,
    FtcontrolError,
    InputError,
    ModelCompileError,
    ModelStructureError,
    NotPlanarChainError,
    OutputError,
    ReferenceModelError,
    ShapeError,
    SimulationDiverged,
    UnknownModelError,
)
from ftcontrol.params import PlanarChainParams, planar_chain_params
from ftcontrol.result import SimResult
from ftcontrol.verify import CheckResult, VerifyReport, verify, verify_arm

try:  # one source of truth: pyproject.toml's version, as installed
    from importlib.metadata import version as _dist_version

    __version__ = _dist_version("ftcontrol")
except Exception:  # a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "AnalyticDynamics",
    "Arm",
    "CheckResult",
    "ConfigError",
    "FtcontrolError",
    "InputError",
    "ModelCompileError",
    "ModelStructureError",
    "MujocoDynamics",
    "NotPlanarChainError",
    "OutputError",
    "PinocchioDynamics",
    "PlanarChainParams",
    "ReferenceModelError",
    "SerialChain",
    "SerialDynamics",
    "ShapeError",
    "SimResult",
    "SimulationDiverged",
    "UnknownModelError",
    "VerifyReport",
    "__version__",
    "available_models",
    "build_pinocchio_model",
    "engage_lock",
    "equip",
    "load_arm",
    "models_dir",
    "planar_chain_params",
    "release_lock",
    "serial_chain",
    "verify",
    "verify_arm",
]
