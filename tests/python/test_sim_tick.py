"""The compiled simulation tick (mpic._core.sim): its sensor model against the former Python one
(oracles.SensorOracle) on seeded random packet streams with every fault the checks handle, and the
block path (whole blocks of ticks in one call) against the hook path (the phases one by one)."""
import numpy as np
import pytest

from mpic.references import default_task_reference
from mpic.sim import Simulation
from oracles import SensorOracle

G = np.array([0.0, 0.0, -9.81])


def _sim(**sensors):
    return Simulation("ic", duration=0.1, sensors=sensors)


def _oracle(sim, **kw):
    s = sim.sensors
    rm, ft = sim.robot, s.ft
    R_es = rm.X_ee_sensor.rotation

    def rest(q):                          # the tool's weight in the sensor frame, Python FK
        rm.kinematics(q)
        g_s = (rm.R @ R_es).T @ (ft.tool_mass * G)
        return -np.r_[g_s, np.cross(ft.tool_com, g_s)]

    return SensorOracle(7, sim.dt, sim.arm_controller.sensor_wrench, rest,
                        cutoff_hz=kw.get("cutoff_hz", 50.0), resolution=kw.get("resolution"),
                        force_alpha=None if s.force_filter is None else s.force_filter.alpha,
                        max_jump=kw.get("ft_max_jump", (200.0, 20.0)), jump_hold=kw.get("ft_jump_hold", 2))


def _stream(rng, q0, dt, n):
    """Packets (seq, stamp, q, w) with NaN encoders, NaN and jumping F/T samples, repeated
    (stale) packets and gaps."""
    seq, t = 0, 0.0
    w = np.array([1.0, -2.0, 5.0, 0.1, 0.05, -0.02])
    out = []
    for k in range(n):
        r = rng.random()
        if r < 0.06 and out:                          # stale: the same packet again
            out.append(out[-1])
            continue
        seq += 1
        t += dt * (rng.integers(2, 6) if r < 0.1 else 1)   # a gap now and then
        q = q0 + 0.05 * np.sin(3.0 * t + np.arange(7))
        if rng.random() < 0.04:
            q = q.copy()
            q[rng.integers(7)] = np.nan
        w = w + rng.normal(0, 0.3, 6)
        wk = w.copy()
        u = rng.random()
        if u < 0.05:
            wk[rng.integers(6)] = np.inf if u < 0.02 else np.nan
        elif u < 0.12:
            wk[:3] += rng.choice([-1, 1]) * 300.0      # a spike (held) ...
            if u < 0.08:
                w = wk.copy()                          # ... or a real step (confirmed next)
        out.append((seq, t, q, wk))
    return out


@pytest.mark.parametrize("sensors", [{}, {"resolution": 1e-4}, {"force_cutoff_hz": 40.0},
                                     {"ft_jump_hold": 0, "ft_max_jump": (50.0, 5.0)}])
def test_sensor_model_equals_the_former_python_on_random_packets(sensors):
    sim = _sim(**sensors)
    core, oracle = sim.sensors.core, _oracle(sim, **sensors)
    rng = np.random.default_rng(11 + len(str(sensors)))
    q0 = sim.q0 + 0.0
    for trial in range(3):
        core.reset(q0, 0.0)
        oracle.reset(q0, 0.0)
        first_nan = trial == 1
        pks = _stream(rng, q0, sim.dt, 400)
        if first_nan:   # nothing measured yet and the first F/T sample non-finite: the rest reading
            s0, t0, q, w = pks[0]
            pks[0] = (s0, t0, q, np.full(6, np.nan))
        now = 0.0
        for seq, stamp, q, w in pks:
            now += sim.dt
            got = dict(zip(("q", "dq", "f", "f_ff", "wrench_raw", "stamp", "seq", "stale", "age", "ft_age",
                            "flags"), core.measure_packet(seq, stamp, q, w, now)))
            exp = oracle.measure(seq, stamp, q, w, now)
            for key in ("q", "dq", "f", "f_ff", "wrench_raw"):
                np.testing.assert_allclose(got[key], exp[key], rtol=0, atol=1e-9, err_msg=f"{key} at seq {seq}")
            for key in ("stamp", "seq", "stale", "flags"):
                assert got[key] == exp[key], (key, seq, got[key], exp[key])
            assert got["age"] == pytest.approx(exp["age"], abs=1e-12)
            assert got["ft_age"] == pytest.approx(exp["ft_age"], abs=1e-12)
            assert np.all(np.isfinite(np.r_[got["q"], got["dq"], got["f"], got["f_ff"]]))


