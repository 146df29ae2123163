"""The log's column map: the task-space columns of every log writer, from the C++ table
(``mpic/log_columns.hpp``, exposed as ``mpic._core.LOG_COLUMN_GROUPS``), so that the compiled
simulation tick, the FRI driver tick and the Python writers (the Franka driver) fill the same
layout: a new task column is added there, once.

A row: :data:`TASK_COLUMNS`, then ``q1..qn``, ``dq1..dqn``, ``tau1..taun``, then columns a writer
adds by name (:data:`FAULT_COLUMNS`, ``compute_time``, :data:`IMPEDANCE_COLUMNS`, ...).
"""
from __future__ import annotations

import numpy as np

from mpic import _core

__all__ = ["COLUMNS", "FAULT_COLUMNS", "IMPEDANCE_COLUMNS", "TASK_COLUMNS", "TASK_GROUPS", "TASK_LAYOUT",
           "columns"]

_xyz = ("x", "y", "z")


def _c(prefix, suffixes=_xyz):
    return [f"{prefix}_{s}" for s in suffixes]


#: the task-space column groups, in column order: (key, column names); key is the SimLog
#: attribute of the group (``SimLog.P`` = the slice of ``p_x, p_y, p_z``)
TASK_GROUPS = tuple((str(k), tuple(str(n) for n in names)) for k, names in _core.LOG_COLUMN_GROUPS)


def _layout(groups) -> dict:
    out, i = {}, 0
    for key, names in groups:
        out[key] = i if len(names) == 1 else slice(i, i + len(names))
        i += len(names)
    return out


#: key -> column number (one-column groups) or slice of the row (the others)
TASK_LAYOUT = _layout(TASK_GROUPS)

#: the task-space columns, in order (then the joint columns q1..qn, dq1..dqn, tau1..taun)
TASK_COLUMNS = [n for _, names in TASK_GROUPS for n in names]


def columns(n_joints: int = 7) -> list:
    """Column names of the log of an arm with ``n_joints`` joints: the task-space columns,
    then ``q1..qn``, ``dq1..dqn`` and ``tau1..taun``."""
    if isinstance(n_joints, bool) or not isinstance(n_joints, (int, np.integer)) or n_joints < 1:
        raise ValueError(f"n_joints={n_joints!r}: must be an integer >= 1")
    n = int(n_joints)
    return (list(TASK_COLUMNS) + [f"q{i}" for i in range(1, n + 1)]
            + [f"dq{i}" for i in range(1, n + 1)] + [f"tau{i}" for i in range(1, n + 1)])


def _joint_columns(cols, prefix: str) -> list:
    """``prefix1..prefixN`` present in cols, in joint order."""
    found = [(int(c[len(prefix):]), c) for c in cols
             if c.startswith(prefix) and c[len(prefix):].isdigit()]
    return [c for _, c in sorted(found)]


#: column names of a 7-joint arm (the bundled iiwa 14 and the FR3)
COLUMNS = columns(7)

#: extra columns written when a simulation logs its fault flags (appended after COLUMNS):
#: ``flags`` = mpic.sim.sensors.FaultFlag bits, ``ctrl_flags`` = the core's MpicOutput.flags
FAULT_COLUMNS = ("flags", "ctrl_flags")

_axes6 = ("x", "y", "z", "rx", "ry", "rz")

#: extra columns written when a simulation has an impedance schedule or an energy tank
#: (appended after COLUMNS and FAULT_COLUMNS): tank energy [J] (NaN without a tank), 1 when
#: the tank applied the desired change only in part (else 0), the diagonal of the desired
#: (schedule) and of the applied (after the tank) K_v [N/m | Nm/rad], axes x y z rx ry rz
IMPEDANCE_COLUMNS = (("tank_energy", "tank_limited") + tuple(_c("stiffness_desired", _axes6))
                     + tuple(_c("stiffness_applied", _axes6)))
