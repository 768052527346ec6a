"""The closed loop as blocks: plant, sensors, reference, controller, detector, supervisor,
logger — and the diagram that wires them by their signals (:mod:`ftcontrol.blocks.diagram`).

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
supervisor     :mod:`~ftcontrol.blocks.supervisor`      controller — pluggable
logger         :mod:`~ftcontrol.blocks.logger`          recorder (reads both sides)
============== ======================================= =====================================

The plug-in protocol is in :mod:`ftcontrol.blocks.protocol`; everything a plug-in needs is
exported here: the role classes, :class:`Param`, :class:`Field`, :class:`Signal`, the signals'
table :data:`SIGNALS`, the fault codes ``F_*`` (:data:`FAULT_NAMES`), the accommodation codes
``ACC_*``, the diagnosis table's columns ``DG_*`` and the functions a detector calls
(:func:`diagnose`, :func:`refine`, :func:`withdraw`, :func:`detect`, :func:`diagnosed`).
"""

from ftcontrol.blocks.protocol import (
    ACC_BRAKING,
    ACC_COMPENSATED,
    ACC_HELD,
    ACC_NONE,
    ACC_SAFE_STOP,
    ACCOMMODATIONS,
    DG_DETECTED,
    DG_DIAGNOSED,
    DG_PARAM,
    DG_TYPE,
    F_ENCODER_BIAS,
    F_ENCODER_FROZEN,
    F_FREE_SWING,
    F_LOCK,
    F_LOSS_OF_EFFECTIVENESS,
    F_NONE,
    F_STUCK,
    F_UNKNOWN,
    FAULT_NAMES,
    ROLE_HOOKS,
    SIGNALS,
    Block,
    CheckContext,
    Controller,
    Detector,
    Estimator,
    Field,
    Nominal,
    Param,
    PluginError,
    Reference,
    Registry,
    Signal,
    Supervisor,
    detect,
    diagnose,
    diagnosed,
    refine,
    withdraw,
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
    "ACC_BRAKING",
    "ACC_COMPENSATED",
    "ACC_HELD",
    "ACC_NONE",
    "ACC_SAFE_STOP",
    "DG_DETECTED",
    "DG_DIAGNOSED",
    "DG_PARAM",
    "DG_TYPE",
    "FAULT_NAMES",
    "F_ENCODER_BIAS",
    "F_ENCODER_FROZEN",
    "F_FREE_SWING",
    "F_LOCK",
    "F_LOSS_OF_EFFECTIVENESS",
    "F_NONE",
    "F_STUCK",
    "F_UNKNOWN",
    "ROLE_HOOKS",
    "SIGNALS",
    "Block",
    "CheckContext",
    "Controller",
    "Detector",
    "Estimator",
    "Field",
    "Nominal",
    "Param",
    "PluginError",
    "Reference",
    "Registry",
    "Signal",
    "Supervisor",
    "detect",
    "diagnose",
    "diagnosed",
    "refine",
    "registry",
    "withdraw",
]
