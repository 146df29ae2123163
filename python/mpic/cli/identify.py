"""``mpic identify``: Table I's least-squares identification of M_v, D_v, K_v (eq. 5) on a log."""
from __future__ import annotations

import argparse
import sys

DESCRIPTION = ("least-squares identification of the realised impedance "
               "(eq. 5, paper Table I) from a CSV or MCAP log of mpic simulate / reproduce")

#: exit code when the data do not identify the impedance (bad input: 2)
NOT_IDENTIFIABLE = 3


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("log", help="CSV or MCAP log (columns t, p_*, v_*, f_*, pr_*, vr_*, ar_*)")
    ap.add_argument("--axes", default="x,y", help="task axes, comma separated (default x,y)")
    ap.add_argument("--imposed", nargs="+", default=None, metavar="[AX=]M,D,K",
                    help="imposed values to compare with (percent errors), one triple per axis, "
                         "e.g. --imposed x=5,77.5,300 z=5,31.6,50; a triple without AX= is used "
                         "for every axis without its own")
    ap.add_argument("--lowpass", type=float, default=5.0, help="zero-phase low-pass [Hz] (0 = off; default 5)")
    ap.add_argument("--force-rate", action="store_true",
                    help="add the force-rate regressors -df/dt (a diagnostic of the force-feed "
                         "delay; default: the paper's plain eq. 5 fit)")
    ap.add_argument("--plain", action="store_true", help=argparse.SUPPRESS)   # the default now
    ap.add_argument("--min-force-std", type=float, default=None, metavar="N",
                    help="least std of the force for an identifiable axis [N] (default 0.5)")
    ap.add_argument("--json", action="store_true", help="print JSON")


def _imposed(a, ap, axes):
    """{axis: (M, D, K)} from --imposed (ap.error on bad input)."""
    import math
    if a.imposed is None:
        return None
    out, common = {}, None
    for spec in a.imposed:
        ax, sep, rest = spec.partition("=")
        if not sep:
            ax, rest = None, spec
        elif ax.strip() not in ("x", "y", "z"):
            ap.error(f"--imposed {spec!r}: axis {ax!r} must be x, y or z (AX=M,D,K)")
        parts = rest.split(",")
        try:
            if len(parts) != 3:
                raise ValueError
            vals = tuple(float(v) for v in parts)
        except ValueError:
            ap.error(f"--imposed={spec!r}: expected three numbers M,D,K (or AX=M,D,K)")
        for name, v in zip("MDK", vals):
            if not (math.isfinite(v) and v > 0):
                ap.error(f"--imposed {name}={v!r}: must be a finite number > 0")
        if ax is None:
            if common is not None:
                ap.error(f"--imposed {spec!r}: a second triple without AX= (give AX=M,D,K per axis)")
            common = vals
        else:
            ax = ax.strip()
            if ax in out:
                ap.error(f"--imposed {spec!r}: axis {ax} given twice")
            out[ax] = vals
    res = {}
    for ax in axes:
        if ax in out:
            res[ax] = out[ax]
        elif common is not None:
            res[ax] = common
    extra = sorted(set(out) - set(axes))
    if extra:
        ap.error(f"--imposed: axis {', '.join(extra)} is not among --axes {','.join(axes)}")
    return res


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    import math
    import os

    axes = [x.strip() for x in a.axes.split(",") if x.strip()]
    for i, x in enumerate(axes):
        if x not in ("x", "y", "z"):
            ap.error(f"--axes[{i}]={x!r}: expected x, y or z")
    if a.plain and a.force_rate:
        ap.error("--plain and --force-rate: choose one (plain eq. 5 is the default)")
    imposed = _imposed(a, ap, axes)
    if not (math.isfinite(a.lowpass) and a.lowpass >= 0):
        ap.error(f"--lowpass={a.lowpass!r}: must be >= 0 [Hz]")
    from mpic.experiments.identify import MIN_FORCE_STD, identifiability, identify_log, percent_errors
    min_f = MIN_FORCE_STD if a.min_force_std is None else a.min_force_std
    if not (math.isfinite(min_f) and min_f >= 0):
        ap.error(f"--min-force-std={min_f!r}: must be >= 0 [N]")
    if not os.path.isfile(a.log):
        ap.error(f"log {a.log!r}: no such file")
    from mpic.logs.log import read_log

    try:
        log = read_log(a.log)
        est = identify_log(log, axes=tuple(axes), lowpass_hz=a.lowpass or None,
                           force_rate=("x", "y", "z") if a.force_rate else ())
    except (ValueError, KeyError) as e:
        print(f"mpic identify: {a.log}: {e}", file=sys.stderr)
        return 2
    method = ("eq. 5 with the force-rate regressors -df_x/dt, -df_y/dt, -df_z/dt (diagnostic)"
              if a.force_rate else "the paper's plain eq. 5 fit, M (a_r - a) + D (v_r - v) + "
              "K (p_r - p) = f") + (f", zero-phase {a.lowpass:g} Hz low-pass" if a.lowpass else "")
    res = {}
    for ax, e in est.items():
        res[ax] = {"M": e.M, "D": e.D, "K": e.K, "r2": e.r2, "samples": e.n, "cond": e.cond,
                   "force_std_N": e.f_std, "se": dict(zip("MDK", e.se)),
                   "problems": identifiability(e, min_force_std=min_f)}
        res[ax]["identified"] = not res[ax]["problems"]
        if imposed is not None and ax in imposed:
            res[ax]["imposed"] = dict(zip("MDK", imposed[ax]))
            res[ax]["err_pct"] = percent_errors(e, *imposed[ax])
    bad = [ax for ax, r in res.items() if not r["identified"]]
    if a.json:
        import json

        for r in res.values():
            r["method"] = method
        print(json.dumps(res, indent=1))
        return NOT_IDENTIFIABLE if bad else 0
    print(f"method: {method}; {log.n} samples, {log.t[-1] - log.t[0]:.2f} s")
    has_imp = any("err_pct" in r for r in res.values())
    print(f"{'axis':4s} {'M_v':>9s} {'D_v':>9s} {'K_v':>9s} {'R^2':>7s} {'cond':>7s} {'std f':>7s}"
          + ("   err M / D / K [%] (imposed M, D, K)" if has_imp else ""))
    for ax, r in res.items():
        line = (f"{ax:4s} {r['M']:9.3f} {r['D']:9.2f} {r['K']:9.2f} {r['r2']:7.4f} "
                f"{r['cond']:7.1f} {r['force_std_N']:5.2f} N")
        if "err_pct" in r:
            ep, im = r["err_pct"], r["imposed"]
            line += (f"   {ep['M']:+.1f} / {ep['D']:+.1f} / {ep['K']:+.1f} "
                     f"({im['M']:g}, {im['D']:g}, {im['K']:g})")
        if not r["identified"]:
            line += "   NOT IDENTIFIED"
        print(line)
    for ax in bad:
        print(f"mpic identify: axis {ax}: the data do not identify the impedance: "
              + "; ".join(res[ax]["problems"]), file=sys.stderr)
    if bad:
        print("mpic identify: the estimates above are not the robot's impedance. Identify on a run "
              "with contact forces that change (e.g. the IC run of mpic reproduce: "
              "results/unconstrained/ic.csv)", file=sys.stderr)
        return NOT_IDENTIFIABLE
    return 0


def main(argv=None) -> int:
    """``mpic identify ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["identify", *(argv or [])])
