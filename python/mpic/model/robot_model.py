"""Controller-side robot model (Pinocchio): model preparation, kinematics and stand-alone
dynamics queries.  The control step itself (eqs. 1-4 below) runs in C++,
:class:`mpic.ArmController`; :meth:`RobotModel.arm_model` hands this model to it.

Paper (Bednarczyk, Omran, Bayle, "Model Predictive Impedance Control"), section II-A:

    M(q) q'' + C(q, q') + G(q) = tau_c - J(q)^T f_ext                        (1)
    tau_c = M(q) nu + C(q, q') + G(q) + J(q)^T f_ext   =>   q'' = nu        (2)
    p'' = J(q) q'' + J'(q, q') q'                                           (3)
    nu = J^+ (u - J' q')                               =>   p'' = u         (4)

Conventions used everywhere in mpic:

* Task space, m = 6: p = [position of the end-effector frame in the task frame [m];
  orientation error [rad]], task-frame axes are parallel to the world axes.
* Orientation: the rotation-vector error of the end-effector rotation R relative to the
  reference orientation R_ref, ``log(R_ref^T R)``, expressed in the task (world) axes,
  i.e. ``R_ref log(R_ref^T R) = log(R R_ref^T)``.  The paper treats p as a vector whose
  derivative is the task velocity; with this choice p_dot = omega (world angular
  velocity) and p_ddot = omega_dot hold exactly at the reference and to first order
  near it (the error of the approximation grows with the square of the angle), which
  is what the high orientation stiffness of the paper keeps small.
* J is the 6 x n world-aligned (LOCAL_WORLD_ALIGNED) Jacobian of the end-effector frame,
  [linear; angular]; J'q' is the classical acceleration drift of that frame.
* f_ext (eqs. 1, 5) is the wrench the END EFFECTOR EXERTS ON THE ENVIRONMENT, in task
  axes, force [N] and moment [Nm] about the end-effector point.  The environment
  applies -f_ext on the robot, which enters eq. (1) as -J^T f_ext.  Example: pressing
  down on the table gives f_z < 0; pushing the tool with a force F (environment on
  robot) gives f_ext = -F, and the impedance (5) then deflects the tool along F by
  F / K_v in steady state.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from mpic.assets import IIWA14_XML, TORQUE_LIMITS

#: KUKA LBR iiwa 14 R820 joint speeds of the data sheet (85, 85, 100, 75, 130, 135, 135 deg/s)
IIWA14_VELOCITY_LIMITS = tuple(float(np.radians(v)) for v in (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0))

__all__ = ["RobotModel", "rotation_error", "LWA"]

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def rotation_error(R: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Orientation part of p [rad]: log(R_ref^T R) expressed in the task axes = log(R R_ref^T)."""
    return pin.log3(R @ R_ref.T)



def frame_id(model, name: str, what: str = "ee_frame") -> int:
    """Index of the frame ``name`` of a Pinocchio model. Where a joint and a link share the name
    (legal in URDF), the link's; ValueError naming ``what`` and the frames when there is none,
    or several and none of them a link (Pinocchio's own lookup then fails with "Several frames
    match the filter")."""
    import pinocchio as pin
    hits = [i for i, f in enumerate(model.frames) if f.name == name]
    if not hits:
        raise ValueError(f"{what}={name!r}: no such frame (frames: {[f.name for f in model.frames]})")
    if len(hits) == 1:
        return hits[0]
    bodies = [i for i in hits if model.frames[i].type == pin.FrameType.BODY]
    if bodies:
        return bodies[0]
    kinds = ", ".join(str(model.frames[i].type).rsplit(".", 1)[-1].lower() for i in hits)
    raise ValueError(f"{what}={name!r}: {len(hits)} frames have this name ({kinds}) and none is a link; "
                     "rename one in the model file")

