"""The metrics of one run, from its task, its Simulation and its log (one flat dict of floats).

* ``track_err_max``, ``track_err_rms`` [m]: |p - p_r| over x y z;
* ``viol_<bound>_<axis>`` for every finite entry of the task's limits (``mpic.Limits`` of
  :meth:`TaskConfig.make_limits`): position / velocity / acceleration (the commanded u) min
  and max, delta_u (the change of u per step, plus M_v^-1 times that of f with
  ``force_feedthrough``), force_max (the spring force |K (p_r - p)|)
  and the speed polytope (``viol_speed``, rows of velocity_directions); > 0 = violated, in
  the bound's SI unit; ``viol_max`` = the largest of them (NaN for IC or a task without bounds);
* ``slide_position_<min|max>_<axis>`` [m]: for each position bound, the largest distance from
  the bound while the reference lies more than 2 mm beyond it, from the first time the tool
  came within 0.5 mm (:func:`mpic.experiments.reproduce.bound_sliding`): small = it slides along the
  bound, large = it rebounds; NaN = never reached;
* ``force_peak`` [N]: max |f_xyz|;
* ``time_<status>`` [s]: time in each controller status (mpic.Status names, lower case);
* ``update_p99_us`` [us]: 99th percentile of the controller update time (log ``solve_time``);
* ``ident_{M,D,K}_<axis>``: the plain eq. 5 fit (mpic.experiments.identify, 5 Hz zero-phase, no force
  rate regressor: the paper's Table I fit) on the axes asked for.
"""
from __future__ import annotations

import numpy as np

__all__ = ["STATUS_NAMES", "run_metrics", "METRIC_PREFIXES", "force_answer"]

_AX = ("x", "y", "z", "rx", "ry", "rz")
#: log columns of the 6 task axes, per signal
_COLS = {"p": ("p_x", "p_y", "p_z", "o_x", "o_y", "o_z"),
         "v": ("v_x", "v_y", "v_z", "w_x", "w_y", "w_z"),
         "u": ("u_x", "u_y", "u_z", "u_rx", "u_ry", "u_rz")}
METRIC_PREFIXES = ("track_err", "viol_", "force_peak", "time_", "update_p99", "ident_")


def _status_names() -> dict:
    from mpic import _core
    return {int(v.value): n.lower() for n, v in _core.Status.__members__.items()}


STATUS_NAMES = None


def run_metrics(task, sim, log, identify_axes=()) -> dict:
    global STATUS_NAMES
    if STATUS_NAMES is None:
        STATUS_NAMES = _status_names()
    out = {}
    P, PR = log.block("p"), log.block("pr")
    e = np.linalg.norm(P - PR, axis=1)
    out["track_err_max"] = float(e.max()) if log.n else float("nan")
    out["track_err_rms"] = float(np.sqrt(np.mean(e ** 2))) if log.n else float("nan")
    out.update(bound_violations(task, sim, log))
    F = log.block("f")
    out["force_peak"] = float(np.linalg.norm(F, axis=1).max()) if log.n else float("nan")
    st = log["status"]
    for v, name in sorted(STATUS_NAMES.items()):
        out[f"time_{name}"] = float(np.count_nonzero(st == v)) * sim.dt
    ts = log["solve_time"]
    ts = ts[np.isfinite(ts)]
    out["update_p99_us"] = float(np.percentile(ts, 99) * 1e6) if len(ts) else float("nan")
    if identify_axes:
        from mpic.experiments.identify import identify_log
        est = identify_log(log, tuple(identify_axes), force_rate=(), lowpass_hz=5.0)
        for ax, a in est.items():
            out[f"ident_M_{ax}"], out[f"ident_D_{ax}"], out[f"ident_K_{ax}"] = float(a.M), float(a.D), float(a.K)
    return out


