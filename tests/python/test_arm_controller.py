"""The C++ arm controller (mpic.ArmModel, mpic.ArmController) against independent oracles:
the former Python control step (tests/python/arm_oracle.py) on recorded closed loops, the
torque law of eqs. 1-4 written out with Pinocchio's Python API, the impedance law (eq. 6),
finite differences, libfranka's output stage and the sensor model's velocity filter."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import mpic
from mpic.assets import IIWA14_XML
from mpic.model.robot_model import RobotModel
from mpic.references import CircleReference, default_task_reference
from mpic.controllers import PAPER_IMPEDANCE
from mpic.sim import Simulation

import arm_oracle

NAN = float("nan")
IMP = mpic.Impedance(PAPER_IMPEDANCE["mass"], PAPER_IMPEDANCE["damping"], PAPER_IMPEDANCE["stiffness"])


def paper_limits():
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    lim.position_min[0] = -0.006
    lim.velocity_max[0] = lim.velocity_max[1] = 0.02
    lim.acceleration_min[1] = -0.4
    return lim


def make_law(kind, dt=0.002, H=5):
    if kind == "ic":
        return mpic.ImpedanceController(IMP)
    return mpic.MPIC(IMP, dt=dt, horizon=H, limits=paper_limits())


# ------------------------------------------------------------------ acceptance 1: same torques
class Recorder:
    """Records every step's inputs (as the loop passed them) and the torque applied."""

    def __init__(self):
        self.rows = []

    def __call__(self, sim, k):
        m = sim.last
        t = k * sim.dt
        if sim.mpc:
            P, V, A = sim.reference.horizon(t, sim.dt, sim.horizon)
        else:
            P, V, A = sim.reference.sample(np.array([t]))
        self.rows.append((m.q.copy(), m.dq.copy(), m.f.copy(), m.f_ff.copy(), P, V, A,
                          sim.data.ctrl[:sim.n].copy(), m.flags))


def _fr3_arm():
    pytest.importorskip("franky_sim")
    from mpic.sim.arm import Arm
    return Arm("fr3")


CASES = [("iiwa14", "ic", True), ("iiwa14", "mpic", False), ("iiwa14", "mpic", True),
         ("fr3", "mpic", True), ("fr3", "ic", False)]


@pytest.mark.parametrize("robot,kind,posture", CASES, ids=[f"{r}-{k}-{'posture' if p else 'noposture'}"
                                                          for r, k, p in CASES])
def test_same_torques_as_python_stack(robot, kind, posture):
    """Acceptance 1: on a recorded closed loop (table contact and the obstacle for the iiwa 14,
    a circle for the FR3), the C++ step's torques equal the former Python stack's to 1e-9."""
    arm = _fr3_arm() if robot == "fr3" else None
    rec = Recorder()
    kw = dict(posture=(None, 10.0, 4.0) if posture else (None, 0.0, 0.0), callback=rec, seed=2)
    if arm is None:
        sim = Simulation(make_law(kind), lambda s: default_task_reference(s.p0), duration=3.0, **kw)
    else:
        sim = Simulation(make_law(kind), lambda s: CircleReference(s.p0, 0.05, 3.0, ramp=0.5),
                         duration=2.0, arm=arm, **kw)
    sim.run()
    assert not sim.custom_law
    assert sum(sim.status_history()["arm"].values()) == len(rec.rows)   # every torque from the C++ step
    oracle = arm_oracle.PythonStep(sim.robot, make_law(kind),
                                   (sim.q_posture, 10.0, 4.0) if posture else None)
    worst, n = 0.0, 0
    for q, dq, f, f_ff, P, V, A, tau, flags in rec.rows:
        tau_py, *_ = oracle.step(q, dq, f, P, V, A, f_ff if sim.robot.payload_removed else None)
        worst = max(worst, float(np.abs(tau_py - tau).max()))
        n += 1
    print(f"{robot} {kind} posture={posture}: {n} steps, max |tau_C++ - tau_Python| = {worst:.2e} Nm")
    assert n == len(rec.rows) > 900
    assert worst <= 1e-9


