"""``mpic bench``: per-step cost of MPIC, against qpOASES (C++) and DAQP, ProxQP, OSQP, PIQP (Python).

* C++ timings come from the ``mpic_bench`` executable installed with the package: the
  closed-loop scenario of the performance issue (paper's 6-D problem, Δu box, p_x ≥ −0.006,
  |v_x|, |v_y| ≤ 0.02, a_y ≥ −0.4, 2,000 steps with a 5 N push), every backend solving the
  same sequence of problems, each compared with qpOASES hot-started in the same run. The loop
  is replayed ``--repeat`` times (checked identical); median / p99 / max are over the per-step
  fastest repetition, so that the machine's interruptions are not counted as the cost of a
  step, and the same statistics over all samples ("single pass") are given next to them.
* ``--scenario safety``: every safety limit on, the closed loop of the real-time issue: the
  Δu box ±0.1, the ISO 10218 reduced-speed polytope (``mpic.safety.reduced_speed_limits``,
  12 faces, 0.2 m/s) with force_max 140 N, a reference p_r,i = 0.15 sin(ω t + 2i) on x, y, z
  (0.94 m/s peak per axis, far beyond the speed limit) and a 40 N push on x from t = 1 s to
  1.5 s; diagonal and coupled impedance, H in {5, 20, 50, 100}, dt in {1, 2} ms, with qpOASES
  in the same C++ run and DAQP and PIQP on the same QPs from Python. ``--budget US`` sets our
  solver's ``max_solve_time``.
* Python peers solve the very same QPs (``MPIC.problem.qp``) and are timed Python-to-Python
  against our binding's ``update`` call; the binding's own overhead per call is printed.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from typing import Sequence

import numpy as np

from mpic import paper


def _bench_exe() -> str:
    from . import _core

    return os.path.join(os.path.dirname(os.path.abspath(_core.__file__)), "bin", "mpic_bench")


def _stats(t_us):
    t = np.asarray(t_us, dtype=float)
    return float(np.median(t)), float(np.percentile(t, 99)), float(t.max())


def _paper_problem(H, dt):
    import mpic

    imp = paper.impedance()
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -paper.DELTA_U, paper.DELTA_U
    lim.position_min[0] = paper.POSITION_MIN_X
    lim.velocity_min[:2], lim.velocity_max[:2] = -paper.VELOCITY_MAX_XY, paper.VELOCITY_MAX_XY
    lim.acceleration_min[1] = paper.ACCELERATION_MIN_Y
    return imp, lim


#: the Python peers `mpic bench` knows
PEERS = ("daqp", "proxqp", "osqp", "piqp")
#: the Python peers of the safety scenario (the issue's: DAQP and PIQP)
SAFETY_PEERS = ("daqp", "piqp")
SAFETY_FORCE_MAX = 140.0  # [N]


def _safety_problem(dt):
    """The safety scenario's impedance and limits: Δu box, reduced-speed polytope, force_max."""
    import mpic
    from .safety import reduced_speed_limits

    imp = paper.impedance()
    lim = mpic.Limits(6)
    lim.delta_u_min, lim.delta_u_max = -paper.DELTA_U, paper.DELTA_U
    reduced_speed_limits(force_max=SAFETY_FORCE_MAX).apply(lim, use_polytope=True)
    return imp, lim


def _safety_reference(t, H, dt):
    """p_r,i = a sin(w t + 2 i) on x, y, z, a = 0.15 m, a w = 0.94 m/s (as mpic_bench)."""
    a, w = 0.15, 0.94 / 0.15
    xr, ur = np.zeros((H, 18)), np.zeros((H, 6))
    ph = w * (t + dt * np.arange(H))[:, None] + 2.0 * np.arange(3)[None, :]
    xr[:, 0:3], xr[:, 6:9], ur[:, 0:3] = a * w * np.cos(ph), a * np.sin(ph), -a * w * w * np.sin(ph)
    return xr, ur


def write_polytope(path):
    """The speed polytope of the safety scenario as mpic_bench reads it (rows: d_1..d_6, bound)."""
    from .safety import reduced_speed_limits

    s = reduced_speed_limits(force_max=SAFETY_FORCE_MAX)
    np.savetxt(path, np.c_[s.directions, s.offsets], fmt="%.17g")


