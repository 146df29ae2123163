"""Where the time goes in the closed loop (per control step), and the real-time factor.

    python benchmarks/bench_sim.py [--controller mpic|ic] [--duration 10] [--horizon 5]

Prints the wall time of the whole run (best of --repeat) as ``mpic simulate`` runs it: blocks of
C++ ticks (mpic._core.sim.SimLoop.run). Then, from a profiled run that calls the tick's phases one
by one from Python (the hook path), median / p99 per control step of: physics (the explicit
friction and mj_step x nsub), sensing (encoders, filtered derivative, F/T reading and checks,
the wrench at the ee), step (reference rows + the C++ ``ArmController`` step: dynamics, IC /
MPIC, eqs. 1-4, output stage), post-step (flags and the acceleration estimate for the log),
logging.
"""
import argparse
import time

import numpy as np

from mpic.sim import Simulation
from mpic.references import default_task_reference


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="mpic")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--horizon", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    best = None
    for _ in range(args.repeat):
        sim = Simulation(args.controller, lambda s: default_task_reference(s.p0),
                         duration=args.duration, horizon=args.horizon)
        w0 = time.perf_counter()
        sim.run()
        wall = time.perf_counter() - w0
        if best is None or wall < best[0]:
            best = (wall, sim)
    wall, _ = best
    # a separate profiled run for the breakdown (timers add a little overhead)
    sim = Simulation(args.controller, lambda s: default_task_reference(s.p0),
                     duration=args.duration, horizon=args.horizon, profile=True)
    sim.run()
    T = sim.times
    print(f"controller={args.controller} H={args.horizon} steps={len(T.physics)} "
          f"(control {1 / sim.dt:.0f} Hz, {sim.nsub} physics steps of {sim.timestep * 1e3:g} ms)")
    print(f"{'stage':<22}{'median [us]':>12}{'p99 [us]':>12}{'mean [us]':>12}")
    total = 0
    for name in ("physics", "sensing", "controller", "torque", "logging"):
        a = getattr(T, name) * 1e6
        total += a.mean()
        label = {"controller": "step (C++ arm ctrl)", "torque": "post-step"}.get(name, name)
        print(f"{label:<22}{np.median(a):12.1f}{np.percentile(a, 99):12.1f}{a.mean():12.1f}")
    print(f"{'sum of stages':<22}{'':12}{'':12}{total:12.1f}")
    print(f"wall time for {args.duration:g} s simulated: {wall:.3f} s (best of {args.repeat}) "
          f"-> {args.duration / wall:.1f}x real time")


if __name__ == "__main__":
    main()
