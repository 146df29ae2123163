"""The drivers' compute per control tick, side by side: the iiwa FRI driver (receive -> decode ->
step -> encode -> send, on a stand-in robot over loopback UDP, and on ``mpic fri-sim``) and the
Franka driver (readOnce -> step -> writeOnce, on an in-process stand-in for pylibfranka's
robot), same controller, same machine, same run.

    python -m mpic.experiments.bench_drivers [--seconds 4] [--controller ic|mpic] [--fri-sim]
        [--rt N] [--cpu N] [--busy-poll US] [--warm-up US] [--profile] [--before PYTHON]
    python -m mpic.experiments.bench_drivers --compare [VARIANTS] [--rounds 3] [--rt N] [--cpu N]

The rows go from the defaults (no real-time settings) to all of them, one option added per
row: SCHED_FIFO (``--rt``), mlockall + stack prefault, the CPU affinity (``--cpu``), the
busy-poll receive (``--busy-poll``), the warm-up before each datagram (``--warm-up``); the
machine's load (/proc/loadavg) beside each row and the steal time of the run (/proc/stat) at
the end.  ``--compare``: the stand-in rows of the variants given (busy-poll and warm-up
settings on top of FIFO + mlock + cpu, and back to back), alternated over ``--rounds`` so that
all see the same load, pooled, with the profile's step, decode and send pieces.  ``--profile``: below each iiwa row, the per-piece
times of the slow ticks (read, decode, wrench and reference rows, step, encode, send), and the
page faults and preemptions (getrusage) over the ticks.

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
               pingpong: bool = False, run=None, cpu: int | None = None, lock_memory: bool | None = False,
               busy_poll: float = 0.0, profile: bool = False, warm_up: float = 0.0):
    """run: ``fn(driver, duration) -> (log, stats)`` in place of ``driver.run`` (e.g. with a
    live stream).  cpu, lock_memory, busy_poll [s]: the driver's real-time options.  profile:
    also return the C++ per-tick profile (FriLink.profile_data) as ``stats.profile``."""
    from mpic.drivers.iiwa import IiwaDriver
    from mpic.references import CircleReference
    port = _free_port()
    drv = IiwaDriver(port, controller=controller, rt_priority=rt, log=lambda s: None,
                     reference=lambda p0: CircleReference(p0, 0.01, 2.0), cpu=cpu, lock_memory=lock_memory,
                     busy_poll=busy_poll, warm_up=warm_up)
    if profile:
        drv.profile = int(seconds * 1000 / period_ms) + 100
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
    if profile and drv.link is not None:
        st.profile = np.array(drv.link.profile_data)
        st.spin_hits = drv.link.spin_hits
        st.warm_ups = drv.link.warm_ups
        st.received = drv.link.counters["received"]
        st.busy_poll = drv.link.busy_poll
    return np.asarray(st.compute), st


def _run(drv, duration):
    return drv.run(duration)


def bench_franka(controller: str, seconds: float, rt: int, run=None, cpu: int | None = None,
                 lock_memory: bool | None = False):
    import pylibfranka as pf

    from mpic.drivers.base import realtime_setup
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
    restore = realtime_setup(rt, cpu, lock_memory, lambda s: None)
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


def _trim(c):
    return c[len(c) // 20:] if len(c) > 100 else c        # the first 5 %: warm-up


def _row(name, c):
    c = _trim(np.asarray(c))
    return (f"{name:<86} {len(c):>6} {np.median(c) * 1e6:>8.1f} {np.percentile(c, 99) * 1e6:>8.1f} "
            f"{c.max() * 1e6:>8.1f}")


def _steal():
    """(steal, total) jiffies of all CPUs (/proc/stat), or None."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return v[7], sum(v)
    except (OSError, ValueError, IndexError):
        return None


def _load() -> str:
    try:
        return "load " + " ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:
        return "load ?"


PIECES = ("read", "decode", "wrench+ref", "step", "encode", "send", "record")


