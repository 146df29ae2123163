"""The viewer as a page on 127.0.0.1, for machines without a display: ``mpic simulate --viewer``
falls back to it.  The simulation runs in the command's main thread (paced to real time, as the
window); a small HTTP server thread serves:

=================  ==========================================================================
``GET /``          the page: the rendered scene (refreshed as fast as the browser takes
                   frames), the text panel, the key help
``GET /frame.jpg`` the latest frame (MuJoCo offscreen rendering, EGL or OSMesa) with the
                   reference path, the tool trace, the bound walls and the text panel drawn in
``GET /state``     JSON: t, controller, paused, speed, text lines, frames
``POST /key``      ``{"key": " "|"-"|"="|"Backspace"|"Enter"}``: the window's keys
``POST /push``     ``{"x": .., "y": .., "phase": "down"|"move"|"up"}`` (pixels of the frame):
                   a drag from a body pulls it with the window's mouse spring; or
                   ``{"body": NAME, "force": [fx, fy, fz]}`` (N, world axes; [0, 0, 0] lets go)
=================  ==========================================================================

The server binds 127.0.0.1 only.  It changes nothing but what the window's keys and mouse do.
"""
from __future__ import annotations

import io
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import mujoco
import numpy as np

from mpic.viz.interactive import InteractiveRun
from mpic.viz.viewer import (DEFAULT_VIEW, KEY_BACKSPACE, KEY_ENTER, KEY_EQUAL, KEY_MINUS,
                             KEY_SPACE, PULL_MAX, PULL_STIFFNESS, add_decorations)

__all__ = ["NoPage", "PageViewer"]

_KEYS = {" ": KEY_SPACE, "-": KEY_MINUS, "=": KEY_EQUAL, "Backspace": KEY_BACKSPACE,
         "Enter": KEY_ENTER}

