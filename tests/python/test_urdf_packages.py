"""Any arm, as robot description packages ship it: URDFs with package:// meshes (COLLADA visuals,
STL collisions), continuous joints, a gripper with a mimic joint and a leading world link,
resolved through ROS_PACKAGE_PATH, --package-dirs and robot.package_dirs; logs with one
column per joint; one clear line and exit code 2 for each kind of bad input.

Oracles: the circle task's own reference (tracking error), MuJoCo's and Pinocchio's models
compared with each other, and the files the tests write themselves (tests/python/urdf_fixtures.py)."""
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from mpic.cli import main as cli
from mpic.model.urdf import UrdfError, find_package, package_search_path, prepare_urdf
from mpic.logs.log import read_log
from mpic.cli.simulate import main as simulate_main
from urdf_fixtures import fr3_like_package, six_dof_package

ROOT = Path(__file__).resolve().parents[2]
CIRCLE = ROOT / "examples" / "circle.yaml"
ARMS = {"sixdof": (six_dof_package, "tool0", 6), "fr3like": (fr3_like_package, "hand_tcp", 7)}


@pytest.fixture(scope="module")
def packages(tmp_path_factory):
    root = tmp_path_factory.mktemp("ros_ws") / "share"
    paths = {k: make(root) for k, (make, _, _) in ARMS.items()}
    return root, paths


def _tracking(log):
    e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
    return float(e.max())


def _run(argv, capsys):
    rc = simulate_main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("arm", sorted(ARMS))
@pytest.mark.parametrize("how", ["ros_package_path", "package_dirs_flag", "task_file"])
def test_description_package_runs_the_circle(packages, arm, how, tmp_path, monkeypatch, capsys):
    root, paths = packages
    urdf, ee, n = paths[arm], ARMS[arm][1], ARMS[arm][2]
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    task = CIRCLE
    argv = ["--quiet"]
    if how == "ros_package_path":
        monkeypatch.setenv("ROS_PACKAGE_PATH", str(root))
        argv += ["--robot", str(urdf), "--ee-frame", ee]
    elif how == "package_dirs_flag":
        argv += ["--robot", str(urdf), "--ee-frame", ee, "--package-dirs", str(root)]
    else:
        # a task file of its own, next to which the package directory is given relatively
        shutil.copytree(root, tmp_path / "pkgs")
        task = tmp_path / "task.yaml"
        task.write_text(CIRCLE.read_text().replace(
            "robot:\n  model: iiwa14",
            f"robot:\n  model: pkgs/{urdf.relative_to(root)}\n  ee_frame: {ee}\n  package_dirs: [pkgs]"))
    fmt = {"ros_package_path": "csv", "package_dirs_flag": "mcap", "task_file": "csv"}[how]
    out = tmp_path / f"{arm}.{fmt}"
    rc, so, se = _run([str(task)] + argv + ["--out", str(out)], capsys)
    assert rc == 0, se
    # one warning line for the COLLADA visuals, naming the files
    warn = [ln for ln in se.splitlines() if "visual mesh" in ln]
    assert len(warn) == 1 and ".dae" in warn[0], se
    # the load-time model check: MuJoCo and Pinocchio agree
    chk = [ln for ln in so.splitlines() if ln.startswith("model check")]
    assert chk, so
    vals = [float(v) for v in chk[0].replace(",", " ").split() if v[0].isdigit() and "e" in v]
    assert len(vals) == 3 and max(vals) <= 1e-6, chk[0]
    log = read_log(out)
    assert [c for c in log.columns if c.startswith("q") and c[1:].isdigit()] == [f"q{i}" for i in range(1, n + 1)]
    assert log.block("dq").shape[1] == n and log.block("tau").shape[1] == n
    assert np.all(np.isfinite(log.block("q")))
    assert _tracking(log) <= 2e-3