def _profile_lines(P) -> list:
    """What the slow ticks are made of: per piece, median and p99 over all ticks and the mean over
    the ticks above the compute p99; page faults and preemptions over those ticks."""
    P = _trim(P)
    if len(P) < 20:
        return []
    c = P[:, 0]
    slow = c > np.percentile(c, 99)
    out = ["    pieces [us]   " + " ".join(f"{n:>10}" for n in PIECES) + "   unaccounted"]
    un = c - P[:, 1:8].sum(axis=1) + P[:, 7]           # compute excludes the record piece
    for lab, f in (("median", lambda x: np.median(x)), ("p99", lambda x: np.percentile(x, 99)),
                   ("slow 1 %", lambda x: x[slow].mean())):
        out.append(f"    {lab:<13} " + " ".join(f"{f(P[:, 1 + k]) * 1e6:>10.1f}" for k in range(7))
                   + f"   {f(un) * 1e6:>10.1f}")
    w = int(np.argmax(c))
    out.append(f"    {'worst tick':<13} " + " ".join(f"{P[w, 1 + k] * 1e6:>10.1f}" for k in range(7))
               + f"   {un[w] * 1e6:>10.1f}   ({int(P[w, 8])} page faults, {int(P[w, 9])} preemptions)")
    out.append(f"    page faults in ticks: {int(P[:, 8].sum())} (in the slow 1 %: {int(P[slow, 8].sum())}); "
               f"preempted ticks: {int((P[:, 9] > 0).sum())} (in the slow 1 %: {int((P[slow, 9] > 0).sum())})")
    return out


DEFAULT_COMPARE = "none spin=100 spin=300 spin=800 spin=2000 warm=150,spin=300 warm=300,spin=500 warm=150,spin=2000 b2b"


def _variant(spec: str) -> dict:
    """'spin=US,warm=US,b2b' -> bench_iiwa keywords (none: the base settings only)."""
    kw = dict(busy_poll=0.0, warm_up=0.0, pingpong=False)
    for tok in filter(None, spec.split(",")):
        k, _, v = tok.partition("=")
        if k == "spin":
            kw["busy_poll"] = float(v) * 1e-6
        elif k == "warm":
            kw["warm_up"] = float(v) * 1e-6
        elif k == "b2b":
            kw["pingpong"] = True
        elif k != "none":
            raise ValueError(f"variant {spec!r}: {tok!r} (expected spin=US, warm=US, b2b or none)")
    return kw


def compare(specs, controller: str, seconds: float, rounds: int, rt: int, cpu, period_ms: int = 2,
            say=print) -> dict:
    """The variants alternated: round r runs each once (the order rotated by r), so that all see
    the same machine load; per variant the pooled compute [s], the per-piece profile and the
    load averages seen.  Returns {spec: (compute, profile, loads, spin hits, warm-ups, ticks,
    datagrams received)}."""
    res = {sp: ([], [], [], 0, 0, 0, 0) for sp in specs}
    for r in range(rounds):
        order = specs[r % len(specs):] + specs[:r % len(specs)]
        for sp in order:
            kw = _variant(sp)
            x, st = bench_iiwa(controller, seconds, rt, period_ms=period_ms, cpu=cpu, lock_memory=True,
                               profile=True, **kw)
            c, P, L, h, w, n, nr = res[sp]
            res[sp] = (c + list(_trim(x)), P + [_trim(st.profile)], L + [_load()], h + st.spin_hits,
                       w + st.warm_ups, n + len(x), nr + st.received)
            say(f"  round {r + 1}/{rounds} {sp:<22} median {np.median(x) * 1e6:6.1f} p99 "
                f"{np.percentile(x, 99) * 1e6:6.1f} us  ({_load()})")
    return res


