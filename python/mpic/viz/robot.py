"""The robot and its scene as a viewer sees them: a frame tree (one frame per MuJoCo body, each
posed in its parent) and the shapes attached to the frames, taken from a compiled ``MjModel``.

:class:`FrameTree` turns a row of joint positions (the log's ``q1..qn``) into the transform of
every body in its parent body (MuJoCo's forward kinematics, ``mj_kinematics``), plus two frames
the log's values are expressed in: ``task`` (the task frame, a child of ``world`` at the model's
task origin; the log's p, p_r, v, f are in its axes) and ``tool`` (the end-effector site, a child
of its body).  Quaternions are (x, y, z, w), as Foxglove and Rerun expect them.

:func:`shapes` lists the model's geoms per body (box, sphere, capsule, cylinder, ellipsoid,
plane, mesh) with their pose in the body frame and their colour, for a viewer to draw.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

__all__ = ["FrameTree", "Shape", "shapes", "bounds_from_limits", "quat_xyzw"]


def quat_xyzw(q_wxyz) -> np.ndarray:
    """MuJoCo's (w, x, y, z) as (x, y, z, w)."""
    q = np.asarray(q_wxyz, float)
    return np.array([q[1], q[2], q[3], q[0]])


def _body_name(m: mujoco.MjModel, i: int) -> str:
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i)
    return name if name else f"body{i}"


class FrameTree:
    """Frames of a MuJoCo model for a viewer.

    model: the compiled scene (robot, table, obstacle); qpos_adr: the qpos address of each logged
    joint (q1..qn in the log); ee_site: the end-effector site (frame ``tool``); task_origin: the
    task frame's origin in the world [m] (its axes are the world's, as in mpic.sim.scene).

    Attributes: ``names`` (frame of each body, ``world`` first), ``parents`` (parent frame of
    each body, None for the world), ``moving`` (bodies whose pose depends on a logged joint).
    """

    def __init__(self, model: mujoco.MjModel, qpos_adr, ee_site: str | None = None,
                 task_origin=(0.0, 0.0, 0.0)):
        self.model = model
        self.data = mujoco.MjData(model)
        self.qpos_adr = np.asarray(qpos_adr, int)
        if self.qpos_adr.ndim != 1 or np.any(self.qpos_adr < 0) or np.any(self.qpos_adr >= model.nq):
            raise ValueError(f"qpos_adr={qpos_adr!r}: expected qpos addresses in [0, {model.nq})")
        m = model
        self.names = [_body_name(m, i) if i else "world" for i in range(m.nbody)]
        if len(set(self.names)) != len(self.names):
            raise ValueError("model: two bodies share a name; the frame tree needs unique names")
        self.parents = [None] + [self.names[int(m.body_parentid[i])] for i in range(1, m.nbody)]
        # a body moves with the log when a logged joint is on its path to the world
        logged = set()
        for j in range(m.njnt):
            if int(m.jnt_qposadr[j]) in set(self.qpos_adr.tolist()):
                logged.add(int(m.jnt_bodyid[j]))
        moving = np.zeros(m.nbody, bool)
        for i in range(1, m.nbody):
            moving[i] = i in logged or moving[int(m.body_parentid[i])]
        self.moving = moving
        self.task_origin = np.asarray(task_origin, float).reshape(3)
        self.ee_site = ee_site
        self._site = -1
        if ee_site is not None:
            self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, ee_site)
            if self._site < 0:
                raise ValueError(f"ee_site={ee_site!r}: no such site in the model")
        mujoco.mj_kinematics(m, self.data)

    # ------------------------------------------------------------------ poses
    def set_q(self, q) -> None:
        """Forward kinematics at the joint positions q (the log's q1..qn) [rad]."""
        q = np.asarray(q, float)
        if q.shape != self.qpos_adr.shape:
            raise ValueError(f"q: expected {len(self.qpos_adr)} joint positions, got shape {q.shape}")
        if np.all(np.isfinite(q)):          # a NaN sample keeps the last pose
            self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def relative(self, i: int):
        """(translation (3,), quaternion xyzw (4,)) of body i in its parent (after set_q)."""
        d, m = self.data, self.model
        p = int(m.body_parentid[i])
        Rp = d.xmat[p].reshape(3, 3)
        t = Rp.T @ (d.xpos[i] - d.xpos[p])
        qc = np.empty(4)
        neg = np.empty(4)
        mujoco.mju_negQuat(neg, d.xquat[p])
        mujoco.mju_mulQuat(qc, neg, d.xquat[i])
        return t, quat_xyzw(qc)

    def transforms(self, which: str = "all"):
        """[(parent, child, translation, quaternion xyzw)] of the bodies (``which``: "all",
        "moving" or "fixed" ones), with ``task`` in ``world`` (a fixed frame) and ``tool`` in the
        ee site's body (fixed in it)."""
        if which not in ("all", "moving", "fixed"):
            raise ValueError(f"which={which!r}: expected 'all', 'moving' or 'fixed'")
        out = []
        for i in range(1, self.model.nbody):
            if (which == "moving" and not self.moving[i]) or (which == "fixed" and self.moving[i]):
                continue
            t, q = self.relative(i)
            out.append((self.parents[i], self.names[i], t, q))
        if which != "moving":
            out.append(("world", "task", self.task_origin.copy(), np.array([0.0, 0.0, 0.0, 1.0])))
            if self._site >= 0:
                m = self.model
                out.append((self.names[self.site_body], "tool",
                            np.array(m.site_pos[self._site], float), quat_xyzw(m.site_quat[self._site])))
        return out

    @property
    def site_body(self) -> int:
        return int(self.model.site_bodyid[self._site]) if self._site >= 0 else 0

    def tool_position(self) -> np.ndarray:
        """World position of the ee site (after set_q)."""
        return np.array(self.data.site_xpos[self._site], float)