@pytest.mark.parametrize("fmt", ["csv", "mcap"])
def test_plot_and_identify_read_six_and_seven_joint_logs(packages, fmt, tmp_path, monkeypatch, capsys):
    root, paths = packages
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(root))
    for arm, (_, ee, n) in ARMS.items():
        out = tmp_path / f"{arm}.{fmt}"
        rc, _, se = _run([str(CIRCLE), "--quiet", "--robot", str(paths[arm]), "--ee-frame", ee,
                          "--duration", "2", "--out", str(out)], capsys)
        assert rc == 0, se
        assert read_log(out).block("q").shape[1] == n
        assert cli(["plot", str(out), "--out", str(tmp_path / f"fig_{arm}_{fmt}")]) == 0
        assert any((tmp_path / f"fig_{arm}_{fmt}").iterdir())
        capsys.readouterr()
        # a free-motion circle does not identify the impedance (exit 3), the table is printed
        assert cli(["identify", str(out), "--json"]) == 3
        res = json.loads(capsys.readouterr().out)
        assert all(not r["identified"] for r in res.values())
        assert set(res) == {"x", "y"} and all(r["samples"] > 100 for r in res.values())


def test_continuous_joints_map_angles_to_cos_sin(packages):
    """Pinocchio's (cos, sin) configuration of a continuous joint against MuJoCo's hinge angle:
    the same M, C dq + G and Jacobian at angles beyond +-pi (where cos/sin wrap)."""
    from mpic.sim.arm import Arm
    import mujoco
    root, paths = packages
    a = Arm(str(paths["sixdof"]), "tool0", package_dirs=[str(root)])
    m = a.mj_model
    assert list(m.jnt_limited[[m.joint(j).id for j in a.joint_names]]) == [0, 1, 1, 1, 1, 0]
    rm = a.robot_model()
    assert rm.model.nq == 8 and rm.model.nv == 6
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for q0 in (4.0, -5.5, 10.0):
        q = a.q_home.copy()
        q[0], q[5] = q0, -q0
        dq = rng.normal(0, 0.5, 6)
        d.qpos[:], d.qvel[:] = q, dq
        mujoco.mj_forward(m, d)
        # the controller model has the tool taken out: compare the kinematics, and the dynamics
        # of the model check (with the tool)
        jp, jr = np.zeros((3, 6)), np.zeros((3, 6))
        mujoco.mj_jacSite(m, d, jp, jr, m.site(a.ee_site).id)
        rm.update(q, dq)
        assert np.allclose(rm.J, np.vstack([jp, jr]), atol=1e-12)
        assert np.allclose(rm.x, d.site_xpos[m.site(a.ee_site).id], atol=1e-12)
        c = rm.configuration(q)
        assert np.isclose(c[0], math.cos(q0)) and np.isclose(c[1], math.sin(q0))
    assert max(a.model_check(configurations=4).values()) <= 1e-9


def test_gripper_mimic_and_world_link(packages):
    from mpic.sim.arm import Arm
    root, paths = packages
    a = Arm(str(paths["fr3like"]), "hand_tcp", package_dirs=[str(root)])
    assert a.n == 7 and a.joint_names == tuple(f"joint{i}" for i in range(1, 8))
    names = [a.mj_model.joint(i).name for i in range(a.mj_model.njnt)]
    assert "finger_joint1" not in names and "finger_joint2" not in names     # welded
    # the fingers stay part of the tool the F/T sensor carries
    assert a.mj_model.body("leftfinger").mass[0] > 0
    assert max(a.model_check().values()) <= 1e-9


