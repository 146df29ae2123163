"""Logs that the viewers open (mpic.viz.export): a short MPIC run with a position bound is
written as a Foxglove MCAP and a Rerun .rrd, and both are read back message by message with
the formats' own readers (the mcap library with Foxglove's published protobuf schemas; Rerun's
RRD reader): schemas and encodings, timestamps, the frame tree (composed from world to the
tool it must give the tool position that the controller's Pinocchio kinematics logged), the
robot description against the model's geoms, the bound wall, and the values against the CSV
of the same run."""
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_protobuf")
pytest.importorskip("foxglove_schemas_protobuf")

from mpic.logs.log import read_csv  # noqa: E402

DURATION = 0.4
BOUND_X = -0.006


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from mpic import _core
    from mpic.references import default_task_reference
    from mpic.sim.simulation import Simulation
    from mpic.viz.export import frame_tree, run_bounds, write_foxglove_mcap, write_rrd
    d = tmp_path_factory.mktemp("viz")
    L = _core.Limits(6)
    lo = np.full(6, -np.inf)
    lo[0] = BOUND_X
    L.position_min = lo
    sim = Simulation("mpic", lambda s: default_task_reference(s.p0, 0.02), duration=DURATION,
                     limits=L, out=d / "run.csv", seed=3)
    log = sim.run()
    tree = frame_tree(sim)
    bounds = run_bounds(sim)
    assert bounds == [("p_x", "min", BOUND_X)]
    write_foxglove_mcap(d / "run.mcap", log, tree, bounds=bounds)
    rrd = None
    try:
        import rerun  # noqa: F401
        rrd = write_rrd(d / "run.rrd", log, tree, bounds=bounds)
    except ImportError:
        pass
    return sim, read_csv(d / "run.csv"), tree, d / "run.mcap", rrd


def _messages(path):
    """[(schema name, schema encoding, message encoding, topic, log_time, publish_time, decoded)]
    in file order; protobuf decoded with Foxglove's schemas, JSON with json."""
    from mcap.decoder import DecoderFactory as Base
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    class Json(Base):
        def decoder_for(self, message_encoding, schema):
            return json.loads if message_encoding == "json" else None
    out = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), Json()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.append((schema.name, schema.encoding, channel.message_encoding, channel.topic,
                        message.log_time, message.publish_time, decoded))
    return out


def _by_topic(msgs):
    d = {}
    for m in msgs:
        d.setdefault(m[3], []).append(m)
    return d