def _warm_solve(state: dict, times: list, make, first, update):
    """A peer that keeps its solver between the QPs of a sequence: made once (untimed), then
    ``first(s)`` for the first QP and ``update(s)`` for the next ones, each followed by
    ``s.solve()``; the time of that pair is appended to ``times`` [us]."""
    if "qp" not in state:
        state["qp"], step = make(), first
    else:
        step = update
    s = state["qp"]
    t0 = time.perf_counter()
    step(s)
    s.solve()
    times.append((time.perf_counter() - t0) * 1e6)
    return s


def python_peers(H: int, dt: float, steps: int, peers: Sequence[str], scenario: str = "box"):
    """Our binding and the Python peers on the same closed-loop QP sequence."""
    import mpic

    safety = scenario == "safety"
    imp, lim = _safety_problem(dt) if safety else _paper_problem(H, dt)
    ctrl = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim)
    A, B = ctrl.problem.A, ctrl.problem.B
    x, u = np.zeros(18), np.zeros(6)
    zr18, zr6 = np.zeros(18), np.zeros(6)
    ours, inner, seq = [], [], []
    for _ in range(100):  # warm-up
        ctrl.update(x, u, zr18, zr6)
    ctrl.reset(u)
    shaped = int(mpic.Flag.FORCE_LIMIT)
    for k in range(steps):
        if safety:
            xr, ur = _safety_reference(k * dt, H, dt)
            x[12] = 40.0 if 1.0 <= k * dt < 1.5 else 0.0
        else:
            xr, ur = zr18, zr6
            x[12:14] = 5.0 if k > 20 else 0.0
        t0 = time.perf_counter()
        out = ctrl.update(x, u, xr, ur)
        ours.append((time.perf_counter() - t0) * 1e6)
        inner.append(out.solve_time * 1e6)
        # a step whose reference force_max shaped is a different QP from problem.qp's: not compared
        seq.append((x.copy(), u.copy(), out.u.copy(), xr, ur, not (out.flags & shaped)))
        u = out.u
        x = A @ x + B @ u
    res = {"ours": {"times": ours, "maxdiff": 0.0}}
    overhead = np.asarray(ours) - np.asarray(inner)
    m = 6

    def first_move(u_prev, z):
        return u_prev + z[:m]

    for peer in peers:
        times, maxdiff, err = [], 0.0, None
        try:
            state = {}
            for (x0, up, u_ours, xr, ur, same_qp) in seq:
                qp = ctrl.problem.qp(x0, up, xr, ur)
                P, q, G, lb, ub, lbA, ubA = (qp[k] for k in ("P", "q", "G", "lb", "ub", "lbA", "ubA"))
                if peer == "daqp":
                    import daqp

                    big = 1e30
                    bu = np.minimum(np.r_[ub, ubA], big)
                    bl = np.maximum(np.r_[lb, lbA], -big)
                    sense = np.zeros(bu.size, dtype=np.int32)
                    Gc = np.ascontiguousarray(G)
                    t0 = time.perf_counter()
                    z, _, flag, _ = daqp.solve(P, q, Gc, bu, bl, sense)
                    times.append((time.perf_counter() - t0) * 1e6)
                    z = np.asarray(z)
                elif peer == "proxqp":
                    import proxsuite

                    big = 1e20
                    l, uu = np.maximum(lbA, -big), np.minimum(ubA, big)
                    lbx, ubx = np.maximum(lb, -big), np.minimum(ub, big)
                    def make():
                        s = proxsuite.proxqp.dense.QP(P.shape[0], 0, G.shape[0], True)
                        s.settings.eps_abs = 1e-9
                        s.settings.verbose = False
                        return s

                    s = _warm_solve(state, times, make,
                                    lambda s: s.init(P, q, None, None, G, l, uu, lbx, ubx),
                                    lambda s: s.update(g=q, l=l, u=uu, l_box=lbx, u_box=ubx))
                    z = np.array(s.results.x)
                elif peer == "piqp":
                    import piqp

                    big = 1e30
                    l, uu = np.maximum(lbA, -big), np.minimum(ubA, big)
                    lbx, ubx = np.maximum(lb, -big), np.minimum(ub, big)
                    def make():
                        s = piqp.DenseSolver()
                        s.settings.verbose = False
                        s.settings.eps_abs = 1e-9
                        s.settings.eps_rel = 0.0
                        return s

                    s = _warm_solve(state, times, make,
                                    lambda s: s.setup(np.asfortranarray(P), q, None, None, np.asfortranarray(G),
                                                      l, uu, lbx, ubx),
                                    lambda s: s.update(c=q, h_l=l, h_u=uu, x_l=lbx, x_u=ubx))
                    z = np.array(s.result.x)
                elif peer == "osqp":
                    import osqp
                    from scipy import sparse

                    Aall = np.vstack([np.eye(P.shape[0]), G])
                    l, uu = np.r_[lb, lbA], np.r_[ub, ubA]
                    if "qp" not in state:
                        s = osqp.OSQP()
                        s.setup(P=sparse.triu(sparse.csc_matrix(P), format="csc"), q=q, A=sparse.csc_matrix(Aall), l=l,
                                u=uu, eps_abs=1e-8, eps_rel=1e-8, verbose=False, polishing=True, warm_starting=True,
                                max_iter=20000)
                        state["qp"] = s
                    s = state["qp"]
                    t0 = time.perf_counter()
                    s.update(q=q, l=l, u=uu)
                    r = s.solve()
                    times.append((time.perf_counter() - t0) * 1e6)
                    z = np.asarray(r.x)
                else:
                    raise ValueError(f"unknown peer {peer!r}")
                if same_qp:
                    maxdiff = max(maxdiff, float(np.abs(first_move(up, z) - u_ours).max()))
        except Exception as e:  # a peer that is not installed or fails is reported, not fatal
            err = f"{type(e).__name__}: {e}"
        res[peer] = {"times": times, "maxdiff": maxdiff, "error": err}
    return res, float(np.median(overhead))


