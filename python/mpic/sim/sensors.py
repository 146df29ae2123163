"""Sensors as on the real robot (paper, section IV-B).

The controller only sees what these classes return, never MuJoCo's internal state:

* joint positions from the encoders (optionally quantized);
* joint velocities from a filtered finite-difference derivative of the measured
  positions, evaluated at the control rate (first-order low-pass, 50 Hz cut-off);
* end-effector pose and velocity from the forward kinematics of the measured q, q_dot
  (Pinocchio, :class:`mpic.robot.model.RobotModel`);
* the end-effector wrench from the 6-axis F/T sensor between flange and tool, with a
  constant bias and Gaussian noise, the tool's gravity compensated, moved to the
  end-effector point and expressed in the task axes in the paper's sign convention
  (f_ext = wrench the END EFFECTOR EXERTS ON THE ENVIRONMENT, eqs. 1 and 5).

MuJoCo's ``force``/``torque`` sensors on ``ft_site`` return the wrench exerted by the
robot (link7) on the sensor-side body and its subtree (the tool), in the site frame,
moment about the site.  With the tool static:  w_robot->tool + W_gravity(tool) +
W_env->tool = 0, so  f_ext = -W_env->tool = w_robot->tool + W_gravity(tool).  (The
tool's own inertial forces are not compensated, as on the real setup.)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from mpic.models import FT_BODY, FT_SITE, JOINT_NAMES
from mpic.robot.model import RobotModel

__all__ = ["LowPass", "JointSensor", "FTSensor", "Measurement", "RobotSensors"]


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
    minus the tare offset, plus the tool's gravity wrench.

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

    def compensate(self, reading: np.ndarray, R_sensor: np.ndarray) -> np.ndarray:
        """f_ext in the sensor frame (about the sensor origin), paper sign: reading +
        gravity wrench of the tool.  R_sensor: sensor orientation in the world
        (from forward kinematics of the measured q)."""
        g_s = R_sensor.T @ (self.tool_mass * self.gravity)   # tool weight, sensor axes [N]
        w = reading.copy()
        w[:3] += g_s
        w[3:] += self._com_skew @ g_s                        # c x g_s
        return w


@dataclass
class Measurement:
    """What the controller sees at one control step (task frame, SI units)."""
    q: np.ndarray          # (n,) joint positions [rad]
    dq: np.ndarray         # (n,) filtered joint velocities [rad/s]
    p: np.ndarray          # (6,) pose [m; rad] (position in task frame; log(R R_ref^T))
    v: np.ndarray          # (6,) velocity [m/s; rad/s]
    a: np.ndarray          # (6,) filtered difference of v [m/s^2; rad/s^2] (logging only)
    f: np.ndarray          # (6,) f_ext [N; Nm], ee on environment, about the ee point
    f_ff: np.ndarray = None  # (6,) raw sensor wrench (robot on tool) at the ee point, task axes
    wrench_raw: np.ndarray = field(default_factory=lambda: np.zeros(6))  # sensor output


class RobotSensors:
    """Reads a MuJoCo simulation the way the real robot's interfaces would.

    mj_model: the compiled scene (with the ``ft_force``/``ft_torque`` sensors);
    robot: the controller-side :class:`RobotModel` (FK of the measured state);
    dt: control period [s].
    force_cutoff_hz: first-order low-pass on the wrench [Hz] (None = raw, like the
    sensor's own configurable filter).  It is needed for stiff contact: with the
    wrench fed back every control period (J^T f_ext in eq. 2 and -M_v^-1 f_ext in
    eq. 6) a rigid contact gives the recursion f_{k+1} ~ (1 - alpha Lambda / M_v) f_k,
    Lambda the task-space inertia of the arm (about 10-16 kg along z for the iiwa,
    more than 2 M_v = 10 kg), which alternates and chatters unless
    alpha Lambda / M_v < 2 (alpha = filter gain, 0.31 at 30 Hz / 500 Hz).
    Extra keywords go to :class:`JointSensor`
    (``cutoff_hz``, ``resolution``) and :class:`FTSensor` (``ft_noise_std``,
    ``ft_bias``, ``ft_tare_samples``, ``seed``).
    """

    def __init__(self, mj_model: mujoco.MjModel, robot: RobotModel, dt: float, *,
                 cutoff_hz: float = 50.0, resolution: float | None = None,
                 accel_cutoff_hz: float = 50.0, force_cutoff_hz: float | None = 30.0,
                 ft_noise_std=(0.01, 2.5e-4), ft_bias=None, ft_tare_samples: int = 500,
                 seed: int | None = 0):
        self.robot = robot
        self.dt = float(dt)
        jids = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
        if min(jids) < 0:
            raise ValueError(f"mj_model: joints {JOINT_NAMES} not all present")
        self.qadr = np.array([mj_model.jnt_qposadr[j] for j in jids])
        self._contiguous = bool(np.all(np.diff(self.qadr) == 1))
        sf = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")
        st = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")
        if sf < 0 or st < 0:
            raise ValueError("mj_model: sensors 'ft_force' and 'ft_torque' are required")
        a0, a1 = mj_model.sensor_adr[sf], mj_model.sensor_adr[st]
        if a1 != a0 + 3:
            raise ValueError("mj_model: 'ft_torque' must follow 'ft_force' in sensordata")
        self.sadr = slice(a0, a0 + 6)
        # tool (everything after the sensor) mass and com in the sensor frame: the
        # calibration data of the real tool, taken from the model file
        b = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, FT_BODY)
        s = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, FT_SITE)
        if b < 0 or s < 0 or mj_model.site_bodyid[s] != b:
            raise ValueError(f"mj_model: site {FT_SITE!r} must be on body {FT_BODY!r}")
        mass, com_s = _subtree_mass_com_in_site(mj_model, b, s)
        self.joints = JointSensor(len(jids), dt, cutoff_hz, resolution)
        self.ft = FTSensor(mass, com_s, noise_std=ft_noise_std, bias=ft_bias,
                           tare_samples=ft_tare_samples, seed=seed)
        self.v_prev = np.zeros(6)
        self.force_filter = None if force_cutoff_hz is None else LowPass(force_cutoff_hz, dt, np.zeros(6))
        self.ff_filter = None if force_cutoff_hz is None else LowPass(force_cutoff_hz, dt, np.zeros(6))
        self.acc_filter = LowPass(accel_cutoff_hz, dt, np.zeros(6))
        if robot.X_ee_sensor is None:
            raise ValueError("robot: RobotModel needs sensor_frame (e.g. 'ft_site')")
        self._R_es = robot.X_ee_sensor.rotation.copy()

    def reset(self, data: mujoco.MjData) -> None:
        """Start the estimators at the current (resting) state."""
        q = data.qpos[self.qadr]
        self.joints.reset(q)
        self.robot.update(self.joints.q, np.zeros(len(q)))
        self.v_prev[:] = 0.0
        self.acc_filter.reset(0.0)
        if self.force_filter is not None:
            self.force_filter.reset(0.0)
            # raw reading at rest = tool weight, moved to the ee point
            w = np.zeros(6)
            self.ff_filter.reset(0.0)
            R_s = self.robot.R @ self._R_es
            g_s = R_s.T @ (self.ft.tool_mass * self.ft.gravity)
            w[:3], w[3:] = -g_s, -np.cross(self.ft.tool_com, g_s)
            self.ff_filter.reset(self.robot.sensor_to_ee_wrench(w[:3], w[3:]))

    def read_joints(self, data: mujoco.MjData):
        q_true = data.qpos[self.qadr[0]:self.qadr[-1] + 1] if self._contiguous else data.qpos[self.qadr]
        return self.joints.measure(q_true)

    def measure(self, data: mujoco.MjData) -> Measurement:
        """One control step of sensing: encoders, velocity filter, FK, F/T sensor."""
        q, dq = self.read_joints(data)
        robot = self.robot
        robot.update(q, dq)                                   # FK + dynamics of measured state
        p = robot.task_pose()
        v = robot.task_velocity()
        a = self.acc_filter((v - self.v_prev) / self.dt)      # estimated acceleration
        self.v_prev[:] = v
        raw = self.ft.reading(data.sensordata[self.sadr])
        w_s = self.ft.compensate(raw, robot.R @ self._R_es)
        f = robot.sensor_to_ee_wrench(w_s[:3], w_s[3:])
        f_ff = robot.sensor_to_ee_wrench(raw[:3], raw[3:])
        if self.force_filter is not None:
            f = self.force_filter(f).copy()
            f_ff = self.ff_filter(f_ff).copy()
        return Measurement(q=q, dq=dq, p=p, v=v, a=a.copy(), f=f, f_ff=f_ff, wrench_raw=raw)


def payload_inertia(m: mujoco.MjModel, body_name: str = FT_BODY):
    """Spatial inertia (pinocchio.Inertia) of a body (no children allowed) expressed in
    its parent body's frame, from the compiled MuJoCo model."""
    import pinocchio as pin
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body_name)
    if b < 0:
        raise ValueError(f"body_name={body_name!r}: no such body")
    if np.any(m.body_parentid[1:] == b):
        raise ValueError(f"body_name={body_name!r}: has child bodies (not supported)")
    def rot(quat):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        return R.reshape(3, 3)
    Ri = rot(m.body_iquat[b])
    I_body = pin.Inertia(float(m.body_mass[b]), m.body_ipos[b].copy(),
                         Ri @ np.diag(m.body_inertia[b]) @ Ri.T)
    return pin.SE3(rot(m.body_quat[b]), m.body_pos[b].copy()).act(I_body)


def _subtree_mass_com_in_site(m: mujoco.MjModel, body: int, site: int):
    """Mass [kg] and centre of mass [m] of a body's subtree, in a site's frame (at qpos0)."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    com_w = d.subtree_com[body]
    R = d.site_xmat[site].reshape(3, 3)
    return float(m.body_subtreemass[body]), R.T @ (com_w - d.site_xpos[site])
