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
control tick :class:`CoulombFriction` adds, per tool contact, the Coulomb force of the
contact's friction coefficient mu at the contact point,

    F_t = -mu f_n v_t / sqrt(|v_t|^2 + v_s^2),

f_n the solver's normal force of the previous step (>= 0), v_t the tool's tangential velocity
at the contact point, and v_s = 1 mm/s the smoothing below which the force fades linearly
(a viscous stick of mu f_n / v_s, 100 N s/m at 1 N with mu = 0.1). It is applied as a
Cartesian wrench on the tool body (``xfrc_applied``), so that the F/T sensor measures it as
a real sensor measures friction. mu follows MuJoCo's pair rule: the higher-priority geom's
friction, else the larger one. It is computed once per control tick from that tick's contacts
and held over the tick's physics steps (like the torques). Being explicit, its viscous stick
mu f_n / v_s is stable while mu f_n dt / (v_s m_t) < 2, m_t the tool's tangential inertia and
dt the hold time: about 0.04 for the iiwa's tool on the table (f_n ~ 1 N, m_t ~ 5-15 kg, 2 ms);
at a hard impact it may chatter, bounded by mu f_n, for the few steps the normal force is large. Contacts that the solver handles with friction (condim > 1:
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
    ``mpic_explicit_friction`` numeric). :meth:`apply` once per control tick, before the tick's
    physics steps (or before each step: Simulation.friction_every_step)."""

    def __init__(self, model: mujoco.MjModel, slip_speed: float | None = None):
        m = model
        if slip_speed is None:
            nid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, EXPLICIT_FRICTION_KEY)
            slip_speed = float(m.numeric_data[m.numeric_adr[nid]]) if nid >= 0 else DEFAULT_SLIP_SPEED
        if not slip_speed > 0:
            raise ValueError(f"slip_speed={slip_speed!r}: must be > 0 [m/s]")
        self.slip_speed = float(slip_speed)
        # environment geoms (the scene's convention: contype 0, conaffinity 1)
        self.env = ((m.geom_contype == 0) & (m.geom_conaffinity != 0)).tolist()
        self._prev: dict = {}            # body -> the friction wrench in xfrc_applied now
        self._prio = m.geom_priority.tolist()
        self._fric = m.geom_friction[:, 0].tolist()
        self._body = m.geom_bodyid.tolist()
        self._root = m.body_rootid.tolist()
        self._f6 = np.zeros(6)
        self.last_force = [0.0, 0.0, 0.0]  # total friction force of the last apply() [N] (world)

    def reset(self, d: mujoco.MjData) -> None:
        for b, w in self._prev.items():
            d.xfrc_applied[b] -= w
        self._prev = {}
        self.last_force = [0.0, 0.0, 0.0]

    def apply(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Replaces the friction wrenches on the robot bodies by those of the current
        contacts (other users of xfrc_applied, such as a hand push, are kept). For a
        frictionless (condim 1) contact the solver's only row is the normal force, read from
        efc_force; plain float arithmetic (this runs before every physics step)."""
        ncon = d.ncon
        prev = self._prev
        if ncon == 0 and not prev:
            return
        new = {}
        total = [0.0, 0.0, 0.0]
        if ncon:
            con = d.contact
            geoms = con.geom.tolist()
            dims = con.dim.tolist()
            adrs = con.efc_address.tolist()
            frames, poss = con.frame, con.pos
            efc = d.efc_force
            env, prio, fric, body = self.env, self._prio, self._fric, self._body
            vs2 = self.slip_speed ** 2
            for i in range(ncon):
                g1, g2 = geoms[i]
                e1 = env[g1]
                if dims[i] != 1 or e1 == env[g2] or adrs[i] < 0:
                    continue
                fn = float(efc[adrs[i]])
                if not fn > 0.0:
                    continue
                # MuJoCo's pair rule: the higher-priority geom's friction, else the larger one
                p1, p2 = prio[g1], prio[g2]
                mu = (fric[g1] if p1 > p2 else fric[g2]) if p1 != p2 else max(fric[g1], fric[g2])
                if mu <= 0.0:
                    continue
                b = body[g2] if e1 else body[g1]
                nx, ny, nz = frames[i, :3].tolist()
                px, py, pz = poss[i].tolist()
                # the body's velocity at the contact point from its com-based velocity cvel
                # ([w; v] at the subtree com of its tree's root, world axes), as mj_objectVelocity
                wx, wy, wz, vx, vy, vz = d.cvel[b].tolist()
                ox, oy, oz = d.subtree_com[self._root[b]].tolist()
                rx, ry, rz = px - ox, py - oy, pz - oz
                vx += wy * rz - wz * ry            # v at the contact point: v + w x r
                vy += wz * rx - wx * rz
                vz += wx * ry - wy * rx
                vn = vx * nx + vy * ny + vz * nz
                tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
                k = -mu * fn / (tx * tx + ty * ty + tz * tz + vs2) ** 0.5
                fx, fy, fz = k * tx, k * ty, k * tz
                cx, cy, cz = d.xipos[b].tolist()   # xfrc_applied acts at the body's com
                qx, qy, qz = px - cx, py - cy, pz - cz
                w = new.setdefault(b, [0.0] * 6)
                w[0] += fx
                w[1] += fy
                w[2] += fz
                w[3] += qy * fz - qz * fy
                w[4] += qz * fx - qx * fz
                w[5] += qx * fy - qy * fx
                total[0] += fx
                total[1] += fy
                total[2] += fz
        xfrc = d.xfrc_applied                  # replace the previous friction wrenches
        for b, w in new.items():
            old = prev.get(b)
            xfrc[b] += w if old is None else [a - c for a, c in zip(w, old)]
        for b, old in prev.items():
            if b not in new:
                xfrc[b] -= old
        self._prev = new
        self.last_force = total

def explicit_friction(model: mujoco.MjModel) -> CoulombFriction | None:
    """The model's CoulombFriction when the scene was built with explicit friction, else None."""
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, EXPLICIT_FRICTION_KEY)
    return None if nid < 0 else CoulombFriction(model)
