"""What ``mpic simulate`` prints after a run: the bounds and how close the run came to them, the
meaning of an invalid-input status, the force feed-through hint, the variable impedance summary."""
from __future__ import annotations

import os

import numpy as np

from mpic import _core


HOLD_FLOOR = {"p": 1e-4, "v": 2e-4, "speed": 2e-4, "u": 1e-3, "du": 1e-6, "f": 0.05}
_UNITS = {"p": ("mm", 1e3), "v": ("mm/s", 1e3), "speed": ("mm/s", 1e3), "u": ("m/s^2", 1.0),
          "du": ("m/s^2", 1.0), "f": ("N", 1.0)}


def delta_u_bounds(limits) -> list:
    """The finite translational Δu box of ``limits`` as ("du_x", "min"|"max", value) triples
    (bounds on u_k - u_{k-1} [m/s^2 per step], eq. 25), for :func:`bound_report`."""
    if limits is None:
        return []
    lo, hi = np.asarray(limits.delta_u_min, float), np.asarray(limits.delta_u_max, float)
    out = []
    for i, ax in enumerate("xyz"):
        if np.isfinite(lo[i]):
            out.append((f"du_{ax}", "min", float(lo[i])))
        if np.isfinite(hi[i]):
            out.append((f"du_{ax}", "max", float(hi[i])))
    return out


def task_bounds(limits, speed_limits=None) -> list:
    """Every finite translational bound of ``limits`` (an mpic.Limits) as (signal, "min"|"max",
    value) triples for :class:`mpic.sim.video.VideoRecorder`: position (drawn as walls),
    velocity, the command u (acceleration bounds), and the speed limit |v| <= v_max. Empty
    without limits."""
    if limits is None:
        return []
    out = []
    for q, key in (("p", "position"), ("v", "velocity"), ("u", "acceleration")):
        lo, hi = np.asarray(getattr(limits, f"{key}_min"), float), np.asarray(getattr(limits, f"{key}_max"), float)
        for i, ax in enumerate("xyz"):
            if np.isfinite(lo[i]):
                out.append((f"{q}_{ax}", "min", float(lo[i])))
            if np.isfinite(hi[i]):
                out.append((f"{q}_{ax}", "max", float(hi[i])))
    if speed_limits is not None:
        out.append(("speed", "max", float(speed_limits.v_max)))
    return out


def bound_report(bounds, log, spring=None, force_max=None) -> list:
    """One row per bound: (name, largest value, held, excess, unit), values in display units.
    ``bounds`` as :func:`task_bounds`; ``spring``: the (n, 3) steady contact force [N] (the
    measured force through a 0.1 s running median, which is K_v (p_r - p) of the shaped
    reference at rest, without the impact peaks that force_max does not bound) checked against
    ``force_max`` (3 values, inf = none)."""
    rows = []
    for sig, kind, val in bounds:
        if sig == "speed":
            x = np.linalg.norm(log.block("v"), axis=1)
            q, name = "speed", "|v|"
        elif sig.startswith("du_"):
            q, name = "du", "du" + sig[2:]
            u = log["u" + sig[2:]]
            x = np.diff(u) if len(u) > 1 else np.zeros(0)
        else:
            q = sig.split("_")[0]
            x = log[sig]
            name = sig
        x = x[np.isfinite(x)]
        if not len(x):
            continue
        worst = float(x.min() if kind == "min" else x.max())
        viol = (val - worst) if kind == "min" else (worst - val)
        unit, scale = _UNITS[q]
        rows.append((f"{name} {'>=' if kind == 'min' else '<='} {val * scale:.4g} {unit}",
                     f"{'min' if kind == 'min' else 'max'} {worst * scale:.4g} {unit}",
                     viol <= HOLD_FLOOR[q], viol * scale, unit))
    if spring is not None and force_max is not None:
        for i, ax in enumerate("xyz"):
            if np.isfinite(force_max[i]):
                x = np.abs(spring[:, i])
                x = x[np.isfinite(x)]
                if len(x):
                    worst = float(x.max())
                    rows.append((f"|f_{ax}| (0.1 s median) <= {force_max[i]:.4g} N (force_max)",
                                 f"max {worst:.4g} N", worst - force_max[i] <= HOLD_FLOOR["f"],
                                 worst - force_max[i], "N"))
    return rows


def print_bound_report(runs: dict) -> None:
    """``runs``: {controller: rows of :func:`bound_report`}, same bounds in each: one line per
    bound, the controllers side by side."""
    names = [r[0] for r in next(iter(runs.values()))]
    if not names:
        return
    w = max(len(n) for n in names)
    print(f"bounds ({' | '.join(c.upper() for c in runs)}: largest value, and whether the bound "
          "held):")
    for j, n in enumerate(names):
        cells = []
        for ctrl, rows in runs.items():
            _, worst, held, viol, unit = rows[j]
            cells.append(f"{ctrl.upper():4s} {worst:<18s} " + ("held" if held else
                         f"EXCEEDED by {viol:.3g} {unit}"))
        print(f"  {n:<{w}s}  " + " | ".join(f"{c:<44s}" for c in cells).rstrip())


