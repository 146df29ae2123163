"""The arm step with and without the joint-limit rows (docs/theory.md 9), side by side in one run.

    python benchmarks/bench_joint_limits.py [--repeat 3] [--no-closed-loop] [--before PYTHON]

Each case runs the simulated iiwa 14 (MuJoCo plant, the C++ arm step) with the joint-limit
rows and the observer off ("before": the arm step as it was), the rows alone, both, and both with
the collision and model-mismatch detection (the defaults, "+detect"), and prints the median, p99 and worst case of
``ArmOutput.step_time`` (the wall time of ``ArmController::step`` measured inside C++, so the
Python loop around it does not count), alternating the variants ``--repeat`` times. Cases: examples/circle.yaml (the rows never act: their cost when idle), and the
out-of-reach waypoint 0.5 m out in x and 0.45 m down (the rows and the singular zone act for
most of the run), and the same waypoint under IC with its task speed filter (TV1)-(TV2) on
top (variants: before / rows+obs / all+tv). The MPIC cases also run the defaults without the
QP rows (JR1)-(JR4) ("-qprows"), to show those rows' own cost.

Two tables. "closed loop": each variant its own simulated run, so each follows its own
trajectory (without the rows the out-of-reach arm goes elsewhere, and what its step costs
there differs too). "same inputs": the default variant's closed-loop run is recorded once
(t, q, q', the wrenches and the reference rows of every tick) and replayed, open loop, through
one fresh arm controller per variant, the variants alternated every 250 ticks: every variant,
"before" included, steps through the states where the rows, the singular zone and the observer
act. Its last lines give the default's median minus before's, the median over the repeats and
their spread (min .. max), the figure the issue bounds (at most +3 us).

``--before PYTHON`` also replays the same recorded inputs through the arm step of another
installed build (an interpreter whose ``mpic`` is an older build), in the same run, interleaved
with this build's replay, for the variants whose settings that build knows.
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


def record(task, settings: dict) -> list:
    """The arm step's inputs of one closed-loop run (t, q, dq, f, f_ff, P, V, A per tick)."""
    from mpic.references import ReferenceTable
    sim = task.make_simulation(arm_settings=dict(settings))
    table = ReferenceTable(sim.reference, sim.dt, sim.horizon if sim.mpc else 1)
    raw = bool(sim.robot.payload_removed)
    ticks = []

    def cb(s, k):
        m = s.last
        P, V, A = (np.array(X) for X in table.at(k))
        ticks.append((m.stamp if s.controller_time else None, np.array(m.q), np.array(m.dq), np.array(m.f),
                      np.array(m.f_ff) if raw else None, P, V, A))

    sim.callback = cb
    sim.run()
    return ticks


def replay(task, variants: dict, ticks: list, chunk: int = 250) -> dict:
    """The same inputs through one fresh arm controller per variant (open loop), the variants
    alternated every ``chunk`` ticks: ``ArmOutput.step_time`` [s] per variant."""
    arms = {v: task.make_simulation(arm_settings=dict(st)).arm_controller for v, st in variants.items()}
    times = {v: np.zeros(len(ticks)) for v in variants}
    for k0 in range(0, len(ticks), chunk):
        for v, arm in arms.items():
            tv = times[v]
            for k in range(k0, min(k0 + chunk, len(ticks))):
                t, q, dq, f, fff, P, V, A = ticks[k]
                tv[k] = arm.step(t, q, dq, f, P, V, A, fff).step_time
    return times


def _child_replay(path: str) -> int:
    """--replay-child: the replay of pickled (case, variants, ticks) with this interpreter's mpic."""
    import pickle
    with open(path, "rb") as f:
        jobs = pickle.load(f)
    out = {}
    for name, (variants, ticks) in jobs.items():
        task = _cases()[name]
        ok = {}
        for v, st in variants.items():
            try:
                task.make_simulation(arm_settings=dict(st))
                ok[v] = st
            except Exception:          # a setting this build does not have
                pass
        out[name] = {v: t for v, t in replay(task, ok, ticks).items()} if ok else {}
    with open(path, "wb") as f:
        pickle.dump(out, f)
    return 0


def _cases() -> dict:
    return {
        "circle.yaml (rows idle)": C.load_task(ROOT / "examples" / "circle.yaml"),
        "x+0.5 z-0.45 (rows acting)": edge_cases.task(edge_cases.CASES["x+0.5 z-0.45"], "mpic", True),
        "x+0.5 z-0.45 IC (+filter)": edge_cases.task(edge_cases.CASES["x+0.5 z-0.45"], "ic", True),
        "iiwa14_table.yaml (contacts)": C.load_task(ROOT / "examples" / "iiwa14_table.yaml"),
    }


