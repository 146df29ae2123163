"""MP4 videos of a closed-loop run, rendered offscreen while it runs.

:class:`VideoRecorder` is a :class:`mpic.sim.Simulation` callback (it can wrap
another callback).  Every ``1 / fps`` of *simulated* time (the first frame at
t = 1/fps, so a run of T s gives ``round(T * fps)`` frames) it renders the MuJoCo scene
with overlays and streams the frame to an H.264 encoder (the ffmpeg binary of the
``imageio-ffmpeg`` wheel); no frame is kept in memory.

Drawn on top of the model (robot, table, obstacle):

* the reference path p_r(t) over the whole run (green polyline) and the current
  reference point (green ball).  The path is drawn on the table top where it lies
  below it (the paper's reference is 2 cm inside the table, which would hide it);
* the trace of the tool tip (orange; red while a bound is violated), drawn at least
  2 * lift above the table top (the tip site is the contact point);
* position bounds (e.g. p_x >= -0.006 m) as translucent red walls in the task frame;
* a text overlay: title, simulated time, every bound with its live value (red while
  violated) and a legend.

Bounds are ``(signal, "min"|"max", value)`` triples or objects with these attributes
(:class:`mpic.experiments.reproduce.Bound`).  Signals: ``p_x``, ``v_y``, ``u_z``, ``a_x``, ``f_y``
(task frame, SI units; p/v/a/f measured by the loop's sensors, u the applied command)
and ``speed`` (|v| of the translation [m/s]).

OpenGL: with ``MUJOCO_GL`` set (egl, osmesa, glfw) that backend is used; without it on
Linux without a display, EGL is tried, then OSMesa.

Example::

    rec = VideoRecorder("run.mp4", bounds=[("p_x", "min", -0.006)], title="MPIC")
    sim = Simulation("mpic", ref, callback=rec)
    with rec:
        sim.run()
"""
from __future__ import annotations

import math
import os
import platform
from pathlib import Path
from typing import Callable, Sequence

import mujoco
import numpy as np

__all__ = ["VideoRecorder", "check_video_path", "offscreen_gl_context", "DEFAULT_CAMERA",
           "frame_path", "parse_camera",
           "read_video_info"]

#: free camera: in front of the table, to the right of the robot, looking steeply down at the
#: work area (lookat world [m], distance [m], azimuth / elevation [deg])
DEFAULT_CAMERA = dict(lookat=(0.5, 0.06, 0.22), distance=1.4, azimuth=-150.0, elevation=-52.0)

_REF_RGBA = (0.1, 0.85, 0.2, 1.0)
_TOOL_RGBA = (1.0, 0.55, 0.0, 1.0)
_VIOL_RGBA = (0.95, 0.1, 0.1, 1.0)
_WALL_RGBA = (0.95, 0.15, 0.15, 0.28)
#: a bound counts as violated (red) beyond these margins (display resolution), SI units
_VIOL_TOL = {"p": 1e-4, "v": 2e-4, "speed": 2e-4, "u": 1e-3, "a": 1e-3, "f": 0.05}
_SIGNALS = {"p": "position [m]", "v": "velocity [m/s]", "u": "command [m/s^2]",
            "a": "acceleration [m/s^2]", "f": "force [N]"}


def frame_path(path, origin, table: bool = True) -> dict:
    """A free camera that frames the reference path (world frame, (n, 3)) and the tool on it:
    looking at the path's centre from the side of the arm's reach (perpendicular to the line
    from the robot base to the path, so the arm does not hide the tool), 40 deg down, at the
    distance at which the path fills about 60 % of the 45 deg field of view (without a table,
    25 deg down: the tool is seen under the hand)."""
    P = np.asarray(path, float).reshape(-1, 3)
    if not len(P):
        return dict(DEFAULT_CAMERA)
    lo, hi = P.min(0), P.max(0)
    c = (lo + hi) / 2
    c[2] = max(float(origin[2]) + 0.04, float(lo[2]))    # the path, a little above the table top
    ext = float(np.linalg.norm((hi - lo)[:2]))
    # at least 0.8 m: a small path is seen with the tool and the wrist, not behind the hand
    dist = float(np.clip(ext / 0.6 / (2 * math.tan(math.radians(22.5))) + 0.15, 0.8, 2.5))
    reach = math.degrees(math.atan2(c[1], c[0]))         # from the base (world origin) to the path
    return dict(lookat=tuple(float(x) for x in c), distance=dist, azimuth=reach + 60.0,
                elevation=-40.0 if table else -25.0)


