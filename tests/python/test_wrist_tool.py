"""An arm whose end-effector frame is its last (wrist) link, with a gripper fixed on that link
(tests/python/urdf_fixtures.py: wrist_tool_package): the gripper is the tool behind the F/T
sensor, so the sensor measures it and the controller's model leaves it out, the table is put
below it, and the circle is tracked as on the other arms.

Oracles: the fixture's own gripper (mass, geometry), MuJoCo's sensor and contact data, the
circle task's reference and bounds."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

import mpic.tasks as C
from mpic.sim.arm import Arm
from urdf_fixtures import wrist_tool_package

ROOT = Path(__file__).resolve().parents[2]
MASS = 0.8


@pytest.fixture(scope="module")
def wrist_arm(tmp_path_factory):
    root = tmp_path_factory.mktemp("wrist_ws")
    return wrist_tool_package(root, gripper_mass=MASS), root


def _circle(urdf, root, controller):
    doc = yaml.safe_load((ROOT / "examples" / "circle.yaml").read_text())
    doc["robot"] = {"model": str(urdf), "ee_frame": "link6", "package_dirs": [str(root)]}
    doc["controller"]["type"] = controller
    return C.parse_task(doc)


def test_the_gripper_on_the_wrist_link_is_the_measured_tool(wrist_arm):
    urdf, root = wrist_arm
    arm = Arm(urdf, "link6", package_dirs=[root])
    assert arm.wrist_body == "link6" and arm.ft_body == "gripper"
    m = arm.mj_model
    assert m.site_bodyid[m.site(arm.ft_site).id] == m.body("gripper").id
    # at rest at home the sensor carries the gripper's weight (MuJoCo's sensor, gravity only)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_inverse(m, d)          # the torques that hold the arm still: d.qacc = 0
    d.qfrc_applied[:] = d.qfrc_inverse
    mujoco.mj_forward(m, d)
    f = d.sensor(arm.ft_force).data
    assert np.linalg.norm(f) == pytest.approx(MASS * 9.81, rel=1e-3)
    # the controller's model has the gripper taken out, and knows its mass for the sensor
    rm = arm.robot_model()
    assert rm.payload_removed
    assert rm.arm_model().tool_mass == pytest.approx(MASS, rel=1e-9)
    # the table goes below the gripper's geometry, not below the ee point
    assert arm.lowest_home_z < arm.ee_home[2] - 0.05


@pytest.mark.parametrize("controller", ["mpic", "ic"])
def test_wrist_tool_arm_tracks_the_circle(wrist_arm, controller):
    urdf, root = wrist_arm
    sim = _circle(urdf, root, controller).make_simulation()
    log = sim.run()
    e = np.linalg.norm(log.block("p")[:, :3] - log.block("pr")[:, :3], axis=1)
    assert e.max() <= 2e-3, e.max()
    v = log.block("v")[:, :3]
    assert np.abs(v).max() <= 0.08 * 1.05, np.abs(v).max(axis=0)
    # free space: the gripper (behind the sensor now) never touches the table; the first
    # 0.1 s hold the start transient every arm's sensor reading has (the FR3's too)
    assert np.abs(log.block("f")[log["t"] > 0.1, :3]).max() < 1.0


def test_an_mjcf_arm_with_its_ee_on_the_wrist_body_measures_its_tool():
    """The same on an MJCF arm: the bundled iiwa 14 with the ee on its wrist body link7 finds
    the sensor body fixed on it (with the file's own F/T sensor) as the tool, and tracks the
    circle (before: a massless tool body, and the controller model asked for a frame the file
    does not have)."""
    arm = Arm("iiwa14", "link7")
    assert arm.ft_body == "ft_sensor" and arm.ft_site == "ft_site" and not arm.warnings
    doc = yaml.safe_load((ROOT / "examples" / "circle.yaml").read_text())
    doc["robot"] = {"model": "iiwa14", "ee_frame": "link7"}
    log = C.parse_task(doc).make_simulation().run()
    e = np.linalg.norm(log.block("p")[:, :3] - log.block("pr")[:, :3], axis=1)
    assert e.max() <= 2e-3, e.max()
