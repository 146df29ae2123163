"""Franka FR3 driver: IC or MPIC in a 1 kHz torque loop through pylibfranka.

The control step is the simulation's, :class:`mpic.ArmController`:

1. state from the robot packet: q, dq, f_ext (see "Wrench"); the step computes
   p = [position [m]; log(R R_ref^T) [rad]] (base frame, R_ref = start orientation) and
   p_dot = J dq;
2. controller: ``mpic.MPIC`` or the impedance controller IC of the core, built by
   :func:`mpic.controllers.make_controller` (or by ``mpic.tasks`` with ``--config``);
3. one :class:`mpic.ArmController` step (C++, the simulation's): the impedance law, the
   task-space linearization tau = M nu + C + J^T f_ext + N^T tau_posture, nu = J^+(u - J'q')
   (eqs. 1-4).  The robot adds G itself: a Franka torque command is the torque *on top of*
   its own gravity compensation, so G is not sent (``robot_adds_gravity``);
4. in the same step: torque limits, libfranka's low-pass filter and torque rate limit on the
   last command the robot reports (``tau_J_d``), finite check; then ``writeOnce``;
5. one SimLog row (the columns of :data:`mpic.logs.log.COLUMNS` and ``compute_time``, the
   driver's compute time per tick [s]; the ``tau*`` columns hold the sent command, without
   the robot's own gravity term).

pylibfranka 0.21 binds the *active* control interface only (``Robot.start_torque_control()``
-> ``readOnce()`` / ``writeOnce(Torques)``), not the callback ``Robot::control``.
``writeOnce`` sends the command unchanged (checked against franky-sim: a 3 Nm step
appeared in ``tau_J_d`` of the next packet), whereas libfranka's callback loop applies
``lowpassFilter`` (100 Hz default) and ``limitRate`` (1000 Nm/s per joint).  This driver
applies the same two steps in the arm controller's output stage (``torque_cutoff``,
``max_torque_rate``), both on the last command the robot reports, ``tau_J_d``, as libfranka does; always on.

Dynamics (``dynamics=``): ``"pinocchio"`` (default) gives the arm controller the FR3 URDF
shipped in the installed franky_sim package (``franky_sim/assets/fr3.urdf``, found at run
time, finger joints locked) with the end-effector frame = flange * ``F_T_EE`` from the robot
state (:func:`fr3_arm_model`); J'q' is exact.  ``"libfranka"`` passes the terms of
``Robot.load_model()`` to each step (``mass``, ``coriolis``, ``zero_jacobian``, pose from
``O_T_EE``; :class:`LibfrankaDynamics`); J'q' is then the finite difference
(J_k - J_{k-1}) dq / period.  Measured against franky-sim at the start pose: the two
Jacobians agree to 1e-16, the mass matrices to 6.4e-3 kg m^2 (max |M| 2.78).

Wrench (``wrench=``): ``"estimate"`` feeds libfranka's estimate ``O_F_ext_hat_K``
(base axes, about the stiffness frame K = EE by default).  Its sign is the wrench the
robot exerts on the environment, which is mpic's f_ext convention (reported by users
in frankarobotics/libfranka#26 and franka_ros#254; not checked on hardware here).
``"torque"`` maps the joint estimate instead, f = (J^T)^+ tau_ext.  ``"none"`` feeds
zero.  ``"auto"`` = ``"estimate"``, or ``"none"`` when franky-sim is detected (below).
An external F/T sensor: pass ``ft_sensor=`` an object with ``read() -> (6,)`` (the
wrench the tool exerts on the environment, base axes, about the EE point [N; Nm]);
from the CLI ``--ft-sensor MODULE:FACTORY``.

franky-sim 1.0.4 (``franky-sim -s mujoco --hostname 127.0.0.1``), verified here:

* ``O_ddP_O`` is sent as zeros, so ``Model.gravity(state)`` returns zeros (libfranka
  takes gravity from ``state.O_ddP_O``).  pylibfranka's ``gravity`` has no gravity
  argument; :func:`gravity` sets ``O_ddP_O = (0, 0, -9.81)`` on the state first.
  With that, G matches the gravity part of ``tau_J`` at rest to 0.009 Nm.
* ``tau_ext_hat_filtered`` is ``tau_J`` itself (the applied torque = command + gravity),
  not an external torque: it includes gravity and the command.  ``"torque"`` therefore
  subtracts ``tau_J_d + G`` when franky-sim is detected; what is left is only model
  mismatch, since franky-sim estimates no contact at all.
* ``O_F_ext_hat_K`` (and ``K_F_ext_hat_K``) is always zero, also during motion.
* It runs slower than real time on 2 cores: its server loop steps MuJoCo, then sleeps
  to 1 ms; idle it gave 1787 ticks in 2.0 s of wall time, and the run summary prints
  ticks per wall second.  The state period (``Duration``) stays 1 ms of *simulated*
  time, so the driver keeps its clock on the robot's time, not the wall clock.
* Its MuJoCo plant (``franky_sim/assets/fr3.xml``) has joint armature (0.195 kg m^2 on
  joints 1-4, 0.074 on 5-7), viscous damping 0.21 Nms/rad and Coulomb friction
  (``frictionloss`` 1.137 Nm on joints 1-4, 0.763 / 0.44 / 0.248 on 5-7) that neither
  the URDF nor libfranka's model contain, and franky-sim adds only gravity to a torque
  command, while a real FR3 also compensates its joint friction itself.  Without these
  terms the default circle tracked to 56.6 mm max (rms 34.9); ``sim_plant="auto"``
  (when franky-sim is detected) reads them from fr3.xml, adds the armature to M and the
  friction dq * damping + frictionloss * tanh(dq / 5 mrad/s) to the command: 9.9 mm.
  Off on a real robot (``"off"``, or ``"auto"`` without franky-sim).
* No errors or reflexes are simulated (``automatic_error_recovery`` always succeeds),
  and ``RealtimeConfig.kEnforce`` fails on a kernel without real-time support: use
  ``realtime="ignore"`` there.  Detection (:func:`detect_franky_sim`): ``O_ddP_O`` all
  zero, ``O_F_ext_hat_K`` all zero and ``tau_ext_hat_filtered`` bitwise equal to a
  nonzero ``tau_J``; a real robot reports gravity in ``O_ddP_O``.

Errors: a ``ControlException`` (reflex, discontinuity, ...) during the loop is reported
with the robot's ``last_motion_errors``; up to ``max_recoveries`` times the driver calls
``automatic_error_recovery()`` and resumes with the reference held at the pose reached
(no jump back onto the path); after that, or on any other error, it calls ``stop()``
and the run fails (exit code 1 from the CLI).

External torque: the arm controller's generalized-momentum observer and its collision and
model-mismatch detection run in the driver as in the simulation (docs/safety-edges.md).  Every
``TAU_EXT_CHECK_EVERY`` ticks the driver compares the observer's ``tau_ext`` with libfranka's
own estimate ``tau_ext_hat_filtered`` (taken as the torque the robot exerts on the environment,
like ``O_F_ext_hat_K``, so minus the torque acting on the arm; on franky-sim less
``tau_J_d + G`` first, see above); a difference above the joint's mismatch threshold for
``TAU_EXT_DISAGREE_TIME`` is reported once ("external torque: ... disagree ...") and kept in
:attr:`FrankaDriver.tau_ext_check`.

Python API: :class:`FrankaDriver`; CLI: ``mpic run --robot franka`` (:mod:`mpic.cli.run`).
"""
from __future__ import annotations

