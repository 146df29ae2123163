"""mpic.ArmModel takes the arm's joints, as the task-file path (mpic.sim.arm.Arm) does: every
joint that is not on the chain from the root to the end-effector frame (a gripper's fingers,
another branch) is locked at its neutral value by default; ``lock_off_chain=False`` keeps them.

Oracles: the chain walked in the file's own XML (URDF parent/child links, here, without
Pinocchio), the explicitly locked model (the former way, ``locked_joints``), and the unlocked
model's forward kinematics with the other joints at their neutral value."""
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import mpic
from mpic.assets import IIWA14_XML

from conftest import SHARED_DIR

DRAKE_URDF = SHARED_DIR / "robots" / "drake" / "iiwa14_no_collision_core.urdf"
MENAGERIE_IIWA = SHARED_DIR / "robots" / "menagerie" / "kuka_iiwa_14" / "iiwa14.xml"


def _fr3_urdf():
    from mpic.drivers.franka import fr3_urdf_path
    try:
        return fr3_urdf_path()
    except RuntimeError as e:
        pytest.skip(str(e))


def urdf_chain(path, link):
    """The movable joints from the root to ``link``, root first, read from the URDF's XML."""
    root = ET.parse(path).getroot()
    parent = {}
    for j in root.findall("joint"):
        parent[j.find("child").get("link")] = (j.get("name"), j.get("type"), j.find("parent").get("link"))
    out = []
    while link in parent:
        name, kind, link = parent[link]
        if kind != "fixed":
            out.append(name)
    return out[::-1]


def urdf_movable(path):
    return [j.get("name") for j in ET.parse(path).getroot().findall("joint") if j.get("type") != "fixed"]


def _same_kinematics(a, b, rng, n=5):
    for _ in range(n):
        q = rng.uniform(-1.0, 1.0, a.dof)
        Ra, pa = a.frame_placement(q)
        Rb, pb = b.frame_placement(q)
        np.testing.assert_allclose(pa, pb, atol=1e-12)
        np.testing.assert_allclose(Ra, Rb, atol=1e-12)


def test_fr3_urdf_default_is_the_seven_arm_joints():
    path = str(_fr3_urdf())
    arm = mpic.ArmModel(path, "fr3_hand_tcp")
    want = urdf_chain(path, "fr3_hand_tcp")
    assert arm.dof == 7 and arm.joint_names == want, arm.joint_names
    fingers = [j for j in urdf_movable(path) if j not in want]
    assert len(fingers) == 2
    explicit = mpic.ArmModel(path, "fr3_hand_tcp", fingers)          # the former way
    assert explicit.joint_names == arm.joint_names
    assert explicit.serialize() == arm.serialize()                   # the same Pinocchio model
    _same_kinematics(arm, explicit, np.random.default_rng(0))
    full = mpic.ArmModel(path, "fr3_hand_tcp", lock_off_chain=False)  # opt out: 9 joints
    assert full.dof == 9 and set(full.joint_names) == set(want) | set(fingers)


def test_fr3_urdf_both_paths_take_the_same_joints():
    """The task-file path (Arm, the simulation's controller model) and mpic.ArmModel agree."""
    _fr3_urdf()
    from mpic.sim.arm import Arm
    a = Arm("fr3_urdf")
    arm = mpic.ArmModel(str(a.path), "fr3_hand_tcp")
    assert arm.joint_names == list(a.joint_names)
    rm = a.robot_model()
    assert rm.n == arm.dof


@pytest.mark.parametrize("link", ["iiwa_link_ee_kuka", "iiwa_link_7", "iiwa_link_4"])
def test_drake_iiwa_urdf_chain(link):
    """A chain arm keeps every joint up to its end effector; with the ee on link 4 the three
    joints beyond it are not on the chain (locked: rigid parts of the tool)."""
    if not DRAKE_URDF.is_file():
        pytest.skip("no shared iiwa URDF")
    arm = mpic.ArmModel(str(DRAKE_URDF), link)
    want = urdf_chain(DRAKE_URDF, link)
    assert arm.joint_names == want
    full = mpic.ArmModel(str(DRAKE_URDF), link, lock_off_chain=False)
    assert full.dof == len(urdf_movable(DRAKE_URDF)) == 7
    if len(want) == 7:
        assert full.serialize() == arm.serialize()
    # the locked joints sit at their neutral value (0): the unlocked model there is the oracle
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, arm.dof)
        qf = np.zeros(full.dof)
        qf[[full.joint_names.index(j) for j in want]] = q
        R, p = arm.frame_placement(q)
        Rf, pf = full.frame_placement(qf)
        np.testing.assert_allclose(p, pf, atol=1e-12)
        np.testing.assert_allclose(R, Rf, atol=1e-12)


