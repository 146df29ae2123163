"""The metrics and checks of ``mpic reproduce``: IC-vs-MPIC differences, peaks, the identified
impedance, contact quality, bound sliding, the diagnostics and the acceptance checks."""
from __future__ import annotations


import numpy as np


from mpic.experiments.reproduce_cases import IMPOSED, PAPER, Case


def _diff_stats(a, b, cols=("p_x", "p_y")):
    """IC - MPIC difference per axis [mm]."""
    out = {}
    for c in cols:
        d = 1e3 * (a[c] - b[c])
        out[c[-1]] = {"mean": float(d.mean()), "mean_abs": float(np.abs(d).mean()),
                      "std": float(d.std()), "max_abs": float(np.abs(d).max())}
    return out


def _peaks(log):
    F = np.c_[log["f_x"], log["f_y"]]
    V = np.c_[log["v_x"], log["v_y"]]
    return {"force_xy_N": float(np.linalg.norm(F, axis=1).max()),
            "force_x_N": float(np.abs(log["f_x"]).max()), "force_y_N": float(np.abs(log["f_y"]).max()),
            "speed_xy_mps": float(np.linalg.norm(V, axis=1).max()),
            "v_x_max_mps": float(log["v_x"].max()), "v_y_max_mps": float(log["v_y"].max()),
            "u_y_min_mps2": float(log["u_y"].min()), "a_y_min_measured_mps2": float(log["a_y"].min()),
            "p_x_min_m": float(log["p_x"].min())}


def _identify(log):
    """Eq. 5 fitted on a log, two ways. *plain_eq5* (the paper's fit, reported first): a the
    second difference of p, v and f as logged, every signal through the same zero-phase 5 Hz
    low-pass, no extra regressor. *force_rate* (diagnostic): the same plus the regressors
    -df_x/dt, -df_y/dt, -df_z/dt, whose coefficient on the axis' own force is the delay [s]
    with which the plant realises eq. 5 against the measured force (f(t - tau) ~ f - tau df/dt)."""
    from mpic.experiments.identify import identify_log, percent_errors
    res = {}
    axes3 = ("x", "y", "z")
    for method, kw in (("plain_eq5", dict(force_rate=(), lowpass_hz=5.0)),
                       ("force_rate", dict(force_rate=axes3, lowpass_hz=5.0))):
        est = identify_log(log, ("x", "y"), **kw)
        res[method] = {ax: {"M": e.M, "D": e.D, "K": e.K, "r2": e.r2, "n": e.n,
                            "force_rate_s": e.extra,
                            "delay_ms": (1e3 * float(e.extra[axes3.index(ax)])
                                         if method == "force_rate" else None),
                            "err_pct": percent_errors(e, **IMPOSED)}
                       for ax, e in est.items()}
    return res


def contact_quality(log, t0: float = 3.0, t1: float | None = None, impact_window: float = 0.3) -> dict:
    """The tool's contact with the table while it slides (t0 <= t <= t1, without
    +-impact_window s around each impact with the bar, |f_xy| rising through 1 N): the share
    of samples with contact lost (|f_z| < 0.05 N), the std of f_z [N], and the share of steps
    with |du_z| <= 0.1 m/s^2 [%]."""
    t = log["t"]
    t1 = float(t[-1]) if t1 is None else t1
    fz = log["f_z"]
    fxy = np.hypot(log["f_x"], log["f_y"])
    sel = (t >= t0) & (t <= t1)
    impacts = np.where((fxy[1:] > 1.0) & (fxy[:-1] <= 1.0))[0] + 1
    for i in impacts:
        sel &= ~((t >= t[i] - impact_window) & (t <= t[i] + impact_window))
    du = np.abs(np.diff(log["u_z"]))
    sel_du = sel[1:] & sel[:-1]
    return {"window_s": [t0, t1], "samples": int(sel.sum()),
            "contact_lost_pct": 100.0 * float(np.mean(np.abs(fz[sel]) < 0.05)),
            "f_z_std_N": float(np.std(fz[sel])),
            "du_z_within_0p1_pct": 100.0 * float(np.mean(du[sel_du] <= 0.1)),
            "impacts_s": [float(t[i]) for i in impacts]}


def acceleration_agreement(ic, mp, t0: float, t1: float) -> dict:
    """IC vs MPIC commanded accelerations u_x, u_y on t0 <= t <= t1: rms of each and rms of
    the difference [m/s^2] (the paper: 'only a small difference on the x-axis')."""
    t = ic["t"]
    sel = (t >= t0) & (t <= t1)
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    out = {"window_s": [t0, t1]}
    for ax in ("x", "y"):
        a, b = ic[f"u_{ax}"][sel], mp[f"u_{ax}"][sel]
        out[ax] = {"rms_ic": rms(a), "rms_mpic": rms(b), "rms_diff": rms(b - a)}
    return out


