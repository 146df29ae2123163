"""Runs per minute of ``mpic sweep`` on the example sweep (examples/sweep_horizon.yaml): 1 and 2
local workers, a local Ray and a local Dask cluster of 2 workers, and the per-run overhead
(executor + bookkeeping) = wall time of the sweep x workers / runs - the mean in-worker run
time, as a share of the run time.

    python benchmarks/bench_sweep.py [--runs 8] [--duration S]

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
    import mpic.sweep as sweep
    seeds = list(range(runs))
    grid = {"duration": [duration]} if duration else None
    t0 = time.perf_counter()
    df = sweep.run(str(TASK), grid=grid, seeds=seeds, executor=executor, workers=workers, out=out,
                   progress=False, report=False)
    wall = time.perf_counter() - t0
    per_run = float(df["wall_s"].mean())
    overhead = wall * workers / len(df) - per_run
    return {"executor": executor, "workers": workers, "runs": len(df), "failed": int((df["error"] != "").sum()),
            "wall_s": wall, "runs_per_min": 60.0 * len(df) / wall, "run_s": per_run,
            "overhead_s": overhead, "overhead_pct": 100.0 * overhead / per_run}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8, help="runs per configuration (seeds)")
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
    rows = []
    for ex, w in (("local", 1), ("local", 2), ("ray", 2), ("dask", 2)):
        cmd = [sys.executable, __file__, "--child", f"{ex}:{w}", "--runs", str(a.runs)]
        if a.duration:
            cmd += ["--duration", str(a.duration)]
        if ex != "local":
            if not ns:
                print(f"{ex}: skipped (needs root and unshare for a loopback-only namespace)")
                continue
            cmd = ["unshare", "-n", "sh", "-c", "ip link set lo up && exec " + " ".join(cmd)]
        env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        line = next((x for x in r.stdout.splitlines() if x.startswith("RESULT")), None)
        if line is None:
            print(f"{ex} x{w}: failed: {r.stderr.strip().splitlines()[-1:]}")
            continue
        rows.append(json.loads(line[6:]))
    base = next((r["runs_per_min"] for r in rows if r["executor"] == "local" and r["workers"] == 1), None)
    print(f"{TASK.name}: {a.runs} runs per configuration, {os.cpu_count()} cores")
    print("| executor | workers | runs | wall [s] | runs/min | speed-up | run [s] | overhead/run [s] | overhead [%] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        sp = r["runs_per_min"] / base if base else float("nan")
        print(f"| {r['executor']} | {r['workers']} | {r['runs']} | {r['wall_s']:.1f} | {r['runs_per_min']:.1f} | "
              f"{sp:.2f}x | {r['run_s']:.2f} | {r['overhead_s']:.2f} | {r['overhead_pct']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
