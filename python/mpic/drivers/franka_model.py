"""The FR3's model and libfranka's conventions, no robot I/O: the torque limits and rate, the
controller's arm model of the FR3 (franky-sim's URDF with the F_T_EE tool), the dynamics terms
libfranka reports, the gravity, franky-sim's detection and the default limits
(:mod:`mpic.drivers.franka` runs the robot with them)."""
from __future__ import annotations

import importlib
import importlib.util
import os
from pathlib import Path

import numpy as np

from mpic import _core

__all__ = ["FR3_TORQUE_LIMITS", "MAX_TORQUE_RATE", "DELTA_T", "DEFAULT_CUTOFF", "MAX_CUTOFF", "FR3_ARM_JOINTS",
           "fr3_urdf_path", "fr3_arm_model", "sim_plant_parameters", "LibfrankaDynamics", "gravity", "detect_franky_sim",
           "default_limits"]


#: FR3 joint torque limits [Nm] (data sheet; the values franky-sim clips to)
FR3_TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: libfranka's kMaxTorqueRate [Nm/s] (1000 minus its kLimitEps = 1e-3)
MAX_TORQUE_RATE = 1000.0 - 1e-3
#: libfranka's kDeltaT [s], the period its rate limiter and filter assume
DELTA_T = 1e-3
#: libfranka's kDefaultCutoffFrequency and kMaxCutoffFrequency [Hz] (max = filter off)
DEFAULT_CUTOFF = 100.0
MAX_CUTOFF = 1000.0
GRAVITY = (0.0, 0.0, -9.81)
M_TASK = 6


# ------------------------------------------------------------------------ helpers
def fr3_urdf_path() -> Path:
    """``franky_sim/assets/fr3.urdf`` of the installed franky_sim package (located without
    importing it).  Raises RuntimeError when the package or the file is missing."""
    spec = importlib.util.find_spec("franky_sim")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the FR3 model file is taken from the franky_sim package, which is "
                           "not installed (pip install franky-sim), or pass urdf=PATH")
    for loc in spec.submodule_search_locations:
        p = Path(loc) / "assets" / "fr3.urdf"
        if p.is_file():
            return p
    raise RuntimeError(f"franky_sim is installed but has no assets/fr3.urdf "
                       f"(searched {list(spec.submodule_search_locations)})")


def sim_plant_parameters(xml: str | os.PathLike | None = None) -> dict:
    """Joint armature [kg m^2], viscous damping [Nms/rad] and Coulomb friction
    (MuJoCo ``frictionloss``) [Nm] of franky-sim's MuJoCo plant, read from the installed
    ``franky_sim/assets/fr3.xml`` (class ``fr3`` defaults, per-joint overrides)."""
    import xml.etree.ElementTree as ET
    path = Path(fr3_urdf_path().with_name("fr3.xml") if xml is None else xml)
    root = ET.parse(path).getroot()
    base = {"armature": 0.0, "damping": 0.0, "frictionloss": 0.0}
    for d in root.iter("default"):
        if d.get("class") == "fr3":
            j = d.find("joint")
            if j is not None:
                base.update({k: float(j.get(k, base[k])) for k in base})
    out = {k: np.zeros(7) for k in base}
    found = 0
    for j in root.iter("joint"):
        name = j.get("name", "")
        if name.startswith("fr3_joint") and name[9:].isdigit() and 1 <= int(name[9:]) <= 7:
            i = int(name[9:]) - 1
            for k in base:
                out[k][i] = float(j.get(k, base[k]))
            found += 1
    if found != 7:
        raise ValueError(f"{path}: found {found} of the 7 FR3 arm joints")
    return out


def _mat4(a) -> np.ndarray:
    """libfranka's column-major 16 values -> 4x4."""
    return np.asarray(a, float).reshape(4, 4, order="F")


#: the observer against libfranka's tau_ext_hat_filtered: every this many ticks ...
TAU_EXT_CHECK_EVERY = 10
#: ... a difference above the joint's mismatch threshold for this long [s] is a disagreement
TAU_EXT_DISAGREE_TIME = 0.5


def gravity(model, state) -> np.ndarray:
    """G(q) [Nm] from libfranka's model, with gravity passed explicitly: libfranka reads it
    from ``state.O_ddP_O``, which franky-sim sends as zeros (the state is modified)."""
    if not np.any(np.asarray(state.O_ddP_O, float)):
        state.O_ddP_O = list(GRAVITY)
    return np.asarray(model.gravity(state), float)