# ------------------------------------------------------------------ acceptance 2: first principles
def _pin_terms(model, q, v, fid):
    """Eqs. 1-3 terms written out with Pinocchio's Python API (independent of the C++ step)."""
    d = model.createData()
    M = pin.crba(model, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(model, d, q, v).copy()
    J = pin.computeFrameJacobian(model, d, q, fid, pin.LOCAL_WORLD_ALIGNED).copy()
    pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
    Jdq = pin.getFrameClassicalAcceleration(model, d, fid, pin.LOCAL_WORLD_ALIGNED).vector.copy()
    X = pin.updateFramePlacement(model, d, fid)
    return M, nle, J, Jdq, X.translation.copy(), X.rotation.copy()


MODELS = ["iiwa14_mjcf", "fr3_urdf"]


def _model(name):
    if name == "iiwa14_mjcf":
        return RobotModel(IIWA14_XML, "tip", friction_compensation=False, torque_limits=[1e9] * 7)
    pytest.importorskip("franky_sim")
    from mpic.drivers.franka import fr3_urdf_path
    full = pin.buildModelFromUrdf(str(fr3_urdf_path()))
    lock = [full.getJointId(n) for n in full.names[1:] if not n.startswith("fr3_joint")]
    red = pin.buildReducedModel(full, lock, pin.neutral(full))
    return RobotModel(fr3_urdf_path(), "fr3_link8", model=red, friction_compensation=False,
                      torque_limits=[1e9] * 7)


@pytest.mark.parametrize("name", MODELS)
def test_torque_law_against_first_principles(name):
    """Acceptance 2: posture and friction off, tau = M J^+(u - J'q') + C q' + G + J^T f_ext from
    Pinocchio's Python API to 1e-9; out.u = the IC law on out.p, out.v and the reference; out.p and
    out.v are the ee pose error and J q'."""
    rm = _model(name)
    model, fid = rm.model, rm.fid
    rng = np.random.default_rng(7)
    origin = rng.normal(0, 0.3, 3)
    R_ref = pin.exp3(rng.normal(0, 0.5, 3))
    # eqs. 1-4 as written: random states reach the joint-limit rows (test_joint_limits.py)
    ctl = mpic.ArmController(rm.arm_model(), IMP, 0.002, joint_limits=False)
    ctl.task_origin, ctl.R_ref = origin, R_ref
    lo, hi = np.maximum(rm.q_lower, -2.5), np.minimum(rm.q_upper, 2.5)
    Kimp = np.linalg.inv(IMP.mass) @ np.hstack([IMP.damping, IMP.stiffness, np.eye(6)])   # eq. 11
    checked = 0
    for k in range(40):
        q = rng.uniform(lo, hi) * 0.9
        v = rng.normal(0, 0.7, rm.n)
        u = rng.normal(0, 2.0, 6)
        f = rng.normal(0, 10.0, 6)
        pr, vr, ar = rng.normal(0, 0.1, 6), rng.normal(0, 0.1, 6), rng.normal(0, 0.5, 6)
        M, nle, J, Jdq, x, R = _pin_terms(model, q, v, fid)
        if np.sqrt(np.linalg.det(J @ J.T)) < 2e-3:
            continue            # the damped pseudo-inverse is active: not the plain J^+
        out = ctl.step(NAN, q, v, f, pr, vr, ar, u=u)                       # u given: eqs. 1-4 alone
        tau = M @ (np.linalg.pinv(J) @ (u - Jdq)) + nle + J.T @ f
        assert np.abs(out.tau - tau).max() <= 1e-9 * max(1.0, np.abs(tau).max()), (k, out.tau - tau)
        p = np.r_[x - origin, pin.log3(R @ R_ref.T)]
        assert np.allclose(out.p, p, atol=1e-12) and np.allclose(out.v, J @ v, atol=1e-12)
        ic = ctl.step(NAN, q, v, f, pr, vr, ar)                             # IC, eq. 6 / 14
        u_ic = ar + Kimp @ (np.r_[vr, pr, np.zeros(6)] - np.r_[ic.v, ic.p, f])
        assert np.allclose(ic.u, u_ic, atol=1e-10)
        assert ic.status == mpic.Status.OPTIMAL and out.flags == 0
        checked += 1
    assert checked >= 25


def test_jdot_qdot_and_jacobian_against_finite_differences():
    """J q' and J' q' of the step's dynamics against central differences of the ee pose."""
    rm = _model("iiwa14_mjcf")
    ctl = mpic.ArmController(rm.arm_model(), IMP, 0.002)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(rm.q_lower, rm.q_upper) * 0.8
        v = rng.normal(0, 1.0, 7)
        ctl.task_state(q, v)
        d = ctl.last_dynamics()
        eps = 1e-6
        (p1, _), (p0, _) = ctl.task_state(q + eps * v, v), ctl.task_state(q - eps * v, v)
        assert np.allclose((p1[:3] - p0[:3]) / (2 * eps), d["J"][:3] @ v, atol=1e-6)
        J1 = (ctl.task_state(q + eps * v, v), ctl.last_dynamics()["J"])[1]
        J0 = (ctl.task_state(q - eps * v, v), ctl.last_dynamics()["J"])[1]
        assert np.allclose((J1 - J0) @ v / (2 * eps), d["Jdot_qdot"], atol=1e-6)
        assert np.allclose(d["Minv"] @ d["M"], np.eye(7), atol=1e-9)


def test_external_dynamics_give_the_same_torque():
    """ArmModel.external + dynamics= (e.g. libfranka's terms) gives the torque of the Pinocchio model."""
    rm = _model("iiwa14_mjcf")
    arm = rm.arm_model()
    a = mpic.ArmController(arm, IMP, 0.002)
    ext = mpic.ArmModel.external(7)
    ext.torque_limits = 1e9
    ext.set_position_limits(arm.position_lower, arm.position_upper)   # the same joint-limit rows
    ext.velocity_limits = arm.velocity_limits
    b = mpic.ArmController(ext, IMP, 0.002)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, v, f = rng.uniform(-1, 1, 7), rng.normal(0, 0.5, 7), rng.normal(0, 5, 6)
        pr = rng.normal(0, 0.1, 6)
        oa = a.step(NAN, q, v, f, pr, np.zeros(6), np.zeros(6))
        ob = b.step(NAN, q, v, f, pr, np.zeros(6), np.zeros(6), dynamics=a.last_dynamics())
        assert np.allclose(oa.tau, ob.tau, atol=1e-9) and np.allclose(oa.u, ob.u, atol=1e-12)
    out = b.step(NAN, q, v, f, pr, np.zeros(6), np.zeros(6))               # no dynamics given
    assert out.flags & int(mpic.ArmFlag.NO_DYNAMICS) and np.all(out.tau == 0)


def test_gravity_by_robot_leaves_g_out():
    rm = _model("iiwa14_mjcf")
    a = mpic.ArmController(rm.arm_model(), IMP, 0.002)
    b = mpic.ArmController(rm.arm_model(), IMP, 0.002, robot_adds_gravity=True)
    q, v = np.array([0.1, 0.6, -0.2, -1.4, 0.3, 0.8, 0.1]), np.zeros(7)
    z = np.zeros(6)
    G = pin.computeGeneralizedGravity(rm.model, rm.model.createData(), q)
    oa, ob = a.step(NAN, q, v, z, z, z, z, u=z), b.step(NAN, q, v, z, z, z, z, u=z)
    assert np.allclose(oa.tau - ob.tau, G, atol=1e-9) and np.abs(G).max() > 1.0


# ------------------------------------------------------------------ velocity estimate, output stage
def test_velocity_estimate_equals_the_sensor_filter():
    """velocity_cutoff = 50 Hz: q' from q by the first-order filtered derivative of the sensor
    model (oracles.JointSensorOracle, the paper's KUKA path)."""
    from oracles import JointSensorOracle as JointSensor
    rm = _model("iiwa14_mjcf")
    dt = 0.002
    # the joint path is made up (no torque moves it): the collision detection would see a
    # collision in it and brake; off here
    ctl = mpic.ArmController(rm.arm_model(), IMP, dt, velocity_cutoff=50.0, collision_detection=False)
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-1, 1, 7)
    js = JointSensor(7, dt, cutoff_hz=50.0, q0=q0)
    z = np.zeros(6)
    for k in range(200):
        q = q0 + 0.2 * np.sin(0.02 * k + np.arange(7)) - 0.2 * np.sin(np.arange(7))
        _, dq_ref = js.measure(q) if k else (q0, np.zeros(7))
        out = ctl.step(k * dt, q, np.full(7, NAN), z, z, z, z, u=z)    # dq ignored
        J = ctl.last_dynamics()["J"]
        assert np.allclose(out.v, J @ dq_ref, atol=1e-12), k


