"""Fault tolerance of the simulated iiwa 14 under MPIC: F/T dropout and spikes, a frozen
sensor stream, a hand pushing the tool, a collision at full speed, a solver capped at
one iteration, non-finite commands.  Every test checks that the torque sent to the
motors is finite and within the joint limits at every step, and that the tool stays
within the soft bounds set for the test (to a stated tolerance)."""
import mujoco
import numpy as np
import pytest

import mpic
from mpic.assets import TORQUE_LIMITS
from mpic.safety import ISO10218_REDUCED_SPEED, reduced_speed_limits
from mpic.controllers import PAPER_IMPEDANCE, STATUS_BRAKE
from mpic.references import FunctionReference, default_task_reference
from mpic.sim import HandPush, Simulation
from mpic.sim.sensors import (EncoderDropout, FaultFlag, FTDropout, FTSpike, Packet,
                              RobotSensors, SensorFreeze)

TAU_MAX = np.array(TORQUE_LIMITS)
V_BOUND = 0.1        # soft speed bound on x, y for the table task [m/s]
V_TOL = 0.015        # tolerance on it [m/s] (measured, filtered velocity)
P_TOL = 0.005        # tolerance on position bounds [m]
from oracles import NumpyImpedanceController


def numpy_ic():
    """The numpy eq. 6 (an oracle independent of the core) as the simulation's custom law."""
    from mpic.controllers import PAPER_IMPEDANCE
    return NumpyImpedanceController(**PAPER_IMPEDANCE)


def _imp():
    return mpic.Impedance(PAPER_IMPEDANCE["mass"], PAPER_IMPEDANCE["damping"],
                          PAPER_IMPEDANCE["stiffness"])


def _table_limits():
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.5, 0.5          # [m/s^2 per step]
    lim.velocity_min[:2], lim.velocity_max[:2] = -V_BOUND, V_BOUND
    return lim


class TruthRecorder:
    """Callback: the torque actually sent (data.ctrl) and the true tip velocity."""

    def __init__(self):
        self.ctrl, self.v = [], []

    def __call__(self, sim, k):
        self.ctrl.append(sim.data.ctrl[:7].copy())
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(sim.model, sim.data, mujoco.mjtObj.mjOBJ_SITE,
                                 sim.model.site("tip").id, vel, 0)
        self.v.append(vel[3:].copy())


def _run_table(faults=(), duration=4.0, cap=None, **kw):
    ctrl = mpic.MPIC(_imp(), dt=0.002, horizon=5, limits=_table_limits())
    if cap is not None:
        ctrl.set_max_iterations(cap)
    rec = TruthRecorder()
    sim = Simulation(ctrl, lambda s: default_task_reference(s.p0), duration=duration,
                     faults=list(faults), callback=rec, **kw)
    log = sim.run()
    return sim, log, rec


def assert_torques_safe(log, rec):
    tau = log.block("tau")
    sent = np.array(rec.ctrl)
    assert np.all(np.isfinite(tau)) and np.all(np.isfinite(sent))
    assert np.array_equal(sent, tau)                                 # the log is what was sent
    assert np.all(np.abs(sent) <= TAU_MAX + 1e-9)
    for b in ("u", "u_r", "p", "v", "f", "o", "w"):
        blk = log.block(b) if b != "u_r" else np.c_[log["u_rx"], log["u_ry"], log["u_rz"]]
        assert np.all(np.isfinite(blk)), b


def assert_speed_bound(log, lo=0, hi=None):
    v = log.block("v")[lo:hi, :2]
    assert np.abs(v).max() <= V_BOUND + V_TOL, np.abs(v).max()


@pytest.fixture(scope="module")
def nominal():
    return _run_table()


def test_nominal_reference(nominal):
    sim, log, rec = nominal
    assert_torques_safe(log, rec)
    assert_speed_bound(log)
    assert sim.flags.max() & ~int(FaultFlag.TAU_SATURATED) == 0


