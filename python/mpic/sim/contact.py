"""Tool friction as an explicit Coulomb force on frictionless solver contacts.

Why.  MuJoCo's soft friction cone lets a sliding tool creep off the table: the friction rows
of the contact solve are regularized like the normal row, and a sliding probe ball is lifted
by a few micrometres every 10-45 ms, with a spurious normal force that swings between 0 and
several newtons. The controller then sees a contact that a real steel probe on a table does
not have (contact lost in 7-18 % of the samples of the paper's table task, with all force
feedback removed too: it is the contact model, not the control loop). Impratio, noslip
iterations, condim 4/6, smaller steps and softer solimp do not remove it. With frictionless
solver contacts the normal force is smooth (std 0.04 N while sliding).

What.  The scene then gives the tool's contacts condim 1 (normal only), and before every
physics step :class:`CoulombFriction` adds, per tool contact, the Coulomb force of the
contact's friction coefficient mu at the contact point,

    F_t = -mu f_n v_t / sqrt(|v_t|^2 + v_s^2),

f_n the solver's normal force of the previous step (>= 0), v_t the tool's tangential velocity
at the contact point, and v_s = 1 mm/s the smoothing below which the force fades linearly
(a viscous stick of mu f_n / v_s, 100 N s/m at 1 N with mu = 0.1). It is applied as a
Cartesian wrench on the tool body (``xfrc_applied``), so that the F/T sensor measures it as
a real sensor measures friction. mu follows MuJoCo's pair rule: the higher-priority geom's
friction, else the larger one. Contacts that the solver handles with friction (condim > 1:
e.g. a link touching the table in a scene built with ``friction_model="solver"``) are left
to it.
"""
from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["CoulombFriction", "EXPLICIT_FRICTION_KEY", "DEFAULT_SLIP_SPEED"]

#: a numeric element of the model that switches the explicit friction on: its value is v_s [m/s]
EXPLICIT_FRICTION_KEY = "mpic_explicit_friction"
#: v_s [m/s]: below this tangential speed the friction force fades linearly
DEFAULT_SLIP_SPEED = 1e-3


class CoulombFriction:
    """The explicit friction of the frictionless (condim 1) contacts between the environment
    (geoms with contype 0, conaffinity 1: table, obstacles) and the robot's geoms (see the
    module docstring); each contact's force acts on the robot body of its geom.

    model: the compiled scene; slip_speed: v_s [m/s] (default: the model's
    ``mpic_explicit_friction`` numeric). :meth:`apply` before each ``mj_step(m, d)`` (one
    physics step at a time)."""

    def __init__(self, model: mujoco.MjModel, slip_speed: float | None = None):
        m = model
        if slip_speed is None:
            nid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, EXPLICIT_FRICTION_KEY)
            slip_speed = float(m.numeric_data[m.numeric_adr[nid]]) if nid >= 0 else DEFAULT_SLIP_SPEED
        if not slip_speed > 0:
            raise ValueError(f"slip_speed={slip_speed!r}: must be > 0 [m/s]")
        self.slip_speed = float(slip_speed)
        self.env = (m.geom_contype == 0) & (m.geom_conaffinity != 0)
        self._wrench = np.zeros((m.nbody, 6))   # the friction part of xfrc_applied now
        self._new = np.zeros((m.nbody, 6))
        self._f6 = np.zeros(6)
        self._vel = np.zeros(6)
        self.last_force = np.zeros(3)    # total friction force of the last apply() [N] (world)

    @staticmethod
    def mu(m: mujoco.MjModel, g1: int, g2: int) -> float:
        """MuJoCo's pair rule: the higher-priority geom's friction, else the larger one."""
        p1, p2 = m.geom_priority[g1], m.geom_priority[g2]
        if p1 != p2:
            return float(m.geom_friction[g1 if p1 > p2 else g2, 0])
        return float(max(m.geom_friction[g1, 0], m.geom_friction[g2, 0]))

    def reset(self, d: mujoco.MjData) -> None:
        d.xfrc_applied -= self._wrench
        self._wrench[:] = 0.0
        self.last_force[:] = 0.0

    def apply(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Replaces the friction wrenches on the robot bodies by those of the current
        contacts (other users of xfrc_applied, such as a hand push, are kept)."""
        new = self._new
        new[:] = 0.0
        vs2 = self.slip_speed ** 2
        env = self.env
        total = np.zeros(3)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = c.geom1, c.geom2
            if c.dim != 1 or env[g1] == env[g2] or c.efc_address < 0:
                continue
            mu = self.mu(m, g1, g2)
            if mu <= 0.0:
                continue
            mujoco.mj_contactForce(m, d, i, self._f6)
            fn = self._f6[0]
            if not fn > 0.0:
                continue
            b = m.geom_bodyid[g2 if env[g1] else g1]
            n = c.frame[:3]
            pos = c.pos
            # the robot body's velocity at the contact point (world axes): [w; v] at its origin
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, self._vel, 0)
            v = self._vel[3:] + np.cross(self._vel[:3], pos - d.xpos[b])
            vt = v - np.dot(v, n) * n
            f = (-mu * fn / np.sqrt(np.dot(vt, vt) + vs2)) * vt
            new[b, :3] += f
            new[b, 3:] += np.cross(pos - d.xipos[b], f)   # xfrc_applied acts at the body's com
            total += f
        d.xfrc_applied += new - self._wrench
        self._wrench[:] = new
        self.last_force = total


def explicit_friction(model: mujoco.MjModel) -> CoulombFriction | None:
    """The model's CoulombFriction when the scene was built with explicit friction, else None."""
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, EXPLICIT_FRICTION_KEY)
    return None if nid < 0 else CoulombFriction(model)