def test_output_stage_is_libfrankas():
    """Torque low-pass (100 Hz) and rate limit (1000 Nm/s) on the robot's last command equal
    libfranka's lowpassFilter and limitRate (their Python statements in arm_oracle)."""
    rm = _model("iiwa14_mjcf")
    dt = 0.001
    raw = mpic.ArmController(rm.arm_model(), IMP, dt)
    ctl = mpic.ArmController(rm.arm_model(), IMP, dt, torque_cutoff=100.0, max_torque_rate=999.999)
    rng = np.random.default_rng(9)
    z = np.zeros(6)
    limited = 0
    for k in range(50):
        q, v, u = rng.uniform(-1, 1, 7), rng.normal(0, 0.3, 7), rng.normal(0, 3, 6)
        last = rng.normal(0, 20, 7)
        tau = raw.step(NAN, q, v, z, z, z, z, u=u).tau
        out = ctl.step(NAN, q, v, z, z, z, z, u=u, tau_last=last)
        ref = arm_oracle.limit_rate(arm_oracle.lowpass(tau, last, 100.0, dt), last, 999.999, dt)
        assert np.allclose(out.tau, ref, atol=1e-12)
        limited += bool(out.flags & int(mpic.ArmFlag.RATE_LIMITED))
    assert limited > 10


