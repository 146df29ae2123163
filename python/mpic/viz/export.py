"""Logs that the viewers open: a run (or a log file) as a Foxglove MCAP or a Rerun ``.rrd``.

* :func:`write_foxglove_mcap`: the topics of :mod:`mpic.viz.foxglove_stream` (frame tree,
  robot description, scene, joint states, the log's time series with their units).  Open the
  file in Foxglove: the 3D panel shows the arm, the reference path and the bounds (fixed frame
  ``world``), the Plot panel any field, e.g. ``/wrench/measured.force.z``.
* :func:`write_rrd`: the same content for Rerun (``rerun run.rrd``): the body tree as
  entities ``world/<body>/<child>/...`` with their transforms on the timeline ``sim_time``,
  the geoms, the reference path and the bounds under ``world/task``, and every log column as a
  time series ``series/<column>`` named with its unit.

Both take the model from a :class:`mpic.sim.Simulation` (:func:`frame_tree`) or, for a log file
of a run, from the scene that made it (:func:`export_log`, the ``mpic export`` command).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mpic.viz.robot import FrameTree, bounds_from_limits, shapes

__all__ = ["frame_tree", "reference_path", "run_bounds", "write_foxglove_mcap", "write_rrd",
           "export_run", "EXPORT_FORMATS"]

#: export formats by extension
EXPORT_FORMATS = {".mcap": "foxglove", ".rrd": "rerun"}


def frame_tree(sim) -> FrameTree:
    """The :class:`FrameTree` of a Simulation's scene (its logged joints, ee site, task frame)."""
    from mpic.sim.scene import task_frame
    return FrameTree(sim.model, sim.sensors.qadr, sim.ee_site, task_frame(sim.model))


def run_bounds(sim) -> list:
    """The translational bounds of the run's controller (none for IC)."""
    return bounds_from_limits(getattr(sim.controller, "limits", None))


def reference_path(log, spacing: float = 2e-3) -> np.ndarray | None:
    """The logged reference positions p_r (task frame) thinned to points ``spacing`` apart."""
    if "pr_x" not in log.index or not log.n:
        return None
    P = log.block("pr")
    P = P[np.all(np.isfinite(P), axis=1)]
    if not len(P):
        return None
    keep = [0]
    for i in range(1, len(P)):
        if np.linalg.norm(P[i] - P[keep[-1]]) > spacing:
            keep.append(i)
    if keep[-1] != len(P) - 1:
        keep.append(len(P) - 1)
    return P[keep]


def reference_path_of(sim, spacing: float = 2e-3) -> np.ndarray | None:
    """The reference path of a Simulation over its whole duration (task frame), sampled every
    20 ms and thinned to points ``spacing`` apart (for a viewer before the log exists)."""
    ts = np.arange(0.0, sim.duration + 1e-9, 0.02)
    if not len(ts):
        return None
    P = np.asarray(sim.reference.sample(ts)[0], float)[:, :3]
    keep = [0]
    for i in range(1, len(P)):
        if np.linalg.norm(P[i] - P[keep[-1]]) > spacing:
            keep.append(i)
    return P[keep]


def _check_out(path, ext: str) -> Path:
    p = Path(path)
    if p.suffix.lower() != ext:
        raise ValueError(f"path={str(path)!r}: expected a {ext} file")
    d = p.parent if str(p.parent) else Path(".")
    if not d.is_dir():
        raise ValueError(f"path={str(path)!r}: directory {str(d)!r} does not exist")
    return p


