"""Closed-loop simulation: MuJoCo plant, real-robot-like sensing, IC or MPIC.

One control step (default 500 Hz, paper IV-B) does:

1. sense (encoders, filtered velocity, FK, F/T sensor) -> p, p_dot, f_ext (task frame);
2.-3. one :class:`mpic.ArmController` step (C++): dynamics of the measured state, task state
   p, p_dot, IC (eq. 6) or MPIC (eq. 23, QP over the horizon) -> task acceleration u, the
   task-space linearization (eqs. 1-4) + nullspace posture -> joint torques, clipped;
4. hold the torques for control_period / timestep physics steps (``mj_step`` with nstep);
5. log one row.

Faults (``faults=[...]`` of :mod:`mpic.sim.sensors` injectors): the sensors hold the last
accepted F/T reading on NaN/Inf or an implausible jump, and mark a packet that does not
advance (sequence number / time stamp) as stale.  On a stale packet (after
``stale_timeout``), a F/T sample older than ``ft_timeout``, or a non-finite command
or torque, the arm controller brakes: it dead-reckons the joint state from the last
fresh sample and commands the joint deceleration dq/brake_time_constant with gravity and
tool-weight compensation (status STALE_INPUT in the log).  The torque sent to the
motors is always finite and within the limits; the log's ``flags`` column has the
:class:`mpic.sim.sensors.FaultFlag` bits of every step, ``ctrl_flags`` the core's
``MpicOutput.flags``; :meth:`Simulation.status_history` summarizes both.

Python API: :class:`Simulation`, :func:`run_closed_loop`; CLI: ``mpic simulate``
(:mod:`mpic.cli.simulate`).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import mujoco
import numpy as np

from mpic import _core
from mpic._checks import check_number
from mpic.assets import IIWA14_XML
from mpic.controllers import PAPER_IMPEDANCE, STATUS_BRAKE, make_controller, safety_messages
from mpic.logs.log import FAULT_COLUMNS, IMPEDANCE_COLUMNS, SimLog, columns
from mpic.sim.arm import Arm
from mpic.model.robot_model import RobotModel
from mpic.references import M_TASK, ConstantReference, Reference, ReferenceTable
from mpic.sim.scene import build_scene, task_frame
from mpic.model.tool import payload_inertia
from mpic.sim.native import sim_core
from mpic.sim.sensors import FaultFlag, RobotSensors, SensorFault

__all__ = ["Simulation", "StepTimes", "run_closed_loop"]


@dataclass
class StepTimes:
    """Per-control-step wall times [s] when profiling is on."""
    physics: np.ndarray
    sensing: np.ndarray      # encoders, filters, FK of the measured q, F/T
    controller: np.ndarray   # reference sampling + the C++ arm step (dynamics, IC / MPIC, eqs. 1-4)
    torque: np.ndarray       # flags and the acceleration estimate for the log
    logging: np.ndarray


class Simulation:
    """Closed-loop simulation of the iiwa 14 on the table.

    controller: "ic", "mpic", or an object with ``update(x0, x_ref, u_ref)`` (IC-like,
        returns u) or, if it has an attribute ``horizon``, MPIC-like
        ``update(x0, u_prev, x_ref (H,3m), u_ref (H,m))`` returning an object with
        ``u, status, slack, solve_time``.
    reference: a :class:`Reference` (default: hold the initial pose), or a callable
        ``fn(sim) -> Reference`` evaluated after the initial state is known.
    control_rate: [Hz]; timestep: physics step [s] (<= 1 ms); control_period must be
        an integer multiple of timestep.
    q0: initial joint positions [rad] (default: keyframe "home"), robot at rest.
    R_ref: reference orientation (default: the initial ee orientation).
    posture: (q_target, stiffness [Nm/rad], damping [Nms/rad]) of the nullspace term;
        q_target None = q0; set stiffness = damping = 0 to disable.
    disturbance: ``fn(sim, t)`` called before the physics of every control step
        (e.g. to change ``sim.data.xfrc_applied``: replace only your own part of it, as
        :class:`mpic.sim.HandPush` does, since the tool's explicit friction writes its part there).
    callback: ``fn(sim, k)`` called after every control step k (truth logging in tests).
    scene: keyword arguments for :func:`mpic.sim.scene.build_scene`, or ``model`` a
        compiled MjModel to use instead.
    arm: a :class:`mpic.sim.arm.Arm` (any MJCF/URDF arm, e.g. ``Arm("fr3")``): the
        scene is built around it, the controller model comes from
        ``arm.robot_model()`` and the sensors read its joints and F/T site (default:
        the bundled iiwa 14).  ``q0`` and the posture then have ``arm.n`` entries.
    sensors: keyword arguments for :class:`mpic.sim.sensors.RobotSensors`.
    out: CSV path (optional), flushed about once per simulated second.
    faults: fault injectors (:class:`mpic.sim.sensors.FTDropout`, ``FTSpike``,
        ``SensorFreeze``, ``EncoderDropout``) applied to the sensor packets.
    brake_time_constant: [s] joint velocities decay as exp(-t / this) while braking.
    stale_timeout: [s] brake once the newest packet is this old (0 = at the first
        stale packet); ft_timeout: [s] brake when no F/T sample was accepted for this long.
    log_flags: append the columns ``flags`` and ``ctrl_flags`` to the log (None = when
        ``faults`` are given); the flags are always kept in ``sim.flags``.
    controller_time: pass the packet time stamp to the core MPIC's update (its own
        stale check, Status.STALE_INPUT); None = when ``faults`` are given.
    impedance_schedule: online variable impedance, ``fn(t, f) -> mpic.Impedance`` (e.g.
        :class:`mpic.schedules.TimeSchedule`, ``ContactSchedule``; f = the wrench the
        controller uses): the desired impedance of every tick.
    tank: an :class:`mpic.EnergyTank` holding the initial impedance: each change of the
        impedance passes through it (:mod:`mpic.schedules`).  With either, the log gets the
        columns :data:`mpic.logs.log.IMPEDANCE_COLUMNS`; needs the core IC or MPIC.
    task_velocity_limits: (velocity_min, velocity_max), 6 values each [m/s; rad/s], the task
        speed bound of the IC's safety filter (with ``arm_settings={"task_velocity_filter": True}``;
        docs/theory.md §9, TV1-TV2); default under IC: ``limits``' velocity box, if given.
    arm_settings: fields of :class:`mpic.ArmSettings` for the arm controller, over the ones the
        simulation sets (friction compensation, velocity lead, braking, pseudo-inverse damping,
        no time-gap check); e.g. ``{"torque_cutoff": 100.0}`` (task files: ``arm_controller``).
    """

    def __init__(self, controller="ic", reference=None, *, duration: float = 10.0,
                 control_rate: float = 500.0, timestep: float = 0.001,
                 impedance: dict | None = None, horizon: int = 5, limits=None, weight=None,
                 q0=None, R_ref=None, posture=(None, 10.0, 4.0),
                 disturbance: Callable | None = None, callback: Callable | None = None,
                 scene: dict | None = None, model: mujoco.MjModel | None = None,
                 sensors: dict | None = None, robot: RobotModel | None = None,
                 out: str | os.PathLike | None = None, profile: bool = False,
                 seed: int = 0,
                 faults: Sequence[SensorFault] | None = None, brake_time_constant: float = 0.1,
                 stale_timeout: float = 0.0, ft_timeout: float = 0.25,
                 controller_time: bool | None = None, log_flags: bool | None = None,
                 arm: Arm | None = None, impedance_schedule: Callable | None = None, tank=None,
                 arm_settings: dict | None = None, task_velocity_limits=None):
        check_number("control_rate", control_rate, lo=0.0, lo_open=True, unit="Hz")
        check_number("duration", duration, lo=0.0, unit="s")
        check_number("timestep", timestep, lo=0.0, lo_open=True, unit="s")
        check_number("brake_time_constant", brake_time_constant, lo=0.0, lo_open=True, unit="s")
        check_number("stale_timeout", stale_timeout, lo=0.0, unit="s")
        check_number("ft_timeout", ft_timeout, lo=0.0, lo_open=True, unit="s", allow_inf=True)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon={horizon!r}: must be an integer >= 1")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed={seed!r}: must be an integer")
        faults = list(faults or [])
        for i, f in enumerate(faults):
            if not isinstance(f, SensorFault):
                raise ValueError(f"faults[{i}]={f!r}: expected a mpic.sim.sensors.SensorFault "
                                 "(FTDropout, FTSpike, SensorFreeze, EncoderDropout)")
        self.faults = faults
        self.log_flags = bool(faults) if log_flags is None else bool(log_flags)
        self.brake_time_constant = float(brake_time_constant)
        self.stale_timeout, self.ft_timeout = float(stale_timeout), float(ft_timeout)
        self.dt = 1.0 / float(control_rate)
        if arm is not None and not isinstance(arm, Arm):
            raise ValueError(f"arm={arm!r}: expected a mpic.sim.arm.Arm")
        self.arm = arm
        n = 7 if arm is None else arm.n      # joints of the arm
        self.n = n
        self.ft_body = "ft_sensor" if arm is None else arm.ft_body
        self.ee_site = "tip" if arm is None else arm.ee_site
        if model is None:
            sc = dict(scene or {})
            sc.setdefault("timestep", timestep)
            if arm is not None:
                sc.setdefault("robot", arm)
            model = build_scene(**sc)
        self.model = model
        self.timestep = float(model.opt.timestep)
        from mpic.sim.contact import explicit_friction
        self.contact_friction = explicit_friction(model)   # None: the solver's friction cone
        self.friction_every_step = False   # True: recompute it before every physics step
        nsub = self.dt / self.timestep
        self.nsub = int(round(nsub))
        if self.nsub < 1 or abs(nsub - self.nsub) > 1e-9 * max(1.0, nsub):
            raise ValueError(f"control_rate={control_rate!r}: the control period {self.dt} s must "
                             f"be an integer multiple of the physics timestep {self.timestep} s")
        self.data = mujoco.MjData(model)
        if q0 is None:
            kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
            if kid >= 0:
                mujoco.mj_resetDataKeyframe(model, self.data, kid)
        else:
            q0 = np.asarray(q0, float)
            if q0.shape != (n,):
                raise ValueError(f"q0: expected {n} joint positions [rad], got shape {q0.shape}")
            self.data.qpos[:n] = q0
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(model, self.data)

        if robot is None and arm is not None:
            robot = arm.robot_model(task_origin=task_frame(model))
        if robot is None:
            # the tool after the F/T sensor is taken out of the controller's model and the
            # raw sensor wrench is fed forward instead (exact linearization of the arm)
            robot = RobotModel.from_mjcf(IIWA14_XML, task_origin=task_frame(model))
            robot.remove_payload(payload_inertia(model))
        if robot.n != n:
            raise ValueError(f"robot: the controller model has {robot.n} joints, the arm {n}")
        self.robot = robot
        self.robot.task_origin = task_frame(model)
        skw = dict(sensors or {})
        skw.setdefault("seed", seed)
        if arm is not None:
            skw.setdefault("joint_names", arm.joint_names)
            skw.setdefault("ft_site", arm.ft_site)
            skw.setdefault("ft_body", arm.ft_body)
            skw.setdefault("ft_sensors", (arm.ft_force, arm.ft_torque))
        if faults:
            skw["faults"] = list(skw.get("faults", [])) + faults
        self.sensors = RobotSensors(model, self.robot, self.dt, **skw)
        self.sensors.reset(self.data)
        # velocity lag of the estimate (finite difference dt/2 + low-pass) plus half a
        # hold period: friction compensation looks ahead by this much
        a = self.sensors.joints.filter.alpha
        self.robot.velocity_lead = self.dt * (1.0 + (1.0 - a) / a)
        self.q0 = self.sensors.q.copy()
        # reference orientation: initial orientation from FK of the measured q
        self.robot.R_ref = self.robot.R.copy() if R_ref is None else RobotModel._check_rot("R_ref", R_ref)
        self.p0 = self.robot.task_pose()

        q_t, kp, kd = posture
        self.q_posture = self.q0.copy() if q_t is None else np.asarray(q_t, float).reshape(n)
        self.kp_posture, self.kd_posture = kp, kd

        if isinstance(controller, str):
            self.kind = controller
            controller = make_controller(controller, impedance, self.dt, horizon, limits, weight)
        else:
            self.kind = "mpic" if hasattr(controller, "horizon") else "ic"
        self.controller = controller
        core = _core
        is_core_mpic = isinstance(controller, core.MPIC)
        # pass the measurement time stamp to the core MPIC (its own stale check)
        self.controller_time = (bool(faults) if controller_time is None else bool(controller_time)) \
            and is_core_mpic
        self.mpc = hasattr(controller, "horizon") if self.kind != "ic" else False
        self.horizon = int(getattr(controller, "horizon", horizon)) if self.mpc else 1
        # The control step (eqs. 1-4, IC or MPIC, safety paths) runs in C++: mpic.ArmController.
        # The core IC and MPIC run inside it; any other controller object computes u in Python
        # and the step takes it as its command (``step(..., u=)``).
        self.custom_law = False
        if is_core_mpic:
            imp_core, inner = controller.impedance, controller
        elif isinstance(controller, core.ImpedanceController):
            imp_core, inner = controller.impedance, None
        else:
            imp = dict(PAPER_IMPEDANCE if impedance is None else impedance)
            imp_core, inner = core.Impedance(imp["mass"], imp["damping"], imp["stiffness"]), None
            self.custom_law = True
        arm_kw = dict(compensate_damping=self.robot.friction_compensation,
                      velocity_lead=self.robot.velocity_lead, brake_time_constant=self.brake_time_constant,
                      pinv_damping=self.robot.pinv_damping, pinv_threshold=self.robot.pinv_threshold,
                      max_time_gap=float("inf"))   # the sensors restart the velocity filter after gaps
        arm_kw.update(arm_settings or {})            # the caller's (task file: arm_controller)
        self.arm_controller = core.ArmController(self.robot.arm_model(), imp_core, dt=self.dt,
                                                 controller=inner, **arm_kw)
        self.arm_controller.task_origin = self.robot.task_origin
        if task_velocity_limits is None and self.kind == "ic" and limits is not None:
            task_velocity_limits = (limits.velocity_min, limits.velocity_max)
        if task_velocity_limits is not None:   # the IC's task speed filter (task_velocity_filter)
            self.arm_controller.task_velocity_limits = task_velocity_limits
        self.arm_controller.R_ref = self.robot.R_ref
        self.sensors.attach(self.arm_controller)       # the wrench at the ee, by the C++ kinematics
        self.variable_impedance = None                 # online impedance: mpic.schedules
        if impedance_schedule is not None or tank is not None:
            if self.custom_law:
                raise ValueError("impedance_schedule / tank: need the core IC or MPIC (controller "
                                 "'ic', 'mpic' or an mpic.MPIC; a custom law computes its own u)")
            from mpic.schedules import VariableImpedance
            self.variable_impedance = VariableImpedance(impedance_schedule, tank, imp_core, self.dt)
        if np.any(np.asarray(kp) != 0) or np.any(np.asarray(kd) != 0):
            self.arm_controller.posture = (self.q_posture, kp, kd)
        if reference is None:
            reference = ConstantReference(self.p0)
        elif not isinstance(reference, Reference) and callable(reference):
            reference = reference(self)
        if not isinstance(reference, Reference):
            raise ValueError("reference: expected a mpic.references.Reference or fn(sim) -> Reference")
        self.reference = reference
        self.disturbance, self.callback = disturbance, callback
        self.duration = float(duration)
        self.out = SimLog.check_path(out)   # .csv or .mcap (ValueError naming the path otherwise)
        self.profile = profile
        self.u_prev = np.zeros(M_TASK)
        self.k = 0
        self.t = 0.0
        self.log: SimLog | None = None
        self.times: StepTimes | None = None
        self.last = None  # last Measurement

    # ------------------------------------------------------------------
    def run(self, duration: float | None = None, progress: bool = False) -> SimLog:
        """Run ``duration`` seconds (default: the constructor's) and return the log.

        The tick is C++ (``mpic._core.sim.SimLoop``: sensing, the arm step, the loop's flags,
        physics, the log row). Without Python hooks (disturbance, callback, faults, a custom
        law, online impedance, profiling) whole blocks of ticks run in one call; with them, the
        tick's phases are called one by one and the hooks run between them."""
        duration = self.duration if duration is None else float(duration)
        n = int(round(duration / self.dt))
        vi = self.variable_impedance
        cols = (columns(self.n) + (list(FAULT_COLUMNS) if self.log_flags else [])
                + (list(IMPEDANCE_COLUMNS) if vi is not None else []))
        log = SimLog(n, self.out, flush_rows=max(1, int(round(1.0 / self.dt))), columns=cols)
        self.log = log
        self.flags = np.zeros(n, dtype=np.int64)       # FaultFlag bits per step
        self.ctrl_flags = np.zeros(n, dtype=np.int64)  # MpicOutput.flags per step
        if self.profile:
            self.times = StepTimes(*(np.zeros(n) for _ in range(5)))
        loop = self._make_loop(log)
        dt, H = self.dt, self.horizon if self.mpc else 1
        bar = None
        bar_every = n
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=round(duration, 3), unit="sim s", dynamic_ncols=True,   # n: 0.1 s steps
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}, {rate_fmt}]")
            bar_every = max(1, int(round(0.1 / dt)))
        # the reference is a function of time only: sampled for a block of steps at once
        table = ReferenceTable(self.reference, dt, H, block=max(1, int(round(1.0 / dt))))
        hooks = (self.disturbance is not None or self.callback is not None or self.custom_law
                 or vi is not None or self.profile or bool(self.sensors.faults))
        k0 = self.k
        try:
            if hooks:
                for k in range(n):
                    self._tick(k, loop, table, log)
                    if bar is not None and (k + 1) % bar_every == 0:
                        bar.update(round(bar_every * dt, 6))
            else:
                sensors, k = self.sensors, 0
                chunk = min(log.flush_rows, bar_every, sensors.core.noise_capacity - 4096)
                while k < n:
                    P, V, A = table.span(self.k, min(n - k, chunk - k % chunk))
                    c = len(P)
                    sensors.feed_noise(c)
                    loop.run(self.k, P, V, A, log.reserve(c), self.flags[k:k + c], self.ctrl_flags[k:k + c])
                    k += c
                    self.k += c
                    self.t = self.k * dt
                    if bar is not None and k % bar_every == 0:
                        bar.update(round(bar_every * dt, 6))
                if n:
                    self._finish_tick(loop)
        finally:
            log.close()
            if bar is not None:
                bar.n = min(bar.total, round((self.k - k0) * dt, 3))   # the time simulated, exactly
                bar.refresh()
                bar.close()
        return log

    def _make_loop(self, log: SimLog):
        """The C++ tick for this run's log layout (``mpic._core.sim.SimLoop``); a later run with
        the same layout and settings continues the same loop (its acceleration estimate)."""
        key = (tuple(log.columns), bool(self.friction_every_step), self.ft_timeout, self.stale_timeout,
               self.controller_time)
        if getattr(self, "_loop", None) is not None and self._loop[0] == key:
            return self._loop[1]
        sim = sim_core()
        st = sim.LoopSettings()
        st.dt, st.nsub = self.dt, self.nsub
        st.ft_timeout, st.stale_timeout = self.ft_timeout, self.stale_timeout
        st.controller_time = self.controller_time
        st.feed_raw = bool(self.robot.payload_removed)   # eq. 1 gets the raw sensor wrench (tool removed)
        st.friction_every_step = bool(self.friction_every_step)
        st.accel_alpha = float(self.sensors.acc_filter.alpha)
        st.status_brake = float(STATUS_BRAKE)
        st.columns = len(log.columns)
        st.col_q, st.col_dq, st.col_tau = log.Q.start, log.DQ.start, log.TAU.start
        st.col_flags = -1 if log.FLAGS is None else log.FLAGS
        st.col_ctrl_flags = -1 if log.CTRL_FLAGS is None else log.CTRL_FLAGS
        fr = None if self.contact_friction is None else self.contact_friction.core
        loop = sim.SimLoop(st, self.arm_controller, self.sensors.core, fr, self.model, self.data)
        self._loop = (key, loop)
        return loop

    def _finish_tick(self, loop) -> None:
        """sim.last and u_prev after a tick (the measurement with the step's p, v, a)."""
        meas = self.sensors.last()
        out = loop.output
        meas.p, meas.v, meas.a = out.p, out.v, loop.acceleration
        self.last = meas
        self.u_prev[:] = out.u_applied

    def _tick(self, k: int, loop, table: ReferenceTable, log: SimLog) -> None:
        """One tick with the Python hooks between the C++ phases."""
        pc = time.perf_counter
        t = self.t
        t0 = pc()
        table.reference = self.reference
        meas = self.sensors.measure(self.data)                 # 1. sensing (+ faults)
        self.last = meas
        t1 = pc()
        P, V, A = table.at(self.k)                             # references over the horizon
        vi = self.variable_impedance
        arm = self.arm_controller
        if vi is not None:                                     # online impedance (+ tank)
            imp_new = vi.update(t, meas.f, arm, meas.q, meas.dq, P[0], V[0])
            if imp_new is not None:
                arm.set_impedance(imp_new)
        u_cmd = None
        if self.custom_law and not loop.brake_due:             # the caller's own law
            x0 = np.zeros(3 * M_TASK)
            p_c, v_c = arm.task_state(meas.q, meas.dq)
            x0[0:6], x0[6:12], x0[12:18] = v_c, p_c, meas.f    # x = [p_dot, p, f]
            if self.mpc:
                xr = np.zeros((self.horizon, 3 * M_TASK))
                xr[:, 0:6], xr[:, 6:12] = V, P
                u_cmd = np.asarray(self.controller.update(x0, self.u_prev, xr, A).u, float)
            else:
                xr0 = np.zeros(3 * M_TASK)
                xr0[0:6], xr0[6:12] = V[0], P[0]
                u_cmd = np.asarray(self.controller.update(x0, xr0, A[0]), float)
        loop.control(P, V, A, u_cmd)                           # 2.-3. C++ step: IC / MPIC, eqs. 1-4
        t2 = pc()
        loop.post()                                            # the loop's flags, a (log)
        out = loop.output
        meas.p, meas.v, meas.a = out.p, out.v, loop.acceleration
        t3 = pc()
        if self.disturbance is not None:
            self.disturbance(self, t)
        loop.physics()                                         # 4. physics
        t4 = pc()
        self.u_prev[:] = out.u_applied
        row = log.next_row()                                   # 5. log
        loop.log(self.k, row.reshape(1, -1), P, V, A)
        self.flags[k] = loop.flags
        self.ctrl_flags[k] = out.mpic_flags
        if vi is not None:
            i0 = log.index[IMPEDANCE_COLUMNS[0]]
            row[i0:i0 + len(IMPEDANCE_COLUMNS)] = vi.row
        self.k += 1
        self.t = self.k * self.dt
        if self.callback is not None:
            self.callback(self, k)
        if self.profile:
            T = self.times
            t5 = pc()
            T.sensing[k] = t1 - t0
            T.controller[k] = t2 - t1
            T.torque[k] = t3 - t2
            T.physics[k] = t4 - t3
            T.logging[k] = t5 - t4


    # ------------------------------------------------------------------
    def safety_messages(self) -> list[str]:
        """One line per reason the arm controller held the arm back since it was built (the
        episode; docs/safety-edges.md): "joint N at its limit from t = ... s" (N counted from
        1, the joint's braking-distance bound or its velocity limit) and "singular pose from
        t = ... s" (the damped pseudo-inverse was active). Empty when nothing held it back."""
        names = self.arm.joint_names if self.arm is not None else list(self.robot.model.names)[1:]
        return safety_messages(self.arm_controller, names)

    def status_history(self) -> dict:
        """What happened in the last run: ``controller`` = the core's status_counts() (an
        empty mapping under IC, which has none), ``arm`` = the arm controller's status_counts() (every step,
        the braking ones included), ``loop`` = number of steps per logged status value
        and per FaultFlag, ``events`` = list of (t [s], "set"/"cleared", flag name) at
        every change of the flags."""
        out = {"controller": {}, "arm": dict(self.arm_controller.status_counts()), "loop": {},
               "events": []}
        if hasattr(self.controller, "status_counts"):
            out["controller"] = dict(self.controller.status_counts())
        log = self.log
        if log is None or log.n == 0:
            return out
        st = log["status"]
        vals, cnt = np.unique(st[np.isfinite(st)].astype(int), return_counts=True)
        out["loop"]["status"] = {int(v): int(c) for v, c in zip(vals, cnt)}
        fl = self.flags[: log.n]
        for f in FaultFlag:
            if f.value:
                n = int(np.count_nonzero(fl & f.value))
                if n:
                    out["loop"][f.name] = n
        prev = 0
        for t, b in zip(log.t, fl):
            if b != prev:
                for f in FaultFlag:
                    if f.value and (b ^ prev) & f.value:
                        out["events"].append((float(t), "set" if b & f.value else "cleared", f.name))
                prev = b
        return out


def run_closed_loop(controller="ic", reference=None, duration: float = 10.0, **kwargs) -> SimLog:
    """Build a :class:`Simulation` and run it; returns the :class:`SimLog`."""
    progress = kwargs.pop("progress", False)
    return Simulation(controller, reference, duration=duration, **kwargs).run(progress=progress)
