"""The interactive run behind ``mpic simulate --viewer``, independent of any window: two
simulations of the same task (IC and MPIC) of which one is active, stepped in chunks of about
1/60 s paced to the wall clock, with the controls a viewer gives its user.

* :meth:`InteractiveRun.push`: a force on a body (the mouse drag).  On the tool (the body
  after the F/T sensor) the simulated sensor measures it, so the user feels the impedance; on
  a link it is a contact the sensor does not see.  Applied at a point of the body (default the
  ee site on the tool, the body's centre of mass otherwise) through ``data.xfrc_applied`` (its
  own part of it, as :class:`mpic.sim.disturbances.HandPush` does).
* :meth:`pause` / :meth:`resume`, :attr:`speed` (slow motion: simulated seconds per wall
  second), :meth:`reset` (the arm back to its initial state at rest and the time to 0), and
  :meth:`switch` (IC <-> MPIC at the next tick boundary: the other controller takes the arm's
  state, time and last command; its sensors restart their filters at that state).
* what a viewer draws: :meth:`decorations` (reference path, tool trace red where a bound was
  violated, position bounds as walls, reference point) in world coordinates, and
  :meth:`text_lines` (time, controller, each bound and its live value, status, solve time, the
  push).

The rows of every chunk are kept (:meth:`log`), one table over the controller switches.
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

__all__ = ["InteractiveRun", "REF_RGBA", "TRACE_RGBA", "VIOLATION_RGBA", "WALL_RGBA"]

REF_RGBA = (0.1, 0.85, 0.2, 1.0)
TRACE_RGBA = (1.0, 0.55, 0.0, 1.0)
VIOLATION_RGBA = (0.95, 0.1, 0.1, 1.0)
WALL_RGBA = (0.95, 0.15, 0.15, 0.5)
_STATUS = {0: "optimal", 1: "soft bounds relaxed", -1: "braking"}


class InteractiveRun:
    """make_sim(kind) -> a :class:`mpic.sim.Simulation` of the task under "ic" or "mpic" (called
    for both); first: the controller to start with; bounds: (signal, kind, value) triples to
    monitor (default: the MPIC simulation's translational limits); fps: chunks per wall second."""

    def __init__(self, make_sim, first: str = "mpic", *, bounds=None, fps: float = 60.0,
                 tol: float = 1e-4):
        from mpic.sim.scene import task_frame
        from mpic.viz.export import reference_path_of, run_bounds
        if first not in ("ic", "mpic"):
            raise ValueError(f"first={first!r}: expected 'ic' or 'mpic'")
        self.sims = {k: make_sim(k) for k in ("ic", "mpic")}
        for k, s in self.sims.items():
            s.disturbance = self._disturb
        self.kind = first
        a = self.sims["mpic"]
        self.dt = a.dt
        self.bounds = run_bounds(a) if bounds is None else list(bounds)
        self.tol = float(tol)
        self.origin = task_frame(a.model)
        P = reference_path_of(a)
        self.lift = 0.002       # [m] the path is drawn at least this high above the table top
        self.path = None if P is None else P + self.origin
        if self.path is not None:
            self.path[:, 2] = np.maximum(self.path[:, 2], self.origin[2] + self.lift)
        self.ticks = max(1, int(round(1.0 / (fps * a.dt))))
        self.speed = 1.0
        self.paused = False
        self._switch_due = False
        self._push = None                  # (body id, force (3,), local point (3,))
        self._applied = {k: np.zeros(6) for k in self.sims}
        self._pushed_body = {k: None for k in self.sims}
        self.blocks = []                   # log rows of every chunk
        self.controllers = []              # (first row, kind)
        self.trace = []                    # (world point, violated)
        self.last_row = None
        self.switches = 0
        self._init = {k: (s.data.qpos.copy(), s.data.qvel.copy()) for k, s in self.sims.items()}
        self._wall0 = time.perf_counter()
        self._sim_wall = 0.0               # simulated time the wall clock owes (paced)
        self.ft_body = a.ft_body
        self.ee_site = a.ee_site

    # ------------------------------------------------------------------ state
    @property
    def sim(self):
        """The active simulation."""
        return self.sims[self.kind]

    @property
    def t(self) -> float:
        return self.sim.t

    def body_id(self, name: str) -> int:
        bid = mujoco.mj_name2id(self.sim.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"body={name!r}: no such body in the scene")
        return bid

    # ------------------------------------------------------------------ controls
    def push(self, body: str | int | None, force=None, point=None) -> None:
        """Push body (name or id; None or a zero force: release) with force [N, world axes] at
        point (in the body frame [m]; default the ee site on the tool body, else the body's
        centre of mass)."""
        if body is None or force is None:
            self._push = None
            return
        bid = self.body_id(body) if isinstance(body, str) else int(body)
        if not 0 < bid < self.sim.model.nbody:
            raise ValueError(f"body={body!r}: not a movable body of the scene")
        F = np.asarray(force, float).reshape(3)
        if not np.all(np.isfinite(F)):
            raise ValueError(f"force={force!r}: must be finite [N]")
        if point is None:
            m = self.sim.model
            if bid == self.body_id(self.ft_body):
                sid = m.site(self.ee_site).id
                point = m.site_pos[sid] if int(m.site_bodyid[sid]) == bid else m.body_ipos[bid]
            else:
                point = m.body_ipos[bid]
        self._push = (bid, F, np.asarray(point, float).reshape(3))

    def _disturb(self, sim, t) -> None:
        """The push as the simulation's disturbance: replaces its own part of xfrc_applied."""
        kind = "ic" if sim is self.sims["ic"] else "mpic"
        d = sim.data
        old = self._pushed_body[kind]
        if old is not None:
            d.xfrc_applied[old] -= self._applied[kind]
            self._applied[kind][:] = 0.0
            self._pushed_body[kind] = None
        if self._push is None:
            return
        bid, F, local = self._push
        x = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ local      # the point, world
        w = np.r_[F, np.cross(x - d.xipos[bid], F)]               # about the body's com
        d.xfrc_applied[bid] += w
        self._applied[kind][:] = w
        self._pushed_body[kind] = bid

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused = False
        self._wall0 = time.perf_counter()
        self._sim_wall = 0.0

    def toggle_pause(self) -> None:
        self.resume() if self.paused else self.pause()

    def set_speed(self, speed: float) -> None:
        """Simulated seconds per wall second, in [1/64, 1] (slow motion)."""
        if not (np.isfinite(speed) and 1 / 64 <= speed <= 1):
            raise ValueError(f"speed={speed!r}: must be in [1/64, 1]")
        self.speed = float(speed)
        self._wall0 = time.perf_counter()
        self._sim_wall = 0.0

    def switch(self) -> None:
        """IC <-> MPIC at the next tick boundary."""
        self._switch_due = True

    def reset(self) -> None:
        """Both simulations back to the initial state at rest and t = 0; the trace is cleared."""
        for k, s in self.sims.items():
            q0, v0 = self._init[k]
            self._restore(s, q0, v0, 0, np.zeros_like(s.u_prev))
        self.trace.clear()
        self._wall0 = time.perf_counter()
        self._sim_wall = 0.0

    @staticmethod
    def _restore(s, qpos, qvel, k, u_prev) -> None:
        d = s.data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.qacc_warmstart[:] = 0.0
        d.time = k * s.nsub * s.timestep
        mujoco.mj_forward(s.model, d)
        s.k, s.t = int(k), int(k) * s.dt
        s.u_prev[:] = u_prev
        s.sensors.reset(d)
        s.arm_controller.reset()

    def _do_switch(self) -> None:
        src = self.sim
        dst = self.sims["ic" if self.kind == "mpic" else "mpic"]
        self._restore(dst, src.data.qpos.copy(), src.data.qvel.copy(), src.k, src.u_prev.copy())
        dst.data.qacc_warmstart[:] = src.data.qacc_warmstart
        self.kind = "ic" if self.kind == "mpic" else "mpic"
        self.switches += 1
        self._switch_due = False

    # ------------------------------------------------------------------ stepping
    def step(self, ticks: int | None = None):
        """Run one chunk (``ticks`` control steps, default about 1/60 s) of the active
        simulation unless paused; returns its rows (or None)."""
        if self._switch_due:
            self._do_switch()
        if self.paused:
            return None
        n = self.ticks if ticks is None else int(ticks)
        s = self.sim
        if not self.controllers or self.controllers[-1][1] != self.kind:
            self.controllers.append((sum(len(b) for b in self.blocks), self.kind))
        log = type(s).run(s, duration=n * s.dt)     # the class method (a viewer may wrap s.run)
        rows = log.data[:log.n].copy()
        self.blocks.append(rows)
        self.columns = log.columns
        self.index = log.index
        if len(rows):
            self.last_row = rows[-1]
            self._trace_add(s)
        return rows

    def catch_up(self, max_chunks: int = 12) -> int:
        """Further chunks while the simulation is behind the wall clock (a slow frame), at most
        max_chunks; returns how many ran."""
        k = 0
        while not self.paused and k < max_chunks:
            behind = (time.perf_counter() - self._wall0) * self.speed - self._sim_wall * self.speed
            if behind < self.ticks * self.dt:
                break
            self.step()
            self._sim_wall += self.ticks * self.dt / self.speed
            k += 1
        return k

    def pace(self) -> float:
        """Sleep until the wall clock has caught up with the simulated time at :attr:`speed`;
        returns the time slept [s]."""
        self._sim_wall += self.ticks * self.dt / self.speed
        ahead = self._sim_wall - (time.perf_counter() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)
            return ahead
        if ahead < -0.25:                 # far behind (a slow machine): do not try to catch up
            self._wall0 = time.perf_counter()
            self._sim_wall = 0.0
        return 0.0

    def log(self):
        """All rows so far as a SimLog (columns of the simulations)."""
        from mpic.logs.log import SimLog
        data = np.vstack(self.blocks) if self.blocks else np.zeros((0, len(self.sim.log.columns)))
        out = SimLog(len(data), columns=self.columns if self.blocks else self.sim.log.columns)
        out.data[:] = data
        out.n = len(data)
        return out

    # ------------------------------------------------------------------ what is drawn
    def bound_values(self, row=None):
        """[(signal, kind, value, live, violated)] at the last row."""
        row = self.last_row if row is None else row
        out = []
        for s, k, v in self.bounds:
            if row is None:
                out.append((s, k, v, float("nan"), False))
                continue
            live = float(row[self.index[s]])
            bad = live < v - self.tol if k == "min" else live > v + self.tol
            out.append((s, k, v, live, bool(bad)))
        return out

    def _trace_add(self, s) -> None:
        sid = s.model.site(s.ee_site).id
        x = s.data.site_xpos[sid].copy()
        x[2] = max(x[2], self.origin[2] + 2 * self.lift)    # the tip is the contact point
        bad = any(b[-1] for b in self.bound_values())
        if not self.trace or np.linalg.norm(x - self.trace[-1][0]) > 1e-3 or bad != self.trace[-1][1]:
            self.trace.append((x, bad))
            if len(self.trace) > 3000:
                self.trace = self.trace[::2]

    def walls(self):
        """(center, half size) in world coordinates of a thin wall per position bound."""
        from mpic.viz.foxglove_stream import FoxglovePublisher
        P = None if self.path is None else self.path - self.origin
        return [(c + self.origin, h) for c, h in FoxglovePublisher.walls_of(self.bounds, P)]

    def close(self) -> None:
        """Drop the simulations (their compiled parts) now."""
        self.sims.clear()

    def decorations(self):
        """[(kind, data, rgba)] in world coordinates: ("line", (a, b)), ("box", (center, half
        size)), ("sphere", (center, radius))."""
        out = []
        P = self.path
        if P is not None:
            for i in range(len(P) - 1):
                out.append(("line", (P[i], P[i + 1]), REF_RGBA))
        T = self.trace
        for i in range(len(T) - 1):
            out.append(("line", (T[i][0], T[i + 1][0]), VIOLATION_RGBA if T[i + 1][1] else TRACE_RGBA))
        for c, h in self.walls():
            out.append(("box", (c, h), WALL_RGBA))
        if self.last_row is not None and "pr_x" in self.index:
            pr = np.array([self.last_row[self.index[c]] for c in ("pr_x", "pr_y", "pr_z")])
            out.append(("sphere", (pr + self.origin, 0.009), REF_RGBA))
        return out

    def text_lines(self):
        """[(text, violated)] for the text panel."""
        r = self.last_row
        st = "-" if r is None else _STATUS.get(int(r[self.index["status"]]), f"{int(r[self.index['status']])}")
        solve = "-" if r is None else f"{r[self.index['solve_time']] * 1e6:.0f} us"
        mode = "paused" if self.paused else ("real time" if self.speed == 1 else f"slow motion {self.speed:g}x")
        lines = [(f"t = {self.t:7.2f} s   {mode}", False),
                 (f"controller: {self.kind.upper()}   status: {st}   solve time: {solve}", False)]
        for s, k, v, live, bad in self.bound_values():
            op = ">=" if k == "min" else "<="
            unit, scale = ("mm", 1e3) if s.startswith("p_") else (("mm/s", 1e3) if s.startswith("v_") else ("m/s^2", 1.0))
            lines.append((f"{s} {op} {v * scale:+.1f} {unit}: now {live * scale:+.1f} {unit}"
                          + ("  VIOLATED" if bad else ""), bad))
        if self._push is not None:
            bid, F, _ = self._push
            name = mujoco.mj_id2name(self.sim.model, mujoco.mjtObj.mjOBJ_BODY, bid)
            seen = "the F/T sensor measures it" if bid == self.body_id(self.ft_body) else "a contact the sensor does not see"
            lines.append((f"push on {name}: {np.linalg.norm(F):.1f} N ({seen})", False))
        if r is not None:
            f = [r[self.index[c]] for c in ("f_x", "f_y", "f_z")]
            lines.append((f"F/T force x y z: {f[0]:+6.2f} {f[1]:+6.2f} {f[2]:+6.2f} N", False))
        lines.append(("space pause  -/= slower/faster  backspace reset  enter IC/MPIC", False))
        return lines