class RobotModel:
    """Pinocchio model of the robot as the controller knows it.

    Parameters
    ----------
    path: MJCF (``.xml``) or URDF (``.urdf``) file; default: the bundled iiwa 14 MJCF.
    ee_frame: name of the end-effector frame (MJCF site / URDF link), default ``"tip"``.
    sensor_frame: optional name of the F/T sensor frame (rigidly attached to the same
        joint as ``ee_frame``), used to move measured wrenches to the end effector.
    armature: rotor inertia added to diag(M) [kg m^2] (length n); default: from the file
        (MJCF ``armature``; zero for URDF).
    damping: viscous joint friction [Nms/rad] (length n), compensated by the arm
        controller when ``friction_compensation`` is True; default: from the file
        (MJCF/URDF ``damping``).
    torque_limits: |tau| bounds [Nm] (length n); default: the iiwa 14 data sheet values
        (or the URDF ``effort`` limits when finite).
    task_origin: world position of the task-frame origin [m] (task axes = world axes).
    R_ref: 3x3 reference orientation of the end-effector frame (default identity).
    pinv_damping: maximum damping lambda_max of the damped pseudo-inverse [-];
    pinv_threshold: manipulability below which the damping starts [m^3 rad^3 units].
    model: an already built ``pinocchio.Model`` to use instead of reading ``path``
        (:meth:`mpic.sim.arm.Arm.robot_model` locks gripper joints and adds frames).

    Any arm: :class:`mpic.sim.arm.Arm` prepares an MJCF/URDF file for the simulation
    and builds this model from it (``Arm.robot_model()``).
    """

    def __init__(self, path: str | os.PathLike | None = None, ee_frame: str = "tip", *,
                 sensor_frame: str | None = None,
                 armature: Sequence[float] | None = None,
                 damping: Sequence[float] | None = None,
                 torque_limits: Sequence[float] | None = None,
                 velocity_limits: Sequence[float] | None = None,
                 friction_compensation: bool = True,
                 task_origin: Sequence[float] = (0.0, 0.0, 0.0),
                 R_ref: np.ndarray | None = None,
                 pinv_damping: float = 0.05,
                 pinv_threshold: float = 1e-3,
                 model: "pin.Model | None" = None):
        path = Path(IIWA14_XML if path is None else path)
        if not path.is_file():
            raise ValueError(f"path={str(path)!r}: file not found")
        suffix = path.suffix.lower()
        if model is not None:
            self.model = model                  # built by the caller (mpic.sim.arm)
        elif suffix == ".urdf":
            self.model = pin.buildModelFromUrdf(str(path))
        elif suffix in (".xml", ".mjcf"):
            self.model = pin.buildModelFromMJCF(str(path))
        else:
            raise ValueError(f"path={str(path)!r}: expected a .xml (MJCF) or .urdf file")
        self.path = path
        model = self.model
        self.n = n = model.nv
        # continuous (unbounded revolute) joints: Pinocchio's configuration is (cos q, sin q)
        # (nq = 2, nv = 1); every method here takes the joint angles q (n,) and maps them
        self._iq, self._iv, self._cq, self._cv = [], [], [], []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            if jm.nq == jm.nv:
                self._iq += range(jm.idx_q, jm.idx_q + jm.nq)
                self._iv += range(jm.idx_v, jm.idx_v + jm.nv)
            elif jm.nq == 2 and jm.nv == 1:
                self._cq.append(jm.idx_q)
                self._cv.append(jm.idx_v)
            else:
                raise ValueError(f"path={str(path)!r}: joint {model.names[j]!r} ({jm.shortname()}): "
                                 "only revolute, continuous and prismatic joints are supported")
        self._mapped = bool(self._cq)
        self._qconf = np.zeros(model.nq)
        self.fid = frame_id(model, ee_frame, "ee_frame")
        self.ee_frame = ee_frame

        def vec(name, value, default):
            if value is None:
                return np.array(default, dtype=float)
            v = np.asarray(value, dtype=float).reshape(-1)
            if v.shape != (n,):
                raise ValueError(f"{name}: expected {n} values, got {v.shape[0]}")
            if not np.all(v >= 0):
                raise ValueError(f"{name}: values must be >= 0, got {v}")
            return v

        model.armature = vec("armature", armature, model.armature)
        self.damping = vec("damping", damping, model.damping)
        model.damping = self.damping.copy()
        if torque_limits is None:
            eff = np.asarray(model.effortLimit, float)
            torque_limits = eff if np.all(np.isfinite(eff)) and np.all(eff > 0) else (
                TORQUE_LIMITS if n == len(TORQUE_LIMITS) else np.full(n, np.inf))
        self.tau_max = vec("torque_limits", torque_limits, None)
        # |dq| bounds of the joint-limit rows [rad/s]: given, else the bundled iiwa 14's data
        # sheet values (its MJCF has none), else the file's (mpic.ArmModel; a default where none)
        if velocity_limits is None and path is not None and Path(path).resolve() == Path(IIWA14_XML).resolve():
            velocity_limits = IIWA14_VELOCITY_LIMITS
        self.velocity_limits = None if velocity_limits is None else vec("velocity_limits", velocity_limits, None)
        self.friction_compensation = bool(friction_compensation)
        self.task_origin = np.asarray(task_origin, float).reshape(3)
        self.R_ref = np.eye(3) if R_ref is None else self._check_rot("R_ref", R_ref)
        if not pinv_damping >= 0 or not pinv_threshold > 0:
            raise ValueError("pinv_damping must be >= 0 and pinv_threshold > 0")
        self.pinv_damping = float(pinv_damping)
        self.pinv_threshold = float(pinv_threshold)

        self.sensor_frame = sensor_frame
        self.X_ee_sensor = None  # placement of the sensor frame in the ee frame
        if sensor_frame is not None:
            if not model.existFrame(sensor_frame):
                raise ValueError(f"sensor_frame={sensor_frame!r}: no such frame in {path.name}")
            sf = model.frames[frame_id(model, sensor_frame, "sensor_frame")]
            ef = model.frames[self.fid]
            if sf.parentJoint != ef.parentJoint:
                raise ValueError(f"sensor_frame={sensor_frame!r}: must be rigidly attached to "
                                 f"the joint of ee_frame={ee_frame!r}")
            self.X_ee_sensor = ef.placement.inverse() * sf.placement

        self.data = model.createData()
        self.q_lower = np.asarray(model.lowerPositionLimit, float).copy()
        self.q_upper = np.asarray(model.upperPositionLimit, float).copy()
        self._zero = np.zeros(n)
        # quantities filled by update()
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self.M = np.zeros((n, n))
        self.Minv = np.zeros((n, n))
        self.nle = np.zeros(n)
        self.J = np.zeros((6, n))
        self.Jdot_qdot = np.zeros(6)
        self.x = np.zeros(3)       # ee position, world [m]
        self.R = np.eye(3)         # ee orientation, world
        self.twist = np.zeros(6)   # [v; omega], world axes [m/s, rad/s]
        self.payload_removed = False
        self.tool = (0.0, np.zeros(3))  # (mass [kg], com in the ee frame [m]) left out of the model
        #: friction compensation uses dq + velocity_lead * nu_prev [s]: the measured
        #: velocity lags (filter + finite difference) and the torque is held for a period
        self.velocity_lead = 0.0

    @staticmethod
    def _check_rot(name, R):
        R = np.asarray(R, float)
        if R.shape != (3, 3) or np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError(f"{name}: expected a 3x3 rotation matrix")
        return R.copy()

    @classmethod
    def from_mjcf(cls, path=None, ee_frame="tip", **kw) -> "RobotModel":
        """Model from an MJCF file (default: bundled iiwa 14, ``sensor_frame="ft_site"``)."""
        if path is None or Path(path).resolve() == IIWA14_XML.resolve():
            kw.setdefault("sensor_frame", "ft_site")
        return cls(path, ee_frame, **kw)

    @classmethod
    def from_urdf(cls, path, ee_frame, **kw) -> "RobotModel":
        """Model from a URDF file, e.g. Drake's iiwa14 with ``ee_frame="iiwa_link_ee_kuka"``."""
        return cls(path, ee_frame, **kw)

    def remove_payload(self, inertia: "pin.Inertia", joint: int | None = None) -> None:
        """Take a payload (e.g. everything after the F/T sensor) out of the model.

        ``inertia``: the payload's spatial inertia expressed in the frame of ``joint``
        (default: the joint carrying the end-effector frame).  With the payload
        removed, feed the RAW sensor wrench (robot on payload, moved to the ee point)
        to the torque law (``mpic.ArmController.step(..., wrench_ff=)``): eq. (1) then holds exactly for the arm up to
        the sensor, whatever the payload's weight, inertia or contacts.
        """
        j = self.model.frames[self.fid].parentJoint if joint is None else int(joint)
        if not 0 < j < self.model.njoints:
            raise ValueError(f"joint={joint!r}: no such joint")
        if not inertia.mass < self.model.inertias[j].mass:
            raise ValueError(f"inertia: payload mass {inertia.mass} >= body mass "
                             f"{self.model.inertias[j].mass}")
        self.model.inertias[j] = self.model.inertias[j] - inertia
        self.payload_removed = True
        # the tool as the arm controller declares it: mass and centre of mass in the ee frame
        ee = self.model.frames[self.fid]
        com_ee = ee.placement.actInv(inertia.lever) if ee.parentJoint == j else np.zeros(3)
        self.tool = (float(inertia.mass), np.asarray(com_ee, float).copy())

    # ------------------------------------------------------------------ per step
    def _check_q(self, q, name="q"):
        q = np.asarray(q, float)
        if q.shape != (self.n,):
            raise ValueError(f"{name}: expected shape ({self.n},), got {q.shape}")
        return q

    def configuration(self, q) -> np.ndarray:
        """Pinocchio's configuration (nq,) of the joint angles q (n,): (cos q, sin q) for a
        continuous joint, q itself otherwise (the same array when there is none)."""
        if not self._mapped:
            return q
        c = self._qconf
        c[self._iq] = q[self._iv]
        c[self._cq] = np.cos(q[self._cv])
        c[[i + 1 for i in self._cq]] = np.sin(q[self._cv])
        return c

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Compute every term for one control step (one pass of each algorithm).

        q [rad], dq [rad/s] are the MEASURED joint positions/velocities.
        Fills M (with armature), Minv, nle = C(q,dq) dq + G(q), J, Jdot_qdot, x, R, twist.
        """
        q = self._check_q(q)
        dq = self._check_q(dq, "dq")
        m, d = self.model, self.data
        self.q[:] = q
        self.dq[:] = dq
        pin.computeAllTerms(m, d, self.configuration(q), dq)            # M (crba, + armature), nle, joint Jacobians
        pin.computeMinverse(m, d, self.configuration(q))                # M^-1 (full symmetric matrix)
        pin.forwardKinematics(m, d, self.configuration(q), dq, self._zero)   # a = 0  ->  drift J'q'  (eq. 3)
        X = pin.updateFramePlacement(m, d, self.fid)
        self.J[:] = pin.getFrameJacobian(m, d, self.fid, LWA)
        self.Jdot_qdot[:] = pin.getFrameClassicalAcceleration(m, d, self.fid, LWA).vector
        self.M[:] = d.M
        self.Minv[:] = d.Minv
        self.nle[:] = d.nle
        self.x[:] = X.translation
        self.R[:] = X.rotation
        self.twist[:] = self.J @ dq

    def kinematics(self, q: np.ndarray) -> None:
        """Forward kinematics only: fills x and R (the ee pose) for the measured q [rad]
        (what a sensor model needs to express a wrench in the world axes)."""
        pin.forwardKinematics(self.model, self.data, self.configuration(np.asarray(q, float)))
        X = pin.updateFramePlacement(self.model, self.data, self.fid)
        self.x[:] = X.translation
        self.R[:] = X.rotation

    def arm_model(self):
        """This model as the C++ arm controller's :class:`mpic.ArmModel` (same kinematic tree,
        inertias, armature, damping, torque limits, ee frame; the removed tool declared)."""
        from mpic import _core
        m = self.model.copy()
        m.effortLimit = np.asarray(self.tau_max, float).copy()
        m.damping = np.asarray(self.damping, float).copy()
        arm = _core.ArmModel.from_serialized(m.saveToString(), self.ee_frame)
        arm.torque_limits = self.tau_max
        if self.velocity_limits is not None:
            arm.velocity_limits = self.velocity_limits
        if self.payload_removed:
            arm.set_tool(*self.tool)
        return arm

    # task-space state from the last update()
    def task_pose(self, R_ref: np.ndarray | None = None) -> np.ndarray:
        """p (6,) = [ee position in the task frame [m]; log(R R_ref^T) [rad]]."""
        R_ref = self.R_ref if R_ref is None else R_ref
        p = np.empty(6)
        p[:3] = self.x - self.task_origin
        p[3:] = pin.log3(self.R @ R_ref.T)
        return p

    def task_velocity(self) -> np.ndarray:
        """p_dot (6,) = J q_dot = [linear [m/s]; angular [rad/s]] in task axes."""
        return self.twist.copy()

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) (n, n) including armature [kg m^2]."""
        M = pin.crba(self.model, self.data, self.configuration(self._check_q(q))).copy()
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q, dq) -> np.ndarray:
        """C(q, dq) dq + G(q) [Nm]."""
        return pin.nonLinearEffects(self.model, self.data, self.configuration(self._check_q(q)), self._check_q(dq, "dq")).copy()

    def gravity(self, q) -> np.ndarray:
        """G(q) [Nm]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.configuration(self._check_q(q))).copy()

    def coriolis(self, q, dq) -> np.ndarray:
        """C(q, dq) dq [Nm]."""
        return self.nonlinear_effects(q, dq) - self.gravity(q)

    def jacobian(self, q) -> np.ndarray:
        """6 x n world-aligned Jacobian of the ee frame [linear; angular]."""
        return pin.computeFrameJacobian(self.model, self.data, self.configuration(self._check_q(q)), self.fid, LWA).copy()

    def jdot_qdot(self, q, dq) -> np.ndarray:
        """Classical acceleration drift J'(q, dq) dq of the ee frame (6,), world axes."""
        pin.forwardKinematics(self.model, self.data, self.configuration(self._check_q(q)), self._check_q(dq, "dq"), self._zero)
        return pin.getFrameClassicalAcceleration(self.model, self.data, self.fid, LWA).vector.copy()

    def frame_pose(self, q, frame: str | None = None):
        """(position [m], rotation) of a frame (default: ee) in the world."""
        fid = self.fid if frame is None else frame_id(self.model, frame, "frame")
        if frame is not None and not self.model.existFrame(frame):
            raise ValueError(f"frame={frame!r}: no such frame")
        pin.framesForwardKinematics(self.model, self.data, self.configuration(self._check_q(q)))
        X = self.data.oMf[fid]
        return X.translation.copy(), X.rotation.copy()
