"""The MPIC's joint-limit rows (JR1)-(JR4) (docs/theory.md §9): the task velocity box that the
arm controller hands the QP each tick, against oracles: the box's vertices mapped through an
independently computed damped J+ (Pinocchio's Jacobian) keep the joint bounds (JL1); a
brute-force kinematic rollout of the joint motion under adversarial task velocities from the
box keeps every joint in its range; the out-of-reach cases of the simulated iiwa 14 with the
filter (JL3) off keep the ranges and the speed bound."""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

import mpic
from mpic.assets import IIWA14_XML

sys.path.insert(0, str(Path(__file__).parent))
import edge_cases  # noqa: E402

DT = 0.002
BOUND = 0.15
IMP = mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 77.5, 63.2, 63.2, 63.2], [300, 300, 300, 500, 500, 500])


def controller(rows=True, **kw):
    lim = mpic.Limits(6)
    lim.velocity_min = [-BOUND] * 3 + [-np.inf] * 3
    lim.velocity_max = [BOUND] * 3 + [np.inf] * 3
    mp = mpic.MPIC(IMP, dt=DT, horizon=5, limits=lim)
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    # these tests move the joints kinematically (no torque makes the motion): the observer would
    # read it as a contact on a link and brake, so the collision / mismatch detection is off
    kw.setdefault("collision_detection", False)
    kw.setdefault("mismatch_detection", False)
    return arm, mpic.ArmController(arm, IMP, dt=DT, controller=mp, joint_limit_rows=rows, **kw)


def pin_jacobian():
    import pinocchio as pin
    m = pin.buildModelFromMJCF(str(IIWA14_XML))
    d, fid = m.createData(), m.getFrameId("tip")
    return lambda q: pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)


def step(c, q, dq, t):
    z = np.zeros(6)
    ref = np.zeros((c.horizon, 6))
    return c.step(t, q, dq, z, ref, ref, ref)


def near_limit_state(arm, r):
    """A random state with one or two joints close to (or moving fast toward) a range's end."""
    lo, hi = arm.position_lower, arm.position_upper
    q = lo + (hi - lo) * r.uniform(0.2, 0.8, 7)
    dq = r.uniform(-0.5, 0.5, 7)
    for i in r.choice(7, size=r.integers(1, 3), replace=False):
        side = r.integers(2)
        gap = r.uniform(0.05, 0.25)
        q[i] = hi[i] - gap if side else lo[i] + gap
        dq[i] = r.uniform(0.0, 0.8) * (1 if side else -1)
    return q, dq


@pytest.mark.parametrize("seed", range(6))
def test_box_vertices_through_an_independent_pseudo_inverse_keep_the_joint_bounds(seed):
    pinJ = pin_jacobian()
    arm, c = controller()
    assert c.joint_limit_rows_active
    lam = c.settings.joint_row_damping
    r = np.random.default_rng(seed)
    shrunk = 0
    for trial in range(20):
        q, dq = near_limit_state(arm, r)
        out = step(c, q, dq, trial * DT)
        assert np.all(np.isfinite(out.tau))
        rows = c.joint_limit_rows
        b = c.joint_limit_bounds  # (JL1): v_min, v_max of the next tick
        J = pinJ(q)
        P = J.T @ np.linalg.inv(J @ J.T + lam ** 2 * np.eye(6))
        np.testing.assert_allclose(rows["pinv"], P, atol=1e-8)
        lo, hi = rows["velocity_min"][:3], rows["velocity_max"][:3]
        assert np.all(lo <= 1e-12) and np.all(hi >= -1e-12)
        assert np.all(lo >= -BOUND - 1e-12) and np.all(hi <= BOUND + 1e-12)
        w = (J @ dq)[3:]  # the axes without rows at their current speed
        # (JR3)'s guarantee: the box adds nothing toward a bound that the axes without rows
        # (here the rotation, at its current speed) or a state beyond it already use up
        rest = P[:, 3:] @ w
        vmax, vmin = np.maximum(b["v_max"], rest), np.minimum(b["v_min"], rest)
        vmax, vmin = np.maximum(vmax, 0.0), np.minimum(vmin, 0.0)
        setup_violates = False
        for corner in itertools.product(*zip(lo, hi)):
            qd = P @ np.concatenate([corner, w])
            assert np.all(qd <= vmax + 1e-9) and np.all(qd >= vmin - 1e-9), (trial, qd, vmin, vmax)
        for corner in itertools.product(*zip([-BOUND] * 3, [BOUND] * 3)):
            qd = P @ np.concatenate([corner, w])
            setup_violates |= bool(np.any(qd > vmax + 1e-9) or np.any(qd < vmin - 1e-9))
        if setup_violates:
            shrunk += 1
            assert out.flags & int(mpic.ArmFlag.JOINT_LIMIT_ROWS)
    assert shrunk >= 3  # the cases exercise the rows (the setup box alone would break the bounds)


