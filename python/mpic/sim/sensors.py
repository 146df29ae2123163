"""Sensors as on the real robot (paper, section IV-B).

The controller only sees what these classes return, never MuJoCo's internal state:

* joint positions from the encoders (optionally quantized);
* joint velocities from a filtered finite-difference derivative of the measured
  positions, evaluated at the control rate (first-order low-pass, 50 Hz cut-off);
* the task pose, velocity and the wrench at the end effector in task axes are the arm
  controller's (:class:`mpic.ArmController`: ``sensor_wrench`` with its own forward
  kinematics of the measured q, see :meth:`RobotSensors.attach`);
* the end-effector wrench from the 6-axis F/T sensor between flange and tool, with a
  constant bias and Gaussian noise, the tool's gravity compensated, moved to the
  end-effector point and expressed in the task axes in the paper's sign convention
  (f_ext = wrench the END EFFECTOR EXERTS ON THE ENVIRONMENT, eqs. 1 and 5).

Faults.  Every control period the robot's interface delivers one :class:`Packet`
(sequence number, time stamp, encoder positions, F/T reading).  Fault injectors
(:class:`FTDropout`, :class:`FTSpike`, :class:`SensorFreeze`, :class:`EncoderDropout`)
alter packets before the estimators see them, and :class:`RobotSensors` checks each
packet the way the real loop has to:

* stale stream: a sequence number or time stamp that does not advance -> the
  estimators are NOT updated (a frozen encoder would otherwise read as zero velocity),
  the measurement is flagged ``STALE`` and the loop brakes;
* non-finite encoder values -> treated like a stale packet (``Q_INVALID``);
* non-finite F/T values -> the last accepted reading is held (``FT_NONFINITE``);
* F/T plausibility: a sample that jumps by more than ``ft_max_jump`` (N, Nm) from the
  last accepted one is rejected and the last accepted value held (``FT_JUMP``), unless
  the next sample confirms the jump (a real contact step is accepted one sample late);
  at most ``ft_jump_hold`` samples in a row are rejected.  The check runs before the
  force low-pass, so a 500 N single-sample spike never reaches the filter;
* after a gap in the time stamps the velocity filter restarts from the finite
  difference over the gap (``TIME_GAP``).

MuJoCo's ``force``/``torque`` sensors on ``ft_site`` return the wrench exerted by the
robot (link7) on the sensor-side body and its subtree (the tool), in the site frame,
moment about the site.  With the tool static:  w_robot->tool + W_gravity(tool) +
W_env->tool = 0, so  f_ext = -W_env->tool = w_robot->tool + W_gravity(tool).  (The
tool's own inertial forces are not compensated, as on the real setup.)
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Sequence

import mujoco
import numpy as np

from mpic.assets import FT_BODY, FT_SITE, JOINT_NAMES
from mpic.model.robot_model import RobotModel
from mpic.model.tool import payload_inertia, subtree_mass_com_in_site  # noqa: F401 - payload_inertia: re-export

__all__ = ["LowPass", "JointSensor", "FTSensor", "Measurement", "RobotSensors", "Packet",
           "FaultFlag", "SensorFault", "FTDropout", "FTSpike", "SensorFreeze", "EncoderDropout"]


class FaultFlag(enum.IntFlag):
    """Bits of ``Measurement.flags`` and of the log column ``flags`` (several at once)."""
    NONE = 0
    FT_NONFINITE = 1 << 0     # F/T reading had NaN/Inf: last accepted value held
    FT_JUMP = 1 << 1          # F/T sample failed the jump plausibility bound: held
    STALE = 1 << 2            # packet did not advance (sequence / time stamp): not used
    Q_INVALID = 1 << 3        # encoder values non-finite: packet not used
    TIME_GAP = 1 << 4         # fresh packet after a gap: velocity filter restarted
    FT_TIMEOUT = 1 << 5       # no valid F/T sample for longer than the loop's ft_timeout
    BRAKE = 1 << 6            # the loop applied its braking command
    CMD_NONFINITE = 1 << 7    # the controller returned a non-finite command (replaced)
    TAU_NONFINITE = 1 << 8    # the torque law gave a non-finite torque (replaced)
    TAU_SATURATED = 1 << 9    # at least one joint torque was clipped at its limit

    @classmethod
    def names(cls, bits: int) -> list:
        return [f.name for f in cls if f.value and int(bits) & f.value]


# the bits as plain ints for the per-step code (IntFlag arithmetic costs microseconds)
_FT_NONFINITE, _FT_JUMP, _STALE = int(FaultFlag.FT_NONFINITE), int(FaultFlag.FT_JUMP), int(FaultFlag.STALE)
_Q_INVALID, _TIME_GAP = int(FaultFlag.Q_INVALID), int(FaultFlag.TIME_GAP)


@dataclass
class Packet:
    """One sample of the robot's interface: seq (counter), stamp [s] (sensor time),
    q (n,) raw encoder positions [rad], wrench (6,) F/T output in the sensor frame
    [N, Nm] (bias, noise, tare included)."""
    seq: int
    stamp: float
    q: np.ndarray
    wrench: np.ndarray

    def copy(self) -> "Packet":
        return Packet(self.seq, self.stamp, self.q.copy(), self.wrench.copy())


class SensorFault:
    """Base class of the fault injectors: active on t0 <= t < t0 + duration [s]
    (simulation time).  ``apply(packet, previous, t)`` returns the packet the
    controller side receives (``previous`` = the packet delivered one period before)."""

    def __init__(self, t0: float, duration: float):
        t0, duration = float(t0), float(duration)
        if not np.isfinite(t0) or t0 < 0:
            raise ValueError(f"t0={t0!r}: must be a finite time >= 0 [s]")
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration={duration!r}: must be finite and > 0 [s]")
        self.t0, self.duration = t0, duration

    def active(self, t: float) -> bool:
        # 1e-9 s slack: sensor time stamps accumulate the physics step in floating point
        return self.t0 - 1e-9 <= t < self.t0 + self.duration - 1e-9

    def apply(self, packet: Packet, previous: Packet | None, t: float) -> Packet:
        raise NotImplementedError


class FTDropout(SensorFault):
    """The F/T sensor returns NaN on all six channels for ``duration`` [s]."""

    def apply(self, packet, previous, t):
        if self.active(t):
            packet.wrench[:] = np.nan
        return packet


class EncoderDropout(SensorFault):
    """The encoders return NaN for ``duration`` [s]."""

    def apply(self, packet, previous, t):
        if self.active(t):
            packet.q[:] = np.nan
        return packet


class SensorFreeze(SensorFault):
    """The whole stream freezes for ``duration`` [s]: the interface keeps delivering
    the last packet before the freeze (same sequence number and time stamp)."""

    def __init__(self, t0: float, duration: float = 0.2):
        super().__init__(t0, duration)
        self._held = None

    def apply(self, packet, previous, t):
        if not self.active(t):
            self._held = None
            return packet
        if self._held is None:
            self._held = (previous if previous is not None else packet).copy()
        return self._held.copy()


class FTSpike(SensorFault):
    """Single-sample spikes on the F/T force: at each time in ``times`` [s] the next
    sample gets ``+-magnitude`` [N] added (signs alternate, starting with +) along
    ``axis`` (0, 1, 2 = sensor x, y, z; or a 3-vector direction)."""

    def __init__(self, times: Sequence[float], magnitude: float = 500.0, axis=2):
        times = np.atleast_1d(np.asarray(times, float))
        if times.ndim != 1 or len(times) == 0 or not np.all(np.isfinite(times)) or np.any(times < 0):
            raise ValueError(f"times={times!r}: need one or more finite times >= 0 [s]")
        magnitude = float(magnitude)
        if not np.isfinite(magnitude):
            raise ValueError(f"magnitude={magnitude!r}: must be finite [N]")
        d = np.zeros(3)
        if np.ndim(axis) == 0:
            if axis not in (0, 1, 2):
                raise ValueError(f"axis={axis!r}: must be 0, 1, 2 or a 3-vector")
            d[int(axis)] = 1.0
        else:
            d = np.asarray(axis, float).reshape(3)
            if not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
                raise ValueError(f"axis={axis!r}: direction must be finite and nonzero")
            d = d / np.linalg.norm(d)
        super().__init__(float(times.min()), float(times.max() - times.min()) + 1.0)
        self.times, self.magnitude, self.direction = np.sort(times), magnitude, d
        self._next = 0
        self.count = 0   # spikes injected

    def apply(self, packet, previous, t):
        if self._next < len(self.times) and t >= self.times[self._next] - 1e-9:
            sign = 1.0 if self._next % 2 == 0 else -1.0
            packet.wrench[:3] += sign * self.magnitude * self.direction
            self._next += 1
            self.count += 1
        return packet



class LowPass:
    """First-order low-pass y_k = y_{k-1} + alpha (x_k - y_{k-1}), exact ZOH
    discretisation alpha = 1 - exp(-2 pi f_c T)."""

    def __init__(self, cutoff_hz: float, dt: float, y0):
        if not cutoff_hz > 0:
            raise ValueError(f"cutoff_hz={cutoff_hz!r}: must be > 0 [Hz]")
        if not dt > 0:
            raise ValueError(f"dt={dt!r}: must be > 0 [s]")
        self.alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt)
        self.y = np.array(y0, dtype=float)

    def reset(self, y0) -> None:
        self.y[...] = y0

    def __call__(self, x) -> np.ndarray:
        self.y += self.alpha * (x - self.y)
        return self.y


class JointSensor:
    """Encoders + filtered finite-difference velocity at the control rate.

    dt: control period [s]; cutoff_hz: velocity filter cut-off [Hz] (paper: 50);
    resolution: encoder quantum [rad] (None = no quantization).
    """

    def __init__(self, n: int, dt: float, cutoff_hz: float = 50.0,
                 resolution: float | None = None, q0=None):
        if resolution is not None and not resolution > 0:
            raise ValueError(f"resolution={resolution!r}: must be > 0 [rad] or None")
        self.n, self.dt, self.resolution = int(n), float(dt), resolution
        self.q = np.zeros(n)
        self._q_prev = np.zeros(n)
        self.filter = LowPass(cutoff_hz, dt, np.zeros(n))
        self.reset(np.zeros(n) if q0 is None else q0)

    def quantize(self, q):
        r = self.resolution
        return q if r is None else np.round(q / r) * r

    def reset(self, q0) -> None:
        """Start at rest at q0 (velocity estimate 0)."""
        self.q[:] = self.quantize(np.asarray(q0, float))
        self._q_prev[:] = self.q
        self.filter.reset(0.0)

    def measure(self, q_true: np.ndarray):
        """(q [rad], dq [rad/s]) measured at this control step (arrays owned by the sensor)."""
        self.q[:] = self.quantize(q_true)
        dq = self.filter((self.q - self._q_prev) / self.dt)   # filtered derivative
        self._q_prev[:] = self.q
        return self.q, dq


class FTSensor:
    """6-axis F/T sensor model: raw wrench + constant bias + white Gaussian noise,
    minus the tare offset (the tool's weight is compensated by the arm controller,
    ``ArmController.sensor_wrench``; :meth:`gravity_wrench` is what the tool adds to the reading).

    tool_mass [kg], tool_com [m] (tool centre of mass in the sensor frame),
    noise_std = (force [N], torque [Nm]) standard deviations (ATI Mini40 class:
    ~0.01 N / 2.5e-4 Nm), bias: 6 values [N, Nm], or None for a random bias of
    magnitude bias_std (seeded), tare: subtract an offset estimated by averaging
    ``tare_samples`` readings at rest in free space (simulated: the offset estimate is
    bias + the mean of that many noise samples).
    """

    def __init__(self, tool_mass: float, tool_com, *, noise_std=(0.01, 2.5e-4),
                 bias=None, bias_std=(0.2, 5e-3), tare_samples: int = 500,
                 gravity=(0.0, 0.0, -9.81), seed: int | None = 0):
        if not tool_mass >= 0:
            raise ValueError(f"tool_mass={tool_mass!r}: must be >= 0 [kg]")
        self.rng = np.random.default_rng(seed)
        self.tool_mass = float(tool_mass)
        self.tool_com = np.asarray(tool_com, float).reshape(3)
        ns = np.asarray(noise_std, float).reshape(2)
        if np.any(ns < 0):
            raise ValueError(f"noise_std={noise_std!r}: must be >= 0")
        self.noise_std = np.repeat(ns, 3)
        if bias is None:
            bias = self.rng.normal(0.0, np.repeat(np.asarray(bias_std, float), 3))
        self.bias = np.asarray(bias, float).reshape(6)
        self.gravity = np.asarray(gravity, float).reshape(3)
        c = self.tool_com
        self._com_skew = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        self._weight = self.tool_mass * self.gravity
        if tare_samples < 0:
            raise ValueError(f"tare_samples={tare_samples!r}: must be >= 0")
        self.offset = np.zeros(6)
        if tare_samples:
            self.offset = self.bias + self.rng.normal(0.0, self.noise_std / np.sqrt(tare_samples))
        self._noise_buf = np.zeros((0, 6))
        self._noise_i = 0

    def _noise(self) -> np.ndarray:
        # draw noise in blocks (one rng call per 4096 readings)
        if self._noise_i >= len(self._noise_buf):
            self._noise_buf = self.rng.standard_normal((4096, 6)) * self.noise_std
            self._noise_i = 0
        e = self._noise_buf[self._noise_i]
        self._noise_i += 1
        return e

    def reading(self, raw: np.ndarray) -> np.ndarray:
        """Sensor output (6,) in the sensor frame: raw + bias + noise - tare offset."""
        return raw + self.bias + self._noise() - self.offset

    def gravity_wrench(self, R_sensor: np.ndarray) -> np.ndarray:
        """The tool's gravity wrench in the sensor frame, about the sensor origin:
        [g_s; c x g_s], g_s = R_sensor^T m g.  R_sensor: sensor orientation in the world (from
        forward kinematics of the measured q).  The reading at rest in free space is its
        negative."""
        w = np.empty(6)
        w[:3] = R_sensor.T @ self._weight                    # tool weight g_s, sensor axes [N]
        w[3:] = self._com_skew @ w[:3]                       # c x g_s
        return w



@dataclass
class Measurement:
    """What the controller sees at one control step (task frame, SI units)."""
    q: np.ndarray          # (n,) joint positions [rad]
    dq: np.ndarray         # (n,) filtered joint velocities [rad/s]
    f: np.ndarray          # (6,) f_ext [N; Nm], ee on environment, about the ee point
    f_ff: np.ndarray = None  # (6,) raw sensor wrench (robot on tool) at the ee point, task axes
    wrench_raw: np.ndarray = field(default_factory=lambda: np.zeros(6))  # sensor output
    stamp: float = 0.0     # time stamp of the packet [s]
    seq: int = 0           # sequence number of the packet
    stale: bool = False    # True: no new data this period (values are the last fresh ones)
    age: float = 0.0       # time since the last fresh packet [s] (0 when fresh)
    ft_age: float = 0.0    # time since the last accepted F/T sample [s]
    flags: int = 0         # FaultFlag bits of this measurement
    # filled by the simulation loop from the arm controller's step:
    p: np.ndarray = None   # (6,) pose [m; rad] (position in task frame; log(R R_ref^T))
    v: np.ndarray = None   # (6,) velocity [m/s; rad/s]
    a: np.ndarray = None   # (6,) filtered difference of v [m/s^2; rad/s^2] (logging only)


class RobotSensors:
    """Reads a MuJoCo simulation the way the real robot's interfaces would.

    mj_model: the compiled scene (with the ``ft_force``/``ft_torque`` sensors);
    robot: the controller-side :class:`RobotModel` (the sensor frame; FK for the reading at rest);
    dt: control period [s].
    force_cutoff_hz: first-order low-pass on the wrench [Hz]; None (default) = the raw
    sensor wrench, as the paper's setup feeds it (it filters only the velocity). The F/T
    sample the controller gets each tick is MuJoCo's force/torque sensor of the last physics
    step, i.e. the wrench one physics step (1 ms at the default step) before the tick, as a
    several-kHz sensor (ATI Mini40: 7 kHz) read by a 500 Hz loop delivers its latest sample.
    A filter is needed only for contacts far stiffer than this scene's: with the wrench fed
    back every control period (J^T f_ext in eq. 2 and -M_v^-1 f_ext in eq. 6) a rigid contact
    gives the recursion f_{k+1} ~ (1 - alpha Lambda / M_v) f_k, Lambda the task-space inertia
    of the arm (about 10-16 kg along z for the iiwa, more than 2 M_v = 10 kg), which
    alternates and chatters unless alpha Lambda / M_v < 2 (alpha = filter gain, 0.31 at
    30 Hz / 500 Hz). A filter delays the force fed to eq. 1-2 (30 Hz: about 5 ms), so that the
    arm no longer realises eq. 5 with the measured force (the identified mass drops to 40 %).
    ft_fresh: read the F/T at the tick's own state (sample age 0; costs one mj_forward per tick).
    joint_names, ft_site, ft_body, ft_sensors: names in the scene (default: the bundled
    iiwa 14's; :class:`mpic.model.arm.Arm` gives them for any arm).
    Extra keywords go to :class:`JointSensor`
    (``cutoff_hz``, ``resolution``) and :class:`FTSensor` (``ft_noise_std``,
    ``ft_bias``, ``ft_tare_samples``, ``seed``).
    """

    def __init__(self, mj_model: mujoco.MjModel, robot: RobotModel, dt: float, *,
                 cutoff_hz: float = 50.0, resolution: float | None = None,
                 accel_cutoff_hz: float = 50.0, force_cutoff_hz: float | None = None,
                 ft_noise_std=(0.01, 2.5e-4), ft_bias=None, ft_tare_samples: int = 500,
                 seed: int | None = 0, ft_max_jump=(200.0, 20.0), ft_jump_hold: int = 2,
                 faults: Sequence[SensorFault] = (), joint_names: Sequence[str] = JOINT_NAMES,
                 ft_site: str = FT_SITE, ft_body: str = FT_BODY,
                 ft_sensors: Sequence[str] = ("ft_force", "ft_torque"),
                 ft_fresh: bool = False):
        self._mj_model = mj_model
        self.ft_fresh = bool(ft_fresh)
        fj = np.asarray(ft_max_jump, float).reshape(-1)
        if fj.shape != (2,) or np.isnan(fj).any() or np.any(fj <= 0):
            raise ValueError(f"ft_max_jump={ft_max_jump!r}: need (force [N], torque [Nm]), "
                             "both > 0 (inf = no check)")
        if isinstance(ft_jump_hold, bool) or not isinstance(ft_jump_hold, (int, np.integer)) \
                or ft_jump_hold < 0:
            raise ValueError(f"ft_jump_hold={ft_jump_hold!r}: must be an integer >= 0")
        for i, f in enumerate(faults):
            if not isinstance(f, SensorFault):
                raise ValueError(f"faults[{i}]={f!r}: expected a mpic.sim.sensors.SensorFault")
        self.ft_max_jump = np.repeat(fj, 3)          # per channel [N N N Nm Nm Nm]
        self.ft_jump_hold = int(ft_jump_hold)
        self.faults = list(faults)
        self.robot = robot
        self.dt = float(dt)
        joint_names = tuple(joint_names)
        jids = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
        if min(jids) < 0:
            raise ValueError(f"mj_model: joints {joint_names} not all present")
        self.qadr = np.array([mj_model.jnt_qposadr[j] for j in jids])
        self._contiguous = bool(np.all(np.diff(self.qadr) == 1))
        fname, tname = ft_sensors
        sf = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, fname)
        st = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, tname)
        if sf < 0 or st < 0:
            raise ValueError(f"mj_model: sensors {fname!r} and {tname!r} are required")
        a0, a1 = mj_model.sensor_adr[sf], mj_model.sensor_adr[st]
        if a1 != a0 + 3:
            raise ValueError(f"mj_model: {tname!r} must follow {fname!r} in sensordata")
        self.sadr = slice(a0, a0 + 6)
        # tool (everything after the sensor) mass and com in the sensor frame: the
        # calibration data of the real tool, taken from the model file
        b = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, ft_body)
        s = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, ft_site)
        if b < 0 or s < 0 or mj_model.site_bodyid[s] != b:
            raise ValueError(f"mj_model: site {ft_site!r} must be on body {ft_body!r}")
        mass, com_s = subtree_mass_com_in_site(mj_model, b, s)
        self.joints = JointSensor(len(jids), dt, cutoff_hz, resolution)
        self.ft = FTSensor(mass, com_s, noise_std=ft_noise_std, bias=ft_bias,
                           tare_samples=ft_tare_samples, seed=seed)
        self.force_filter = None if force_cutoff_hz is None else LowPass(force_cutoff_hz, dt, np.zeros(6))
        self.ff_filter = None if force_cutoff_hz is None else LowPass(force_cutoff_hz, dt, np.zeros(6))
        #: the loop's estimate of the task acceleration (logging only): filtered difference of v
        self.acc_filter = LowPass(accel_cutoff_hz, dt, np.zeros(6))
        if robot.X_ee_sensor is None:
            raise ValueError("robot: RobotModel needs sensor_frame (e.g. 'ft_site')")
        self._R_es = robot.X_ee_sensor.rotation.copy()
        self._to_ee = None                      # ArmController.sensor_wrench, set by attach()
        self._reset_stream(0.0)

    def attach(self, arm_controller) -> None:
        """Express the wrench as the controller needs it, with the controller's own kinematics:
        the sensor frame and the tool it carries are declared to ``arm_controller``
        (``mpic.ArmController.set_ft_sensor``), whose ``sensor_wrench`` then turns each reading
        into f_ext and f_ff at the ee point, world axes.  Needed before :meth:`measure`."""
        ft = self.ft
        arm_controller.set_ft_sensor(self.robot.sensor_frame, ft.tool_mass, ft.tool_com)
        self._to_ee = arm_controller.sensor_wrench
        self._init_force_filters()

    def _init_force_filters(self) -> None:
        if self.force_filter is None or self._to_ee is None:
            return
        self.force_filter.reset(0.0)
        # the raw reading at rest is minus the tool weight: f_ff = -(T g_w) = -f_ext(0)
        f_weight, _ = self._to_ee(self.joints.q, np.zeros(6))
        self.ff_filter.reset(-f_weight)

    def reset(self, data: mujoco.MjData) -> None:
        """Start the estimators at the current (resting) state."""
        q = data.qpos[self.qadr]
        self.joints.reset(q)
        self.robot.update(self.joints.q, np.zeros(len(q)))
        self._reset_stream(float(data.time))
        self.acc_filter.reset(0.0)
        self._init_force_filters()

    def _reset_stream(self, t: float) -> None:
        self._seq = 0
        self._prev_packet = None       # last packet delivered (after fault injection)
        self._last_fresh = None        # last packet used (stamp, seq)
        self._w_ok = None              # last accepted F/T reading (6,)
        self._w_ok_stamp = t
        self._w_rejected = None        # last rejected F/T reading (for confirmation)
        self._n_rejected = 0
        self._last_meas = None

    def read_joints(self, data: mujoco.MjData):
        q_true = data.qpos[self.qadr[0]:self.qadr[-1] + 1] if self._contiguous else data.qpos[self.qadr]
        return self.joints.measure(q_true)

    def read_packet(self, data: mujoco.MjData) -> Packet:
        """The packet the interface delivers now (before fault injection). The F/T sample is
        that of the last physics step (age one step), or with ``ft_fresh`` that of the current
        state (one more mj_forward per tick; a diagnostic of the sample age)."""
        if self.ft_fresh:
            mujoco.mj_forward(self._mj_model, data)
        q_true = data.qpos[self.qadr[0]:self.qadr[-1] + 1] if self._contiguous else data.qpos[self.qadr]
        self._seq += 1
        return Packet(self._seq, float(data.time), np.array(q_true, float),
                      self.ft.reading(data.sensordata[self.sadr]))

    def _check_wrench(self, w: np.ndarray) -> tuple:
        """F/T plausibility: (accepted reading (6,), flags)."""
        flags = 0
        if not math.isfinite(w.sum()):            # a NaN or Inf entry (cheaper than isfinite().all())
            flags |= _FT_NONFINITE
        elif self._w_ok is not None and (np.abs(w - self._w_ok) > self.ft_max_jump).any():
            confirmed = (self._w_rejected is not None
                         and (np.abs(w - self._w_rejected) <= self.ft_max_jump).all())
            if confirmed or self._n_rejected >= self.ft_jump_hold:
                self._n_rejected = 0          # a real step (or too many rejections): accept
                self._w_rejected = None
                return w, flags
            self._n_rejected += 1
            self._w_rejected = w.copy()
            flags |= _FT_JUMP
        else:
            self._n_rejected = 0
            self._w_rejected = None
            return w, flags
        if self._w_ok is None:   # nothing accepted yet: the reading at rest (tool weight)
            self.robot.kinematics(self.joints.q)
            return -self.ft.gravity_wrench(self.robot.R @ self._R_es), flags
        return self._w_ok, flags

    def measure(self, data: mujoco.MjData) -> Measurement:
        """One control step of sensing: packet (+ faults), checks, encoders, velocity
        filter, FK, F/T sensor.  Never returns NaN/Inf in q, dq, f, f_ff."""
        pk = self.read_packet(data)
        for f in self.faults:                                 # fault injection
            pk = f.apply(pk, self._prev_packet, pk.stamp)
        self._prev_packet = pk
        last = self._last_fresh
        flags = 0
        if last is not None and (pk.seq <= last[1] or not pk.stamp > last[0]):
            flags |= _STALE
        if not math.isfinite(pk.q.sum()):
            flags |= _Q_INVALID
        if flags & _Q_INVALID and self._last_meas is None:
            pk.q = self.joints.q.copy()       # nothing measured yet: the reset position
        elif flags and self._last_meas is not None:
            # no new information: the last fresh values, flagged
            m = self._last_meas
            return Measurement(q=m.q.copy(), dq=m.dq.copy(), f=m.f.copy(), f_ff=m.f_ff.copy(),
                               wrench_raw=m.wrench_raw.copy(), stamp=m.stamp, seq=m.seq,
                               stale=True, age=float(data.time) - m.stamp,
                               ft_age=float(data.time) - self._w_ok_stamp, flags=int(flags))
        gap = 0.0 if last is None else pk.stamp - last[0]
        self._last_fresh = (pk.stamp, pk.seq)
        j = self.joints
        if gap > 1.5 * self.dt:
            # fresh data after a gap: finite difference over the real elapsed time and
            # restart the filter there (the robot moved meanwhile)
            j.q[:] = j.quantize(pk.q)
            dq = (j.q - j._q_prev) / gap
            j.filter.reset(dq)
            j._q_prev[:] = j.q
            q, dq = j.q, j.filter.y
            flags |= _TIME_GAP
        else:
            q, dq = j.measure(pk.q)
        if self._to_ee is None:
            raise RuntimeError("RobotSensors.measure: call attach(arm_controller) first")
        raw, wflags = self._check_wrench(pk.wrench)
        flags |= wflags
        if not wflags:
            self._w_ok = raw.copy()
            self._w_ok_stamp = pk.stamp
        # f_ff: the reading at the ee point, task axes; f: plus the tool weight (C++, the
        # controller's kinematics of the measured q)
        f, f_ff = self._to_ee(q, raw)
        if self.force_filter is not None:
            f = self.force_filter(f).copy()
            f_ff = self.ff_filter(f_ff).copy()
        m = Measurement(q=q, dq=dq, f=f, f_ff=f_ff, wrench_raw=raw,
                        stamp=pk.stamp, seq=pk.seq, stale=False, age=0.0,
                        ft_age=pk.stamp - self._w_ok_stamp, flags=int(flags))
        self._last_meas = m
        return m
