"""Any arm from its model file: the FR3 (franky_sim's MJCF/URDF) and the iiwa 14 run the same
task file through `mpic simulate`, a URDF gives the controller model, and the prepared
models agree with MuJoCo."""
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mpic.tasks import load_task
from mpic.assets import IIWA14_XML, fr3_model_path
from mpic.sim.arm import Arm
from mpic.logs.log import read_csv
from mpic.cli.simulate import main as simulate_main

from conftest import SHARED_DIR

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
DRAKE_URDF = SHARED_DIR / "robots" / "drake" / "iiwa14_no_collision_core.urdf"
CIRCLE = EXAMPLES / "circle.yaml"
try:
    FR3_XML = fr3_model_path("xml")
except ValueError:        # franky_sim not installed
    FR3_XML = None
needs_fr3 = pytest.mark.skipif(FR3_XML is None, reason="franky_sim (FR3 model) not installed")


def _track(log):
    e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
    return e.max(), np.abs(log.block("v")).max(axis=0)


@needs_fr3
@pytest.mark.parametrize("robot, ee", [(str(IIWA14_XML), "tip"), (None, "hand")], ids=["iiwa14", "fr3"])
def test_same_task_file_on_both_arms_from_their_model_files(tmp_path, capsys, robot, ee):
    robot = robot or str(FR3_XML)
    out = tmp_path / "log.csv"
    rc = simulate_main([str(CIRCLE), "--robot", robot, "--ee-frame", ee, "--out", str(out),
                        "--quiet", "--duration", "4.5"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "tracking error max" in text
    log = read_csv(out)
    task = load_task(CIRCLE)
    err, vmax = _track(log)
    # 5 cm circle at 63 mm/s: tracked to well below a millimetre on both arms
    assert err < 1e-3, err
    assert np.abs(log.block("pr")[:, :2] - log.block("pr")[0, :2]).max() > 0.09   # it did move
    vlim = task.make_limits().velocity_max[:3]
    assert np.all(vmax <= vlim * 1.01), (vmax, vlim)
    tau = log.block("tau")
    arm = Arm(robot, ee)
    assert np.all(np.abs(tau) <= arm.tau_max + 1e-9)
    assert np.all(np.isin(log["status"], [0, 1]))          # OPTIMAL / soft relaxed only


@needs_fr3
def test_fr3_circle_example_keeps_its_velocity_limit():
    task = load_task(EXAMPLES / "fr3_circle.yaml")
    sim = task.make_simulation(duration=4.0)
    log = sim.run()
    err, vmax = _track(log)
    vlim = task.make_limits(sim.dt).velocity_max[:3]
    assert sim.dt == pytest.approx(0.001) and sim.arm.name == "fr3"
    assert np.all(vmax[:2] <= vlim[:2] + 1e-3), vmax          # 50 mm/s, soft bound
    assert vmax[:2].max() > 0.045                             # the bound is reached
    assert err < 0.02                                          # the limit costs some tracking
    ic = load_task(EXAMPLES / "fr3_circle.yaml", {"controller.type": "ic"}).make_simulation(duration=4.0)
    _, v_ic = _track(ic.run())
    assert v_ic[:2].max() > vlim[0] * 1.15                     # IC does not know the limit


@needs_fr3
def test_fr3_arm_prepared_from_the_file():
    a = Arm("fr3")
    assert a.n == 7 and a.joint_names == tuple(f"fr3_joint{i}" for i in range(1, 8))
    assert np.allclose(a.tau_max, [87, 87, 87, 87, 12, 12, 12])          # actuatorfrcrange
    assert np.allclose(a.q_home, [0, 0, 0, -1.57079, 0, 1.57079, -0.7853])  # keyframe "home"
    m = a.mj_model
    assert m.nq == 7 and m.nu == 7 and m.ntendon == 0 and m.neq == 0        # fingers welded
    assert all(m.actuator_biastype[i] == 0 and m.actuator_gainprm[i, 0] == 1 for i in range(7))
    assert np.allclose(m.actuator_ctrlrange[:, 1], a.tau_max)
    assert a.ft_body == "hand" and a.ft_site == "mpic_ft" and a.ee_site == "mpic_ee"
    assert np.all(m.dof_frictionloss == 0) and np.all(m.dof_armature > 0)
    assert np.all(Arm("fr3", friction="keep").mj_model.dof_frictionloss > 0)
    # Pinocchio (prepared model, tool removed) + the tool's weight = MuJoCo's dynamics
    rm = a.robot_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    tool = m.body_subtreemass[m.body("hand").id]
    for q in [a.q_home] + [rng.uniform(np.maximum(a.q_lower, -2), np.minimum(a.q_upper, 2)) for _ in range(3)]:
        d.qpos[:], d.qvel[:] = q, 0
        mujoco.mj_forward(m, d)
        rm.update(q, np.zeros(7))
        # tool weight as a wrench at the sensor: G_arm + J_s^T (weight of the tool)
        x_com = d.subtree_com[m.body("hand").id]
        Jp, Jr = np.zeros((3, 7)), np.zeros((3, 7))
        mujoco.mj_jac(m, d, Jp, Jr, x_com, m.body("hand").id)
        G = rm.nle + Jp.T @ np.array([0, 0, 9.81 * tool])
        assert np.abs(G - d.qfrc_bias).max() < 1e-6


@needs_fr3
def test_fr3_urdf_arm_tracks_the_same_circle():
    a = Arm("fr3_urdf", home=[0, 0, 0, -1.5708, 0, 1.5708, -0.7854])
    assert a.is_urdf and a.n == 7 and np.allclose(a.tau_max, [87, 87, 87, 87, 12, 12, 12])
    assert np.all(a.armature == 0.01)                    # URDF: no armature, min_armature added
    # the URDF read by Pinocchio agrees with MuJoCo's import of the same file
    from mpic.model.robot_model import RobotModel
    import pinocchio as pin
    pm = pin.buildModelFromUrdf(str(a.path))
    pm = pin.buildReducedModel(pm, [pm.getJointId(n) for n in ("fr3_finger_joint1", "fr3_finger_joint2")],
                               pin.neutral(pm))
    full = RobotModel(a.path, "fr3_hand_tcp", model=pm, armature=a.armature)
    m = a.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = a.q_home, 0.3
    mujoco.mj_forward(m, d)
    M = np.zeros((7, 7))
    mujoco.mj_fullM(m, d, M)
    full.update(a.q_home, np.full(7, 0.3))
    assert np.abs(M - full.M).max() < 1e-9 and np.abs(d.qfrc_bias - full.nle).max() < 1e-9
    # and no keyframe in the URDF: a well-conditioned home inside the ranges (with the margin),
    # better conditioned than the zero pose clipped into them
    from mpic.sim.arm import HOME_MARGIN
    from mpic.model.home import manipulability
    b = Arm("fr3_urdf")
    mg = np.minimum(HOME_MARGIN, 0.1 * (b.q_upper - b.q_lower))
    assert np.all(b.q_home >= b.q_lower + mg - 1e-9) and np.all(b.q_home <= b.q_upper - mg + 1e-9)
    zero = np.clip(np.zeros(7), b.q_lower + mg, b.q_upper - mg)
    assert (manipulability(b.mj_model, b.ee_site, b.q_home, b.joint_names)
            > manipulability(b.mj_model, b.ee_site, zero, b.joint_names) + 1.0)
    task = load_task(CIRCLE, {"robot.model": "fr3_urdf", "robot.home": a.q_home.tolist(),
                              "duration": 4.5})
    err, vmax = _track(task.make_simulation().run())
    assert err < 1e-3


@pytest.mark.skipif(not DRAKE_URDF.is_file(), reason="Drake iiwa14 URDF not available")
def test_urdf_controller_model_for_the_simulated_iiwa(tmp_path):
    p = tmp_path / "urdf_task.yaml"
    p.write_text(CIRCLE.read_text().replace("robot:\n  model: iiwa14", f"""robot:
  model: iiwa14
  controller_model: {DRAKE_URDF}
  controller_ee_frame: iiwa_link_ee_kuka
  controller_ee_offset: [0, 0, 0.1322]   # flange -> probe tip"""))
    task = load_task(p, {"duration": 4.5})
    sim = task.make_simulation()
    assert sim.robot.path == DRAKE_URDF and sim.robot.payload_removed
    err, vmax = _track(sim.run())
    assert err < 1e-3, err


def test_arm_errors(tmp_path):
    with pytest.raises(ValueError, match="ee_frame='nope': no such site or body"):
        Arm("iiwa14", "nope")
    # without an ee_frame the message lists the names the file offers
    with pytest.raises(ValueError, match=r"ee_frame: required .*\(its bodies and sites: .*link7"):
        Arm(IIWA14_XML.parent / "iiwa14.xml")
    with pytest.raises(ValueError, match="no such file"):
        Arm("/nonexistent/arm.xml", "tip")
    with pytest.raises(ValueError, match=r"home: need 7 finite joint angles"):
        Arm("iiwa14", home=[0, 0])
    with pytest.raises(ValueError, match="torque_limits: need 7 values > 0"):
        Arm("iiwa14", torque_limits=[1] * 6)
    # a 2-joint arm cannot serve the 6-D task
    p = tmp_path / "arm2.xml"
    p.write_text("""<mujoco><worldbody><body name="l1"><joint name="j1" axis="0 0 1"/>
      <geom type="capsule" size="0.03" fromto="0 0 0 0.3 0 0" mass="1"/>
      <body name="l2" pos="0.3 0 0"><joint name="j2" axis="0 1 0"/>
      <geom type="capsule" size="0.03" fromto="0 0 0 0.3 0 0" mass="1"/>
      <site name="tip" pos="0.3 0 0"/></body></body></worldbody></mujoco>""")
    with pytest.raises(ValueError, match=r"2 joint\(s\) between the world and it \(j1, j2\).*at least 6"):
        Arm(p, "tip")
    # a file without any torque limit (6 joints, alternating axes)
    axes = ["0 0 1", "0 1 0", "1 0 0", "0 1 0", "1 0 0", "0 0 1"]
    body = '<site name="tip" pos="0.1 0 0"/>'
    for i in range(6, 0, -1):
        body = (f'<body name="l{i}" pos="{0.0 if i == 1 else 0.1} 0 0"><joint name="j{i}" axis="{axes[i - 1]}"/>'
                f'<geom type="capsule" size="0.02" fromto="0 0 0 0.1 0 0" mass="1"/>{body}</body>')
    p = tmp_path / "arm.xml"
    p.write_text(f"<mujoco><worldbody>{body}</worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"no torque limit for joints \['j1', 'j2', 'j3', 'j4', 'j5', 'j6'\]"):
        Arm(p, "tip")
    a = Arm(p, "tip", torque_limits=[10, 10, 10, 5, 5, 5])  # ee on the wrist link: massless tool body
    assert a.n == 6 and a.ft_body == "mpic_tool" and a.mj_model.nu == 6
