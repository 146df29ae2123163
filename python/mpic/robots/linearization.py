"""Task-space linearization of eqs. (1)-(4) on given dynamics terms.

:meth:`mpic.robot.model.RobotModel.joint_torque` (used by the simulation loop) computes
the same law on its own Pinocchio model.  A real robot driver gets the terms from
elsewhere (libfranka's model, or a Pinocchio model of another arm), so this module
takes M, the velocity-dependent torque h, J and J'q' as arrays:

    nu    = J^+ (u - J'q')                                  (4), damped J^+
    tau   = M nu + h + J^T f_ext + N^T tau_posture           (2)
    N^T t = t - J^T (J M^-1 J^T)^-1 J M^-1 t                 dynamically consistent

h is C(q, q') q' + G(q) for a plain torque interface, or C(q, q') q' alone for a
robot that adds its own gravity compensation (Franka).  The damping of the
pseudo-inverse is the one of RobotModel: lambda = lambda_max (1 - w / w_0) when the
manipulability w = sqrt(det(J J^T)) falls below w_0.  With the same inputs the result
equals ``RobotModel.joint_torque(..., clip=False)`` with friction compensation off
(tested in tests/python/test_franka.py).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

__all__ = ["damped_pinv_solve", "task_space_torque", "nullspace_torque"]


def damped_pinv_solve(J: np.ndarray, rhs: np.ndarray, pinv_damping: float = 0.05,
                      pinv_threshold: float = 1e-3):
    """(J^+ rhs, w): J^+ = J^T (J J^T + lambda^2 I)^-1 with RobotModel's damping rule;
    w = sqrt(det(J J^T)) (0 when J J^T is not positive definite)."""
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


def nullspace_torque(J: np.ndarray, Minv: np.ndarray, tau0: np.ndarray) -> np.ndarray:
    """N^T tau0 (no task acceleration); tau0 itself is dropped when J M^-1 J^T is singular."""
    JMinv = J @ Minv
    L, info = lapack.dpotrf(JMinv @ J.T)
    if info != 0:
        return np.zeros_like(tau0)
    z, _ = lapack.dpotrs(L, JMinv @ tau0)
    return tau0 - J.T @ z


def task_space_torque(M: np.ndarray, h: np.ndarray, J: np.ndarray, Jdot_qdot: np.ndarray,
                      u: np.ndarray, f_ext: np.ndarray | None = None,
                      tau_posture: np.ndarray | None = None, Minv: np.ndarray | None = None,
                      pinv_damping: float = 0.05, pinv_threshold: float = 1e-3):
    """Joint torque realising the task acceleration u; returns (tau, nu, manipulability).

    M (n, n) [kg m^2], h (n,) [Nm], J (6, n) world-aligned [linear; angular],
    Jdot_qdot (6,), u (6,) [m/s^2; rad/s^2], f_ext (6,) wrench the end effector exerts on
    the environment [N; Nm] (None = 0), tau_posture (n,) [Nm] projected into the
    nullspace (None = none; needs Minv, computed from M when not given).
    """
    nu, w = damped_pinv_solve(J, np.asarray(u, float) - Jdot_qdot, pinv_damping, pinv_threshold)
    tau = M @ nu + h
    if f_ext is not None:
        tau = tau + J.T @ f_ext
    if tau_posture is not None:
        if Minv is None:
            Minv = np.linalg.inv(M)
        tau = tau + nullspace_torque(J, Minv, tau_posture)
    return tau, nu, w
