"""User-written blocks for ftcontrol: examples of the plug-in protocol (not part of the package).

* :mod:`examples.controllers` — sliding mode (Numba) and PD (plain Python) on the planar arms;
* :mod:`examples.spatial` — the passivity-based Slotine–Li law for any serial arm (Numba);
* :mod:`examples.detectors` — a stall test and a tracking-error test for locked joints;
* :mod:`examples.supervisors` — brake and hold every joint whose actuator is diagnosed faulty.

Each is run from a scenario by import path (``kind = "examples.spatial:Passivity"``) from the
repository's root, from the Python API (``ftcontrol.sim.prepare(sc, controller=...)``) and in a
campaign (``controller_kind``, ``detector_kind``); see the TOML files beside them.
"""