def parse_camera(specs) -> str | dict | None:
    """``--camera`` values: a model camera name, or KEY=VALUE items with KEY in lookat
    (X,Y,Z world [m]), distance [m], azimuth, elevation [deg]; None without any."""
    if not specs:
        return None
    if len(specs) == 1 and "=" not in specs[0]:
        return specs[0]
    out = {}
    for spec in specs:
        k, sep, v = spec.partition("=")
        if not sep or k not in DEFAULT_CAMERA:
            raise ValueError(f"--camera {spec!r}: expected a camera name or KEY=VALUE with KEY in "
                             f"{', '.join(DEFAULT_CAMERA)} (e.g. distance=0.8 azimuth=-120 "
                             "lookat=0.5,0.1,0.2)")
        try:
            vals = [float(x) for x in v.split(",")]
        except ValueError:
            raise ValueError(f"--camera {spec!r}: {v!r} is not a number") from None
        if len(vals) != (3 if k == "lookat" else 1) or not all(math.isfinite(x) for x in vals):
            raise ValueError(f"--camera {spec!r}: {k} needs {3 if k == 'lookat' else 1} finite "
                             "number(s)")
        if k == "distance" and not vals[0] > 0:
            raise ValueError(f"--camera {spec!r}: distance must be > 0 [m]")
        out[k] = tuple(vals) if k == "lookat" else vals[0]
    return out


