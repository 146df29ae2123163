"""The ``make_*`` builders of a task: from the validated file to the objects of the layers below
(impedance, limits, controller, reference, arm, simulation), a mixin of :class:`mpic.tasks.task.TaskConfig`."""
from __future__ import annotations

import numpy as np

from mpic.tasks.fields import _six


class TaskBuilders:
    """The builders of :class:`~mpic.tasks.task.TaskConfig` (they read its validated sections)."""


    # ----------------------------------------------------------------- builders
    @property
    def dt(self) -> float:
        """Control period of the file [s] (1 / controller.rate)."""
        return 1.0 / self.controller.rate

    def impedance_dict(self) -> dict:
        """Impedance as {"mass", "damping", "stiffness"} arrays (the Simulation's form)."""
        return self.impedance.arrays()

    def make_impedance(self):
        """mpic.Impedance of eq. 5 (M_v, D_v, K_v)."""
        from mpic import _core
        a = self.impedance.arrays()
        return _core.Impedance(a["mass"], a["damping"], a["stiffness"])

    @property
    def variable_impedance(self) -> bool:
        """The file has an impedance schedule or an energy tank."""
        return self.impedance.schedule is not None or self.tank is not None

    def make_impedance_schedule(self):
        """The desired impedance over the run (mpic.schedules.TimeSchedule or
        ContactSchedule), or None without ``impedance.schedule``."""
        from mpic.schedules import ContactSchedule, TimeSchedule
        s = self.impedance.schedule
        if s is None:
            return None
        base = self.impedance.arrays()
        if s.type == "time":
            return TimeSchedule(base, [(p.t, p.arrays(base)) for p in s.points], s.interpolation)
        rel = s.force_threshold if s.release_threshold is None else s.release_threshold
        return ContactSchedule(base, s.contact.arrays(base), s.force_threshold, rel)

    def make_tank(self):
        """mpic.EnergyTank of ``tank`` holding the base impedance, or None without it."""
        if self.tank is None:
            return None
        from mpic import _core
        T = self.tank
        return _core.EnergyTank(T.energy, T.energy_min, T.cap, self.make_impedance())

    def make_limits(self, dt: float | None = None, p0=None):
        """mpic.Limits(6) from ``limits``; dt [s] (default 1/rate) turns jerk into the
        Δu box (Δu = jerk dt); p0 needed with ``position_frame: start``."""
        from mpic import _core
        dt = self.dt if dt is None else float(dt)
        L = self.limits
        lim = _core.Limits(6)
        shift = np.zeros(6)
        if L.position_frame == "start":
            if p0 is None:
                raise ValueError("limits.position_frame: start needs make_limits(dt, p0)")
            shift = np.asarray(p0, float).reshape(-1)
            shift = np.r_[shift, np.zeros(6 - len(shift))][:6]
        for f in _core.Limits.FIELDS:             # include/mpic/mpc/limits.hpp kLimitFields
            v = getattr(L, f["name"])
            if v is not None:                     # a pose's box moves with position_frame
                pose = f["zero"] == "any" and f["rule"] != "positive"
                setattr(lim, f["name"], _six(v, f["none"]) + (shift if pose else 0.0))
        if L.jerk_min is not None or L.jerk_max is not None:
            jmin = _six(L.jerk_min, -np.inf) if L.jerk_min is not None else np.asarray(lim.delta_u_min) / dt
            jmax = _six(L.jerk_max, np.inf) if L.jerk_max is not None else np.asarray(lim.delta_u_max) / dt
            lim.set_jerk(jmin, jmax, dt)          # Δu box = dt [jerk_min, jerk_max]
        for f in _core.Limits.FLAGS:              # soft_position, soft_velocity
            setattr(lim, f["name"], getattr(L, f["name"]))
        if L.speed_limit is not None:
            self.make_speed_limits().apply(lim)
        return lim

    def make_speed_limits(self):
        """``limits.speed_limit`` as an :class:`mpic.safety.SpeedLimits`, or None without one."""
        from mpic import safety
        if self.limits.speed_limit is None:
            return None
        s = self.limits.speed_limit
        if s.preset == "reduced":
            return safety.reduced_speed_limits(n_faces=s.n_faces, plane=s.plane)
        kw = dict(payload=s.payload, transient=s.transient, n_faces=s.n_faces, plane=s.plane)
        if s.robot_mass is not None:
            kw["robot_mass"] = s.robot_mass
        return safety.speed_limits_for(s.preset, **kw)

    def make_controller(self, dt: float | None = None):
        """``"ic"`` (impedance control, eq. 6: build it from :meth:`make_impedance`) or an
        mpic.MPIC (eq. 15-25) with the file's limits and settings (every mpic.MpicSettings
        field of ``controller``) at period dt [s] (default 1/rate)."""
        if self.controller.type == "ic":
            return "ic"
        from mpic import _core
        dt = self.dt if dt is None else float(dt)
        c = self.controller
        return _core.MPIC(self.make_impedance(), limits=self.make_limits(dt), settings=c.settings(dt))

    def make_reference(self, p0):
        """The reference (mpic.references.Reference) starting at the pose p0 (3 or 6 values,
        task frame): ``ref(t)`` -> (p, v, a), ``ref.horizon(t, dt, H)``."""
        from mpic import references as refs
        r = self.reference
        p0 = refs.pose6(p0, "p0")
        if r.type == "hold":
            return refs.ConstantReference(p0)
        if r.type == "circle":
            dur = None if r.turns is None else r.turns * r.period + r.ramp
            return refs.CircleReference(p0, r.radius, r.period, r.plane, center=r.center,
                                        t0=r.start, ramp=r.ramp, duration=dur, approach=r.approach)
        W = [p0]
        for p in r.points:
            q = np.r_[np.asarray(p, float), np.zeros(6 - len(p))]
            W.append(p0 + q)
        return refs.PolynomialPathReference(np.array(W), r.durations, t0=r.start)

    def make_arm(self):
        """The arm (mpic.sim.arm.Arm) of ``robot``."""
        from mpic.sim.arm import load_arm
        rb = self.robot
        return load_arm(rb.model, rb.ee_frame, ee_offset=rb.ee_offset, home=rb.home,
                        torque_limits=rb.torque_limits, friction=rb.friction,
                        base_dir=self._base_dir, package_dirs=tuple(rb.package_dirs),
                        collision=rb.collision)

    def scene_kwargs(self, arm=None) -> dict:
        """Keyword arguments of mpic.sim.scene.build_scene for ``scene``."""
        from mpic.sim.scene import Box
        s = self.scene
        kw = dict(table=s.table, timestep=s.timestep, friction=s.friction, hover=s.hover,
                  table_height=s.table_height, obstacle=None)
        if arm is not None:
            kw["robot"] = arm
        if s.payload.mass > 0:
            kw["payload"] = dict(mass=s.payload.mass, com=list(s.payload.com))
        if s.obstacle is not None:
            if arm is not None and (arm.builtin != "iiwa14" or arm.ee_site != "tip"):
                origin = np.asarray(arm.ee_home[:2], float)
            else:
                origin = np.array([0.55, 0.0])
            o = s.obstacle
            kw["obstacle"] = Box(center_xy=tuple(origin + np.asarray(o.center, float)),
                                 half_size=tuple(o.half_size), yaw=o.yaw)
            kw["obstacle_friction"] = o.friction
        return kw

    def make_simulation(self, *, out=None, seed=None, duration=None, **kw):
        """The whole task as a mpic.sim.Simulation (extra keywords go to it)."""
        from mpic.sim import Simulation
        arm = self.make_arm()
        rb = self.robot
        scene = self.scene_kwargs(arm)
        robot = None
        if rb.controller_model is not None:
            from mpic.sim.scene import build_scene, task_frame
            model = build_scene(**scene)
            kw.setdefault("model", model)
            robot = arm.robot_model(rb.controller_model, rb.controller_ee_frame,
                                    rb.controller_ee_offset, base_dir=self._base_dir,
                                    task_origin=task_frame(model))
        dt = self.dt
        ctrl = self.make_controller(dt)
        if "impedance_schedule" not in kw:
            kw["impedance_schedule"] = self.make_impedance_schedule()
        if "tank" not in kw:
            kw["tank"] = self.make_tank()
        sensors = dict(self.sensors.kwargs())
        sensors.update(kw.pop("sensors", None) or {})
        kw["sensors"] = sensors
        arm_settings = self.arm_controller.overrides()
        arm_settings.update(kw.pop("arm_settings", None) or {})
        if arm_settings:
            kw["arm_settings"] = arm_settings
        L = self.limits
        if self.controller.type == "ic" and "task_velocity_limits" not in kw and \
                (L.velocity_min is not None or L.velocity_max is not None):
            # IC: the file's speed bound for the safety filter (arm_controller.task_velocity_filter)
            kw["task_velocity_limits"] = (_six(L.velocity_min, -np.inf) if L.velocity_min is not None
                                          else np.full(6, -np.inf),
                                          _six(L.velocity_max, np.inf) if L.velocity_max is not None
                                          else np.full(6, np.inf))
        if self.push is not None and "disturbance" not in kw:
            from mpic.sim import HandPush
            p = self.push
            kw["disturbance"] = HandPush(p.t0, duration=p.duration, force=p.force, direction=p.direction,
                                         body=p.body)
        return Simulation(ctrl, lambda sim: self.make_reference(sim.p0),
                          duration=self.duration if duration is None else duration,
                          control_rate=self.controller.rate, timestep=self.scene.timestep,
                          impedance=self.impedance_dict(), horizon=self.controller.horizon,
                          scene=scene, arm=arm, robot=robot, out=out,
                          seed=self.seed if seed is None else seed, **kw)
