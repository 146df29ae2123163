"""The Python control step as it ran before the arm controller moved to C++: the oracle that
``mpic.ArmController.step`` is checked against (tests only, never the run-time path).

``joint_torque(robot, ...)`` is the former ``RobotModel.joint_torque`` (eqs. 2-4, damped
pseudo-inverse, friction compensation, dynamically consistent nullspace, clipping),
``posture_torque`` the former ``RobotModel.posture_torque``, ``task_space_torque`` the former
``mpic.drivers.linearization`` law on given terms; ``PythonStep`` chains them with the IC / MPIC
update as the simulation loop did.  Call ``robot.update(q, dq)`` first.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack


def joint_torque(self, u, f_ext=None, tau_posture=None, clip=True):
    """Joint torques [Nm] realising the task acceleration u (eqs. 2-4).

    tau = M nu + C + G + J^T f_ext + N^T tau_posture (+ friction compensation),
    nu = J^+ (u - J'q')  with a damped pseudo-inverse near singularities,
    N = I - J^+_M J, J^+_M = M^-1 J^T (J M^-1 J^T)^-1 (dynamically consistent), so
    the posture torque produces no task acceleration.

    u: (6,) task acceleration [m/s^2; rad/s^2]; f_ext: (6,) wrench the ee exerts on
    the environment [N; Nm] (None = 0); tau_posture: (n,) joint torque [Nm] for the
    redundancy (None = 0); clip: saturate at the torque limits.
    """
    u = np.asarray(u, float)
    if u.shape != (6,):
        raise ValueError(f"u: expected shape (6,), got {u.shape}")
    J = self.J
    # damped pseudo-inverse J^+ = J^T (J J^T + lambda^2 I)^-1  (eq. 4)
    A = J @ J.T
    c, info = lapack.dpotrf(A)
    w = np.prod(np.diag(c)) if info == 0 else 0.0     # manipulability sqrt(det(J J^T))
    self.manipulability = w
    if w < self.pinv_threshold:
        lam2 = (self.pinv_damping * (1.0 - w / self.pinv_threshold)) ** 2
        c, info = lapack.dpotrf(A + lam2 * np.eye(6))
    y, info = lapack.dpotrs(c, u - self.Jdot_qdot)
    nu = J.T @ y                                          # nu = J^+ (u - J'q')
    tau = self.M @ nu + self.nle                          # eq. (2)
    if f_ext is not None:
        tau += J.T @ f_ext                                # + J^T f_ext  (eq. 1)
    if self.friction_compensation:
        tau += self.damping * (self.dq + self.velocity_lead * self._nu_prev)
    self._nu_prev = nu
    if tau_posture is not None:
        # N^T tau0 = tau0 - J^T (J M^-1 J^T)^-1 J M^-1 tau0
        JMinv = J @ self.Minv
        L, info = lapack.dpotrf(JMinv @ J.T)
        if info == 0:
            z, info = lapack.dpotrs(L, JMinv @ tau_posture)
            tau += tau_posture - J.T @ z
    self.tau_unclipped = tau
    if clip:
        out = np.minimum(np.maximum(tau, -self.tau_max), self.tau_max)
        self.saturated = bool(np.any(out != tau))
        return out
    self.saturated = False
    return tau


def posture_torque(self, q0, stiffness=20.0, damping=5.0):
    """Joint-space posture torque tau0 = K (q0 - q) - D dq [Nm] (project it with
    :func:`joint_torque`)."""
    return stiffness * (q0 - self.q) - damping * self.dq


def damped_pinv_solve(J, rhs, pinv_damping=0.05, pinv_threshold=1e-3):
    """(J^+ rhs, w): J^+ = J^T (J J^T + lambda^2 I)^-1, w = sqrt(det(J J^T))."""
    A = J @ J.T
    c, info = lapack.dpotrf(A)
    w = float(np.prod(np.diag(c))) if info == 0 else 0.0
    if w < pinv_threshold:
        lam2 = (pinv_damping * (1.0 - w / pinv_threshold)) ** 2
        c, info = lapack.dpotrf(A + lam2 * np.eye(len(A)))
        if info != 0:
            return np.full(J.shape[1], np.nan), w
    y, _ = lapack.dpotrs(c, rhs)
    return J.T @ y, w


def task_space_torque(M, h, J, Jdot_qdot, u, f_ext=None, tau_posture=None, Minv=None,
                      pinv_damping=0.05, pinv_threshold=1e-3):
    """tau = M nu + h + J^T f_ext + N^T tau_posture, nu = J^+ (u - J'q'); (tau, nu, w)."""
    nu, w = damped_pinv_solve(J, np.asarray(u, float) - Jdot_qdot, pinv_damping, pinv_threshold)
    tau = M @ nu + h
    if f_ext is not None:
        tau = tau + J.T @ f_ext
    if tau_posture is not None:
        if Minv is None:
            Minv = np.linalg.inv(M)
        JMinv = J @ Minv
        L, info = lapack.dpotrf(JMinv @ J.T)
        if info == 0:
            z, _ = lapack.dpotrs(L, JMinv @ tau_posture)
            tau = tau + tau_posture - J.T @ z
    return tau, nu, w


class PythonStep:
    """The loop's former step 2-3 on a RobotModel: x0 = [v, p, f], IC / MPIC update, posture,
    torque law.  ``controller``: an ``mpic.ImpedanceController`` or ``mpic.MPIC`` (core
    binding); posture (q0, kp, kd) or None."""

    def __init__(self, robot, controller, posture=None):
        self.robot, self.ctrl, self.posture = robot, controller, posture
        self.mpc = hasattr(controller, "horizon")
        self.u_prev = np.zeros(6)
        robot._nu_prev = np.zeros(robot.n)

    def step(self, q, dq, f, P, V, A, f_ff=None):
        r = self.robot
        r.update(q, dq)
        p, v = r.task_pose(), r.task_velocity()
        x0 = np.r_[v, p, f]
        P, V, A = (np.atleast_2d(np.asarray(X, float)) for X in (P, V, A))
        xr = np.zeros((len(P), 18))
        xr[:, 0:6], xr[:, 6:12] = V, P
        if self.mpc:
            u = np.asarray(self.ctrl.update(x0, self.u_prev, xr, A).u, float)
        else:
            u = np.asarray(self.ctrl.update(x0, xr[0], A[0]), float)
        tau0 = None
        if self.posture is not None:
            q0, kp, kd = self.posture
            tau0 = posture_torque(r, q0, kp, kd)
        tau = joint_torque(r, u, f if f_ff is None else f_ff, tau0)
        self.u_prev = u
        return tau, u, p, v


# libfranka's output stage (the former mpic.drivers.franka.limit_rate / lowpass)
def limit_rate(tau: np.ndarray, tau_last: np.ndarray, max_rate: float = 1000.0 - 1e-3,
               dt: float = 1e-3) -> np.ndarray:
    """libfranka's limitRate for torques: the change per period is at most max_rate * dt."""
    step = max_rate * dt
    return tau_last + np.clip(tau - tau_last, -step, step)


def lowpass(tau: np.ndarray, tau_last: np.ndarray, cutoff: float = 100.0,
            dt: float = 1e-3) -> np.ndarray:
    """libfranka's first-order lowpassFilter; cutoff >= 1 kHz = no filtering."""
    if cutoff >= 1000.0:
        return tau
    gain = dt / (dt + 1.0 / (2.0 * math.pi * cutoff))
    return gain * tau + (1.0 - gain) * tau_last
