"""Controller-side model (Pinocchio) against MuJoCo, and the task-space linearization of the
C++ arm controller on it."""
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from mpic.assets import IIWA14_XML, TORQUE_LIMITS
from mpic.model.robot_model import RobotModel, rotation_error
from mpic.sim.scene import build_scene

from conftest import SHARED_DIR

DRAKE_URDF = SHARED_DIR / "robots" / "drake" / "iiwa14_no_collision_core.urdf"


@pytest.fixture(scope="module")
def robot():
    return RobotModel.from_mjcf()


@pytest.fixture(scope="module")
def mj():
    m = build_scene(obstacle=None, table=False)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT   # no self/env contacts
    return m, mujoco.MjData(m)


def test_dynamics_match_mujoco(robot, mj):
    """Acceptance 5: M (+armature), bias C+G and J agree with MuJoCo to 1e-9."""
    m, d = mj
    rng = np.random.default_rng(1)
    sid = m.site("tip").id
    worst = np.zeros(4)
    for _ in range(25):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v = rng.normal(0, 1.0, 7)
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_forward(m, d)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, M)                 # includes armature
        jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        robot.update(q, v)
        worst = np.maximum(worst, [
            np.abs(M - robot.M).max(),
            np.abs(d.qfrc_bias - robot.nle).max(),             # excludes passive damping
            np.abs(np.vstack([jp, jr]) - robot.J).max(),
            np.abs(d.site_xpos[sid] - robot.x).max(),
        ])
        # stand-alone queries agree with the per-step pass
        assert np.allclose(robot.mass_matrix(q), robot.M, atol=1e-12)
        assert np.allclose(robot.nonlinear_effects(q, v), robot.nle, atol=1e-12)
        assert np.allclose(robot.jacobian(q), robot.J, atol=1e-12)
        assert np.allclose(robot.Minv @ robot.M, np.eye(7), atol=1e-9)
        assert np.allclose(robot.gravity(q) + robot.coriolis(q, v), robot.nle, atol=1e-9)
    print("max |dM|, |dbias|, |dJ|, |dx| =", worst)
    assert np.all(worst < 1e-9), worst


def test_armature_and_damping_from_mjcf(robot, mj):
    m, _ = mj
    assert np.allclose(robot.model.armature, m.dof_armature)
    assert np.allclose(robot.damping, m.dof_damping)
    assert np.allclose(robot.tau_max, TORQUE_LIMITS)
    assert np.allclose(m.actuator_ctrlrange[:, 1], TORQUE_LIMITS)
    assert np.allclose(m.actuator_forcerange[:, 1], TORQUE_LIMITS)
    assert np.allclose(np.degrees(m.jnt_range[:, 1]), [170, 120, 170, 120, 170, 120, 175], atol=1e-6)


def test_jdot_qdot_matches_finite_difference(robot):
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(robot.q_lower, robot.q_upper) * 0.8
        v = rng.normal(0, 1.0, 7)
        eps = 1e-6
        # d/dt (J v) at constant v  =  J' v
        Jdv = (robot.jacobian(q + eps * v) - robot.jacobian(q - eps * v)) @ v / (2 * eps)
        assert np.allclose(robot.jdot_qdot(q, v), Jdv, atol=1e-6)


def _arm(robot, **kw):
    """The C++ arm controller on this model (IC; the tests pass u themselves)."""
    import mpic
    imp = mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 31.6, 63.2, 63.2, 63.2],
                         [300, 300, 50, 500, 500, 500])
    kw.setdefault("joint_limits", False)   # eqs. 1-4 as written (the rows: test_joint_limits.py)
    return mpic.ArmController(robot.arm_model(), imp, 0.002, **kw)


def _torque(ctl, q, v, u, f=np.zeros(6)):
    z = np.zeros(6)
    return ctl.step(float("nan"), q, v, f, z, z, z, u=u)


def test_linearization_is_exact_on_the_model(robot):
    """eqs. 2-4 on the model itself: forward dynamics of the arm controller's torque gives
    J q'' + J' q' = u, also with a posture torque (dynamically consistent nullspace) and
    an external wrench compensated by J^T f_ext."""
    rng = np.random.default_rng(3)
    mdl = robot.model
    data = mdl.createData()
    checked = 0
    for _ in range(10):
        q = rng.uniform(robot.q_lower, robot.q_upper) * 0.8
        v = rng.normal(0, 0.5, 7)
        u = rng.normal(0, 1.0, 6)
        f = rng.normal(0, 5.0, 6)
        ctl, free = _arm(robot), _arm(robot)      # friction compensation off: ABA has no damping
        ctl.posture = (q + rng.normal(0, 0.5, 7), 5.0, 1.0)
        out = _torque(ctl, q, v, u, f)
        if out.manipulability < robot.pinv_threshold:
            continue                         # damped pseudo-inverse: not exact there
        robot.update(q, v)
        # plant: M q'' + C + G = tau - J^T f_ext  (eq. 1)
        qdd = pin.aba(mdl, data, q, v, out.tau - robot.J.T @ f)
        a = robot.J @ qdd + robot.Jdot_qdot
        assert np.allclose(a, u, atol=1e-8), (a, u)
        # the posture torque changes the joint motion but not the task acceleration
        qdd0 = pin.aba(mdl, data, q, v, _torque(free, q, v, u, f).tau - robot.J.T @ f)
        assert np.linalg.norm(qdd - qdd0) > 1e-3
        checked += 1
    assert checked >= 5


