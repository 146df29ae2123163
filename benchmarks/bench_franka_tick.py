"""The Franka driver's compute per tick (readOnce -> writeOnce: the state's lists, the reference
row, the C++ arm step, the command) on the stand-in robot of the tests, without a simulator
process competing for the cores:

    python benchmarks/bench_franka_tick.py [--duration 3] [--repeat 2] [--controller mpic|ic]
    python benchmarks/bench_franka_tick.py --empty-tick-host 127.0.0.1   # against franky-sim

Prints median / p99 / max per run. On franky-sim the driver's figure is the log's
``compute_time`` column of ``mpic run --robot franka --host 127.0.0.1 --realtime ignore``;
``--empty-tick-host`` measures, against that server, a tick that does no control at all (read
the state's lists, build a zero ``Torques``): the floor the machine sets under the driver's tick.
"""
import argparse
import os
import sys

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--controller", default="mpic", choices=("mpic", "ic"))
    ap.add_argument("--empty-tick-host", default=None, help="a Franka server (franky-sim): time empty ticks")
    args = ap.parse_args(argv)
    import pylibfranka as pf

    if args.empty_tick_host:
        return empty_ticks(pf, args.empty_tick_host, int(round(args.duration * 1000)), args.repeat)

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))
    from test_franka import _FakeRobot          # the tests' stand-in for pylibfranka.Robot

    from mpic.drivers.franka import CircleReference, FrankaDriver

    drv = FrankaDriver(robot=_FakeRobot(pf, fail_at=10 ** 12), controller=args.controller,
                       reference=lambda p0: CircleReference(p0, 0.03, 4.0), log=lambda s: None)
    print(f"{'run':<5}{'ticks':>7}{'median [us]':>13}{'p99 [us]':>10}{'max [us]':>10}")
    for r in range(args.repeat):
        _, st = drv.run(args.duration)
        c = np.array(st.compute) * 1e6
        print(f"{r + 1:<5}{len(c):>7}{np.median(c):>13.1f}{np.percentile(c, 99):>10.1f}{c.max():>10.1f}")


def empty_ticks(pf, host, ticks, repeat):
    import time
    robot = pf.Robot(host, pf.RealtimeConfig.kIgnore)
    pc = time.perf_counter
    print(f"{'run':<5}{'ticks':>7}{'median [us]':>13}{'p99 [us]':>10}{'max [us]':>10}   (empty ticks)")
    for r in range(repeat):
        active = robot.start_torque_control()
        c = np.zeros(ticks)
        for k in range(ticks):
            state, _ = active.readOnce()
            t0 = pc()
            q, dq, tau_last = state.q, state.dq, state.tau_J_d     # what the driver reads
            cmd = pf.Torques([0.0] * 7)
            cmd.motion_finished = k == ticks - 1
            c[k] = pc() - t0
            active.writeOnce(cmd)
        c *= 1e6
        print(f"{r + 1:<5}{ticks:>7}{np.median(c):>13.1f}{np.percentile(c, 99):>10.1f}{c.max():>10.1f}")


if __name__ == "__main__":
    main()