def _quat_mat(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _ns(ts):
    return ts.seconds * 1_000_000_000 + ts.nanos       # google.protobuf.Timestamp


def test_mcap_schemas_and_timestamps(run):
    sim, csv, tree, path, _ = run
    msgs = _messages(path)
    topics = _by_topic(msgs)
    expect = {"/tf": "foxglove.FrameTransforms", "/robot": "foxglove.SceneUpdate",
              "/scene": "foxglove.SceneUpdate", "/markers": "foxglove.SceneUpdate",
              "/joint_states": "foxglove.JointStates", "/ee/pose_in_frame": "foxglove.PoseInFrame"}
    for topic, name in expect.items():
        assert topic in topics, topic
        assert {(m[0], m[1], m[2]) for m in topics[topic]} == {(name, "protobuf", "protobuf")}, topic
    for topic in ("/ee/pose", "/wrench/measured", "/reference", "/command/u", "/controller/status",
                  "/joints", "/bounds", "/command/delta_u"):
        assert {(m[1], m[2]) for m in topics[topic]} == {("jsonschema", "json")}, topic
    t_ns = np.rint(csv.t * 1e9).astype(np.int64)
    for topic in ("/joint_states", "/wrench/measured", "/bounds", "/ee/pose_in_frame", "/markers"):
        lt = np.array([m[4] for m in topics[topic]])
        np.testing.assert_array_equal(lt, t_ns, err_msg=topic)
        assert all(m[4] == m[5] for m in topics[topic])
    # the timestamp inside each message is its log time
    for m in topics["/joint_states"]:
        assert _ns(m[6].timestamp) == m[4]
    for m in topics["/tf"]:
        assert all(_ns(tr.timestamp) == m[4] for tr in m[6].transforms)
    assert len(topics["/tf"]) == csv.n + 1            # the fixed frames, then one set per row
    n_moving = int(tree.moving.sum())
    assert [len(m[6].transforms) for m in topics["/tf"][1:]] == [n_moving] * csv.n
    # units in the schemas of the time series
    from mcap.reader import make_reader
    with open(path, "rb") as fh:
        summ = make_reader(fh).get_summary()
    wrench = [s for s in summ.schemas.values() if s.name == "mpic.Wrench"][0]
    sch = json.loads(wrench.data)
    assert "[N]" in sch["properties"]["force"]["description"]


def test_mcap_frame_tree_gives_the_logged_tool_position(run):
    """Compose /tf from world to ``tool`` at every row: the tool tip minus the task origin must be
    the logged p, which the controller computed with Pinocchio from the same measured q."""
    sim, csv, tree, path, _ = run
    tf = [m for m in _messages(path) if m[3] == "/tf"]
    latest = {}                         # child -> its latest FrameTransform
    for m in tf[:2]:                    # the fixed frames, then the moving ones of row 0
        for tr in m[6].transforms:
            latest[tr.child_frame_id] = tr
    # a tree: every frame but world has one parent, and world is reached from every frame
    names = set(tree.names[1:]) | {"task", "tool"}
    assert set(latest) == names
    for c in names:
        seen, f = set(), c
        while f != "world":
            assert f not in seen, f"cycle at {f}"
            seen.add(f)
            f = latest[f].parent_frame_id
    P = csv.block("p")
    errs = []
    for k, m in enumerate(tf[1:]):
        for tr in m[6].transforms:
            latest[tr.child_frame_id] = tr

        def world(frame):
            R, x = np.eye(3), np.zeros(3)
            chain = []
            while frame != "world":
                chain.append(latest[frame])
                frame = latest[frame].parent_frame_id
            for tr in reversed(chain):
                t = np.array([tr.translation.x, tr.translation.y, tr.translation.z])
                q = (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
                x = x + R @ t
                R = R @ _quat_mat(q)
            return x
        errs.append(np.abs(world("tool") - world("task") - P[k]).max())
    assert len(errs) == csv.n
    assert max(errs) < 1e-6, max(errs)     # CSV has 10 significant digits


def test_mcap_values_match_the_csv(run):
    sim, csv, tree, path, _ = run
    topics = _by_topic(_messages(path))
    f = np.array([[m[6]["force"][a] for a in "xyz"] for m in topics["/wrench/measured"]])
    np.testing.assert_allclose(f, csv.block("f"), rtol=1e-9, atol=1e-12)
    st = np.array([m[6]["solve_time"] for m in topics["/controller/status"]])
    np.testing.assert_allclose(st, csv["solve_time"], rtol=1e-9, atol=1e-15)
    q = np.array([[j.position for j in m[6].joints] for m in topics["/joint_states"]])
    np.testing.assert_allclose(q, csv.block("q"), rtol=1e-9, atol=1e-12)
    tau = np.array([[j.effort for j in m[6].joints] for m in topics["/joint_states"]])
    np.testing.assert_allclose(tau, csv.block("tau"), rtol=1e-9, atol=1e-9)
    du = np.array([[m[6]["linear"][a] for a in "xyz"] for m in topics["/command/delta_u"]])
    u = csv.block("u")
    np.testing.assert_allclose(du[1:], np.diff(u, axis=0), rtol=1e-7, atol=1e-9)
    b = [m[6] for m in topics["/bounds"]]
    live = np.array([x["bounds"][0]["live"] for x in b])
    np.testing.assert_allclose(live, csv["p_x"], rtol=1e-9, atol=1e-12)
    viol = np.array([x["bounds"][0]["violated"] for x in b])
    np.testing.assert_array_equal(viol, csv["p_x"] < BOUND_X - 1e-4)
    pr = np.array([[m[6].entities[0].spheres[0].pose.position.x,
                    m[6].entities[0].spheres[0].pose.position.y] for m in topics["/markers"]])
    np.testing.assert_allclose(pr, csv.block("pr")[:, :2], rtol=1e-9, atol=1e-12)


def test_mcap_robot_description_and_bound_wall(run):
    import mujoco
    sim, csv, tree, path, _ = run
    topics = _by_topic(_messages(path))
    m = sim.model
    robot = topics["/robot"][0][6]
    n_prims = sum(len(e.cubes) + len(e.cylinders) + len(e.triangles) for e in robot.entities)
    n_spheres = sum(len(e.spheres) for e in robot.entities)
    visible = [g for g in range(m.ngeom) if (m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0
                                              else m.geom_rgba[g])[3] > 0]
    caps = sum(int(m.geom_type[g]) == mujoco.mjtGeom.mjGEOM_CAPSULE for g in visible)
    sph = sum(int(m.geom_type[g]) in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID)
              for g in visible)
    assert n_prims == len(visible) - sph
    assert n_spheres == sph + 2 * caps
    frames = {e.frame_id for e in robot.entities}
    assert frames == {tree.names[int(m.geom_bodyid[g])] for g in visible}
    assert all(e.frame_locked for e in robot.entities)
    scene = topics["/scene"][0][6]
    ents = {e.id: e for e in scene.entities}
    wall = ents["position_bounds"].cubes[0]
    assert ents["position_bounds"].frame_id == "task"
    assert wall.pose.position.x == pytest.approx(BOUND_X)
    assert wall.size.x < 0.002 and wall.size.y > 0.05 and wall.color.r > 0.8 > wall.color.g
    path_pts = ents["reference_path"].lines[0].points
    pr = csv.block("pr")
    assert path_pts[0].x == pytest.approx(pr[0, 0]) and path_pts[-1].y == pytest.approx(pr[-1, 1])


def test_rrd_read_back(run):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader
    sim, csv, tree, _, rrd = run
    chunks = {}
    for ch in RrdReader(str(rrd)).stream():
        chunks.setdefault(ch.entity_path, []).append(ch)

    def column(entity, name):
        vals, times = [], []
        for ch in chunks[entity]:
            rb = ch.to_record_batch()
            if name not in rb.schema.names:
                continue
            vals += rb.column(name).to_pylist()
            if "sim_time" in rb.schema.names:
                times += rb.column("sim_time").to_pylist()
        return vals, times

    vals, times = column("/series/f_z", "Scalars:scalars")
    order = np.argsort(times)
    np.testing.assert_allclose(np.array([v[0] for v in vals])[order], csv["f_z"], rtol=1e-9, atol=1e-12)
    t = np.array(times)[order]
    t = np.array([x.value if hasattr(x, "value") else x for x in t], float)
    np.testing.assert_allclose(t, np.rint(csv.t * 1e9), atol=1)
    # the moving bodies' transforms, one per row; the chain composes to the logged tool tip
    link = "/world/base/link1"
    tr, _ = column(link, "Transform3D:translation")
    assert len(tr) == csv.n
    pts, _ = column("/world/task/tool", "Points3D:positions")
    # Rerun stores positions as float32 (about 4e-9 m resolution at 5 cm)
    np.testing.assert_allclose(np.array([p[0] for p in pts]), csv.block("p"), rtol=1e-6, atol=1e-8)
    assert "/world/task/position_bounds" in chunks and "/world/task/reference_path" in chunks
    names, _ = column("/series/f_z", "SeriesLines:names")
    assert names and "[N]" in str(names[0])
    r = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