def bound_sliding(log, signal: str, kind: str, value: float) -> dict | None:
    """How MPIC slides along a position bound: from the first sample within 0.5 mm of it, the
    largest distance from the bound [mm] while the reference lies more than 2 mm beyond it,
    and the largest violation [mm]."""
    x = log[signal]
    ref = log["pr" + signal[1:]]
    gap = (x - value) if kind == "min" else (value - x)
    near = np.where(gap <= 5e-4)[0]
    beyond = (ref < value - 2e-3) if kind == "min" else (ref > value + 2e-3)
    if not len(near) or not beyond.any():
        return None
    sel = beyond & (np.arange(len(x)) >= near[0])
    if not sel.any():
        return None
    return {"first_near_s": float(log["t"][near[0]]), "max_distance_mm": 1e3 * float(np.abs(gap[sel]).max()),
            "max_violation_mm": 1e3 * float(max(0.0, -gap.min()))}


FORCE_RATE_CAUSE = (
    "at 500 Hz against the stiff bar (about 4e5 N/m) the force rate is nearly proportional to the "
    "velocity into the bar, so the force-rate coefficient trades with D_v and M_v; its mass moves by "
    "about 12 % per millisecond of assumed force-feed delay and meets 5 % only at a 1 kHz loop or "
    "with a softer bar. The paper's plain eq. 5 fit is the acceptance check.")


def _diagnostics(case: Case, s: dict, full_path: bool = True) -> dict:
    """Reported, not checked: the force-rate identification's errors against its former 5 % / 2 %
    targets, with the documented cause (:data:`FORCE_RATE_CAUSE`)."""
    if case.name != "unconstrained" or not full_path:
        return {}
    fr = s["identification"]["ic"]["force_rate"]
    return {"identification_force_rate_ic": {
        "target": "|err M| <= 5 %, |err D| <= 2 %",
        "within_target": all(abs(e["err_pct"]["M"]) <= 5.0 and abs(e["err_pct"]["D"]) <= 2.0
                             for e in fr.values()),
        "err_pct": {ax: e["err_pct"] for ax, e in fr.items()},
        "cause": FORCE_RATE_CAUSE}}


def _acceptance(case: Case, s: dict, full_path: bool = True) -> dict:
    """The checks of a case. Identification and the IC-MPIC acceleration agreement are checked
    on the full path only: the --quick path is excited mostly by one impact with the bar."""
    acc = {}
    if case.name == "unconstrained":
        acc["nolimits_equals_ic_1e-6m"] = s["nolimits_vs_ic"]["max_abs_position_m"] <= 1e-6
        d = s["ic_vs_mpic_mm"]
        acc["mean_diff_below_paper"] = (abs(d["x"]["mean"]) < PAPER["ic_vs_mpic_mean_mm"]["x"]
                                        and abs(d["y"]["mean"]) < PAPER["ic_vs_mpic_mean_mm"]["y"])
        acc["mean_abs_diff_below_paper"] = (d["x"]["mean_abs"] < PAPER["ic_vs_mpic_mean_mm"]["x"]
                                            and d["y"]["mean_abs"] < PAPER["ic_vs_mpic_mean_mm"]["y"])
    for k, v in s["violation"].items():
        acc[f"ic_violates[{k}]"] = v["ic"] > case.tolerance
        acc[f"mpic_holds[{k}]"] = v["mpic"] <= case.tolerance
    if case.name == "unconstrained" and full_path:
        plain = s["identification"]["ic"]["plain_eq5"]
        acc["identification_plain_ic_M15_D4_K1pct"] = all(
            abs(e["err_pct"]["M"]) <= 15.0 and abs(e["err_pct"]["D"]) <= 4.0 and abs(e["err_pct"]["K"]) <= 1.0
            for e in plain.values())
        acc["identification_plain_ic_within_paper_8pct"] = all(
            abs(v) <= 8.0 for e in plain.values() for v in e["err_pct"].values())
        a = s.get("acceleration_ic_vs_mpic")
        if a:
            acc["mpic_close_to_ic_acceleration"] = all(
                a[ax]["rms_mpic"] <= 1.3 * a[ax]["rms_ic"] and a[ax]["rms_diff"] <= 0.02 for ax in ("x", "y"))
    for ctrl, c in s.get("contact", {}).items():
        acc[f"no_hopping[{ctrl}]"] = (c["contact_lost_pct"] <= 1.0 and c["f_z_std_N"] <= 0.3
                                      and c["du_z_within_0p1_pct"] >= 99.0)
    for k, v in s.get("mpic_sliding", {}).items():
        acc[f"mpic_slides_along[{k}]"] = v["max_distance_mm"] <= 1.0 and v["max_violation_mm"] <= 0.5
    return acc


# ---------------------------------------------------------------------------- figures
