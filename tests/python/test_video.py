"""mpic.sim.video: offscreen MP4 of a short closed-loop run, and argument checks."""
import os

import numpy as np
import pytest

pytest.importorskip("imageio_ffmpeg")
from mpic.sim import Simulation
from mpic.references import default_task_reference
from mpic.cli.simulate import main as simulate_main
from mpic.sim.video import VideoRecorder, check_video_path, offscreen_gl_context, read_video_info  # noqa: E402


@pytest.fixture(scope="module")
def gl():
    try:
        ctx = offscreen_gl_context(64, 64)
    except RuntimeError as e:
        pytest.skip(f"offscreen OpenGL unavailable: {e}")
    ctx.free()


def test_short_render_frames_size_not_blank(gl, tmp_path):
    path = tmp_path / "run.mp4"
    calls = []
    rec = VideoRecorder(path, fps=20, width=320, height=240, title="test",
                        bounds=[("p_x", "min", -0.006), ("v_y", "max", 0.02), ("speed", "max", 0.25)],
                        callback=lambda sim, k: calls.append(k))
    sim = Simulation("ic", lambda s: default_task_reference(s.p0), duration=1.5, callback=rec)
    with rec:
        sim.run()
    assert len(calls) == 750                 # the wrapped callback saw every step
    assert rec.frames == 30
    info = read_video_info(path)
    assert info["codec"] == "h264"
    assert (info["width"], info["height"], info["frames"]) == (320, 240, 30)
    assert info["fps"] == pytest.approx(20)
    assert info["std"].min() > 10            # every frame has content
    rec.close()                              # idempotent


def test_cli_video(gl, tmp_path):
    path = tmp_path / "cli.mp4"
    assert simulate_main(["--controller", "ic", "--duration", "0.5", "--quiet",
                          "--video", str(path)]) == 0
    assert read_video_info(path)["frames"] == 15


@pytest.mark.parametrize("kw, match", [
    (dict(path="x.avi"), r"path='x\.avi'.*\.mp4"),
    (dict(path=""), "path=''"),
    (dict(path="/nonexistent_dir_mpic/v.mp4"), "path=.*does not exist"),
    (dict(fps=0), "fps=0"),
    (dict(fps=float("nan")), "fps=nan"),
    (dict(fps="fast"), "fps='fast'"),
    (dict(width=641), "width=641"),
    (dict(height=10), "height=10"),
    (dict(crf=99), "crf=99"),
    (dict(bounds=[("p_w", "min", 0)]), r"bounds\[0\]: signal 'p_w'"),
    (dict(bounds=[("p_x", "lower", 0)]), r"bounds\[0\]: kind 'lower'"),
    (dict(bounds=[("p_x", "min", float("inf"))]), r"bounds\[0\]: value inf"),
    (dict(callback=3), "callback=3"),
    (dict(camera={"zoom": 2}), "camera: unknown keys"),
])
def test_bad_arguments(tmp_path, kw, match):
    args = dict(path=tmp_path / "v.mp4", **{k: v for k, v in kw.items() if k != "path"})
    if "path" in kw:
        args["path"] = kw["path"]
    with pytest.raises(ValueError, match=match):
        VideoRecorder(**args)


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write to read-only directories")
def test_unwritable_dir(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(ValueError, match="not writable"):
            check_video_path(d / "v.mp4", "--video")
    finally:
        d.chmod(0o700)


def test_unwritable_dir_any_user(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "access", lambda p, mode: False)
    with pytest.raises(ValueError, match=r"--video=.*not writable"):
        check_video_path(tmp_path / "v.mp4", "--video")


def test_cli_bad_video_path(capsys, tmp_path):
    assert simulate_main(["--duration", "0.1", "--quiet", "--video", str(tmp_path / "v.gif")]) == 2
    assert "--video=" in capsys.readouterr().err
