"""The benchmark programs in benchmarks/ still run after the code they measure moves: each one's
--help exits 0, and bench_sim.py runs a short closed loop."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.mark.parametrize("script", sorted(p.name for p in BENCH.glob("*.py")))
def test_benchmark_script_starts(script):
    r = subprocess.run([sys.executable, str(BENCH / script), "--help"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_bench_sim_runs_a_short_loop():
    r = subprocess.run([sys.executable, str(BENCH / "bench_sim.py"), "--duration", "0.4", "--repeat", "1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "real time" in r.stdout, r.stdout + r.stderr[-2000:]
