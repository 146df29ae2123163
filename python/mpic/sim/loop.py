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

Python API: :class:`Simulation`, :func:`run_closed_loop`; CLI: :func:`simulate_main`.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import mujoco
import numpy as np

from mpic import paper
from mpic.models import IIWA14_XML
from mpic.robot.arm import Arm
from mpic.robot.model import RobotModel
from mpic.sim.log import FAULT_COLUMNS, IMPEDANCE_COLUMNS, SimLog, columns
from mpic.sim.scene import DEFAULT_OBSTACLE, Box, build_scene, task_frame
from mpic.sim.sensors import FaultFlag, RobotSensors, SensorFault, payload_inertia
from mpic._core import ArmFlag

__all__ = [
    "PAPER_IMPEDANCE", "Reference", "ConstantReference", "StepReference", "SinusoidReference",
    "CircleReference",
    "FunctionReference", "PolynomialPathReference", "default_task_reference",
    "NumpyImpedanceController", "make_controller", "core_module",
    "Simulation", "run_closed_loop", "simulate_main", "HandPush", "STATUS_BRAKE", "ReferenceTable",
]

#: status logged for a step where the loop applied its braking command (the value of
#: mpic.Status.STALE_INPUT, the core's status for "stale input: braking command")
STATUS_BRAKE = 6

M_TASK = 6  # task dimension m (3 translation + 3 rotation)

#: impedance of the paper, section IV-B (defined in mpic.paper)
PAPER_IMPEDANCE = paper.PAPER_IMPEDANCE


# ---------------------------------------------------------------------------- references
class Reference:
    """Task reference p_r(t), p_dot_r(t), p_ddot_r(t), each 6-D (task frame; the
    orientation part is relative to the reference orientation, usually 0).

    Subclasses implement :meth:`sample` for an array of times; ``ref(t)`` gives one
    time, :meth:`horizon` the H rows at t + k dt (k = 0..H-1) for MPIC.
    """

    def sample(self, t: np.ndarray):
        raise NotImplementedError

    def __call__(self, t: float):
        P, V, A = self.sample(np.array([t], float))
        return P[0], V[0], A[0]

    def horizon(self, t: float, dt: float, H: int):
        return self.sample(t + dt * np.arange(H))


class ReferenceTable:
    """The rows a control loop needs of a :class:`Reference`, sampled in blocks: the reference at
    step k is ``sample(k dt + j dt)``, j = 0..H-1 (the times of :meth:`Reference.horizon`), and a
    block of ``block`` steps is one vectorized ``sample`` call.  ``at(k)`` returns (P, V, A), each
    (H, 6) C-contiguous views; a new block is sampled when k leaves the current one or when
    ``reference`` is replaced."""

    def __init__(self, reference: Reference, dt: float, H: int, block: int = 1000):
        self.reference, self.dt, self.H, self.block = reference, float(dt), int(H), max(1, int(block))
        self._ref, self._k0, self._k1 = None, 0, 0
        self._offsets = self.dt * np.arange(self.H)

    def at(self, k: int):
        if self.reference is not self._ref or not self._k0 <= k < self._k1:
            self._ref, self._k0, self._k1 = self.reference, k, k + self.block
            ts = np.arange(self._k0, self._k1) * self.dt
            times = (ts[:, None] + self._offsets).ravel() if self.H > 1 else ts
            self._P, self._V, self._A = (np.ascontiguousarray(X).reshape(self.block, self.H, M_TASK)
                                         for X in self.reference.sample(times))
        i = k - self._k0
        return self._P[i], self._V[i], self._A[i]


def _pose6(p, name="p"):
    p = np.asarray(p, float).reshape(-1)
    if p.shape[0] == 3:
        p = np.r_[p, 0.0, 0.0, 0.0]
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}={p!r}: need 3 or 6 finite numbers [m (, rad)]")
    return p


class ConstantReference(Reference):
    """Hold p (3 or 6 values)."""

    def __init__(self, p):
        self.p = _pose6(p)

    def sample(self, t):
        n = len(t)
        return np.tile(self.p, (n, 1)), np.zeros((n, 6)), np.zeros((n, 6))


class StepReference(Reference):
    """p0 for t < t_step, p1 afterwards (velocity and acceleration references 0)."""

    def __init__(self, p0, p1, t_step: float = 0.0):
        self.p0, self.p1, self.t_step = _pose6(p0, "p0"), _pose6(p1, "p1"), float(t_step)

    def sample(self, t):
        P = np.where((np.asarray(t) >= self.t_step)[:, None], self.p1, self.p0)
        return P, np.zeros_like(P), np.zeros_like(P)


