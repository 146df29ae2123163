"""A well-conditioned default home posture for an arm whose file has none (a URDF has no
keyframes).

The zero pose of many arms is a singular, stretched posture, or puts a joint at its limit
(the FR3's elbow and wrist). Started there, a task-space controller runs into the limit or
into the singularity within centimetres: on the FR3 URDF the circle task then tracks to
10-44 mm instead of 0.2 mm. :func:`well_conditioned_home` starts from three postures (the zero
pose clipped into the joint ranges, the middle of the ranges, and half-way between them),
climbs from each by gradient ascent with a backtracking line search, and keeps the best, of
the objective

    f(q) = log det(J_s(q) J_s(q)^T) + w * sum_i log((q_i - lo_i)(hi_i - q_i) / r_i^2)

J_s = [J_pos; L J_rot] (the 6 x n end-effector Jacobian, rotation rows scaled by the length
L so that both parts are in metres), lo/hi the joint ranges with a margin, r_i their widths:
the Yoshikawa manipulability of the end effector with a barrier that keeps the joints away
from their limits. The result is deterministic (finite differences, fixed steps).
"""
from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["well_conditioned_home", "manipulability"]

#: length [m] that puts the rotation rows of the Jacobian in metres
ROTATION_LENGTH = 0.3
#: weight of the joint-limit barrier
LIMIT_WEIGHT = 0.1


def _jac(m, d, site_id, q, qadr, dadr):
    d.qpos[qadr] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, site_id)
    return np.vstack([jp[:, dadr], ROTATION_LENGTH * jr[:, dadr]])


def manipulability(m: mujoco.MjModel, site: str, q, joints) -> float:
    """log det(J_s J_s^T) of the ee site at joint angles q (joints: names in order)."""
    d = mujoco.MjData(m)
    qadr = [m.jnt_qposadr[m.joint(j).id] for j in joints]
    dadr = [m.jnt_dofadr[m.joint(j).id] for j in joints]
    J = _jac(m, d, m.site(site).id, np.asarray(q, float), qadr, dadr)
    s = np.linalg.svd(J, compute_uv=False)
    return float(2.0 * np.sum(np.log(np.maximum(s, 1e-12))))


def well_conditioned_home(m: mujoco.MjModel, site: str, joints, q0, lo, hi,
                          iterations: int = 150) -> np.ndarray:
    """The home posture (n,) [rad] described in the module docstring, from q0 within
    [lo, hi] (the ranges with their margins; +-inf = unlimited)."""
    q = np.asarray(q0, float).copy()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    lim = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    width = np.where(lim, hi - lo, 1.0)
    d = mujoco.MjData(m)
    sid = m.site(site).id
    qadr = [m.jnt_qposadr[m.joint(j).id] for j in joints]
    dadr = [m.jnt_dofadr[m.joint(j).id] for j in joints]
    if len(joints) < 6:
        return q

    def f(x):
        J = _jac(m, d, sid, x, qadr, dadr)
        s = np.linalg.svd(J, compute_uv=False)
        v = 2.0 * np.sum(np.log(np.maximum(s, 1e-12)))
        if lim.any():
            a, b = x[lim] - lo[lim], hi[lim] - x[lim]
            if np.any(a <= 0) or np.any(b <= 0):
                return -np.inf
            v += LIMIT_WEIGHT * np.sum(np.log(a * b / width[lim] ** 2))
        return v

    mid = np.zeros_like(q)
    mid[lim] = 0.5 * (lo[lim] + hi[lim])
    best, fbest = q, -np.inf
    for start in (q, mid, 0.5 * (q + mid)):
        # strictly inside the ranges
        s = np.where(lim, np.clip(start, lo + 1e-3 * width, hi - 1e-3 * width), start)
        s, fs = _ascend(f, s, iterations)
        if fs > fbest + 1e-9:
            best, fbest = s, fs
    return best


def _ascend(f, q, iterations):
    fq, step, h = f(q), 0.2, 1e-6
    for _ in range(iterations):
        g = np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(len(q))])
        if not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-6:
            break
        dirn = g / np.linalg.norm(g)
        while step > 1e-4:
            cand = q + step * dirn
            fc = f(cand)
            if fc > fq:
                q, fq = cand, fc
                step = min(step * 1.5, 0.3)
                break
            step *= 0.5
        else:
            break
    return q, fq
