"""Per-tick cost of the control loop with the live stream off and on, side by side:
``python -m mpic.viz.bench_live [--duration 4] [--repeats 2]``.

The same simulation (the iiwa 14 table task under MPIC, not paced to real time, so that the
ticks run back to back) is run with a no-op callback (stream off: the same tick path) and with
a :class:`mpic.viz.live.LiveStream` to which a Foxglove-protocol client in another process
subscribes to every topic (stream on).  The tick time is the wall time from the end of one call
of the loop's callback to the start of the next: sensing, the controller, physics and the log
row.  ``--paced``: both runs paced to real time, as ``--live`` runs (the sleep is not counted).
Printed: median, p99 and worst case [us] of each, and what the client received.

``--robot iiwa`` / ``--robot franka`` (``mpic run --live``): the driver benchmark's runs
(:mod:`mpic.experiments.bench_drivers`: the iiwa driver against its stand-in FRI robot over
loopback UDP, paced every 2 ms; the Franka driver on its in-process stand-in robot, back to back)
with the stream off and with a :class:`mpic.viz.run_live.RunStream` and a subscribed client,
interleaved; the tick time is the driver's own compute per tick (receive -> step -> send)."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import textwrap
import time

import numpy as np

_CLIENT = textwrap.dedent("""
    import json, sys, time
    from websockets.sync.client import connect
    n = 0
    with connect(sys.argv[1], subprotocols=["foxglove.sdk.v1"], open_timeout=20) as ws:
        chans = {}
        t_end = time.time() + 20
        while time.time() < t_end:
            m = ws.recv(timeout=20)
            if isinstance(m, str) and json.loads(m).get("op") == "advertise":
                chans.update({c["topic"]: c["id"] for c in json.loads(m)["channels"]})
                if "/tf" in chans and "/wrench/measured" in chans:
                    break
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": c} for i, c in enumerate(chans.values())]}))
        print("subscribed", flush=True)
        while True:
            try:
                m = ws.recv(timeout=float(sys.argv[2]))
            except Exception:
                break
            n += isinstance(m, bytes)
    print(n, flush=True)
