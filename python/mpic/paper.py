"""The paper's parameters (section IV-B), defined once for the whole package.

Task order x y z rx ry rz. Units: mass [kg | kg m^2], damping [N s/m | N m s/rad],
stiffness [N/m | N m/rad]; the constraints of the four validation cases are in task-frame
units (m, m/s, m/s^2; the input-rate box in m/s^2 per step).
"""
from __future__ import annotations

import numpy as np

__all__ = ["MASS", "DAMPING", "STIFFNESS", "PAPER_IMPEDANCE", "RATE_HZ", "DT", "HORIZON",
           "DELTA_U", "POSITION_MIN_X", "VELOCITY_MAX_XY", "ACCELERATION_MIN_Y", "impedance",
           "limits"]

#: the diagonal target impedance M_v, D_v, K_v of eq. 5 (section IV-B)
MASS = (5.0, 5.0, 5.0, 2.0, 2.0, 2.0)
DAMPING = (77.5, 77.5, 31.6, 63.2, 63.2, 63.2)
STIFFNESS = (300.0, 300.0, 50.0, 500.0, 500.0, 500.0)
#: the same as a dict of arrays (keywords of the simulation and of make_controller)
PAPER_IMPEDANCE = dict(mass=np.array(MASS), damping=np.array(DAMPING), stiffness=np.array(STIFFNESS))

RATE_HZ = 500.0          # control rate of the KUKA iiwa 14 setup [Hz]
DT = 1.0 / RATE_HZ       # [s]
HORIZON = 5              # the horizon the paper could afford at 500 Hz
DELTA_U = 0.1            # the input-rate box |du| <= 0.1 m/s^2 per step (eq. 25)
POSITION_MIN_X = -0.006  # case 2: p_x >= -6 mm [m]
VELOCITY_MAX_XY = 0.02   # case 3: v_x, v_y <= 20 mm/s [m/s]
ACCELERATION_MIN_Y = -0.4  # case 4: u_y >= -0.4 m/s^2


def impedance():
    """The paper's impedance as an mpic.Impedance (6 x 6, diagonal)."""
    import mpic
    return mpic.Impedance(list(MASS), list(DAMPING), list(STIFFNESS))


def limits(position: bool = True, velocity: bool = False, acceleration: bool = False):
    """mpic.Limits(6) with the paper's input-rate box and the bounds of the chosen cases."""
    import mpic
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -DELTA_U, DELTA_U
    if position:
        lim.position_min[0] = POSITION_MIN_X
    if velocity:
        lim.velocity_max[0] = lim.velocity_max[1] = VELOCITY_MAX_XY
    if acceleration:
        lim.acceleration_min[1] = ACCELERATION_MIN_Y
    return lim
