"""The iiwa driver's real-time options: the busy-poll receive (it still receives every datagram,
catches them spinning, and keeps its timeout), the memory lock, the CPU affinity (undone after
the run), and the per-tick profile (its pieces add up to the compute time the log records).
Oracles: datagrams counted on the sending side, the wall clock, the OS's own affinity, the log."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from mpic import _core
from mpic.drivers.base import realtime_setup

fri = _core.fri


def _link():
    client = fri.FriClient("auto", "ipo")
    return fri.FriLink(client, "127.0.0.1", 0)


SENDER = (
    "import os, socket, sys, time\n"
    "port, n, period = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])\n"
    "try:\n"
    "    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))   # paced on a shared machine\n"
    "except (AttributeError, OSError):\n"
    "    pass\n"
    "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
    "t0 = time.perf_counter() + 0.1\n"
    "for k in range(n):\n"
    "    left = t0 + k * period - time.perf_counter()\n"
    "    if left > 0:\n"
    "        time.sleep(left)\n"
    "    s.sendto(b'x' * 40, ('127.0.0.1', port))\n")


@pytest.mark.parametrize("spin", [0.0, 300e-6])
def test_busy_poll_receives_every_datagram(spin):
    link = _link()
    period = 2e-3
    if spin:
        link.set_busy_poll(spin, period)
    n = 150
    p = subprocess.Popen([sys.executable, "-c", SENDER, str(link.local_port), str(n), str(period)])
    got = 0
    try:
        while True:
            r = link.receive(0.5 if got == 0 else 0.05)
            if r is None:
                break
            got += 1           # each one is malformed for the client ("x" * 40): it is received
    finally:
        p.wait(timeout=30)
    assert got == n
    assert link.counters["received"] == n
    if spin:
        # spinning catches datagrams (how many depends on the sender's pacing on a loaded machine)
        assert link.spin_hits > 0, link.spin_hits
    else:
        assert link.spin_hits == 0


def test_busy_poll_keeps_the_timeout():
    link = _link()
    link.set_busy_poll(500e-6, 2e-3)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.sendto(b"x" * 40, ("127.0.0.1", link.local_port))
    assert link.receive(0.1) is not None      # arms the spin window (due 2 ms after this one)
    for timeout in (0.0, 0.001, 0.004, 0.02):
        t0 = time.perf_counter()
        assert link.receive(timeout) is None
        dt = time.perf_counter() - t0
        assert timeout - 1e-4 <= dt <= timeout + 0.01, (timeout, dt)
    s.close()


def test_busy_poll_settings_are_checked():
    link = _link()
    with pytest.raises(ValueError, match="at most the period"):
        link.set_busy_poll(2.1e-3, 2e-3)
    with pytest.raises(ValueError):
        link.set_busy_poll(-1e-6, 2e-3)
    link.set_busy_poll(2e-3, 2e-3)           # the whole period
    link.set_busy_poll(0.0, 2e-3)            # off
    with pytest.raises(ValueError, match="set_warm_up"):
        link.set_warm_up(-1e-6)
    link.set_warm_up(0.0)                    # off


def test_lock_memory_and_affinity_are_undone():
    said = []
    before = os.sched_getaffinity(0)
    cpu = min(before)
    restore = realtime_setup(0, cpu=cpu, lock_memory=True, say=said.append)
    try:
        assert os.sched_getaffinity(0) == {cpu}
        # mlockall refused (no CAP_IPC_LOCK, a small RLIMIT_MEMLOCK) is one line, not an error
        assert all("mlockall refused" in s for s in said), said
        if not said:
            with open("/proc/self/status") as f:
                locked = [ln for ln in f if ln.startswith("VmLck:")][0]
            assert int(locked.split()[1]) > 1000, locked      # kB: the process is locked in RAM
    finally:
        restore()
    assert os.sched_getaffinity(0) == before
    with open("/proc/self/status") as f:
        assert int([ln for ln in f if ln.startswith("VmLck:")][0].split()[1]) == 0


def test_bad_cpu_is_one_line():
    said = []
    restore = realtime_setup(0, cpu=100000, lock_memory=False, say=said.append)
    restore()
    assert len(said) == 1 and "CPU affinity 100000 refused" in said[0], said


@pytest.mark.parametrize("busy_poll", [0.0, 150e-6])
def test_profile_pieces_add_up_to_the_logged_compute(busy_poll):
    from mpic.experiments.bench_drivers import bench_iiwa
    cpu = max(os.sched_getaffinity(0))
    for _ in range(3):
        # a datagram is a spin hit only when it arrives inside the window around its due time: on a
        # loaded machine the Python stand-in can be late for a whole run (the C++ Link test checks
        # the hits with a sender of its own), so a run without hits is repeated, at most twice
        x, st = bench_iiwa("ic", 0.6, 0, cpu=cpu, lock_memory=False, busy_poll=busy_poll, profile=True)
        assert st.ok, st.end
        if not busy_poll or st.spin_hits > 0:
            break
    P = st.profile
    # the C++ ticks (the first COMMANDING_ACTIVE one steps on the Python path: not profiled)
    assert len(x) - 2 <= len(P) < len(x) and len(P) > 200
    # the profile's compute is the one the driver logged, tick by tick
    np.testing.assert_array_equal(P[:, 0], x[len(x) - len(P):])
    pieces = P[:, 1:7]               # read, decode, wrench+ref, step, encode, send (record is after)
    assert (pieces >= 0).all() and np.isfinite(P).all()
    gap = P[:, 0] - pieces.sum(axis=1)          # the clock reads between the pieces
    assert (gap >= -1e-9).all() and np.median(gap) < 5e-6, np.median(gap)
    assert np.median(P[:, 4]) > np.median(P[:, 5])   # the arm step costs more than the encoding
    if busy_poll:
        assert st.spin_hits > 0, st.spin_hits


def test_warm_up_runs_before_the_datagrams_and_the_driver_still_controls():
    """The driver with the warm-up (and the whole period busy-polled): it still steps every
    datagram in C++, the warm-up ran before datagrams (its count), and the run ends as without
    it.  (That the warm-up changes no torque is the C++ test FriDriverTick.WarmUp...: the same
    datagrams through a controller without it, bit for bit.)"""
    from mpic.experiments.bench_drivers import bench_iiwa
    cpu = max(os.sched_getaffinity(0))
    for _ in range(3):     # a run with the stand-in late throughout has no warm-up: repeated, at most twice
        x, st = bench_iiwa("ic", 0.6, 0, cpu=cpu, lock_memory=False, busy_poll=2e-3, warm_up=300e-6,
                           profile=True)
        assert st.ok, st.end
        if st.warm_ups > 0:
            break
    assert st.warm_ups > 0
    assert st.warm_ups <= len(x)        # at most one per tick
    P = st.profile
    assert len(P) > 200 and np.isfinite(P).all()
    np.testing.assert_array_equal(P[:, 0], x[len(x) - len(P):])


def test_whole_period_spin_is_cut_under_rt_throttling():
    """Under SCHED_FIFO with the kernel's real-time throttling on, a spin of the whole period is
    cut to SPIN_SHARE of it (else the kernel stops the driver for up to 50 ms a second), with one
    line; without SCHED_FIFO it is kept."""
    from mpic.drivers import iiwa
    from mpic.experiments.bench_drivers import bench_iiwa
    cpu = max(os.sched_getaffinity(0))
    x, st = bench_iiwa("ic", 0.3, 0, cpu=cpu, lock_memory=False, busy_poll=2e-3, profile=True)
    assert st.ok, st.end
    assert st.busy_poll == pytest.approx(2e-3)              # no SCHED_FIFO: the whole period
    if not (hasattr(os, "geteuid") and os.geteuid() == 0 and iiwa._rt_throttled()):
        pytest.skip("SCHED_FIFO needs root, or the throttling is off")
    x, st = bench_iiwa("ic", 0.3, 10, cpu=cpu, lock_memory=False, busy_poll=2e-3, profile=True)
    assert st.ok, st.end
    assert st.busy_poll == pytest.approx(iiwa.SPIN_SHARE * 2e-3)
    assert len(x) > 100


@pytest.mark.parametrize("kw, what", [(dict(warm_up=-1e-6), "warm_up"), (dict(warm_up=5e-3), "warm_up"),
                                      (dict(busy_poll=6e-3), "busy_poll")])
def test_warm_up_and_busy_poll_bounds_are_checked(kw, what):
    from mpic.drivers.iiwa import IiwaDriver
    with pytest.raises(ValueError, match=what):
        IiwaDriver(30200, controller="ic", log=lambda s: None, **kw)


def test_bench_runs_under_the_settings_it_is_given():
    """mpic_bench --rt-priority N --cpu C: its machine line reports the policy, the memory lock
    and the CPU it set (0 / -1 when refused)."""
    import json

    from mpic.experiments.bench import _bench_exe
    exe = _bench_exe()
    if not os.path.isfile(exe):
        pytest.skip("mpic_bench not installed")
    cpu = min(os.sched_getaffinity(0))
    r = subprocess.run([exe, "--horizons", "5", "--dts", "0.002", "--steps", "10", "--repeat", "1", "--no-qpoases",
                        "--rt-priority", "10", "--cpu", str(cpu)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout.splitlines()[0])["machine"]
    assert m["cpu_affinity"] == cpu
    root = hasattr(os, "geteuid") and os.geteuid() == 0
    if root:
        assert m["rt_priority"] == 10 and m["mlock"] == 1, m
    else:        # refused: reported as 0 with one line on stderr each
        assert m["rt_priority"] in (0, 10) and ("refused" in r.stderr or m["rt_priority"] == 10)
