"""The model files of an arm (:mod:`mpic.sim.arm`): built-in names and paths, the MuJoCo spec of an
MJCF or URDF file (meshes found next to it), the URDF effort limits, and the joint constants."""
from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from mpic.assets import BUILTIN_ARMS

__all__ = ["resolve_model", "MIN_JOINTS", "HOME_MARGIN"]

_HINGE, _SLIDE = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
#: joints an arm needs on its chain: the task space is 6-D (position and orientation)
MIN_JOINTS = 6
#: distance [rad or m] the default home posture keeps from each joint limit (or a tenth of the range)
HOME_MARGIN = 0.3
_QPOS_SIZE = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4, _HINGE: 1, _SLIDE: 1}


def _carries_something(b) -> bool:
    """A spec body whose subtree has mass or geometry (a tool part, not a bare frame)."""
    return b.mass > 0 or len(b.geoms) > 0 or any(_carries_something(c) for c in b.bodies)


def resolve_model(model: str | os.PathLike, base_dir: str | os.PathLike | None = None):
    """(path, default ee frame, default ee offset, built-in name or None) of a built-in
    name or a model file path (relative paths against ``base_dir``)."""
    if isinstance(model, str) and model in BUILTIN_ARMS:
        loc, ee, off = BUILTIN_ARMS[model]
        return Path(loc()), ee, off, model
    p = Path(model).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    if not p.is_file():
        raise ValueError(f"model={str(model)!r}: no such file (built-in names: "
                         f"{', '.join(BUILTIN_ARMS)})")
    if p.suffix.lower() not in (".xml", ".mjcf", ".urdf"):
        raise ValueError(f"model={str(model)!r}: expected an MJCF (.xml) or URDF (.urdf) file")
    return p.resolve(), None, (0.0, 0.0, 0.0), None


def _quat_mat(q) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


def _mesh_dir(spec: mujoco.MjSpec, path: Path) -> None:
    """Point ``spec.meshdir`` at a directory holding every mesh file (absolute path)."""
    files = [m.file for m in spec.meshes if m.file]
    if not files:
        return
    base = path.parent
    md = spec.meshdir or ""
    cands = [base / md, base / "meshes", base / "assets", base / md / "meshes", base]
    for c in cands:
        if all((c / f).is_file() or (c / Path(f).name).is_file() for f in files):
            spec.meshdir = str(c.resolve())
            return
    missing = [f for f in files if not (base / md / f).is_file()][:3]
    raise ValueError(f"{path.name}: mesh files not found (e.g. {missing}) in {base / md}, "
                     f"{base / 'meshes'} or {base / 'assets'}")


def _urdf_efforts(path: Path) -> dict:
    out = {}
    for j in ET.parse(path).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("effort") is not None:
            try:
                out[j.get("name")] = float(lim.get("effort"))
            except ValueError:
                pass
    return out


def _load_spec(path: Path) -> mujoco.MjSpec:
    """The MjSpec of an MJCF file, or of a URDF prepared by :func:`mpic.model.urdf.prepare_urdf`
    (absolute, uniquely named mesh paths)."""
    if path.suffix.lower() == ".urdf":
        text = path.read_text()
        # keep fixed links as bodies (tool body for the F/T sensor), drop visuals, keep the mesh
        # paths whole, and take the inertias from the URDF's <inertial> elements only, as
        # Pinocchio does (MuJoCo's default would give a link without <inertial> the mass of its
        # collision geometry at 1000 kg/m^3, which the controller model does not have)
        ext = ('<mujoco><compiler fusestatic="false" discardvisual="true" strippath="false" '
               'inertiafromgeom="false"/></mujoco>')
        text, k = re.subn(r"(<robot\b[^>]*>)", r"\1" + ext, text, count=1)
        if not k:
            raise ValueError(f"{path.name}: no <robot> element")
        try:
            spec = mujoco.MjSpec.from_string(text)
        except ValueError as e:
            raise ValueError(f"{path.name}: MuJoCo cannot read it: {e}") from None
        return spec
    spec = mujoco.MjSpec.from_file(str(path))
    _mesh_dir(spec, path)
    return spec
