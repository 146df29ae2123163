"""Franka FR3 driver (mpic.drivers.franka, ``mpic run --robot franka``).

The acceptance test starts franky-sim (MuJoCo) on a loopback address as a subprocess,
runs ``mpic run`` with MPIC for 3.5 s on a small circle with a velocity limit, checks
the logged tracking error, velocity limit, loop rate and exit code, and stops the
simulator by PID.  The other tests need no server.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

HAVE_FRANKA = all(importlib.util.find_spec(m) is not None for m in ("pylibfranka", "franky_sim"))
needs_franka = pytest.mark.skipif(not HAVE_FRANKA, reason="pylibfranka or franky_sim not installed "
                                                          "(pip install 'mpic[franka]' franky-sim)")


# ------------------------------------------------------------------ pure functions
FR3_F_T_EE = np.eye(4)
FR3_F_T_EE[2, 3] = 0.1034
FR3_F_T_EE[:2, :2] = [[np.cos(-np.pi / 4), -np.sin(-np.pi / 4)], [np.sin(-np.pi / 4), np.cos(-np.pi / 4)]]


@needs_franka
def test_driver_step_equals_the_linearization_oracle():
    """The driver's C++ step (fr3_arm_model, robot_adds_gravity) gives the former Python law
    tau = M nu + C q' + J^T f + N^T tau0 (no G: the robot adds it) on Pinocchio's Python model of
    the same URDF (fingers locked, ee = flange * F_T_EE), to 1e-9."""
    import pinocchio as pin

    import mpic
    from mpic.drivers.franka import fr3_arm_model, fr3_urdf_path
    from arm_oracle import task_space_torque

    full = pin.buildModelFromUrdf(str(fr3_urdf_path()))
    lock = [full.getJointId(n) for n in full.names[1:] if not n.startswith("fr3_joint")]
    pm = pin.buildReducedModel(full, lock, pin.neutral(full))
    fl = pm.frames[pm.getFrameId("fr3_link8")]
    pm.addFrame(pin.Frame("ee", fl.parentJoint, pm.getFrameId("fr3_link8"),
                          fl.placement * pin.SE3(FR3_F_T_EE), pin.FrameType.OP_FRAME))
    fid, d = pm.getFrameId("ee"), pm.createData()
    arm = fr3_arm_model(FR3_F_T_EE)
    arm.torque_limits = 1e9
    imp = mpic.Impedance([5] * 6, [50] * 6, [300] * 6)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, 7)
        dq = rng.normal(0, 0.5, 7)
        u, f, q0 = rng.normal(0, 1, 6), rng.normal(0, 5, 6), q + rng.normal(0, 0.3, 7)
        # the raw law: random q lie beyond the FR3's ranges, where the joint-limit rows act
        ctl = mpic.ArmController(arm, imp, 1e-3, robot_adds_gravity=True, joint_limits=False)
        ctl.posture = (q0, 10.0, 2.0)
        z = np.zeros(6)
        out = ctl.step(float("nan"), q, dq, f, z, z, z, u=u)
        pin.computeAllTerms(pm, d, q, dq)
        pin.computeMinverse(pm, d, q)
        pin.forwardKinematics(pm, d, q, dq, np.zeros(7))
        J = pin.getFrameJacobian(pm, d, fid, pin.LOCAL_WORLD_ALIGNED)
        Jdq = pin.getFrameClassicalAcceleration(pm, d, fid, pin.LOCAL_WORLD_ALIGNED).vector
        Minv = np.triu(d.Minv) + np.triu(d.Minv, 1).T
        h = d.nle - pin.computeGeneralizedGravity(pm, pm.createData(), q)
        tau, nu, w = task_space_torque(d.M, h, J, Jdq, u, f, 10.0 * (q0 - q) - 2.0 * dq, Minv)
        assert np.allclose(out.tau, tau, atol=1e-9, rtol=1e-9)
        assert out.manipulability == pytest.approx(w)


def test_rate_limit_and_lowpass():
    """The oracle statements of libfranka's limitRate and lowpassFilter (arm_oracle)."""
    from arm_oracle import limit_rate, lowpass

    from mpic.drivers.franka import MAX_TORQUE_RATE

    last = np.zeros(7)
    out = limit_rate(np.r_[3.0, -3.0, 0.5, 0, 0, 0, 0], last)
    assert np.allclose(out[:3], [MAX_TORQUE_RATE * 1e-3, -MAX_TORQUE_RATE * 1e-3, 0.5])
    assert np.array_equal(lowpass(np.ones(7), last, cutoff=1000.0), np.ones(7))   # off
    g = 1e-3 / (1e-3 + 1 / (2 * np.pi * 100.0))
    assert np.allclose(lowpass(np.ones(7), last), g)