#: what the controller did in the steps of each status (include/mpic/control/status.hpp)
_STATUS_MEANING = {
    "infeasible": "the hard bounds could not all hold",
    "iteration_limit": "the solver hit its iteration cap: the clamped IC command",
    "invalid_input": "a non-finite or out-of-range input: the clamped IC command on the last "
                     "valid data",
    "solver_error": "the QP backend failed: the clamped IC command",
    "stale_input": "a stale or missing measurement: the braking command",
    "time_limit": "the time budget cut the solver short: the shifted plan or the clamped IC command",
}


def invalid_input_report(log) -> str | None:
    """One line when the controller reported other statuses than optimal / soft bounds relaxed:
    how many steps per status, and from when. None otherwise."""
    if not log.n or "status" not in log.columns:
        return None
    st = log["status"]
    ok = ~np.isfinite(st) | (st == 0) | (st == 1)
    if ok.all():
        return None
    parts = []
    for v in np.unique(st[~ok].astype(int)):
        idx = np.flatnonzero(st == v)
        try:
            name = _core.Status(int(v)).name.lower()
        except (ValueError, TypeError):
            name = f"status {int(v)}"
        parts.append(f"{len(idx)} steps {name} from t = {log.t[idx[0]]:.3f} s to "
                     f"{log.t[idx[-1]]:.3f} s" + (f" ({_STATUS_MEANING[name]})"
                                                  if name in _STATUS_MEANING else ""))
    return ("mpic simulate: warning: the controller did not solve every step: " + "; ".join(parts)
            + " (status column of the log)")


def feedthrough_hint(sim, log) -> str | None:
    """A one-line hint when MPIC's Δu box, without force_feedthrough, rate-limited the impedance
    law's answer to the measured force (eq. 6: Δu = -M_v^-1 Δf): the steps in which that answer
    exceeded twice the box on some axis (sensor noise stays far below it), when there are at
    least 10. None otherwise."""
    c = sim.controller
    settings = getattr(c, "settings", None)
    if settings is None or settings.force_feedthrough or not log.n:
        return None
    lim = c.limits
    box = np.minimum(-np.asarray(lim.delta_u_min, float), np.asarray(lim.delta_u_max, float))
    if not np.any(np.isfinite(box)):
        return None
    from mpic.experiments.sweep.metrics import force_answer
    answer = np.abs(force_answer(log, c.impedance.mass))
    n = int(np.count_nonzero((answer > 2.0 * box).any(axis=1)))
    if n < 10:   # a light touch: 20 ms of rate-limited answers at 500 Hz is the least reported
        return None
    return (f"note: in {n} steps the impedance law's answer to a force change (M_v^-1 df) exceeded "
            f"twice the delta_u box, which rate-limits it: contacts are hit harder than under IC "
            f"and may be bounced on. For tasks with contact set controller.force_feedthrough: true "
            f"(docs/theory.md, section 8.9).")


def _report_variable_impedance(task, sim, log, out_dir, out=None) -> None:
    """Summary line of the schedule / tank and, with --out, LOG_CONTROLLER_variable_impedance.png
    (one name per log and controller: an IC run does not overwrite the MPIC figure)."""
    vi = sim.variable_impedance
    ka = log.block("stiffness_applied")
    E = log["tank_energy"]
    line = (f"variable impedance: {vi.changes} changes; applied K x y z min "
            f"{' '.join(f'{x:.0f}' for x in ka.min(axis=0))}, max "
            f"{' '.join(f'{x:.0f}' for x in ka.max(axis=0))} N/m")
    if task.tank is not None:
        line += (f"; tank {E[0]:.4g} -> {E[-1]:.4g} J (min {np.nanmin(E):.4g}, energy_min "
                 f"{task.tank.energy_min:g}), limited in {vi.limited_steps} steps")
    if out_dir is not None:
        from mpic.experiments import figures as plots
        s = task.impedance.schedule
        th = rel = None
        if s is not None and s.type == "contact":
            th = s.force_threshold
            rel = th if s.release_threshold is None else s.release_threshold
        fig = plots.variable_impedance_figure(
            log, energy_min=None if task.tank is None else task.tank.energy_min,
            energy_max=None if task.tank is None else task.tank.cap, force_threshold=th,
            release_threshold=rel,
            title=f"{task.name or 'task'}: online variable impedance ({sim.kind.upper()})")
        stem = os.path.splitext(os.path.basename(out))[0] if out else (task.name or "task")
        path = plots.save(fig, os.path.join(out_dir, f"{stem}_{sim.kind}_variable_impedance"),
                          formats=("png",))[0]
        line += f"; figure: {path}"
    print(line)


#: the built-in task's MPIC bound: |v_x|, |v_y| <= 0.15 m/s (soft), below the path's 0.19 m/s peak
