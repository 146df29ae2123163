"""``mpic simulate --viewer``: the interactive 3D window of a running simulation (MuJoCo's own
viewer, ``mujoco.viewer.launch_passive``), paced to real time.

Drawn over the scene: the reference path (green), the tool trace (orange, red while a bound is
violated), the position bounds as translucent red walls, the reference point, and a text panel
(time, controller, status, solve time, each bound with its live value, the push, the F/T force).

Mouse: double-click a body to select it, then Ctrl + right-drag pulls it (MuJoCo's
perturbation).  The pull is a spring force (:data:`PULL_STIFFNESS`, at most :data:`PULL_MAX`)
from the grabbed point to the mouse, applied to the simulation by
:meth:`mpic.viz.interactive.InteractiveRun.push`: on the tool the F/T sensor measures it (you
feel the impedance), on a link it is a contact the sensor does not see.

Keys: space pause/resume, ``-`` / ``=`` slower / faster (slow motion down to 1/16), backspace
reset, enter IC <-> MPIC at the next tick boundary.

Without a display (no ``DISPLAY`` / ``WAYLAND_DISPLAY``, or a window cannot be opened),
:func:`open_viewer` raises :class:`NoDisplay`; the command then falls back to the page
(:mod:`mpic.viz.page`), or prints one line and exits 2.
"""
from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from mpic.viz.interactive import InteractiveRun

__all__ = ["NoDisplay", "PULL_MAX", "PULL_STIFFNESS", "WindowViewer", "has_display",
           "DEFAULT_VIEW"]

PULL_STIFFNESS = 300.0      # [N/m] of the mouse spring
PULL_MAX = 60.0             # [N]
#: the free camera: the work area from the front right, looking down
DEFAULT_VIEW = dict(lookat=(0.55, 0.0, 0.2), distance=1.3, azimuth=-150.0, elevation=-40.0)

KEY_SPACE, KEY_MINUS, KEY_EQUAL, KEY_ENTER, KEY_BACKSPACE = 32, 45, 61, 257, 259


class NoDisplay(RuntimeError):
    """No window can be opened here."""


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def add_decorations(scn: mujoco.MjvScene, items) -> int:
    """Append the (kind, data, rgba) items of :meth:`InteractiveRun.decorations` to scn (up to its
    maxgeom); returns how many were added."""
    n0 = scn.ngeom
    eye = np.eye(3).reshape(-1)
    for kind, data, rgba in items:
        if scn.ngeom >= scn.maxgeom:
            break
        g = scn.geoms[scn.ngeom]
        rgba = np.asarray(rgba, np.float32)
        if kind == "line":
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), eye, rgba)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 3.0, np.asarray(data[0], float),
                                 np.asarray(data[1], float))
        elif kind == "box":
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.asarray(data[1], float),
                                np.asarray(data[0], float), eye, rgba)
        elif kind == "sphere":
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([data[1], 0, 0], float),
                                np.asarray(data[0], float), eye, rgba)
        else:
            continue
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1
    return scn.ngeom - n0


