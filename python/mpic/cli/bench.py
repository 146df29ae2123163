"""``mpic bench``: per-step cost of MPIC.update against qpOASES, DAQP, ProxQP, OSQP and PIQP
(:mod:`mpic.experiments.bench`)."""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from mpic.experiments import bench
from mpic.experiments.bench import PEERS, SAFETY_FORCE_MAX, SAFETY_PEERS

DESCRIPTION = (bench.__doc__.split('\n\n')[0])


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of tables")
    ap.add_argument("--scenario", choices=("box", "safety", "online"), default="box",
                    help="box: the paper's per-axis bounds (default); safety: speed polytope, force_max, "
                         "fast reference and a 40 N push; online: the cost of an impedance change "
                         "(set_impedance, request_impedance) against update() and a new MPIC")
    ap.add_argument("--budget", default=None,
                    help="max_solve_time of our solver in the C++ runs [us], comma separated (default: none); "
                         "with --scenario safety each value also runs the closed loop of the time-budget issue "
                         "(ours and qpOASES with that cputime limit: cut steps, peak speed, update times)")
    ap.add_argument("--horizons", default=None, help="C++ horizons (comma separated; default 5,10,20,50,100, "
                                                      "safety 5,20,50,100)")
    ap.add_argument("--dts", default="0.002,0.001", help="sampling periods [s] (comma separated)")
    ap.add_argument("--steps", type=int, default=2000, help="closed-loop steps (default 2000)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="replays of the C++ closed loop; statistics over the per-step fastest (default 3)")
    ap.add_argument("--peer-horizons", default=None, help="horizons for the Python peers (default 5,20,50; "
                                                           "safety 5,20)")
    ap.add_argument("--peer-steps", type=int, default=1000, help="closed-loop steps for the Python peers")
    ap.add_argument("--peers", default=None, help="Python peers (comma separated, or none; default "
                                                  f"{','.join(PEERS)}; safety {','.join(SAFETY_PEERS)})")
    ap.add_argument("--quick", action="store_true", help="a short run (H=5,20; 300 steps)")
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="the C++ runs under SCHED_FIFO at this priority (1..99) with mlockall and the stack "
                         "prefaulted, as a real-time loop runs (default 0: off)")
    ap.add_argument("--cpu", type=int, default=None, help="the CPU the C++ runs pin themselves to (default 1)")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:

    def ints(s, name):
        try:
            v = [int(x) for x in s.split(",") if x]
        except ValueError:
            ap.error(f"{name}: expected comma-separated integers, got {s!r}")
        for i, h in enumerate(v):
            if h < 1:
                ap.error(f"{name}[{i}]: must be >= 1, got {h}")
        return v

    if a.scenario == "online":  # the C++ driver prints its own table (H = 5, 20, 50)
        try:
            return bench.run_online(max(5, a.repeat if a.repeat > 3 else 200))
        except FileNotFoundError as e:
            print(f"mpic bench: {e}", file=sys.stderr)
            return 2

    safety = a.scenario == "safety"
    if a.horizons is None:
        a.horizons = "5,20,50,100" if safety else "5,10,20,50,100"
    if a.peer_horizons is None:
        a.peer_horizons = "5,20" if safety else "5,20,50"
    if a.peers is None:
        a.peers = ",".join(SAFETY_PEERS if safety else PEERS)
    budgets = None
    if a.budget is not None:
        try:
            budgets = [float(x) for x in str(a.budget).split(",") if x]
        except ValueError:
            ap.error(f"--budget: expected comma-separated numbers [us], got {a.budget!r}")
        for i, b in enumerate(budgets):
            if not b > 0:
                ap.error(f"--budget[{i}]: must be > 0 [us], got {b}")
        if not budgets:
            ap.error("--budget: expected at least one value [us]")
    horizons = ints(a.horizons, "--horizons")
    peer_h = ints(a.peer_horizons, "--peer-horizons")
    try:
        dts = [float(x) for x in a.dts.split(",") if x]
    except ValueError:
        ap.error(f"--dts: expected comma-separated numbers, got {a.dts!r}")
    for i, d in enumerate(dts):
        if not d > 0:
            ap.error(f"--dts[{i}]: must be > 0, got {d}")
    if a.steps < 10:
        ap.error(f"--steps: must be >= 10, got {a.steps}")
    if a.repeat < 1:
        ap.error(f"--repeat: must be >= 1, got {a.repeat}")
    if a.peer_steps < 10:
        ap.error(f"--peer-steps: must be >= 10, got {a.peer_steps}")
    if a.quick:
        horizons, peer_h, dts, a.steps, a.peer_steps = [5, 20], [5], [0.002], 300, 200
    peers = [p for p in a.peers.split(",") if p and p != "none"]
    for i, p in enumerate(peers):
        if p not in PEERS:
            ap.error(f"--peers[{i}]: unknown peer {p!r} (known: {', '.join(PEERS)}, or none)")

    try:
        if not 0 <= a.rt_priority <= 99:
            ap.error(f"--rt-priority: must be 0..99, got {a.rt_priority}")
        if a.cpu is not None and not 0 <= a.cpu < (os.cpu_count() or 1):
            ap.error(f"--cpu: must be 0..{(os.cpu_count() or 1) - 1}, got {a.cpu}")
        doc = bench.run_benchmark(a.scenario, horizons, dts, a.steps, a.repeat, budgets, peer_h,
                                  a.peer_steps, peers, rt_priority=a.rt_priority, cpu=a.cpu)
    except FileNotFoundError as e:
        print(f"mpic bench: {e}", file=sys.stderr)
        return 2
    machine, cpp, fits, py = doc["machine"], doc["cpp"], doc["growth_exponent"], doc["python"]
    if a.json:
        print(json.dumps(doc, indent=1))
        return 0
    print(f"machine: {machine['processor']}, {machine['cpus']} cpus, {machine['platform']}; pinned to cpu "
          f"{machine['cpu_affinity']}; noise (p99-median)/median of a fixed workload = {machine['noise_p99_over_median']:.2f}")
    if machine.get("rt_priority") or a.rt_priority:
        print(f"real time: SCHED_FIFO {machine.get('rt_priority') or 'refused'}, mlockall "
              f"{'on' if machine.get('mlock') else 'refused'}; load average after the run "
              + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    if safety:
        print("\nscenario safety: du box +-0.1, ISO 10218 reduced-speed polytope (12 faces, 0.2 m/s), force_max "
              f"{SAFETY_FORCE_MAX:g} N, reference 0.94 m/s peak per axis, 40 N push at t = 1-1.5 s"
              + (f"; our max_solve_time = {budgets[0]:g} us" if budgets else ""))
        print("C++ update() per step [us]; ratios and |du| against qpOASES in the same run; 'cut' = steps "
              "ended by the time budget, 'it' = most QP iterations of a step.")
    else:
        print("\nC++ update() per step [us], closed loop with a 5 N push; ratios and |du| against qpOASES in the same run.")
    print(f"Per step the fastest of {a.repeat} identical replays (machine interruptions removed); 'single pass':"
          " all samples, interruptions included.")
    print(f"{'dt':>6} {'impedance':>9} {'H':>4} {'backend':>22} {'median':>8} {'p99':>8} {'max':>8} "
          f"{'med/qpO':>8} {'p99/qpO':>8} | {'single pass: p99':>16} {'max':>8} {'p99/qpO':>8} | {'|du-qpO|':>9}"
          f" {'active':>6}" + (f" {'rows':>5} {'it':>5} {'cut':>5}" if safety else ""))
    for r in cpp:
        rat = lambda v: f"{v:8.3f}" if v >= 0 else f"{'-':>8}"  # noqa: E731
        d = f"{r['max_abs_du_vs_qpoases']:9.1e}" if r["max_abs_du_vs_qpoases"] >= 0 else f"{'-':>9}"
        sp = r.get("single_pass", r)
        us = lambda v, w=8: f"{v:{w}.2f}" if v < 10 else f"{v:{w}.1f}"  # noqa: E731  [us]
        print(f"{r['dt']:6g} {r['impedance']:>9} {r['H']:4d} {r['backend']:>22} {us(r['median_us'])} "
              f"{us(r['p99_us'])} {us(r['max_us'])} {rat(r['median_ratio_to_qpoases'])} "
              f"{rat(r['p99_ratio_to_qpoases'])} | {us(sp['p99_us'], 16)} {us(sp['max_us'])} "
              f"{rat(sp['p99_ratio_to_qpoases'])} | {d} {r['active_fraction']:6.2f}"
              + (f" {r['rows']:5d} {r['max_iterations']:5d} {r['time_limit_steps']:5d}" if safety else ""))
    if not all(r.get("repeatable", True) for r in cpp):
        print("warning: the replays of the closed loop were not identical", file=sys.stderr)
    print("\ngrowth of the median with H (fitted exponent of median ~ H^k):")
    for k, v in fits.items():
        print(f"  {k:40s} k = {v:.2f}" if np.isfinite(v) else f"  {k:40s} (needs two or more horizons)")
    if doc.get("budget_loop"):
        _print_budget_loops(doc["budget_loop"])
    print(f"\nPython-to-Python, dt = 2 ms, the same QPs [us] ({a.scenario} scenario); 'ours' is the whole "
          "MPIC.update call")
    print(f"{'H':>4} {'solver':>17} {'median':>9} {'p99':>9} {'max':>9} {'med/ours':>9} {'|u-ours|':>9}")
    for r in py:
        if "error" in r:
            print(f"{r['H']:4d} {r['solver']:>17}  error: {r['error']}")
        elif r["solver"] == "binding_overhead":
            print(f"{r['H']:4d} {r['solver']:>17} {r['median_us']:9.1f}   (Python call minus the C++ update time)")
        else:
            print(f"{r['H']:4d} {r['solver']:>17} {r['median_us']:9.1f} {r['p99_us']:9.1f} {r['max_us']:9.1f} "
                  f"{r['median_ratio_to_ours']:9.2f} {r['max_abs_u_vs_ours']:9.1e}")
    return 0


def _print_budget_loops(rows) -> None:
    """The closed loops of the time-budget issue, one row per controller and budget."""
    runs = rows[0]["runs"]
    print(f"\nclosed loop under a time budget: H = 20, dt = 2 ms, 0.3 m at 0.5 Hz per axis, 40 N push at "
          f"t = 1-1.3 s, {rows[0]['steps']} steps, {runs} runs (each controller drives its own loop; "
          "ranges over the runs)")
    print("'cut' = steps the budget ended (shift = the last solution shifted, safe = the first-stage safety QP, "
          "relax = its first-stage rows could not all hold, fb = clamped IC; first run). Wall time of update() "
          "[us]: median, p99, max, and '>B+20' = updates past the budget + 20 us (the machine's interruptions "
          "included), 'stall' = of those, the ones whose CPU time is within the budget + 20 us (the machine's "
          "interruption, not the code's cost); CPU time of the thread in update() [us] (interruptions excluded): p99, p99.9, max, and "
          "'cpu over' = its max minus the budget. 'cut' budget = every solve cut at once: the cost of the cut "
          "path alone, beside the full solve (budget none). 'least' = step by step the least CPU time over the "
          "runs, p99.9 and max: on the 'cut' rows, whose steps are the same computation in every run, the "
          "code's own cost without the machine's interruptions (elsewhere the runs' paths differ).")
    print(f"{'impedance':>9} {'backend':>8} {'budget':>6} {'cut':>10} {'shift':>5} {'safe':>5} {'relax':>5} "
          f"{'fb':>3} {'peak [m/s]':>12} | {'median':>6} {'p99':>6} {'max':>7} {'>B+20':>5} {'stall':>5} | {'cpu p99':>7} "
          f"{'p99.9':>6} {'max':>6} {'cpu over':>8} | {'least p99.9':>11} {'max':>6}")
    for r in rows:
        cut_path = r["backend"].endswith("_cut_path")
        budget = "cut" if cut_path else (f"{r['budget_us']:g}" if r["budget_us"] > 0 else "none")
        backend = r["backend"].replace("_cut_path", "").replace("dual_active_set", "ours")
        cut = f"{r['cut_min']}" if r["cut_min"] == r["cut_max"] else f"{r['cut_min']}-{r['cut_max']}"
        peak = (f"{r['peak_min']:.3f}" if abs(r["peak_max"] - r["peak_min"]) < 5e-4
                else f"{r['peak_min']:.3f}-{r['peak_max']:.3f}")
        timed = r["budget_us"] > 0 and not cut_path
        over = f"{r['cpu_max_us'] - r['budget_us']:+8.1f}" if timed else f"{'-':>8}"
        n_over = f"{r['over_budget_20us']:5d}" if timed else f"{'-':>5}"
        stall = r.get("over_budget_20us_cpu_within")
        n_over += f" {stall:5d}" if timed and stall is not None else f" {'-':>5}"
        print(f"{r['impedance']:>9} {backend:>8} {budget:>6} {cut:>10} {r['shifted']:5d} {r['safe_cut']:5d} "
              f"{r['cut_relaxed']:5d} {r['fallback']:3d} {peak:>12} | {r['median_us']:6.1f} {r['p99_us']:6.1f} "
              f"{r['max_us']:7.0f} {n_over} | {r['cpu_p99_us']:7.1f} {r['cpu_p999_us']:6.1f} {r['cpu_max_us']:6.1f} "
              f"{over} | {r.get('least_p999_us', float('nan')):11.1f} {r.get('least_max_us', float('nan')):6.1f}")


def main(argv=None) -> int:
    """``mpic bench ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["bench", *(argv or [])])