# ------------------------------------------------------------------ acceptance 3: bad input
def _paper_arm(**kw):
    rm = RobotModel.from_mjcf()
    ctl = mpic.ArmController(rm.arm_model(), IMP, 0.002, **kw)
    return rm, ctl


def _safe(rm, out):
    assert np.all(np.isfinite(out.tau)) and np.all(np.abs(out.tau) <= rm.tau_max + 1e-9)
    for a in (out.u, out.p, out.v, out.nu):
        assert np.all(np.isfinite(a))


def test_bad_input_in_the_loop_gives_a_safe_command():
    rm, ctl = _paper_arm()
    q = np.array([0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0])
    z = np.zeros(6)
    ctl.R_ref = rm.frame_pose(q)[1]
    t = [0.0]

    def step(qq=q, dq=np.zeros(7), f=z, P=z, V=z, A=z, stamp=None, **kw):
        t[0] += 0.002
        return ctl.step(t[0] if stamp is None else stamp, qq, dq, f, P, V, A, **kw)

    F = mpic.ArmFlag
    out = step()
    assert out.status == mpic.Status.OPTIMAL and out.flags == 0
    for bad in (np.nan, np.inf, -np.inf, 1e300):
        qb = q.copy()
        qb[3] = bad
        out = step(qb)
        _safe(rm, out)
        assert out.flags & int(F.JOINT_INVALID) and out.flags & int(F.BRAKE)
        assert out.status == mpic.Status.INVALID_INPUT
        out = step(dq=np.r_[bad, np.zeros(6)])
        _safe(rm, out)
        assert out.flags & int(F.JOINT_INVALID)
        out = step(f=np.r_[0, 0, bad, 0, 0, 0])
        _safe(rm, out)
        assert out.flags & int(F.WRENCH_INVALID) and not out.flags & int(F.BRAKE)
        assert out.status == mpic.Status.INVALID_INPUT
        out = step(P=np.r_[bad, 0, 0, 0, 0, 0])
        _safe(rm, out)
        assert out.flags & int(F.REFERENCE_INVALID)
    for args in (dict(qq=np.zeros(6)), dict(dq=np.zeros(8)), dict(f=np.zeros(3)), dict(P=np.zeros((2, 6))),
                 dict(qq="seven"), dict(f=None), dict(V=[[1, 2], [3, 4]]), dict(wrench_ff=np.zeros(5)),
                 dict(tau_last=np.zeros(2)), dict(u=np.zeros(2)), dict(dynamics={"M": 1})):
        out = step(**args)
        _safe(rm, out)
        assert out.flags & int(F.MALFORMED) and out.flags & int(F.BRAKE), args
        assert out.status == mpic.Status.INVALID_INPUT
    out = step()
    assert out.flags == int(F.TIME_GAP) and out.status == mpic.Status.OPTIMAL   # 22 ms since the last valid one
    out = step()
    assert out.flags == 0
    # a frozen time stamp: braking, the dead-reckoned velocity decays with T_b = 0.1 s
    out = step(dq=np.full(7, 0.3))
    frozen = t[0]
    nus = []
    for _ in range(50):
        out = step(dq=np.full(7, 0.3), stamp=frozen)
        _safe(rm, out)
        assert out.flags & int(F.STALE) and out.flags & int(F.BRAKE)
        assert out.status == mpic.Status.STALE_INPUT
        nus.append(out.nu.copy())
    ratio = nus[-1] / nus[-2]
    assert np.allclose(ratio, math.exp(-0.002 / 0.1), rtol=1e-9)
    out = step(dq=np.full(7, 0.3))                  # fresh again, after a gap of 51 periods
    assert out.flags == int(F.TIME_GAP) and out.status == mpic.Status.OPTIMAL
    out = step(brake=True)
    assert out.flags & int(F.BRAKE_REQUESTED) and out.flags & int(F.BRAKE)
    counts = ctl.status_counts()
    assert counts["stale_input"] >= 51 and counts["invalid_input"] > 20


