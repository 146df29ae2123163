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

from mpic.sim.native import mujoco_library, sim_core

__all__ = ["CoulombFriction", "EXPLICIT_FRICTION_KEY", "DEFAULT_SLIP_SPEED"]

#: a numeric element of the model that switches the explicit friction on: its value is v_s [m/s]
EXPLICIT_FRICTION_KEY = "mpic_explicit_friction"
#: v_s [m/s]: below this tangential speed the friction force fades linearly
DEFAULT_SLIP_SPEED = 1e-3


class CoulombFriction:
    """The explicit friction of the frictionless (condim 1) contacts between the environment
    (geoms with contype 0, conaffinity 1: table, obstacles) and the robot's geoms (see the
    module docstring); each contact's force acts on the robot body of its geom. The per-step
    work is C++ (src/sim/coulomb_friction.cpp, no allocation).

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
        self.model = m
        self.core = sim_core().CoulombFriction(mujoco_library(), m, self.slip_speed)

    def reset(self, d: mujoco.MjData) -> None:
        """Takes the friction wrenches of the last :meth:`apply` out of ``xfrc_applied``."""
        self.core.reset(d)

    def apply(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Replaces the friction wrenches on the robot bodies by those of the current
        contacts (other users of xfrc_applied, such as a hand push, are kept). For a
        frictionless (condim 1) contact the solver's only row is the normal force, read from
        efc_force."""
        if m is not self.model:
            raise ValueError("m: not the model this CoulombFriction was made for")
        self.core.apply(d)

    @property
    def last_force(self) -> list:
        """Total friction force of the last apply() [N] (world)."""
        return list(self.core.last_force)


def explicit_friction(model: mujoco.MjModel) -> CoulombFriction | None:
    """The model's CoulombFriction when the scene was built with explicit friction, else None."""
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, EXPLICIT_FRICTION_KEY)
    return None if nid < 0 else CoulombFriction(model)