def test_circle_reference_smooth_start():
    from mpic.drivers.franka import CircleReference

    p0 = np.r_[0.5, 0.0, 0.5, 0, 0, 0]
    ref = CircleReference(p0, radius=0.03, period=4.0, ramp=1.0)
    t = np.linspace(0, 6, 6001)
    P, V, A = ref.sample(t)
    assert np.allclose(P[0], p0) and np.allclose(V[0], 0) and np.allclose(A[0], 0)
    assert np.allclose(np.linalg.norm(P[:, :2] - (p0[:2] - [0.03, 0]), axis=1), 0.03)
    assert np.abs(np.gradient(P[:, :2], t, axis=0) - V[:, :2]).max() < 1e-4      # consistent
    assert np.abs(np.gradient(V[:, :2], t, axis=0) - A[:, :2]).max() < 1e-3
    assert np.linalg.norm(V[-1, :2]) == pytest.approx(2 * np.pi * 0.03 / 4.0)


# ------------------------------------------------------------------ CLI messages
BAD_FLAGS = [
    (["--robot", "ur5"], "--robot='ur5': unknown robot"),
    (["--host", " "], "--host=' ': expected a host name"),
    (["--duration", "-1"], "--duration='-1': must be > 0 [s]"),
    (["--duration", "nan"], "--duration='nan': must be finite [s]"),
    (["--duration", "x"], "--duration='x': expected a number [s]"),
    (["--horizon", "0"], "--horizon='0': must be >= 1"),
    (["--horizon", "2.5"], "--horizon='2.5': expected an integer"),
    (["--radius", "0.5"], "--radius='0.5': must be <= 0.1 [m]"),
    (["--period", "0"], "--period='0': must be > 0 [s]"),
    (["--velocity-limit", "0"], "--velocity-limit='0': must be > 0 [m/s]"),
    (["--velocity-limit", "2"], "--velocity-limit='2': must be <= 0.5 [m/s]"),
    (["--cutoff", "2000"], "--cutoff='2000': must be <= 1000 [Hz]"),
    (["--max-recoveries", "-1"], "--max-recoveries='-1': must be >= 0"),
    (["--controller", "pid"], "--controller='pid': expected one of mpic, ic"),
    (["--dynamics", "mujoco"], "--dynamics='mujoco': expected one of pinocchio, libfranka"),
    (["--wrench", "ft"], "--wrench='ft': expected one of auto, estimate, torque, none"),
    (["--realtime", "yes"], "--realtime='yes': expected one of enforce, ignore"),
    (["--sim-plant", "maybe"], "--sim-plant='maybe': expected one of auto, on, off"),
    (["--urdf", "/nonexistent/fr3.urdf"], "--urdf='/nonexistent/fr3.urdf': no such file"),
    (["--radius", "0.1", "--period", "1"], "reference speed 0.628 m/s exceeds 0.25 m/s"),
    (["--config", "task.yaml", "--radius", "0.02"], "drop --radius"),
    (["--ft-sensor", "nocolon"], "--ft-sensor='nocolon': expected MODULE:FACTORY"),
    (["--ft-sensor", "no_such_module_xyz:make"], "--ft-sensor='no_such_module_xyz:make': cannot load"),
    (["--ft-sensor", "math:pi"], "--ft-sensor='math:pi': pi is a float, not a callable"),
    (["--ft-sensor", "types:SimpleNamespace"],
     "--ft-sensor='types:SimpleNamespace': SimpleNamespace() returned SimpleNamespace, which has no read()"),
    # without mpic.tasks in the checkout, or with it and a missing file
    (["--config", "/nonexistent/task.yaml"], "--config='/nonexistent/task.yaml': "),
]


