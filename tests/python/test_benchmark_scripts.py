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


def test_ab_bench_compares_two_builds(tmp_path):
    # two stand-in executables that print mpic_bench's JSON lines, the second one with twice the
    # medians: the comparison reports +100 % on every row and keeps the rows apart
    def fake(name, scale):
        p = tmp_path / name
        rows = [dict(impedance=imp, dt=0.002, H=H, backend="dual_active_set", median_us=scale * H,
                     p99_us=scale * 3 * H) for imp in ("diagonal", "coupled") for H in (5, 20)]
        lines = [{"machine": {}}] + rows
        p.write_text("#!" + sys.executable + "\nimport json\n"
                     + "".join(f"print(json.dumps({r!r}))\n" for r in lines))
        p.chmod(0o755)
        return str(p)
    r = subprocess.run([sys.executable, str(BENCH / "ab_bench.py"), fake("old", 1.0), fake("new", 2.0),
                        "--rounds", "2", "--", "--horizons", "5"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [line for line in r.stdout.splitlines()[1:] if line.strip()]
    assert len(rows) == 4, r.stdout
    assert all("+100.0 %" in line for line in rows), r.stdout
    assert any(line.split()[0] == "coupled" and " 20 " in line and "20.00 ->    40.00" in line for line in rows), r.stdout


def test_contact_feedthrough_wall_table():
    r = subprocess.run([sys.executable, str(BENCH / "contact_feedthrough.py"), "--no-sim"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {line[:44].strip(): line[44:].split() for line in r.stdout.splitlines() if line.startswith(("IC", "MPIC"))}
    ic_peak = float(rows["IC"][0])
    fed = float(rows["MPIC, box ±0.1, force_feedthrough"][0])
    boxed = float(rows["MPIC, box ±0.1, the paper's box"][0])
    assert fed < 1.05 * ic_peak < boxed, (fed, ic_peak, boxed)


def test_bench_franka_tick_runs_on_the_stand_in():
    pytest.importorskip("pylibfranka")
    r = subprocess.run([sys.executable, str(BENCH / "bench_franka_tick.py"), "--duration", "0.2", "--repeat", "1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    row = r.stdout.splitlines()[-1].split()
    assert row[0] == "1" and int(row[1]) == 201 and 0 < float(row[2]) <= float(row[3]), r.stdout