def test_ft_dropout_100ms(nominal):
    """NaN on all F/T channels for 100 ms: the last accepted reading is held, the
    controller never sees NaN, the motion is barely disturbed."""
    sim, log, rec = _run_table([FTDropout(2.0, 0.1)])
    assert_torques_safe(log, rec)
    assert_speed_bound(log)
    hist = sim.status_history()
    assert hist["loop"]["FT_NONFINITE"] == 50                        # 100 ms at 500 Hz
    assert "BRAKE" not in hist["loop"]                               # shorter than ft_timeout
    assert np.all(sim.ctrl_flags & int(mpic.Flag.NON_FINITE) == 0)   # NaN never reached the core
    assert np.abs(log.pose() - nominal[1].pose()).max() < 5e-3      # [m, rad]
    ev = [(round(t, 2), what, name) for t, what, name in hist["events"]]
    assert ev == [(2.0, "set", "FT_NONFINITE"), (2.1, "cleared", "FT_NONFINITE")]


def test_ft_dropout_longer_than_timeout_brakes():
    sim, log, rec = _run_table([FTDropout(2.0, 0.4)], ft_timeout=0.25)
    assert_torques_safe(log, rec)
    assert sim.status_history()["loop"]["BRAKE"] > 0
    assert np.all(log["status"][sim.flags & int(FaultFlag.BRAKE) > 0] == STATUS_BRAKE)


def test_ft_spikes_500N(nominal):
    """+-500 N single-sample spikes are rejected by the jump bound before the force
    filter, flagged, and do not move the robot."""
    times = [1.5, 2.0, 2.5, 3.0, 3.5]
    sim, log, rec = _run_table([FTSpike(times, 500.0, axis=2)])
    assert_torques_safe(log, rec)
    assert_speed_bound(log)
    assert sim.status_history()["loop"]["FT_JUMP"] == len(times)
    # the spikes never show in the force the controller uses (a one-sample hold can shift
    # an impact on the obstacle by a step, so compare peaks, not samples)
    assert np.abs(log.block("f")).max() <= np.abs(nominal[1].block("f")).max() + 5.0  # [N]
    assert np.abs(log.pose() - nominal[1].pose()).max() < 1e-3                      # [m, rad]


def test_ft_jump_check_accepts_a_real_step():
    """A persistent step passes one sample late; a single spike never passes."""
    sim = Simulation(numpy_ic(), duration=0.0)
    core = sim.sensors.core
    out = []
    for k, w in enumerate([0, 0, 300, 300, 300, 900, 300, 0, 0]):
        t = (k + 1) * sim.dt
        m = core.measure_packet(k + 1, t, sim.q0, np.r_[0.0, 0.0, w, 0.0, 0.0, 0.0], t)
        acc, fl = m[4], m[-1]          # the accepted reading (sensor frame), the flags
        out.append((acc[2], bool(fl & FaultFlag.FT_JUMP)))
    assert out == [(0, False), (0, False), (0, True), (300, False), (300, False),
                   (300, True), (300, False), (300, True), (0, False)]


def test_sensor_freeze_200ms_brakes(nominal):
    """The whole stream repeats its last packet for 200 ms: detected by sequence number
    and time stamp, no estimator update, braking command; the true speed decays."""
    t0, T = 1.0, 0.2                                    # during the move towards the table
    sim, log, rec = _run_table([SensorFreeze(t0, T)])
    assert_torques_safe(log, rec)
    assert_speed_bound(log)
    hist = sim.status_history()
    assert hist["loop"]["STALE"] == 100 and hist["loop"]["BRAKE"] == 100
    assert hist["loop"]["TIME_GAP"] == 1
    k0, k1 = int(round(t0 / sim.dt)), int(round((t0 + T) / sim.dt))
    assert np.all(log["status"][k0 + 1:k1] == STATUS_BRAKE)
    speed = np.linalg.norm(np.array(rec.v), axis=1)
    assert speed[k0] > 0.05                                          # it was moving
    assert speed[k1 - 1] < 0.3 * speed[k0]                           # and braked
    assert speed[k0:k1].max() <= speed[k0] + 1e-3
    # the core saw the 200 ms gap after the freeze (its own stale check) and nothing else
    assert hist["controller"]["stale_input"] <= 1


def test_encoder_nan_is_treated_as_stale():
    sim, log, rec = _run_table([EncoderDropout(2.0, 0.02)], duration=3.0)
    assert_torques_safe(log, rec)
    assert sim.status_history()["loop"]["Q_INVALID"] == 10