@pytest.mark.parametrize("extra,message", BAD_FLAGS, ids=[" ".join(e) for e, _ in BAD_FLAGS])
def test_run_flag_messages(extra, message, capsys, tmp_path):
    from mpic.cli import main

    argv = ["run", "--robot", "franka", "--host", "127.0.0.1"] + extra
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_run_out_directory_message(capsys, tmp_path):
    from mpic.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--robot", "franka", "--host", "127.0.0.1", "--out", str(tmp_path)])
    assert f"--out={str(tmp_path)!r}: is a directory" in capsys.readouterr().err


# ------------------------------------------------------------------ error recovery (no server)
class _Duration:
    def __init__(self, s):
        self.s = s

    def to_sec(self):
        return self.s


class _FakeRobot:
    """Stand-in for pylibfranka.Robot at rest at franky-sim's start pose; the active
    control raises ControlException at step ``fail_at`` of its first session."""

    def __init__(self, pf, fail_at=200):
        from mpic.drivers.franka import fr3_arm_model

        q = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = fr3_arm_model(FR3_F_T_EE).frame_placement(q)
        self.state = SimpleNamespace(
            q=q.tolist(), dq=[0.0] * 7, O_T_EE=T.flatten(order="F").tolist(),
            F_T_EE=FR3_F_T_EE.flatten(order="F").tolist(), tau_J=[1.0, -30.0, 0, 22.0, 0.8, 2.1, 0],
            tau_J_d=[0.0] * 7, O_F_ext_hat_K=[0.0] * 6, O_ddP_O=[0.0, 0.0, -9.81],
            last_motion_errors="joint_reflex")
        self.state.tau_ext_hat_filtered = [0.0] * 7
        self.pf, self.fail_at = pf, fail_at
        self.sessions = self.recovered = self.stopped = 0
        self.sent = []

    def read_once(self):
        return self.state

    def load_model(self):
        return None

    def start_torque_control(self):
        self.sessions += 1
        robot, k = self, [0]

        class Active:
            def readOnce(self):
                k[0] += 1
                if robot.sessions == 1 and k[0] == robot.fail_at:
                    raise robot.pf.ControlException("libfranka: Move command aborted: joint_reflex")
                return robot.state, _Duration(1e-3)

            def writeOnce(self, cmd):
                robot.sent.append(np.array(cmd.tau_J))
                robot.state.tau_J_d = list(cmd.tau_J)         # the robot echoes its command

        return Active()

    def automatic_error_recovery(self):
        self.recovered += 1

    def stop(self):
        self.stopped += 1


@needs_franka
@pytest.mark.parametrize("max_recoveries", [1, 0])
def test_control_exception_recovered_or_stopped(max_recoveries):
    import pylibfranka as pf

    from mpic.drivers.franka import CircleReference, FrankaDriver
    from mpic.references import ConstantReference

    fake = _FakeRobot(pf)
    said = []
    drv = FrankaDriver(robot=fake, controller="mpic", reference=lambda p0: CircleReference(p0, 0.03, 4.0),
                       max_recoveries=max_recoveries, log=said.append)
    log, st = drv.run(0.5)
    assert st.errors and "joint_reflex" in st.errors[0]
    assert any("control exception" in s for s in said)
    if max_recoveries:
        assert st.ok and st.recoveries == 1 and fake.recovered == 1 and fake.stopped == 0
        assert fake.sessions == 2 and isinstance(drv.reference, ConstantReference)
        assert log.t[-1] == pytest.approx(0.5, abs=1.5e-3)
    else:
        assert not st.ok and fake.recovered == 0 and fake.stopped == 1
    assert all(np.all(np.isfinite(t)) for t in fake.sent)
    steps = np.diff(np.array(fake.sent), axis=0)
    assert np.abs(steps).max() <= 1.0 + 1e-9        # rate limit: 1 Nm per 1 ms tick


