"""Foxglove messages of a closed-loop run: one publisher for MCAP files and the live WebSocket
stream, so that a file and a stream of the same run carry the same topics.

Topics (Foxglove's well-known schemas, protobuf-encoded by ``foxglove-sdk``, unless said):

==========================  ===================  ==============================================
topic                       schema               content
==========================  ===================  ==============================================
``/tf``                     foxglove.FrameTransforms  every body of the model in its parent, with
                                                 ``task`` in ``world`` and ``tool`` (the ee site)
                                                 in its body: the fixed ones at the start, the
                                                 moving ones at every published row
``/robot``                  foxglove.SceneUpdate the robot description: one entity per body,
                                                 locked to its frame, with the model's geoms
                                                 (boxes, spheres, cylinders, meshes)
``/scene``                  foxglove.SceneUpdate in frame ``task``: the reference path (green),
                                                 the position bounds as walls (red)
``/markers``                foxglove.SceneUpdate the current reference point (green ball)
``/joint_states``           foxglove.JointStates q, dq, tau of the arm's joints (log columns)
``/ee/pose_in_frame``       foxglove.PoseInFrame the tool tip in ``task`` (3D panel trail)
``/bounds``                 JSON (jsonschema)    every bound: value, live value, margin, violated
``/command/delta_u``        JSON (jsonschema)    u_k - u_{k-1} [m/s^2, rad/s^2]
the log's topics            JSON (jsonschema)    ``/ee/pose``, ``/wrench/measured``, ``/reference``,
                                                 ``/command/u``, ``/controller/status``, ...
                                                 (mpic.logs.log.MCAP_CHANNELS, units in the schema)
==========================  ===================  ==============================================

Every message's log time (and its ``timestamp`` field) is the simulated time t of its row plus
``time_offset_ns`` (0 for files, the wall clock at the start for a live stream).
"""
from __future__ import annotations

import json

import numpy as np

from mpic.logs.log import mcap_channels

__all__ = ["FoxglovePublisher", "TOPICS"]

#: the well-known topics (the log's JSON topics come in addition)
TOPICS = ("/tf", "/robot", "/scene", "/markers", "/joint_states", "/ee/pose_in_frame", "/bounds",
          "/command/delta_u")

_GREEN = (0.1, 0.85, 0.2, 1.0)
_WALL = (0.95, 0.15, 0.15, 0.3)

_BOUNDS_SCHEMA = {
    "title": "mpic.Bounds",
    "description": "every bound of the run at this step: signal (log column, SI units), kind "
                   "(min/max), value, live value, margin (>= 0: kept), violated",
    "type": "object",
    "properties": {"bounds": {"type": "array", "items": {"type": "object", "properties": {
        "signal": {"type": "string"}, "kind": {"type": "string"},
        "value": {"type": "number"}, "live": {"type": "number"},
        "margin": {"type": "number"}, "violated": {"type": "boolean"}}}},
        "any_violated": {"type": "boolean"}},
}
_DU_SCHEMA = {
    "title": "mpic.DeltaU", "description": "change of the command u since the step before",
    "type": "object", "properties": {
        "linear": {"type": "object", "description": "[m/s^2]",
                   "properties": {a: {"type": "number"} for a in "xyz"}},
        "angular": {"type": "object", "description": "[rad/s^2]",
                    "properties": {a: {"type": "number"} for a in "xyz"}}},
}