class SinusoidReference(Reference):
    """p0 + amp * sin(2 pi freq t + phase), per component (6-vectors)."""

    def __init__(self, p0, amplitude, freq_hz, phase=0.0):
        self.p0 = _pose6(p0, "p0")
        self.amp = np.broadcast_to(np.asarray(amplitude, float), (6,)).copy()
        self.w = 2 * np.pi * np.broadcast_to(np.asarray(freq_hz, float), (6,)).copy()
        self.phase = np.broadcast_to(np.asarray(phase, float), (6,)).copy()

    def sample(self, t):
        arg = np.outer(t, self.w) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return self.p0 + self.amp * s, self.amp * self.w * c, -self.amp * self.w ** 2 * s


class FunctionReference(Reference):
    """Wrap ``fn(t_array) -> (P, V, A)`` with arrays of shape (len(t), 6)."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def sample(self, t):
        return self.fn(np.asarray(t, float))


class PolynomialPathReference(Reference):
    """Smooth path through waypoints: quintic (minimum-jerk) segments with zero
    velocity and acceleration at every waypoint.

    waypoints: (k, 3) or (k, 6) task poses; durations: (k-1,) segment times [s];
    t0: start time [s] (the first waypoint is held before t0, the last after the end).
    """

    def __init__(self, waypoints, durations, t0: float = 0.0):
        W = np.asarray(waypoints, float)
        if W.ndim != 2 or W.shape[1] not in (3, 6) or len(W) < 2:
            raise ValueError(f"waypoints: need shape (k >= 2, 3 or 6), got {W.shape}")
        if W.shape[1] == 3:
            W = np.hstack([W, np.zeros((len(W), 3))])
        T = np.asarray(durations, float).reshape(-1)
        if T.shape != (len(W) - 1,) or not np.all(T > 0):
            raise ValueError(f"durations: need {len(W) - 1} positive values [s], got {T}")
        self.W, self.T, self.t0 = W, T, float(t0)
        self.tk = self.t0 + np.r_[0.0, np.cumsum(T)]

    @property
    def t_end(self) -> float:
        return float(self.tk[-1])

    def sample(self, t):
        t = np.asarray(t, float)
        i = np.minimum(np.maximum(np.searchsorted(self.tk, t, side="right") - 1, 0), len(self.T) - 1)
        T = self.T[i]
        s = np.minimum(np.maximum((t - self.tk[i]) / T, 0.0), 1.0)
        # minimum-jerk profile: 10 s^3 - 15 s^4 + 6 s^5 and its derivatives
        h = s ** 3 * (10 - 15 * s + 6 * s * s)
        hd = 30 * s ** 2 * (1 - s) ** 2 / T
        hdd = 60 * s * (1 - s) * (1 - 2 * s) / T ** 2
        D = self.W[i + 1] - self.W[i]
        return self.W[i] + h[:, None] * D, hd[:, None] * D, hdd[:, None] * D


_PLANES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2), "zx": (2, 0), "yx": (1, 0), "zy": (2, 1)}


class CircleReference(Reference):
    """Circle in a task-frame plane, started and stopped smoothly.

    p0: start pose (3 or 6); radius [m]; period [s] of one turn at full speed;
    plane: two task axes, e.g. ``"xy"`` (the circle runs from the first axis towards the
    second); center: circle centre relative to p0 (default: p0 lies on the circle, at
    angle 0, i.e. centre = p0 - radius * e1); t0: start time [s]; ramp: time [s] over
    which the angular speed rises from 0 to 2 pi / period (smoothstep, so velocity and
    acceleration references are continuous), and falls again before ``t0 + duration``
    (None = circle for ever); approach: when ``center`` puts p0 off the circle, a
    minimum-jerk move of this length [s] to the start point precedes the circle.

    Angle: theta_dot = w sigma(t / ramp) with sigma = 3 s^2 - 2 s^3, so during the ramp
    theta = w ramp (s^3 - s^4 / 2); afterwards theta grows at w.  Position
    c + r (cos theta e1 + sin theta e2), velocity r theta_dot (-sin, cos), acceleration
    r theta_ddot (-sin, cos) - r theta_dot^2 (cos, sin).
    """

    def __init__(self, p0, radius: float, period: float, plane: str = "xy", center=None,
                 t0: float = 0.0, ramp: float = 1.0, duration: float | None = None,
                 approach: float = 1.0):
        self.p0 = _pose6(p0, "p0")
        for name, v, lo_open in (("radius", radius, True), ("period", period, True),
                                 ("t0", t0, False), ("ramp", ramp, False),
                                 ("approach", approach, True)):
            _check_number(name, v, lo=0.0, lo_open=lo_open)
        if plane not in _PLANES:
            raise ValueError(f"plane={plane!r}: expected one of {', '.join(_PLANES)}")
        self.r, self.w = float(radius), 2 * np.pi / float(period)
        self.i, self.j = _PLANES[plane]
        self.ramp = float(ramp)
        self.t0 = float(t0)
        e1 = np.zeros(6)
        e1[self.i] = 1.0
        if center is None:
            self.c = self.p0 - self.r * e1
            self.pre = None
        else:
            c = np.asarray(center, float).reshape(-1)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ValueError(f"center={center!r}: need 3 finite numbers [m] (relative to p0)")
            self.c = self.p0 + np.r_[c, 0, 0, 0]
            start = self.c + self.r * e1
            self.pre = PolynomialPathReference(np.vstack([self.p0, start]), [float(approach)],
                                               t0=self.t0)
            self.t0 += float(approach)
        self.t_stop = None
        if duration is not None:
            _check_number("duration", duration, lo=2 * self.ramp, unit="s")
            self.t_stop = self.t0 + float(duration)

    def _theta(self, t):
        """theta, theta_dot, theta_ddot at times t (array) since the start of the circle."""
        T, w = self.ramp, self.w

        def up(tau):
            if T <= 0:
                return w * tau, np.full_like(tau, w), np.zeros_like(tau)
            s = np.clip(tau / T, 0.0, 1.0)
            th = np.where(tau < T, w * T * (s ** 3 - 0.5 * s ** 4), w * (0.5 * T + (tau - T)))
            return th, w * s * s * (3 - 2 * s), w * 6 * s * (1 - s) / T * (tau < T)

        tau = np.maximum(t - self.t0, 0.0)
        th, thd, thdd = up(tau)
        if self.t_stop is not None:
            # the ramp down mirrors the ramp up: theta_dot(t) = w - (w - up'(t - t_down))
            td = self.t_stop - T - self.t0
            late = tau > td
            th_d, thd_d, thdd_d = up(np.minimum(tau - td, T) * late)
            th_end = w * (0.5 * T + (td - T)) if T > 0 else w * td
            th = np.where(late, th_end + w * np.minimum(tau - td, T) - th_d, th)
            thd = np.where(late, w - thd_d, thd)
            thdd = np.where(late, -thdd_d, thdd)
        return th, thd, thdd

    def sample(self, t):
        t = np.asarray(t, float)
        n = len(t)
        th, thd, thdd = self._theta(t)
        c, s = np.cos(th), np.sin(th)
        P = np.tile(self.c, (n, 1))
        V, A = np.zeros((n, 6)), np.zeros((n, 6))
        r, i, j = self.r, self.i, self.j
        P[:, i] += r * c
        P[:, j] += r * s
        V[:, i], V[:, j] = -r * s * thd, r * c * thd
        A[:, i] = -r * s * thdd - r * c * thd ** 2
        A[:, j] = r * c * thdd - r * s * thd ** 2
        if self.pre is not None:
            before = t < self.t0
            if np.any(before):
                Pp, Vp, Ap = self.pre.sample(t[before])
                P[before], V[before], A[before] = Pp, Vp, Ap
        return P, V, A


def default_task_reference(p0, depth: float = 0.02) -> PolynomialPathReference:
    """The CLI's table task (Fig. 1 style): from the start pose p0 go down to ``depth``
    below the table top, trace a 0.15 x 0.2 m rectangle on the table that crosses the
    default obstacle twice, come back.  About 9.5 s long."""
    p0 = _pose6(p0, "p0")
    z = -abs(depth)
    pts = [p0[:3], (0, 0, z), (0.1, 0, z), (0.1, 0.2, z), (-0.05, 0.2, z), (-0.05, 0, z), (0, 0, z)]
    W = np.hstack([np.array(pts, float), np.zeros((len(pts), 3))])
    W[0, 3:] = p0[3:]
    return PolynomialPathReference(W, [1.5, 1.0, 2.0, 1.5, 2.0, 1.0], t0=0.3)


# ---------------------------------------------------------------------------- controllers
def core_module():
    """The compiled binding ``mpic._core`` or None if it is not built yet."""
    try:
        from mpic import _core  # noqa: WPS433
        return _core
    except ImportError:
        return None


class NumpyImpedanceController:
    """Pure-numpy IC, eq. (6): u = u_r + M_v^-1 (D_v (v_r - v) + K_v (p_r - p) - f),
    with the core binding's call signature ``update(x0, x_ref, u_ref)``,
    x0 = [p_dot, p, f_ext] (3m,), x_ref = [p_dot_r, p_r, 0] (3m,), u_ref = p_ddot_r (m,)."""

    def __init__(self, mass, damping, stiffness):
        self.Minv = np.linalg.inv(_spd("mass", mass))
        D, K = _spd("damping", damping), _spd("stiffness", stiffness)
        m = len(self.Minv)
        if D.shape != (m, m) or K.shape != (m, m):
            raise ValueError("mass, damping, stiffness: sizes differ")
        self.m = m
        self.K = self.Minv @ np.hstack([D, K, np.eye(m)])   # eq. (11)

    def update(self, x0, x_ref, u_ref):
        return u_ref + self.K @ (x_ref - x0)                 # eqs. (8)-(10)


def _spd(name, v):
    a = np.asarray(v, float)
    if a.ndim == 1:
        a = np.diag(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or np.abs(a - a.T).max() > 1e-12 or \
            np.linalg.eigvalsh(a).min() <= 0:
        raise ValueError(f"{name}: need a positive vector or an SPD matrix")
    return a


def make_controller(kind: str = "ic", impedance: dict | None = None, dt: float = 0.002,
                    horizon: int = 5, limits=None, weight=None, use_core: bool | None = None):
    """Build ``"ic"`` (core ImpedanceController, or the numpy stand-in when the core is
    not built or ``use_core=False``) or ``"mpic"`` (core MPIC only)."""
    imp = dict(PAPER_IMPEDANCE if impedance is None else impedance)
    for k in ("mass", "damping", "stiffness"):
        if k not in imp:
            raise ValueError(f"impedance: missing {k!r} (need mass, damping, stiffness)")
    core = core_module() if use_core in (None, True) else None
    if use_core and core is None:
        raise RuntimeError("use_core=True: mpic._core is not importable (build the package first)")
    if kind == "ic":
        if core is None:
            return NumpyImpedanceController(imp["mass"], imp["damping"], imp["stiffness"])
        return core.ImpedanceController(core.Impedance(imp["mass"], imp["damping"], imp["stiffness"]))
    if kind == "mpic":
        if core is None:
            raise RuntimeError("controller='mpic': needs the compiled core mpic._core, which is "
                               "not importable (build/install the package first)")
        if limits is None:
            limits = core.Limits(M_TASK)
        return core.MPIC(core.Impedance(imp["mass"], imp["damping"], imp["stiffness"]),
                         dt=dt, horizon=horizon, limits=limits, weight=weight)
    raise ValueError(f"kind={kind!r}: expected 'ic' or 'mpic'")


# ---------------------------------------------------------------------------- simulation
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
    arm: a :class:`mpic.robot.arm.Arm` (any MJCF/URDF arm, e.g. ``Arm("fr3")``): the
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
        :class:`mpic.sim.impedance.TimeSchedule`, ``ContactSchedule``; f = the wrench the
        controller uses): the desired impedance of every tick.
    tank: an :class:`mpic.EnergyTank` holding the initial impedance: each change of the
        impedance passes through it (:mod:`mpic.sim.impedance`).  With either, the log gets the
        columns :data:`mpic.sim.log.IMPEDANCE_COLUMNS`; needs the core IC or MPIC.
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
                 use_core: bool | None = None, seed: int = 0,
                 faults: Sequence[SensorFault] | None = None, brake_time_constant: float = 0.1,
                 stale_timeout: float = 0.0, ft_timeout: float = 0.25,
                 controller_time: bool | None = None, log_flags: bool | None = None,
                 arm: Arm | None = None, impedance_schedule: Callable | None = None, tank=None,
                 arm_settings: dict | None = None):
        _check_number("control_rate", control_rate, lo=0.0, lo_open=True, unit="Hz")
        _check_number("duration", duration, lo=0.0, unit="s")
        _check_number("timestep", timestep, lo=0.0, lo_open=True, unit="s")
        _check_number("brake_time_constant", brake_time_constant, lo=0.0, lo_open=True, unit="s")
        _check_number("stale_timeout", stale_timeout, lo=0.0, unit="s")
        _check_number("ft_timeout", ft_timeout, lo=0.0, lo_open=True, unit="s", allow_inf=True)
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
            raise ValueError(f"arm={arm!r}: expected a mpic.robot.arm.Arm")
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
            controller = make_controller(controller, impedance, self.dt, horizon, limits, weight,
                                         use_core=use_core)
        else:
            self.kind = "mpic" if hasattr(controller, "horizon") else "ic"
        self.controller = controller
        core = core_module()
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
        self.variable_impedance = None                 # online impedance: mpic.sim.impedance
        if impedance_schedule is not None or tank is not None:
            if self.custom_law:
                raise ValueError("impedance_schedule / tank: need the core IC or MPIC (controller "
                                 "'ic', 'mpic' or an mpic.MPIC; a custom law computes its own u)")
            from mpic.sim.impedance import VariableImpedance
            self.variable_impedance = VariableImpedance(impedance_schedule, tank, imp_core, self.dt)
        if np.any(np.asarray(kp) != 0) or np.any(np.asarray(kd) != 0):
            self.arm_controller.posture = (self.q_posture, kp, kd)
        if reference is None:
            reference = ConstantReference(self.p0)
        elif not isinstance(reference, Reference) and callable(reference):
            reference = reference(self)
        if not isinstance(reference, Reference):
            raise ValueError("reference: expected a mpic.sim.loop.Reference or fn(sim) -> Reference")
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
            bar = tqdm(total=round(duration, 3), unit="sim s", dynamic_ncols=True)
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


class HandPush:
    """A simulated hand pushing the tool: a spring-damper between the tool tip and an
    anchor (the hand), applied with ``data.xfrc_applied`` on the tool body.

    The hand wants to push with ``force`` [N] along ``direction`` from t0 for
    ``duration`` [s] (smooth rise and fall over ``ramp`` [s]): its anchor moves towards
    the point where the spring carries that force, with a first-order lag ``lag`` [s]
    and a speed limit ``max_speed`` [m/s] (a hand, not an ideal force source).
    stiffness [N/m], damping [Ns/m] of the hand.  ``history`` collects (t, force (3,)).
    """

    def __init__(self, t0: float, duration: float = 0.5, force: float = 40.0, direction=(1, 0, 0),
                 stiffness: float = 2000.0, damping: float = 20.0, ramp: float = 0.05,
                 lag: float = 0.03, max_speed: float = 1.0, body: str | None = None,
                 site: str | None = None):
        for name, v, lo_open in (("t0", t0, False), ("duration", duration, True),
                                 ("force", force, False), ("stiffness", stiffness, True),
                                 ("damping", damping, False), ("ramp", ramp, False),
                                 ("lag", lag, True), ("max_speed", max_speed, True)):
            _check_number(name, v, lo=0.0, lo_open=lo_open)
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
            self._bid = m.body(self.body or getattr(sim, "ft_body", "ft_sensor")).id
            self._sid = m.site(self.site or getattr(sim, "ee_site", "tip")).id
        x = d.site_xpos[self._sid].copy()
        if not (self.t0 <= t <= self.t0 + self.duration):
            if self.anchor is not None:
                d.xfrc_applied[self._bid] = 0.0
                self.anchor = None
            return
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._sid, vel, 0)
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
        d.xfrc_applied[self._bid, :3] = F
        d.xfrc_applied[self._bid, 3:] = np.cross(x - d.xipos[self._bid], F)  # at the tip
        self.history.append((t, F.copy()))


def _check_number(name, value, lo=None, lo_open=False, unit="", allow_inf=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r}: expected a number") from None
    u = f" [{unit}]" if unit else ""
    if np.isnan(v) or (np.isinf(v) and not allow_inf):
        raise ValueError(f"{name}={value!r}: must be finite{u}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ValueError(f"{name}={value!r}: must be {'>' if lo_open else '>='} {lo:g}{u}")
    return v


def run_closed_loop(controller="ic", reference=None, duration: float = 10.0, **kwargs) -> SimLog:
    """Build a :class:`Simulation` and run it; returns the :class:`SimLog`."""
    progress = kwargs.pop("progress", False)
    return Simulation(controller, reference, duration=duration, **kwargs).run(progress=progress)


# ---------------------------------------------------------------------------- CLI
def _parse_fault(i: int, spec: str) -> SensorFault:
    """``KIND@T0[:DURATION]``, KIND in dropout, spike, freeze, encoder (times in s)."""
    from mpic.sim.sensors import EncoderDropout, FTDropout, FTSpike, SensorFreeze
    kinds = {"dropout": (FTDropout, 0.1), "freeze": (SensorFreeze, 0.2),
             "encoder": (EncoderDropout, 0.02), "spike": (FTSpike, None)}
    name = f"--fault[{i}]={spec!r}"
    kind, sep, rest = spec.partition("@")
    if not sep or kind not in kinds:
        raise ValueError(f"{name}: expected KIND@T0[:DURATION] with KIND one of "
                         f"{', '.join(kinds)}")
    t_text, _, d_text = rest.partition(":")
    vals = []
    for label, text in (("time", t_text), ("duration", d_text)):
        if label == "duration" and not text:
            vals.append(None)
            continue
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"{name}: {label} {text!r} is not a number [s]") from None
        if not np.isfinite(v) or v < 0 or (label == "duration" and v == 0):
            raise ValueError(f"{name}: {label} {v!r} must be finite and "
                             f"{'> 0' if label == 'duration' else '>= 0'} [s]")
        vals.append(v)
    cls, default = kinds[kind]
    if kind == "spike":
        if vals[1] is not None:
            raise ValueError(f"{name}: a spike is a single sample (no duration)")
        return cls([vals[0]], 500.0)
    return cls(vals[0], default if vals[1] is None else vals[1])


def simulate_main(argv: Sequence[str] | None = None) -> int:
    """``mpic simulate [TASK.yaml] [--robot NAME|FILE [--ee-frame F]] --controller {ic,mpic}
    --duration 10 [--out FILE.csv] [--rate 500] [--fault KIND@T0[:DUR] ...]
    [--speed-limit reduced|REGION]``.  Without a task file: the iiwa 14 table task; with
    one (:mod:`mpic.config`), the flags given override the file's values."""
    ap = argparse.ArgumentParser(prog="mpic simulate",
                                 description="Closed-loop simulation under IC or MPIC: a task "
                                             "file (mpic.config, any arm) or the iiwa 14 table "
                                             "task (paper Fig. 1).")
    ap.add_argument("task", nargs="?", default=None,
                    help="YAML task file (robot, impedance, controller, limits, reference, "
                         "scene); flags given override it")
    ap.add_argument("--robot", default=None, metavar="NAME|FILE",
                    help="task file only: arm (iiwa14, fr3, or an MJCF/URDF file)")
    ap.add_argument("--ee-frame", default=None,
                    help="task file only: end-effector site/body/link of --robot")
    ap.add_argument("--package-dirs", default=None, metavar="DIR[:DIR]",
                    help="task file only: directories holding the ROS packages of a URDF's "
                         "package:// URIs (searched before robot.package_dirs, ROS_PACKAGE_PATH "
                         "and AMENT_PREFIX_PATH/share)")
    ap.add_argument("--controller", choices=("ic", "mpic"), default=None, help="default mpic")
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default 10)")
    ap.add_argument("--out", default=None,
                    help="log file: .csv or .mcap; or a directory (an existing one, or a path "
                         "without extension) for TASK.csv (simulate.csv without a task file) "
                         "and, when the task has an impedance schedule or a tank, "
                         "variable_impedance.png")
    ap.add_argument("--rate", type=float, default=None, help="control rate [Hz] (default 500)")
    ap.add_argument("--timestep", type=float, default=None,
                    help="physics step [s] (<= 0.001, default 0.001)")
    ap.add_argument("--horizon", type=int, default=None, help="MPIC horizon H (default 5)")
    ap.add_argument("--depth", type=float, default=None,
                    help="reference depth below the table [m] (built-in task; default 0.02)")
    ap.add_argument("--no-obstacle", action="store_true", help="remove the box obstacle")
    ap.add_argument("--meshes", default=None,
                    help="Menagerie root for visual meshes (default: $MENAGERIE_ROOT if set)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--fault", action="append", default=[], metavar="KIND@T0[:DUR]",
                    help="inject a sensor fault: dropout (F/T NaN, default 0.1 s), spike "
                         "(one 500 N F/T sample), freeze (whole stream, default 0.2 s), "
                         "encoder (NaN, default 0.02 s); repeatable, e.g. --fault freeze@2:0.2")
    ap.add_argument("--speed-limit", default=None, metavar="reduced|REGION",
                    help="MPIC only: bound the tool speed with the ISO 10218 reduced speed "
                         "(0.25 m/s) or the ISO/TS 15066 transient limit of a body region "
                         "(e.g. hand, chest), as a 12-face polytope")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--video", nargs="?", const="", default=None, metavar="PATH",
                    help="render an MP4 (H.264, 30 fps of simulated time, 640x480) offscreen "
                         "with the reference path and the bounds (PATH default: --out with "
                         ".mp4, else simulate.mp4)")
    args = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    out_dir = None
    if args.out is not None:
        if os.path.isdir(args.out) or not os.path.splitext(args.out.rstrip("/" + os.sep))[1] \
                or args.out.endswith(("/", os.sep)):
            out_dir = args.out              # a directory: the log goes in as TASK.csv
            stem = os.path.splitext(os.path.basename(args.task))[0] if args.task else "simulate"
            args.out = os.path.join(out_dir, stem + ".csv")
        else:
            out_dir = os.path.dirname(args.out) or "."
    task = limits = sl = None
    if args.task is not None:
        try:
            task, sim, limits, sl = _task_simulation(args)
        except (ValueError, RuntimeError) as e:
            print(f"mpic simulate: error: {e}", file=sys.stderr)
            return 2
    for k, v in (("controller", "mpic"), ("duration", 10.0), ("rate", 500.0),
                 ("timestep", 0.001), ("horizon", 5), ("depth", 0.02), ("seed", 0)):
        if getattr(args, k) is None:
            setattr(args, k, v if task is None else {
                "controller": task.controller.type, "duration": task.duration,
                "rate": task.controller.rate, "timestep": task.scene.timestep,
                "horizon": task.controller.horizon, "seed": task.seed}.get(k, v))
    try:
        if task is None and (args.robot is not None or args.ee_frame is not None
                             or args.package_dirs is not None):
            raise ValueError("--robot/--ee-frame/--package-dirs: need a task file (mpic simulate "
                             "TASK.yaml --robot fr3)")
        for flag, v, lo, lo_open, unit in (("--duration", args.duration, 0.0, False, "s"),
                                           ("--rate", args.rate, 0.0, True, "Hz"),
                                           ("--timestep", args.timestep, 0.0, True, "s"),
                                           ("--depth", args.depth, None, False, "m")):
            _check_number(flag, v, lo=lo, lo_open=lo_open, unit=unit)
        if args.horizon < 1:
            raise ValueError(f"--horizon={args.horizon}: must be >= 1")
        faults = [_parse_fault(i, f) for i, f in enumerate(args.fault)]
        if task is not None:
            sim.faults = faults
            if faults:
                sim.sensors.faults += faults
                sim.log_flags = True
        elif args.speed_limit is not None:
            if args.controller != "mpic":
                raise ValueError(f"--speed-limit={args.speed_limit!r}: needs --controller mpic")
            from mpic import safety
            core = core_module()
            sl = (safety.reduced_speed_limits() if args.speed_limit == "reduced"
                  else safety.speed_limits_for(args.speed_limit))
            limits = sl.apply(core.Limits(M_TASK))
        else:
            limits = None
        if sl is not None and limits is not None:
            print(f"speed limit: {sl.v_max:.3f} m/s ({sl.source}); set: {sl.applied}")
        if task is None:
            scene = dict(timestep=args.timestep,
                         obstacle=None if args.no_obstacle else DEFAULT_OBSTACLE,
                         meshes=args.meshes)
            sim = Simulation(args.controller, lambda s: default_task_reference(s.p0, args.depth),
                             duration=args.duration, control_rate=args.rate,
                             horizon=args.horizon, scene=scene, out=args.out, seed=args.seed,
                             faults=faults, limits=limits)
        rec = None
        if args.video is not None:                    # offscreen MP4 (mpic.sim.video)
            from mpic.sim.video import VideoRecorder, check_video_path
            vpath = args.video or (os.path.splitext(args.out)[0] + ".mp4" if args.out
                                   else "simulate.mp4")
            check_video_path(vpath, "--video")
            rec = VideoRecorder(vpath, title=f"mpic simulate: {args.controller.upper()}",
                                bounds=[("speed", "max", sl.v_max)] if limits is not None else ())
            rec.open(sim)
            sim.callback = rec
    except (ValueError, RuntimeError) as e:
        print(f"mpic simulate: error: {e}", file=sys.stderr)
        return 2
    w0 = time.perf_counter()
    try:
        log = sim.run(progress=not args.quiet)
    finally:
        if rec is not None:
            rec.close()
    wall = time.perf_counter() - w0
    if rec is not None:
        print(f"video: {rec.path} ({rec.frames} frames at {rec.fps:g} fps; rendering and "
              f"encoding {rec.render_time:.1f} s of the {wall:.1f} s)")
    f = log.block("f")
    tau = log.block("tau")
    print(f"{args.controller}: {log.n} steps, {args.duration:g} s simulated in {wall:.2f} s "
          f"({args.duration / max(wall, 1e-9):.1f}x real time); max |f| = "
          f"{np.abs(f).max() if log.n else 0:.2f} N; max |tau|/limit = "
          f"{(np.abs(tau) / sim.robot.tau_max).max() if log.n else 0:.2f}"
          + (f"; log: {args.out}" if args.out else ""))
    if task is not None and log.n:
        e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
        v = np.abs(log.block("v")).max(axis=0)
        vb = np.maximum(np.abs(np.asarray(limits.velocity_min[:3])),
                        np.asarray(limits.velocity_max[:3])) if limits is not None else None
        if vb is not None and not np.any(np.isfinite(vb)):
            vb = None
        print(f"task {args.task} on {sim.arm.name}: tracking error max {e.max() * 1e3:.2f} mm, "
              f"rms {np.sqrt(np.mean(e ** 2)) * 1e3:.2f} mm; max |v| x y z = "
              f"{' '.join(f'{x * 1e3:.1f}' for x in v)} mm/s"
              + (f" (bounds {' '.join(f'{x * 1e3:.1f}' for x in vb)} mm/s)" if vb is not None else ""))
    if faults:
        h = sim.status_history()
        print(f"faults: {h['loop']}; controller: {h['controller']}")
    if task is not None and task.variable_impedance and log.n:
        _report_variable_impedance(task, sim, log, out_dir)
    return 0