@needs_franka
def test_observer_against_libfranka_estimate_flags_a_disagreement():
    """The driver compares the arm controller's observer with libfranka's tau_ext_hat_filtered:
    equal (both zero on the stand-in at rest) gives no message; a libfranka estimate of 15 N m on
    joint 2 that the observer does not see is reported once, with the joint and both values."""
    import pylibfranka as pf

    from mpic.drivers.franka import TAU_EXT_DISAGREE_TIME, FrankaDriver

    for lib, expect in ((0.0, False), (15.0, True)):
        fake = _FakeRobot(pf, fail_at=10 ** 9)
        fake.state.tau_ext_hat_filtered = [0.0, lib, 0.0, 0.0, 0.0, 0.0, 0.0]
        said = []
        drv = FrankaDriver(robot=fake, controller="ic", log=said.append)
        drv.run(1.2)
        c = drv.tau_ext_check
        msg = [m for m in said if m.startswith("external torque:")]
        assert c["checks"] > 50
        if expect:
            assert len(msg) == 1 and "joint 2 (fr3_joint2)" in msg[0], said
            assert c["joint"] == 1 and c["libfranka"][1] == pytest.approx(-15.0)   # the torque on the arm
            assert c["t"] + TAU_EXT_DISAGREE_TIME <= 1.2
        else:
            assert not msg and c["t"] is None, said
            assert c["max_diff"].max() < 1.0                  # the observer agrees: the stand-in is at rest


# ------------------------------------------------------------------ acceptance (franky-sim)
def _port_free(host, port=1337):
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
            return True
        except OSError:
            return False


def _stop(proc, timeout=10.0):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)


@pytest.fixture(scope="module")
def franky_sim_host(tmp_path_factory):
    if not HAVE_FRANKA:
        pytest.skip("pylibfranka or franky_sim not installed")
    exe = shutil.which("franky-sim") or os.path.join(os.path.dirname(sys.executable), "franky-sim")
    if not os.path.exists(exe):
        pytest.skip("franky-sim executable not found")
    # 127.0.0.1 unless a server already holds its port 1337 (then another loopback address)
    host = next((h for h in ["127.0.0.1"] + [f"127.0.0.{i}" for i in range(2, 40)]
                 if _port_free(h)), None)
    if host is None:
        pytest.skip("no loopback address with a free port 1337 for franky-sim")
    out = tmp_path_factory.mktemp("franky") / "sim.log"
    fh = open(out, "w")
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen([exe, "-s", "mujoco", "--hostname", host], stdout=fh,
                            stderr=subprocess.STDOUT, env=env)
    try:
        t0 = time.time()
        while time.time() - t0 < 60:
            if proc.poll() is not None:
                pytest.skip(f"franky-sim exited with {proc.returncode}: {out.read_text()[-500:]}")
            with socket.socket() as s:
                s.settimeout(0.5)
                if s.connect_ex((host, 1337)) == 0:
                    break
            time.sleep(0.3)
        else:
            pytest.skip(f"franky-sim did not listen on {host}:1337 within 60 s")
        time.sleep(0.5)
        yield host
    finally:
        _stop(proc)
        fh.close()
        assert proc.poll() is not None, "franky-sim still running"