import math
import os
import time
from typing import Callable

import numpy as np

from mpic._core import ArmFlag
from mpic.controllers import PAPER_IMPEDANCE, STATUS_BRAKE, make_controller, safety_messages
from mpic.drivers.base import Driver, RunStats
# the FR3's model and libfranka's conventions (pure functions, no robot I/O)
from mpic.drivers.franka_model import (DEFAULT_CUTOFF, DELTA_T, FR3_ARM_JOINTS, FR3_TORQUE_LIMITS,  # noqa: F401
                                       GRAVITY, M_TASK, MAX_CUTOFF, MAX_TORQUE_RATE, TAU_EXT_CHECK_EVERY,
                                       TAU_EXT_DISAGREE_TIME, LibfrankaDynamics, _mat4,
                                       default_limits, detect_franky_sim, fr3_arm_model,
                                       fr3_urdf_path, gravity, sim_plant_parameters)
from mpic.logs.log import COLUMNS, IMPEDANCE_COLUMNS, SimLog
from mpic.references import CircleReference, ConstantReference, Reference, ReferenceTable

_ZERO6 = np.zeros(6)          # the wrench 'none' (read-only)
_ZERO6.flags.writeable = False

__all__ = ["FR3_TORQUE_LIMITS", "MAX_TORQUE_RATE", "fr3_urdf_path", "fr3_arm_model",
           "LibfrankaDynamics", "CircleReference", "gravity",
           "detect_franky_sim", "RunStats", "FrankaDriver", "default_limits"]