@dataclass
class Shape:
    """One geom: ``kind`` (box, sphere, cylinder, capsule, ellipsoid, plane, mesh), the body
    frame it is attached to, its pose in that frame (position, quaternion xyzw), ``size``
    (full extents [m]: box x y z; sphere/ellipsoid diameters; cylinder diameter, diameter,
    length; capsule the same of its cylinder part, a half sphere closing each end), rgba, and for a mesh its vertices (V, 3) and
    triangles (F, 3) in the geom frame."""
    kind: str
    frame: str
    position: np.ndarray
    quaternion: np.ndarray
    size: np.ndarray
    rgba: np.ndarray
    group: int = 0
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)


_KINDS = {mujoco.mjtGeom.mjGEOM_BOX: "box", mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
          mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder", mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
          mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid", mujoco.mjtGeom.mjGEOM_PLANE: "plane",
          mujoco.mjtGeom.mjGEOM_MESH: "mesh"}


def _rgba(m: mujoco.MjModel, g: int) -> np.ndarray:
    mat = int(m.geom_matid[g])
    c = np.array(m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g], float)
    return c


def shapes(model: mujoco.MjModel, names=None, max_triangles: int = 200_000) -> list:
    """The model's visible geoms (alpha > 0) as :class:`Shape` s, attached to their bodies' frames
    (``names``: the frame name of each body, default :class:`FrameTree`'s).  Where a geom has
    both a visual and a collision version (group 2 and 3 in the Menagerie convention), both are
    listed; a viewer may pick by ``group``.  Meshes past ``max_triangles`` in total are left out."""
    m = model
    if names is None:
        names = [_body_name(m, i) if i else "world" for i in range(m.nbody)]
    out, tri = [], 0
    for g in range(m.ngeom):
        kind = _KINDS.get(int(m.geom_type[g]))
        rgba = _rgba(m, g)
        if kind is None or rgba[3] <= 0:
            continue
        s = np.array(m.geom_size[g], float)
        if kind == "box":
            size = 2 * s
        elif kind == "sphere":
            size = np.full(3, 2 * s[0])
        elif kind == "ellipsoid":
            size = 2 * s
        elif kind == "cylinder":
            size = np.array([2 * s[0], 2 * s[0], 2 * s[1]])
        elif kind == "capsule":
            size = np.array([2 * s[0], 2 * s[0], 2 * s[1]])       # the cylinder part
        elif kind == "plane":
            ext = [2 * x if x > 0 else 4.0 for x in s[:2]]
            size = np.array([ext[0], ext[1], 0.0])
        else:
            size = np.zeros(3)
        sh = Shape(kind, names[int(m.geom_bodyid[g])], np.array(m.geom_pos[g], float),
                   quat_xyzw(m.geom_quat[g]), size, rgba, int(m.geom_group[g]))
        if kind == "mesh":
            mid = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            f0, nf = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            if tri + nf > max_triangles:
                continue
            tri += nf
            sh.vertices = np.array(m.mesh_vert[v0:v0 + nv], float)
            sh.faces = np.array(m.mesh_face[f0:f0 + nf], int)
        out.append(sh)
    return out


_SIG = {"position": "p", "velocity": "v", "acceleration": "u"}


def bounds_from_limits(limits) -> list:
    """The finite translational bounds of a ``mpic.Limits`` as (signal, "min"|"max", value)
    triples (signals p_x.., v_x.., u_x.. of the log; SI units), e.g. ("p_x", "min", -0.006)."""
    if limits is None:
        return []
    out = []
    for q, s in _SIG.items():
        lo = np.asarray(getattr(limits, f"{q}_min"), float)[:3]
        hi = np.asarray(getattr(limits, f"{q}_max"), float)[:3]
        for ax in range(3):
            if np.isfinite(lo[ax]):
                out.append((f"{s}_{'xyz'[ax]}", "min", float(lo[ax])))
            if np.isfinite(hi[ax]):
                out.append((f"{s}_{'xyz'[ax]}", "max", float(hi[ax])))
    return out