_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><title>mpic viewer</title>
<style>body{background:#111;color:#ddd;font:14px monospace;margin:8px}
#f{border:1px solid #444;cursor:crosshair;user-select:none}
pre{margin:6px 0}.bad{color:#f55}</style></head>
<body><img id="f" src="/frame.jpg" width="%W%" height="%H%" draggable="false">
<pre id="panel">starting...</pre>
<div>keys: space pause, - / = slower / faster, backspace reset, enter IC/MPIC;
drag a body with the mouse to push it (the tool: the F/T sensor measures it)</div>
<script>
const img = document.getElementById('f');
function next(){ img.src = '/frame.jpg?' + Date.now(); }
img.onload = () => setTimeout(next, 30);
img.onerror = () => setTimeout(next, 500);
async function state(){
  try { const s = await (await fetch('/state')).json();
        document.getElementById('panel').innerHTML = s.lines.map(
          l => l[1] ? '<span class="bad">' + l[0] + '</span>' : l[0]).join('\\n'); } catch(e) {}
  setTimeout(state, 200); }
state();
function post(u, o){ return fetch(u, {method:'POST', body: JSON.stringify(o)}); }
document.addEventListener('keydown', e => {
  if ([' ', '-', '=', 'Backspace', 'Enter'].includes(e.key)) { e.preventDefault(); post('/key', {key: e.key}); } });
let down = false;
function xy(e){ const r = img.getBoundingClientRect();
  return {x: (e.clientX - r.left) * img.naturalWidth / r.width, y: (e.clientY - r.top) * img.naturalHeight / r.height}; }
img.addEventListener('mousedown', e => { down = true; post('/push', Object.assign(xy(e), {phase: 'down'})); });
window.addEventListener('mousemove', e => { if (down) post('/push', Object.assign(xy(e), {phase: 'move'})); });
window.addEventListener('mouseup', e => { if (down) { down = false; post('/push', {phase: 'up'}); } });
</script></body></html>
"""


class NoPage(RuntimeError):
    """No offscreen rendering or no port to serve the page."""


class PageViewer:
    """The interactive run served as a page; ``run()`` loops until ``close()`` / Ctrl-C, the
    ``duration`` or ``max_frames`` simulation chunks.  Frames are rendered at most ``max_fps``
    times a wall second (offscreen software rendering costs tens of ms a frame)."""

    def __init__(self, run: InteractiveRun, *, port: int = 8780, width: int = 480, height: int = 360,
                 view: dict | None = None, max_fps: float = 12.0):
        self.ir = run
        self.port = int(port)
        self.width, self.height = int(width), int(height)
        self.view = dict(DEFAULT_VIEW, **(view or {}))
        self.frames = 0                # frames rendered
        self.chunks = 0                # simulation chunks stepped
        self.max_fps = float(max_fps)
        self._last_render = 0.0
        self.keys = []
        self.jpeg = b""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._drag = None            # (body, local point, depth plane point)
        self._server = None

    # ------------------------------------------------------------------ setup
    def open(self):
        from mpic.sim.video import offscreen_gl_context
        m = self.ir.sims["mpic"].model
        self.model = m
        self.data = mujoco.MjData(m)
        g = m.vis.global_
        g.offwidth, g.offheight = max(g.offwidth, self.width), max(g.offheight, self.height)
        try:
            self._gl = offscreen_gl_context(self.width, self.height)
        except RuntimeError as e:
            raise NoPage(str(e)) from None
        self._con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._cam.lookat[:] = self.view["lookat"]
        self._cam.distance, self._cam.azimuth, self._cam.elevation = (
            self.view["distance"], self.view["azimuth"], self.view["elevation"])
        self._scn = mujoco.MjvScene(m, maxgeom=m.ngeom + 8000)
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        viewer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):
                return None

            def _send(self, code, body, ctype):
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self):
                path = self.path.split("?")[0]
                if path == "/":
                    html = _HTML.replace("%W%", str(viewer.width)).replace("%H%", str(viewer.height))
                    self._send(200, html.encode(), "text/html; charset=utf-8")
                elif path == "/frame.jpg":
                    with viewer._lock:
                        body = viewer.jpeg
                    self._send(200 if body else 503, body, "image/jpeg")
                elif path == "/state":
                    self._send(200, json.dumps(viewer.state()).encode(), "application/json")
                else:
                    self._send(404, b"not found", "text/plain")

            def do_POST(self):
                n = int(self.headers.get("Content-Length") or 0)
                try:
                    msg = json.loads(self.rfile.read(n) or b"{}")
                    path = self.path.split("?")[0]
                    if path == "/key" and msg.get("key") in _KEYS:
                        with viewer._lock:
                            viewer.keys.append(_KEYS[msg["key"]])
                    elif path == "/push":
                        with viewer._lock:
                            viewer.keys.append(("push", msg))
                    else:
                        raise ValueError("unknown request")
                except (ValueError, TypeError, KeyError) as e:
                    self._send(400, str(e).encode(), "text/plain")
                    return
                self._send(200, b"ok", "text/plain")

        try:
            self._server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        except OSError as e:
            raise NoPage(f"cannot serve 127.0.0.1:{self.port}: {e}") from None
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever, name="mpic-page",
                                        daemon=True)
        self._thread.start()
        return self

    # ------------------------------------------------------------------ requests
    def state(self) -> dict:
        ir = self.ir
        return {"t": ir.t, "controller": ir.kind, "paused": ir.paused, "speed": ir.speed,
                "frames": self.frames, "lines": ir.text_lines()}

    def _pick(self, x, y):
        """(body id, world point) under pixel (x, y) of the frame, or (None, None)."""
        sel = np.zeros(3)
        geom, flex, skin = np.array([-1], np.int32), np.array([-1], np.int32), np.array([-1], np.int32)
        aspect = self.width / self.height
        body = mujoco.mjv_select(self.model, self.data, self._opt, aspect, x / self.width,
                                 1.0 - y / self.height, self._scn, sel, geom, flex, skin)
        return (int(body), sel) if body > 0 else (None, None)

    def _ray_point(self, x, y, plane_point):
        """The point under pixel (x, y) on the plane through plane_point facing the camera."""
        cam = self._scn.camera[0]
        pos, fwd, up = (np.array(cam.pos, float), np.array(cam.forward, float), np.array(cam.up, float))
        right = np.cross(fwd, up)
        half_h = (cam.frustum_top - cam.frustum_bottom) / 2
        cy = (cam.frustum_top + cam.frustum_bottom) / 2
        half_w = half_h * self.width / self.height
        u = (2 * x / self.width - 1) * half_w + cam.frustum_center
        v = (1 - 2 * y / self.height) * half_h + cy
        ray = fwd * cam.frustum_near + right * u + up * v
        depth = np.dot(plane_point - pos, fwd)
        return pos + ray * depth / np.dot(ray, fwd)

    def _handle(self, item) -> None:
        ir = self.ir
        if not isinstance(item, tuple):
            {KEY_SPACE: ir.toggle_pause, KEY_MINUS: lambda: ir.set_speed(max(1 / 16, ir.speed / 2)),
             KEY_EQUAL: lambda: ir.set_speed(min(1.0, ir.speed * 2)), KEY_BACKSPACE: ir.reset,
             KEY_ENTER: ir.switch}[item]()
            return
        msg = item[1]
        if "body" in msg:
            F = msg.get("force", [0, 0, 0])
            ir.push(None if not np.any(F) else str(msg["body"]), F if np.any(F) else None)
            return
        phase = msg.get("phase")
        if phase == "up":
            self._drag = None
            ir.push(None)
        elif phase == "down":
            b, p = self._pick(float(msg["x"]), float(msg["y"]))
            if b is not None:
                d = ir.sim.data
                local = d.xmat[b].reshape(3, 3).T @ (p - d.xpos[b])
                self._drag = (b, local, p.copy())
        elif phase == "move" and self._drag is not None:
            b, local, p0 = self._drag
            target = self._ray_point(float(msg["x"]), float(msg["y"]), p0)
            d = ir.sim.data
            x = d.xpos[b] + d.xmat[b].reshape(3, 3) @ local
            F = PULL_STIFFNESS * (target - x)
            n = np.linalg.norm(F)
            if n > PULL_MAX:
                F *= PULL_MAX / n
            ir.push(b, F, local)

    # ------------------------------------------------------------------ frames
    def render(self) -> None:
        from PIL import Image
        ir = self.ir
        s = ir.sim
        self.data.qpos[:] = s.data.qpos
        self.data.qvel[:] = s.data.qvel
        mujoco.mj_forward(self.model, self.data)
        mujoco.mjv_updateScene(self.model, self.data, self._opt, self._pert, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        add_decorations(self._scn, ir.decorations())
        mujoco.mjr_render(self._rect, self._scn, self._con)
        lines = ir.text_lines()
        mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                           self._rect, "\n".join(t for t, _ in lines), "", self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        buf = io.BytesIO()
        Image.fromarray(self._rgb[::-1]).save(buf, format="JPEG", quality=85)
        with self._lock:
            self.jpeg = buf.getvalue()

    def frame(self) -> None:
        with self._lock:
            items, self.keys = self.keys, []
        for it in items:
            self._handle(it)
        self.ir.step()
        self.ir.catch_up()
        now = time.perf_counter()
        if now - self._last_render >= 1.0 / self.max_fps or not self.frames:
            self.render()                 # software rendering is slow: at most max_fps
            self._last_render = now
            self.frames += 1
        self.chunks += 1
        self.ir.pace()

    def run(self, max_frames: int | None = None, duration: float | None = None, on_frame=None) -> int:
        while not self._stop.is_set():
            self.frame()
            if on_frame is not None:
                on_frame(self, self.frames)
            if max_frames is not None and self.chunks >= max_frames:
                break
            if duration is not None and self.ir.t >= duration:
                break
        return self.frames

    def close(self) -> None:
        self._stop.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None
        con = getattr(self, "_con", None)
        if con is not None:
            self._gl.make_current()
            con.free()
            self._con = None
        gl = getattr(self, "_gl", None)
        if gl is not None:
            gl.free()
            self._gl = None