class FrankaDriver(Driver):
    """IC / MPIC on a Franka FR3 through pylibfranka's torque interface.

    Lifecycle (:class:`mpic.drivers.base.Driver`): ``connect()`` starts the torque control,
    ``read_state()`` is ``readOnce()``, ``step(state, t, period)`` the arm controller step,
    ``write(cmd)`` is ``writeOnce()``, ``stop()`` stops the robot; ``run()`` loops over them.

    host: robot (or franky-sim) address; robot: an already connected ``pylibfranka.Robot``
    (or a stand-in with the same methods) instead of host.
    controller: "mpic", "ic", or a core controller object; reference: a
    :class:`mpic.references.Reference`, or ``fn(p0) -> Reference`` (default: hold the start
    pose); horizon, impedance (dict mass/damping/stiffness), limits (mpic.Limits):
    as in the simulation.  dynamics: "pinocchio" or "libfranka"; urdf: model file for
    "pinocchio" (default: franky_sim's fr3.urdf).  wrench: "auto", "estimate", "torque",
    "none"; ft_sensor: object with ``read()`` (overrides wrench).  posture: (stiffness
    [Nm/rad], damping [Nms/rad]) of the nullspace pull to the start joint positions.
    cutoff: libfranka low-pass cutoff [Hz] (1000 = off); max_recoveries: automatic error
    recoveries before giving up; realtime: "enforce" or "ignore".  arm_settings: fields of
    mpic.ArmSettings over the driver's own (task files: ``arm_controller``).
    """

    def __init__(self, host: str | None = None, *, robot=None, controller="mpic",
                 reference=None, horizon: int = 5, impedance: dict | None = None, limits=None,
                 dynamics: str = "pinocchio", urdf: str | os.PathLike | None = None,
                 wrench: str = "auto", ft_sensor=None, posture=(10.0, 2.0),
                 cutoff: float = DEFAULT_CUTOFF, max_recoveries: int = 1,
                 realtime: str = "enforce", sim_plant: str = "auto", friction_eps: float = 0.005,
                 log: Callable[[str], None] | None = None, impedance_schedule=None, tank=None,
                 arm_settings: dict | None = None):
        if dynamics not in ("pinocchio", "libfranka"):
            raise ValueError(f"dynamics={dynamics!r}: expected 'pinocchio' or 'libfranka'")
        if wrench not in ("auto", "estimate", "torque", "none"):
            raise ValueError(f"wrench={wrench!r}: expected 'auto', 'estimate', 'torque' or 'none'")
        if realtime not in ("enforce", "ignore"):
            raise ValueError(f"realtime={realtime!r}: expected 'enforce' or 'ignore'")
        if sim_plant not in ("auto", "on", "off"):
            raise ValueError(f"sim_plant={sim_plant!r}: expected 'auto', 'on' or 'off'")
        if not float(friction_eps) > 0:
            raise ValueError(f"friction_eps={friction_eps!r}: must be > 0 [rad/s]")
        if not (0.0 < float(cutoff) <= MAX_CUTOFF):
            raise ValueError(f"cutoff={cutoff!r}: must be in (0, {MAX_CUTOFF:g}] Hz")
        if ft_sensor is not None and not callable(getattr(ft_sensor, "read", None)):
            raise ValueError(f"ft_sensor={ft_sensor!r}: needs a read() method returning 6 values")
        self.say = log or (lambda s: print(s, flush=True))
        import pylibfranka as pf
        self.pf = pf
        if robot is None:
            if not host:
                raise ValueError("host: give the robot's address (or robot=)")
            cfg = pf.RealtimeConfig.kEnforce if realtime == "enforce" else pf.RealtimeConfig.kIgnore
            try:
                robot = pf.Robot(host, cfg)
            except pf.RealtimeException as e:
                raise RuntimeError(f"realtime='enforce': {e} (use realtime='ignore' / "
                                   f"--realtime ignore on a kernel without real-time support)") from e
            except pf.NetworkException as e:
                raise RuntimeError(f"host={host!r}: cannot connect: {e}") from e
        self.robot, self.host = robot, host
        self.dt = DELTA_T
        self.cutoff, self.max_recoveries = float(cutoff), int(max_recoveries)
        self.kp_posture, self.kd_posture = (float(v) for v in posture)
        self.ft_sensor = ft_sensor

        state = robot.read_once()
        self.quirks = detect_franky_sim(state)
        self.sim = self.quirks["franky_sim"]
        self.model = robot.load_model()
        self.plant = None
        if sim_plant == "on" or (sim_plant == "auto" and self.sim):
            self.plant = sim_plant_parameters()
        self.friction_eps = float(friction_eps)
        self.q0 = np.asarray(state.q, float).copy()
        T0 = _mat4(state.O_T_EE)
        armature = None if self.plant is None else self.plant["armature"]
        if dynamics == "pinocchio":
            self.arm = fr3_arm_model(_mat4(state.F_T_EE), urdf, armature=armature)
            R0, x0 = self.arm.frame_placement(self.q0)
            err = float(np.abs(x0 - T0[:3, 3]).max())
            if err > 1e-3:
                raise RuntimeError(f"urdf={str(urdf or fr3_urdf_path())!r}: forward kinematics is {err * 1e3:.1f} "
                                   f"mm off the robot's O_T_EE (wrong model or F_T_EE)")
            self.libfranka = None
        else:
            from mpic import _core
            self.arm = _core.ArmModel.external(7)
            self.arm.torque_limits = FR3_TORQUE_LIMITS
            try:                          # the joint-limit rows: ranges and speeds of the FR3 model file
                ref = fr3_arm_model(np.eye(4), urdf)
                self.arm.set_position_limits(ref.position_lower, ref.position_upper)
                self.arm.velocity_limits = ref.velocity_limits
            except (RuntimeError, ValueError) as e:
                self.say(f"warning: no FR3 model file for the joint limits ({e}); the controller keeps "
                         f"only the default velocity limit {_core.ArmModel.DEFAULT_JOINT_VELOCITY} rad/s")
            self.libfranka = LibfrankaDynamics(self.model, armature)
        if self.plant is not None:     # what a real FR3 compensates itself (franky-sim does not)
            self.arm.damping = self.plant["damping"]
            self.arm.coulomb_friction = self.plant["frictionloss"]
        self.dynamics = dynamics
        if ft_sensor is not None:
            self.wrench = "ft"
        elif wrench == "auto":
            self.wrench = "none" if self.sim else "estimate"
        else:
            self.wrench = wrench
        self.R_ref = T0[:3, :3].copy()
        self.p0 = np.r_[T0[:3, 3], 0.0, 0.0, 0.0]
        self.last_p = self.p0.copy()

        if isinstance(controller, str):
            if controller not in ("ic", "mpic"):
                raise ValueError(f"controller={controller!r}: expected 'ic' or 'mpic'")
            self.kind = controller
            controller = make_controller(controller, impedance or PAPER_IMPEDANCE, self.dt,
                                         horizon, limits if controller == "mpic" else None)
        else:
            self.kind = "mpic" if hasattr(controller, "horizon") else "ic"
        self.controller = controller
        self.horizon = int(getattr(controller, "horizon", 1)) if self.kind == "mpic" else 1
        self.arm_settings = dict(arm_settings or {})
        self.arm_controller = self._arm_controller()
        if self.kind == "ic" and limits is not None:   # the IC's task speed filter (task_velocity_filter)
            self.arm_controller.task_velocity_limits = (limits.velocity_min, limits.velocity_max)
        #: the observer against libfranka's estimate (updated every TAU_EXT_CHECK_EVERY ticks):
        #: max_diff [N m] per joint, and the first disagreement (t [s], joint 0-based, both values)
        self.tau_ext_check = {"checks": 0, "max_diff": np.zeros(7), "t": None, "joint": -1,
                              "observer": None, "libfranka": None}
        self._disagree_since = None
        self._tau_ext_thr = np.asarray(self.arm_controller.detection_thresholds["mismatch"], float)
        # online impedance (task files: impedance.schedule, tank), as in mpic simulate
        self.variable_impedance = None
        if impedance_schedule is not None or tank is not None:
            from mpic.schedules import VariableImpedance
            self.variable_impedance = VariableImpedance(impedance_schedule, tank,
                                                        self.controller.impedance, self.dt)
        if reference is None:
            reference = ConstantReference(self.p0)
        elif not isinstance(reference, Reference) and callable(reference):
            reference = reference(self.p0.copy())
        if not isinstance(reference, Reference):
            raise ValueError("reference: expected a mpic.references.Reference or fn(p0) -> Reference")
        self.reference = reference
        self._stop = False

    def _arm_controller(self):
        """The C++ control step: IC / MPIC, eqs. 1-4 without G (the robot adds it), libfranka's
        low-pass and torque rate limit, posture pull to the start joint positions."""
        from mpic import _core
        ctrl = self.controller
        if isinstance(ctrl, _core.MPIC):
            imp, inner = ctrl.impedance, ctrl
        elif isinstance(ctrl, _core.ImpedanceController):
            imp, inner = ctrl.impedance, None
        else:
            raise ValueError(f"controller={ctrl!r}: expected 'mpic', 'ic' or a mpic.MPIC")
        plant = self.plant is not None
        kw = dict(robot_adds_gravity=True, torque_cutoff=self.cutoff if self.cutoff < MAX_CUTOFF else 0.0,
                  max_torque_rate=MAX_TORQUE_RATE, compensate_damping=plant, compensate_coulomb=plant,
                  friction_velocity=self.friction_eps, max_time_gap=float("inf"))
        kw.update(self.arm_settings)               # task file: arm_controller
        arm = _core.ArmController(self.arm, imp, dt=self.dt, controller=inner, **kw)
        arm.R_ref = self.R_ref
        if self.kp_posture != 0.0 or self.kd_posture != 0.0:
            arm.posture = (self.q0, self.kp_posture, self.kd_posture)
        return arm

    name = "franka"

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        """Start pylibfranka's torque control (the active control interface)."""
        self._active = self.robot.start_torque_control()

    def read_state(self):
        """(state, period [s]) of the next robot packet (blocks on the robot's 1 kHz clock)."""
        state, period = self._active.readOnce()
        return state, period.to_sec()

    def write(self, command) -> None:
        self._active.writeOnce(command)

    def stop(self) -> None:
        self.robot.stop()

    # ------------------------------------------------------------------
    def _wrench(self, state, J):
        src = self.wrench
        if src == "none":
            return _ZERO6
        if src == "ft":
            f = np.asarray(self.ft_sensor.read(), float).reshape(6)
            return f
        if src == "estimate":
            return np.asarray(state.O_F_ext_hat_K, float)
        tau_ext = np.asarray(state.tau_ext_hat_filtered, float)
        if self.sim:     # franky-sim: tau_ext_hat_filtered = applied torque = tau_J_d + G
            tau_ext = tau_ext - np.asarray(state.tau_J_d, float) - gravity(self.model, state)
        return np.linalg.lstsq(J.T, tau_ext, rcond=1e-6)[0]   # (J^T)^+ tau_ext

    def run(self, duration: float, out: str | os.PathLike | None = None) -> tuple[SimLog, RunStats]:
        """Run ``duration`` seconds of robot time; returns (log, stats)."""
        pf, robot = self.pf, self.robot
        n_rows = int(math.ceil(duration / self.dt)) + 2
        vi_cols = [] if self.variable_impedance is None else list(IMPEDANCE_COLUMNS)
        log = SimLog(n_rows, out, flush_rows=1000, columns=COLUMNS + ["compute_time"] + vi_cols)
        stats = RunStats(quirks=dict(self.quirks), wrench=self.wrench)
        self.stats, self.log = stats, log
        w0 = time.perf_counter()
        try:
            while True:
                try:
                    self._loop(duration, log, stats)
                    stats.ok = True
                    break
                except pf.ControlException as e:
                    msg = str(e)
                    try:
                        last = str(robot.read_once().last_motion_errors)
                    except Exception:              # noqa: BLE001 - report what we can
                        last = "?"
                    stats.errors.append(f"t={stats.robot_time:.3f} s: {msg} (last_motion_errors: {last})")
                    self.say(f"control exception at t={stats.robot_time:.3f} s: {msg}; "
                             f"last_motion_errors: {last}")
                    if stats.recoveries >= self.max_recoveries:
                        self.say(f"giving up after {stats.recoveries} recoveries: stopping the robot")
                        self.stop()
                        break
                    robot.automatic_error_recovery()
                    stats.recoveries += 1
                    s = robot.read_once()
                    q, dq = np.asarray(s.q, float), np.zeros(7)
                    if self.libfranka is None:        # the pose reached, as the controller sees it
                        hold, _ = self.arm_controller.task_state(q, dq)
                    else:
                        hold = self.last_p.copy()
                    self.reference = ConstantReference(hold)
                    self.say(f"automatic error recovery {stats.recoveries}/{self.max_recoveries} "
                             f"done; holding the pose reached for the rest of the run")
        except Exception:
            try:
                self.stop()
            finally:
                log.close()
            raise
        finally:
            stats.wall_time = time.perf_counter() - w0
        log.close()
        for line in safety_messages(self.arm_controller, FR3_ARM_JOINTS):   # joint limits, singular poses
            self.say(line)
        c = self.tau_ext_check
        if c["t"] is not None:
            j = c["joint"]
            self.say(f"external torque: the observer and libfranka's estimate (tau_ext_hat_filtered) disagree "
                     f"on joint {j + 1} ({FR3_ARM_JOINTS[j]}) from t = {c['t']:.3f} s (observer "
                     f"{c['observer'][j]:+.1f} N m, libfranka {c['libfranka'][j]:+.1f} N m, for "
                     f"{TAU_EXT_DISAGREE_TIME:g} s): check the model, the payload (setLoad) and the "
                     f"joint friction")
        return log, stats

    def _loop(self, duration: float, log: SimLog, stats: RunStats) -> None:
        LQ, LDQ, LTAU, LC = log.Q, log.DQ, log.TAU, log.index["compute_time"]
        L = SimLog                                       # the task slices (class constants)
        vi = self.variable_impedance
        if vi is not None:
            i0 = log.index[IMPEDANCE_COLUMNS[0]]
            LVI = slice(i0, i0 + len(IMPEDANCE_COLUMNS))
        pf, arm = self.pf, self.arm_controller
        dt, H, mpc = self.dt, self.horizon, self.kind == "mpic"
        table = ReferenceTable(self.reference, dt, H if mpc else 1)
        libfranka = self.libfranka
        need_J = self.wrench == "torque"
        arrays = libfranka is not None or need_J or vi is not None   # q, dq as arrays before the step
        A_BRAKE = int(ArmFlag.BRAKE)
        v_last = None
        nan = float("nan")
        pc = time.perf_counter
        self.connect()
        first = True
        while True:
            state, period = self.read_state()
            tc = pc()
            if first:
                period, first = 0.0, False
            elif period > 1.5 * dt:
                stats.missed += int(round(period / dt)) - 1
            stats.robot_time += period
            t = stats.robot_time
            q, dq = state.q, state.dq                  # lists: the step reads them without numpy
            if arrays:
                q, dq = np.asarray(q, float), np.asarray(dq, float)
            table.reference = self.reference
            out, f, P, V, A = self.step(state, t, period, q, dq, table)
            tau = out.tau
            done = self._stop or t + dt > duration + 1e-9
            cmd = pf.Torques(tau)
            if done:
                cmd.motion_finished = True
            compute = pc() - tc                          # measurement in -> command out
            self.write(cmd)
            stats.steps += 1
            p, v, u = out.p, out.v, out.u
            self.last_p = p
            a = np.zeros(6) if v_last is None or period <= 0 else (v - v_last) / period
            v_last = v
            row = log.next_row()                        # the column map (mpic.logs.columns)
            row[L.T] = t
            row[L.P], row[L.V], row[L.A], row[L.U], row[L.F] = p[:3], v[:3], a[:3], u[:3], f[:3]
            row[L.PR], row[L.VR], row[L.AR] = P[0, :3], V[0, :3], A[0, :3]
            status = float(STATUS_BRAKE) if out.flags & A_BRAKE else float(out.status.value)
            row[L.STATUS], row[L.SLACK], row[L.SOLVE_TIME] = status, out.slack, out.solve_time
            row[L.O], row[L.W], row[L.UR], row[L.M] = p[3:], v[3:], u[3:], f[3:]
            row[LQ], row[LDQ], row[LTAU] = q, dq, tau
            row[LC] = compute
            if vi is not None:
                row[LVI] = vi.row
            stats.max_compute = max(stats.max_compute, compute)
            stats.compute.append(compute)
            if stats.steps % TAU_EXT_CHECK_EVERY == 0:     # after the command went out
                self._check_tau_ext(state, out, t)
            if done:
                return

    def libfranka_tau_ext(self, state) -> np.ndarray:
        """libfranka's external joint torque estimate in the observer's sign (the torque that
        acts on the arm): -tau_ext_hat_filtered, on franky-sim -(tau_ext_hat_filtered - tau_J_d
        - G) (there it is the applied torque, see the module docstring)."""
        tau = np.asarray(state.tau_ext_hat_filtered, float)
        if self.sim and self.model is not None:
            tau = tau - np.asarray(state.tau_J_d, float) - gravity(self.model, state)
        return -tau

    def _check_tau_ext(self, state, out, t: float) -> None:
        """The observer (ArmOutput.tau_ext) against libfranka's estimate: the first time they
        differ by more than the joint's mismatch threshold for TAU_EXT_DISAGREE_TIME."""
        c = self.tau_ext_check
        if out.flags & int(ArmFlag.BRAKE):              # the observer restarts after braking
            self._disagree_since = None
            return
        thr = self._tau_ext_thr
        obs = np.asarray(out.tau_ext, float)
        if not thr.size or not np.any(obs):            # observer off, or warming up
            return
        lib = self.libfranka_tau_ext(state)
        diff = np.abs(obs - lib)
        c["checks"] += 1
        np.maximum(c["max_diff"], diff, out=c["max_diff"])
        over = diff > thr
        if not over.any():
            self._disagree_since = None
        elif self._disagree_since is None:
            self._disagree_since = t
        elif c["t"] is None and t - self._disagree_since >= TAU_EXT_DISAGREE_TIME:
            c["t"], c["joint"] = self._disagree_since, int(np.argmax(diff / thr))
            c["observer"], c["libfranka"] = obs.copy(), lib.copy()

    def step(self, state, t: float, period: float, q, dq, table):
        """The control math of one packet: (ArmOutput, f_ext, P, V, A).  q, dq: the packet's
        joint state (lists, or arrays when a term needs them); table: the reference rows."""
        libfranka, arm, dt = self.libfranka, self.arm_controller, self.dt
        terms = None if libfranka is None else libfranka.terms(dq, state, period if period > 0 else dt)
        if self.wrench == "torque":      # (J^T)^+ tau_ext needs J at this q before the step
            J = terms["J"] if terms is not None else self._jacobian(q, dq)
        else:
            J = None
        f = self._wrench(state, J)
        P, V, A = table.at(int(round(t / dt)))     # robot time is a whole number of ticks
        vi = self.variable_impedance
        if vi is not None:                         # online impedance (+ tank), as in simulation
            imp_new = vi.update(t, f, arm, q, dq, P[0], V[0])
            if imp_new is not None:
                arm.set_impedance(imp_new)
        # the C++ step: IC / MPIC, eqs. 1-4 (no G: the robot adds it), torque limits,
        # libfranka's low-pass and rate limit on the robot's last command tau_J_d
        out = arm.step(float("nan"), q, dq, f, P, V, A, tau_last=state.tau_J_d, dynamics=terms)
        return out, f, P, V, A

    def _jacobian(self, q, dq) -> np.ndarray:
        """J (6x7, base axes) at q from the arm controller's model."""
        self.arm_controller.task_state(q, dq)
        return self.arm_controller.last_dynamics()["J"]