def _mpic_run(host, *args, timeout=150):
    cmd = [sys.executable, "-m", "mpic.cli", "run", "--robot", "franka", "--host", host,
           "--realtime", "ignore", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_franky_sim_mpic_circle(franky_sim_host, tmp_path):
    """MPIC on a 3 cm circle at 47 mm/s peak with |v_i| <= 40 mm/s for 3.5 s."""
    from mpic.logs.log import read_csv

    out = tmp_path / "fr3.csv"
    r = _mpic_run(franky_sim_host, "--duration", "3.5", "--out", str(out), "--wrench", "estimate")
    print(r.stdout, r.stderr)
    assert r.returncode == 0, r.stderr
    assert "franky-sim detected" in r.stdout
    log = read_csv(out)
    assert log.t[-1] >= 3.0
    rate = log.n / log.t[-1]
    assert rate > 900, f"loop rate {rate:.0f} Hz"
    v = log.block("v")
    assert np.abs(v).max() <= 0.04 * 1.05                          # soft bound, 5 % margin
    e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
    assert e.max() < 0.015, f"max tracking error {e.max() * 1e3:.1f} mm"
    o = log.block("o")
    assert np.abs(o).max() < 0.05                                  # orientation held [rad]
    # franky-sim quirk, during motion: O_F_ext_hat_K (logged as f with --wrench estimate) = 0
    assert np.all(np.c_[log.block("f"), log.block("m")] == 0.0)
    tau = log.block("tau")
    assert np.all(np.abs(np.diff(tau, axis=0)) <= 1.0 + 1e-6)     # libfranka rate limit
    c = log["compute_time"] * 1e6                                  # per-tick compute [us] (reported)
    print(f"driver compute per tick: median {np.median(c):.1f} us, p99 {np.percentile(c, 99):.1f} us, "
          f"max {c.max():.1f} us")
    assert np.all(np.isfinite(c)) and np.all(c > 0)


def test_franky_sim_ic_exceeds_the_limit(franky_sim_host, tmp_path):
    """Same circle under IC (no limits): the speed goes past 40 mm/s, so the bound held
    above is MPIC's doing."""
    from mpic.logs.log import read_csv

    out = tmp_path / "ic.csv"
    r = _mpic_run(franky_sim_host, "--duration", "3.0", "--controller", "ic", "--out", str(out))
    assert r.returncode == 0, r.stderr
    v = read_csv(out).block("v")
    assert np.abs(v).max() > 0.043


def test_franky_sim_task_file(franky_sim_host, tmp_path):
    """The task file that `mpic simulate` runs (examples/fr3_circle.yaml: 4 cm circle,
    |v_i| <= 50 mm/s, MPIC at 1 kHz) drives the FR3 through `mpic run --config`."""
    from mpic.logs.log import read_csv

    task = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "fr3_circle.yaml")
    out = tmp_path / "task.csv"
    r = _mpic_run(franky_sim_host, "--config", task, "--duration", "3.5", "--out", str(out))
    print(r.stdout, r.stderr)
    assert r.returncode == 0, r.stderr
    log = read_csv(out)
    assert log.t[-1] >= 3.0
    v = log.block("v")
    assert 0.03 < np.abs(v).max() <= 0.05 * 1.05                  # moving, soft bound held
    # the observer's detection: no false alarm, and it agrees with libfranka's estimate
    assert not any(w in r.stdout for w in ("collision at", "model mismatch at", "external torque:")), r.stdout
    e = np.linalg.norm(log.block("p") - log.block("pr"), axis=1)
    assert e.max() < 0.02, f"max tracking error {e.max() * 1e3:.1f} mm"


def test_franky_sim_impedance_schedule_and_tank(franky_sim_host, tmp_path):
    """`mpic run --config` applies a task file's impedance schedule through the tank on the
    robot, as `mpic simulate` does: the stiffness is stepped down at 1 s and back up at 2 s
    (a raise that the small tank may limit), and the log carries the impedance columns."""
    import yaml
    from mpic.logs.log import read_csv

    src = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "fr3_circle.yaml")
    task = yaml.safe_load(open(src))
    base = task["impedance"]["stiffness"]
    soft = [100, 100, 100] + base[3:]
    task["impedance"]["schedule"] = {"type": "time", "interpolation": "constant",
                                     "points": [{"t": 1.0, "stiffness": soft}, {"t": 2.0, "stiffness": base}]}
    task["tank"] = {"energy": 0.05, "energy_min": 0.01, "energy_max": 0.2}
    path = tmp_path / "schedule.yaml"
    path.write_text(yaml.safe_dump(task))
    out = tmp_path / "schedule.csv"
    r = _mpic_run(franky_sim_host, "--config", str(path), "--duration", "3.0", "--out", str(out))
    print(r.stdout, r.stderr)
    assert r.returncode == 0, r.stderr
    log = read_csv(out)
    t, kd, ka = log["t"], log["stiffness_desired_x"], log["stiffness_applied_x"]
    assert np.all(kd[(t > 0.05) & (t < 0.99)] == base[0])
    assert np.all(kd[(t > 1.01) & (t < 1.99)] == soft[0])
    assert np.all(ka[(t > 1.01) & (t < 1.99)] == soft[0])         # a drop releases energy: applied at once
    assert np.all(kd[t > 2.01] == base[0])
    assert np.all((ka >= soft[0] - 1e-9) & (ka <= base[0] + 1e-9))
    assert np.all(log["tank_energy"] >= 0.01 - 1e-9)
