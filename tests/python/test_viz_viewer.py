"""The interactive viewer (mpic.viz.interactive, .viewer, .page).

* The mouse push through its API: a push on the tool is what the simulated F/T sensor logs
  (the wrench the tool exerts is minus the push, within the sensor's noise); a push on a link
  moves the arm but the sensor does not see it.
* Pause, slow motion, reset and the IC/MPIC switch at a tick boundary (one continuous log).
* MuJoCo's window under a virtual display (Xvfb): a screenshot (xwd) shows the position bound
  as a red wall where the camera projects it, and not when the run has no bound.
* The page (no display): headless Chromium loads it; its screenshot shows the wall the same
  way, the text panel lists the bound, and a key sent by the page switches the controller.
* Neither a display nor offscreen rendering: one line and exit code 2."""
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from mpic.viz.interactive import InteractiveRun

BOUND_X = -0.006


def _limits():
    from mpic import _core
    L = _core.Limits(6)
    lo = np.full(6, -np.inf)
    lo[0] = BOUND_X
    L.position_min = lo
    return L


def _factory(bounded=True, seed=1):
    from mpic.references import default_task_reference
    from mpic.sim.simulation import Simulation

    def make(kind):
        return Simulation(kind, lambda s: default_task_reference(s.p0, 0.02), duration=10.0,
                          seed=seed, limits=_limits() if (kind == "mpic" and bounded) else None)
    return make


def _free_factory(seed=2):
    """IC and MPIC holding the start pose in free space (no table, no obstacle)."""
    from mpic.sim.scene import build_scene
    from mpic.sim.simulation import Simulation

    def make(kind):
        return Simulation(kind, None, duration=10.0, seed=seed,
                          model=build_scene(obstacle=None, table=False))
    return make


def test_push_on_the_tool_is_measured_on_a_link_it_is_not():
    rng = np.random.default_rng(7)
    ir = InteractiveRun(_free_factory(), "ic")
    for _ in range(15):
        ir.step()
    quiet = ir.log()
    f_quiet = quiet.block("f")[-100:]
    noise = f_quiet.std(axis=0)
    d = rng.normal(size=3)
    F = 12.0 * d / np.linalg.norm(d)
    ir.push(ir.ft_body, F)
    for _ in range(40):                    # about 0.67 s: the tool settles against the push
        ir.step()
    log = ir.log()
    f = log.block("f")[-100:].mean(axis=0)
    # the wrench the tool exerts on the environment is minus the push; tolerance: 4 sigma of
    # the noise of a 100-sample mean, plus 2 % of the push for the settling still going on
    tol = 4 * noise / np.sqrt(100) + 0.02 * np.abs(F).max()
    assert np.all(np.abs(f + F) <= tol), (f, -F, tol)
    # a push on a link: the arm moves, the sensor sees nothing
    ir.push(None)
    for _ in range(30):
        ir.step()
    q0 = ir.log().block("q")[-1]
    ir.push("link4", [0.0, 15.0, 0.0])
    for _ in range(30):
        ir.step()
    log = ir.log()
    assert np.abs(log.block("q")[-1] - q0).max() > 1e-3
    f_link = log.block("f")[-60:].mean(axis=0)
    assert np.all(np.abs(f_link) <= 4 * noise / np.sqrt(60) + 0.1), f_link
    assert "push on link4: 15.0 N (a contact the sensor does not see)" in \
        [t for t, _ in ir.text_lines()]


def test_switch_pause_slow_motion_reset():
    ir = InteractiveRun(_factory(), "mpic")
    for _ in range(5):
        ir.step()
    ir.switch()
    for _ in range(5):
        ir.step()
    log = ir.log()
    assert [k for _, k in ir.controllers] == ["mpic", "ic"]
    r = ir.controllers[1][0]
    assert r == 5 * ir.ticks
    # one continuous log across the switch: times step by dt, the tool does not jump
    np.testing.assert_allclose(np.diff(log.t), ir.dt, atol=1e-12)
    dp = np.linalg.norm(np.diff(log.block("p"), axis=0), axis=1)
    assert dp[r - 1] < 5 * np.median(dp) + 1e-6
    assert any("controller: IC" in t for t, _ in ir.text_lines())
    t = ir.t
    ir.pause()
    assert ir.step() is None and ir.t == t
    assert any("paused" in s for s, _ in ir.text_lines())
    ir.resume()
    ir.set_speed(0.25)
    w = time.perf_counter()
    ir.step()
    ir.pace()
    assert time.perf_counter() - w >= 0.9 * ir.ticks * ir.dt / 0.25
    with pytest.raises(ValueError, match="speed"):
        ir.set_speed(2.0)
    ir.reset()
    assert ir.t == 0.0
    np.testing.assert_allclose(ir.sim.data.qpos, ir._init[ir.kind][0])
    ir.step()
    assert ir.log().t[-1] == pytest.approx((ir.ticks - 1) * ir.dt)