class WindowViewer:
    """MuJoCo's passive viewer on an :class:`InteractiveRun`.

    ``run()`` loops until the window is closed (or ``max_frames`` frames, or ``duration``
    simulated seconds); ``on_frame(viewer, k)`` is called after each frame (tests, screenshots).
    """

    def __init__(self, run: InteractiveRun, *, show_ui: bool = False, view: dict | None = None):
        if not has_display():
            raise NoDisplay("no display (DISPLAY / WAYLAND_DISPLAY unset)")
        self.ir = run
        self.model = run.sims["mpic"].model
        self.data = mujoco.MjData(self.model)
        self.show_ui = bool(show_ui)
        self.view = dict(DEFAULT_VIEW, **(view or {}))
        self.keys = []
        self.handle = None
        self.frames = 0

    def _key(self, code: int) -> None:
        self.keys.append(int(code))

    def handle_key(self, code: int) -> None:
        ir = self.ir
        if code == KEY_SPACE:
            ir.toggle_pause()
        elif code == KEY_MINUS:
            ir.set_speed(max(1 / 16, ir.speed / 2))
        elif code == KEY_EQUAL:
            ir.set_speed(min(1.0, ir.speed * 2))
        elif code == KEY_BACKSPACE:
            ir.reset()
        elif code == KEY_ENTER:
            ir.switch()

    def _mouse_push(self) -> None:
        h, ir = self.handle, self.ir
        p = h.perturb
        if p.active and p.select > 0:
            d = ir.sim.data
            b = int(p.select)
            local = np.array(p.localpos, float)
            x = d.xpos[b] + d.xmat[b].reshape(3, 3) @ local
            F = PULL_STIFFNESS * (np.array(p.refpos, float) - x)
            n = np.linalg.norm(F)
            if n > PULL_MAX:
                F *= PULL_MAX / n
            ir.push(b, F, local)
        elif getattr(self, "_mouse_pushing", False):
            ir.push(None)
        self._mouse_pushing = bool(p.active and p.select > 0)

    def open(self):
        import threading

        import mujoco.viewer
        self.model.vis.quality.shadowsize = 0       # software GL: shadows cost most of a frame
        before = set(threading.enumerate())
        try:
            self.handle = mujoco.viewer.launch_passive(self.model, self.data, key_callback=self._key,
                                                       show_left_ui=self.show_ui,
                                                       show_right_ui=self.show_ui)
        except Exception as e:  # noqa: BLE001 - GLFW's reason
            raise NoDisplay(f"cannot open a window: {type(e).__name__}: {e}") from None
        self._threads = [t for t in threading.enumerate() if t not in before]   # the window's
        c = self.handle.cam
        c.type = mujoco.mjtCamera.mjCAMERA_FREE
        c.lookat[:] = self.view["lookat"]
        c.distance, c.azimuth, c.elevation = (self.view["distance"], self.view["azimuth"],
                                              self.view["elevation"])
        return self

    def frame(self) -> None:
        """One frame: keys, the mouse push, a chunk of the simulation, the drawing, pacing."""
        h, ir = self.handle, self.ir
        while self.keys:
            self.handle_key(self.keys.pop(0))
        self._mouse_push()
        ir.step()
        ir.catch_up()
        s = ir.sim
        self.data.qpos[:] = s.data.qpos
        self.data.qvel[:] = s.data.qvel
        self.data.time = s.data.time
        mujoco.mj_forward(self.model, self.data)
        with h.lock():
            h.user_scn.ngeom = 0
            add_decorations(h.user_scn, ir.decorations())
        lines = ir.text_lines()
        h.set_texts([(mujoco.mjtFontScale.mjFONTSCALE_100, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                      "\n".join(t for t, _ in lines), None)])
        h.sync()
        self.frames += 1
        ir.pace()

    def run(self, max_frames: int | None = None, duration: float | None = None, on_frame=None) -> int:
        if self.handle is None:
            self.open()
        try:
            while self.handle.is_running():
                self.frame()
                if on_frame is not None:
                    on_frame(self, self.frames)
                if max_frames is not None and self.frames >= max_frames:
                    break
                if duration is not None and self.ir.t >= duration:
                    break
        finally:
            self.close()
        return self.frames

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()
            self.handle = None
            for t in getattr(self, "_threads", []):   # the window's thread ends before we do
                t.join(timeout=10.0)


def project_points(model, data, cam: mujoco.MjvCamera, width: int, height: int, points) -> np.ndarray:
    """Pixel coordinates (x right, y down; (K, 2)) of world points in a width x height view of
    the camera cam (the projection mjr_render uses: the scene's OpenGL camera, its frustum
    stretched to the viewport's aspect ratio)."""
    scn = mujoco.MjvScene(model, maxgeom=model.ngeom + 10)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), mujoco.MjvPerturb(), cam,
                           mujoco.mjtCatBit.mjCAT_ALL, scn)
    c0, c1 = scn.camera[0], scn.camera[1]
    pos = (np.array(c0.pos) + np.array(c1.pos)) / 2
    fwd, up = np.array(c0.forward, float), np.array(c0.up, float)
    right = np.cross(fwd, up)
    half_h = (c0.frustum_top - c0.frustum_bottom) / 2
    cy = (c0.frustum_top + c0.frustum_bottom) / 2
    half_w = half_h * width / height
    out = []
    for X in np.atleast_2d(np.asarray(points, float)):
        v = X - pos
        z = np.dot(v, fwd)
        u = np.dot(v, right) * c0.frustum_near / z - c0.frustum_center
        w = np.dot(v, up) * c0.frustum_near / z - cy
        out.append(((u / half_w + 1) * width / 2, (1 - w / half_h) * height / 2))
    return np.array(out)