def test_lists_are_read_as_the_arrays_they_hold():
    """Flat lists and tuples (a robot state's std::array, as pylibfranka gives them) are read
    without numpy: the same torques as from arrays; a wrong length or a non-number in a list is a
    malformed input (braking, a status), never an exception."""
    rm, a = _paper_arm()
    _, b = _paper_arm()
    rng = np.random.default_rng(21)
    q0 = np.array([0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0])
    a.R_ref = b.R_ref = rm.frame_pose(q0)[1]
    for k in range(60):
        q = q0 + rng.normal(0, 0.05, 7)
        dq = rng.normal(0, 0.2, 7)
        f = rng.normal(0, 3, 6)
        P = rng.normal(0, 0.01, 6)
        oa = a.step(0.002 * k, q, dq, f, P, np.zeros(6), np.zeros(6), tau_last=np.zeros(7))
        ob = b.step(0.002 * k, q.tolist(), tuple(dq), f.tolist(), P.tolist(), [0] * 6, (0.0,) * 6,
                    tau_last=[0.0] * 7)
        np.testing.assert_array_equal(oa.tau, ob.tau)
        assert oa.flags == ob.flags
    F = mpic.ArmFlag
    for args in (dict(qq=[0.0] * 6), dict(qq=[0.0] * 6 + ["x"]), dict(f=[0.0] * 7), dict(P=[1.0, 2.0]),
                 dict(tau_last=[0.0] * 8), dict(qq=[None] * 7)):
        qq = args.pop("qq", q0.tolist())
        f = args.pop("f", [0.0] * 6)
        P = args.pop("P", [0.0] * 6)
        out = b.step(1.0, qq, [0.0] * 7, f, P, [0.0] * 6, [0.0] * 6, **args)
        _safe(rm, out)
        # (None reads as NaN, as numpy reads it: an invalid joint value)
        assert out.flags & int(F.MALFORMED | F.JOINT_INVALID) and out.flags & int(F.BRAKE)