def test_the_checks_were_exercised():
    """The stream of the test above reaches every flag of the checks (else it tests too little)."""
    sim = _sim()
    core = sim.sensors.core
    core.reset(sim.q0, 0.0)
    seen = 0
    now = 0.0
    for seq, stamp, q, w in _stream(np.random.default_rng(5), sim.q0, sim.dt, 2000):
        now += sim.dt
        seen |= core.measure_packet(seq, stamp, q, w, now)[-1]
    assert seen & 0b11111 == 0b11111, bin(seen)   # FT_NONFINITE, FT_JUMP, STALE, Q_INVALID, TIME_GAP


def _table_run(**kw):
    sim = Simulation("mpic", lambda s: default_task_reference(s.p0), duration=1.2, **kw)
    sim.run()
    return sim


def _untimed(log, data=None):
    """The log without its wall-time column (solve_time)."""
    d = log.data if data is None else data
    return np.delete(d, log.index["solve_time"], axis=1)


def test_block_path_equals_hook_path():
    """Whole blocks in one C++ call give the same log, flags and final state as the phases one by
    one with a (no-op) Python hook between them."""
    a = _table_run()
    b = _table_run(callback=lambda s, k: None)
    np.testing.assert_array_equal(_untimed(a.log), _untimed(b.log))
    np.testing.assert_array_equal(a.flags, b.flags)
    np.testing.assert_array_equal(a.ctrl_flags, b.ctrl_flags)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    np.testing.assert_array_equal(a.last.f, b.last.f)
    np.testing.assert_array_equal(a.u_prev, b.u_prev)


def test_a_second_run_continues_the_first():
    """run() twice continues time, the sensors' stream and the arm controller's state: the same log
    as one run of the whole duration."""
    a = Simulation("ic", lambda s: default_task_reference(s.p0), duration=0.6)
    l1 = _untimed(a.run(0.3))
    l2 = _untimed(a.run(0.3))
    b = Simulation("ic", lambda s: default_task_reference(s.p0), duration=0.6)
    np.testing.assert_array_equal(np.vstack([l1, l2]), _untimed(b.run()))


def test_a_push_keeps_the_tools_friction():
    """A hand push and the explicit friction act on the same tool body: each replaces only its own
    wrench in xfrc_applied, so after the push the body carries exactly the friction again (before
    the fix, the push overwrote the friction's part and left a lasting offset)."""
    from mpic.sim import HandPush

    seen = {}

    def check(sim, k):
        t = sim.t
        if 2.2 < t < 2.6 or 3.6 < t < 4.0:       # while the tool slides on the table
            push = sim.disturbance
            b = push._bid
            fr = np.array(sim.contact_friction.last_force)
            np.testing.assert_allclose(sim.data.xfrc_applied[b, :3], fr + push._applied[:3], atol=1e-9)
            seen[round(t, 1)] = np.linalg.norm(fr)

    sim = Simulation("ic", lambda s: default_task_reference(s.p0), duration=4.0,
                     disturbance=HandPush(2.0, duration=1.0, force=15.0, direction=(0, 1, 0)), callback=check)
    sim.run()
    assert len(seen) > 5 and max(seen.values()) > 0.05, seen     # friction acted during the checks
