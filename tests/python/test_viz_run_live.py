"""``mpic run --robot iiwa --live`` against ``mpic fri-sim`` (two processes on loopback): a
WebSocket client (the ``websockets`` library, speaking the Foxglove SDK protocol) subscribes while
the robot runs, and every message is checked against the driver's CSV log: one per row and in
order, the timestamps (robot time of the row, on one offset), the measured wrench, the status
and solve time, the reference, the joint states, and the frame tree (MuJoCo's kinematics of the
iiwa model) composed to the logged tool position (Pinocchio's).  The stream's client sends a
command on the stream too: the run does not see it (the server advertises no capability)."""
from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from ready import start_until

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("foxglove_schemas_protobuf")

PY = sys.executable
DURATION = 1.0
SUBPROTOCOL = "foxglove.sdk.v1"
#: both processes at SCHED_FIFO when allowed (root), as test_iiwa_fri runs them: the machine may be shared
RT = ["--rt-priority", "20"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []
TOPICS = ["/wrench/measured", "/controller/status", "/reference", "/joint_states", "/tf", "/bounds"]


def _free(kind):
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _read_csv(path):
    import csv
    with open(path) as f:
        r = csv.reader(f)
        head = next(r)
        rows = np.array([[float(x) for x in row] for row in r]).reshape(-1, len(head))
    return {c: rows[:, i] for i, c in enumerate(head)}, rows


def _quat_mat(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect
    tmp = tmp_path_factory.mktemp("run_live")
    fri_port, ws_port = _free(socket.SOCK_DGRAM), _free(socket.SOCK_STREAM)
    out = tmp / "run.csv"
    # the stream is up once the driver says so, and the robot stand-in starts only once the client
    # is connected (a fixed sleep raced here on a loaded machine: the stand-in ran its whole
    # session into a port the driver did not listen on yet, and the driver logged no row)
    drv, d_head = start_until([PY, "-m", "mpic.cli", "run", "--robot", "iiwa", "--fri-port", str(fri_port),
                               "--duration", str(DURATION), "--out", str(out), "--live", f"127.0.0.1:{ws_port}", *RT],
                              "live: Foxglove WebSocket on", stderr=subprocess.STDOUT, text=True)
    sim = None
    got = []
    try:
        deadline = time.time() + 20
        while True:
            try:
                ws = connect(f"ws://127.0.0.1:{ws_port}", subprotocols=[SUBPROTOCOL], open_timeout=5)
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.1)
        with ws:
            info = json.loads(ws.recv(timeout=10))
            # the robot's channels are advertised once its session starts; monitoring for 1.5 s
            # before commanding gives the client time to subscribe before the first row
            sim = subprocess.Popen([PY, "-m", "mpic.cli", "fri-sim", "--client", f"127.0.0.1:{fri_port}",
                                    "--duration", "4", "--command-after", "1.5", *RT],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            chans = {}
            while not set(TOPICS) <= set(chans):
                m = ws.recv(timeout=10)
                if isinstance(m, str) and json.loads(m).get("op") == "advertise":
                    chans.update({c["topic"]: c for c in json.loads(m)["channels"]})
            # a client trying to command the robot through the stream
            ws.send(json.dumps({"op": "advertise", "channels": [
                {"id": 1, "topic": "/command/u", "encoding": "json", "schemaName": "x"}]}))
            ws.send(bytes([1]) + struct.pack("<I", 1) + b'{"linear": {"x": 100.0}}')
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": chans[t]["id"]} for i, t in enumerate(TOPICS)]}))
            while True:
                try:
                    m = ws.recv(timeout=15)
                except (TimeoutError, ConnectionClosed):
                    break
                if isinstance(m, bytes) and m[0] == 1:
                    sub, ts = struct.unpack_from("<IQ", m, 1)
                    got.append((TOPICS[sub], ts, m[13:]))
        d_out = d_head + drv.communicate(timeout=30)[0]
        s_out = sim.communicate(timeout=30)[0]
    finally:
        for p in (drv, sim):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    cols, rows = _read_csv(out)
    # a run that logged nothing says why: both processes' output in the failure
    assert len(rows) > 1, f"driver (exit {drv.returncode}):\n{d_out}\nfri-sim:\n{s_out}"
    by = {t: [] for t in TOPICS}
    for t, ts, payload in got:
        by[t].append((ts, payload))
    return drv.returncode, d_out, info, chans, by, cols, rows


def test_run_ends_and_stream_is_loopback_publish_only(run):
    rc, out, info, chans, by, cols, rows = run
    assert rc == 0, out
    assert "live: Foxglove WebSocket on ws://127.0.0.1:" in out
    assert f"live: {len(rows)} rows published" in out
    assert f"duration {DURATION:g} s reached" in out
    assert info["capabilities"] == []
    assert chans["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert "[N]" in chans["/wrench/measured"]["schema"]


def test_every_row_arrives_in_order_with_its_values(run):
    rc, out, info, chans, by, cols, rows = run
    n = len(rows)
    assert n >= 400                         # 1 s at 2 ms plus the braking
    for topic in ("/wrench/measured", "/controller/status", "/reference", "/bounds"):
        assert len(by[topic]) == n, topic
    ts = np.array([m[0] for m in by["/wrench/measured"]], np.int64)
    # one offset (the wall clock at the stream's start) plus the robot time of each row
    np.testing.assert_allclose((ts - ts[0]) * 1e-9, cols["t"] - cols["t"][0], atol=2e-9)
    f = np.array([[json.loads(p)["force"][a] for a in "xyz"] for _, p in by["/wrench/measured"]])
    np.testing.assert_allclose(f, np.c_[cols["f_x"], cols["f_y"], cols["f_z"]], rtol=1e-9, atol=1e-12)
    st = [json.loads(p) for _, p in by["/controller/status"]]
    np.testing.assert_array_equal([s["status"] for s in st], cols["status"])
    np.testing.assert_allclose([s["solve_time"] for s in st], cols["solve_time"], rtol=1e-9, atol=1e-15)
    ref = [json.loads(p) for _, p in by["/reference"]]
    pr = np.array([[r["position"][a] for a in "xyz"] for r in ref])
    np.testing.assert_allclose(pr, np.c_[cols["pr_x"], cols["pr_y"], cols["pr_z"]], rtol=1e-9, atol=1e-12)
    # MPIC's velocity bounds (default |v_i| <= 0.04 m/s) with the logged live value
    b0 = json.loads(by["/bounds"][-1][1])["bounds"]
    assert {(b["signal"], b["kind"], b["value"]) for b in b0} >= {("v_x", "max", 0.04), ("v_x", "min", -0.04)}
    vx = [b["live"] for b in b0 if b["signal"] == "v_x"][0]
    assert vx == pytest.approx(cols["v_x"][-1], rel=1e-9, abs=1e-12)


def test_joint_states_and_frame_tree_match_the_log(run):
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
    rc, out, info, chans, by, cols, rows = run
    t0 = by["/wrench/measured"][0][0]
    k_of = {int(round((ts - t0) * 1e-6)): k for k, (ts, _) in enumerate(by["/wrench/measured"])}
    q = np.c_[tuple(cols[f"q{i}"] for i in range(1, 8))]
    js = by["/joint_states"]
    assert len(js) >= len(rows) // 10        # at the frame rate (60 Hz of robot time)
    for ts, payload in js:
        k = k_of[int(round((ts - t0) * 1e-6))]
        pos = [j.position for j in JointStates.FromString(payload).joints]
        np.testing.assert_allclose(pos, q[k], rtol=1e-9, atol=1e-12)
    latest, checked = {}, 0
    p = np.c_[cols["p_x"], cols["p_y"], cols["p_z"]]
    for ts, payload in by["/tf"]:
        for tr in FrameTransforms.FromString(payload).transforms:
            latest[tr.child_frame_id] = tr
        k = k_of.get(int(round((ts - t0) * 1e-6)))
        if k is None or cols["t"][k] > DURATION - 1e-9:
            continue          # the braking after the duration logs the brake's p, not FK(q)

        def world(frame):
            chain = []
            while frame != "world":
                chain.append(latest[frame])
                frame = latest[frame].parent_frame_id
            R, x = np.eye(3), np.zeros(3)
            for tr in reversed(chain):
                x = x + R @ np.array([tr.translation.x, tr.translation.y, tr.translation.z])
                R = R @ _quat_mat(tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
            return x
        try:
            x_tool, x_task = world("tool"), world("task")
        except KeyError:            # the static frames came before the first moving ones
            continue
        # MuJoCo's kinematics of the streamed joints against the driver's (Pinocchio) tool point
        assert np.abs(x_tool - x_task - p[k]).max() < 1e-6, k
        checked += 1
    assert checked >= np.sum(cols["t"][[k_of[int(round((ts - t0) * 1e-6))] for ts, _ in js]] < DURATION) - 2
    assert checked >= 40


def test_bad_address_one_line_exit_2(capsys):
    from mpic.cli import main
    with pytest.raises(SystemExit) as e:
        main(["run", "--robot", "iiwa", "--fri-port", str(_free(socket.SOCK_DGRAM)), "--fri-timeout", "0.2",
              "--live", "127.0.0.1:abc"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["mpic run: error: --live='127.0.0.1:abc': port 'abc' is not a number (expected PORT, "
                   "HOST:PORT or HOST)"]


def test_other_address_warned(capsys):
    from mpic.viz.run_live import RunStream
    st = RunStream(None, 1.0, "0.0.0.0", 0, quiet=True, robot="iiwa")
    assert st.warning and "0.0.0.0" in st.warning and "only publishes" in st.warning
    assert RunStream(None, 1.0, quiet=True, robot="iiwa").warning is None     # 127.0.0.1 default


def _collect_run(cmd, ws_port, topics):
    """Run cmd (an mpic run with --live on ws_port), subscribe to topics: (output, rc, messages)."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect
    drv = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    got = []
    try:
        deadline = time.time() + 60
        while True:
            try:
                ws = connect(f"ws://127.0.0.1:{ws_port}", subprotocols=[SUBPROTOCOL], open_timeout=5)
                break
            except OSError:
                if time.time() > deadline or drv.poll() is not None:
                    raise
                time.sleep(0.1)
        with ws:
            chans = {}
            while not set(topics) <= set(chans):
                m = ws.recv(timeout=60)
                if isinstance(m, str) and json.loads(m).get("op") == "advertise":
                    chans.update({c["topic"]: c for c in json.loads(m)["channels"]})
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": chans[t]["id"]} for i, t in enumerate(topics)]}))
            while True:
                try:
                    m = ws.recv(timeout=20)
                except (TimeoutError, ConnectionClosed):
                    break
                if isinstance(m, bytes) and m[0] == 1:
                    sub, ts = struct.unpack_from("<IQ", m, 1)
                    got.append((topics[sub], ts, m[13:]))
        out = drv.communicate(timeout=60)[0]
    finally:
        if drv.poll() is None:
            drv.kill()
            drv.wait()
    return out, drv.returncode, got


@pytest.mark.slow
def test_franka_on_franky_sim(tmp_path):
    """``mpic run --robot franka --live`` on franky-sim: the streamed tool pose and wrench of every
    row from the first one streamed to the last equal the CSV's."""
    import importlib.util
    import shutil
    if not all(importlib.util.find_spec(m) for m in ("pylibfranka", "franky_sim")):
        pytest.skip("pylibfranka or franky_sim not installed")
    exe = shutil.which("franky-sim") or os.path.join(os.path.dirname(PY), "franky-sim")
    if not os.path.exists(exe):
        pytest.skip("franky-sim executable not found")

    def free_1337(h):
        with socket.socket() as s:
            try:
                s.bind((h, 1337))
                return True
            except OSError:
                return False
    host = next((h for h in ["127.0.0.1"] + [f"127.0.0.{i}" for i in range(2, 40)] if free_1337(h)), None)
    if host is None:
        pytest.skip("no loopback address with a free port 1337 for franky-sim")
    sim = subprocess.Popen([exe, "-s", "mujoco", "--hostname", host], stdout=subprocess.DEVNULL,
                           stderr=subprocess.STDOUT, env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))
    try:
        t0 = time.time()
        while True:
            with socket.socket() as s:
                s.settimeout(0.5)
                if s.connect_ex((host, 1337)) == 0:
                    break
            if time.time() - t0 > 60 or sim.poll() is not None:
                pytest.skip("franky-sim did not start")
            time.sleep(0.3)
        ws_port, out = _free(socket.SOCK_STREAM), tmp_path / "run.csv"
        text, rc, got = _collect_run(
            [PY, "-m", "mpic.cli", "run", "--robot", "franka", "--host", host, "--realtime", "ignore",
             "--duration", "2", "--out", str(out), "--live", f"127.0.0.1:{ws_port}"],
            ws_port, ["/ee/pose", "/wrench/measured", "/tf"])
    finally:
        sim.terminate()
        try:
            sim.wait(timeout=20)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
    assert rc == 0, text
    cols, rows = _read_csv(out)
    assert f"live: {len(rows)} rows published" in text
    pose = [json.loads(p)["position"] for t, _, p in got if t == "/ee/pose"]
    k0 = len(rows) - len(pose)
    assert 0 <= k0 < len(rows) // 2                      # subscribed early in the run
    P = np.array([[q[a] for a in "xyz"] for q in pose])
    np.testing.assert_allclose(P, np.c_[cols["p_x"], cols["p_y"], cols["p_z"]][k0:], rtol=1e-9, atol=1e-12)
    assert sum(t == "/tf" for t, _, _ in got) >= 30       # the arm's frames at the frame rate