# --------------------------------------------------------------------------- screenshots
def _wall_points(ir):
    """World points spread over the wall's face (away from its centre, where the arm is)."""
    (c, h), = ir.walls()
    return [c + np.array([0.0, sy * h[1], sz * h[2]]) for sy in (-0.6, -0.4, 0.4, 0.6)
            for sz in (-0.3, 0.0, 0.3)]


def _redness(img, px):
    """Mean red chromaticity r / (r + g + b) in a 3x3 patch around each pixel (x, y): the
    table is about 0.42, the wall's red over it about 0.57."""
    out = []
    for x, y in px:
        x, y = int(round(x)), int(round(y))
        p = img[max(0, y - 1):y + 2, max(0, x - 1):x + 2].astype(float)
        out.append(float((p[..., 0] / (p.sum(axis=-1) + 1.0)).mean()) if p.size else np.nan)
    return np.array(out)


def _read_xwd(data: bytes) -> np.ndarray:
    """RGB (H, W, 3) of an xwd dump of a 24-bit TrueColor screen (24 or 32 bits per pixel,
    masks 0xff0000, 0xff00, 0xff)."""
    hdr = np.frombuffer(data[:100], ">u4")
    header_size, width, height = int(hdr[0]), int(hdr[4]), int(hdr[5])
    byte_order, bpp, bpl = int(hdr[7]), int(hdr[11]), int(hdr[12])
    ncolors = int(hdr[19])
    assert bpp in (24, 32) and int(hdr[14]) == 0xFF0000 and int(hdr[16]) == 0xFF, hdr[:20]
    off = header_size + 12 * ncolors
    raw = np.frombuffer(data[off:off + bpl * height], np.uint8).reshape(height, bpl)
    k = bpp // 8
    px = raw[:, :width * k].reshape(height, width, k)
    # LSBFirst (0): the bytes of 0x00RRGGBB are B G R (0); MSBFirst: (0) R G B
    rgb = px[..., [2, 1, 0]] if byte_order == 0 else px[..., k - 3:]
    return np.ascontiguousarray(rgb)


