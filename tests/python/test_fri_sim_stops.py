"""``mpic fri-sim``'s stops, against a minimal FRI client written on the codec alone: a joint
torque beyond the iiwa 14 limit, and commanded joint positions far from the measured ones, end
commanding with a safety stop; the receive multiplier sets the answer rate."""
from __future__ import annotations

import os
import re
import select
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from mpic import _core

fri = _core.fri
RT = ["--rt-priority", "20"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []


def run_client(sim_args, tau=None, dq_cmd=None, seconds=6.0, drop=()):
    """A bare client: answers as the vendor client would, with ``tau`` / q + ``dq_cmd`` in
    COMMANDING_ACTIVE; the datagrams numbered in ``drop`` (0 = the first) are lost on the way.  Returns (states seen, safety states seen, answers, sim output)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    if RT:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        except OSError:
            pass
    sim = subprocess.Popen([sys.executable, "-m", "mpic.cli", "fri-sim", "--client", f"127.0.0.1:{port}",
                            *RT, *sim_args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    c = fri.FriClient("auto", "ipo")
    states, safety, answers = [], [], 0
    n_rx = 0
    t_end = time.monotonic() + seconds
    try:
        while time.monotonic() < t_end:
            r, _, _ = select.select((s,), (), (), 0.5)
            if not r:
                if sim.poll() is not None:
                    break
                continue
            data, src = s.recvfrom(2048)
            n_rx += 1
            if n_rx - 1 in drop:
                continue
            if c.receive(data) != "ok":
                continue
            states.append(c.session_state)
            safety.append(c.message.get("robotInfo", {}).get("safetyState", 0))
            if c.session_state == 0:
                break
            if c.answer_due:
                q = None
                if c.session_state == 4 and dq_cmd is not None:
                    q = np.array(c.measured_position) + dq_cmd
                s.sendto(c.answer(tau if c.session_state == 4 else None, q), src)
                answers += 1
        out, _ = sim.communicate(timeout=30)
    finally:
        if RT:
            try:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        if sim.poll() is None:
            sim.kill()
            sim.wait()
        s.close()
    return np.array(states), np.array(safety), answers, out


def test_torque_limit_stop():
    tau = np.zeros(7)
    tau[5] = 39.9 + 10.0          # joint 6: 40 N m limit, gravity ~0 at home
    states, safety, _, out = run_client(["--duration", "2"], tau=tau)
    assert 4 in states, out
    k = int(np.argmax(states == 4))
    after = states[k:]
    assert 2 in after and np.any(safety[k:] == 1), out
    assert "torque" in out and "beyond the limit" in out


def test_position_check_stop():
    states, safety, _, out = run_client(["--duration", "2", "--position-tolerance", "0.05"],
                                        tau=np.zeros(7), dq_cmd=np.r_[0.0, 0.0, 0.0, 0.2, 0, 0, 0])
    assert 4 in states and np.any(safety == 1), out
    assert "commanded joint position 4" in out


@pytest.mark.parametrize("mult", [2, 3])
def test_receive_multiplier_sets_the_answer_rate(mult):
    states, safety, answers, out = run_client(["--duration", "1.5", "--receive-multiplier", str(mult)],
                                              tau=np.zeros(7))
    n = int(np.sum(states != 0))
    assert abs(answers - n // mult) <= 1, (answers, n)
    assert 4 in states, out               # the robot reached commanding with 1/N answers


@pytest.mark.parametrize("mult", [2, 3])
def test_one_lost_datagram_under_a_receive_multiplier(mult):
    """FRI §9: after one lost monitoring datagram the client's answers reflect other counters of
    the same answer period (its counter counts what it received); the robot still matches them, so
    the quality stays up and commanding goes on to the end of the session."""
    states, safety, answers, out = run_client(["--duration", "2.5", "--receive-multiplier", str(mult)],
                                              tau=np.zeros(7), drop=(600,))
    k = int(np.argmax(states == 4))
    assert 4 in states and k < 600, out
    assert "POOR" not in out and not np.any(safety), out
    after = states[k:]
    assert np.all(after[after != 0] == 4), out      # commanding until the session ends
    missed = int(re.search(r"\((\d+) on time, (\d+) missed\)", out).group(2))
    assert missed <= 3, out


def test_quality_policy_is_configurable():
    """FRI §11: the thresholds are unknown, so they are options.  A strict policy (POOR after one
    missed answer) ends commanding on the first lost datagram; the default tolerates it."""
    from mpic.sim.fri_sim import FriSim
    with pytest.raises(ValueError, match="quality_misses"):
        FriSim(quality_misses=(5, 1, 2))
    with pytest.raises(ValueError, match="poor_after"):
        FriSim(poor_after=0)
    states, safety, answers, out = run_client(["--duration", "2", "--poor-after", "1"], tau=np.zeros(7), drop=(500,))
    assert "connection quality POOR while commanding" in out, out
    states, safety, answers, out = run_client(["--duration", "2"], tau=np.zeros(7), drop=(500,))
    assert "POOR" not in out, out
