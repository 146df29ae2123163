"""Compare two directories of CSV logs (e.g. two `mpic reproduce --out` runs, before and after a
change): the largest absolute difference per file, timing columns excluded.

    python scripts/compare_logs.py OLD_DIR NEW_DIR [--tol 1e-12]

Exit 1 when a file is missing, the columns differ, NaNs sit elsewhere, or a difference exceeds tol.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mpic.logs.log import read_csv

TIMING = ("solve_time", "compute_time")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--tol", type=float, default=1e-12)
    a = ap.parse_args(argv)
    old = sorted(Path(a.old).rglob("*.csv"))
    if not old:
        print(f"{a.old}: no CSV logs", file=sys.stderr)
        return 1
    bad, worst = [], 0.0
    for p in old:
        q = Path(a.new) / p.relative_to(a.old)
        if not q.is_file():
            bad.append(f"{q}: missing")
            continue
        x, y = read_csv(p), read_csv(q)
        if x.columns != y.columns or x.n != y.n:
            bad.append(f"{p.relative_to(a.old)}: columns or rows differ")
            continue
        keep = [i for i, c in enumerate(x.columns) if c not in TIMING]
        X, Y = x.data[:x.n, keep], y.data[:y.n, keep]
        if not np.array_equal(np.isnan(X), np.isnan(Y)):
            bad.append(f"{p.relative_to(a.old)}: NaNs differ")
            continue
        d = float(np.nanmax(np.abs(X - Y))) if x.n else 0.0
        worst = max(worst, d)
        print(f"{p.relative_to(a.old)}: {x.n} rows, max |diff| {d:.1e}")
        if d > a.tol:
            bad.append(f"{p.relative_to(a.old)}: {d:.1e} > {a.tol:g}")
    print(f"{len(old)} logs, largest difference {worst:.1e}" + (f"; {len(bad)} problems: {bad}" if bad else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