def detect_franky_sim(state) -> dict:
    """Which franky-sim quirks this (idle) state shows; ``"franky_sim"`` is True when all
    three do.  Keys: o_ddp_o_zero, wrench_zero, tau_ext_is_tau_j, franky_sim."""
    tau_j = np.asarray(state.tau_J, float)
    tau_ext = np.asarray(state.tau_ext_hat_filtered, float)
    out = {
        "o_ddp_o_zero": not np.any(np.asarray(state.O_ddP_O, float)),
        "wrench_zero": not np.any(np.asarray(state.O_F_ext_hat_K, float)),
        "tau_ext_is_tau_j": bool(np.array_equal(tau_ext, tau_j) and np.abs(tau_j).max() > 1.0),
    }
    out["franky_sim"] = all(out.values())
    return out


# ------------------------------------------------------------------------ dynamics
FR3_ARM_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))


def fr3_arm_model(F_T_EE: np.ndarray, urdf: str | os.PathLike | None = None, flange: str = "fr3_link8",
                  armature: np.ndarray | None = None):
    """The FR3 as the arm controller's :class:`mpic.ArmModel` (Pinocchio C++): the URDF
    (default :func:`fr3_urdf_path`) with every joint beyond the 7 arm joints (the fingers)
    locked, the end-effector frame ``mpic_ee`` = flange * F_T_EE (4x4), the FR3 torque
    limits and, optionally, joint armature [kg m^2]."""
    from mpic import _core
    path = Path(fr3_urdf_path() if urdf is None else urdf)
    if not path.is_file():
        raise ValueError(f"urdf={str(path)!r}: file not found")
    probe = _core.ArmModel(str(path), "universe", lock_off_chain=False)   # the file's joint names
    missing = [j for j in FR3_ARM_JOINTS if j not in probe.joint_names]
    if missing:
        raise ValueError(f"urdf={str(path)!r}: no joints {missing} (not an FR3 model)")
    lock = [j for j in probe.joint_names if j not in FR3_ARM_JOINTS]
    if flange not in probe.frame_names:
        raise ValueError(f"flange={flange!r}: no such frame in {path.name}")
    arm = _core.ArmModel(str(path), flange, lock)
    if arm.dof != 7:
        raise ValueError(f"urdf={str(path)!r}: {arm.dof} joints after locking, expected 7")
    T = np.asarray(F_T_EE, float).reshape(4, 4)
    arm.add_frame("mpic_ee", flange, T[:3, :3], T[:3, 3])
    arm.set_ee_frame("mpic_ee")
    arm.torque_limits = FR3_TORQUE_LIMITS
    if armature is not None:
        arm.armature = np.asarray(armature, float).reshape(7)
    return arm


class LibfrankaDynamics:
    """FR3 dynamics from libfranka's model (``Robot.load_model()``), as the terms the arm
    controller takes (``ArmController.step(..., dynamics=)``): M = mass(state) (+ armature),
    nle = coriolis(state) + G, G = gravity with O_ddP_O set, J = zero_jacobian(state) (EE
    frame, base axes), J'q' = (J_k - J_{k-1}) dq / period (zero on the first call), and the
    pose from O_T_EE."""

    def __init__(self, model, armature: np.ndarray | None = None):
        self.lib = model
        self.armature = None if armature is None else np.asarray(armature, float).reshape(7)
        self._J_last = None

    def terms(self, dq: np.ndarray, state, period: float = DELTA_T) -> dict:
        lib = self.lib
        M = np.asarray(lib.mass(state), float).reshape(7, 7, order="F").copy()
        if self.armature is not None:
            M[np.diag_indices(7)] += self.armature
        G = gravity(lib, state)
        J = np.asarray(lib.zero_jacobian(state), float).reshape(6, 7, order="F").copy()
        if self._J_last is not None and period > 0:
            Jdq = (J - self._J_last) @ dq / period
        else:
            Jdq = np.zeros(6)
        self._J_last = J
        T = _mat4(state.O_T_EE)
        return dict(M=M, Minv=np.linalg.inv(M), nle=np.asarray(lib.coriolis(state), float) + G,
                    gravity=G, J=J, Jdot_qdot=Jdq, position=T[:3, 3].copy(),
                    rotation=np.ascontiguousarray(T[:3, :3]))


# ------------------------------------------------------------------------ driver
def default_limits(vmax: float):
    core = _core
    lim = core.Limits(M_TASK)
    lim.velocity_min[:3] = -vmax
    lim.velocity_max[:3] = vmax
    return lim
