"""Memory of a long ``mpic sweep``: the resident set size (RSS) of the driver and of every worker,
sampled while a sweep of many short runs goes on (default 500 runs of the example task,
shortened to --duration seconds of simulated time).

    python benchmarks/bench_sweep_memory.py [--runs 500] [--duration 1.0] [--workers 2]

It prints the RSS of the driver and the largest worker after 10 %, 50 % and 100 % of the runs,
and the growth from 10 % to 100 % per 100 runs. Flat memory: no log arrays are kept per run
(logs are written only with --keep-logs). Linux only (/proc).
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "examples" / "sweep_horizon.yaml"


def _rss_mib(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid:
            out.append(int(d))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=500)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time per run [s]")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="bench-sweep-mem-"))
    cmd = [sys.executable, "-m", "mpic.cli", "sweep", str(TASK), "--grid", f"duration={a.duration}",
           "--seeds", f"0-{a.runs - 1}", "--workers", str(a.workers), "--quiet", "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    samples = []                       # (runs done, driver RSS, largest worker RSS, workers)
    runs_dir = out / "runs"
    try:
        while proc.poll() is None:
            done = len(list(runs_dir.glob("*.json"))) if runs_dir.is_dir() else 0
            drv = _rss_mib(proc.pid)
            ws = [r for r in (_rss_mib(c) for c in _children(proc.pid)) if r is not None]
            if drv is not None:
                samples.append((done, drv, max(ws, default=0.0), len(ws)))
            time.sleep(0.5)
        err = proc.stderr.read()
        if proc.returncode != 0:
            print(f"sweep failed (exit {proc.returncode}): {err.strip().splitlines()[-1:]}")
            return 1
        import pandas as pd
        table = pd.read_parquet(out / "results.parquet")
        failed = int((table["error"] != "").sum())
        run_s = float(table["wall_s"].median())
    finally:
        if proc.poll() is None:
            proc.kill()
        shutil.rmtree(out, ignore_errors=True)
    wall = time.perf_counter() - t0
    print(f"{TASK.name}, duration {a.duration:g} s: {len(table)} runs ({failed} failed), {a.workers} workers, "
          f"{wall:.0f} s wall, median run {run_s:.2f} s")
    print("| runs done | driver RSS [MiB] | largest worker RSS [MiB] |")
    print("|---|---|---|")
    marks = {}
    alive = [x for x in samples if x[3] >= a.workers] or samples   # before the workers exit
    for frac in (0.1, 0.5, 1.0):
        n = int(round(frac * a.runs))
        s = next((x for x in alive if x[0] >= n), alive[-1])
        marks[frac] = s
        print(f"| {s[0]} | {s[1]:.1f} | {s[2]:.1f} |")
    lo, hi = marks[0.1], marks[1.0]
    span = max(1, hi[0] - lo[0]) / 100.0
    print(f"growth from {lo[0]} to {hi[0]} runs, per 100 runs: driver {(hi[1] - lo[1]) / span:+.2f} MiB, "
          f"largest worker {(hi[2] - lo[2]) / span:+.2f} MiB")
    print(f"peak: driver {max(x[1] for x in samples):.1f} MiB, "
          f"worker {max(x[2] for x in samples):.1f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
