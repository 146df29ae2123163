"""The drivers' compute per control tick, side by side: the iiwa FRI driver (receive -> decode ->
step -> encode -> send, on a stand-in robot over loopback UDP, and on ``mpic fri-sim``) and the
Franka driver (readOnce -> step -> writeOnce, on an in-process stand-in for pylibfranka's
robot), same controller, same machine, same run.

    python -m mpic.experiments.bench_drivers [--seconds 4] [--controller ic|mpic] [--fri-sim]
        [--before PYTHON]

``--before PYTHON``: the iiwa rows also with another installed build of mpic (the interpreter of
its virtual environment, e.g. the build before a change), run alternately with this build's rows
in the same run, so that both see the same machine load.

The stand-in FRI robot is a separate process that sends pre-encoded 2.7 monitoring datagrams
(MONITORING_READY, COMMANDING_WAIT, then COMMANDING_ACTIVE, IDLE at the end) and drains the
answers: what is measured is the driver alone.  Paced every 2 ms (the driver sleeps between
datagrams, as on a robot), or back to back (the next datagram when the answer is there), which
is how the in-process Franka stand-in runs.  Prints median, p99 and max [us].
"""
from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np

from mpic import _core

HOME = np.array([0.0, 0.859548, 0.0, -1.663838, 0.0, 0.618207, 0.0])   # the bundled iiwa's home key


