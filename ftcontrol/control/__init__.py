"""Controllers: the adaptive-inertia (Slotine–Li) law and its baselines, as Numba kernels."""

from ftcontrol.control.kernel import KIND_NAMES, adapt, control_law, physics_step

__all__ = ["KIND_NAMES", "adapt", "control_law", "physics_step"]