def force_answer(log, mass) -> np.ndarray:
    """(n, 6): per step, the impedance law's answer to the change of the logged wrench,
    -M_v^-1 (f_k - f_{k-1}) (eq. 6; 0 at the first step). mass: M_v, 6 values or 6 x 6."""
    F = np.column_stack([log[c] for c in ("f_x", "f_y", "f_z", "m_x", "m_y", "m_z")])
    dF = np.diff(F, axis=0, prepend=F[:1])
    M = np.asarray(mass, float)
    return -np.linalg.solve(M if M.ndim == 2 else np.diag(M), dF.T).T


def bound_violations(task, sim, log) -> dict:
    """``viol_*`` of every finite bound of the task's limits, and ``viol_max``."""
    out = {}
    if task.controller.type != "mpic":
        lim = None
    else:
        lim = task.make_limits(sim.dt, sim.p0) if task.limits.position_frame == "start" \
            else task.make_limits(sim.dt)
    if lim is None or not log.n:
        out["viol_max"] = float("nan")
        return out
    slides = {}

    def sig(kind, i):
        c = _COLS[kind][i]
        return log[c]

    for name, kind in (("position", "p"), ("velocity", "v"), ("acceleration", "u")):
        for side in ("min", "max"):
            b = np.asarray(getattr(lim, f"{name}_{side}"), float)
            for i in range(6):
                if np.isfinite(b[i]):
                    x = sig(kind, i)
                    out[f"viol_{name}_{side}_{_AX[i]}"] = float((b[i] - x).max() if side == "min"
                                                                else (x - b[i]).max())
    # sliding along a position bound (mpic.experiments.reproduce.bound_sliding): the largest distance from
    # the bound while the reference lies > 2 mm beyond it, from the first sample within 0.5 mm;
    # a rebound off the bound shows as a large distance (NaN: the bound was never reached)
    from mpic.experiments.reproduce import bound_sliding
    for side in ("min", "max"):
        b = np.asarray(getattr(lim, f"position_{side}"), float)
        for i in range(3):
            if np.isfinite(b[i]):
                r = bound_sliding(log, _COLS["p"][i], side, float(b[i]))
                slides[f"slide_position_{side}_{_AX[i]}"] = (float("nan") if r is None
                                                             else r["max_distance_mm"] * 1e-3)
    U = np.column_stack([log[c] for c in _COLS["u"]])
    dU = np.diff(np.vstack([np.zeros((1, 6)), U]), axis=0)
    if getattr(task.controller, "force_feedthrough", None):
        # the box bounds du + M_v^-1 df there (MpicSettings.force_feedthrough; its stop at the
        # acceleration bounds and its withheld steps are not modelled here)
        dU = dU - force_answer(log, task.impedance_dict()["mass"])
    for side in ("min", "max"):
        b = np.asarray(getattr(lim, f"delta_u_{side}"), float)
        for i in range(6):
            if np.isfinite(b[i]):
                out[f"viol_delta_u_{side}_{_AX[i]}"] = float((b[i] - dU[:, i]).max() if side == "min"
                                                             else (dU[:, i] - b[i]).max())
    fmax = np.asarray(lim.force_max, float)
    if np.any(np.isfinite(fmax[:3])):
        K = np.asarray(task.impedance_dict()["stiffness"], float)
        K3 = K[:3, :3] if K.ndim == 2 else np.diag(K[:3])
        Fs = np.abs((log.block("pr") - log.block("p")) @ K3.T)
        for i in range(3):
            if np.isfinite(fmax[i]):
                out[f"viol_force_max_{_AX[i]}"] = float((Fs[:, i] - fmax[i]).max())
    D = np.asarray(lim.velocity_directions, float)
    if D.size:
        bmax = np.asarray(lim.velocity_direction_max, float).reshape(-1)
        V = np.column_stack([log[c] for c in _COLS["v"]])
        out["viol_speed"] = float((V[:, :D.shape[1]] @ D.T - bmax).max())
    vals = [v for k, v in out.items()]
    out["viol_max"] = float(max(vals)) if vals else float("nan")
    out.update(slides)
    return out