def test_hand_push_40N_half_second():
    """A hand (spring-damper to a moving anchor) pushes the tool with 40 N along +x
    for 0.5 s; soft bound p_x <= p0_x + 20 mm.  IC alone would yield ~40/300 = 0.13 m."""
    p0 = Simulation(numpy_ic(), duration=0.0).p0
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.5, 0.5
    lim.position_max[0] = p0[0] + 0.02
    lim.velocity_min[:3], lim.velocity_max[:3] = -0.25, 0.25
    ctrl = mpic.MPIC(_imp(), dt=0.002, horizon=5, limits=lim)
    hand = HandPush(0.5, 0.5, 40.0, (1, 0, 0))
    rec = TruthRecorder()
    sim = Simulation(ctrl, None, duration=1.5, disturbance=hand, callback=rec)
    log = sim.run()
    assert_torques_safe(log, rec)
    F = np.array([f for _, f in hand.history])
    assert 38.0 < np.linalg.norm(F, axis=1).max() < 45.0            # it did push ~40 N
    assert log["p_x"].max() <= p0[0] + 0.02 + P_TOL
    assert np.abs(log.block("v")).max() <= 0.25 + V_TOL
    assert log["f_x"].min() < -35.0                                  # the sensor felt it


def _collision_reference(p0, vy=0.4):
    """Down to 20 mm below the table top in 1 s, then along +y at vy [m/s] through the
    default obstacle (its face at y = 0.105 m in the task frame)."""
    tgt = np.array([0.0, 0.0, -0.02])

    def fn(t):
        t = np.asarray(t, float)
        P, V, A = np.zeros((len(t), 6)), np.zeros((len(t), 6)), np.zeros((len(t), 6))
        s = np.clip(t, 0.0, 1.0)
        h, hd = s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s ** 2 * (1 - s) ** 2
        P[:, :3] = p0[:3] + h[:, None] * (tgt - p0[:3])
        V[:, :3] = hd[:, None] * (tgt - p0[:3])
        P[:, 3:] = p0[3:]
        go = t > 1.2
        P[go, 1] = vy * (t[go] - 1.2)
        V[go, 1] = vy
        return P, V, A
    return FunctionReference(fn)


def test_collision_with_obstacle_at_full_speed():
    """The ISO 10218 reduced-speed polytope (0.25 m/s, 12 faces) lets the tool run at
    full allowed speed into the rigid bar while the reference goes on at 0.4 m/s."""
    lim = reduced_speed_limits().limits()
    lim.delta_u_min, lim.delta_u_max = -0.5, 0.5
    ctrl = mpic.MPIC(_imp(), dt=0.002, horizon=5, limits=lim)
    rec = TruthRecorder()
    sim = Simulation(ctrl, lambda s: _collision_reference(s.p0), duration=2.5, callback=rec)
    log = sim.run()
    assert_torques_safe(log, rec)
    speed = np.linalg.norm(log.block("v"), axis=1)
    assert speed.max() <= ISO10218_REDUCED_SPEED + V_TOL
    assert speed.max() > 0.2                                         # it did go at speed
    assert log["p_y"].max() < 0.105                                  # stopped by the bar
    assert np.abs(log["f_y"]).max() > 20.0                           # and hit it


def test_iteration_cap_1():
    """QP capped at one iteration: ITERATION_LIMIT falls back to the clamped IC law;
    torques stay finite and within limits."""
    sim, log, rec = _run_table(cap=1)
    assert_torques_safe(log, rec)
    counts = sim.status_history()["controller"]
    assert counts["iteration_limit"] > 0


def test_iteration_cap_1_keeps_speed_bound():
    """The fallback (clamped IC) keeps the speed bound through its jerk-aware braking clamp."""
    sim, log, rec = _run_table(cap=1)
    assert_speed_bound(log)


def test_nonfinite_command_from_a_custom_controller():
    class Bad:
        def __init__(self):
            self.k = 0

        def update(self, x0, x_ref, u_ref):
            self.k += 1
            return np.full(6, np.nan) if 300 <= self.k < 310 else np.zeros(6)

    rec = TruthRecorder()
    sim = Simulation(Bad(), None, duration=1.0, callback=rec)
    log = sim.run()
    assert_torques_safe(log, rec)
    assert sim.status_history()["loop"]["CMD_NONFINITE"] == 10
    assert sim.status_history()["loop"]["BRAKE"] == 10