def _report_variable_impedance(task, sim, log, out_dir) -> None:
    """Summary line of the schedule / tank and, with --out, variable_impedance.png."""
    vi = sim.variable_impedance
    ka = log.block("stiffness_applied")
    E = log["tank_energy"]
    line = (f"variable impedance: {vi.changes} changes; applied K x y z min "
            f"{' '.join(f'{x:.0f}' for x in ka.min(axis=0))}, max "
            f"{' '.join(f'{x:.0f}' for x in ka.max(axis=0))} N/m")
    if task.tank is not None:
        line += (f"; tank {E[0]:.4g} -> {E[-1]:.4g} J (min {np.nanmin(E):.4g}, energy_min "
                 f"{task.tank.energy_min:g}), limited in {vi.limited_steps} steps")
    if out_dir is not None:
        from mpic import plots
        s = task.impedance.schedule
        th = rel = None
        if s is not None and s.type == "contact":
            th = s.force_threshold
            rel = th if s.release_threshold is None else s.release_threshold
        fig = plots.variable_impedance_figure(
            log, energy_min=None if task.tank is None else task.tank.energy_min,
            energy_max=None if task.tank is None else task.tank.cap, force_threshold=th,
            release_threshold=rel,
            title=f"{task.name or 'task'}: online variable impedance ({sim.kind.upper()})")
        path = plots.save(fig, os.path.join(out_dir, "variable_impedance"), formats=("png",))[0]
        line += f"; figure: {path}"
    print(line)