def test_torque_clipping(robot):
    import mpic
    q = np.array([0, 0.86, 0, -1.66, 0, 0.62, 0])
    out = _torque(_arm(robot), q, np.zeros(7), np.array([0, 0, 0, 0, 0, 5000.0]))
    assert out.flags & int(mpic.ArmFlag.SATURATED)
    assert np.all(np.abs(out.tau) <= robot.tau_max + 1e-12)
    assert np.isclose(np.abs(out.tau[6]), robot.tau_max[6])


def test_damped_pseudo_inverse_near_singularity(robot):
    import mpic
    q = np.zeros(7)                    # stretched out: singular
    out = _torque(_arm(robot), q, np.zeros(7), np.array([0.1, 0, 0, 0, 0, 0]))
    assert out.manipulability < robot.pinv_threshold
    assert out.flags & int(mpic.ArmFlag.SINGULAR)
    assert np.all(np.isfinite(out.tau)) and np.abs(out.tau).max() < 1e4


def test_rotation_error_convention():
    R_ref = pin.rpy.rpyToMatrix(np.pi, 0.0, 0.3)
    for axis in np.eye(3):
        R = pin.exp3(0.01 * axis) @ R_ref            # small rotation about a WORLD axis
        assert np.allclose(rotation_error(R, R_ref), 0.01 * axis, atol=1e-12)
    # equals log(R_ref^T R) expressed in the task (world) axes
    R = pin.exp3(np.array([0.1, -0.2, 0.05])) @ R_ref
    assert np.allclose(rotation_error(R, R_ref), R_ref @ pin.log3(R_ref.T @ R))


def test_wrench_transfer_to_tip(robot):
    """ArmController.sensor_wrench: a force F at the sensor origin is F plus the moment
    (s - t) x F about the tip, in world axes; f_ext adds the tool's weight at its centre of mass."""
    q = np.array([0.2, 0.7, -0.1, -1.5, 0.3, 0.9, 0.4])
    ctl = _arm(robot)
    m, c = 0.7, np.array([0.01, -0.02, 0.05])                 # tool mass [kg], com in the sensor frame
    ctl.set_ft_sensor("ft_site", m, c)
    s, R_s = robot.frame_pose(q, "ft_site")
    t, _ = robot.frame_pose(q)
    F_s = np.array([1.0, -2.0, 3.0])
    T_s = np.array([0.1, 0.2, -0.3])
    f_ext, f_ff = ctl.sensor_wrench(q, np.r_[F_s, T_s])
    assert np.allclose(f_ff[:3], R_s @ F_s, atol=1e-12)
    assert np.allclose(f_ff[3:], R_s @ T_s + np.cross(s - t, R_s @ F_s), atol=1e-12)
    W = m * np.array([0, 0, -9.81])                          # the weight, at the tool's com (world)
    com_w = s + R_s @ c
    assert np.allclose(f_ext[:3], f_ff[:3] + W, atol=1e-12)
    assert np.allclose(f_ext[3:], f_ff[3:] + np.cross(com_w - t, W), atol=1e-12)
    with pytest.raises(ValueError, match="frame='base': must be rigidly attached"):
        ctl.set_ft_sensor("base", m, c)
    with pytest.raises(ValueError, match="needs set_ft_sensor"):
        _arm(robot).sensor_wrench(q, np.zeros(6))


@pytest.mark.skipif(not DRAKE_URDF.is_file(), reason="Drake iiwa14 URDF not available")
def test_urdf_model_loads_and_agrees(robot):
    """Acceptance 5b: the URDF path works; the flange frame agrees with the MJCF."""
    ur = RobotModel.from_urdf(DRAKE_URDF, "iiwa_link_ee_kuka")
    assert ur.n == 7
    assert np.allclose(ur.tau_max, TORQUE_LIMITS)
    rng = np.random.default_rng(4)
    for q in [np.zeros(7)] + [rng.uniform(robot.q_lower, robot.q_upper) for _ in range(5)]:
        x_u, R_u = ur.frame_pose(q)
        x_m, R_m = robot.frame_pose(q, "flange")
        assert np.linalg.norm(x_u - x_m) < 2e-3, (q, x_u, x_m)
        assert np.abs(R_u - R_m).max() < 1e-6
        ur.update(q, np.zeros(7))
        assert np.all(np.linalg.eigvalsh(ur.M) > 0)
    x0, _ = ur.frame_pose(np.zeros(7))
    assert np.isclose(x0[2], 1.306, atol=1e-9)      # 0.36 + 0.42 + 0.4 + 0.081 + 0.045


def test_bad_inputs(robot):
    with pytest.raises(ValueError, match="ee_frame"):
        RobotModel(IIWA14_XML, "no_such_frame")
    with pytest.raises(ValueError, match="path"):
        RobotModel("/nonexistent/robot.urdf")
    with pytest.raises(ValueError, match="armature"):
        RobotModel.from_mjcf(armature=[0.1, 0.2])
    with pytest.raises(ValueError, match="q"):
        robot.update(np.zeros(6), np.zeros(7))
    import mpic
    out = _torque(_arm(robot), np.zeros(7), np.zeros(7), np.zeros(3))   # u of the wrong size
    assert out.flags & int(mpic.ArmFlag.MALFORMED) and np.all(np.isfinite(out.tau))