def write_foxglove_mcap(path, log, tree: FrameTree, *, bounds=(), tf_every: int = 1,
                        metadata: dict | None = None) -> Path:
    """Write log (a SimLog) as a Foxglove MCAP (see the module doc); ``tf_every``: the moving
    frames of every tf_every-th row (1: all)."""
    import foxglove
    from mpic import __version__
    from mpic.viz.foxglove_stream import FoxglovePublisher
    p = _check_out(path, ".mcap")
    if isinstance(tf_every, bool) or not isinstance(tf_every, (int, np.integer)) or tf_every < 1:
        raise ValueError(f"tf_every={tf_every!r}: must be an integer >= 1")
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(str(p), allow_overwrite=True, context=ctx)
    try:
        pub = FoxglovePublisher(ctx, tree, log.columns, bounds=bounds, path=reference_path(log))
        t0 = float(log.t[0]) if log.n else 0.0
        pub.publish_static(t0)
        step = 500
        for k in range(0, log.n, step):
            pub.publish_rows(log.data[k:min(log.n, k + step)], tf_every=int(tf_every))
        meta = {"format": "mpic-foxglove-1", "library": f"mpic {__version__}", "units": "SI",
                "fixed_frame": "world", "task_frame": "task", "rows": str(log.n),
                "bounds": ";".join(f"{s} {k} {v!r}" for s, k, v in bounds)}
        meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
        writer.write_metadata("mpic.run", meta)
    finally:
        writer.close()
    return p


# --------------------------------------------------------------------------- Rerun
_UNITS = {"t": "s", "p": "m", "v": "m/s", "a": "m/s^2", "u": "m/s^2", "f": "N", "pr": "m",
          "vr": "m/s", "ar": "m/s^2", "o": "rad", "w": "rad/s", "m": "Nm", "q": "rad",
          "dq": "rad/s", "tau": "Nm", "solve_time": "s", "tank_energy": "J"}


def column_unit(col: str) -> str:
    """SI unit of a log column ('' when it has none)."""
    if col in _UNITS:
        return _UNITS[col]
    if col.startswith("u_r"):
        return "rad/s^2"
    if col.startswith("stiffness_"):
        return "Nm/rad" if col.endswith(("rx", "ry", "rz")) else "N/m"
    head = col.split("_")[0]
    if head in _UNITS and "_" in col:
        return _UNITS[head]
    stem = col.rstrip("0123456789")
    if stem != col and stem in _UNITS:
        return _UNITS[stem]
    return ""


def _entity_paths(tree: FrameTree) -> list:
    """Rerun entity path of every body: world/<ancestors>/<body>."""
    m = tree.model
    paths = ["world"]
    for i in range(1, m.nbody):
        paths.append(paths[int(m.body_parentid[i])] + "/" + _escape(tree.names[i]))
    return paths


def _escape(name: str) -> str:
    import rerun as rr
    return rr.escape_entity_path_part(name)


