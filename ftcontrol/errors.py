"""Exceptions raised by ftcontrol.

Every error names the offending key or value and, where there is a closed set, the valid
options, so that a user can fix the input without reading the source.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


class FtcontrolError(Exception):
    """Base class of every error ftcontrol raises on purpose."""


class UnknownModelError(FtcontrolError):
    """A model name that is neither a bundled model nor an existing file."""

    def __init__(self, name: str, available: Iterable[str], plain: Iterable[str] = ()) -> None:
        self.name = name
        self.available = sorted(available)
        plain = sorted(plain)
        super().__init__(
            f"unknown model {name!r}: not a bundled model and not an existing file. "
            f"Bundled models: {', '.join(self.available)}"
            + (f"; plain arm files (with an [equip] table): {', '.join(plain)}." if plain else ".")
        )


class ModelCompileError(FtcontrolError):
    """MuJoCo could not compile an MJCF file; carries MuJoCo's own message."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"MuJoCo could not compile {path}: {message}")


class ReferenceModelError(FtcontrolError):
    """Pinocchio's MJCF parser could not build the reference model of a file; names the file."""


class NotPlanarChainError(FtcontrolError):
    """The model is not a planar revolute chain, so the hand-derived dynamics do not apply."""

    def __init__(self, model: str, reason: str) -> None:
        self.reason = reason
        super().__init__(
            f"{model} is not a planar revolute chain ({reason}); the hand-derived dynamics "
            "cover planar chains of hinges about +z only. Any serial chain has the compiled "
            "spatial dynamics (ftcontrol.SerialDynamics.from_model, what the closed loop uses "
            "then) and the Pinocchio path (ftcontrol.PinocchioDynamics.from_mjcf(path))."
        )


class ModelStructureError(FtcontrolError):
    """The model lacks an element ftcontrol needs (a site, an actuator, an equality)."""


class ShapeError(FtcontrolError, ValueError):
    """An array argument does not have the expected shape."""

    def __init__(self, name: str, expected: tuple[int, ...], got: tuple[int, ...]) -> None:
        super().__init__(f"{name} must have shape {expected}, got {got}")


class ConfigError(FtcontrolError, ValueError):
    """A scenario or campaign value is missing, of the wrong type, or out of range."""


class OutputError(FtcontrolError):
    """An output could not be written (a figure, the recording, a viewer that did not take
    the data); what was written before it is kept, and the message names what is missing."""


class SimulationDiverged(FtcontrolError):
    """A simulation produced NaN or a speed beyond the physical bound.

    ``result`` holds what was computed up to the failure (marked incomplete).
    """

    def __init__(self, message: str, result: object | None = None) -> None:
        self.result = result
        super().__init__(message)


class InputError(FtcontrolError, ValueError):
    """An array argument is not numbers, or holds NaN or ±inf."""


def state_vector(name: str, value: object, n: int) -> np.ndarray:
    """``value`` as a contiguous float64 vector of length ``n`` (a joint state).

    Raises:
        InputError: It is not numbers (text, None, objects) or holds NaN or ±inf.
        ShapeError: It is numbers of another shape.
    """
    try:
        x = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be {n} numbers, got {value!r}") from None
    check_shape(name, x, (n,))
    if not np.all(np.isfinite(x)):
        raise InputError(f"{name} must be finite, got {x.tolist()}")
    return x


def check_shape(name: str, value: object, expected: tuple[int, ...]) -> None:
    """Raise :class:`ShapeError` unless ``value`` is an array of shape ``expected``."""
    got = getattr(value, "shape", None)
    if got != expected:
        raise ShapeError(name, expected, tuple(got) if got is not None else ())
