"""Runs per minute of ``mpic sweep`` on the example sweep (examples/sweep_horizon.yaml): 1 and 2
local workers, a local Ray and a local Dask cluster of 2 workers, and the per-run overhead
(executor + bookkeeping) = wall time of the sweep x workers / runs - the mean in-worker run
time, as a share of the run time; "per run" leaves out the executor's start and stop (a
cluster's start-up and shut-down, paid once per sweep), "with start" includes them.

    python benchmarks/bench_sweep.py [--runs 8] [--repeat 3] [--duration S]

This machine's speed drifts by tens of percent over minutes (a shared host), so the 1- and
2-worker local sweeps run alternately --repeat times, and the speed-up is the ratio of their
median rates, with the range of the per-pair ratios beside it.

Ray and Dask run in a private network namespace with only a loopback interface when this is
root and `unshare` exists (as the tests do); otherwise they are skipped.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "examples" / "sweep_horizon.yaml"


def one(executor: str, workers: int, runs: int, duration, out: str) -> dict:
    import mpic.experiments.sweep as sweep
    seeds = list(range(runs))
    grid = {"duration": [duration]} if duration else None
    t0 = time.perf_counter()
    df = sweep.run(str(TASK), grid=grid, seeds=seeds, executor=executor, workers=workers, out=out,
                   progress=False, report=False)
    wall = time.perf_counter() - t0
    per_run = float(df["wall_s"].mean())
    start = float(df.attrs.get("executor_start_s", 0.0)) + float(df.attrs.get("executor_stop_s", 0.0))
    overhead = (wall - start) * workers / len(df) - per_run
    with_start = wall * workers / len(df) - per_run
    return {"executor": executor, "workers": workers, "runs": len(df), "failed": int((df["error"] != "").sum()),
            "wall_s": wall, "start_stop_s": start, "runs_per_min": 60.0 * len(df) / wall, "run_s": per_run,
            "overhead_s": overhead, "overhead_pct": 100.0 * overhead / per_run,
            "overhead_start_pct": 100.0 * with_start / per_run}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8, help="runs per configuration (seeds)")
    ap.add_argument("--repeat", type=int, default=3, help="alternating 1- and 2-worker local sweeps")
    ap.add_argument("--duration", type=float, default=None, help="simulated time per run [s] (default: the task's)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:                                   # one configuration, result as JSON
        ex, w = a.child.split(":")
        d = tempfile.mkdtemp(prefix="bench-sweep-")
        try:
            print("RESULT" + json.dumps(one(ex, int(w), a.runs, a.duration, d)))
        finally:
            shutil.rmtree(d, ignore_errors=True)
        return 0
    ns = os.geteuid() == 0 and shutil.which("unshare") and shutil.which("ip")
    def child(ex, w):
        cmd = [sys.executable, __file__, "--child", f"{ex}:{w}", "--runs", str(a.runs)]
        if a.duration:
            cmd += ["--duration", str(a.duration)]
        if ex != "local":
            if not ns:
                print(f"{ex}: skipped (needs root and unshare for a loopback-only namespace)")
                return None
            cmd = ["unshare", "-n", "sh", "-c", "ip link set lo up && exec " + " ".join(cmd)]
        env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT")), None)
        if line is None:
            print(f"{ex} x{w}: failed: {r.stderr.strip().splitlines()[-1:]}")
            return None
        return json.loads(line[6:])

    import statistics as st
    pairs = []
    for _ in range(max(1, a.repeat)):
        r1, r2 = child("local", 1), child("local", 2)
        if r1 and r2:
            pairs.append((r1, r2))
    others = [r for r in (child("ray", 2), child("dask", 2)) if r]
    print(f"{TASK.name}: {a.runs} runs per sweep, {os.cpu_count()} cores, {len(pairs)} alternating "
          "1-/2-worker pairs")
    print("| executor | workers | sweeps | runs/min (median; range) | speed-up | run [s] | "
          "executor start + stop [s] | overhead per run [%] | with start + stop [%] |")
    print("|---|---|---|---|---|---|---|---|---|")
    base = st.median(p[0]["runs_per_min"] for p in pairs) if pairs else float("nan")

    def line(name, w, rs, speed):
        rate = [r["runs_per_min"] for r in rs]
        print(f"| {name} | {w} | {len(rs)} | {st.median(rate):.1f}; {min(rate):.1f}-{max(rate):.1f} | {speed} | "
              f"{st.median(r['run_s'] for r in rs):.2f} | {st.median(r['start_stop_s'] for r in rs):.2f} | "
              f"{st.median(r['overhead_pct'] for r in rs):.1f} | {st.median(r['overhead_start_pct'] for r in rs):.1f} |")
    if pairs:
        ratios = [p[1]["runs_per_min"] / p[0]["runs_per_min"] for p in pairs]
        line("local", 1, [p[0] for p in pairs], "1.00x")
        two = st.median(p[1]["runs_per_min"] for p in pairs)
        line("local", 2, [p[1] for p in pairs],
             f"{two / base:.2f}x (pairs {min(ratios):.2f}-{max(ratios):.2f})")
    for r in others:
        line(r["executor"], r["workers"], [r], f"{r['runs_per_min'] / base:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