def test_flags_columns_in_csv(tmp_path):
    from mpic.logs.log import read_csv
    out = tmp_path / "f.csv"
    sim, log, rec = _run_table([FTSpike([0.5], 500.0)], duration=1.0, out=out)
    back = read_csv(out)
    assert back.columns[-2:] == ["flags", "ctrl_flags"]
    assert int(back["flags"].astype(int).__and__(int(FaultFlag.FT_JUMP)).sum() > 0)
    # without faults the log keeps the historical column set
    log2 = Simulation(numpy_ic(), duration=0.1).run()
    assert "flags" not in log2.columns


@pytest.mark.parametrize("call, message", [
    (lambda: FTDropout(-1.0, 0.1), r"t0=-1.0: must be a finite time >= 0"),
    (lambda: FTDropout(1.0, 0.0), r"duration=0.0: must be finite and > 0"),
    (lambda: SensorFreeze(1.0, float("inf")), r"duration=inf: must be finite and > 0"),
    (lambda: FTSpike([], 500), r"times=.*: need one or more finite times >= 0"),
    (lambda: FTSpike([1.0, float("nan")]), r"times=.*: need one or more finite times"),
    (lambda: FTSpike([1.0], float("nan")), r"magnitude=nan: must be finite"),
    (lambda: FTSpike([1.0], 500, axis=3), r"axis=3: must be 0, 1, 2 or a 3-vector"),
    (lambda: FTSpike([1.0], 500, axis=(0, 0, 0)), r"axis=\(0, 0, 0\): direction must be finite and nonzero"),
    (lambda: Simulation("ic", faults=["freeze"]), r"faults\[0\]='freeze': expected a mpic.sim.sensors.SensorFault"),
    (lambda: Simulation("ic", brake_time_constant=0), r"brake_time_constant=0: must be > 0 \[s\]"),
    (lambda: Simulation("ic", stale_timeout=-1), r"stale_timeout=-1: must be >= 0 \[s\]"),
    (lambda: Simulation("ic", ft_timeout=float("nan")), r"ft_timeout=nan: must be finite"),
    (lambda: Simulation("ic", duration=float("nan")), r"duration=nan: must be finite \[s\]"),
    (lambda: Simulation("ic", duration=-2), r"duration=-2: must be >= 0 \[s\]"),
    (lambda: Simulation("ic", control_rate=0), r"control_rate=0: must be > 0 \[Hz\]"),
    (lambda: Simulation("ic", timestep="fast"), r"timestep='fast': expected a number"),
    (lambda: Simulation("ic", horizon=0), r"horizon=0: must be an integer >= 1"),
    (lambda: Simulation("ic", seed=1.5), r"seed=1.5: must be an integer"),
    (lambda: Simulation("ic", sensors=dict(ft_max_jump=(0, 10))), r"ft_max_jump=\(0, 10\): need \(force \[N\], torque \[Nm\]\), both > 0"),
    (lambda: Simulation("ic", sensors=dict(ft_jump_hold=-1)), r"ft_jump_hold=-1: must be an integer >= 0"),
    (lambda: HandPush(0.5, force=-40), r"force=-40: must be >= 0"),
    (lambda: HandPush(0.5, stiffness=0), r"stiffness=0: must be > 0"),
    (lambda: HandPush(0.5, direction=(0, 0)), r"direction=\(0, 0\): need a finite nonzero 3-vector"),
])
def test_validation_messages(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_cli_faults_and_speed_limit(capsys, tmp_path):
    from mpic.cli.simulate import main as simulate_main
    out = tmp_path / "cli.csv"
    assert simulate_main(["--duration", "3", "--quiet", "--out", str(out), "--fault", "freeze@1:0.2",
                          "--fault", "spike@2", "--fault", "dropout@2.5",
                          "--speed-limit", "reduced"]) == 0
    text = capsys.readouterr().out
    assert "speed limit: 0.250 m/s" in text and "'STALE': 100" in text and "'FT_JUMP': 1" in text
    from mpic.logs.log import read_csv
    log = read_csv(out)
    assert log.columns[-2:] == ["flags", "ctrl_flags"] and log.n == 1500


@pytest.mark.parametrize("argv, message", [
    (["--duration", "nan"], "--duration=nan: must be finite [s]"),
    (["--duration", "-1"], "--duration=-1.0: must be >= 0 [s]"),
    (["--rate", "0"], "--rate=0.0: must be > 0 [Hz]"),
    (["--timestep", "inf"], "--timestep=inf: must be finite [s]"),
    (["--depth", "nan"], "--depth=nan: must be finite [m]"),
    (["--horizon", "0"], "--horizon=0: must be >= 1"),
    (["--fault", "melt@1"], "--fault[0]='melt@1': expected KIND@T0[:DURATION]"),
    (["--fault", "freeze@1", "--fault", "freeze@x"], "--fault[1]='freeze@x': time 'x' is not a number"),
    (["--fault", "freeze@-1"], "--fault[0]='freeze@-1': time -1.0 must be finite and >= 0"),
    (["--fault", "dropout@1:0"], "--fault[0]='dropout@1:0': duration 0.0 must be finite and > 0"),
    (["--fault", "spike@1:0.1"], "--fault[0]='spike@1:0.1': a spike is a single sample"),
    (["--speed-limit", "elbowz"], "region='elbowz': unknown body region"),
    (["--speed-limit", "face"], "region='face': ISO/TS 15066 gives no transient force"),
    (["--controller", "ic", "--speed-limit", "hand"], "--speed-limit='hand': needs --controller mpic"),
])
def test_cli_validation(argv, message, capsys):
    from mpic.cli.simulate import main as simulate_main
    assert simulate_main(argv + ["--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_iso15066_hand_speed_limit_under_a_push():
    """ISO/TS 15066 A.3.2, hand region, quasi-static, the iiwa's moving mass: v_max =
    F/sqrt(mu k) ~ 0.675 m/s.  A hand pushing the tool with 140 N (the region's own
    quasi-static force) for 0.4 s drives IC beyond v_max; MPIC with the speed polytope
    keeps the measured tool speed below it, within the torque limits."""
    from mpic.safety import max_speed, speed_limits_for
    v_max = max_speed("hand", transient=False)
    assert v_max == pytest.approx(0.675, abs=0.01)

    def run(ctrl, rows=True):
        hand = HandPush(0.3, 0.4, 140.0, (0, 1, 0), max_speed=3.0)
        rec = TruthRecorder()
        # IC without the joint-limit rows (whose joint velocity limit would slow it too)
        sim = Simulation(ctrl, None, duration=1.5, disturbance=hand, callback=rec,
                         arm_settings={"joint_limits": rows})
        log = sim.run()
        assert_torques_safe(log, rec)
        assert np.linalg.norm(np.array([f for _, f in hand.history]), axis=1).max() > 130.0
        return np.linalg.norm(log.block("v"), axis=1).max()

    assert run("ic", rows=False) > 1.2 * v_max
    lim = speed_limits_for("hand", transient=False).limits()
    lim.delta_u_min, lim.delta_u_max = -0.5, 0.5
    assert run(mpic.MPIC(_imp(), dt=0.002, horizon=5, limits=lim)) <= v_max


def test_force_limit_in_the_obstacle_case():
    """The reference runs at 5 cm/s into the rigid bar.  IC pushes with its spring force
    K_v (p_r - p), which grows without bound (over 40 N after 6 s here; contact starts near t = 3.1 s); MPIC with force_max = 10 N
    on y shapes the reference so that the spring force it applies stays <= 10 N, and the
    measured contact force settles at 10 N (5 % tolerance).  The impact itself (momentum
    and sensor lag) is not bounded by this limit: its peak is reported, not asserted."""
    F = 10.0

    def run(ctrl):
        rec = TruthRecorder()
        sim = Simulation(ctrl, lambda s: _collision_reference(s.p0, vy=0.05), duration=6.0, callback=rec,
                         log_flags=True)
        log = sim.run()
        assert_torques_safe(log, rec)
        return log

    ic = run("ic")
    spring_ic = 300.0 * (ic["pr_y"] - ic["p_y"])
    assert spring_ic[-1] > 3 * F and ic["f_y"][-750:].min() > 2 * F   # IC exceeds it
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -0.5, 0.5
    lim.force_max[1] = F
    mp = run(mpic.MPIC(_imp(), dt=0.002, horizon=5, limits=lim))
    assert mp["p_y"].max() < 0.105                                    # held by the bar
    flags = mp["ctrl_flags"].astype(int)
    assert np.any(flags & int(mpic.Flag.FORCE_LIMIT))
    # after the impact (last 2 s): the contact force stays within the limit
    assert np.abs(mp["f_y"][-1000:]).max() <= 1.05 * F
    assert mp["f_y"][-1] == pytest.approx(F, rel=0.05)
