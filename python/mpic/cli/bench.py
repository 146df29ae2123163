"""``mpic bench``: per-step cost of MPIC.update against qpOASES, DAQP, ProxQP, OSQP and PIQP
(:mod:`mpic.experiments.bench`)."""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

import numpy as np

from mpic.experiments import bench
from mpic.experiments.bench import (PEERS, SAFETY_FORCE_MAX, SAFETY_PEERS, _bench_exe, _fit_exponent, _stats,
                                    python_peers, write_polytope)

DESCRIPTION = (bench.__doc__.split('\n\n')[0])


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of tables")
    ap.add_argument("--scenario", choices=("box", "safety", "online"), default="box",
                    help="box: the paper's per-axis bounds (default); safety: speed polytope, force_max, "
                         "fast reference and a 40 N push; online: the cost of an impedance change "
                         "(set_impedance, request_impedance) against update() and a new MPIC")
    ap.add_argument("--budget", type=float, default=None,
                    help="max_solve_time of our solver in the C++ runs [us] (default: none)")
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
        exe = _bench_exe() + "_online"
        if not os.path.exists(exe):
            print(f"mpic bench: {exe} is not installed (build with MPIC_BUILD_BENCHMARKS)", file=sys.stderr)
            return 2
        return subprocess.run([exe, "--repeat", str(max(5, a.repeat if a.repeat > 3 else 200))]).returncode

    safety = a.scenario == "safety"
    if a.horizons is None:
        a.horizons = "5,20,50,100" if safety else "5,10,20,50,100"
    if a.peer_horizons is None:
        a.peer_horizons = "5,20" if safety else "5,20,50"
    if a.peers is None:
        a.peers = ",".join(SAFETY_PEERS if safety else PEERS)
    if a.budget is not None and not a.budget > 0:
        ap.error(f"--budget: must be > 0 [us], got {a.budget}")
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

    exe = _bench_exe()
    if not os.path.isfile(exe):
        print(f"mpic bench: the C++ benchmark {exe} is missing (reinstall the package)", file=sys.stderr)
        return 2
    cmd = [exe, "--horizons", ",".join(map(str, horizons)), "--dts", ",".join(map(str, dts)),
           "--steps", str(a.steps), "--repeat", str(a.repeat)]
    if a.budget is not None:
        cmd += ["--budget", repr(a.budget)]
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        if safety:
            poly = os.path.join(tmp, "polytope.txt")
            write_polytope(poly)
            cmd += ["--scenario", "safety", "--polytope", poly]
        run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    lines = [json.loads(l) for l in run.stdout.splitlines() if l.strip()]
    machine = lines[0]["machine"]
    machine.update(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                   cpus=os.cpu_count())
    cpp = lines[1:]
    fits = {}
    for key in sorted({(r["dt"], r["impedance"], r["backend"]) for r in cpp}):
        rows = sorted((r for r in cpp if (r["dt"], r["impedance"], r["backend"]) == key), key=lambda r: r["H"])
        fits["%g/%s/%s" % key] = _fit_exponent([r["H"] for r in rows], [r["median_us"] for r in rows])
    py = []
    for H in peer_h:
        res, overhead = python_peers(H, 0.002, a.peer_steps, peers, a.scenario)
        base = _stats(res["ours"]["times"])
        for name, r in res.items():
            if r.get("error") or not r["times"]:
                py.append({"H": H, "solver": name, "error": r.get("error") or "no timings"})
                continue
            st = _stats(r["times"])
            py.append({"H": H, "solver": name, "median_us": st[0], "p99_us": st[1], "max_us": st[2],
                       "median_ratio_to_ours": st[0] / base[0], "max_abs_u_vs_ours": r["maxdiff"]})
        py.append({"H": H, "solver": "binding_overhead", "median_us": overhead})
    doc = {"machine": machine, "scenario": a.scenario, "budget_us": a.budget, "cpp": cpp,
           "growth_exponent": fits, "python": py}
    if a.json:
        print(json.dumps(doc, indent=1))
        return 0
    print(f"machine: {machine['processor']}, {machine['cpus']} cpus, {machine['platform']}; pinned to cpu "
          f"{machine['cpu_affinity']}; noise (p99-median)/median of a fixed workload = {machine['noise_p99_over_median']:.2f}")
    if safety:
        print("\nscenario safety: du box +-0.1, ISO 10218 reduced-speed polytope (12 faces, 0.2 m/s), force_max "
              f"{SAFETY_FORCE_MAX:g} N, reference 0.94 m/s peak per axis, 40 N push at t = 1-1.5 s"
              + (f"; our max_solve_time = {a.budget:g} us" if a.budget else ""))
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


def main(argv=None) -> int:
    """``mpic bench ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["bench", *(argv or [])])