def _fit_exponent(H, med):
    H, med = np.asarray(H, float), np.asarray(med, float)
    if H.size < 2:
        return float("nan")
    return float(np.polyfit(np.log(H), np.log(med), 1)[0])


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="mpic bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of tables")
    ap.add_argument("--scenario", choices=("box", "safety", "online"), default="box",
                    help="box: the paper's per-axis bounds (default); safety: speed polytope, force_max, "
                         "fast reference and a 40 N push; online: the cost of an impedance change "
                         "(set_impedance, request_impedance) against update() and a new MPIC")
    ap.add_argument("--budget", type=float, default=None,
                    help="max_solve_time of our solver in the C++ runs [us] (default: none)")
    ap.add_argument("--horizons", default=None, help="C++ horizons (comma separated; default 5,10,20,50,100, "
                                                      "safety 5,20,50,100)")
    ap.add_argument("--dts", default="0.002,0.001", help="sampling periods [s] (comma separated)")
    ap.add_argument("--steps", type=int, default=2000, help="closed-loop steps (default 2000)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="replays of the C++ closed loop; statistics over the per-step fastest (default 3)")
    ap.add_argument("--peer-horizons", default=None, help="horizons for the Python peers (default 5,20,50; "
                                                           "safety 5,20)")
    ap.add_argument("--peer-steps", type=int, default=1000, help="closed-loop steps for the Python peers")
    ap.add_argument("--peers", default=None, help="Python peers (comma separated, or none; default "
                                                  f"{','.join(PEERS)}; safety {','.join(SAFETY_PEERS)})")
    ap.add_argument("--quick", action="store_true", help="a short run (H=5,20; 300 steps)")
    a = ap.parse_args(list(sys.argv[1:] if argv is None else argv))

    def ints(s, name):
        try:
            v = [int(x) for x in s.split(",") if x]
        except ValueError:
            ap.error(f"{name}: expected comma-separated integers, got {s!r}")
        for i, h in enumerate(v):
            if h < 1:
                ap.error(f"{name}[{i}]: must be >= 1, got {h}")
        return v

    if a.scenario == "online":  # the C++ driver prints its own table (H = 5, 20, 50)
        exe = _bench_exe() + "_online"
        if not os.path.exists(exe):
            print(f"mpic bench: {exe} is not installed (build with MPIC_BUILD_BENCHMARKS)", file=sys.stderr)
            return 2
        return subprocess.run([exe, "--repeat", str(max(5, a.repeat if a.repeat > 3 else 200))]).returncode

    safety = a.scenario == "safety"
    if a.horizons is None:
        a.horizons = "5,20,50,100" if safety else "5,10,20,50,100"
    if a.peer_horizons is None:
        a.peer_horizons = "5,20" if safety else "5,20,50"
    if a.peers is None:
        a.peers = ",".join(SAFETY_PEERS if safety else PEERS)
    if a.budget is not None and not a.budget > 0:
        ap.error(f"--budget: must be > 0 [us], got {a.budget}")
    horizons = ints(a.horizons, "--horizons")
    peer_h = ints(a.peer_horizons, "--peer-horizons")
    try:
        dts = [float(x) for x in a.dts.split(",") if x]
    except ValueError:
        ap.error(f"--dts: expected comma-separated numbers, got {a.dts!r}")
    for i, d in enumerate(dts):
        if not d > 0:
            ap.error(f"--dts[{i}]: must be > 0, got {d}")
    if a.steps < 10:
        ap.error(f"--steps: must be >= 10, got {a.steps}")
    if a.repeat < 1:
        ap.error(f"--repeat: must be >= 1, got {a.repeat}")
    if a.peer_steps < 10:
        ap.error(f"--peer-steps: must be >= 10, got {a.peer_steps}")
    if a.quick:
        horizons, peer_h, dts, a.steps, a.peer_steps = [5, 20], [5], [0.002], 300, 200
    peers = [p for p in a.peers.split(",") if p and p != "none"]
    for i, p in enumerate(peers):
        if p not in PEERS:
            ap.error(f"--peers[{i}]: unknown peer {p!r} (known: {', '.join(PEERS)}, or none)")

    exe = _bench_exe()
    if not os.path.isfile(exe):
        print(f"mpic bench: the C++ benchmark {exe} is missing (reinstall the package)", file=sys.stderr)
        return 2
    cmd = [exe, "--horizons", ",".join(map(str, horizons)), "--dts", ",".join(map(str, dts)),
           "--steps", str(a.steps), "--repeat", str(a.repeat)]
    if a.budget is not None:
        cmd += ["--budget", repr(a.budget)]
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        if safety:
            poly = os.path.join(tmp, "polytope.txt")
            write_polytope(poly)
            cmd += ["--scenario", "safety", "--polytope", poly]
        run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    lines = [json.loads(l) for l in run.stdout.splitlines() if l.strip()]
    machine = lines[0]["machine"]
    machine.update(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                   cpus=os.cpu_count())
    cpp = lines[1:]
    fits = {}
    for key in sorted({(r["dt"], r["impedance"], r["backend"]) for r in cpp}):
        rows = sorted((r for r in cpp if (r["dt"], r["impedance"], r["backend"]) == key), key=lambda r: r["H"])
        fits["%g/%s/%s" % key] = _fit_exponent([r["H"] for r in rows], [r["median_us"] for r in rows])
    py = []
    for H in peer_h:
        res, overhead = python_peers(H, 0.002, a.peer_steps, peers, a.scenario)
        base = _stats(res["ours"]["times"])
        for name, r in res.items():
            if r.get("error") or not r["times"]:
                py.append({"H": H, "solver": name, "error": r.get("error") or "no timings"})
                continue
            st = _stats(r["times"])
            py.append({"H": H, "solver": name, "median_us": st[0], "p99_us": st[1], "max_us": st[2],
                       "median_ratio_to_ours": st[0] / base[0], "max_abs_u_vs_ours": r["maxdiff"]})
        py.append({"H": H, "solver": "binding_overhead", "median_us": overhead})
    doc = {"machine": machine, "scenario": a.scenario, "budget_us": a.budget, "cpp": cpp,
           "growth_exponent": fits, "python": py}
    if a.json:
        print(json.dumps(doc, indent=1))
        return 0
    print(f"machine: {machine['processor']}, {machine['cpus']} cpus, {machine['platform']}; pinned to cpu "
          f"{machine['cpu_affinity']}; noise (p99-median)/median of a fixed workload = {machine['noise_p99_over_median']:.2f}")
    if safety:
        print("\nscenario safety: du box +-0.1, ISO 10218 reduced-speed polytope (12 faces, 0.2 m/s), force_max "
              f"{SAFETY_FORCE_MAX:g} N, reference 0.94 m/s peak per axis, 40 N push at t = 1-1.5 s"
              + (f"; our max_solve_time = {a.budget:g} us" if a.budget else ""))
        print("C++ update() per step [us]; ratios and |du| against qpOASES in the same run; 'cut' = steps "
              "ended by the time budget, 'it' = most QP iterations of a step.")
    else:
        print("\nC++ update() per step [us], closed loop with a 5 N push; ratios and |du| against qpOASES in the same run.")
    print(f"Per step the fastest of {a.repeat} identical replays (machine interruptions removed); 'single pass':"
          " all samples, interruptions included.")
    print(f"{'dt':>6} {'impedance':>9} {'H':>4} {'backend':>22} {'median':>8} {'p99':>8} {'max':>8} "
          f"{'med/qpO':>8} {'p99/qpO':>8} | {'single pass: p99':>16} {'max':>8} {'p99/qpO':>8} | {'|du-qpO|':>9}"
          f" {'active':>6}" + (f" {'rows':>5} {'it':>5} {'cut':>5}" if safety else ""))
    for r in cpp:
        rat = lambda v: f"{v:8.3f}" if v >= 0 else f"{'-':>8}"  # noqa: E731
        d = f"{r['max_abs_du_vs_qpoases']:9.1e}" if r["max_abs_du_vs_qpoases"] >= 0 else f"{'-':>9}"
        sp = r.get("single_pass", r)
        us = lambda v, w=8: f"{v:{w}.2f}" if v < 10 else f"{v:{w}.1f}"  # noqa: E731  [us]
        print(f"{r['dt']:6g} {r['impedance']:>9} {r['H']:4d} {r['backend']:>22} {us(r['median_us'])} "
              f"{us(r['p99_us'])} {us(r['max_us'])} {rat(r['median_ratio_to_qpoases'])} "
              f"{rat(r['p99_ratio_to_qpoases'])} | {us(sp['p99_us'], 16)} {us(sp['max_us'])} "
              f"{rat(sp['p99_ratio_to_qpoases'])} | {d} {r['active_fraction']:6.2f}"
              + (f" {r['rows']:5d} {r['max_iterations']:5d} {r['time_limit_steps']:5d}" if safety else ""))
    if not all(r.get("repeatable", True) for r in cpp):
        print("warning: the replays of the closed loop were not identical", file=sys.stderr)
    print("\ngrowth of the median with H (fitted exponent of median ~ H^k):")
    for k, v in fits.items():
        print(f"  {k:40s} k = {v:.2f}" if np.isfinite(v) else f"  {k:40s} (needs two or more horizons)")
    print(f"\nPython-to-Python, dt = 2 ms, the same QPs [us] ({a.scenario} scenario); 'ours' is the whole "
          "MPIC.update call")
    print(f"{'H':>4} {'solver':>17} {'median':>9} {'p99':>9} {'max':>9} {'med/ours':>9} {'|u-ours|':>9}")
    for r in py:
        if "error" in r:
            print(f"{r['H']:4d} {r['solver']:>17}  error: {r['error']}")
        elif r["solver"] == "binding_overhead":
            print(f"{r['H']:4d} {r['solver']:>17} {r['median_us']:9.1f}   (Python call minus the C++ update time)")
        else:
            print(f"{r['H']:4d} {r['solver']:>17} {r['median_us']:9.1f} {r['p99_us']:9.1f} {r['max_us']:9.1f} "
                  f"{r['median_ratio_to_ours']:9.2f} {r['max_abs_u_vs_ours']:9.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