@pytest.mark.parametrize("seed", range(4))
def test_rollout_of_the_joint_motion_under_adversarial_box_velocities_keeps_the_ranges(seed):
    """q' = J+ p' with p' the box vertex that drives the joints hardest toward their ranges'
    ends, re-chosen every tick; the joints stay inside the range shrunk by the margin (to a
    tolerance for the discrete step). Without the rows (the setup box) the rollout leaves it."""
    pinJ = pin_jacobian()
    closest = {}
    for rows in (True, False):
        arm, c = controller(rows=rows)
        lam = c.settings.joint_row_damping
        margin = c.settings.joint_position_margin
        lo_q, hi_q = arm.position_lower + margin, arm.position_upper - margin
        r = np.random.default_rng(seed)
        q = arm.position_lower + (arm.position_upper - arm.position_lower) * r.uniform(0.3, 0.7, 7)
        dq = np.zeros(7)
        worst = np.inf
        for k in range(2500):
            if k % 500 == 0:
                pref = r.choice([-1.0, 1.0], size=3)  # which corner the adversary prefers
            step(c, q, dq, k * DT)
            J = pinJ(q)
            P = J.T @ np.linalg.inv(J @ J.T + lam ** 2 * np.eye(6))
            if rows:
                lo, hi = c.joint_limit_rows["velocity_min"][:3], c.joint_limit_rows["velocity_max"][:3]
            else:
                lo, hi = np.full(3, -BOUND), np.full(3, BOUND)
            corner = np.where(pref > 0, hi, lo)
            dq = P @ np.concatenate([corner, (J @ dq)[3:]])
            q = q + DT * dq
            worst = min(worst, float(np.min(np.minimum(q - lo_q, hi_q - q))))
        closest[rows] = worst
    assert closest[True] >= -1e-3, closest
    assert closest[False] < -0.05, closest


@pytest.mark.parametrize("case", list(edge_cases.CASES))
def test_out_of_reach_cases_hold_with_the_filter_off(case):
    """The issue's out-of-reach waypoints with the filter (JL3) off: no joint within 1 deg of
    its range (MuJoCo's range), the speed bound held to 5 %, the tool at rest. The singular
    zone's least squares (which keeps the box JL2) still acts: these two cases do not separate
    the rows from it (docs/safety-edges.md); the rollout test above does."""
    m = edge_cases.measure(edge_cases.CASES[case], "mpic", True, filter=False)
    assert m["peak_speed"] <= 1.05 * edge_cases.BOUND, m
    assert m["closest_deg"] >= 1.0, m
    assert any("at its limit from t = " in s or "singular pose from t = " in s for s in m["messages"]), m
    assert m["final_speed"] < 0.01 and m["final_drift"] < 0.005, m   # the tool stopped


def test_rows_off_by_setting_or_without_a_finite_speed_bound():
    _, c = controller(rows=False)
    assert not c.joint_limit_rows_active
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    c2 = mpic.ArmController(arm, IMP, dt=DT, controller=mpic.MPIC(IMP, dt=DT, horizon=5))
    assert not c2.joint_limit_rows_active  # no velocity bound: no rows (the filter still guards)
    _, c3 = controller()
    assert c3.joint_limit_rows_active and c3.settings.joint_limit_filter
