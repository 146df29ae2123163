"""The tool on the F/T sensor, from the compiled MuJoCo model at qpos0: its spatial inertia (for the
controller's model) and the mass and centre of mass its calibration data give (for the sensor
model).  An unknown payload (``PAYLOAD_BODY``, a payload error of the scene) is left out of both."""
from __future__ import annotations

import mujoco
import numpy as np

from mpic.assets import FT_BODY, PAYLOAD_BODY

__all__ = ["payload_inertia", "subtree_mass_com_in_site"]


def payload_inertia(m: mujoco.MjModel, body_name: str = FT_BODY, frame_body: str | None = None):
    """Spatial inertia (pinocchio.Inertia) of a body and its rigid subtree (no joints in
    it; e.g. a hand with welded fingers), expressed in the frame of ``frame_body``
    (default: the body's parent), from the compiled MuJoCo model at qpos0.

    Sum over the subtree's bodies i of X_{f,i} I_i, with I_i the body inertia about its
    centre of mass (principal axes body_iquat) and X_{f,i} its pose in the frame f.
    An unknown payload (``PAYLOAD_BODY``, a payload error of the scene) is left out."""
    import pinocchio as pin
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body_name)
    if b < 0:
        raise ValueError(f"body_name={body_name!r}: no such body")
    sub = _calibrated_subtree(m, b)
    if any(m.body_jntnum[i] for i in sub):
        raise ValueError(f"body_name={body_name!r}: its subtree has joints (not rigid)")
    f = m.body_parentid[b] if frame_body is None else mujoco.mj_name2id(
        m, mujoco.mjtObj.mjOBJ_BODY, frame_body)
    if f < 0:
        raise ValueError(f"frame_body={frame_body!r}: no such body")
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)

    def rot(quat):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        return R.reshape(3, 3)
    Rf, pf = d.xmat[f].reshape(3, 3), d.xpos[f]
    total = pin.Inertia.Zero()
    for i in sub:
        Ri = rot(m.body_iquat[i])
        I_body = pin.Inertia(float(m.body_mass[i]), m.body_ipos[i].copy(),
                             Ri @ np.diag(m.body_inertia[i]) @ Ri.T)
        Rb, pb = d.xmat[i].reshape(3, 3), d.xpos[i]
        total += pin.SE3(Rf.T @ Rb, Rf.T @ (pb - pf)).act(I_body)
    return total


def _in_subtree(m: mujoco.MjModel, i: int, root: int) -> bool:
    while i > 0:
        if i == root:
            return True
        i = m.body_parentid[i]
    return root == 0


def _calibrated_subtree(m: mujoco.MjModel, root: int) -> list:
    """The bodies of root's subtree that the tool's calibration data include: all but an
    unknown payload (PAYLOAD_BODY, mpic.sim.scene) and what hangs on it."""
    pl = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY)
    return [i for i in range(m.nbody)
            if _in_subtree(m, i, root) and not (pl >= 0 and _in_subtree(m, i, pl))]


def subtree_mass_com_in_site(m: mujoco.MjModel, body: int, site: int):
    """Mass [kg] and centre of mass [m] of a body's subtree, in a site's frame (at qpos0),
    without an unknown payload (the tool's calibration data)."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    sub = _calibrated_subtree(m, body)
    mass = float(sum(m.body_mass[i] for i in sub))
    R = d.site_xmat[site].reshape(3, 3)
    if mass <= 0:
        return 0.0, np.zeros(3)
    com_w = sum(m.body_mass[i] * d.xipos[i] for i in sub) / mass
    return mass, R.T @ (com_w - d.site_xpos[site])
