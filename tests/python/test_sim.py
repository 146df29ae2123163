"""Closed-loop acceptance tests: linearization on the true state, IC response, contact,
nullspace, sensors, logs, meshes.  The IC used here is the numpy eq. (6) of tests/oracles.py,
run as a custom law of the C++ arm step, unless stated."""
import csv
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mpic.assets import TORQUE_LIMITS
from mpic.controllers import PAPER_IMPEDANCE
from mpic.sim import Box, Simulation, build_scene
from mpic.references import ConstantReference, FunctionReference, StepReference
from mpic.logs import SimLog, read_csv
from mpic.cli.simulate import main as simulate_main
from mpic.references import PolynomialPathReference
from mpic.sim.sensors import LowPass

from oracles import NumpyImpedanceController
from conftest import SHARED_DIR

MENAGERIE = SHARED_DIR / "robots" / "menagerie"
K_V = PAPER_IMPEDANCE["stiffness"]


def numpy_ic():
    """The numpy eq. 6 (an oracle independent of the core) as the simulation's custom law."""
    from mpic.controllers import PAPER_IMPEDANCE
    return NumpyImpedanceController(**PAPER_IMPEDANCE)


def true_contact_force(m, d, geom_name="probe_ball"):
    """Sum of contact forces on a geom, world frame, acting ON the robot [N]."""
    gid = m.geom(geom_name).id
    total = np.zeros(3)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if gid not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        fw = c.frame.reshape(3, 3).T @ f6[:3]      # force on geom2 (from geom1), world
        total += fw if c.geom2 == gid else -fw
    return total


# ------------------------------------------------------------------ scene
def test_scene_options_and_errors():
    m = build_scene(obstacle=Box((0.6, 0.1), (0.05, 0.02, 0.03)), table_height=0.1, timestep=5e-4)
    assert m.opt.timestep == 5e-4
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.isclose(d.geom("obstacle").xpos[2], 0.13)
    assert np.isclose(m.site("task_frame").pos[2], 0.1)
    table = m.geom("table")
    assert np.isclose(d.geom("table").xpos[2] + table.size[2], 0.1)
    assert build_scene(obstacle=None).nbody == m.nbody - 1
    for bad in [dict(timestep=0.002), dict(timestep=0), dict(obstacle="box"),
                dict(obstacle=dict(center_xy=(0, 0), half_size=(-1, 1, 1))),
                dict(table_height=np.nan), dict(table=False)]:
        with pytest.raises(ValueError):
            build_scene(**bad)


def test_home_keyframe_tip_down_above_table():
    m = build_scene()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    tip = d.site("tip")
    assert 0.02 < tip.xpos[2] < 0.1                           # near the table top (z = 0)
    assert tip.xmat.reshape(3, 3)[:, 2] @ [0, 0, -1] > 0.999  # pointing down
    assert d.ncon == 0
    assert np.all(np.abs(d.qpos[:7]) < m.jnt_range[:, 1] - 0.3)


@pytest.mark.skipif(not (MENAGERIE / "kuka_iiwa_14" / "assets").is_dir(), reason="no Menagerie copy")
def test_menagerie_meshes_identical_dynamics(monkeypatch):
    """Acceptance 6: MENAGERIE_ROOT -> mesh visuals, same dynamics."""
    monkeypatch.setenv("MENAGERIE_ROOT", str(MENAGERIE))
    from mpic.assets import menagerie_iiwa_dir
    root = menagerie_iiwa_dir()
    assert root is not None
    mm = build_scene(meshes=os.environ["MENAGERIE_ROOT"])
    m0 = build_scene()
    assert mm.nmesh >= 10
    mesh_geoms = np.where(mm.geom_type == mujoco.mjtGeom.mjGEOM_MESH)[0]
    assert len(mesh_geoms) >= 14
    assert np.all(mm.geom_contype[mesh_geoms] == 0) and np.all(mm.geom_conaffinity[mesh_geoms] == 0)
    for attr in ["body_mass", "body_inertia", "body_ipos", "dof_armature", "dof_damping",
                 "jnt_range", "actuator_forcerange"]:
        assert np.array_equal(getattr(mm, attr), getattr(m0, attr)), attr
    rng = np.random.default_rng(5)
    d0, dm = mujoco.MjData(m0), mujoco.MjData(mm)
    for _ in range(5):
        q = rng.uniform(-1, 1, 7)
        v = rng.normal(size=7)
        tau = rng.normal(0, 10, 7)
        for m, d in ((m0, d0), (mm, dm)):
            d.qpos[:7], d.qvel[:7], d.ctrl[:7] = q, v, tau
            mujoco.mj_forward(m, d)
        assert np.allclose(d0.qacc, dm.qacc, atol=1e-10)
    # and it runs closed loop
    log = Simulation(numpy_ic(), model=mm, duration=0.2).run()
    assert np.all(np.isfinite(log.data))