def _compare_table(res, controller: str, rt: int, cpu, period_ms: int) -> list:
    out = [f"iiwa stand-in {1000 / period_ms:g} Hz, {controller}, FIFO {rt} + mlock + cpu {cpu}; "
           f"compute per tick [us], pooled over the rounds (first 5 % of each run dropped)",
           f"{'variant':<22} {'ticks':>6} {'median':>7} {'p99':>7} {'max':>7}  {'step med':>8} {'step p99':>8} "
           f"{'decode':>6} {'send':>6}  {'spin hits':>9} {'warm-ups':>8}",
           "  (step, decode, send: the --profile pieces; spin hits: of the datagrams received; warm-ups: of the "
           "ticks; load: the 1-min load average after each run)"]
    for sp, (c, P, L, h, w, n, nr) in res.items():
        c = np.asarray(c)
        P = np.concatenate(P) if P else np.zeros((0, 10))
        out.append(f"{sp:<22} {len(c):>6} {np.median(c) * 1e6:>7.1f} {np.percentile(c, 99) * 1e6:>7.1f} "
                   f"{c.max() * 1e6:>7.1f}  {np.median(P[:, 4]) * 1e6:>8.1f} {np.percentile(P[:, 4], 99) * 1e6:>8.1f} "
                   f"{np.median(P[:, 2]) * 1e6:>6.1f} {np.median(P[:, 6]) * 1e6:>6.1f}  "
                   f"{100.0 * h / max(nr, 1):>8.0f}% {100.0 * w / max(n, 1):>7.0f}%  load "
                   f"{min(float(v.split()[1]) for v in L):.1f}-{max(float(v.split()[1]) for v in L):.1f}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mpic.experiments.bench_drivers", description=__doc__)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--controller", default="both", choices=("ic", "mpic", "both"))
    ap.add_argument("--fri-sim", action="store_true", help="also the iiwa driver on mpic fri-sim")
    ap.add_argument("--rt", type=int, default=20 if hasattr(os, "geteuid") and os.geteuid() == 0 else 0,
                    help="SCHED_FIFO priority of the tuned rows (default 20 as root, else 0)")
    ap.add_argument("--cpu", type=int, default=None,
                    help="the CPU the tuned rows pin the driver to (default: the last one)")
    ap.add_argument("--busy-poll", type=float, default=300.0, metavar="US",
                    help="busy-poll spin of the tuned rows [us] (default 300; 0 = no busy-poll row)")
    ap.add_argument("--warm-up", type=float, default=50.0, metavar="US",
                    help="warm-up lead of the last tuned row [us] (default 50; 0 = no warm-up row)")
    ap.add_argument("--profile", action="store_true",
                    help="per-piece times of the slow ticks, page faults and preemptions (iiwa rows)")
    ap.add_argument("--before", metavar="PYTHON", default=None,
                    help="also the iiwa rows with another build of mpic: that virtual environment's python")
    ap.add_argument("--compare", nargs="?", const=DEFAULT_COMPARE, default=None, metavar="VARIANTS",
                    help="iiwa stand-in only: the variants (space-separated, each 'none', 'b2b' or "
                         "comma-joined spin=US, warm=US) alternated over --rounds, with FIFO --rt + mlock + "
                         f"--cpu (default: '{DEFAULT_COMPARE}')")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of --compare (default 3)")
    ap.add_argument("--standin", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--period-ms", type=int, default=2)
    ap.add_argument("--pingpong", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if not 0 <= a.busy_poll <= 5000:
        ap.error(f"--busy-poll={a.busy_poll:g}: expected 0 <= US <= 5000 (the driver's bound)")
    if not 0 <= a.warm_up < 5000:
        ap.error(f"--warm-up={a.warm_up:g}: expected 0 <= US < 5000 (the driver's bound)")
    if a.standin is not None:
        standin(a.standin, a.period_ms, a.seconds, a.rt, a.pingpong)
        return 0
    cpu = a.cpu if a.cpu is not None else max(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    rt = a.rt
    if a.compare is not None:
        specs = a.compare.split()
        try:
            for sp in specs:
                _variant(sp)
        except ValueError as e:
            ap.error(str(e))
        s0 = _steal()
        print(f"{a.rounds} rounds of {len(specs)} variants, {a.seconds:g} s each; {_load()} at start", flush=True)
        for c in (("ic", "mpic") if a.controller == "both" else (a.controller,)):
            res = compare(specs, c, a.seconds, a.rounds, rt, cpu, a.period_ms, say=lambda s: print(s, flush=True))
            for line in _compare_table(res, c, rt, cpu, a.period_ms):
                print(line, flush=True)
        s1 = _steal()
        if s0 and s1 and s1[1] > s0[1]:
            print(f"steal time during the run: {100.0 * (s1[0] - s0[0]) / (s1[1] - s0[1]):.2f} % (/proc/stat); "
                  f"{_load()} at the end")
        return 0
    # the settings, from none to all: each row adds one option
    configs = [("defaults", dict(rt=0, lock_memory=False))]
    if rt:
        configs += [(f"FIFO {rt}", dict(rt=rt, lock_memory=False)),
                    (f"FIFO {rt} + mlock", dict(rt=rt, lock_memory=True))]
    configs += [(f"{'FIFO %d + ' % rt if rt else ''}mlock + cpu {cpu}", dict(rt=rt, lock_memory=True, cpu=cpu))]
    if a.busy_poll > 0:
        configs += [(configs[-1][0] + f" + spin {a.busy_poll:g}us",
                     dict(rt=rt, lock_memory=True, cpu=cpu, busy_poll=a.busy_poll * 1e-6))]
    if a.warm_up > 0:
        configs += [(configs[-1][0] + f" + warm-up {a.warm_up:g}us",
                     dict(configs[-1][1], warm_up=a.warm_up * 1e-6))]
    s0 = _steal()
    print(f"compute per tick [us] (first 5 % dropped), {a.seconds:g} s each; {_load()} at start")
    print(f"{'driver / robot / controller / settings':<86} {'ticks':>6} {'median':>8} {'p99':>8} {'max':>8}")
    for c in (("ic", "mpic") if a.controller == "both" else (a.controller,)):
        for pingpong, what in ((False, f"{1000 / a.period_ms:g} Hz"), (True, "back-to-back")):
            for name, kw in configs if not pingpong else configs[:1] + configs[-1:]:
                kw = dict(kw)
                r = kw.pop("rt")
                if a.before:
                    try:
                        x = bench_iiwa_with(a.before, c, a.seconds, r, pingpong)
                        print(_row(f"iiwa stand-in {what}, {c}, {name}, before", x), flush=True)
                    except (RuntimeError, subprocess.SubprocessError, ValueError) as e:
                        print(f"iiwa, build before: skipped ({e})")
                x, st = bench_iiwa(c, a.seconds, r, pingpong=pingpong, period_ms=a.period_ms, profile=a.profile,
                                   **kw)
                print(_row(f"iiwa stand-in {what}, {c}, {name}", x) + f"  ({_load()})", flush=True)
                if a.profile and getattr(st, "profile", None) is not None:
                    for line in _profile_lines(st.profile):
                        print(line)
                    if kw.get("busy_poll"):
                        print(f"    datagrams caught spinning: {st.spin_hits} of {len(st.profile)}")
        if a.fri_sim:
            for name, kw in configs[:1] + configs[-1:]:
                kw = dict(kw)
                r = kw.pop("rt")
                x, st = bench_iiwa(c, a.seconds, r, fri_sim=True, **kw)
                print(_row(f"iiwa mpic fri-sim 500 Hz, {c}, {name}", x) + f"  ({_load()})", flush=True)
        no_spin = [cf for cf in configs if not cf[1].get("busy_poll") and not cf[1].get("warm_up")]
        for name, kw in no_spin[:1] + no_spin[-1:] if len(no_spin) > 1 else no_spin:
            kw = dict(kw)
            r = kw.pop("rt")
            kw.pop("busy_poll", None)
            kw.pop("warm_up", None)
            try:
                x, st = bench_franka(c, a.seconds, r, **kw)
                print(_row(f"franka stand-in (in process) 1 kHz, {c}, {name}", x) + f"  ({_load()})", flush=True)
            except ImportError as e:
                print(f"franka: skipped ({e})")
                break
    s1 = _steal()
    if s0 and s1 and s1[1] > s0[1]:
        print(f"steal time during the run: {100.0 * (s1[0] - s0[0]) / (s1[1] - s0[1]):.2f} % of all CPU time "
              f"(/proc/stat); {_load()} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
