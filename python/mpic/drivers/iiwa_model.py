"""The KUKA LBR iiwa 14 as the FRI driver sees it: its torque limits, the driver's torque-rate
limit, the FRI session states and qualities, the exit codes, and the controller model
(:func:`iiwa_arm_model`).  Pure data and one model loader, apart from the driver's plumbing
(:mod:`mpic.drivers.iiwa`, which re-exports every name)."""
from __future__ import annotations

import os

import numpy as np

from mpic import _core
from mpic.assets import IIWA14_XML, TIP_SITE, TORQUE_LIMITS

__all__ = ["IIWA_TORQUE_LIMITS", "MAX_TORQUE_RATE", "DEFAULT_PORT", "SESSION_STATES", "QUALITIES", "EXIT_CODES",
           "FRI_COLUMNS", "FT_FAULT", "MALFORMED_BRAKE", "iiwa_arm_model"]

#: iiwa 14 R820 joint torque limits [Nm] (data sheet)
IIWA_TORQUE_LIMITS = np.asarray(TORQUE_LIMITS, float)
#: the driver's torque-rate limit [Nm/s] per joint (the driver's own bound: the FRI facts give
#: no figure; 2 Nm per 2 ms tick)
MAX_TORQUE_RATE = 1000.0
DEFAULT_PORT = 30200
SESSION_STATES = ("IDLE", "MONITORING_WAIT", "MONITORING_READY", "COMMANDING_WAIT", "COMMANDING_ACTIVE")
QUALITIES = ("POOR", "FAIR", "GOOD", "EXCELLENT")
EXIT_CODES = {"ended": 0, "duration": 0, "safety": 1, "error": 1, "timeout": 3, "silence": 4, "quality": 5}
FRI_COLUMNS = ["fri_state", "fri_quality"]
#: RDT client flags (mpic.drivers.rdt) on which the F/T reading is replaced by the externalTorque
#: wrench: STATUS (nonzero status word), STALE, NO_DATA
FT_FAULT = 1 | 2 | 8
#: [s] the steps brake this long after a malformed datagram (which is never answered)
MALFORMED_BRAKE = 0.02


def iiwa_arm_model(model: str | os.PathLike | None = None, ee_frame: str = TIP_SITE):
    """The controller model of the iiwa 14 (Pinocchio C++ :class:`mpic.ArmModel`): the bundled
    MJCF (``mpic/assets/iiwa14.xml``, probe tool and F/T sensor included) or ``model``, with the
    iiwa torque limits."""
    arm = _core.ArmModel(str(IIWA14_XML if model is None else model), ee_frame)
    if arm.dof != 7:
        raise ValueError(f"model={str(model)!r}: {arm.dof} joints, the LBR has 7")
    arm.torque_limits = IIWA_TORQUE_LIMITS
    return arm