def test_no_valid_sample_yet_gives_zero_torque():
    rm, ctl = _paper_arm()
    z = np.zeros(6)
    out = ctl.step(0.0, np.full(7, np.nan), np.zeros(7), z, z, z, z)
    assert np.all(out.tau == 0) and out.status == mpic.Status.INVALID_INPUT


def test_bad_setup_raises_naming_the_parameter(tmp_path):
    with pytest.raises(ValueError, match=r"ee_frame='hand': no such frame \(frames: universe, .*tip"):
        mpic.ArmModel(str(IIWA14_XML), "hand")
    with pytest.raises(ValueError, match="path='/nonexistent/arm.urdf': file not found"):
        mpic.ArmModel("/nonexistent/arm.urdf", "tip")
    bad = tmp_path / "arm.txt"
    bad.write_text("x")
    with pytest.raises(ValueError, match="expected a .urdf or .xml/.mjcf file"):
        mpic.ArmModel(str(bad), "tip")
    with pytest.raises(ValueError, match=r"locked_joints\[1\]='finger': no such joint"):
        mpic.ArmModel(str(IIWA14_XML), "tip", ["joint7", "finger"])
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    with pytest.raises(ValueError, match=r"torque_limits: expected shape \(7,\)"):
        arm.torque_limits = np.ones(6)
    with pytest.raises(ValueError, match=r"damping\[2\]: must be >= 0"):
        arm.damping = [0, 0, -1, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="parent_frame='nope'"):
        arm.add_frame("x", "nope", np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="R: must be a rotation matrix"):
        arm.add_frame("x", "tip", 2 * np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="mass: payload mass"):
        arm.remove_payload(1e4, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="text: not a Pinocchio model archive"):
        mpic.ArmModel.from_serialized("garbage", "tip")
    with pytest.raises(ValueError, match="dof: must be >= 1"):
        mpic.ArmModel.external(0)
    with pytest.raises(ValueError, match="dt \\[s\\]: must be finite and > 0"):
        mpic.ArmController(arm, IMP, -1.0)
    with pytest.raises(ValueError, match="unknown setting 'velocity_cut'"):
        mpic.ArmController(arm, IMP, 0.002, velocity_cut=50.0)
    with pytest.raises(ValueError, match="brake_time_constant \\[s\\]: must be finite and > 0"):
        mpic.ArmController(arm, IMP, 0.002, brake_time_constant=0.0)
    with pytest.raises(ValueError, match="controller: expected None \\(IC\\) or a mpic.MPIC"):
        mpic.ArmController(arm, IMP, 0.002, controller="mpic")
    other = mpic.MPIC(mpic.Impedance([1] * 6, [2] * 6, [3] * 6), dt=0.002)
    with pytest.raises(ValueError, match="controller: the MPIC's impedance differs"):
        mpic.ArmController(arm, IMP, 0.002, controller=other)
    with pytest.raises(ValueError, match="dt: 0.001 s differs from the MPIC's dt 0.002 s"):
        mpic.ArmController(arm, IMP, 0.001, controller=mpic.MPIC(IMP, dt=0.002))
    with pytest.raises(ValueError, match="the arm controller needs a 6-D impedance"):
        mpic.ArmController(arm, mpic.Impedance([1] * 3, [2] * 3, [3] * 3), 0.002)
    ctl = mpic.ArmController(arm, IMP, 0.002)
    with pytest.raises(ValueError, match=r"posture stiffness: expected shape \(7,\)"):
        ctl.posture = (None, np.ones(3), 1.0)
    with pytest.raises(ValueError, match=r"posture damping\[0\]: must be finite and >= 0"):
        ctl.posture = (None, 1.0, -1.0)
    with pytest.raises(ValueError, match="R_ref: must be a 3x3 rotation matrix"):
        ctl.R_ref = np.ones((3, 3))
    with pytest.raises(ValueError, match=r"task_origin\[1\]: must be finite"):
        ctl.task_origin = [0, np.nan, 0]


