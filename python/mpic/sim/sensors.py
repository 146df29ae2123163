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
from dataclasses import dataclass, field
from typing import Sequence

import mujoco
import numpy as np

from mpic import _core
from mpic.assets import FT_BODY, FT_SITE, JOINT_NAMES
from mpic.model.robot_model import RobotModel
from mpic.model.tool import payload_inertia, subtree_mass_com_in_site  # noqa: F401 - payload_inertia: re-export
from mpic.sim.native import mujoco_library, sim_core

__all__ = ["LowPass", "JointSensor", "FTSensor", "Measurement", "RobotSensors", "Packet",
           "FaultFlag", "SensorFault", "FTDropout", "FTSpike", "SensorFreeze", "EncoderDropout"]


_SF = getattr(getattr(_core, "sim", None), "SimFlag", None)   # the C++ bits (src/sim/sim_sensors.hpp)


class FaultFlag(enum.IntFlag):
    """Bits of ``Measurement.flags`` and of the log column ``flags`` (several at once); the
    values are the C++ ``mpic::sim::SimFlag``'s."""
    NONE = 0
    FT_NONFINITE = int(_SF.FT_NONFINITE) if _SF else 1 << 0    # F/T reading had NaN/Inf: last accepted value held
    FT_JUMP = int(_SF.FT_JUMP) if _SF else 1 << 1              # F/T sample failed the jump plausibility bound: held
    STALE = int(_SF.STALE) if _SF else 1 << 2                  # packet did not advance (sequence / time stamp): not used
    Q_INVALID = int(_SF.Q_INVALID) if _SF else 1 << 3          # encoder values non-finite: packet not used
    TIME_GAP = int(_SF.TIME_GAP) if _SF else 1 << 4            # fresh packet after a gap: velocity filter restarted
    FT_TIMEOUT = int(_SF.FT_TIMEOUT) if _SF else 1 << 5        # no valid F/T sample for longer than the loop's ft_timeout
    BRAKE = int(_SF.BRAKE) if _SF else 1 << 6                  # the loop applied its braking command
    CMD_NONFINITE = int(_SF.CMD_NONFINITE) if _SF else 1 << 7  # the controller returned a non-finite command (replaced)
    TAU_NONFINITE = int(_SF.TAU_NONFINITE) if _SF else 1 << 8  # the torque law gave a non-finite torque (replaced)
    TAU_SATURATED = int(_SF.TAU_SATURATED) if _SF else 1 << 9  # at least one joint torque was clipped at its limit
    JOINT_LIMIT = int(_SF.JOINT_LIMIT) if _SF else 1 << 10     # a joint's braking-distance bound held the arm back
    JOINT_VELOCITY = int(_SF.JOINT_VELOCITY) if _SF else 1 << 11  # a joint's velocity limit held the arm back
    SINGULAR = int(_SF.SINGULAR) if _SF else 1 << 12           # singular pose: the damped pseudo-inverse was active
    COLLISION = int(_SF.COLLISION) if _SF else 1 << 20         # a collision was detected: its reaction is active
    MODEL_MISMATCH = int(_SF.MODEL_MISMATCH) if _SF else 1 << 21  # a sustained unexplained joint torque

    @classmethod
    def names(cls, bits: int) -> list:
        return [f.name for f in cls if f.value and int(bits) & f.value]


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
    """Encoder and velocity-filter parameters of :class:`RobotSensors`: the per-packet estimator
    (quantized encoders, filtered finite-difference velocity at the control rate, its restart
    after a gap) is C++ (``mpic._core.sim.SimSensors``, src/sim/sim_sensors.cpp).

    dt: control period [s]; cutoff_hz: velocity filter cut-off [Hz] (paper: 50);
    resolution: encoder quantum [rad] (None = no quantization).
    """

    def __init__(self, n: int, dt: float, cutoff_hz: float = 50.0,
                 resolution: float | None = None):
        if resolution is not None and not resolution > 0:
            raise ValueError(f"resolution={resolution!r}: must be > 0 [rad] or None")
        self.n, self.dt, self.resolution = int(n), float(dt), resolution
        self.filter = LowPass(cutoff_hz, dt, np.zeros(n))   # its alpha is the estimator's

    def quantize(self, q):
        """The encoder reading of q at the start (the C++ estimator quantizes every packet alike)."""
        r = self.resolution
        return np.array(q, float) if r is None else np.round(np.asarray(q, float) / r) * r


