"""Disturbances of a simulated run: a hand pushing the tool, or any link of the arm."""
from __future__ import annotations

import mujoco
import numpy as np

from mpic._checks import check_number

__all__ = ["HandPush"]


class HandPush:
    """A simulated hand pushing the tool: a spring-damper between the tool tip and an
    anchor (the hand), applied with ``data.xfrc_applied`` on the tool body (its own part of
    it: the tool's explicit friction on the same body is kept).

    The hand wants to push with ``force`` [N] along ``direction`` from t0 for
    ``duration`` [s] (smooth rise and fall over ``ramp`` [s]): its anchor moves towards
    the point where the spring carries that force, with a first-order lag ``lag`` [s]
    and a speed limit ``max_speed`` [m/s] (a hand, not an ideal force source).
    stiffness [N/m], damping [Ns/m] of the hand.  ``history`` collects (t, force (3,)).

    ``body``: the MuJoCo body to push (default the tool: the F/T sensor's body); with a body
    and no ``site`` the hand pushes at the body's origin (a touch on a link, e.g. the elbow,
    that the F/T sensor does not measure). ``site``: the point pushed (default the ee site for
    the tool). :meth:`joint_torque` gives the generalized force of the push that the
    simulation applies (the oracle of an external-torque observer).
    """

    def __init__(self, t0: float, duration: float = 0.5, force: float = 40.0, direction=(1, 0, 0),
                 stiffness: float = 2000.0, damping: float = 20.0, ramp: float = 0.05,
                 lag: float = 0.03, max_speed: float = 1.0, body: str | None = None,
                 site: str | None = None):
        for name, v, lo_open in (("t0", t0, False), ("duration", duration, True),
                                 ("force", force, False), ("stiffness", stiffness, True),
                                 ("damping", damping, False), ("ramp", ramp, False),
                                 ("lag", lag, True), ("max_speed", max_speed, True)):
            check_number(name, v, lo=0.0, lo_open=lo_open)
        d = np.asarray(direction, float).reshape(-1)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
            raise ValueError(f"direction={direction!r}: need a finite nonzero 3-vector")
        self.t0, self.duration, self.force = float(t0), float(duration), float(force)
        self.direction = d / np.linalg.norm(d)
        self.k, self.c, self.ramp, self.lag, self.vmax = stiffness, damping, ramp, lag, max_speed
        self.body, self.site = body, site
        self.anchor = None
        self.history = []
        self._bid = self._sid = None
        self._applied = np.zeros(6)       # its wrench now in xfrc_applied

    def target(self, t: float) -> float:
        """Force the hand aims at [N] at time t."""
        s = t - self.t0
        if s < 0 or s > self.duration:
            return 0.0
        r = 1.0 if self.ramp <= 0 else min(1.0, s / self.ramp, (self.duration - s) / self.ramp)
        return self.force * r * r * (3 - 2 * r)          # smoothstep

    def __call__(self, sim, t: float) -> None:
        m, d = sim.model, sim.data
        if self._bid is None:       # default: the simulated arm's tool body and ee site
            try:
                self._bid = m.body(self.body or getattr(sim, "ft_body", "ft_sensor")).id
            except KeyError:
                names = [m.body(i).name for i in range(m.nbody)]
                raise ValueError(f"push body={self.body!r}: no such body in the scene (bodies: {names})") from None
            if self.site is not None or self.body is None:
                self._sid = m.site(self.site or getattr(sim, "ee_site", "tip")).id
            else:
                self._sid = -1       # a link: its origin
        if self._sid >= 0:
            x = d.site_xpos[self._sid].copy()
        else:
            x = d.xpos[self._bid].copy()
        if not (self.t0 <= t <= self.t0 + self.duration):
            if self.anchor is not None:
                d.xfrc_applied[self._bid] -= self._applied   # take out its own wrench only
                self._applied[:] = 0.0
                self.anchor = None
            return
        vel = np.zeros(6)
        if self._sid >= 0:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._sid, vel, 0)
        else:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, self._bid, vel, 0)
        v = vel[3:]                                            # tip velocity, world [m/s]
        if self.anchor is None:
            self.anchor = x.copy()
        goal = x + self.direction * self.target(t) / self.k    # where the spring gives F
        step = (goal - self.anchor) * min(1.0, sim.dt / self.lag)
        n = np.linalg.norm(step)
        if n > self.vmax * sim.dt:
            step *= self.vmax * sim.dt / n
        self.anchor += step
        F = self.k * (self.anchor - x) + self.c * (step / sim.dt - v)   # on the tool [N]
        w = np.r_[F, np.cross(x - d.xipos[self._bid], F)]             # at the tip, about the com
        # replace its own wrench of the last tick; others on the body (the tool's friction) stay
        d.xfrc_applied[self._bid] += w - self._applied
        self._applied[:] = w
        self.history.append((t, F.copy()))

    def joint_torque(self, sim) -> np.ndarray:
        """The generalized force (nv,) of the wrench the hand applies now (MuJoCo's own
        mj_applyFT of the force at the body's com and the torque; zero when not pushing)."""
        m, d = sim.model, sim.data
        q = np.zeros(m.nv)
        if self._bid is None or not np.any(self._applied):
            return q
        mujoco.mj_applyFT(m, d, self._applied[:3].copy(), self._applied[3:].copy(),
                          d.xipos[self._bid].copy(), self._bid, q)
        return q
