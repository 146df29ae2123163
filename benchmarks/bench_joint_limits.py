"""The arm step with and without the joint-limit rows (docs/theory.md 9), side by side in one run.

    python benchmarks/bench_joint_limits.py [--repeat 3]

Each case runs the simulated iiwa 14 (MuJoCo plant, the C++ arm step) twice, with
``arm_controller.joint_limits`` on and off, and prints the median, p99 and worst case of
``ArmOutput.step_time`` (the wall time of ``ArmController::step`` measured inside C++, so the
Python loop around it does not count), alternating the two builds of the controller ``--repeat``
times. Cases: examples/circle.yaml (the rows never act: their cost when idle), and the
out-of-reach waypoint 0.5 m out in x and 0.45 m down (the rows and the singular zone act for
most of the run).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "python"))

import mpic.tasks as C  # noqa: E402
import edge_cases  # noqa: E402


def step_times(task, rows: bool) -> tuple[np.ndarray, int]:
    sim = task.make_simulation(arm_settings={"joint_limits": rows})
    times, acted = [], [0]
    mask = int(_flags())

    def cb(s, k):
        out = s._loop[1].output
        times.append(out.step_time)
        acted[0] += bool(out.flags & mask)

    sim.callback = cb
    sim.run()
    return np.array(times), acted[0]


def _flags():
    import mpic
    F = mpic.ArmFlag
    return F.JOINT_LIMIT | F.JOINT_VELOCITY_LIMIT | F.SINGULAR


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    cases = {
        "circle.yaml (rows idle)": C.load_task(ROOT / "examples" / "circle.yaml"),
        "x+0.5 z-0.45 (rows acting)": edge_cases.task(edge_cases.CASES["x+0.5 z-0.45"], "mpic", True),
    }
    print(f"{'case':28s} {'rows':4s} {'steps':>6s} {'acting':>6s} {'median':>8s} {'p99':>8s} {'max':>8s}  [us]")
    for name, task in cases.items():
        res = {True: [], False: []}
        acted = {True: 0, False: 0}
        for _ in range(a.repeat):
            for rows in (False, True):
                t, n = step_times(task, rows)
                res[rows].append(t)
                acted[rows] += n
        for rows in (False, True):
            t = np.concatenate(res[rows]) * 1e6
            print(f"{name:28s} {'on' if rows else 'off':4s} {len(t):6d} {acted[rows]:6d} {np.median(t):8.2f} "
                  f"{np.percentile(t, 99):8.2f} {t.max():8.1f}")
        d = np.median(np.concatenate(res[True])) - np.median(np.concatenate(res[False]))
        print(f"{name:28s} median on - off: {d * 1e6:+.2f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