@pytest.fixture(scope="module")
def xvfb():
    if not shutil.which("Xvfb") or not shutil.which("xwd"):
        pytest.skip("Xvfb or xwd not installed (scripts/setup.sh installs them where apt-get works)")
    disp = f":{150 + os.getpid() % 100}"
    proc = subprocess.Popen(["Xvfb", disp, "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sock = f"/tmp/.X11-unix/X{disp[1:]}"          # the display is up once its socket is there
    end = time.monotonic() + 20
    while not os.path.exists(sock) and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    if proc.poll() is not None or not os.path.exists(sock):
        pytest.skip("Xvfb did not start")
    yield disp
    proc.terminate()
    proc.wait(timeout=10)


_WINDOW_SCRIPT = r"""
import json, subprocess, sys
import numpy as np
sys.path.insert(0, sys.argv[3])
from test_viz_viewer import _factory, _wall_points
from mpic.viz.interactive import InteractiveRun
from mpic.viz.viewer import WindowViewer, project_points
ir = InteractiveRun(_factory(bounded=sys.argv[1] == "1"), "mpic",
                    bounds=[("p_x", "min", -0.006)] if sys.argv[1] == "1" else [])
v = WindowViewer(ir).open()
out = {}
def shot(vw, k):
    if k == 12:
        vp = vw.handle.viewport
        pts = _wall_points(InteractiveRun(_factory(), "mpic"))
        out["px"] = project_points(vw.model, vw.data, vw.handle.cam, vp.width, vp.height, pts).tolist()
        out["viewport"] = [vp.width, vp.height]
        with open(sys.argv[2], "wb") as fh:
            subprocess.run(["xwd", "-root", "-silent"], stdout=fh, check=True)
v.run(max_frames=13, on_frame=shot)
print(json.dumps(out))
"""


def test_window_shows_the_bound_wall(xvfb, tmp_path):
    env = dict(os.environ, DISPLAY=xvfb)
    env.pop("WAYLAND_DISPLAY", None)
    env.pop("MUJOCO_GL", None)
    res = {}
    for b in ("1", "0"):
        r = subprocess.run([sys.executable, "-c", _WINDOW_SCRIPT, b, str(tmp_path / f"w{b}.xwd"),
                            os.path.dirname(__file__)], env=env, capture_output=True, text=True,
                           timeout=180)
        if r.returncode != 0 and "cannot open a window" in r.stderr:
            pytest.skip("no OpenGL window under Xvfb: " + r.stderr.strip().splitlines()[-1])
        assert r.returncode == 0, r.stderr[-3000:]
        res[b] = (json.loads(r.stdout.strip().splitlines()[-1]), _read_xwd((tmp_path / f"w{b}.xwd").read_bytes()))
    (info, with_wall), (_, without) = res["1"], res["0"]
    w, h = info["viewport"]
    px = np.array(info["px"])
    assert np.all((px[:, 0] > 0) & (px[:, 0] < w) & (px[:, 1] > 0) & (px[:, 1] < h)), px
    # the window sits at the screen's top left (no window manager)
    red1, red0 = _redness(with_wall, px), _redness(without, px)
    # most of the points (the obstacle and the tool hide a few) are redder with the wall
    assert np.count_nonzero(red1 > red0 + 0.08) >= 2 / 3 * len(px), (red1, red0)
    # and the rest of the view is the same scene: the table far from the wall did not change
    far = np.array([[0.3 * w, 0.85 * h]])
    assert abs(_redness(with_wall, far)[0] - _redness(without, far)[0]) < 0.02
    from PIL import Image
    Image.fromarray(with_wall[:h, :w]).save(tmp_path / "window.png")


def test_page_in_headless_chromium(tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        pytest.skip("chromium not installed")
    from mpic.viz.page import NoPage, PageViewer
    from mpic.viz.viewer import project_points
    ir = InteractiveRun(_factory(), "mpic")
    try:
        page = PageViewer(ir, port=0).open()
    except NoPage as e:
        pytest.skip(f"no offscreen rendering: {e}")
    url = f"http://127.0.0.1:{page.port}/"
    shot = tmp_path / "page.png"
    args = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
            "--window-size=500,520", "--virtual-time-budget=4000"]
    procs = [subprocess.Popen(args + [f"--screenshot={shot}", url], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL),
             subprocess.Popen(args + ["--dump-dom", url], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)]
    try:
        # until both browsers are done (their own virtual-time budget ends them), at most 120 s
        # of wall time: a frame count would end first on a loaded machine, before the screenshot
        t_end = time.monotonic() + 120.0
        page.run(on_frame=lambda p, k: p._stop.set() if all(x.poll() is not None for x in procs)
                 or time.monotonic() > t_end else None)
        dom = procs[1].communicate(timeout=60)[0]
        assert shot.exists(), "chromium wrote no screenshot within 120 s"
        px = project_points(page.model, page.data, page._cam, page.width, page.height,
                            _wall_points(ir))
        # a key through the page's API: IC from the next tick boundary
        req = urllib.request.Request(url + "key", data=json.dumps({"key": "Enter"}).encode(), method="POST")
        assert urllib.request.urlopen(req, timeout=10).status == 200
        page._stop.clear()
        page.run(max_frames=page.chunks + 3)
        state = json.loads(urllib.request.urlopen(url + "state", timeout=10).read())
    finally:
        page.close()
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert state["controller"] == "ic"
    assert "p_x &gt;= -6.0 mm" in dom or "p_x >= -6.0 mm" in dom
    assert "controller: MPIC" in dom
    from PIL import Image
    img = np.asarray(Image.open(shot).convert("RGB"))
    # the frame sits at the page's top left: 8 px margin + 1 px border
    red = _redness(img, px + 9)
    # the same points on an image without the wall: the page's own frame rendered without bounds
    ir0 = InteractiveRun(_factory(bounded=False), "mpic", bounds=[])
    page0 = PageViewer(ir0, port=0).open()
    try:
        page0.run(max_frames=5)
        base = np.asarray(Image.open(__import__("io").BytesIO(page0.jpeg)).convert("RGB"))
    finally:
        page0.close()
    red0 = _redness(base, px)
    assert np.count_nonzero(red > red0 + 0.08) >= 2 / 3 * len(px), (red, red0)


def test_no_display_and_no_rendering_is_one_line_and_exit_2(monkeypatch, capsys):
    import mpic.viz.page as page
    import mpic.viz.viewer as viewer
    from mpic.cli import main
    monkeypatch.setattr(viewer, "has_display", lambda: False)

    def no_gl(self):
        raise page.NoPage("no offscreen OpenGL context")
    monkeypatch.setattr(page.PageViewer, "open", no_gl)
    rc = main(["simulate", "--viewer", "--duration", "0.1", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "--viewer: no display, and no page either" in err[0]


def test_reproduce_viewer_case_checks(monkeypatch, capsys):
    import mpic.viz.page as page
    import mpic.viz.viewer as viewer
    from mpic.cli import main
    assert main(["reproduce", "--viewer", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown case" in err[0] and "position" in err[0]
    monkeypatch.setattr(viewer, "has_display", lambda: False)

    def no_gl(self):
        raise page.NoPage("no offscreen OpenGL context")
    monkeypatch.setattr(page.PageViewer, "open", no_gl)
    assert main(["reproduce", "--viewer", "position"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no page either" in err[0]
