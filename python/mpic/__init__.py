"""mpic: Model Predictive Impedance Control for torque-controlled robot arms.

The C++ core (``mpic._core``) provides the impedance model (paper eq. 5, 11), the exact
zero-order-hold prediction model (eq. 7, 13), the impedance controller (eq. 6, 14) and the
model predictive impedance controller with its condensed QP (eq. 15-25), and the arm
controller (``ArmModel``, ``ArmController``): one control tick from joint measurements to joint
torques (eq. 1-4) around IC or MPIC, with Pinocchio.

Sign convention: ``f_ext`` is the wrench the end effector exerts *on the environment*
(paper eq. 1 and 5); the environment pushes back on the robot with ``-f_ext``.
"""
from __future__ import annotations

import os as _os

from . import _moved

from ._core import (  # noqa: F401
    ArmController,
    ArmFlag,
    ArmModel,
    ArmOutput,
    ArmSettings,
    Clock,
    CondensedProblem,
    ConstraintRow,
    DiscreteModel,
    EnergyTank,
    Flag,
    Impedance,
    ImpedanceController,
    Limits,
    MPIC,
    MpicOutput,
    MpicSettings,
    QpBackend,
    QpFactorization,
    QpStatus,
    Status,
    StepClock,
    __version__,
    solve_qp,
    status_name,
)


_moved.install()   # the module names before 0.1's layering still import (with a warning)


def cmake_prefix() -> str:
    """Prefix to put on CMAKE_PREFIX_PATH for ``find_package(mpic)`` (targets ``mpic::mpic`` and
    ``mpic::arm``; add ``python -m cmeel cmake`` for Eigen, qpOASES and Pinocchio)."""
    from . import _core

    # next to the compiled extension (also right for editable installs)
    return _os.path.join(_os.path.dirname(_os.path.abspath(_core.__file__)), "cpp")


__all__ = [
    "ArmController",
    "ArmFlag",
    "ArmModel",
    "ArmOutput",
    "ArmSettings",
    "Clock",
    "CondensedProblem",
    "ConstraintRow",
    "DiscreteModel",
    "EnergyTank",
    "Flag",
    "Impedance",
    "ImpedanceController",
    "Limits",
    "MPIC",
    "MpicOutput",
    "MpicSettings",
    "QpBackend",
    "QpFactorization",
    "QpStatus",
    "Status",
    "StepClock",
    "cmake_prefix",
    "solve_qp",
    "status_name",
]
