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
  in the same C++ run and DAQP and PIQP on the same QPs from Python. ``--budget US[,US...]`` sets
  our solver's ``max_solve_time`` (the first value) in that table, and adds the closed loops of
  the time-budget issue, one per budget, each controller driving its own loop: H = 20,
  dt = 2 ms, 0.3 m at 0.5 Hz per axis, a 40 N push at t = 1-1.3 s, 3,000 steps; ours and qpOASES
  with the same limit as its own ``cputime``, with the cut count, the peak speed and the cost of
  the cut path (every solve cut at once) beside the full solve.
* Python peers solve the very same QPs (``MPIC.problem.qp``) and are timed Python-to-Python
  against our binding's ``update`` call; the binding's own overhead per call is printed.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import tempfile
import time
from typing import Sequence

import numpy as np

from mpic import paper


def _bench_exe() -> str:
    from mpic import _core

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
    from mpic.safety import reduced_speed_limits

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
    from mpic.safety import reduced_speed_limits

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
    # the QP the peers solve: speed rows weighed by w1 like the others (soft_speed_first off)
    ctrl = mpic.MPIC(imp, dt=dt, horizon=H, limits=lim, soft_speed_first=False)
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


def run_online(repeat: int) -> int:
    """``mpic bench --scenario online``: the C++ driver bench_online prints its own table."""
    exe = _bench_exe() + "_online"
    if not os.path.exists(exe):
        raise FileNotFoundError(f"{exe} is not installed (build with MPIC_BUILD_BENCHMARKS)")
    return subprocess.run([exe, "--repeat", str(repeat)]).returncode


def run_benchmark(scenario: str, horizons, dts, steps: int, repeat: int, budget, peer_horizons,
                  peer_steps: int, peers, rt_priority: int = 0, cpu: int | None = None) -> dict:
    """The C++ closed loop (bench_qp: ours against qpOASES at every H and dt) and the Python peers
    on the same QPs: the document ``mpic bench --json`` prints (machine, cpp rows, growth
    exponents, python rows).  budget: max_solve_time [us], a list of them (the safety scenario's
    closed loops, ``budget_loop`` rows) or None.  rt_priority: the C++ runs under SCHED_FIFO at
    this priority with mlockall (0 = off); cpu: the CPU they pin themselves to (default 1)."""
    budgets = None if budget is None else ([float(b) for b in budget] if isinstance(budget, (list, tuple))
                                           else [float(budget)])
    exe = _bench_exe()
    if not os.path.isfile(exe):
        raise FileNotFoundError(f"the C++ benchmark {exe} is missing (reinstall the package)")
    cmd = [exe, "--horizons", ",".join(map(str, horizons)), "--dts", ",".join(map(str, dts)),
           "--steps", str(steps), "--repeat", str(repeat)]
    if budgets:
        cmd += ["--budget", repr(budgets[0])]
    if rt_priority:
        cmd += ["--rt-priority", str(int(rt_priority))]
    if cpu is not None:
        cmd += ["--cpu", str(int(cpu))]
    with tempfile.TemporaryDirectory() as tmp:
        if scenario == "safety":
            poly = os.path.join(tmp, "polytope.txt")
            write_polytope(poly)
            cmd += ["--scenario", "safety", "--polytope", poly]
            if budgets:
                cmd += ["--budget-loop", ",".join(repr(b) for b in budgets)]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    lines = [json.loads(line) for line in out.splitlines() if line.strip()]
    loops = [ln["budget_loop"] for ln in lines if "budget_loop" in ln]
    lines = [ln for ln in lines if "budget_loop" not in ln]
    machine = lines[0]["machine"]
    machine.update(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                   cpus=os.cpu_count())
    cpp = lines[1:]
    fits = {}
    for key in sorted({(r["dt"], r["impedance"], r["backend"]) for r in cpp}):
        rows = sorted((r for r in cpp if (r["dt"], r["impedance"], r["backend"]) == key), key=lambda r: r["H"])
        fits["%g/%s/%s" % key] = _fit_exponent([r["H"] for r in rows], [r["median_us"] for r in rows])
    py = []
    for H in peer_horizons:
        res, overhead = python_peers(H, 0.002, peer_steps, peers, scenario)
        base = _stats(res["ours"]["times"])
        for name, r in res.items():
            if r.get("error") or not r["times"]:
                py.append({"H": H, "solver": name, "error": r.get("error") or "no timings"})
                continue
            st = _stats(r["times"])
            py.append({"H": H, "solver": name, "median_us": st[0], "p99_us": st[1], "max_us": st[2],
                       "median_ratio_to_ours": st[0] / base[0], "max_abs_u_vs_ours": r["maxdiff"]})
        py.append({"H": H, "solver": "binding_overhead", "median_us": overhead})
    return {"machine": machine, "scenario": scenario, "budget_us": budgets, "cpp": cpp,
            "growth_exponent": fits, "python": py, "budget_loop": loops}
