"""The ``mpic`` command-line tool.

Subcommands:
  mpic demo        closed loop on the task-space model: IC vs MPIC under the paper's limits
  mpic simulate    simulated arm under torque control (IC or MPIC): a YAML task file (any arm) or the iiwa 14 table task
  mpic reproduce   the paper's four experiments and Table I (see ``mpic reproduce --help``)
  mpic bench       per-step cost against qpOASES, DAQP, ProxQP and OSQP (``--json`` for a document)
  mpic fuzz        a seeded fuzz campaign of MPIC.update (non-finite outputs, exceptions, statuses)
  mpic identify    Table I's least-squares identification of M_v, D_v, K_v on a CSV log
  mpic plot        the standard figures (path, p, v, u, f against time) of a CSV or MCAP log
  mpic sweep       a task file over a parameter grid x Monte-Carlo seeds (local, Ray or Dask)
  mpic run         IC / MPIC on a real robot: --robot franka --host HOST (pylibfranka, 1 kHz torque loop)
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence


def _demo(argv: Sequence[str]) -> int:
    import numpy as np

    import mpic
    from mpic import paper

    ap = argparse.ArgumentParser(prog="mpic demo", description="IC vs MPIC on the linearized task-space model")
    ap.add_argument("--horizon", type=int, default=paper.HORIZON, help=f"MPIC horizon H (default {paper.HORIZON})")
    ap.add_argument("--dt", type=float, default=paper.DT, help=f"control period [s] (default {paper.DT:g})")
    ap.add_argument("--steps", type=int, default=3000, help="closed-loop steps (default 3000)")
    a = ap.parse_args(argv)
    if a.horizon < 1:
        ap.error(f"--horizon: must be >= 1, got {a.horizon}")
    if not a.dt > 0:
        ap.error(f"--dt: must be > 0, got {a.dt}")
    if a.steps < 1:
        ap.error(f"--steps: must be >= 1, got {a.steps}")
    imp = paper.impedance()
    lim = paper.limits(position=True, velocity=True, acceleration=True)
    ctrl = mpic.MPIC(imp, dt=a.dt, horizon=a.horizon, limits=lim)
    ic = mpic.ImpedanceController(imp)
    A, B = ctrl.problem.A, ctrl.problem.B
    res = {}
    for name in ("ic", "mpic"):
        x = np.zeros(18)
        u = np.zeros(6)
        P, V, U, T = [], [], [], []
        for k in range(a.steps):
            t = k * a.dt
            w = 1.0
            xr = np.zeros(18)
            xr[6:8] = 0.03 * np.array([np.cos(w * t) - 1.0, np.sin(w * t)])
            xr[0:2] = 0.03 * w * np.array([-np.sin(w * t), np.cos(w * t)])
            ur = np.zeros(6)
            ur[0:2] = -0.03 * w * w * np.array([np.cos(w * t), np.sin(w * t)])
            if name == "ic":
                u = ic.update(x, xr, ur)
            else:
                out = ctrl.update(x, u, xr, ur)
                u = out.u
                T.append(out.solve_time)
            P.append(x[6:8].copy())
            V.append(x[0:2].copy())
            U.append(u[1])
            x = A @ x + B @ u  # the linearized robot, eq. 4
        res[name] = (np.array(P), np.array(V), np.array(U), np.array(T))
    print(f"closed loop, {a.steps} steps at dt={a.dt * 1e3:.1f} ms, H={a.horizon}")
    print(f"{'':6s} {'min p_x [mm]':>13s} {'max v_x [mm/s]':>15s} {'max v_y [mm/s]':>15s} {'min u_y [m/s2]':>15s}")
    print(f"{'limit':6s} {-6.0:13.3f} {20.0:15.3f} {20.0:15.3f} {-0.4:15.3f}")
    for name, (P, V, U, _) in res.items():
        print(f"{name:6s} {P[:, 0].min() * 1e3:13.3f} {V[:, 0].max() * 1e3:15.3f} {V[:, 1].max() * 1e3:15.3f} {U.min():15.3f}")
    T = res["mpic"][3] * 1e6
    print(f"MPIC update: median {np.median(T):.1f} us, p99 {np.percentile(T, 99):.1f} us, max {T.max():.1f} us")
    print("status counts:", ctrl.status_counts())
    return 0


def _simulate(argv: Sequence[str]) -> int:
    from .sim.loop import simulate_main

    return simulate_main(argv)


def _reproduce(argv: Sequence[str]) -> int:
    from .reproduce import reproduce_main

    return reproduce_main(argv)


def _bench(argv: Sequence[str]) -> int:
    from .bench import main as bench_main

    return bench_main(argv)


def _fuzz(argv: Sequence[str]) -> int:
    from .fuzz import main as fuzz_main

    return fuzz_main(argv)


def _identify(argv: Sequence[str]) -> int:
    import math
    import os

    ap = argparse.ArgumentParser(prog="mpic identify",
                                 description="least-squares identification of the realised impedance "
                                             "(eq. 5, paper Table I) from a CSV or MCAP log of mpic simulate / reproduce")
    ap.add_argument("log", help="CSV or MCAP log (columns t, p_*, v_*, f_*, pr_*, vr_*, ar_*)")
    ap.add_argument("--axes", default="x,y", help="task axes, comma separated (default x,y)")
    ap.add_argument("--imposed", default=None, metavar="M,D,K",
                    help="imposed values to compare with (percent errors), e.g. 5,77.5,300")
    ap.add_argument("--lowpass", type=float, default=5.0, help="zero-phase low-pass [Hz] (0 = off; default 5)")
    ap.add_argument("--plain", action="store_true", help="plain eq. 5 (no force-rate regressors)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    a = ap.parse_args(argv)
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
    from .identify import identify_log, percent_errors
    from .sim.log import read_log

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


def _plot(argv: Sequence[str]) -> int:
    import os

    from .logplot import FORMATS

    ap = argparse.ArgumentParser(prog="mpic plot",
                                 description="standard figures of a CSV or MCAP log: path in the table "
                                             "plane, p, v, u (with measured a) and f against time with the "
                                             "reference, controller update time and status")
    ap.add_argument("log", help="log file (.csv or .mcap, as written by mpic simulate --out)")
    ap.add_argument("--out", default=None, help="output directory (default: the log's directory)")
    ap.add_argument("--format", default="png", help=f"comma-separated formats among {','.join(FORMATS)} "
                                                    "(default png)")
    a = ap.parse_args(argv)
    formats = [f.strip().lower() for f in a.format.split(",") if f.strip()]
    if not formats:
        ap.error(f"--format={a.format!r}: expected some of {','.join(FORMATS)}")
    for i, f in enumerate(formats):
        if f not in FORMATS:
            ap.error(f"--format[{i}]={f!r}: expected one of {', '.join(FORMATS)}")
    from .sim.log import log_format, read_log

    try:
        log_format(a.log)
    except ValueError as e:
        ap.error(str(e))
    if not os.path.isfile(a.log):
        ap.error(f"log {a.log!r}: no such file")
    from .logplot import plot_log

    out = a.out if a.out is not None else (os.path.dirname(a.log) or ".")
    try:
        log = read_log(a.log)
        paths = plot_log(log, out, stem=os.path.splitext(os.path.basename(a.log))[0], formats=formats)
    except (ValueError, KeyError) as e:
        print(f"mpic plot: {a.log}: {e}", file=sys.stderr)
        return 2
    print(f"{len(paths)} files in {out}: " + ", ".join(os.path.basename(str(p)) for p in paths))
    return 0


def _sweep(argv: Sequence[str]) -> int:
    from .sweep.cli import sweep_main

    return sweep_main(argv)


def _run(argv: Sequence[str]) -> int:
    from .robots.franka import run_main

    return run_main(argv)


COMMANDS = {"demo": _demo, "simulate": _simulate, "reproduce": _reproduce, "bench": _bench, "fuzz": _fuzz,
            "identify": _identify, "plot": _plot, "sweep": _sweep, "run": _run}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    cmd = argv[0]
    if cmd not in COMMANDS:
        print(f"mpic: unknown command '{cmd}' (expected one of: {', '.join(COMMANDS)})", file=sys.stderr)
        return 2
    return COMMANDS[cmd](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