# ------------------------------------------------------------------ sensors
def test_lowpass_cutoff_gain():
    dt, fc = 0.002, 50.0
    lp = LowPass(fc, dt, 0.0)
    t = np.arange(0, 1.0, dt)
    y = np.array([lp(np.sin(2 * np.pi * fc * tk)).item() for tk in t])
    gain = np.abs(y[len(t) // 2:]).max()
    assert 0.6 < gain < 0.8          # first-order: 1/sqrt(2) at the cut-off


def test_ft_sensor_reads_zero_in_free_space_at_rest():
    """Gravity of the tool compensated at several orientations; noise/bias handled."""
    m = build_scene(obstacle=None, table=False)
    d = mujoco.MjData(m)
    sim = Simulation(numpy_ic(), model=m, sensors=dict(ft_noise_std=(0, 0)))
    rng = np.random.default_rng(6)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 7)
        d.qpos[:7], d.qvel[:] = q, 0
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = d.qfrc_bias            # hold still: qacc = 0
        mujoco.mj_forward(m, d)
        sim.sensors.reset(d)
        meas = sim.sensors.measure(d)
        assert np.abs(d.sensordata[:3]).max() > 1.0    # raw reading does see the tool weight
        assert np.abs(meas.f[:3]).max() < 0.02         # tare residual only
        assert np.abs(meas.f[3:]).max() < 2e-3


def test_velocity_is_filtered_derivative_not_truth():
    m = build_scene(obstacle=None, table=False)
    s = Simulation(numpy_ic(), model=m, duration=0.3,
                   reference=lambda sim: StepReference(sim.p0, sim.p0 + np.r_[0.02, 0, 0, 0, 0, 0], 0.0))
    true_dq = []
    s.callback = lambda sim, k: true_dq.append(sim.data.qvel[:7].copy())
    log = s.run()
    dq_meas = log.block("dq")
    true_dq = np.array(true_dq)
    # measured velocity lags the true one (filter), but tracks it
    assert np.abs(dq_meas[1:] - true_dq[:-1]).max() > 1e-4
    assert np.abs(dq_meas[-50:] - true_dq[-51:-1]).max() < 0.05 * np.abs(true_dq).max() + 1e-3


# ------------------------------------------------------------------ acceptance 1
class _AccelCommand:
    """u = sinusoidal feed-forward + weak PD around the start pose (keeps it bounded)."""

    def __init__(self, p0, amp, freq):
        self.p0, self.amp, self.w = p0, amp, 2 * np.pi * freq
        self.t = 0.0
        self.dt = 0.002

    def update(self, x0, x_ref, u_ref):
        t = self.t
        self.t += self.dt
        pd = self.p0 + self.amp * (1 - np.cos(self.w * t))
        vd = self.amp * self.w * np.sin(self.w * t)
        ad = self.amp * self.w ** 2 * np.cos(self.w * t)
        return ad + 25.0 * (pd - x0[6:12]) + 10.0 * (vd - x0[0:6])


def test_free_space_realised_acceleration_equals_command():
    """Acceptance 1: true task acceleration (finite difference of MuJoCo's true site
    velocity over each control period) equals the commanded u within 2 % RMS."""
    m = build_scene(obstacle=None, table=False)
    sid = m.site("tip").id
    amp = np.array([0.03, 0.04, 0.03, 0.1, 0.1, 0.15])
    freq = np.array([0.6, 0.45, 0.8, 0.7, 0.55, 0.5])
    sim = Simulation(numpy_ic(), model=m, duration=5.0)
    sim.controller = _AccelCommand(sim.p0.copy(), amp, freq)
    vel = np.zeros(6)
    v_true = []

    def truth(s, k):
        mujoco.mj_objectVelocity(s.model, s.data, mujoco.mjtObj.mjOBJ_SITE, sid, vel, 0)
        v_true.append(np.r_[vel[3:], vel[:3]])     # [lin; ang], world axes
    v0 = np.zeros(6)
    sim.callback = truth
    log = sim.run()
    V = np.vstack([v0, np.array(v_true)])
    a_true = np.diff(V, axis=0) / sim.dt              # mean acceleration over each period
    u = np.hstack([log.block("u"), np.column_stack([log["u_rx"], log["u_ry"], log["u_rz"]])])
    sl = slice(50, None)                              # skip the first 0.1 s (filters start)
    for name, cols in (("linear", slice(0, 3)), ("angular", slice(3, 6))):
        err = np.sqrt(np.mean((a_true[sl, cols] - u[sl, cols]) ** 2))
        ref = np.sqrt(np.mean(u[sl, cols] ** 2))
        print(f"{name}: RMS(a_true - u) / RMS(u) = {err / ref:.4f}")
        assert err / ref < 0.02
    assert np.abs(log.block("p")).max() < 0.5        # stayed bounded


# ------------------------------------------------------------------ acceptance 2
def _impedance_solution(t, e0):
    """e(t) = p_r - p for M e'' + D e' + K e = 0 (eq. 5, f_ext = 0), e(0) = e0, e'(0) = 0."""
    M, D, K = (PAPER_IMPEDANCE[k] for k in ("mass", "damping", "stiffness"))

    def rhs(_, y):
        e, de = y[:6], y[6:]
        return np.r_[de, -(D * de + K * e) / M]
    sol = solve_ivp(rhs, (0, t[-1]), np.r_[e0, np.zeros(6)], t_eval=t, rtol=1e-10, atol=1e-12)
    return sol.y[:6].T


def test_ic_step_response_matches_impedance_ode():
    """Acceptance 2a: reference step in free space -> response of eq. (5) within 3 %."""
    m = build_scene(obstacle=None, table=False)
    step = np.array([0.03, -0.03, 0.03, 0.05, -0.05, 0.05])
    sim = Simulation(numpy_ic(), model=m, duration=2.5,
                     reference=lambda s: StepReference(s.p0, s.p0 + step, 0.1))
    log = sim.run()
    t = log.t
    k0 = np.searchsorted(t, 0.1)
    p = log.pose()[k0:] - sim.p0
    e = step - p                                           # e = p_r - p
    e_model = _impedance_solution(t[k0:] - t[k0], step)
    err = np.abs(e - e_model).max(axis=0) / np.abs(step)
    print("max |e - e_model| / step per axis:", np.round(err, 4))
    assert np.all(err < 0.03)


def test_static_deflection_under_external_wrench():
    """Acceptance 2b: a wrench applied by the environment on the tool (xfrc_applied)
    deflects the tip by F / K_v (position) and M_tip / K_v (orientation), within 3 %."""
    m = build_scene(obstacle=None, table=False)
    bid = m.body("ft_sensor").id
    F = np.array([3.0, -2.4, 0.8])          # [N] environment on robot
    T = np.array([0.4, -0.5, 0.6])          # [Nm]

    def push(sim, t):
        if t >= 0.2:
            sim.data.xfrc_applied[bid, :3] = F
            sim.data.xfrc_applied[bid, 3:] = T
    sim = Simulation(numpy_ic(), model=m, duration=4.0, disturbance=push)
    log = sim.run()
    d = sim.data
    tip = d.site("tip").xpos
    # moment about the tip of the wrench applied at the body's centre of mass
    M_tip = T + np.cross(d.xipos[bid] - tip, F)
    expected = np.r_[F, M_tip] / K_V                        # f_ext = -F  =>  p - p_r = F / K
    last = log.t > 3.0
    defl = log.pose()[last].mean(axis=0) - sim.p0
    # true tip position agrees with the measured one
    assert np.allclose(tip - sim.robot.task_origin, log.block("p")[-1], atol=2e-4)
    rel = np.abs(defl - expected) / np.abs(expected)
    print("deflection", defl, "expected", expected, "rel err", np.round(rel, 4))
    assert np.all(rel < 0.03)
    # the measured wrench is -F (paper sign: ee on environment)
    f = np.hstack([log.block("f"), log.block("m")])[last].mean(axis=0)
    assert np.allclose(f[:3], -F, atol=0.03 * np.abs(F).max())


# ------------------------------------------------------------------ acceptance 3
def _press_reference(depth, t0=0.2, T=1.0):
    def make(sim):
        p1 = sim.p0.copy()
        p1[2] = -depth
        return PolynomialPathReference([sim.p0, p1], [T], t0=t0)
    return make


def test_pressing_on_table_gives_kz_times_depth():
    """Acceptance 3a: K_z = 50 N/m, reference d below the table -> f_z = -K_z d within 5 %
    (measured by the F/T sensor and by MuJoCo's contact force); contact stiff: tiny
    penetration; no chatter."""
    depth = 0.04
    m = build_scene(obstacle=None)
    forces = []
    sim = Simulation(numpy_ic(), _press_reference(depth), model=m, duration=3.0,
                     callback=lambda s, k: forces.append(true_contact_force(s.model, s.data)))
    log = sim.run()
    last = log.t > 2.2
    fz_meas = log["f_z"][last]
    fz_true = -np.array(forces)[last, 2]           # robot on table = -(table on robot)
    expected = -K_V[2] * depth
    print(f"f_z measured {fz_meas.mean():.4f} N, true {fz_true.mean():.4f} N, expected {expected:.4f} N, "
          f"std {fz_meas.std():.4f}")
    assert abs(fz_meas.mean() / expected - 1) < 0.05
    assert abs(fz_true.mean() / expected - 1) < 0.05
    assert fz_meas.std() < 0.05 * abs(expected)
    penetration = -sim.data.site("tip").xpos[2]
    assert -1e-4 < penetration < 5e-4                  # stiff contact: < 0.5 mm at 2 N


def test_hitting_obstacle_is_stable():
    """Acceptance 3b: push into the obstacle along the table: force settles (no growing
    chatter), torques within limits."""
    m = build_scene(obstacle=Box((0.55, 0.10), (0.10, 0.015, 0.03)))
    # go down to the table, then slide along +y into the bar (side at y = 0.085 - r)
    def ref(sim):
        p0 = sim.p0
        a = np.r_[0, 0, -0.01, 0, 0, 0]
        b = np.r_[0, 0.16, -0.01, 0, 0, 0]
        return PolynomialPathReference([p0, a, b], [1.0, 1.0], t0=0.1)
    sim = Simulation(numpy_ic(), ref, model=m, duration=6.0)
    log = sim.run()
    fy = log["f_y"]
    t = log.t
    w1, w2 = (t > 3) & (t < 4.5), (t > 4.5)
    print(f"f_y {fy[w1].mean():.2f}+-{fy[w1].std():.3f} then {fy[w2].mean():.2f}+-{fy[w2].std():.3f}")
    assert fy[w2].mean() > 10.0                                     # pushing on the bar
    assert fy[w2].std() <= max(1.5 * fy[w1].std(), 0.05 * fy[w2].mean())   # not growing
    expected = K_V[1] * (0.16 - log["p_y"][w2].mean())             # static impedance balance
    assert abs(fy[w2].mean() - expected) < 0.05 * expected
    tau = log.block("tau")
    assert np.all(np.abs(tau) <= np.array(TORQUE_LIMITS) + 1e-9)
    assert np.all(np.abs(sim.data.actuator_force) <= np.array(TORQUE_LIMITS) + 1e-9)
    assert np.all(np.isfinite(log.data[: log.n]))


# ------------------------------------------------------------------ acceptance 4
def test_nullspace_posture_moves_elbow_not_ee():
    """Acceptance 4: a new posture target moves the elbow, the ee moves < 1 mm."""
    m = build_scene(obstacle=None, table=False)
    elbow = m.body("link4").id
    tip = m.site("tip").id
    sim = Simulation(numpy_ic(), model=m, duration=4.0, posture=(None, 10.0, 4.0))
    q_target = sim.q_posture.copy()
    traj = []

    def change(s, t):
        if t >= 0.5:      # a new posture target, online (the arm controller's setter)
            s.arm_controller.posture = (q_target + np.r_[0.6, 0, -0.6, 0, 0, 0, 0], 10.0, 4.0)
    sim.disturbance = change
    sim.callback = lambda s, k: traj.append(np.r_[s.data.xpos[elbow], s.data.site_xpos[tip]])
    log = sim.run()
    traj = np.array(traj)
    elbow_move = np.linalg.norm(traj[:, :3] - traj[0, :3], axis=1).max()
    ee_move = np.linalg.norm(traj[:, 3:] - traj[0, 3:], axis=1).max()
    o = np.abs(log.block("o")).max()
    print(f"elbow moved {elbow_move * 1e3:.1f} mm, ee moved {ee_move * 1e3:.3f} mm, max |o| {o:.2e} rad")
    assert elbow_move > 0.02
    assert ee_move < 1e-3
    assert o < 2e-3


# ------------------------------------------------------------------ logs / CLI / core
def test_log_columns_and_incremental_csv(tmp_path):
    out = tmp_path / "run.csv"
    seen = {}

    def peek(s, k):
        if k == 700:                     # 1.4 s: the first second must be on disk already
            with open(out) as fh:
                seen["rows"] = sum(1 for _ in fh) - 1
    sim = Simulation(numpy_ic(), duration=2.0, out=out, callback=peek)
    log = sim.run()
    assert seen["rows"] >= 500
    with open(out) as fh:
        header = next(csv.reader(fh))
    first = ("t p_x p_y p_z v_x v_y v_z a_x a_y a_z u_x u_y u_z f_x f_y f_z pr_x pr_y pr_z "
             "vr_x vr_y vr_z ar_x ar_y ar_z status slack solve_time").split()
    assert header[:len(first)] == first
    assert header[len(first):len(first) + 12] == "o_x o_y o_z w_x w_y w_z u_rx u_ry u_rz m_x m_y m_z".split()
    assert header[-21:] == [f"q{i}" for i in range(1, 8)] + [f"dq{i}" for i in range(1, 8)] + \
        [f"tau{i}" for i in range(1, 8)]
    back = read_csv(out)
    assert back.n == log.n == 1000
    assert np.allclose(back.data, log.data[: log.n], rtol=1e-9, atol=1e-12)
    assert np.allclose(np.diff(back.t), 0.002)


def test_cli_simulate(tmp_path, capsys):
    out = tmp_path / "cli.csv"
    assert simulate_main(["--controller", "ic", "--duration", "0.4", "--out", str(out), "--quiet"]) == 0
    assert read_csv(out).n == 200
    assert "real time" in capsys.readouterr().out
    assert simulate_main(["--controller", "ic", "--timestep", "0.003", "--quiet"]) == 2


def test_mpic_equals_ic_without_constraints():
    """MPIC without active constraints behaves as IC (section III) in the closed loop."""
    m = build_scene(obstacle=None, table=False)
    step = np.array([0.02, -0.02, 0.02, 0, 0, 0])
    mk = lambda s: StepReference(s.p0, s.p0 + step, 0.05)   # noqa: E731
    logs = {}
    for kind in ("ic", "mpic"):
        logs[kind] = Simulation(kind, mk, model=m, duration=1.0, seed=3).run()
    diff = np.abs(logs["ic"].pose() - logs["mpic"].pose()).max()
    print("max |p_ic - p_mpic| =", diff)
    assert diff < 1e-3 * np.abs(step).max() + 1e-6
    assert np.all(logs["mpic"]["status"] == 0)
