"""``mpic demo``: IC against MPIC on the linearized task-space model (eq. 4) under the paper's limits."""
from __future__ import annotations

import argparse

from mpic import paper

DESCRIPTION = ("IC vs MPIC on the linearized task-space model")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--horizon", type=int, default=paper.HORIZON, help=f"MPIC horizon H (default {paper.HORIZON})")
    ap.add_argument("--dt", type=float, default=paper.DT, help=f"control period [s] (default {paper.DT:g})")
    ap.add_argument("--steps", type=int, default=3000, help="closed-loop steps (default 3000)")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    import numpy as np

    import mpic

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


def main(argv=None) -> int:
    """``mpic demo ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["demo", *(argv or [])])