def write_rrd(path, log, tree: FrameTree, *, bounds=(), application_id: str = "mpic") -> Path:
    """Write log (a SimLog) as a Rerun recording (see the module doc)."""
    import rerun as rr
    p = _check_out(path, ".rrd")
    rec = rr.RecordingStream(application_id)
    rec.save(str(p))
    try:
        paths = _entity_paths(tree)
        m = tree.model
        t = np.asarray(log.t, float)
        times = [rr.TimeColumn("sim_time", duration=t)]
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # fixed bodies: static transforms; moving ones: one transform per row
        tree.set_q(np.zeros(tree.qpos_adr.size) if not log.n else _first_finite_q(log, tree))
        for i in range(1, m.nbody):
            if not tree.moving[i]:
                tr, q = tree.relative(i)
                rec.log(paths[i], rr.Transform3D(translation=tr, quaternion=q), static=True)
        moving = [i for i in range(1, m.nbody) if tree.moving[i]]
        if moving and log.n:
            Q = log.block("q")
            T = np.zeros((len(moving), log.n, 3))
            R = np.zeros((len(moving), log.n, 4))
            for k in range(log.n):
                tree.set_q(Q[k])
                for j, i in enumerate(moving):
                    T[j, k], R[j, k] = tree.relative(i)
            for j, i in enumerate(moving):
                rec.send_columns(paths[i], indexes=times,
                                 columns=rr.Transform3D.columns(translation=T[j], quaternion=R[j]))
        # geoms, each under its body with its pose in the body
        for g, s in enumerate(shapes(m, tree.names)):
            bi = tree.names.index(s.frame)
            ep = f"{paths[bi]}/geom_{g}"
            rec.log(ep, rr.Transform3D(translation=s.position, quaternion=s.quaternion), static=True)
            col = (np.clip(s.rgba, 0, 1) * 255).astype(np.uint8)
            if s.kind in ("box", "plane"):
                rec.log(ep, rr.Boxes3D(sizes=[s.size], colors=[col]), static=True)
            elif s.kind in ("sphere", "ellipsoid"):
                rec.log(ep, rr.Ellipsoids3D(half_sizes=[s.size / 2], colors=[col]), static=True)
            elif s.kind == "capsule":
                rec.log(ep, rr.Capsules3D(lengths=[s.size[2]], radii=[s.size[0] / 2],
                                          translations=[[0, 0, -s.size[2] / 2]], colors=[col]), static=True)
            elif s.kind == "cylinder":
                rec.log(ep, rr.Cylinders3D(lengths=[s.size[2]], radii=[s.size[0] / 2], colors=[col]),
                        static=True)
            elif s.kind == "mesh" and s.vertices is not None:
                rec.log(ep, rr.Mesh3D(vertex_positions=s.vertices, triangle_indices=s.faces,
                                      albedo_factor=col), static=True)
        # the task frame: reference path, bounds, tool tip
        rec.log("world/task", rr.Transform3D(translation=tree.task_origin), static=True)
        P = reference_path(log)
        if P is not None and len(P) > 1:
            rec.log("world/task/reference_path", rr.LineStrips3D([P], colors=[[26, 217, 51]]), static=True)
        from mpic.viz.foxglove_stream import FoxglovePublisher
        walls = FoxglovePublisher.walls_of(bounds, P)
        if walls:
            rec.log("world/task/position_bounds",
                    rr.Boxes3D(centers=[c for c, _ in walls], half_sizes=[h for _, h in walls],
                               colors=[[242, 38, 38, 80]]), static=True)
        if log.n and "p_x" in log.index:
            rec.send_columns("world/task/tool", indexes=times,
                             columns=rr.Points3D.columns(positions=log.block("p")))
        # time series, one entity per column, named with its unit
        for c in log.columns:
            if c == "t":
                continue
            u = column_unit(c)
            rec.log(f"series/{c}", rr.SeriesLines(names=f"{c} [{u}]" if u else c), static=True)
            if log.n:
                rec.send_columns(f"series/{c}", indexes=times, columns=rr.Scalars.columns(scalars=log[c]))
        for s, k, v in bounds:
            rec.log(f"bounds/{s}_{k}", rr.SeriesLines(names=f"{s} {k} [{column_unit(s)}]"), static=True)
            if log.n:
                rec.send_columns(f"bounds/{s}_{k}", indexes=times,
                                 columns=rr.Scalars.columns(scalars=np.full(log.n, v)))
    finally:
        rec.flush()
        rec.disconnect()
    return p


def _first_finite_q(log, tree):
    Q = log.block("q")
    ok = np.flatnonzero(np.all(np.isfinite(Q), axis=1))
    return Q[ok[0]] if len(ok) else np.zeros(tree.qpos_adr.size)


def export_run(path, log, tree: FrameTree, *, bounds=()) -> Path:
    """Foxglove MCAP or Rerun .rrd by the extension of path."""
    ext = Path(path).suffix.lower()
    if ext not in EXPORT_FORMATS:
        raise ValueError(f"path={str(path)!r}: unknown viewer format {ext or '(none)'!r} "
                         f"(expected {' or '.join(EXPORT_FORMATS)})")
    if ext == ".mcap":
        return write_foxglove_mcap(path, log, tree, bounds=bounds)
    return write_rrd(path, log, tree, bounds=bounds)


def check_export_path(path, name: str) -> str:
    """path unchanged if it ends in .mcap or .rrd and its directory exists; ValueError naming
    ``name`` otherwise."""
    ext = Path(path).suffix.lower()
    if ext not in EXPORT_FORMATS:
        raise ValueError(f"{name}={str(path)!r}: expected a .mcap (Foxglove) or .rrd (Rerun) file")
    d = os.path.dirname(str(path)) or "."
    if not os.path.isdir(d):
        raise ValueError(f"{name}={str(path)!r}: directory {d!r} does not exist")
    return str(path)
