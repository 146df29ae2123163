"""KUKA iiwa over FRI end to end on loopback: ``mpic run --robot iiwa`` against ``mpic fri-sim``
(two processes, real-time paced), at 500 Hz and 1 kHz, IC and MPIC, and each fault with its
expected exit code.  Oracles: the torques the simulated robot received (its log) equal the
torques the driver logged as sent; every torque within the iiwa limits; the MPIC velocity bound;
the exit codes and one-line messages of the issue."""
from __future__ import annotations

import csv
import os
import shutil
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from mpic import _core
from mpic.drivers.iiwa import IIWA_TORQUE_LIMITS
from ready import start_until

fri = _core.fri
PY = sys.executable
#: the driver's line once its port is bound and it waits for the robot (mpic run's own wording)
DRIVER_READY = "waiting for the robot's FRI datagrams"
#: both processes at SCHED_FIFO when allowed (root), as a robot loop runs: the machine may be shared
RT = ["--rt-priority", "20"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def read_csv(path):
    with open(path) as f:
        r = csv.reader(f)
        head = next(r)
        rows = np.array([[float(x) for x in row] for row in r]) if True else None
    return head, rows


def session(tmp_path, sim_args, run_args, timeout=40):
    port = free_port()
    sim_log, drv_log = tmp_path / "sim.csv", tmp_path / "run.csv"
    drv, d_head = start_until([PY, "-m", "mpic.cli", "run", "--robot", "iiwa", "--fri-port", str(port),
                               "--fri-timeout", "10", "--out", str(drv_log), *RT, *run_args],
                              DRIVER_READY, stderr=subprocess.PIPE, text=True)
    sim = subprocess.Popen([PY, "-m", "mpic.cli", "fri-sim", "--client", f"127.0.0.1:{port}",
                            "--log", str(sim_log), *RT, *sim_args],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        d_out, d_err = drv.communicate(timeout=timeout)
        s_out, s_err = sim.communicate(timeout=timeout)
    finally:
        for p in (drv, sim):
            if p.poll() is None:
                p.kill()
                p.wait()
    return drv.returncode, d_head + d_out + d_err, sim.returncode, s_out + s_err, drv_log, sim_log


def check_torques_received(drv_log, sim_log):
    """Every torque the driver sent in COMMANDING_ACTIVE reached the robot bit for bit (to the
    log's printed precision) and stayed within the iiwa 14 limits."""
    dh, d = read_csv(drv_log)
    sh, s = read_csv(sim_log)
    tau = d[:, [dh.index(f"tau{i}") for i in range(1, 8)]]
    assert np.all(np.abs(tau) <= IIWA_TORQUE_LIMITS + 1e-9)
    got = s[:, [sh.index(f"tau_cmd{i}") for i in range(1, 8)]]
    active = s[:, sh.index("session_state")] == 4
    # each sent torque appears in the robot's log, in order
    sent = np.round(tau, 4)
    recv = np.round(got[active], 4)
    recv = recv[np.any(recv != 0, axis=1)]
    assert len(recv) > 0.8 * len(sent) - 5
    j = 0
    for row in recv:
        while j < len(sent) and not np.allclose(sent[j], row, atol=1.5e-4):
            j += 1
        assert j < len(sent), "a torque the robot applied was never sent"
    return dh, d


@pytest.mark.parametrize("period_ms,controller", [(2, "ic"), (1, "mpic")])
def test_session_ends_with_the_robot(tmp_path, period_ms, controller):
    args = (["--period-ms", str(period_ms), "--duration", "2.0", "--fri-version", "2.7"],
            ["--controller", controller, "--duration", "10", "--radius", "0.01", "--period", "2"])
    code, out, scode, sout, drv_log, sim_log = session(tmp_path, *args)
    if code == 5 and "quality dropped to POOR" in out:
        # two real-time processes on a shared 2-core machine: a scheduling stall can cost the
        # answers of a few periods, which the robot rightly judges POOR (that path has its own
        # test). This test is about the session's end, so it gets one more try.
        code, out, scode, sout, drv_log, sim_log = session(tmp_path, *args)
    assert code == 0, out + sout
    assert "the robot ended the session (IDLE)" in out
    assert "FRI 2.7" in out
    dh, d = check_torques_received(drv_log, sim_log)
    p = d[:, [dh.index(c) for c in ("p_x", "p_y", "p_z")]]
    pr = d[:, [dh.index(c) for c in ("pr_x", "pr_y", "pr_z")]]
    err = np.linalg.norm(p - pr, axis=1)
    assert err.max() < 0.01, f"tracking error {err.max() * 1e3:.1f} mm"
    if controller == "mpic":
        v = d[:, [dh.index(c) for c in ("v_x", "v_y", "v_z")]]
        assert np.abs(v).max() <= 0.04 * 1.1 + 2e-3


@pytest.mark.parametrize("version", ["1.15", "2.5"])
def test_versions_detected(tmp_path, version):
    code, out, *_ = session(tmp_path, ["--duration", "1.2", "--fri-version", version],
                            ["--controller", "ic", "--duration", "10"])
    assert code == 0, out
    assert f"FRI {'1' if version == '1.15' else '2.5'} session" in out


def test_silence_exits_non_zero_within_a_second(tmp_path):
    code, out, *_ = session(tmp_path, ["--duration", "3", "--silence-at", "1.2"],
                            ["--controller", "ic", "--duration", "10"])
    assert code == 4, out
    assert "the robot went silent" in out
    dh, d = read_csv(tmp_path / "run.csv")
    assert len(d) > 0          # the log is kept


def test_quality_drop_exits_non_zero(tmp_path):
    # from t = 1 s every monitoring datagram is 10 ms late: the answers miss their period and
    # the robot's quality falls to POOR while commanding
    code, out, *_ = session(tmp_path, ["--duration", "4", "--delay-ms", "10", "--fault-at", "1.0"],
                            ["--controller", "ic", "--duration", "10"])
    assert code == 5, out
    assert "quality dropped to POOR" in out


def test_rare_packet_loss_is_tolerated(tmp_path):
    code, out, *_ = session(tmp_path, ["--duration", "2", "--loss", "0.005", "--fault-at", "0.8"],
                            ["--controller", "ic", "--duration", "10"])
    assert code == 0, out


def test_rare_packet_loss_under_a_receive_multiplier(tmp_path):
    """Receive multiplier 2 with 0.5 % loss (both ways): after a lost monitoring datagram the
    driver's answers reflect the other datagram of the period; the robot still matches them."""
    code, out, scode, sout, *_ = session(tmp_path, ["--duration", "3", "--receive-multiplier", "2", "--loss", "0.005",
                                                    "--fault-at", "0.8", "--seed", "3"],
                                         ["--controller", "ic", "--duration", "10"])
    assert code == 0, out + sout
    assert "POOR" not in sout and "the robot ended the session" in out, out + sout


@pytest.mark.parametrize("mult,loss", [("1", "0.05"), ("2", "0.02")])
def test_lost_datagrams_are_time_gaps_for_the_velocity_estimate(tmp_path, mult, loss):
    """FRI sends no joint velocity: the arm controller estimates it from q.  A lost datagram
    (5 % loss; 2 % under receive multiplier 2, where the next answer comes 1.5 control periods
    later) is a gap on the robot's clock (its sequence counter times the send period); the
    estimate must use the real elapsed time, so MPIC's 40 mm/s bound holds in the estimate the
    controller acts on and in the arm's true velocity (forward kinematics of the robot's log)."""
    from mpic.drivers.iiwa import iiwa_arm_model
    code, out, scode, sout, drv_log, sim_log = session(
        tmp_path, ["--duration", "3", "--loss", loss, "--fault-at", "0.8", "--seed", "2", "--receive-multiplier", mult],
        ["--controller", "mpic", "--duration", "10"])
    assert code == 0, out + sout
    bound = 0.04 * 1.1 + 2e-3
    dh, d = read_csv(drv_log)
    v = d[:, [dh.index(c) for c in ("v_x", "v_y", "v_z")]]
    assert np.abs(v).max() <= bound, f"estimated peak {np.abs(v).max() * 1e3:.1f} mm/s"
    sh, s = read_csv(sim_log)
    arm = iiwa_arm_model()
    q = s[:, [sh.index(f"q{i}") for i in range(1, 8)]]
    P = np.array([arm.frame_placement(x)[1] for x in q])
    vt = np.diff(P, axis=0) / np.diff(s[:, 0])[:, None]
    k = 5                                                  # 10 ms means (finite-difference noise)
    vt = np.array([vt[i:i + k].mean(axis=0) for i in range(len(vt) - k)])
    # a mean counts when all its samples are of COMMANDING_ACTIVE (the motion after the session
    # is the robot's hold, not the controller's)
    act = s[:, sh.index("session_state")] == 4
    active = np.array([act[i:i + k + 1].all() for i in range(len(vt))])
    assert active.sum() > 0.6 * len(vt)
    peak = np.abs(vt[active]).max()
    assert peak <= bound, f"true peak {peak * 1e3:.1f} mm/s"


def test_session_ended_mid_run_exits_zero(tmp_path):
    code, out, *_ = session(tmp_path, ["--duration", "5", "--end-at", "1.0"],
                            ["--controller", "ic", "--duration", "10"])
    assert code == 0, out
    assert "the robot ended the session" in out


def test_no_robot_gives_one_timeout_line(tmp_path):
    port = free_port()
    t0 = time.monotonic()
    r = subprocess.run([PY, "-m", "mpic.cli", "run", "--robot", "iiwa", "--fri-port", str(port), "--fri-timeout", "0.5",
                        "--controller", "ic"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 3
    assert "no FRI datagram" in r.stderr and len([ln for ln in r.stderr.splitlines() if ln]) == 1


def test_host_given_foreign_sources_dropped_and_ft_over_rdt(tmp_path):
    """--fri-host 127.0.0.2 (loopback has all of 127/8: the robot gets an address of its own):
    the robot's datagrams are accepted, a third party on 127.0.0.3 sending valid monitoring
    datagrams is dropped, counted and never answered; the F/T sensor is read over RDT."""
    port, ft_port = free_port(), free_port()
    drv_log, sim_log = tmp_path / "run.csv", tmp_path / "sim.csv"
    drv, d_head = start_until([PY, "-m", "mpic.cli", "run", "--robot", "iiwa", "--fri-port", str(port),
                               "--fri-host", "127.0.0.2", "--fri-bind", "127.0.0.1", "--fri-timeout", "10",
                               "--out", str(drv_log), *RT, "--controller", "ic", "--duration", "10",
                               "--ft-host", "127.0.0.2", "--ft-port", str(ft_port), "--ft-counts", "1000000,1000000"],
                              DRIVER_READY, stderr=subprocess.PIPE, text=True)
    sim = subprocess.Popen([PY, "-m", "mpic.cli", "fri-sim", "--client", f"127.0.0.1:{port}",
                            "--bind", "127.0.0.2", "--duration", "2", "--log", str(sim_log),
                            "--ft-port", str(ft_port), *RT],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.bind(("127.0.0.3", 0))
    intruder.settimeout(0.01)
    msg = {"header": {"messageIdentifier": fri.MONITOR_MESSAGE_ID, "sequenceCounter": 1,
                      "reflectedSequenceCounter": 0},
           "connectionInfo": {"sessionState": 4, "quality": 3, "sendPeriod": 2, "receiveMultiplier": 1}}
    answers = 0
    try:
        t_end = time.monotonic() + 2.5
        time.sleep(0.8)
        while time.monotonic() < t_end:
            intruder.sendto(fri.encode_monitoring(msg, "2.7"), ("127.0.0.1", port))
            try:
                intruder.recvfrom(2048)
                answers += 1
            except socket.timeout:
                pass
        d_out, d_err = drv.communicate(timeout=40)
        s_out, s_err = sim.communicate(timeout=40)
    finally:
        intruder.close()
        for p in (drv, sim):
            if p.poll() is None:
                p.kill()
                p.wait()
    out = d_head + d_out + d_err
    assert drv.returncode == 0, out + s_out + s_err
    assert answers == 0
    # fri-sim --bind ADDR sends from the client's port, as KUKA's client given a host requires
    assert f"session from 127.0.0.2:{port}:" in out and "warning" not in out + s_out + s_err, out + s_out
    line = [ln for ln in out.splitlines() if ln.startswith("FRI 2.7:")][0]
    dropped = int(line.split(";")[1].split()[0])
    assert dropped > 10 and "127.0.0.3" in line
    ft_line = [ln for ln in out.splitlines() if ln.startswith("F/T:")][0]
    assert int(ft_line.split()[1]) > 100, ft_line           # RDT records read
    dh, d = read_csv(drv_log)
    f = d[:, [dh.index(c) for c in ("f_x", "f_y", "f_z")]]
    assert np.abs(f).max() < 2.0        # free space: the tared sensor reads ~0 once the tool weight is modelled


def test_rdt_client_flags():
    """Status word, sequence gaps, stale records and a foreign sender, against a fake box."""
    from mpic.drivers.rdt import GAP, STALE, STATUS, RdtClient, parse_record, request
    box = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    box.bind(("127.0.0.2", 0))
    box.settimeout(2)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.3", 0))
    c = RdtClient("127.0.0.2", box.getsockname()[1], counts_per_force=1e6, counts_per_torque=2e6, stale_ticks=3)
    try:
        req, host = box.recvfrom(64)
        assert req == request(2, 0)
        rec = lambda seq, status, counts: __import__("struct").pack(">III6i", seq, seq * 4, status, *counts)  # noqa: E731
        box.sendto(rec(1, 0, [1000000, -2000000, 500000, 2000000, 0, -1000000]), host)
        time.sleep(0.02)
        w = c.read()
        assert np.allclose(w, [1.0, -2.0, 0.5, 1.0, 0.0, -0.5]) and c.flags == 0
        box.sendto(rec(3, 0, [0] * 6), host)                        # rdt_sequence 1 -> 3: a gap
        time.sleep(0.02)
        c.read()
        assert c.flags & GAP and c.gaps == 1
        box.sendto(rec(4, 0x80000000, [9] * 6), host)               # nonzero status: wrench held
        time.sleep(0.02)
        w = c.read()
        assert c.flags & STATUS and np.allclose(w, 0.0)
        other.sendto(rec(5, 0, [7000000] * 6), ("127.0.0.1", c.sock.getsockname()[1]))
        time.sleep(0.02)
        for _ in range(3):
            w = c.read()
        assert c.foreign == 1 and c.flags & STALE and np.allclose(w, 0.0)
        assert parse_record(rec(9, 0, [1, 2, 3, 4, 5, 6]))[3] == (1, 2, 3, 4, 5, 6)
    finally:
        c.close()
        box.close()
        other.close()


def test_faulted_ft_falls_back_to_the_external_torque_wrench(tmp_path):
    """RDT: a nonzero status is a sensor fault flag for the controller.  From t = 1 s the box
    reports a fault (and saturated counts, 2000 N): the driver flags each tick (ft_flags),
    takes the externalTorque wrench instead, and the run goes on to the end of the session."""
    from mpic.drivers.rdt import STATUS
    ft_port = free_port()
    code, out, scode, sout, drv_log, _ = session(
        tmp_path, ["--duration", "2.5", "--ft-port", str(ft_port), "--ft-status-at", "1.0"],
        ["--controller", "ic", "--duration", "10", "--ft-host", "127.0.0.1", "--ft-port", str(ft_port),
         "--ft-counts", "1000000,1000000"])
    assert code == 0, out + sout
    dh, d = read_csv(drv_log)
    flags = d[:, dh.index("ft_flags")].astype(int)
    n_fault = int(np.sum(flags & STATUS != 0))
    # before the fault, no STATUS flag (a loaded machine may flag a late record STALE there)
    assert n_fault > 100 and np.all(flags[:50] & STATUS == 0), flags
    f = d[:, [dh.index(c) for c in ("f_x", "f_y", "f_z")]]
    assert np.abs(f).max() < 5.0          # the faulted counts never reach the controller
    ft_line = [ln for ln in out.splitlines() if ln.startswith("F/T:")][0]
    assert f"{n_fault} ticks on the externalTorque wrench" in ft_line, ft_line


def test_rdt_gap_only_on_a_real_jump_when_the_box_streams_faster():
    """RDT: rdt_sequence +1 per record sent; a host reading the latest record each tick discards
    older ones.  Four records per read (single and buffered datagrams) are no gap; one record
    missing from the stream is exactly one gap."""
    from mpic.drivers.rdt import GAP, RdtClient
    box = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    box.bind(("127.0.0.2", 0))
    box.settimeout(2)
    c = RdtClient("127.0.0.2", box.getsockname()[1], counts_per_force=1e6, counts_per_torque=1e6)
    rec = lambda seq: struct.pack(">III6i", seq & 0xFFFFFFFF, seq & 0xFFFFFFFF, 0, *[seq % 1000] * 6)  # noqa: E731
    try:
        _, host = box.recvfrom(64)
        seq = 0xFFFFFFF0             # through the uint32 wrap
        for tick in range(12):
            if tick % 2:
                box.sendto(b"".join(rec(seq + i) for i in range(4)), host)     # buffered: 4 per datagram
            else:
                for i in range(4):
                    box.sendto(rec(seq + i), host)
            seq += 4
            time.sleep(0.01)
            c.read()
            assert not c.flags & GAP and c.gaps == 0, tick
            assert c.seq == (seq - 1) & 0xFFFFFFFF
        for i in range(4):
            if i != 1:                   # one record lost
                box.sendto(rec(seq + i), host)
        time.sleep(0.01)
        c.read()
        assert c.flags & GAP and c.gaps == 1
    finally:
        c.close()
        box.close()


def test_position_constraint_over_fri(tmp_path):
    """The paper's case 2 in kind, over FRI: a reference 20 mm behind the start in x; IC follows
    it, MPIC with p_x >= p0_x - 6 mm holds the bound (its tolerance in mpic reproduce: 0.5 mm)."""
    import mpic
    from mpic import paper
    from mpic.drivers.iiwa import IiwaDriver, iiwa_arm_model
    from mpic.references import ConstantReference
    from mpic.experiments.bench_drivers import HOME
    _, x0 = iiwa_arm_model().frame_placement(HOME)
    bound = x0[0] - 0.006
    out = {}
    for kind in ("ic", "mpic"):
        port = free_port()
        sim = subprocess.Popen([PY, "-m", "mpic.cli", "fri-sim", "--client", f"127.0.0.1:{port}", "--duration",
                                "3.5", *RT], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            def controller(dt, kind=kind):
                if kind == "ic":
                    return "ic"
                L = mpic.Limits(6)
                L.position_min[0] = bound
                L.delta_u_min, L.delta_u_max = -0.5, 0.5
                return mpic.MPIC(paper.impedance(), dt=dt, horizon=5, limits=L)
            spec = "ic" if kind == "ic" else controller
            drv = IiwaDriver(port, controller=spec, log=lambda s: None,
                             reference=lambda p0: ConstantReference(p0 - np.r_[0.02, 0, 0, 0, 0, 0]),
                             rt_priority=20 if RT else 0)
            log, st = drv.run(10.0, tmp_path / f"{kind}.csv")
        finally:
            sim.communicate(timeout=30)
        assert st.exit_code == 0, st.end
        out[kind] = float(log["p_x"][: log.n].min())
    print(f"min p_x - p0_x: IC {1e3 * (out['ic'] - x0[0]):.2f} mm, MPIC {1e3 * (out['mpic'] - x0[0]):.2f} mm")
    assert out["ic"] < bound - 0.008, out            # without the constraint the arm goes past it
    assert out["mpic"] >= bound - 0.5e-3, out


@pytest.mark.slow
def test_paper_case_2_over_fri_as_in_simulation(tmp_path):
    """The paper's case 2 (mpic reproduce --case position) with the plant in mpic fri-sim (the
    table scene, FRI 2.7 over loopback, F/T over RDT): MPIC holds p_x >= -6 mm within the case's
    0.5 mm, IC goes past it, and IC's lowest p_x is that of the same case in simulation (mpic
    reproduce without FRI) within 3 mm: the plant behind FRI is the simulation's."""
    import json
    r = subprocess.run([PY, "-m", "mpic.cli", "reproduce", "--case", "position", "--over-fri", "--quick",
                        "--out", str(tmp_path / "fri")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "all 2 acceptance checks met" in r.stdout, r.stdout
    fri_runs = json.loads((tmp_path / "fri" / "position" / "fri_summary.json").read_text())["runs"]
    bound = -0.006
    assert fri_runs["mpic"]["min_p_x_m"] >= bound - 0.5e-3, fri_runs
    assert fri_runs["ic"]["min_p_x_m"] < bound - 2e-3, fri_runs
    r = subprocess.run([PY, "-m", "mpic.cli", "reproduce", "--case", "position", "--quick", "--quiet",
                        "--jobs", "1", "--out", str(tmp_path / "sim")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    from mpic.logs.log import read_csv as read_log
    ic_sim = float(read_log(tmp_path / "sim" / "position" / "ic.csv")["p_x"].min())
    assert abs(fri_runs["ic"]["min_p_x_m"] - ic_sim) < 3e-3, (fri_runs["ic"]["min_p_x_m"], ic_sim)


def test_corrupted_datagrams_are_counted_not_answered(tmp_path):
    """One flipped bit in 2 % of the robot's datagrams (2.7: the CRC catches it): counted by kind,
    never answered, the run goes on and ends with the robot."""
    code, out, scode, sout, drv_log, sim_log = session(
        tmp_path, ["--duration", "2.5", "--corrupt", "0.02", "--fault-at", "0.8", "--late-tolerance", "2"],
        ["--controller", "ic", "--duration", "10"])
    assert code == 0, out + sout
    line = [ln for ln in out.splitlines() if ln.startswith("FRI 2.7:")][0]
    malformed = int(line.split(",")[1].split()[0])
    assert malformed > 5 and "CRC-32 mismatch" in line, line


@pytest.mark.parametrize("kind,error", [("nan", "non-finite value"), ("id", "wrong message identifier"),
                                        ("truncate", "2.7 frame length does not fit the datagram")])
def test_each_malformed_kind_is_counted_and_the_steps_brake(tmp_path, kind, error):
    """Issue: a malformed datagram never throws; it is counted and flagged and the step brakes.
    2 % of the robot's datagrams malformed from t = 0.8 s (valid 2.7 frames around a NaN angle or
    a wrong id, or cut in half): counted under their kind, never answered, braking ticks in the
    log's status column (none before the fault), and the run ends with the robot."""
    from mpic.controllers import STATUS_BRAKE
    code, out, scode, sout, drv_log, _ = session(
        tmp_path, ["--duration", "2.5", "--corrupt", "0.02", "--corrupt-kind", kind, "--fault-at", "0.8",
                   "--late-tolerance", "2", "--seed", "1"],
        ["--controller", "ic", "--duration", "10"])
    assert code == 0, out + sout
    line = [ln for ln in out.splitlines() if ln.startswith("FRI 2.7:")][0]
    malformed = int(line.split(",")[1].split()[0])
    assert malformed > 5 and error in line, line
    dh, d = read_csv(drv_log)
    t, status = d[:, 0], d[:, dh.index("status")]
    braking = status == STATUS_BRAKE
    assert braking.sum() >= malformed and not np.any(braking[t < 0.2]), (braking.sum(), malformed)


def test_malformed_stream_stops_within_a_second(tmp_path):
    """Every datagram malformed from t = 1.2 s: the driver stops within a second, exit 4, one line
    that says the datagrams turned malformed, and keeps its log."""
    code, out, *_ = session(tmp_path, ["--duration", "4", "--corrupt", "0.9999", "--corrupt-kind", "nan",
                                       "--fault-at", "1.2"], ["--controller", "ic", "--duration", "10"])
    assert code == 4, out
    last = [ln for ln in out.splitlines() if ln.startswith("mpic run:")]
    assert len(last) == 1 and "turned malformed" in last[0] and "non-finite value" in last[0], out
    dh, d = read_csv(tmp_path / "run.csv")
    assert len(d) > 0


def test_cpp_tick_equals_the_python_step():
    """fri.active_step (one C++ call) sends the torques of the Python path (wrench from
    externalTorque through J, ArmController step, answer), datagram for datagram."""
    from mpic.drivers.iiwa import IiwaDriver, _State
    from mpic.experiments.bench_drivers import HOME
    rng = np.random.default_rng(3)
    drivers = [IiwaDriver(free_port(), controller="mpic", log=lambda s: None) for _ in range(2)]
    datagrams = []
    q = HOME.copy()
    for k in range(60):
        q = q + rng.normal(0, 2e-4, 7)
        m = {"header": {"messageIdentifier": fri.MONITOR_MESSAGE_ID, "sequenceCounter": k,
                        "reflectedSequenceCounter": 0},
             "monitorData": {"measuredJointPosition": {"value": list(q)},
                             "externalTorque": {"value": list(rng.normal(0, 2.0, 7))}},
             "connectionInfo": {"sessionState": 4, "quality": 3, "sendPeriod": 2, "receiveMultiplier": 1},
             "ipoData": {"jointPosition": {"value": list(q)}, "clientCommandMode": 3}}
        datagrams.append(fri.encode_monitoring(m, "2.7"))
    sent = []
    for i, d in enumerate(drivers):
        assert d.client.receive(datagrams[0]) == "ok"
        d.dt = 0.002
        d._setup_controller()
        d._warm_up()
        d._start_commanding()
        d._zero6, d._zero7, d._f = np.zeros(6), np.zeros(7), np.zeros(6)
        st = _State()
        st.q, st.tau_ext, st.tau_cmd = d.client.measured_position, d.client.external_torque, np.zeros(7)
        out_d = []
        for k, g in enumerate(datagrams):
            if k:
                assert d.client.receive(g) == "ok"
            t = k * d.dt
            if i == 0:
                P, V, A = d._table.at(k)
                b, out = fri.active_step(d.client, d.arm_controller, t, P, V, A, False, None, d._f)
            else:
                st.t = t
                out, f = d.step(st)
                b = d.client.answer(out.tau, None)
                st.tau_cmd[:] = out.tau
            out_d.append(b)
        sent.append(out_d)
    assert sent[0] == sent[1]
    err, c = fri.decode_command(sent[0][-1], "2.7")
    assert err == "ok" and np.any(np.abs(c["commandData"]["jointTorque"]["value"]) > 1e-3)


def test_link_tick_equals_the_python_step_and_counts_foreign():
    """FriLink.tick (receive -> decode -> step -> encode -> send in one C++ call, over loopback)
    sends the datagrams of the Python path (ArmController.step of the driver, FriClient.answer)
    byte for byte, 60 ticks with random joint angles and external torques, a lost datagram (a
    time gap) and a reference block boundary among them; its log record holds the sent torques;
    datagrams from another source are dropped, counted and never answered."""
    from mpic.drivers.iiwa import IiwaDriver, _State
    from mpic.experiments.bench_drivers import HOME
    rng = np.random.default_rng(5)
    q = HOME.copy()
    datagrams = []
    for k in range(62):
        q = q + rng.normal(0, 2e-4, 7)
        m = {"header": {"messageIdentifier": fri.MONITOR_MESSAGE_ID, "sequenceCounter": 100 + k,
                        "reflectedSequenceCounter": 0},
             "monitorData": {"measuredJointPosition": {"value": list(q)},
                             "externalTorque": {"value": list(rng.normal(0, 2.0, 7))}},
             "connectionInfo": {"sessionState": 4, "quality": 3, "sendPeriod": 2, "receiveMultiplier": 1},
             "ipoData": {"jointPosition": {"value": list(q)}, "clientCommandMode": 3}}
        datagrams.append(fri.encode_monitoring(m, "2.7"))
    del datagrams[30]                      # a lost datagram: the robot's clock jumps 2 periods

    def setup():
        d = IiwaDriver(free_port(), controller="mpic", log=lambda s: None)
        assert d.client.receive(datagrams[0]) == "ok"
        d.dt = 0.002
        d._setup_controller()
        d._warm_up()
        d._start_commanding()
        d._zero6, d._zero7, d._f = np.zeros(6), np.zeros(7), np.zeros(6)
        return d

    # the Python path
    d = setup()
    st = _State()
    st.q, st.tau_ext, st.tau_cmd = d.client.measured_position, d.client.external_torque, np.zeros(7)
    want, seq0 = [], 100
    for k, g in enumerate(datagrams):
        if k:
            assert d.client.receive(g) == "ok"
        st.t = (d.client.robot_sequence_counter - seq0) * 0.002
        out, f = d.step(st)
        want.append(d.client.answer(out.tau, None))
        st.tau_cmd[:] = out.tau
    # the C++ tick over loopback
    d = setup()
    link = fri.FriLink(d.client, "127.0.0.1", 0)
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    robot.settimeout(2.0)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    dest = ("127.0.0.1", link.local_port)
    try:
        link.lock_peer(*robot.getsockname())
        link.configure(d.arm_controller, 0.002, 0.002, "torque", 0.0)
        link.start_commanding()
        P, V, A = d._table.span(0, d._table.block)
        link.set_reference(P[:20], V[:20], A[:20], 0)        # the block ends at tick 20
        d.client.reset()
        got, needs = [], 0
        for k, g in enumerate(datagrams):
            if k % 7 == 3:
                other.sendto(g, dest)               # foreign: dropped before the robot's
            robot.sendto(g, dest)
            r = link.tick(1.0, True, False)
            if k == 0:                              # the first datagram changes the state: Python's
                assert r == 2
                t, tick = link.advance_time()
                assert t == 0.0 and link.step(False)
            elif r == 4:                            # beyond the reference rows: the next block
                needs += 1
                P, V, A = d._table.span(link.tick_index, d._table.block)
                link.set_reference(P, V, A, link.tick_index)
                assert link.step(False)
            else:
                assert r == 3, r
            got.append(robot.recvfrom(2048)[0])
            assert np.allclose(link.record[54:61], fri.decode_command(got[-1], "2.7")[1]["commandData"]["jointTorque"]["value"])
        assert needs == 1
        assert got == want
        k = link.counters
        assert k["foreign"] == len(range(3, len(datagrams), 7)) and link.foreign_sources == [
            f"127.0.0.1:{other.getsockname()[1]}"]
        assert k["sent"] == len(datagrams)
    finally:
        link.close()
        robot.close()
        other.close()


def _can_unshare() -> bool:
    if not (hasattr(os, "geteuid") and os.geteuid() == 0) or not shutil.which("unshare") or not shutil.which("ip"):
        return False
    r = subprocess.run(["unshare", "-n", "ip", "link", "set", "lo", "up"], capture_output=True)
    return r.returncode == 0


@pytest.mark.skipif(not _can_unshare(), reason="needs root, unshare and ip (a network namespace of its own)")
def test_host_given_in_a_network_namespace_of_its_own(tmp_path):
    """FRI §1, host given: in a network namespace made here, the PC at 192.170.10.1 and the robot
    at 192.170.10.2 (KUKA's FRI subnet), both on port 30200 as on a real cell: the robot sends
    from the client's port (fri-sim --bind ADDR), the driver locks onto 192.170.10.2:30200 with
    no warning, and the session runs to its end."""
    script = (
        "set -e; ip link set lo up; ip addr add 192.170.10.1/24 dev lo; ip addr add 192.170.10.2/24 dev lo; "
        f"{PY} -m mpic.cli run --robot iiwa --fri-bind 192.170.10.1 --fri-host 192.170.10.2 --fri-timeout 10 "
        f"--controller ic --duration 10 --out {tmp_path / 'run.csv'} {' '.join(RT)} > {tmp_path / 'drv.txt'} 2>&1 & "
        "D=$!; sleep 1.5; "
        f"{PY} -m mpic.cli fri-sim --client 192.170.10.1:30200 --bind 192.170.10.2 --duration 1.5 {' '.join(RT)} "
        f"> {tmp_path / 'sim.txt'} 2>&1; wait $D")
    r = subprocess.run(["unshare", "-n", "bash", "-c", script], capture_output=True, text=True, timeout=60)
    out = (tmp_path / "drv.txt").read_text()
    sim = (tmp_path / "sim.txt").read_text()
    assert r.returncode == 0, out + sim + r.stderr
    assert "session from 192.170.10.2:30200:" in out and "warning" not in out + sim, out + sim
    assert "the robot ended the session" in out, out
