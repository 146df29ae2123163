"""The joint-limit rows (JL1)-(JL3) of the arm controller (docs/theory.md, docs/safety-edges.md),
each against an oracle: the braking-distance bound against a brute-force braking rollout, the
filtered joint motion against a brute-force rollout of q'' = nu under adversarial commands, the
filter's QP against an independent bounded least-squares solver (scipy), the out-of-reach
cases of the simulated iiwa 14 against their bounds, the limits against the model file."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import mpic
from mpic.assets import IIWA14_XML

sys.path.insert(0, str(Path(__file__).parent))
import edge_cases  # noqa: E402

DT = 0.002


def iiwa(**kw):
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    imp = mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 77.5, 63.2, 63.2, 63.2], [300, 300, 300, 500, 500, 500])
    return arm, mpic.ArmController(arm, imp, dt=DT, **kw)


def step(c, q, dq, u):
    z = np.zeros(6)
    return c.step(None, q, dq, z, z, z, z, u=np.asarray(u, float))


def brute_force_stop_distance(v, a, dt):
    """Distance a joint at speed v covers while braking at a per period (q += dt v after v is set)."""
    d = 0.0
    while v > 0.0:
        d += dt * v
        v -= a * dt
    return d


def brute_force_max_speed(d, a, dt):
    lo, hi = 0.0, 100.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if brute_force_stop_distance(mid, a, dt) <= d else (lo, mid)
    return lo


def test_limits_are_read_from_the_model_file():
    import mujoco
    arm, c = iiwa()
    m = mujoco.MjModel.from_xml_path(str(IIWA14_XML))
    rng = np.array([m.joint(n).range for n in arm.joint_names])
    np.testing.assert_allclose(arm.position_lower, rng[:, 0])
    np.testing.assert_allclose(arm.position_upper, rng[:, 1])
    # MJCF has no velocity limits: the documented default
    np.testing.assert_allclose(arm.velocity_limits, mpic.ArmModel.DEFAULT_JOINT_VELOCITY)
    b = c.joint_limit_bounds
    s = c.settings
    np.testing.assert_allclose(b["lower"], rng[:, 0] + s.joint_position_margin)
    np.testing.assert_allclose(b["upper"], rng[:, 1] - s.joint_position_margin)
    np.testing.assert_allclose(b["velocity"], (1 - s.joint_velocity_margin) * arm.velocity_limits)


def test_urdf_velocity_limits_and_a_frame_shared_by_a_joint_and_a_link(tmp_path):
    urdf = tmp_path / "two.urdf"
    link = ('<link name="{n}"><inertial><mass value="1"/><origin xyz="0 0 0.1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    joint = ('<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
             '<origin xyz="0 0 0.3"/><axis xyz="{ax}"/><limit lower="-1.5" upper="1.2" effort="50" velocity="{v}"/></joint>')
    urdf.write_text('<robot name="two">' + link.format(n="base") + link.format(n="upper") + link.format(n="wrist")
                    + joint.format(n="shoulder", p="base", c="upper", ax="0 1 0", v=1.7)
                    + joint.format(n="wrist", p="upper", c="wrist", ax="1 0 0", v=2.3) + "</robot>")
    arm = mpic.ArmModel(str(urdf), "wrist")   # "wrist" is a joint and a link: the link
    np.testing.assert_allclose(arm.velocity_limits, [1.7, 2.3])
    np.testing.assert_allclose(arm.position_lower, [-1.5, -1.5])
    np.testing.assert_allclose(arm.position_upper, [1.2, 1.2])
    R, p = arm.frame_placement(np.zeros(2))
    # the link frame sits at the joint's origin; what makes it the link's is the frame's type,
    # checked through a child offset: the link's com is 0.1 above it along its own z
    np.testing.assert_allclose(p, [0, 0, 0.6], atol=1e-12)
    with pytest.raises(ValueError, match="ee_frame='nothere': no such frame"):
        mpic.ArmModel(str(urdf), "nothere")
    # the Python model (the simulation's controller model) resolves it the same way
    from mpic.model.robot_model import RobotModel
    rm = RobotModel(urdf, "wrist")
    import pinocchio as pin
    assert rm.model.frames[rm.fid].type == pin.FrameType.BODY
    rm.update(np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(rm.x, [0, 0, 0.6], atol=1e-12)


@pytest.mark.parametrize("d", [1e-4, 0.003, 0.02, 0.1, 0.4])
def test_braking_bound_against_a_brute_force_braking_rollout(d):
    arm, c = iiwa()
    s = c.settings
    a = s.joint_brake_acceleration
    q = 0.5 * (arm.position_lower + arm.position_upper)
    up = c.joint_limit_bounds  # before a step: zeros; take the range from the bounds
    q[1] = arm.position_upper[1] - s.joint_position_margin - d
    step(c, q, np.zeros(7), np.zeros(6))
    vb = c.joint_limit_bounds["v_max"][1]
    v_lim = up["velocity"][1]
    expected = min(v_lim, brute_force_max_speed(d, a, DT))
    # never faster than a braking at a allows, and at most 1 % (or 2 a dt) slower
    assert brute_force_stop_distance(vb, a, DT) <= d + 1e-12
    assert vb >= expected - max(0.01 * expected, 2 * a * DT)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("posture", [False, True])
def test_joint_rollout_under_adversarial_commands_stays_in_range(seed, posture):
    """q'' = nu integrated exactly as the rows assume, under task accelerations that push the
    arm out of reach: every joint stays inside its range less the margin, every speed within
    its limit; without the rows the same commands leave the range (so the test can fail)."""
    rng = np.random.default_rng(seed)
    results = {}
    for rows in (True, False):
        arm, c = iiwa(joint_limits=rows)
        if posture:
            c.posture = (None, [30.0] * 7, [3.0] * 7)
        lo, hi = arm.position_lower, arm.position_upper
        r = np.random.default_rng(seed)
        q = lo + (hi - lo) * r.uniform(0.3, 0.7, 7)
        dq = np.zeros(7)
        b = c.joint_limit_bounds
        worst_pos, worst_vel = np.inf, 0.0
        u_dir = r.normal(size=6)
        u_dir /= np.linalg.norm(u_dir)
        for k in range(2000):
            if k % 400 == 0:
                u_dir = r.normal(size=6)
                u_dir /= np.linalg.norm(u_dir)
            out = step(c, q, dq, 4.0 * u_dir)
            assert np.all(np.isfinite(out.tau))
            dq = dq + DT * out.nu
            q = q + DT * dq
            worst_pos = min(worst_pos, np.min(np.minimum(q - lo, hi - q)))
            worst_vel = max(worst_vel, np.max(np.abs(dq) / b["velocity"]))
        results[rows] = (worst_pos, worst_vel)
    margin = c.settings.joint_position_margin
    pos_on, vel_on = results[True]
    assert pos_on >= margin - 1e-3, f"a joint came within {pos_on:.4f} rad of its range"
    assert vel_on <= 1.0 + 1e-9
    pos_off, vel_off = results[False]
    assert pos_off < margin - 1e-3 or vel_off > 1.0   # the commands do push past the rows
    del rng


@pytest.mark.parametrize("seed", range(6))
def test_filter_is_the_exact_bounded_least_squares_solution(seed):
    from scipy.optimize import lsq_linear
    rng = np.random.default_rng(100 + seed)
    arm, c = iiwa()
    s = c.settings
    lo, hi = arm.position_lower, arm.position_upper
    q = lo + (hi - lo) * rng.uniform(0.2, 0.8, 7)
    dq = rng.uniform(-0.3, 0.3, 7)
    for j in rng.choice(7, size=2, replace=False):   # two joints close to an end, moving toward it
        side = rng.choice([-1, 1])
        q[j] = (hi[j] if side > 0 else lo[j]) - side * (s.joint_position_margin + rng.uniform(0.005, 0.03))
        dq[j] = side * rng.uniform(0.3, 0.8)
    u = rng.normal(size=6) * 2.0
    out = step(c, q, dq, u)
    d = c.last_dynamics()
    J, a = d["J"], u - d["Jdot_qdot"]
    A = J @ J.T
    w = math.sqrt(max(np.linalg.det(A), 0.0))
    lam2 = 0.0
    if w < s.pinv_threshold:
        lam2 = (s.pinv_damping * (1 - w / s.pinv_threshold)) ** 2
    nu_ref = J.T @ np.linalg.solve(A + lam2 * np.eye(6), a)
    b = c.joint_limit_bounds
    lo_n, hi_n = b["nu_min"], b["nu_max"]
    if out.min_singular_value >= s.singular_value_threshold:
        assert np.any(nu_ref < lo_n - 1e-9) or np.any(nu_ref > hi_n + 1e-9), "the case must hit a row"
    rho, target = s.joint_regularization, nu_ref
    sigma = np.linalg.svd(J, compute_uv=False).min()
    assert out.min_singular_value >= sigma - 1e-9            # inverse iteration: from above
    eps = s.singular_value_threshold
    if out.min_singular_value < eps:                         # the singular zone (docs/theory.md 9)
        r = out.min_singular_value / eps
        rho = max(rho, s.pinv_damping ** 2 * (1 - r * r))
        target = -dq / s.singular_damping_time
    M = np.vstack([J, math.sqrt(rho) * np.eye(7)])
    rhs = np.concatenate([a, math.sqrt(rho) * target])
    ref = lsq_linear(M, rhs, bounds=(lo_n, hi_n), method="bvls", tol=1e-14).x
    np.testing.assert_allclose(out.nu, ref, atol=1e-6 * (1 + np.abs(ref).max()))
    assert np.all(out.nu >= lo_n - 1e-12) and np.all(out.nu <= hi_n + 1e-12)
    # the task acceleration reported is the one the joints give
    np.testing.assert_allclose(out.u_applied, J @ out.nu + d["Jdot_qdot"], atol=1e-9)
    np.testing.assert_array_equal(out.u, u)      # what the law (here the caller) asked for
    assert out.flags & (int(mpic.ArmFlag.JOINT_LIMIT) | int(mpic.ArmFlag.JOINT_VELOCITY_LIMIT))


def test_rows_leave_a_command_inside_them_untouched():
    arm, c0 = iiwa(joint_limits=False)
    _, c1 = iiwa()
    q = np.array([0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0])   # far from ranges and singular poses
    for k in range(5):
        u = np.array([0.1, -0.2, 0.05, 0.0, 0.1, 0.0]) * (k + 1)
        o0, o1 = step(c0, q, np.zeros(7), u), step(c1, q, np.zeros(7), u)
        np.testing.assert_array_equal(o0.tau, o1.tau)
        assert o1.flags & (int(mpic.ArmFlag.JOINT_LIMIT) | int(mpic.ArmFlag.JOINT_VELOCITY_LIMIT)) == 0


def test_a_state_beyond_the_range_gives_a_finite_command_back_toward_it():
    arm, c = iiwa()
    q = 0.5 * (arm.position_lower + arm.position_upper)
    q[1] = arm.position_upper[1] + 0.1       # past the end
    dq = np.zeros(7)
    dq[1] = 1.5                              # and still moving out
    out = step(c, q, dq, [0, 0, 0, 0, 0, 0])
    assert np.all(np.isfinite(out.tau)) and np.all(np.abs(out.tau) <= c.torque_limits)
    assert out.nu[1] <= -c.settings.joint_correction_acceleration + 1e-9
    assert out.limit_joint == 1 and out.flags & int(mpic.ArmFlag.JOINT_LIMIT)


@pytest.mark.parametrize("case", list(edge_cases.CASES))
def test_out_of_reach_waypoints_hold_the_speed_bound_and_the_ranges(case):
    m = edge_cases.measure(edge_cases.CASES[case], "mpic", True)
    assert m["peak_speed"] <= 1.05 * edge_cases.BOUND, m
    assert m["closest_deg"] >= 1.0, m
    assert m["final_speed"] < 0.01 and m["final_drift"] < 0.005, m   # the tool stopped
    assert any("at its limit from t = " in s or "singular pose from t = " in s for s in m["messages"]), m


@pytest.mark.parametrize("case", list(edge_cases.CASES))
def test_out_of_reach_waypoints_under_ic_keep_the_ranges(case):
    m = edge_cases.measure(edge_cases.CASES[case], "ic", True)
    assert m["closest_deg"] >= 1.0, m
    assert m["final_speed"] < 0.01, m
    # the IC's safety filter (TV1)-(TV2) keeps the task speed bound the MPIC keeps
    assert m["peak_speed"] <= 1.05 * edge_cases.BOUND, m
    assert any("task speed bound held from t = " in s for s in m["messages"]), m


# ------------------------------------------------------------------ the IC's task speed filter
def _pin_model():
    import pinocchio as pin
    m = pin.buildModelFromMJCF(str(IIWA14_XML))
    return pin, m, m.createData(), m.getFrameId("tip")


@pytest.mark.parametrize("seed", range(4))
def test_task_speed_filter_against_a_rollout_of_the_joint_motion(seed):
    """IC with task_velocity_filter: q'' = nu integrated as the torque law assumes under
    adversarial task accelerations (random directions, 6 m/s^2); the true tool speed, from
    Pinocchio's Jacobian at each new state (independent of the controller's terms), stays
    within the 0.15 m/s bound per axis to 5 %, with the joint rows on; without the filter the
    same commands break it (so the test can fail)."""
    pin, pm, pd, fid = _pin_model()
    bound = 0.15
    peak = {}
    for on in (True, False):
        arm, c = iiwa(task_velocity_filter=on)
        c.task_velocity_limits = ([-bound] * 3 + [-np.inf] * 3, [bound] * 3 + [np.inf] * 3)
        assert c.task_velocity_filter_active == on
        lo, hi = arm.position_lower, arm.position_upper
        r = np.random.default_rng(seed)
        q = lo + (hi - lo) * r.uniform(0.3, 0.7, 7)
        dq = np.zeros(7)
        worst, closest = 0.0, np.inf
        for k in range(1500):
            if k % 300 == 0:
                u_dir = r.normal(size=6)
                u_dir /= np.linalg.norm(u_dir)
            out = step(c, q, dq, 6.0 * u_dir)
            assert np.all(np.isfinite(out.tau)) and np.all(np.isfinite(out.nu))
            dq = dq + DT * out.nu
            q = q + DT * dq
            J = pin.computeFrameJacobian(pm, pd, q, fid, pin.LOCAL_WORLD_ALIGNED)
            worst = max(worst, float(np.max(np.abs(J[:3] @ dq))))
            closest = min(closest, float(np.min(np.minimum(q - lo, hi - q))))
        peak[on] = worst
        if on:
            assert closest >= c.settings.joint_position_margin - 1e-3
            assert c.events()["task_velocity_steps"] > 0
    assert peak[True] <= 1.05 * bound, peak
    assert peak[False] > 1.5 * bound, peak


def test_task_speed_filter_leaves_mpic_and_an_unbounded_ic_untouched():
    """The filter is the IC's: off by default, inactive under MPIC; a command inside the bound
    passes bit for bit."""
    arm, c0 = iiwa()
    _, c1 = iiwa(task_velocity_filter=True)
    c1.task_velocity_limits = ([-0.15] * 6, [0.15] * 6)
    assert not c0.task_velocity_filter_active and c1.task_velocity_filter_active
    q = 0.5 * (arm.position_lower + arm.position_upper)
    u = np.array([0.1, -0.2, 0.05, 0.1, 0.0, -0.1])     # from rest: within the box for one step
    a, b = step(c0, q, np.zeros(7), u), step(c1, q, np.zeros(7), u)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert not b.flags & int(mpic.ArmFlag.TASK_VELOCITY_LIMIT)
    imp = mpic.Impedance([5] * 6, [77.5] * 6, [300] * 6)
    mp = mpic.MPIC(imp, dt=DT)
    c2 = mpic.ArmController(arm, imp, dt=DT, controller=mp, task_velocity_filter=True)
    c2.task_velocity_limits = ([-0.15] * 6, [0.15] * 6)
    assert not c2.task_velocity_filter_active


def test_task_speed_limits_are_checked_at_setup():
    _, c = iiwa(task_velocity_filter=True)
    with pytest.raises(ValueError, match=r"task velocity_max\[2\]: must be >= 0"):
        c.task_velocity_limits = ([-1.0] * 6, [1.0, 1.0, -0.1, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=r"task velocity_min\[0\]: must be <= 0"):
        c.task_velocity_limits = ([float("nan")] + [-1.0] * 5, [1.0] * 6)
    with pytest.raises(ValueError, match="task_correction_acceleration"):
        iiwa(task_correction_acceleration=0.0)


@pytest.mark.parametrize("case", list(edge_cases.CASES))
def test_out_of_reach_waypoints_on_the_fr3_hold_the_bound_under_ic(case):
    """The same cases on another arm (the FR3, its URDF limits): the IC's filter keeps the bound."""
    m = edge_cases.measure(edge_cases.CASES[case], "ic", True, robot="fr3")
    assert m["peak_speed"] <= 1.05 * edge_cases.BOUND, m
    assert m["closest_deg"] >= 1.0, m
    assert m["final_speed"] < 0.01, m


def test_robot_drivers_take_the_ic_speed_bound_of_a_task_file(tmp_path):
    """mpic run --config: an IC task with task_velocity_filter hands the file's velocity box
    to the driver (the drivers set it on their ArmController); without the setting nothing."""
    import argparse
    from mpic.cli.run import _from_config
    ap = argparse.ArgumentParser(prog="mpic run")
    p = tmp_path / "ic.yaml"
    p.write_text("controller: {type: ic}\nlimits: {velocity_min: -0.15, velocity_max: 0.12}\n"
                 "arm_controller: {task_velocity_filter: true}\n")
    _, _, online = _from_config(ap, str(p), 0.001)
    lim = online["limits"]
    np.testing.assert_allclose(lim.velocity_max[:3], 0.12)
    np.testing.assert_allclose(lim.velocity_min[:3], -0.15)
    p.write_text("controller: {type: ic}\nlimits: {velocity_min: -0.15, velocity_max: 0.12}\n")
    _, _, online = _from_config(ap, str(p), 0.001)
    assert "limits" not in online
