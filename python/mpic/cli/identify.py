"""``mpic identify``: Table I's least-squares identification of M_v, D_v, K_v (eq. 5) on a log."""
from __future__ import annotations

import argparse
import sys

DESCRIPTION = ("least-squares identification of the realised impedance "
               "(eq. 5, paper Table I) from a CSV or MCAP log of mpic simulate / reproduce")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("log", help="CSV or MCAP log (columns t, p_*, v_*, f_*, pr_*, vr_*, ar_*)")
    ap.add_argument("--axes", default="x,y", help="task axes, comma separated (default x,y)")
    ap.add_argument("--imposed", default=None, metavar="M,D,K",
                    help="imposed values to compare with (percent errors), e.g. 5,77.5,300")
    ap.add_argument("--lowpass", type=float, default=5.0, help="zero-phase low-pass [Hz] (0 = off; default 5)")
    ap.add_argument("--plain", action="store_true", help="plain eq. 5 (no force-rate regressors)")
    ap.add_argument("--json", action="store_true", help="print JSON")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    import math
    import os

    axes = [x.strip() for x in a.axes.split(",") if x.strip()]
    for i, x in enumerate(axes):
        if x not in ("x", "y", "z"):
            ap.error(f"--axes[{i}]={x!r}: expected x, y or z")
    imposed = None
    if a.imposed is not None:
        parts = a.imposed.split(",")
        if len(parts) != 3:
            ap.error(f"--imposed={a.imposed!r}: expected three numbers M,D,K")
        try:
            imposed = [float(v) for v in parts]
        except ValueError:
            ap.error(f"--imposed={a.imposed!r}: expected three numbers M,D,K")
        for name, v in zip("MDK", imposed):
            if not (math.isfinite(v) and v > 0):
                ap.error(f"--imposed {name}={v!r}: must be a finite number > 0")
    if not (math.isfinite(a.lowpass) and a.lowpass >= 0):
        ap.error(f"--lowpass={a.lowpass!r}: must be >= 0 [Hz]")
    if not os.path.isfile(a.log):
        ap.error(f"log {a.log!r}: no such file")
    from mpic.experiments.identify import identify_log, percent_errors
    from mpic.logs.log import read_log

    try:
        log = read_log(a.log)
        est = identify_log(log, axes=tuple(axes), lowpass_hz=a.lowpass or None,
                           force_rate=() if a.plain else ("x", "y", "z"))
    except (ValueError, KeyError) as e:
        print(f"mpic identify: {a.log}: {e}", file=sys.stderr)
        return 2
    res = {}
    for ax, e in est.items():
        res[ax] = {"M": e.M, "D": e.D, "K": e.K, "r2": e.r2, "samples": e.n}
        if imposed is not None:
            res[ax]["err_pct"] = percent_errors(e, *imposed)
    if a.json:
        import json

        print(json.dumps(res, indent=1))
        return 0
    print(f"{'axis':4s} {'M_v':>9s} {'D_v':>9s} {'K_v':>9s} {'R^2':>7s}" + ("   err M / D / K [%]" if imposed else ""))
    for ax, r in res.items():
        line = f"{ax:4s} {r['M']:9.3f} {r['D']:9.2f} {r['K']:9.2f} {r['r2']:7.4f}"
        if imposed is not None:
            ep = r["err_pct"]
            line += f"   {ep['M']:+.1f} / {ep['D']:+.1f} / {ep['K']:+.1f}"
        print(line)
    return 0


def main(argv=None) -> int:
    """``mpic identify ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["identify", *(argv or [])])