""")


def _sim(duration):
    from mpic.references import default_task_reference
    from mpic.sim.simulation import Simulation
    return Simulation("mpic", lambda s: default_task_reference(s.p0, 0.02), duration=duration, seed=0)


def _ticks(sim, stream=None, paced=False):
    """Per-tick compute time [us]: from the end of one callback to the start of the next (the
    sensing, controller, physics and log row of a tick; a paced run's sleep is not in it)."""
    n = int(round(sim.duration / sim.dt))
    entry, leave = np.zeros(n), np.zeros(n)
    pc = time.perf_counter
    w0 = [0.0]

    def mark(s, k):
        entry[k] = pc()
        if k == 0:
            w0[0] = entry[0] - s.dt
        if stream is not None:                # what LiveStream.tick does on the loop's side
            stream._log = s.log
            stream._done = k + 1
        if paced:
            ahead = (k + 1) * s.dt - (pc() - w0[0])
            if ahead > 2e-3:
                time.sleep(ahead)
        leave[k] = pc()
    sim.callback = mark
    sim.run()
    return (entry[1:] - leave[:-1]) * 1e6


def _streamed(robot, duration, received, passes):
    """``run(driver, duration)`` of the driver benchmark with a RunStream and a client process
    subscribed to every topic, both started before the stand-in robot sends."""
    from mpic.viz.run_live import RunStream
    st = RunStream(None, duration, port=0, quiet=True, robot=robot).start()
    cl = subprocess.Popen([sys.executable, "-c", _CLIENT, f"ws://127.0.0.1:{st.port}", "2"],
                          stdout=subprocess.PIPE, text=True)

    def run(drv, duration):
        st.driver = drv
        try:
            return drv.run(duration)
        finally:
            st.close()
            received.append(int((cl.communicate(timeout=60)[0].split() or ["0"])[-1]))
            passes.append(st.stats())
    return run


def _robot(a) -> int:
    from mpic.experiments import bench_drivers as bd
    skip = a.seconds * 0.05          # the first 5 %: warm-up, as bench_drivers
    res = {"off": [], "on": []}
    received, passes = [], []
    for _ in range(a.repeats):
        for k in ("off", "on"):
            run = None if k == "off" else _streamed(a.robot, a.seconds + 10.0, received, passes)
            try:
                if a.robot == "iiwa":
                    x, st = bd.bench_iiwa(a.controller, a.seconds, a.rt, run=run)
                else:
                    x, st = bd.bench_franka(a.controller, a.seconds, a.rt, run=run)
            except ImportError as e:
                print(f"--robot {a.robot}: skipped ({e})")
                return 0
            res[k].append(x[int(len(x) * skip / a.seconds):] * 1e6)
    for line in passes:
        print(line)
    what = ("iiwa FRI 2.7, stand-in robot over loopback UDP, 500 Hz" if a.robot == "iiwa"
            else "franka, in-process stand-in robot, back to back")
    print(f"driver compute per tick [us] (receive -> step -> send; first 5 % dropped), "
          f"{a.repeats} x {a.seconds:g} s, {what}, {a.controller}, SCHED_FIFO {a.rt or 'off'}:")
    print(f"  {'stream':8s} {'ticks':>6s} {'median':>8s} {'p99':>8s} {'worst':>8s}")
    for k in ("off", "on"):
        x = np.concatenate(res[k])
        print(f"  {k:8s} {len(x):6d} {np.median(x):8.1f} {np.percentile(x, 99):8.1f} {x.max():8.1f}")
    print(f"client messages received per streamed run: {received}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mpic.viz.bench_live", description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=4.0, help="simulated time per run [s]")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each, interleaved")
    ap.add_argument("--paced", action="store_true", help="pace both runs to real time (as --live)")
    ap.add_argument("--robot", choices=("iiwa", "franka"), default=None,
                    help="a driver of mpic run (its benchmark stand-in robot) instead of the simulation")
    ap.add_argument("--seconds", type=float, default=4.0, help="with --robot: commanded time per run [s]")
    ap.add_argument("--controller", choices=("ic", "mpic"), default="mpic", help="with --robot")
    ap.add_argument("--rt", type=int, default=20 if hasattr(os, "geteuid") and os.geteuid() == 0 else 0,
                    help="with --robot: SCHED_FIFO priority of the driver (default 20 as root, else 0)")
    a = ap.parse_args(argv)
    if a.robot is not None:
        return _robot(a)
    from mpic.viz.live import LiveStream
    res = {"off": [], "on": []}
    received = []
    for _ in range(a.repeats):
        res["off"].append(_ticks(_sim(a.duration), paced=a.paced))
        sim = _sim(a.duration)
        st = LiveStream(sim, port=0, realtime=False, quiet=True)
        st.start()
        cl = subprocess.Popen([sys.executable, "-c", _CLIENT, f"ws://127.0.0.1:{st.port}", "2"],
                              stdout=subprocess.PIPE, text=True)
        assert cl.stdout.readline().strip() == "subscribed"
        time.sleep(0.3)
        res["on"].append(_ticks(sim, st, paced=a.paced))
        st.close()
        received.append(int(cl.communicate(timeout=60)[0].strip() or 0))
        print(st.stats())
    print(f"per-tick compute time [us], {a.repeats} x {a.duration:g} s simulated "
          f"({int(round(a.duration / 0.002))} ticks at 500 Hz), MPIC H=5, "
          f"{'paced to real time' if a.paced else 'not paced (ticks back to back)'}:")
    print(f"  {'stream':8s} {'median':>8s} {'p99':>8s} {'worst':>8s}")
    for k in ("off", "on"):
        x = np.concatenate(res[k])
        print(f"  {k:8s} {np.median(x):8.1f} {np.percentile(x, 99):8.1f} {x.max():8.1f}")
    print(f"client messages received per run: {received}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
