"""``mpic reproduce``: the paper's four experiments (section IV) in simulation.

    mpic reproduce [--out DIR] [--case NAME ...] [--quick] [--video]

Setup as in section IV-B: the simulated KUKA iiwa 14 on the table (MuJoCo plant,
encoder + filtered-velocity + F/T sensing), control at 500 Hz, impedance
M_v = diag(5,5,5,2,2,2), K_v = diag(300,300,50,500,500,500),
D_v = diag(77.5,77.5,31.6,63.2,63.2,63.2), MPIC horizon H = 5 with the input-rate box
-0.1 <= du <= 0.1.  The reference is a smooth polynomial closed path on the table plane,
2 cm below the table top (so the tool stays in contact), and a rigid bar lies across the
path (unmodelled disturbance).  The same path, start and obstacle are used for IC and MPIC.

Cases (each run under IC and MPIC):

* ``unconstrained``: only the du box (paper Fig. 2); MPIC is also run once with no limits
  at all, which must reproduce IC to numerical precision;
* ``position``: p_x >= -0.006 m (Fig. 3);
* ``velocity``: v_x <= 0.02 m/s and v_y <= 0.02 m/s (Fig. 4);
* ``input``: commanded a_y >= -0.4 m/s^2 (Fig. 5).

Outputs in DIR: ``<case>/ic.csv``, ``<case>/mpic.csv`` (columns of
:mod:`mpic.logs.log`), ``unconstrained/mpic_nolimits.csv``, ``figures/*.png|svg``,
``summary.json`` (per case: IC-vs-MPIC difference, constraint violations, identified
impedance, peak force and speed, acceptance checks) and ``report.md``.

``--quick`` runs the same experiments on a shortened path (the descent, the push into the
obstacle, the x-extremum with the position bound) for tests; figures are PNG only.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np


# the experiment is split by concept: the cases (setup), the metrics (and checks), the report;
# this module runs them and keeps their public names
from mpic.experiments.reproduce_cases import (APPROACH_HEIGHT, CASES, DELTA_U, DEPTH, DT,  # noqa: F401
                                              HORIZON, IDENT_EXTRA_SEEDS, IMPOSED, OBSTACLE,
                                              OBSTACLE_FRICTION, PAPER, PATH, QUICK_PATH,
                                              TASK_ORIGIN_XY, Bound, Case, PathSpec, build_model,
                                              build_spec, make_limits, make_mpic, make_reference)
from mpic.experiments.reproduce_metrics import (FORCE_RATE_CAUSE, _acceptance,  # noqa: F401
                                                _diagnostics, _diff_stats, _identify, _peaks,
                                                acceleration_agreement, bound_sliding,
                                                contact_quality)
from mpic.experiments.reproduce_report import _chatter_note, _f, make_figures, write_report  # noqa: F401

__all__ = ["CASES", "Case", "PATH", "OBSTACLE", "build_model", "make_reference", "make_limits",
           "run_case", "reproduce", "PAPER"]


def _run(controller, model, path: PathSpec, csv: Path | None, bar=None, seed: int = 0,
         video=None):
    """One closed-loop run; video: a mpic.sim.video.VideoRecorder (wraps the progress
    callback, closed after the run)."""
    from mpic.sim import Simulation
    every = 50

    def cb(sim, k):
        if bar is not None and (k + 1) % every == 0:
            bar.update(every)

    if video is not None:
        video.callback = cb
    sim = Simulation(controller, lambda s: make_reference(s.p0, path), model=model,
                     duration=path.duration, control_rate=1.0 / DT, horizon=HORIZON,
                     out=csv, callback=cb if video is None else video, seed=seed)
    w = time.perf_counter()
    if video is None:
        log = sim.run()
    else:
        try:
            video.open(sim)
            log = sim.run()
        finally:
            video.close()
    if bar is not None:
        bar.update(log.n % every)
    return log, time.perf_counter() - w


def run_case(case: Case, out: Path, path: PathSpec, model, progress: bool = True,
             extra_seeds: Sequence[int] = (), video_dir: Path | None = None) -> dict:
    """Run IC and MPIC (and, for ``unconstrained``, MPIC with no limits) of one case;
    write the CSVs and return the case summary.  extra_seeds: for ``unconstrained``,
    further IC runs with other sensor-noise seeds (identification spread, no CSV).
    video_dir: render the MPIC run to ``video_dir/<case>.mp4`` (mpic.sim.video)."""
    from tqdm import tqdm
    runs = [("ic", None), ("mpic", make_limits(case))]
    seeds = tuple(extra_seeds) if case.name == "unconstrained" else ()
    if case.name == "unconstrained":
        runs.append(("mpic_nolimits", make_limits(None, delta_u=None)))
    n = int(round(path.duration / DT))
    bar = tqdm(total=n * (len(runs) + len(seeds)), desc=f"{case.name:13s}", unit="step",
               disable=not progress, dynamic_ncols=True, leave=True)
    logs, walls = {}, {}
    seed_ident = {}
    try:
        for name, lim in runs:
            ctrl = "ic" if lim is None and name == "ic" else make_mpic(lim)
            rec = None
            if video_dir is not None and name == "mpic":
                from mpic.sim.video import VideoRecorder
                rec = VideoRecorder(Path(video_dir) / f"{case.name}.mp4", bounds=case.bounds,
                                    title=f"{case.title.split(':')[0]} ({case.name}): MPIC")
            logs[name], walls[name] = _run(ctrl, model, path, out / case.name / f"{name}.csv", bar,
                                           video=rec)
        for sd in seeds:
            lg, walls[f"ic_seed{sd}"] = _run("ic", model, path, None, bar, seed=sd)
            seed_ident[sd] = _identify(lg)
    finally:
        bar.close()
    ic, mp = logs["ic"], logs["mpic"]
    s = {"title": case.title, "bounds": [b.describe() for b in case.bounds],
         "duration_s": path.duration, "steps": ic.n,
         "wall_s": walls, "ic_vs_mpic_mm": _diff_stats(ic, mp)}
    if "mpic_nolimits" in logs:
        nl = logs["mpic_nolimits"]
        s["nolimits_vs_ic"] = {
            "max_abs_position_m": float(np.abs(nl.pose() - ic.pose()).max()),
            "max_abs_u": float(np.abs(nl.block("u") - ic.block("u")).max()),
        }
    viol = {}
    for b in case.bounds:
        viol[b.describe()] = {"ic": b.violation(ic), "mpic": b.violation(mp), "unit": case.unit}
    s["violation"] = viol
    hold = {}
    for b in case.bounds:
        if b.signal.startswith("p_"):
            # while the reference is well beyond the bound, how far MPIC stays from it
            ref = mp["pr" + b.signal[1:]]
            beyond = (ref < b.value - 2e-3) if b.kind == "min" else (ref > b.value + 2e-3)
            if beyond.any():
                gap = (mp[b.signal] - b.value) if b.kind == "min" else (b.value - mp[b.signal])
                g = gap[beyond]
                hold[b.describe()] = {"max_gap_mm": 1e3 * float(g.max()), "mean_gap_mm": 1e3 * float(g.mean()),
                                      "window_s": float(beyond.sum() * DT)}
    if hold:
        s["mpic_hold"] = hold
    s["identification"] = {"ic": _identify(ic), "mpic": _identify(mp)}
    if seed_ident:
        seed_ident = {0: s["identification"]["ic"], **seed_ident}
        spread = {"seeds": list(seed_ident)}
        for meth in ("plain_eq5", "force_rate"):
            spread[meth] = {}
            for ax in ("x", "y"):
                spread[meth][ax] = {}
                for k in ("M", "D", "K"):
                    e = np.array([seed_ident[sd][meth][ax]["err_pct"][k] for sd in seed_ident])
                    spread[meth][ax][k] = {"err_pct": e.tolist(), "mean_err_pct": float(e.mean()),
                                           "std_err_pct": float(e.std(ddof=1)) if len(e) > 1 else 0.0,
                                           "max_abs_err_pct": float(np.abs(e).max())}
        s["identification_seeds"] = spread
    if case.name == "unconstrained":
        s["contact"] = {"ic": contact_quality(ic), "mpic": contact_quality(mp)}
        s["acceleration_ic_vs_mpic"] = acceleration_agreement(ic, mp, 3.0, 5.0)
    slide = {}
    for b in case.bounds:
        if b.signal.startswith("p_"):
            r = bound_sliding(mp, b.signal, b.kind, b.value)
            if r is not None:
                slide[b.describe()] = r
    if slide:
        s["mpic_sliding"] = slide
    s["peaks"] = {"ic": _peaks(ic), "mpic": _peaks(mp)}
    st = mp["status"].astype(int)
    s["mpic_status_counts"] = {int(k): int(v) for k, v in zip(*np.unique(st, return_counts=True))}
    T = mp["solve_time"] * 1e6
    s["mpic_solve_time_us"] = {"median": float(np.median(T)), "p99": float(np.percentile(T, 99)),
                               "max": float(T.max())}
    s["acceptance"] = _acceptance(case, s, full_path=path != QUICK_PATH)
    diag = _diagnostics(case, s, full_path=path != QUICK_PATH)
    if diag:
        s["diagnostics"] = diag
    return s, logs


#: why the force-rate fit's mass is no acceptance check (docs/performance.md, Simulation fidelity)


def _case(name: str, out: Path, quick: bool, progress: bool, video_dir: Path | None, model=None):
    """Run one case and draw its figures: (case summary, figure stems). Runs in a worker process
    when the cases run in parallel (then it builds its own MuJoCo model)."""
    path = QUICK_PATH if quick else PATH
    model = build_model() if model is None else model
    s, logs = run_case(CASES[name], out, path, model, progress,
                       extra_seeds=() if quick else IDENT_EXTRA_SEEDS, video_dir=video_dir)
    if video_dir is not None:
        s["video"] = str((video_dir / f"{name}.mp4").relative_to(out))
    formats = ("png",) if quick else ("png", "svg")
    files = make_figures(name, logs, out / "figures", formats, dpi=90 if quick else 130)
    s["figures"] = [str(f.relative_to(out)) for f in files]
    return s, sorted({f.stem for f in files})


def reproduce(out: Path, cases: Sequence[str] = tuple(CASES), quick: bool = False,
              progress: bool = True, video: bool = False, jobs: int | None = None) -> dict:
    """Run the experiments; write CSVs, figures, summary.json and report.md; return the summary.
    video: also render the MPIC run of each case to ``out/videos/<case>.mp4``.  jobs: cases run in
    parallel worker processes (default: one per core, at most one per case; 1 = in this process;
    with ``video`` always 1).  Every run is seeded, so the logs do not depend on ``jobs``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    video_dir = None
    if video:
        video_dir = out / "videos"
        video_dir.mkdir(exist_ok=True)
    if jobs is None:
        jobs = min(len(cases), os.cpu_count() or 1)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs={jobs!r}: must be an integer >= 1")
    if video:
        jobs = 1
    path = QUICK_PATH if quick else PATH
    w0 = time.perf_counter()
    summary = {"setup": {
        "quick": quick, "dt": DT, "horizon": HORIZON, "delta_u": DELTA_U, "depth_m": DEPTH,
        "path": {"waypoints": [list(w) for w in path.waypoints], "durations": list(path.durations),
                 "duration": path.duration},
        "obstacle": {"center_task_xy": [round(OBSTACLE.center_xy[0] - TASK_ORIGIN_XY[0], 6),
                                        round(OBSTACLE.center_xy[1] - TASK_ORIGIN_XY[1], 6)],
                     "half_size": list(OBSTACLE.half_size), "yaw_deg": float(np.rad2deg(OBSTACLE.yaw)),
                     "friction": OBSTACLE_FRICTION},
        "impedance_xy": IMPOSED}, "paper": PAPER, "cases": {}}
    figures, results = {}, {}
    if jobs == 1:
        model = build_model()
        for name in cases:
            results[name] = _case(name, out, quick, progress, video_dir, model)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork")) as ex:
            futures = {name: ex.submit(_case, name, out, quick, False, None) for name in cases}
            for name in cases:
                results[name] = futures[name].result()
                if progress:
                    print(f"{name}: done ({time.perf_counter() - w0:.1f} s)", flush=True)
    for name in cases:
        summary["cases"][name], figures[name] = results[name]
    summary["setup"]["wall_s"] = time.perf_counter() - w0
    summary["setup"]["jobs"] = jobs
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    write_report(summary, out, figures)
    return summary
