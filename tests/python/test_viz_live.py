"""The live stream (mpic.viz.live): a WebSocket client on loopback (the ``websockets`` library,
speaking the Foxglove SDK protocol) subscribes while a simulation runs, and every message is
checked against the run's log: schemas, timestamps (stream start + simulated time), the values,
and the frame tree composed to the logged tool position.  The stream publishes only: a client
that sends messages, advertises channels and sets parameters leaves the run bit-identical to a
run without a stream.  The default address is loopback; another is served with a warning."""
import json
import struct
import threading
import time

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("foxglove_schemas_protobuf")

from mpic.viz.live import LiveStream, check_host, parse_address  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
DURATION = 0.3


def _sim(**kw):
    from mpic.references import default_task_reference
    from mpic.sim.simulation import Simulation
    return Simulation("mpic", lambda s: default_task_reference(s.p0, 0.02), duration=DURATION,
                      seed=5, **kw)


def _quat_mat(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _handshake(ws, topics, meddle=False):
    """Read serverInfo and the advertisement, subscribe to topics; returns (info, channels by
    topic)."""
    info = json.loads(ws.recv(timeout=10))
    chans = {}
    deadline = time.time() + 10
    while time.time() < deadline and not set(topics) <= set(chans):
        m = ws.recv(timeout=10)
        if isinstance(m, str):
            d = json.loads(m)
            if d.get("op") == "advertise":
                chans.update({c["topic"]: c for c in d["channels"]})
    if meddle:      # a client trying to drive the robot: none of it may have an effect
        ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": 1, "topic": "/command/u", "encoding": "json", "schemaName": "x"}]}))
        ws.send(bytes([1]) + struct.pack("<I", 1) + b'{"linear": {"x": 100.0}}')
        ws.send(json.dumps({"op": "setParameters", "parameters": [{"name": "stiffness", "value": 0}]}))
        ws.send(json.dumps({"op": "subscribeParameterUpdates", "parameterNames": ["stiffness"]}))
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i, "channelId": chans[t]["id"]} for i, t in enumerate(topics)]}))
    return info, chans


def _collect(ws, quiet_for=3.0):
    out = []
    while True:
        try:
            m = ws.recv(timeout=quiet_for)
        except TimeoutError:
            return out
        if isinstance(m, bytes) and m[0] == 1:
            sub, ts = struct.unpack_from("<IQ", m, 1)
            out.append((sub, ts, m[13:]))


@pytest.fixture(scope="module")
def streamed():
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    topics = ["/wrench/measured", "/tf", "/controller/status", "/joint_states", "/bounds"]
    sim = _sim()
    stream = LiveStream(sim, port=0, realtime=True, quiet=True).start()
    from websockets.sync.client import connect
    try:
        with connect(f"ws://127.0.0.1:{stream.port}", subprotocols=[SUBPROTOCOL],
                     open_timeout=10) as ws:
            info, chans = _handshake(ws, topics, meddle=True)
            deadline = time.time() + 20            # the server has taken every subscription
            while stream.listener.subscriptions < len(topics) and time.time() < deadline:
                time.sleep(0.01)
            w0 = time.perf_counter()
            th = threading.Thread(target=sim.run)
            th.start()
            th.join()
            wall = time.perf_counter() - w0
            got = _collect(ws)
    finally:
        stream.close()
    by = {t: [] for t in topics}
    for sub, ts, payload in got:
        t = topics[sub]
        by[t].append((ts, FrameTransforms.FromString(payload) if t == "/tf" else payload))
    return sim, stream, info, chans, by, wall


def test_server_is_loopback_and_publish_only(streamed):
    sim, stream, info, chans, by, wall = streamed
    assert info["op"] == "serverInfo"
    assert info["capabilities"] == []          # no clientPublish, parameters, services
    assert stream.host == "127.0.0.1"
    assert chans["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert chans["/tf"]["encoding"] == "protobuf"
    assert chans["/wrench/measured"]["encoding"] == "json"
    assert "[N]" in chans["/wrench/measured"]["schema"]
    assert stream.error is None
    # the meddling client changed nothing: the same run without a stream (same tick path) gives
    # the same log, all but the measured wall time of the controller update
    ref = _sim(callback=lambda s, k: None)
    log = ref.run()
    keep = [i for i, c in enumerate(log.columns) if c != "solve_time"]
    np.testing.assert_array_equal(log.data[:, keep], sim.log.data[:, keep])


def test_every_row_arrives_with_its_values_and_time(streamed):
    sim, stream, info, chans, by, wall = streamed
    log = sim.log
    msgs = by["/wrench/measured"]
    assert len(msgs) == log.n
    ts = np.array([m[0] for m in msgs], np.int64)
    np.testing.assert_array_equal(ts - stream.time_offset_ns, np.rint(log.t * 1e9).astype(np.int64))
    f = np.array([[json.loads(p)["force"][a] for a in "xyz"] for _, p in msgs])
    np.testing.assert_array_equal(f, log.block("f"))
    st = [json.loads(p) for _, p in by["/controller/status"]]
    np.testing.assert_array_equal([s["solve_time"] for s in st], log["solve_time"])
    np.testing.assert_array_equal([s["status"] for s in st], log["status"])
    assert len(by["/joint_states"]) == -(-log.n // stream.tf_every)   # at the frame rate
    # paced to real time: a 0.3 s run takes about 0.3 s of wall time
    assert wall >= 0.9 * DURATION


def test_frame_tree_composes_to_the_logged_tool_position(streamed):
    sim, stream, info, chans, by, wall = streamed
    log = sim.log
    latest = {}
    checked = 0
    names = set(stream.tree.names[1:]) | {"task", "tool"}
    t_index = {int(round(t * 1e9)): k for k, t in enumerate(log.t)}
    for ts, msg in by["/tf"]:
        for tr in msg.transforms:
            latest[tr.child_frame_id] = tr
            assert tr.timestamp.seconds * 10**9 + tr.timestamp.nanos == ts
        k = t_index.get(ts - stream.time_offset_ns)
        if k is None or not names <= set(latest):      # before the fixed frames arrived
            continue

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
        err = np.abs(world("tool") - world("task") - log.block("p")[k]).max()
        assert err < 1e-9, (k, err)
        checked += 1
    assert checked >= log.n // stream.tf_every - 1


def test_addresses_and_warning():
    assert parse_address(None) == ("127.0.0.1", 8765)
    assert parse_address("9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:9001") == ("0.0.0.0", 9001)
    assert parse_address("[::1]:9002") == ("::1", 9002)
    with pytest.raises(ValueError, match="port"):
        parse_address("host:abc")
    for h in ("127.0.0.1", "localhost", "::1", "127.0.0.2"):
        assert check_host(h) is None
    for h in ("0.0.0.0", "192.168.1.20", "robot.example"):
        w = check_host(h)
        assert w and h in w and "only publishes" in w


def test_cli_live_and_export(tmp_path, capsys):
    from mpic.cli import main
    rc = main(["simulate", "--duration", "0.2", "--quiet", "--live", "127.0.0.1:0", "--live-fast",
               "--export", str(tmp_path / "run.mcap")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "live: Foxglove WebSocket on ws://127.0.0.1:" in out
    assert "live: 100 rows published" in out
    assert (tmp_path / "run.mcap").stat().st_size > 1000
    rc = main(["simulate", "--duration", "0.2", "--live-fast"])
    assert rc == 2
    assert "--live-fast: only with --live" in capsys.readouterr().err
