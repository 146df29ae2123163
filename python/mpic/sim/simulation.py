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
from mpic._core import ArmFlag
from mpic.assets import IIWA14_XML
from mpic.controllers import PAPER_IMPEDANCE, STATUS_BRAKE, make_controller
from mpic.logs.log import FAULT_COLUMNS, IMPEDANCE_COLUMNS, SimLog, columns
from mpic.model.arm import Arm
from mpic.model.robot_model import RobotModel
from mpic.references import M_TASK, ConstantReference, Reference, ReferenceTable
from mpic.sim.scene import build_scene, task_frame
from mpic.model.tool import payload_inertia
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
        (e.g. to set ``sim.data.xfrc_applied``).
    callback: ``fn(sim, k)`` called after every control step k (truth logging in tests).
    scene: keyword arguments for :func:`mpic.sim.scene.build_scene`, or ``model`` a
        compiled MjModel to use instead.
    arm: a :class:`mpic.model.arm.Arm` (any MJCF/URDF arm, e.g. ``Arm("fr3")``): the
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
                 arm_settings: dict | None = None):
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
            raise ValueError(f"arm={arm!r}: expected a mpic.model.arm.Arm")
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
        self.q0 = self.sensors.joints.q.copy()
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
        """Run ``duration`` seconds (default: the constructor's) and return the log."""
        duration = self.duration if duration is None else float(duration)
        n = int(round(duration / self.dt))
        vi = self.variable_impedance
        cols = (columns(self.n) + (list(FAULT_COLUMNS) if self.log_flags else [])
                + (list(IMPEDANCE_COLUMNS) if vi is not None else []))
        log = SimLog(n, self.out, flush_rows=max(1, int(round(1.0 / self.dt))), columns=cols)
        self.log = log
        self.flags = np.zeros(n, dtype=np.int64)       # FaultFlag bits per step
        self.ctrl_flags = np.zeros(n, dtype=np.int64)  # MpicOutput.flags per step
        log_flags = self.log_flags
        prof = self.profile
        if prof:
            self.times = StepTimes(*(np.zeros(n) for _ in range(5)))
            T = self.times
        m, d = self.model, self.data
        sensors, ctrl = self.sensors, self.controller
        arm = self.arm_controller
        nsub, dt, H, mpc = self.nsub, self.dt, self.horizon, self.mpc
        friction = self.contact_friction
        friction_every_step = self.friction_every_step
        custom, custom_mpc = self.custom_law, self.custom_law and mpc
        feed_raw = self.robot.payload_removed     # eq. 1 gets the raw sensor wrench (tool removed)
        disturbance, callback = self.disturbance, self.callback
        x0 = np.zeros(3 * M_TASK)
        xr = np.zeros((H, 3 * M_TASK))
        u_prev = self.u_prev
        pc = time.perf_counter
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=round(duration, 3), unit="sim s", dynamic_ncols=True,   # n: 0.1 s steps
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}, {rate_fmt}]")
            bar_every = max(1, int(round(0.1 / dt)))
        ctime = self.controller_time
        stale_timeout, ft_timeout = self.stale_timeout, self.ft_timeout
        acc, v_prev = sensors.acc_filter, np.zeros(M_TASK)
        nan = float("nan")
        F_BRAKE, F_CMD, F_TAU = int(FaultFlag.BRAKE), int(FaultFlag.CMD_NONFINITE), int(FaultFlag.TAU_NONFINITE)
        F_SAT, F_GAP, F_TIMEOUT = int(FaultFlag.TAU_SATURATED), int(FaultFlag.TIME_GAP), int(FaultFlag.FT_TIMEOUT)
        A_BRAKE, A_CMD = int(ArmFlag.BRAKE), int(ArmFlag.COMMAND_NONFINITE)
        A_TAU, A_SAT = int(ArmFlag.TORQUE_NONFINITE), int(ArmFlag.SATURATED)
        nj = self.n
        LQ, LDQ, LTAU, LF, LCF = log.Q, log.DQ, log.TAU, log.FLAGS, log.CTRL_FLAGS
        if vi is not None:
            i0 = log.index[IMPEDANCE_COLUMNS[0]]
            LVI = slice(i0, i0 + len(IMPEDANCE_COLUMNS))
        # the reference is a function of time only: sampled for a block of steps at once
        table = ReferenceTable(self.reference, dt, H if mpc else 1, block=max(1, int(round(1.0 / dt))))
        k0 = self.k
        try:
            for k in range(n):
                t = self.t
                t0 = pc()
                table.reference = self.reference
                meas = sensors.measure(d)                              # 1. sensing
                self.last = meas
                t1 = pc()
                flags = meas.flags
                if meas.ft_age > ft_timeout:
                    flags |= F_TIMEOUT
                brake = (meas.stale and meas.age >= stale_timeout) or bool(flags & F_TIMEOUT)
                P, V, A = table.at(self.k)                             # references over the horizon
                if vi is not None:                                     # online impedance (+ tank)
                    imp_new = vi.update(t, meas.f, arm, meas.q, meas.dq, P[0], V[0])
                    if imp_new is not None:
                        arm.set_impedance(imp_new)
                u_cmd = None
                if custom and not brake:                               # the caller's own law
                    p_c, v_c = arm.task_state(meas.q, meas.dq)
                    x0[0:6], x0[6:12], x0[12:18] = v_c, p_c, meas.f    # x = [p_dot, p, f]
                    xr[:, 0:6], xr[:, 6:12] = V, P
                    if custom_mpc:
                        u_cmd = np.asarray(ctrl.update(x0, u_prev, xr, A).u, float)
                    else:
                        u_cmd = np.asarray(ctrl.update(x0, xr[0], A[0]), float)
                out = arm.step(meas.stamp if ctime else nan, meas.q, meas.dq, meas.f, P, V, A,
                               wrench_ff=meas.f_ff if feed_raw else None, brake=brake, u=u_cmd)
                t2 = pc()                                              # 2.-3. C++ step: IC / MPIC, eqs. 1-4
                af = out.flags
                if af & A_BRAKE:
                    flags |= F_BRAKE
                if af & A_CMD:
                    flags |= F_CMD
                if af & A_TAU:
                    flags |= F_TAU
                if af & A_SAT:
                    flags |= F_SAT
                tau, u = out.tau, out.u
                status = float(STATUS_BRAKE) if af & A_BRAKE else float(out.status.value)
                slack, solve_time = out.slack, out.solve_time
                ctrl_flags = out.mpic_flags
                p, v = out.p, out.v
                if flags & F_GAP:
                    acc.reset(0.0)
                    v_prev[:] = v
                a = acc((v - v_prev) / dt).copy()                      # estimated acceleration (log)
                v_prev[:] = v
                meas.p, meas.v, meas.a = p, v, a
                t3 = pc()
                d.ctrl[:nj] = tau
                if disturbance is not None:
                    disturbance(self, t)
                if friction is not None:                               # explicit tool friction
                    if friction_every_step:
                        for _ in range(nsub):
                            friction.apply(m, d)
                            mujoco.mj_step(m, d)
                    else:
                        friction.apply(m, d)
                        mujoco.mj_step(m, d, nsub)                     # 4. physics
                else:
                    mujoco.mj_step(m, d, nsub)                         # 4. physics
                t4 = pc()
                u_prev[:] = u
                row = log.next_row()                                   # 5. log
                f = meas.f
                pr, vr, ar = P[0], V[0], A[0]
                row[0] = t
                row[1:4] = p[:3]
                row[4:7] = v[:3]
                row[7:10] = a[:3]
                row[10:13] = u[:3]
                row[13:16] = f[:3]
                row[16:19] = pr[:3]
                row[19:22] = vr[:3]
                row[22:25] = ar[:3]
                row[25] = status
                row[26] = slack
                row[27] = solve_time
                row[28:31] = p[3:]
                row[31:34] = v[3:]
                row[34:37] = u[3:]
                row[37:40] = f[3:]
                row[LQ] = meas.q                                # q1..qn, dq1..dqn, tau1..taun
                row[LDQ] = meas.dq
                row[LTAU] = tau
                self.flags[k] = flags
                self.ctrl_flags[k] = ctrl_flags
                if log_flags:
                    row[LF] = flags
                    row[LCF] = ctrl_flags
                if vi is not None:
                    row[LVI] = vi.row
                self.k += 1
                self.t = self.k * dt
                if callback is not None:
                    callback(self, k)
                if prof:
                    t5 = pc()
                    T.sensing[k] = t1 - t0
                    T.controller[k] = t2 - t1
                    T.torque[k] = t3 - t2
                    T.physics[k] = t4 - t3
                    T.logging[k] = t5 - t4
                if bar is not None and (k + 1) % bar_every == 0:
                    bar.update(round(bar_every * dt, 6))
        finally:
            log.close()
            if bar is not None:
                bar.n = min(bar.total, round((self.k - k0) * dt, 3))   # the time simulated, exactly
                bar.refresh()
                bar.close()
        return log


    # ------------------------------------------------------------------
    def status_history(self) -> dict:
        """What happened in the last run: ``controller`` = the core's status_counts()
        (if the controller has it), ``arm`` = the arm controller's status_counts() (every step,
        the braking ones included), ``loop`` = number of steps per logged status value
        and per FaultFlag, ``events`` = list of (t [s], "set"/"cleared", flag name) at
        every change of the flags."""
        out = {"controller": None, "arm": dict(self.arm_controller.status_counts()), "loop": {},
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