def standin(port: int, period_ms: int, seconds: float, rt: int, pingpong: bool = False) -> None:
    """The stand-in FRI robot (2.7): the arm at rest at HOME; paced every period, or (pingpong)
    the next datagram as soon as the answer has arrived."""
    fri = _core.fri
    if rt:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt))
        except OSError:
            pass
    jv = {"value": [float(x) for x in HOME]}
    z = {"value": [0.0] * 7}
    n_active = int(seconds * 1000 / period_ms)
    states = [2] * 50 + [3] * 10 + [4] * n_active + [0] * 3
    frames = []
    for k, s in enumerate(states):
        m = {"header": {"messageIdentifier": fri.MONITOR_MESSAGE_ID, "sequenceCounter": k,
                        "reflectedSequenceCounter": max(0, k - 1)},
             "robotInfo": {"numberOfJoints": 7, "safetyState": 0, "driveState": [2] * 7, "operationMode": 2,
                           "controlMode": 2},
             "monitorData": {"measuredJointPosition": jv, "measuredTorque": z, "commandedTorque": z,
                             "externalTorque": z},
             "connectionInfo": {"sessionState": s, "quality": 3, "sendPeriod": period_ms, "receiveMultiplier": 1}}
        if s in (3, 4):
            m["ipoData"] = {"jointPosition": jv, "clientCommandMode": 3, "overlayType": 1,
                            "trackingPerformance": 1.0}
        frames.append(fri.encode_monitoring(m, "2.7"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    period = period_ms * 1e-3
    if pingpong:       # the next datagram as soon as the answer is there (as the Franka stand-in)
        sock.settimeout(period)
        time.sleep(0.05)
        for f in frames:
            sock.sendto(f, ("127.0.0.1", port))
            try:
                sock.recvfrom(2048)
            except (socket.timeout, OSError):
                pass
        sock.close()
        return
    sock.setblocking(False)
    t0 = time.perf_counter() + 0.05
    for k, f in enumerate(frames):
        target = t0 + k * period
        now = time.perf_counter()
        if target > now:         # sleep only: a spinning stand-in would share the driver's core
            time.sleep(target - now)
        sock.sendto(f, ("127.0.0.1", port))
        while True:
            try:
                sock.recvfrom(2048)
            except (BlockingIOError, OSError):
                break
    sock.close()


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def bench_iiwa(controller: str, seconds: float, rt: int, fri_sim: bool = False, period_ms: int = 2,
               pingpong: bool = False, run=None):
    """run: ``fn(driver, duration) -> (log, stats)`` in place of ``driver.run`` (e.g. with a
    live stream)."""
    from mpic.drivers.iiwa import IiwaDriver
    from mpic.references import CircleReference
    port = _free_port()
    drv = IiwaDriver(port, controller=controller, rt_priority=rt, log=lambda s: None,
                     reference=lambda p0: CircleReference(p0, 0.01, 2.0))
    if fri_sim:
        cmd = [sys.executable, "-m", "mpic.cli", "fri-sim", "--client", f"127.0.0.1:{port}", "--duration",
               str(seconds + 1.0), "--period-ms", str(period_ms)] + (["--rt-priority", str(rt)] if rt else [])
    else:
        cmd = [sys.executable, "-m", "mpic.experiments.bench_drivers", "--standin", str(port),
               "--period-ms", str(period_ms), "--seconds", str(seconds), "--rt", str(rt)] \
            + (["--pingpong"] if pingpong else [])
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        log, st = (run or _run)(drv, seconds + 10.0)
    finally:
        p.wait(timeout=30)
    return np.asarray(st.compute), st


def _run(drv, duration):
    return drv.run(duration)


def bench_franka(controller: str, seconds: float, rt: int, run=None):
    import pylibfranka as pf

    from mpic.drivers.base import set_realtime_priority
    from mpic.drivers.franka import FrankaDriver, fr3_arm_model
    from mpic.references import CircleReference
    F_T_EE = np.eye(4)
    F_T_EE[2, 3] = 0.1034
    q = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = fr3_arm_model(F_T_EE).frame_placement(q)
    state = SimpleNamespace(q=q.tolist(), dq=[0.0] * 7, O_T_EE=T.flatten(order="F").tolist(),
                            F_T_EE=F_T_EE.flatten(order="F").tolist(), tau_J=[1.0, -30.0, 0, 22.0, 0.8, 2.1, 0],
                            tau_J_d=[0.0] * 7, O_F_ext_hat_K=[0.0] * 6, O_ddP_O=[0.0, 0.0, -9.81],
                            tau_ext_hat_filtered=[0.0] * 7, last_motion_errors="")

    class Period:
        def to_sec(self):
            return 1e-3

    class Robot:
        def read_once(self):
            return state

        def load_model(self):
            return None

        def start_torque_control(self):
            class Active:
                def readOnce(self):
                    return state, Period()

                def writeOnce(self, cmd):
                    state.tau_J_d = list(cmd.tau_J)
            return Active()

        def stop(self):
            pass

    drv = FrankaDriver(robot=Robot(), controller=controller, log=lambda s: None,
                       reference=lambda p0: CircleReference(p0, 0.01, 2.0))
    restore = set_realtime_priority(rt, lambda s: None)
    try:
        log, st = (run or _run)(drv, seconds)
    finally:
        restore()
    return np.asarray(st.compute), st


_BEFORE_CODE = (
    "import sys, numpy as np\n"
    "from mpic.experiments.bench_drivers import bench_iiwa\n"
    "x, _ = bench_iiwa(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), pingpong=sys.argv[4] == '1')\n"
    "np.save(sys.stdout.buffer, np.asarray(x))\n")


def bench_iiwa_with(python: str, controller: str, seconds: float, rt: int, pingpong: bool):
    """bench_iiwa run by another interpreter (another installed build of mpic)."""
    import io
    r = subprocess.run([python, "-c", _BEFORE_CODE, controller, str(seconds), str(rt), "1" if pingpong else "0"],
                       capture_output=True, timeout=120 + 3 * seconds)
    if r.returncode != 0:
        raise RuntimeError(f"{python}: {r.stderr.decode(errors='replace').strip().splitlines()[-1:]}")
    return np.load(io.BytesIO(r.stdout))


def _row(name, c):
    c = c[len(c) // 20:] if len(c) > 100 else c        # the first 5 %: warm-up
    return (f"{name:<52} {len(c):>6} {np.median(c) * 1e6:>9.1f} {np.percentile(c, 99) * 1e6:>9.1f} "
            f"{c.max() * 1e6:>9.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mpic.experiments.bench_drivers", description=__doc__)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--controller", default="both", choices=("ic", "mpic", "both"))
    ap.add_argument("--fri-sim", action="store_true", help="also the iiwa driver on mpic fri-sim")
    ap.add_argument("--rt", type=int, default=20 if hasattr(os, "geteuid") and os.geteuid() == 0 else 0,
                    help="SCHED_FIFO priority of the processes (default 20 as root, else 0)")
    ap.add_argument("--before", metavar="PYTHON", default=None,
                    help="also the iiwa rows with another build of mpic: that virtual environment's python")
    ap.add_argument("--standin", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--period-ms", type=int, default=2)
    ap.add_argument("--pingpong", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.standin is not None:
        standin(a.standin, a.period_ms, a.seconds, a.rt, a.pingpong)
        return 0
    print(f"compute per tick [us] (first 5 % dropped), {a.seconds:g} s each, SCHED_FIFO {a.rt or 'off'}")
    print(f"{'driver / robot / controller':<52} {'ticks':>6} {'median':>9} {'p99':>9} {'max':>9}")
    for c in (("ic", "mpic") if a.controller == "both" else (a.controller,)):
        for pingpong, what in ((False, "500 Hz"), (True, "back-to-back")):
            if a.before:
                try:
                    x = bench_iiwa_with(a.before, c, a.seconds, a.rt, pingpong)
                    print(_row(f"iiwa FRI 2.7, stand-in {what}, {c}, before", x), flush=True)
                except (RuntimeError, subprocess.SubprocessError, ValueError) as e:
                    print(f"iiwa, build before: skipped ({e})")
            x, st = bench_iiwa(c, a.seconds, a.rt, pingpong=pingpong)
            print(_row(f"iiwa FRI 2.7, stand-in {what}, {c}" + (", this build" if a.before else ""), x), flush=True)
        if a.fri_sim:
            x, st = bench_iiwa(c, a.seconds, a.rt, fri_sim=True)
            print(_row(f"iiwa FRI 2.7, mpic fri-sim 500 Hz, {c}", x), flush=True)
        try:
            x, st = bench_franka(c, a.seconds, a.rt)
            print(_row(f"franka, stand-in robot (in process) 1 kHz, {c}", x), flush=True)
        except ImportError as e:
            print(f"franka: skipped ({e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