@pytest.mark.parametrize("path, ee", [(IIWA14_XML, "tip"), (MENAGERIE_IIWA, "attachment_site")],
                         ids=["bundled", "menagerie"])
def test_mjcf_chain_arms_keep_all_joints(path, ee):
    if not Path(path).is_file():
        pytest.skip(f"no {path}")
    arm = mpic.ArmModel(str(path), ee)
    full = mpic.ArmModel(str(path), ee, lock_off_chain=False)
    assert arm.dof == full.dof == 7 and arm.joint_names == full.joint_names
    assert arm.serialize() == full.serialize()


def _random_tree_urdf(path, rng):
    """A seeded random tree of revolute/prismatic joints (fixed joints mixed in); returns the
    link names."""
    links = ["base"]
    parts = ['<link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
             'ixy="0" ixz="0" iyz="0"/></inertial></link>']
    for i in range(int(rng.integers(4, 10))):
        parent = links[int(rng.integers(0, len(links)))]
        name = f"l{i}"
        kind = ["revolute", "revolute", "prismatic", "fixed"][int(rng.integers(0, 4))]
        ax = ["1 0 0", "0 1 0", "0 0 1"][int(rng.integers(0, 3))]
        xyz = " ".join(f"{v:.3f}" for v in rng.uniform(-0.2, 0.2, 3))
        parts.append(f'<link name="{name}"><inertial><mass value="{rng.uniform(0.5, 2):.3f}"/>'
                     '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        lim = '' if kind == "fixed" else f'<axis xyz="{ax}"/><limit lower="-1" upper="1" effort="10" velocity="1"/>'
        parts.append(f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="{name}"/>'
                     f'<origin xyz="{xyz}"/>{lim}</joint>')
        links.append(name)
    path.write_text('<robot name="tree">' + "".join(parts) + "</robot>")
    return links


def test_random_trees_keep_exactly_the_chain(tmp_path):
    rng = np.random.default_rng(7)
    checked = 0
    for k in range(15):
        path = tmp_path / f"tree{k}.urdf"
        links = _random_tree_urdf(path, rng)
        ee = links[int(rng.integers(1, len(links)))]
        want = urdf_chain(path, ee)
        if not want:
            with pytest.raises(ValueError, match=f"ee_frame='{ee}': no joint moves it"):
                mpic.ArmModel(str(path), ee)
            continue
        arm = mpic.ArmModel(str(path), ee)
        assert arm.joint_names == want, (k, ee)
        full = mpic.ArmModel(str(path), ee, lock_off_chain=False)
        assert sorted(full.joint_names) == sorted(urdf_movable(path))     # in depth-first order
        q = rng.uniform(-1, 1, arm.dof)
        qf = np.zeros(full.dof)
        qf[[full.joint_names.index(j) for j in want]] = q
        np.testing.assert_allclose(arm.frame_placement(q)[1], full.frame_placement(qf)[1], atol=1e-12)
        # a listed joint on the chain is locked as well (a 6-joint arm of a 7-joint one, say)
        if len(want) > 1:
            fewer = mpic.ArmModel(str(path), ee, [want[-1]])
            assert fewer.joint_names == want[:-1]
        checked += 1
    assert checked >= 8


def test_the_root_frame_has_no_chain():
    with pytest.raises(ValueError, match="ee_frame='universe': no joint moves it.*lock_off_chain"):
        mpic.ArmModel(str(IIWA14_XML), "universe")
    assert mpic.ArmModel(str(IIWA14_XML), "universe", lock_off_chain=False).dof == 7