def _task_simulation(args):
    """(task, Simulation, limits or None, speed limits or None) of ``mpic simulate TASK``,
    the flags given overriding the file (:func:`mpic.config.load_task` overrides)."""
    from mpic.config import load_task
    if args.depth is not None:
        raise ValueError("--depth: only for the built-in table task (the task file sets the "
                         "reference)")
    if args.meshes is not None:
        raise ValueError("--meshes: only for the built-in table task")
    ov = {}
    for flag, key in (("controller", "controller.type"), ("duration", "duration"),
                      ("rate", "controller.rate"), ("timestep", "scene.timestep"),
                      ("horizon", "controller.horizon"), ("seed", "seed"),
                      ("robot", "robot.model"), ("ee_frame", "robot.ee_frame")):
        if getattr(args, flag) is not None:
            ov[key] = getattr(args, flag)
    if args.robot is not None and os.path.isfile(args.robot):
        ov["robot.model"] = os.path.abspath(args.robot)   # a file on the command line: from cwd
    if args.package_dirs is not None:
        ov["robot.package_dirs"] = [os.path.abspath(d) for d in args.package_dirs.split(os.pathsep) if d]
    if args.no_obstacle:
        ov["scene.obstacle"] = None
    if args.speed_limit is not None:
        ov["limits.speed_limit"] = {"preset": args.speed_limit}
    if args.robot is not None:
        # the file's arm-specific settings do not carry over to another arm
        for k in ("ee_offset", "home", "torque_limits", "controller_model",
                  "controller_ee_frame", "controller_ee_offset"):
            ov[f"robot.{k}"] = None
        ov.setdefault("robot.ee_frame", None)
    task = load_task(args.task, ov)
    if args.speed_limit is not None and task.controller.type != "mpic":
        raise ValueError(f"--speed-limit={args.speed_limit!r}: needs --controller mpic")
    arm = task.make_arm()
    for w in arm.warnings:                       # one line per kind of substitution
        print(f"mpic simulate: warning: {w}", file=sys.stderr)
    if arm.builtin is None:                      # a model file: check the model pair once
        chk = arm.model_check()
        if chk:
            worst = max(chk.values())
            line = (f"model check (Pinocchio vs MuJoCo, 3 configurations): largest relative difference "
                    f"M {chk['M']:.1e}, C dq + G {chk['bias']:.1e}, J {chk['J']:.1e}")
            print(line if worst <= 1e-6 else f"mpic simulate: warning: {line} (above 1e-6: the "
                  "controller's model is not the simulated arm)", file=sys.stderr if worst > 1e-6 else sys.stdout)
    sim = task.make_simulation(out=args.out)
    limits = task.make_limits(sim.dt) if task.controller.type == "mpic" else None
    sl = task._speed_limits() if task.limits.speed_limit is not None else None
    return task, sim, limits, sl


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(simulate_main())
