"""Two builds of `mpic_bench` side by side: runs them alternately (old, new, then new, old, ...)
so that the machine's drift hits both alike, and prints per row the median over the rounds of
each build's median and p99, and the change.

    python benchmarks/ab_bench.py OLD_EXE NEW_EXE [--rounds 3] [-- MPIC_BENCH_ARGS...]

OLD_EXE / NEW_EXE: `mpic_bench` executables, e.g. one built from an older commit with
`cmake -S . -B build/old -DMPIC_BUILD_PYTHON=OFF -DMPIC_WITH_ARM=OFF
-DCMAKE_PREFIX_PATH="$(python -m cmeel cmake)" && cmake --build build/old --target mpic_bench`.
MPIC_BENCH_ARGS default to `mpic bench`'s C++ defaults (H = 5..100, dt = 2 and 1 ms, 2,000 steps,
3 repetitions). Do not run it while other work loads the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

DEFAULT_ARGS = ["--horizons", "5,10,20,50,100", "--dts", "0.002,0.001", "--steps", "2000", "--repeat", "3"]


def run(exe: str, args: list[str]) -> dict:
    """{(impedance, dt, H, backend): (median_us, p99_us)} of one run."""
    out = subprocess.run([exe] + args, capture_output=True, text=True, check=True).stdout
    rows = {}
    for line in out.splitlines():
        r = json.loads(line)
        if "backend" in r:
            rows[(r["impedance"], r["dt"], r["H"], r["backend"])] = (r["median_us"], r["p99_us"])
    return rows


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    extra = DEFAULT_ARGS
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    if a.rounds < 1:
        ap.error(f"--rounds={a.rounds}: must be >= 1")
    res = {"old": [], "new": []}
    for k in range(a.rounds):
        order = (("old", a.old), ("new", a.new)) if k % 2 == 0 else (("new", a.new), ("old", a.old))
        for tag, exe in order:
            res[tag].append(run(exe, extra))
    keys = sorted(set(res["old"][0]) & set(res["new"][0]))
    print(f"{'impedance':>9} {'dt':>6} {'H':>4} {'backend':>22}  {'median old -> new [us]':>26}  "
          f"{'p99 old -> new [us]':>22}  per-round medians old / new")
    for key in keys:
        om = statistics.median(r[key][0] for r in res["old"])
        nm = statistics.median(r[key][0] for r in res["new"])
        op = statistics.median(r[key][1] for r in res["old"])
        np99 = statistics.median(r[key][1] for r in res["new"])
        rounds = (f"{[round(r[key][0], 2) for r in res['old']]} / "
                  f"{[round(r[key][0], 2) for r in res['new']]}")
        print(f"{key[0]:>9} {key[1]:>6g} {key[2]:>4d} {key[3]:>22}  {om:9.2f} -> {nm:8.2f} "
              f"({100 * (nm / om - 1):+5.1f} %)  {op:9.2f} -> {np99:9.2f}  {rounds}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