class FTSensor:
    """6-axis F/T sensor model: raw wrench + constant bias + white Gaussian noise,
    minus the tare offset (the tool's weight is compensated by the arm controller,
    ``ArmController.sensor_wrench``). This class holds the calibration and the noise stream; the
    reading of each packet is C++ (``mpic._core.sim.SimSensors``).

    tool_mass [kg], tool_com [m] (tool centre of mass in the sensor frame),
    noise_std = (force [N], torque [Nm]) standard deviations (ATI Mini40 class:
    ~0.01 N / 2.5e-4 Nm), bias: 6 values [N, Nm], or None for a random bias of
    magnitude bias_std (seeded), tare: subtract an offset estimated by averaging
    ``tare_samples`` readings at rest in free space (simulated: the offset estimate is
    bias + the mean of that many noise samples).
    """

    def __init__(self, tool_mass: float, tool_com, *, noise_std=(0.01, 2.5e-4),
                 bias=None, bias_std=(0.2, 5e-3), tare_samples: int = 500,
                 seed: int | None = 0):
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
        if tare_samples < 0:
            raise ValueError(f"tare_samples={tare_samples!r}: must be >= 0")
        self.offset = np.zeros(6)
        if tare_samples:
            self.offset = self.bias + self.rng.normal(0.0, self.noise_std / np.sqrt(tare_samples))

    def noise_rows(self) -> np.ndarray:
        """The next 4096 noise samples (4096, 6) of the reading [N, Nm], one row per packet, from
        the seeded generator (the C++ sensor model consumes them in order)."""
        return self.rng.standard_normal((4096, 6)) * self.noise_std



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
    iiwa 14's; :class:`mpic.sim.arm.Arm` gives them for any arm).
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
        #: the loop's estimate of the task acceleration (logging only): filtered difference of v
        self.acc_filter = LowPass(accel_cutoff_hz, dt, np.zeros(6))
        if robot.X_ee_sensor is None:
            raise ValueError("robot: RobotModel needs sensor_frame (e.g. 'ft_site')")
        self.core = None                         # mpic._core.sim.SimSensors, made by attach()
        self._prev_packet = None                 # the last packet delivered (after fault injection)
        self.q = self.joints.quantize(np.zeros(len(jids)))   # joint angles at the reset [rad]
        self._t0 = 0.0

    def attach(self, arm_controller) -> None:
        """Express the wrench as the controller needs it, with the controller's own kinematics:
        the sensor frame and the tool it carries are declared to ``arm_controller``
        (``mpic.ArmController.set_ft_sensor``), whose ``sensor_wrench`` then turns each reading
        into f_ext and f_ff at the ee point, world axes. Makes the C++ sensor model
        (``self.core``); needed before :meth:`measure`."""
        ft = self.ft
        arm_controller.set_ft_sensor(self.robot.sensor_frame, ft.tool_mass, ft.tool_com)
        sim = sim_core()
        st = sim.SensorSettings()
        st.qpos_address = [int(a) for a in self.qadr]
        st.sensordata_address = int(self.sadr.start)
        st.dt = self.dt
        st.velocity_alpha = float(self.joints.filter.alpha)
        st.resolution = 0.0 if self.joints.resolution is None else float(self.joints.resolution)
        st.force_alpha = 0.0 if self.force_filter is None else float(self.force_filter.alpha)
        st.bias, st.offset, st.max_jump = ft.bias, ft.offset, self.ft_max_jump
        st.jump_hold = self.ft_jump_hold
        st.ft_fresh = self.ft_fresh
        self.core = sim.SimSensors(mujoco_library(), self._mj_model, arm_controller, st)
        self.arm_controller = arm_controller
        self.core.reset(self._q_raw, self._t0)

    def reset(self, data: mujoco.MjData) -> None:
        """Start the estimators at the current (resting) state."""
        self._q_raw = np.array(data.qpos[self.qadr], float)
        self._t0 = float(data.time)
        self.q = self.joints.quantize(self._q_raw)
        self.robot.update(self.q, np.zeros(len(self.q)))
        self._prev_packet = None
        if self.core is not None:
            self.core.reset(self._q_raw, self._t0)

    def feed_noise(self, rows: int) -> None:
        """Make sure the C++ sensor model holds the noise of the next ``rows`` packets (the
        generator's stream is drawn in blocks of 4096 rows, in order)."""
        core = self.core
        if rows > core.noise_capacity - 4096:
            raise ValueError(f"rows={rows!r}: at most {core.noise_capacity - 4096} packets at once")
        while core.noise_available < rows:
            core.push_noise(self.ft.noise_rows())

    def read_packet(self, data: mujoco.MjData) -> Packet:
        """The packet the interface delivers now (before fault injection). The F/T sample is
        that of the last physics step (age one step), or with ``ft_fresh`` that of the current
        state (one more mj_forward per tick; a diagnostic of the sample age)."""
        self.feed_noise(1)
        seq, stamp, q, w = self.core.read_packet(data)
        return Packet(int(seq), float(stamp), q, w)

    def measure(self, data: mujoco.MjData) -> Measurement:
        """One control step of sensing: packet (+ faults), checks, encoders, velocity
        filter, FK, F/T sensor (C++).  Never returns NaN/Inf in q, dq, f, f_ff."""
        if self.core is None:
            raise RuntimeError("RobotSensors.measure: call attach(arm_controller) first")
        if not self.faults:
            self.feed_noise(1)
            return self._measurement(self.core.measure(data))
        pk = self.read_packet(data)
        for f in self.faults:                                 # fault injection
            pk = f.apply(pk, self._prev_packet, pk.stamp)
        self._prev_packet = pk
        return self._measurement(self.core.measure_packet(pk.seq, pk.stamp, pk.q, pk.wrench,
                                                          float(data.time)))

    def last(self) -> Measurement:
        """The last measurement (C++ state) as a :class:`Measurement`."""
        return self._measurement(self.core.last())

    @staticmethod
    def _measurement(t) -> Measurement:
        q, dq, f, f_ff, raw, stamp, seq, stale, age, ft_age, flags = t
        return Measurement(q=q, dq=dq, f=f, f_ff=f_ff, wrench_raw=raw, stamp=stamp, seq=seq,
                           stale=stale, age=age, ft_age=ft_age, flags=int(flags))