def _ts(ns: int):
    from foxglove.messages import Timestamp
    return Timestamp(int(ns // 1_000_000_000), int(ns % 1_000_000_000))


def _num(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


class FoxglovePublisher:
    """Publishes the rows of a SimLog (or of a live run) on a ``foxglove.Context``.

    context: the foxglove.Context the channels belong to (an MCAP writer or a WebSocket server
    opened on it is the sink); tree: a :class:`mpic.viz.robot.FrameTree`; columns: the log's
    columns; bounds: (signal, kind, value) triples (:func:`mpic.viz.robot.bounds_from_limits`);
    path: the reference path (K, 3) in the task frame to draw (None: none); tol: the margin a
    bound may be exceeded by before it counts as violated (display resolution, SI units).
    """

    def __init__(self, context, tree, columns, *, bounds=(), path=None, time_offset_ns: int = 0,
                 shapes=None, tol: float = 1e-4):
        import foxglove
        from foxglove.channels import (FrameTransformsChannel, JointStatesChannel,
                                       PoseInFrameChannel, SceneUpdateChannel)
        from mpic.viz.robot import shapes as model_shapes
        self.ctx = context
        self.tree = tree
        self.columns = list(columns)
        self.index = {c: i for i, c in enumerate(self.columns)}
        self.bounds = [(str(s), str(k), float(v)) for s, k, v in bounds]
        for s, _, _ in self.bounds:
            if s not in self.index and s != "speed":
                raise ValueError(f"bounds: signal {s!r} is not a log column")
        self.path = None if path is None else np.asarray(path, float).reshape(-1, 3)
        self.offset = int(time_offset_ns)
        self.tol = float(tol)
        self.shapes = model_shapes(tree.model, tree.names) if shapes is None else shapes
        kw = {"context": context}
        self.tf = FrameTransformsChannel("/tf", **kw)
        self.robot = SceneUpdateChannel("/robot", **kw)
        self.scene = SceneUpdateChannel("/scene", **kw)
        self.markers = SceneUpdateChannel("/markers", **kw)
        self.joints = JointStatesChannel("/joint_states", **kw)
        self.pose = PoseInFrameChannel("/ee/pose_in_frame", **kw)
        self.bounds_ch = foxglove.Channel("/bounds", schema=_BOUNDS_SCHEMA, context=context)
        self.du_ch = foxglove.Channel("/command/delta_u", schema=_DU_SCHEMA, context=context)
        self.log_channels = []
        for ch in mcap_channels(self.columns):
            schema = foxglove.Schema(name=ch.schema_name, encoding="jsonschema", data=ch.schema)
            self.log_channels.append((ch, foxglove.Channel(
                ch.topic, schema=schema, message_encoding="json", context=context,
                metadata={"columns": ",".join(ch.columns)})))
        n = tree.qpos_adr.size
        self._q = [self.index[f"q{i}"] for i in range(1, n + 1) if f"q{i}" in self.index]
        self._dq = [self.index[f"dq{i}"] for i in range(1, n + 1) if f"dq{i}" in self.index]
        self._tau = [self.index[f"tau{i}"] for i in range(1, n + 1) if f"tau{i}" in self.index]
        if len(self._q) != n:
            raise ValueError(f"columns: the log has {len(self._q)} joint positions, the frame tree {n}")
        self._names = [f"joint{i}" for i in range(1, n + 1)]
        self._u = [self.index[c] for c in ("u_x", "u_y", "u_z", "u_rx", "u_ry", "u_rz")
                   if c in self.index]
        self._u_prev = None
        self.published = 0          # rows published

    # ------------------------------------------------------------------ helpers
    def _frame_transforms(self, ns, items):
        from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3
        ts = _ts(ns)
        return FrameTransforms(transforms=[FrameTransform(
            timestamp=ts, parent_frame_id=p, child_frame_id=c,
            translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
            rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
            for p, c, t, q in items])

    @staticmethod
    def _pose(pos, quat=(0.0, 0.0, 0.0, 1.0)):
        from foxglove.messages import Pose, Quaternion, Vector3
        return Pose(position=Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                    orientation=Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]),
                                           w=float(quat[3])))

    @staticmethod
    def _color(rgba):
        from foxglove.messages import Color
        return Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))

    def _robot_update(self, ns):
        from foxglove.messages import (CubePrimitive, CylinderPrimitive, Point3, SceneEntity,
                                       SceneUpdate, SpherePrimitive, TriangleListPrimitive, Vector3)
        by_frame = {}
        for s in self.shapes:
            by_frame.setdefault(s.frame, []).append(s)
        ents = []
        for frame, lst in by_frame.items():
            cubes, spheres, cyls, tris = [], [], [], []
            for s in lst:
                pose, col = self._pose(s.position, s.quaternion), self._color(s.rgba)
                size = Vector3(x=float(s.size[0]), y=float(s.size[1]), z=float(s.size[2]))
                if s.kind in ("box", "plane"):
                    cubes.append(CubePrimitive(pose=pose, size=size, color=col))
                elif s.kind in ("sphere", "ellipsoid"):
                    spheres.append(SpherePrimitive(pose=pose, size=size, color=col))
                elif s.kind in ("cylinder", "capsule"):
                    cyls.append(CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0,
                                                  top_scale=1.0, color=col))
                    if s.kind == "capsule":         # the two end caps
                        r = float(s.size[0])              # diameter
                        half = float(s.size[2]) / 2
                        R = _quat_mat(s.quaternion)
                        for sgn in (-1.0, 1.0):
                            c = s.position + R[:, 2] * sgn * half
                            spheres.append(SpherePrimitive(pose=self._pose(c, s.quaternion),
                                                           size=Vector3(x=r, y=r, z=r), color=col))
                elif s.kind == "mesh" and s.vertices is not None:
                    pts = [Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in s.vertices.tolist()]
                    tris.append(TriangleListPrimitive(pose=pose, points=pts, color=col,
                                                      indices=[int(i) for i in s.faces.reshape(-1)]))
            ents.append(SceneEntity(timestamp=_ts(ns), frame_id=frame, id=f"robot/{frame}",
                                    frame_locked=True, cubes=cubes, spheres=spheres,
                                    cylinders=cyls, triangles=tris))
        return SceneUpdate(entities=ents)

    def _scene_update(self, ns):
        from foxglove.messages import (CubePrimitive, LinePrimitive, LinePrimitiveLineType, Point3,
                                       SceneEntity, SceneUpdate, Vector3)
        ents = []
        if self.path is not None and len(self.path) > 1:
            pts = [Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in self.path.tolist()]
            ents.append(SceneEntity(timestamp=_ts(ns), frame_id="task", id="reference_path",
                                    frame_locked=True, lines=[LinePrimitive(
                                        type=LinePrimitiveLineType.LineStrip, pose=self._pose((0, 0, 0)),
                                        thickness=3.0, scale_invariant=True, points=pts,
                                        color=self._color(_GREEN))]))
        cubes = []
        for c, h in self.walls():
            cubes.append(CubePrimitive(pose=self._pose(c), size=Vector3(
                x=float(2 * h[0]), y=float(2 * h[1]), z=float(2 * h[2])), color=self._color(_WALL)))
        if cubes:
            ents.append(SceneEntity(timestamp=_ts(ns), frame_id="task", id="position_bounds",
                                    frame_locked=True, cubes=cubes))
        return SceneUpdate(entities=ents)

    def walls(self):
        """(center, half size) in the task frame of a wall per position bound
        (:meth:`walls_of`)."""
        return self.walls_of(self.bounds, self.path)

    @staticmethod
    def walls_of(bounds, path):
        """(center, half size) in the task frame of a thin wall per position bound, spanning the
        reference path's box plus 6 cm (z from the table top, task z = 0, up to 12 cm)."""
        if path is not None and len(path):
            lo, hi = np.min(path, 0), np.max(path, 0)
        else:
            lo = hi = np.zeros(3)
        lo, hi = lo - 0.06, hi + 0.06
        lo[2], hi[2] = min(lo[2], 0.0), max(hi[2], 0.12)
        out = []
        for s, _, v in bounds:
            if s[:2] != "p_":
                continue
            ax = "xyz".index(s[2])
            c, h = (lo + hi) / 2, (hi - lo) / 2
            c[ax], h[ax] = v, 0.0008
            out.append((c, h))
        return out

    # ------------------------------------------------------------------ publishing
    def publish_static(self, t: float = 0.0) -> None:
        """The fixed frames (the moving ones come with the rows), the robot description and the
        scene (again on every call: a client that connects later gets them too)."""
        ns = self.offset + int(round(t * 1e9))
        self.tf.log(self._frame_transforms(ns, self.tree.transforms("fixed")), log_time=ns)
        self.robot.log(self._robot_update(ns), log_time=ns)
        self.scene.log(self._scene_update(ns), log_time=ns)

    def bound_values(self, row):
        """[(signal, kind, value, live, margin, violated)] of one row."""
        out = []
        for s, k, v in self.bounds:
            if s == "speed":
                live = float(np.linalg.norm([row[self.index[c]] for c in ("v_x", "v_y", "v_z")]))
            else:
                live = float(row[self.index[s]])
            margin = live - v if k == "min" else v - live
            out.append((s, k, v, live, margin, bool(margin < -self.tol)))
        return out

    def publish_rows(self, block: np.ndarray, tf_every: int = 1) -> None:
        """Publish rows (n, columns) of the log: the time series (the log's topics, ``/bounds``,
        ``/command/delta_u``) of every row, the 3D topics (``/tf`` moving frames,
        ``/joint_states``, ``/ee/pose_in_frame``, ``/markers``) of every ``tf_every``-th row."""
        from foxglove.messages import (JointState, JointStates, PoseInFrame, SceneEntity,
                                       SceneUpdate, SpherePrimitive, Vector3)
        block = np.atleast_2d(np.asarray(block, float))
        if not len(block):
            return
        it = self.index["t"]
        ns_all = self.offset + np.rint(block[:, it] * 1e9).astype(np.int64)
        # only what some sink takes (a live client subscribes to a few topics; a file takes all)
        enc = [(fch, ch.encode(block)) for ch, fch in self.log_channels if fch.has_sinks()]
        want = {c: c.has_sinks() for c in (self.tf, self.joints, self.pose, self.markers,
                                           self.bounds_ch, self.du_ch)}
        tree = self.tree
        has = {c: c in self.index for c in ("p_x", "pr_x")}
        for j, row in enumerate(block):
            ns = int(ns_all[j])
            ts = _ts(ns)
            for fch, msgs in enc:
                fch.log(msgs[j], log_time=ns)
            if (self.published + j) % tf_every:
                pass                      # the 3D topics at the frame rate only
            else:
                if want[self.tf]:
                    tree.set_q(row[self._q])
                    self.tf.log(self._frame_transforms(ns, tree.transforms("moving")), log_time=ns)
                if want[self.joints]:
                    self.joints.log(JointStates(timestamp=ts, joints=[
                    JointState(name=nm, position=_num(row[a]),
                               velocity=_num(row[b]) if self._dq else None,
                               effort=_num(row[c]) if self._tau else None)
                    for nm, a, b, c in zip(self._names, self._q, self._dq or self._q,
                                           self._tau or self._q)]), log_time=ns)
                if has["p_x"] and want[self.pose]:
                    p = [row[self.index[c]] for c in ("p_x", "p_y", "p_z")]
                    if np.all(np.isfinite(p)):
                        self.pose.log(PoseInFrame(timestamp=ts, frame_id="task", pose=self._pose(p)),
                                      log_time=ns)
                if has["pr_x"] and want[self.markers]:
                    pr = [row[self.index[c]] for c in ("pr_x", "pr_y", "pr_z")]
                    if np.all(np.isfinite(pr)):
                        self.markers.log(SceneUpdate(entities=[SceneEntity(
                            timestamp=ts, frame_id="task", id="reference_point", frame_locked=True,
                            spheres=[SpherePrimitive(pose=self._pose(pr),
                                                     size=Vector3(x=0.018, y=0.018, z=0.018),
                                                     color=self._color(_GREEN))])]), log_time=ns)
            if self.bounds and want[self.bounds_ch]:
                vals = self.bound_values(row)
                self.bounds_ch.log(json.dumps({"bounds": [
                    {"signal": s, "kind": k, "value": v, "live": _num(x), "margin": _num(m), "violated": bad}
                    for s, k, v, x, m, bad in vals], "any_violated": any(b[-1] for b in vals)}),
                    log_time=ns)
            if self._u:
                u = row[self._u]
                if not want[self.du_ch]:
                    self._u_prev = u.copy()
                    continue
                du = np.zeros(len(u)) if self._u_prev is None else u - self._u_prev
                self._u_prev = u.copy()
                lin = {a: _num(x) for a, x in zip("xyz", du[:3])}
                msg = {"linear": lin}
                if len(du) == 6:
                    msg["angular"] = {a: _num(x) for a, x in zip("xyz", du[3:])}
                self.du_ch.log(json.dumps(msg), log_time=ns)
        self.published += len(block)


def _quat_mat(q_xyzw) -> np.ndarray:
    x, y, z, w = (float(v) for v in q_xyzw)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