# ------------------------------------------------------------------ any joint type
CONTINUOUS_URDF = """<?xml version="1.0"?>
<robot name="six">
  <link name="base"/>
{links}
</robot>
"""


def _six_dof_urdf(path):
    """A 6-DoF arm whose first and last joints are continuous (nq = 8, nv = 6 in Pinocchio)."""
    axes = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "1 0 0"]
    kinds = ["continuous", "revolute", "revolute", "revolute", "revolute", "continuous"]
    body = []
    parent = "base"
    for i, (ax, kind) in enumerate(zip(axes, kinds), start=1):
        lim = '' if kind == "continuous" else '<limit lower="-2.5" upper="2.5" effort="100" velocity="2"/>'
        body.append(f"""  <link name="l{i}"><inertial><origin xyz="0 0 0.1"/><mass value="{3.0 - 0.3 * i}"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>
    <origin xyz="0 0 {0.2 if i > 1 else 0.1}"/><axis xyz="{ax}"/>{lim}</joint>""")
        parent = f"l{i}"
    body.append(f"""  <link name="tool"/><joint name="tool_joint" type="fixed"><parent link="{parent}"/>
    <child link="tool"/><origin xyz="0 0 0.1"/></joint>""")
    path.write_text(CONTINUOUS_URDF.format(links="\n".join(body)))


def test_continuous_joints_map_angles_to_pinocchio(tmp_path):
    """Joint angles in, Pinocchio's (cos, sin) configuration inside: the torque law equals the one
    computed with Pinocchio's own configuration of the same angles."""
    urdf = tmp_path / "six.urdf"
    _six_dof_urdf(urdf)
    arm = mpic.ArmModel(str(urdf), "tool")
    assert arm.dof == 6 and arm.nq == 8
    assert np.isinf(arm.position_lower[0]) and arm.position_lower[1] == -2.5
    model = pin.buildModelFromUrdf(str(urdf))
    fid = model.getFrameId("tool")
    arm.torque_limits = 1e9
    ctl = mpic.ArmController(arm, IMP, 0.002, joint_limits=False)   # eqs. 1-4 as written
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(20):
        th = rng.uniform(-2, 2, 6)
        v = rng.normal(0, 0.5, 6)
        qp = np.r_[np.cos(th[0]), np.sin(th[0]), th[1:5], np.cos(th[5]), np.sin(th[5])]
        M, nle, J, Jdq, x, R = _pin_terms(model, qp, v, fid)
        if np.sqrt(np.linalg.det(J @ J.T)) < 2e-3:
            continue
        u, f = rng.normal(0, 1, 6), rng.normal(0, 2, 6)
        out = ctl.step(NAN, th, v, f, np.zeros(6), np.zeros(6), np.zeros(6), u=u)
        tau = M @ (np.linalg.pinv(J) @ (u - Jdq)) + nle + J.T @ f
        assert np.allclose(out.tau, tau, atol=1e-9 * max(1, np.abs(tau).max()))
        assert np.allclose(out.p[:3], x, atol=1e-12)
        checked += 1
    assert checked >= 10