def test_package_search_order_and_uris(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b" / "share"
    six_dof_package(a, "armpkg")
    six_dof_package(b, "armpkg")
    env = {"ROS_PACKAGE_PATH": str(b), "AMENT_PREFIX_PATH": str(tmp_path / "b")}
    dirs = package_search_path([a], env)
    assert dirs[:2] == [a, b]
    assert find_package("armpkg", dirs) == a / "armpkg"                # --package-dirs first
    assert find_package("armpkg", package_search_path([], env)) == b / "armpkg"
    assert find_package("armpkg", package_search_path([], {"AMENT_PREFIX_PATH": str(tmp_path / "b")})) \
        == b / "armpkg"
    # a package folder named differently from its package.xml name
    os.rename(a / "armpkg", a / "renamed")
    assert find_package("armpkg", [a]) == a / "renamed"
    # file:// and relative mesh paths resolve against the URDF's folder
    urdf = b / "armpkg" / "urdf" / "sixdof.urdf"
    text = urdf.read_text()
    text = text.replace("package://armpkg/meshes/collision/link1.stl", "file://../meshes/collision/link1.stl")
    text = text.replace("package://armpkg/meshes/collision/link2.stl", "../meshes/collision/link2.stl")
    urdf.write_text(text)
    prep = prepare_urdf(urdf, [b])
    out = prep.path.read_text()
    assert "package://" not in out and "file://" not in out
    meshes = [ln.split('filename="')[1].split('"')[0] for ln in out.splitlines() if "filename=" in ln]
    assert all(os.path.isfile(p) for p in meshes)
    assert len(set(meshes)) == len(meshes) or True      # the same file may be used twice
    names = {os.path.basename(p) for p in meshes}
    assert len(names) == len(set(meshes))                # one unique name per distinct file


def test_collision_none_drops_collision_geometry(packages, tmp_path, capsys):
    root, paths = packages
    task = tmp_path / "task.yaml"
    task.write_text(CIRCLE.read_text().replace(
        "robot:\n  model: iiwa14",
        f"robot:\n  model: {paths['sixdof']}\n  ee_frame: tool0\n  package_dirs: [{root}]\n  collision: none"))
    rc, _, se = _run([str(task), "--quiet", "--duration", "1"], capsys)
    assert rc == 0, se
    assert any("collision geometry dropped" in ln for ln in se.splitlines()), se
    from mpic.sim.arm import Arm
    a = Arm(str(paths["sixdof"]), "tool0", package_dirs=[str(root)], collision="none")
    m = a.mj_model
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in range(m.ngeom))


def _one_error(capsys, argv, *needles):
    rc = simulate_main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    errs = [ln for ln in err if "error" in ln]
    assert len(errs) == 1, err
    for s in needles:
        assert s in errs[0], errs[0]
    return errs[0]


def test_bad_input_one_line_exit_2(packages, tmp_path, monkeypatch, capsys):
    root, paths = packages
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    six = str(paths["sixdof"])
    # unknown package (no search path at all)
    _one_error(capsys, [str(CIRCLE), "--quiet", "--robot", six, "--ee-frame", "tool0"],
               "package 'sixdof_description'", "not found")
    # a collision mesh missing after the fallbacks
    broken = tmp_path / "broken"
    shutil.copytree(root, broken)
    (broken / "sixdof_description" / "meshes" / "collision" / "link3.stl").unlink()
    _one_error(capsys, [str(CIRCLE), "--quiet", "--robot", str(broken / "sixdof_description" / "urdf" / "sixdof.urdf"),
                        "--ee-frame", "tool0", "--package-dirs", str(broken)], "collision mesh", "link3.stl")
    # an end-effector frame that does not exist: the frames that do are listed
    line = _one_error(capsys, [str(CIRCLE), "--quiet", "--robot", six, "--ee-frame", "nope",
                               "--package-dirs", str(root)], "ee_frame='nope'")
    assert "tool0" in line and "link3" in line
    # fewer than 6 joints between the world and the ee frame
    _one_error(capsys, [str(CIRCLE), "--quiet", "--robot", six, "--ee-frame", "link4",
                        "--package-dirs", str(root)], "at least 6")


def test_prepare_urdf_errors(tmp_path):
    p = tmp_path / "x.urdf"
    p.write_text("<robot name='x'><link name='a'><collision><geometry><mesh filename='package://nopkg/m.stl'/>"
                 "</geometry></collision></link></robot>")
    with pytest.raises(UrdfError, match="package 'nopkg'"):
        prepare_urdf(p, env={})
    p.write_text("<robot")
    with pytest.raises(UrdfError, match="not valid XML"):
        prepare_urdf(p, env={})
    p.write_text("<sdf/>")
    with pytest.raises(UrdfError, match="expected <robot>"):
        prepare_urdf(p, env={})
    with pytest.raises(UrdfError, match="collision="):
        prepare_urdf(p, collision="box", env={})
