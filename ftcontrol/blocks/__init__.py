"""The closed loop as blocks: plant, sensors, reference, controller, detector, supervisor,
logger — and the diagram that wires them (:mod:`ftcontrol.blocks.diagram`).

============== ======================================= =====================================
block          module                                  side
============== ======================================= =====================================
plant          :mod:`~ftcontrol.blocks.plant`           simulator (truth): MuJoCo, drives,
                                                        actuator faults
sensors        :mod:`~ftcontrol.blocks.sensors`         encoders: simulator (sensor faults,
                                                        noise, counts); speed estimate:
                                                        controller
reference      :mod:`~ftcontrol.blocks.reference`       controller (the task; replannable)
controller     :mod:`~ftcontrol.blocks.controllers`     controller — pluggable
detector       :mod:`~ftcontrol.blocks.detector`        controller — pluggable
supervisor     :mod:`~ftcontrol.blocks.supervisor`      controller — pluggable (Python API)
logger         :mod:`~ftcontrol.blocks.logger`          recorder (reads both sides)
============== ======================================= =====================================

The plug-in protocol is in :mod:`ftcontrol.blocks.protocol`.
"""

from ftcontrol.blocks.protocol import (
    ACCOMMODATIONS,
    DG_DETECTED,
    DG_DIAGNOSED,
    DG_PARAM,
    DG_TYPE,
    FAULT_NAMES,
    Block,
    Controller,
    Detector,
    Nominal,
    Param,
    PluginError,
    Registry,
    Supervisor,
)


def registry(role: str) -> Registry:
    """The bundled blocks of a role (``controller``, ``detector``, ``supervisor``)."""
    from ftcontrol.blocks import controllers, detector, supervisor

    bundled = {
        "controller": controllers.BUNDLED,
        "detector": detector.BUNDLED,
        "supervisor": {supervisor.Reconfigure.kind: supervisor.Reconfigure},
    }[role]
    return Registry(role, dict(bundled))


__all__ = [
    "ACCOMMODATIONS",
    "DG_DETECTED",
    "DG_DIAGNOSED",
    "DG_PARAM",
    "DG_TYPE",
    "FAULT_NAMES",
    "Block",
    "Controller",
    "Detector",
    "Nominal",
    "Param",
    "PluginError",
    "Registry",
    "Supervisor",
    "registry",
]