# ---------------------------------------------------------------------------- arguments
def check_video_path(path, name: str = "path") -> Path:
    """``path`` as a Path if it ends in .mp4 and its directory exists and is writable;
    ValueError naming ``name`` otherwise."""
    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise ValueError(f"{name}={path!r}: expected a file name ending in .mp4")
    p = Path(path)
    if p.suffix.lower() != ".mp4":
        raise ValueError(f"{name}={str(path)!r}: the video must be an .mp4 file (H.264)")
    d = p.parent if str(p.parent) else Path(".")
    if not d.is_dir():
        raise ValueError(f"{name}={str(path)!r}: directory {str(d)!r} does not exist")
    if not os.access(d, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ValueError(f"{name}={str(path)!r}: {'file' if p.exists() else 'directory'} "
                         f"{str(p if p.exists() else d)!r} is not writable")
    if p.is_dir():
        raise ValueError(f"{name}={str(path)!r}: is a directory")
    return p


def _check_int(name, v, lo, hi, even=False):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi \
            or (even and v % 2):
        raise ValueError(f"{name}={v!r}: must be an{' even' if even else ''} integer in "
                         f"[{lo}, {hi}]")
    return int(v)


def _parse_bound(i, b):
    if isinstance(b, (tuple, list)) and len(b) == 3:
        sig, kind, val = b
    elif all(hasattr(b, a) for a in ("signal", "kind", "value")):
        sig, kind, val = b.signal, b.kind, b.value
    else:
        raise ValueError(f"bounds[{i}]={b!r}: expected (signal, 'min'|'max', value) or an "
                         "object with signal, kind, value")
    name = f"bounds[{i}]"
    if kind not in ("min", "max"):
        raise ValueError(f"{name}: kind {kind!r} must be 'min' or 'max'")
    try:
        val = float(val)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: value {val!r} is not a number") from None
    if not math.isfinite(val):
        raise ValueError(f"{name}: value {val!r} must be finite")
    if sig == "speed":
        return ("speed", None, kind, val)
    q, _, ax = str(sig).partition("_")
    if q not in _SIGNALS or ax not in ("x", "y", "z"):
        raise ValueError(f"{name}: signal {sig!r} must be 'speed' or Q_AX with Q in "
                         f"{', '.join(_SIGNALS)} and AX in x, y, z (e.g. 'p_x')")
    return (q, "xyz".index(ax), kind, val)


# ---------------------------------------------------------------------------- OpenGL
def offscreen_gl_context(width: int, height: int):
    """A current offscreen OpenGL context (mujoco's GLContext) of at least width x height.
    RuntimeError with the reason when none can be made."""
    errors = []
    if os.environ.get("MUJOCO_GL") or platform.system() != "Linux" \
            or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        candidates = [("MUJOCO_GL=" + os.environ.get("MUJOCO_GL", "(default)"),
                       lambda: mujoco.GLContext)]
    else:
        def egl():
            from mujoco.egl import GLContext
            return GLContext

        def osmesa():
            from mujoco.osmesa import GLContext
            return GLContext
        candidates = [("egl", egl), ("osmesa", osmesa)]
    for label, get in candidates:
        try:
            ctx = get()(width, height)
            ctx.make_current()
            return ctx
        except Exception as e:  # noqa: BLE001 - report every backend's failure
            errors.append(f"{label}: {type(e).__name__}: {e}")
    raise RuntimeError("video: no offscreen OpenGL context (" + "; ".join(errors) +
                       "); set MUJOCO_GL=egl (or osmesa) with a working driver")


# ---------------------------------------------------------------------------- recorder
class VideoRecorder:
    """Render a :class:`~mpic.sim.Simulation` to an MP4 while it runs.

    path: output file, must end in .mp4 (its directory must exist).
    fps: frames per second of simulated time, 0 < fps <= 240 (a frame is taken at the
        first control step at or after each 1/fps instant).
    width, height: pixels (even, 64..2048); the model's offscreen buffer is enlarged
        when needed (visual setting only).
    bounds: constraints to draw and monitor (see the module doc).
    title: first overlay line (e.g. case and controller).
    callback: another ``fn(sim, k)`` to call first (the recorder wraps it).
    camera: None (:func:`frame_path`: the reference path and the tool framed), a model camera
        name, or a dict with any of lookat, distance, azimuth, elevation (the others framed).
    crf: H.264 quality 0..51 (lower = better, larger); preset: x264 speed preset.
    lift: [m] the path and reference point are drawn at least this high above the
        table top (task-frame z = 0).
    """

    def __init__(self, path, fps: float = 30.0, width: int = 640, height: int = 480, *,
                 bounds: Sequence = (), title: str | None = None,
                 callback: Callable | None = None, camera=None, crf: int = 23,
                 preset: str = "veryfast", lift: float = 0.002):
        self.path = check_video_path(path, "path")
        try:
            f = float(fps)
        except (TypeError, ValueError):
            raise ValueError(f"fps={fps!r}: expected a number of frames per second") from None
        if isinstance(fps, bool) or not math.isfinite(f) or not 0 < f <= 240:
            raise ValueError(f"fps={fps!r}: must be in (0, 240] frames per second")
        self.fps = f
        self.width = _check_int("width", width, 64, 2048, even=True)
        self.height = _check_int("height", height, 64, 2048, even=True)
        self.crf = _check_int("crf", crf, 0, 51)
        if preset not in ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium",
                          "slow", "slower", "veryslow"):
            raise ValueError(f"preset={preset!r}: not an x264 preset (e.g. veryfast, medium)")
        self.preset = preset
        if callback is not None and not callable(callback):
            raise ValueError(f"callback={callback!r}: must be callable fn(sim, k) or None")
        self.callback = callback
        if isinstance(bounds, (str, bytes)) or not isinstance(bounds, Sequence):
            raise ValueError(f"bounds={bounds!r}: expected a sequence of bounds")
        self.bounds = [_parse_bound(i, b) for i, b in enumerate(bounds)]
        self._bound_text = [self._describe(b) for b in self.bounds]
        if camera is not None and not isinstance(camera, (str, dict)):
            raise ValueError(f"camera={camera!r}: expected None, a camera name or a dict")
        if isinstance(camera, dict):
            bad = set(camera) - set(DEFAULT_CAMERA)
            if bad:
                raise ValueError(f"camera: unknown keys {sorted(bad)} (use {list(DEFAULT_CAMERA)})")
        self.camera = camera
        self.title = None if title is None else str(title)
        self.lift = float(lift)
        self.frames = 0            # frames written so far
        self.render_time = 0.0     # wall time [s] spent rendering and encoding
        self._writer = None
        self._closed = False
        self._next_t = 1.0 / self.fps

    # -- context manager -------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __del__(self):  # pragma: no cover - best effort, close() is the real API
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # -- callback --------------------------------------------------------------------
    def __call__(self, sim, k: int) -> None:
        if self.callback is not None:
            self.callback(sim, k)
        if self._closed:
            return
        if self._writer is None:
            self.open(sim)
        viol = self._violated(sim)
        self._trace_add(sim, viol)
        tol = 0.5 * sim.dt
        if sim.t + tol >= self._next_t:
            import time
            w = time.perf_counter()
            while sim.t + tol >= self._next_t:
                self._frame(sim, viol)
                self.frames += 1
                self._next_t = (self.frames + 1) / self.fps
            self.render_time += time.perf_counter() - w

    # -- setup -----------------------------------------------------------------------
    def open(self, sim) -> None:
        """Create the GL context, the scene and the encoder for ``sim`` (done at the first
        callback otherwise; call it first to get setup errors before the run)."""
        if self._writer is not None or self._closed:
            return
        import imageio_ffmpeg
        from mpic.sim.scene import task_frame
        m = sim.model
        self._origin = task_frame(m)
        g = m.vis.global_
        g.offwidth, g.offheight = max(g.offwidth, self.width), max(g.offheight, self.height)
        m.vis.quality.shadowsize = 0
        self._gl = offscreen_gl_context(self.width, self.height)
        self._con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)
        self._opt = mujoco.MjvOption()
        # bodies whose only geoms are in the collision group 3 (hidden by default, e.g. links
        # whose visual meshes could not be loaded) would be invisible: show group 3 then
        vis = {int(b) for b, g in zip(m.geom_bodyid, m.geom_group) if g <= 2}
        col = {int(b) for b, g in zip(m.geom_bodyid, m.geom_group) if g == 3}
        if col - vis:
            self._opt.geomgroup[3] = 1
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        if isinstance(self.camera, str):
            cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, self.camera)
            if cid < 0:
                raise ValueError(f"camera={self.camera!r}: no such camera in the model")
            self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._cam.fixedcamid = cid
        # reference path over the whole run, world frame, lifted onto the table top
        ts = np.arange(0.0, sim.duration + 1e-9, 0.02)
        P = np.asarray(sim.reference.sample(ts)[0], float)[:, :3] + self._origin
        P[:, 2] = np.maximum(P[:, 2], self._origin[2] + self.lift)
        keep = [0]
        for i in range(1, len(P)):
            if np.linalg.norm(P[i] - P[keep[-1]]) > 2e-3:
                keep.append(i)
        self._path = P[keep]
        if not isinstance(self.camera, str):
            table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table") >= 0
            c = dict(frame_path(self._path, self._origin, table), **(self.camera or {}))
            self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._cam.lookat[:] = c["lookat"]
            self._cam.distance, self._cam.azimuth, self._cam.elevation = \
                c["distance"], c["azimuth"], c["elevation"]
        self._walls = self._make_walls()
        self._tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
        self._trace = []          # (point (3,), violated)
        n_user = len(self._path) + 1 + len(self._walls) + 4000
        self._scn = mujoco.MjvScene(m, maxgeom=m.ngeom + m.nsite + n_user + 100)
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        self._writer = imageio_ffmpeg.write_frames(
            str(self.path), (self.width, self.height), fps=self.fps, codec="libx264",
            quality=None, pix_fmt_out="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-preset", self.preset, "-crf", str(self.crf),
                           "-movflags", "+faststart"])
        self._writer.send(None)

    def _make_walls(self):
        """(center, half size) of a thin box per position bound (world frame)."""
        walls = []
        if len(self._path):
            lo, hi = self._path.min(0), self._path.max(0)
        else:
            lo = hi = self._origin.copy()
        lo, hi = lo - 0.06, hi + 0.06
        lo[2], hi[2] = self._origin[2], max(hi[2], self._origin[2] + 0.12)
        for q, ax, _, val in self.bounds:
            if q != "p":
                continue
            c, h = (lo + hi) / 2, (hi - lo) / 2
            c[ax], h[ax] = self._origin[ax] + val, 0.0008
            walls.append((c, h))
        return walls

    # -- per step --------------------------------------------------------------------
    def _value(self, sim, q, ax):
        meas = sim.last
        if q == "speed":
            return float(np.linalg.norm(meas.v[:3]))
        if q == "u":
            return float(sim.u_prev[ax])
        return float(getattr(meas, q)[ax])

    def _violated(self, sim):
        out = []
        for q, ax, kind, val in self.bounds:
            x, tol = self._value(sim, q, ax), _VIOL_TOL[q]
            out.append(x < val - tol if kind == "min" else x > val + tol)
        return out

    def _trace_add(self, sim, viol):
        d = sim.data
        x = (d.site_xpos[self._tip] if self._tip >= 0 else d.xpos[-1]).copy()
        # the tip site is the contact point: draw the trace above the reference path
        x[2] = max(x[2], self._origin[2] + 2.0 * self.lift)
        bad = any(viol)
        if not self._trace or np.linalg.norm(x - self._trace[-1][0]) > 1.5e-3 \
                or bad != self._trace[-1][1]:
            self._trace.append((x, bad))
            if len(self._trace) > 3900:           # keep the scene budget: thin out the past
                self._trace = self._trace[::2]

    # -- rendering -------------------------------------------------------------------
    def _add(self, typ, size, pos, rgba, mat=None):
        scn = self._scn
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, typ, np.asarray(size, float), np.asarray(pos, float),
                            np.eye(3).reshape(-1) if mat is None else mat,
                            np.asarray(rgba, np.float32))
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1
        return g

    def _line(self, a, b, rgba, width):
        g = self._add(mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), rgba)
        if g is not None:
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)

    def _frame(self, sim, viol):
        m, d = sim.model, sim.data
        mujoco.mjv_updateScene(m, d, self._opt, self._pert, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        P = self._path
        for i in range(len(P) - 1):
            self._line(P[i], P[i + 1], _REF_RGBA, 3.0)
        pr = np.asarray(sim.reference(sim.t)[0], float)[:3] + self._origin
        pr[2] = max(pr[2], self._origin[2] + self.lift)
        self._add(mujoco.mjtGeom.mjGEOM_SPHERE, (0.009, 0, 0), pr, _REF_RGBA)
        T = self._trace
        for i in range(len(T) - 1):
            self._line(T[i][0], T[i + 1][0], _VIOL_RGBA if T[i + 1][1] else _TOOL_RGBA, 3.0)
        for c, h in self._walls:
            self._add(mujoco.mjtGeom.mjGEOM_BOX, h, c, _WALL_RGBA)
        mujoco.mjr_render(self._rect, self._scn, self._con)
        self._overlay(sim, viol)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        self._writer.send(np.ascontiguousarray(self._rgb[::-1]))

    @staticmethod
    def _describe(b):
        q, ax, kind, val = b
        op = ">=" if kind == "min" else "<="
        name = "|v|" if q == "speed" else f"{q}_{'xyz'[ax]}"
        return name, op, val

    def _fmt(self, q, x):
        if q == "p":
            return f"{1e3 * x:+.1f} mm"
        if q in ("v", "speed"):
            return f"{1e3 * x:+.1f} mm/s" if q == "v" else f"{1e3 * x:.1f} mm/s"
        if q == "f":
            return f"{x:+.2f} N"
        return f"{x:+.3f} m/s^2"

    def _text_box(self, lines, top: bool) -> None:
        """Lines of (text, rgb) on a translucent box in the top-left or bottom-left corner.
        mjr_rectangle leaves its rectangle as the GL viewport, and mjr_text places text
        in coordinates relative to that viewport."""
        lh, pad = 18, 6
        h = lh * len(lines) + pad
        wmax = max(len(t) for t, _ in lines)
        w = min(self.width, int(7.2 * wmax) + 2 * pad)
        y0 = self.height - h if top else 0
        mujoco.mjr_rectangle(mujoco.MjrRect(0, y0, w, h), 0, 0, 0, 0.55)
        for j, (txt, (r, g, b)) in enumerate(lines):
            y = (h - pad / 2 - lh * (j + 1) + 4) / h
            mujoco.mjr_text(mujoco.mjtFont.mjFONT_NORMAL, txt, self._con, pad / w, y, r, g, b)

    def _overlay(self, sim, viol):
        lines = []
        if self.title:
            lines.append((self.title, (1, 1, 1)))
        lines.append((f"t = {sim.t:6.2f} s", (1, 1, 1)))
        for (q, ax, kind, val), (name, op, _), bad in zip(self.bounds, self._bound_text, viol):
            x = self._value(sim, q, ax)
            lines.append((f"{name} {op} {self._fmt(q, val).lstrip('+')}:  now {self._fmt(q, x)}"
                          + ("  VIOLATED" if bad else ""), (1, 0.3, 0.3) if bad else (0.6, 1, 0.6)))
        self._text_box(lines, top=True)
        legend = [("green: reference path (drawn on the table top)", _REF_RGBA[:3]),
                  ("orange: tool tip trace (red: a bound violated)", _TOOL_RGBA[:3])]
        if any(q == "p" for q, *_ in self.bounds):
            legend.append(("red wall: position bound", (1, 0.45, 0.45)))
        self._text_box(legend, top=False)

    # -- end -------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the MP4 (idempotent)."""
        if self._closed:
            return
        self._closed = True
        w, self._writer = self._writer, None
        if w is not None:
            w.close()
        con = getattr(self, "_con", None)
        if con is not None:
            self._gl.make_current()
            con.free()
            self._con = None
        gl = getattr(self, "_gl", None)
        if gl is not None:
            gl.free()
            self._gl = None


def read_video_info(path) -> dict:
    """Decode an MP4: ``{"width", "height", "fps", "frames", "codec", "std"}`` (std: pixel
    standard deviation of each frame, an array)."""
    import imageio_ffmpeg
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    std = [np.frombuffer(fr, np.uint8).std() for fr in gen]
    return {"width": w, "height": h, "fps": meta.get("fps"), "codec": meta.get("codec"),
            "frames": len(std), "std": np.asarray(std)}