def _other_build(python: str, jobs: dict) -> dict:
    import os
    import pickle
    import subprocess
    import tempfile
    fd, path = tempfile.mkstemp(suffix=".pkl")
    os.close(fd)
    try:
        with open(path, "wb") as f:
            pickle.dump(jobs, f)
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        subprocess.run([python, str(Path(__file__).resolve()), "--replay-child", path], check=True, env=env)
        with open(path, "rb") as f:
            return pickle.load(f)
    finally:
        os.unlink(path)


def _flags():
    import mpic
    F = mpic.ArmFlag
    return F.JOINT_LIMIT | F.JOINT_VELOCITY_LIMIT | F.SINGULAR | F.TASK_VELOCITY_LIMIT


def _row(name, v, t_us, extra=""):
    print(f"{name:28s} {v:12s} {len(t_us):6d} {extra:>6s} {np.median(t_us):8.2f} "
          f"{np.percentile(t_us, 99):8.2f} {t_us.max():8.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-closed-loop", action="store_true", help="only the same-input replay")
    ap.add_argument("--before", metavar="PYTHON", help="also replay through the mpic of this interpreter")
    ap.add_argument("--replay-child", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.replay_child:
        return _child_replay(a.replay_child)
    cases = _cases()
    new_of = {"+detect": "before", "all+tv": "before"}   # the default variant of each table
    summary = []
    if not a.no_closed_loop:
        print("closed loop: each variant its own simulated run (its own trajectory)")
        print(f"{'case':28s} {'variant':12s} {'steps':>6s} {'acting':>6s} {'median':>8s} {'p99':>8s} {'max':>8s}  [us]")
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
                _row(name, v, t, str(acted[v]))
            if "+detect" in med:
                print(f"{name:28s} median rows+obs - before: {med['rows+obs'] - med['before']:+.2f} us "
                      f"(rows {med['rows'] - med['before']:+.2f} us); +detect - before: "
                      f"{med['+detect'] - med['before']:+.2f} us, +detect - rows+obs: "
                      f"{med['+detect'] - med['rows+obs']:+.2f} us; the QP rows JR1-JR4 "
                      f"{med['+detect'] - med['-qprows']:+.2f} us")
            else:
                print(f"{name:28s} median all+tv - before: {med['all+tv'] - med['before']:+.2f} us "
                      f"(rows+obs {med['rows+obs'] - med['before']:+.2f} us)")
    # the same inputs: the default variant's closed-loop run recorded once, then replayed through
    # every variant (the states where the rows and the observer act, for "before" too)
    print()
    print("same inputs: the default's closed-loop states replayed through every variant, alternated")
    print(f"{'case':28s} {'variant':12s} {'steps':>6s} {'':>6s} {'median':>8s} {'p99':>8s} {'max':>8s}  [us]")
    for name, task in cases.items():
        variants = IC_VARIANTS if task.controller.type == "ic" else VARIANTS
        new = "all+tv" if "all+tv" in variants else "+detect"
        ticks = record(task, variants[new])
        res = {v: [] for v in variants}
        other = {}
        for _ in range(a.repeat):
            for v, t in replay(task, variants, ticks).items():
                res[v].append(t * 1e6)
            if a.before:                        # the other build, between this build's repeats
                for v, t in _other_build(a.before, {name: (variants, ticks)})[name].items():
                    other.setdefault(v, []).append(t * 1e6)
        for v in variants:
            _row(name, v, np.concatenate(res[v]))
        for v, ts in other.items():
            _row(name, "old:" + v, np.concatenate(ts))
        if "before" in other:
            ob = np.median(np.concatenate(other["before"]))
            line = f"{name:28s} median {new} - old:before: {np.median(np.concatenate(res[new])) - ob:+.2f} us"
            if new in other:
                line += f"; old:{new} - old:before: {np.median(np.concatenate(other[new])) - ob:+.2f} us"
            print(line)
        d = [np.median(n) - np.median(b) for n, b in zip(res[new], res[new_of[new]])]
        dp = [np.percentile(n, 99) - np.percentile(b, 99) for n, b in zip(res[new], res[new_of[new]])]
        print(f"{name:28s} median {new} - before: {np.median(d):+.2f} us (per repeat {min(d):+.2f} .. "
              f"{max(d):+.2f}); p99 {np.median(dp):+.2f} us ({min(dp):+.2f} .. {max(dp):+.2f})")
        summary.append((name, new, np.median(d), min(d), max(d)))
    print()
    for name, new, d, lo, hi in summary:
        print(f"{name:28s} same inputs, {new} - before, median: {d:+.2f} us (spread {lo:+.2f} .. {hi:+.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
