"""The arm step with and without the joint-limit rows (docs/theory.md 9), side by side in one run.

    python benchmarks/bench_joint_limits.py [--repeat 3]

Each case runs the simulated iiwa 14 (MuJoCo plant, the C++ arm step) with the joint-limit
rows and the observer off ("before": the arm step as it was), the rows alone, both, and both with
the collision and model-mismatch detection (the defaults, "+detect"), and prints the median, p99 and worst case of
``ArmOutput.step_time`` (the wall time of ``ArmController::step`` measured inside C++, so the
Python loop around it does not count), alternating the variants ``--repeat`` times. Cases: examples/circle.yaml (the rows never act: their cost when idle), and the
out-of-reach waypoint 0.5 m out in x and 0.45 m down (the rows and the singular zone act for
most of the run), and the same waypoint under IC with its task speed filter (TV1)-(TV2) on
top (variants: before / rows+obs / all+tv). The MPIC cases also run the defaults without the
QP rows (JR1)-(JR4) ("-qprows"), to show those rows' own cost.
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


VARIANTS = {  # name -> arm_controller settings
    "before": {"joint_limits": False, "observer_gain": 0.0},   # the arm step without this work
    "rows": {"joint_limits": True, "observer_gain": 0.0},
    "rows+obs": {"joint_limits": True, "collision_detection": False, "mismatch_detection": False},
    "+detect": {"joint_limits": True},                          # the defaults: + collision / mismatch detection
    "-qprows": {"joint_limit_rows": False},  # the defaults without the MPIC's QP rows (JR1)-(JR4)
}
#: the IC case: its task speed filter (TV1)-(TV2) on top (docs/theory.md 9)
IC_VARIANTS = {
    "before": {"joint_limits": False, "observer_gain": 0.0, "task_velocity_filter": False},
    "rows+obs": {"task_velocity_filter": False, "collision_detection": False, "mismatch_detection": False},
    "all+tv": {"task_velocity_filter": True},                 # + detection (the default) + the filter
}


def step_times(task, settings: dict) -> tuple[np.ndarray, int]:
    sim = task.make_simulation(arm_settings=dict(settings))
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
    return F.JOINT_LIMIT | F.JOINT_VELOCITY_LIMIT | F.SINGULAR | F.TASK_VELOCITY_LIMIT


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    cases = {
        "circle.yaml (rows idle)": C.load_task(ROOT / "examples" / "circle.yaml"),
        "x+0.5 z-0.45 (rows acting)": edge_cases.task(edge_cases.CASES["x+0.5 z-0.45"], "mpic", True),
        "x+0.5 z-0.45 IC (+filter)": edge_cases.task(edge_cases.CASES["x+0.5 z-0.45"], "ic", True),
        "iiwa14_table.yaml (contacts)": C.load_task(ROOT / "examples" / "iiwa14_table.yaml"),
    }
    print(f"{'case':28s} {'variant':8s} {'steps':>6s} {'acting':>6s} {'median':>8s} {'p99':>8s} {'max':>8s}  [us]")
    for name, task in cases.items():
        variants = IC_VARIANTS if task.controller.type == "ic" else VARIANTS
        res = {v: [] for v in variants}
        acted = {v: 0 for v in variants}
        for _ in range(a.repeat):
            for v, st in variants.items():      # alternated, so that drifts of the machine hit all
                t, n = step_times(task, st)
                res[v].append(t)
                acted[v] += n
        med = {}
        for v in variants:
            t = np.concatenate(res[v]) * 1e6
            med[v] = np.median(t)
            print(f"{name:28s} {v:8s} {len(t):6d} {acted[v]:6d} {med[v]:8.2f} "
                  f"{np.percentile(t, 99):8.2f} {t.max():8.1f}")
        if "+detect" in med:
            print(f"{name:28s} median rows+obs - before: {med['rows+obs'] - med['before']:+.2f} us "
                  f"(rows {med['rows'] - med['before']:+.2f} us); +detect - before: "
                  f"{med['+detect'] - med['before']:+.2f} us, +detect - rows+obs: "
                  f"{med['+detect'] - med['rows+obs']:+.2f} us; the QP rows JR1-JR4 "
                  f"{med['+detect'] - med['-qprows']:+.2f} us")
        else:
            print(f"{name:28s} median all+tv - before: {med['all+tv'] - med['before']:+.2f} us "
                  f"(rows+obs {med['rows+obs'] - med['before']:+.2f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
