"""Identification of the realised impedance from logged data (paper, Table I).

The desired behaviour, eq. (5), per task axis (diagonal impedance):

    M (a_r - a) + D (v_r - v) + K (p_r - p) = f

with f the force the end effector exerts on the environment.  It is linear in the
unknowns (M, D, K), so one axis is a linear least-squares problem

    [a_r - a, v_r - v, p_r - p] [M D K]^T = f

over the samples of a log.  :func:`identify_axis` solves it for given arrays,
:func:`identify_log` takes a :class:`mpic.logs.log.SimLog` (or a CSV path) and chooses the
signals:

* p, v, f: as logged (what the controller saw: encoders + FK, filtered velocity,
  filtered F/T wrench);
* a: the realised acceleration, by default the zero-phase second difference of the
  logged position (``acceleration="position"``); alternatives are the time derivative
  of the logged velocity (``"velocity"``), the logged causal estimate (``"logged"``,
  lags) or the commanded input (``"command"``; with that choice IC data reproduce eq. 6
  exactly, so it checks the controller, not the plant);
* all signals through the same zero-phase low-pass (default 5 Hz), which removes
  contact chatter and difference noise but keeps the linear relation;
* force-rate regressors (default on): in rigid contact the filtered F/T force lags the
  true one and the plant does not realise eq. 5 with the measured force; the lag term
  is linear in df/dt and is fitted along (see :func:`identify_log`).

Velocity: the filtered estimate the controller used is the right one here (the
realised law is relative to it); the true velocity (difference of p) lags it by the
filter delay tau_v, which shows up as a mass error of about -D tau_v.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, asdict

import numpy as np

__all__ = ["AxisEstimate", "identifiability", "identify_axis", "identify_log", "percent_errors",
           "second_difference", "central_difference", "contact_free_mask", "lowpass"]

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class AxisEstimate:
    """Least-squares estimate for one axis."""
    M: float            # [kg]
    D: float            # [Ns/m]
    K: float            # [N/m]
    bias: float         # [N] constant force offset (0 unless fitted)
    rms_residual: float  # [N]
    r2: float           # fraction of var(f) explained
    n: int              # samples used
    extra: list = None  # coefficients of the extra regressors (force rate: c [s])
    cond: float = float("nan")      # condition number of the column-scaled regressor
    f_std: float = float("nan")     # [N] std of f over the samples used (the excitation)
    se: list = None     # standard errors of M, D, K (residual-based, for correlated samples)
    method: str = ""    # "plain eq. 5" or "eq. 5 + force-rate regressors"

    def as_dict(self) -> dict:
        return asdict(self)


def identify_axis(pr, vr, ar, p, v, a, f, mask=None, fit_bias: bool = False,
                  extra=(), correlation: float = 1.0) -> AxisEstimate:
    """Solve M (ar - a) + D (vr - v) + K (pr - p) (+ b) (+ c * extra) = f in the
    least-squares sense.

    All inputs are 1-D arrays of equal length (SI units); mask: optional boolean array
    selecting the samples used; fit_bias: also fit a constant force offset b; extra:
    further regressor columns (e.g. the force rate), coefficients in ``AxisEstimate.extra``.
    correlation: samples per independent sample of the residual (>= 1; a low-pass at f_c
    correlates about 1 / (2 f_c dt) samples), which scales the standard errors ``se``.
    """
    cols = [np.asarray(x, float).reshape(-1) for x in (ar, a, vr, v, pr, p, f)]
    n = len(cols[0])
    if any(len(c) != n for c in cols):
        raise ValueError("identify_axis: all arrays must have the same length")
    ar, a, vr, v, pr, p, f = cols
    sel = np.isfinite(np.c_[ar, a, vr, v, pr, p, f]).all(axis=1)
    if mask is not None:
        mask = np.asarray(mask, bool).reshape(-1)
        if len(mask) != n:
            raise ValueError(f"mask: length {len(mask)}, expected {n}")
        sel &= mask
    E = [np.asarray(e, float).reshape(-1) for e in extra]
    if any(len(e) != n for e in E):
        raise ValueError("identify_axis: extra regressors must have the same length")
    A = np.c_[tuple([ar - a, vr - v, pr - p] + E)][sel]
    ne = len(E)
    if fit_bias:
        A = np.c_[A, np.ones(len(A))]
    y = f[sel]
    if len(y) < A.shape[1]:
        raise ValueError(f"identify_axis: {len(y)} usable samples, need at least {A.shape[1]}")
    # column scaling for conditioning (accelerations ~1, positions ~1e-2)
    s = np.linalg.norm(A, axis=0)
    used = s > 0                    # an all-zero regressor (e.g. a force axis never loaded)
    s[~used] = 1.0
    As = A / s
    theta, *_ = np.linalg.lstsq(As, y, rcond=None)
    sv = np.linalg.svd(As[:, used], compute_uv=False) if used.any() else np.zeros(1)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    theta = theta / s
    r = y - A @ theta
    var = float(np.var(y))
    r2 = 1.0 - float(np.mean(r ** 2)) / var if var > 0 else float("nan")
    # standard errors: sigma^2 (A^T A)^-1, sigma^2 from the residual, inflated by the
    # residual's correlation length (filtered samples are not independent)
    dof = max(len(y) - A.shape[1], 1)
    sigma2 = float(r @ r) / dof * max(float(correlation), 1.0)
    try:
        cov = np.linalg.pinv(As.T @ As) * sigma2       # pinv: a zero column gets variance 0
        se = [float(np.sqrt(max(cov[i, i], 0.0)) / s[i]) for i in range(3)]
    except np.linalg.LinAlgError:
        se = [float("inf")] * 3
    return AxisEstimate(M=float(theta[0]), D=float(theta[1]), K=float(theta[2]),
                        bias=float(theta[3 + ne]) if fit_bias else 0.0,
                        extra=[float(x) for x in theta[3:3 + ne]],
                        rms_residual=float(np.sqrt(np.mean(r ** 2))), r2=r2, n=int(len(y)),
                        cond=cond, f_std=float(np.std(y)), se=se,
                        method="plain eq. 5" if ne == 0 else "eq. 5 + force-rate regressors")


#: defaults of :func:`identifiability`
MIN_FORCE_STD = 0.5     # [N]: the force must vary well above F/T noise (~0.01-0.1 N)
MAX_COND = 1e3          # condition number of the column-scaled regressor
MAX_REL_SE = 0.25       # largest standard error relative to the estimate


def identifiability(est: AxisEstimate, min_force_std: float = MIN_FORCE_STD,
                    max_cond: float = MAX_COND, max_rel_se: float = MAX_REL_SE) -> list:
    """Why the data do not identify the impedance of one axis (empty: identified): too little
    force excitation (std of f), an ill-conditioned regressor, a non-positive (unphysical) M,
    D or K, or a standard error above ``max_rel_se`` of an estimate."""
    why = []
    if not est.f_std >= min_force_std:
        why.append(f"force excitation too small (std of f {est.f_std:.3g} N < {min_force_std:g} N: "
                   "free motion or a short cut; the data need contact forces that change)")
    if not est.cond <= max_cond:
        why.append(f"regressor ill-conditioned (condition number {est.cond:.3g} > {max_cond:g}: "
                   "the tracking errors of a, v and p do not vary independently)")
    for name, val, unit in (("M", est.M, "kg"), ("D", est.D, "Ns/m"), ("K", est.K, "N/m")):
        if not val > 0:
            why.append(f"{name} = {val:.4g} {unit} is not physical (must be > 0)")
    if est.se is not None:
        for name, val, se in zip("MDK", (est.M, est.D, est.K), est.se):
            if val > 0 and not se <= max_rel_se * val:
                why.append(f"{name} uncertain (standard error {se:.3g}, {100 * se / val:.0f} % of "
                           f"the estimate > {100 * max_rel_se:.0f} %)")
    return why


def central_difference(x, dt):
    """Zero-phase first derivative (central difference, one-sided at the ends)."""
    return np.gradient(np.asarray(x, float), dt, axis=0)


def second_difference(x, dt):
    """Zero-phase second derivative (x[k+1] - 2 x[k] + x[k-1]) / dt^2, ends copied."""
    x = np.asarray(x, float)
    a = np.empty_like(x)
    a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt ** 2
    a[0], a[-1] = a[1], a[-2]
    return a


def _smooth(x, window: int):
    """Centred moving average over ``window`` samples (odd; 1 = none)."""
    if window <= 1:
        return x
    if window % 2 == 0:
        window += 1
    k = np.ones(window) / window
    pad = window // 2
    xp = np.pad(x, (pad, pad), mode="edge")
    return np.convolve(xp, k, mode="valid")


def contact_free_mask(log, threshold: float = 0.5, axes=("x", "y"), margin_s: float = 0.1):
    """True where the in-plane measured force stays below ``threshold`` [N] for
    ``margin_s`` seconds either side (samples away from obstacle contact)."""
    F = np.c_[[log[f"f_{ax}"] for ax in axes]].T
    fn = np.linalg.norm(F, axis=1)
    t = log.t
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    w = max(1, int(round(margin_s / dt)))
    bad = (fn > threshold).astype(float)
    spread = np.convolve(bad, np.ones(2 * w + 1), mode="same") > 0
    return ~spread


def lowpass(x, cutoff_hz: float, dt: float, order: int = 2):
    """Zero-phase Butterworth low-pass (forward-backward, so no delay is introduced and
    the linear relation eq. 5 between the filtered signals is preserved)."""
    from scipy.signal import butter, filtfilt
    x = np.asarray(x, float)
    wn = 2.0 * cutoff_hz * dt
    if not 0 < wn < 1:
        raise ValueError(f"cutoff_hz={cutoff_hz!r}: must be in (0, {0.5 / dt:g}) Hz")
    b, a = butter(order, wn)
    padlen = min(3 * max(len(a), len(b)), len(x) - 1)
    return filtfilt(b, a, x, padlen=padlen)


def identify_log(log, axes=("x", "y"), *, acceleration: str = "position",
                 velocity: str = "logged", lowpass_hz: float | None = 5.0,
                 force_rate=("x", "y", "z"), smooth: int = 1, mask=None,
                 t_min: float | None = None, t_max: float | None = None,
                 fit_bias: bool = False) -> dict:
    """Identify (M, D, K) per axis from a :class:`~mpic.logs.log.SimLog` or CSV path.

    acceleration: "position" (second difference of p, default: the realised
    acceleration), "velocity" (central difference of v), "logged" (column a_*, a causal
    estimate that lags), "command" (column u_*: reproduces the control law, not the plant).
    velocity: "logged" (the filtered estimate the controller used) or "position"
    (central difference of p).
    lowpass_hz: zero-phase low-pass applied to every regressor and to f (None = off).
    It removes contact chatter and difference noise without biasing the fit.
    force_rate: axes whose force rate -df_j/dt (backward difference) is added as a
    regressor (default all three force axes; True = the identified axis only; None or
    () = plain eq. 5).  The coefficients [s] absorb the lag of the filtered F/T wrench in
    the loop: with the exact linearization the plant gives
    a = u + Lambda^-1 (f_ff - f_true), and a first-order sensor filter of time constant
    tau gives f_true - f_ff ~ tau df/dt, so the realised law is
    M (a_r - a) + D (v_r - v) + K (p_r - p) = f + M Lambda^-1 tau df/dt; Lambda^-1 (the
    inverse task-space inertia) couples the axes, hence several force-rate columns.
    smooth: extra centred moving average [samples] (1 = none).
    mask / t_min / t_max: restrict the samples.  Returns {axis: AxisEstimate}.
    """
    if isinstance(log, (str, os.PathLike)):
        from mpic.logs.log import read_csv
        log = read_csv(log)
    t = log.t
    if len(t) < 20:
        raise ValueError(f"identify_log: {len(t)} samples, need at least 20")
    dt = float(np.median(np.diff(t)))
    sel = np.ones(len(t), bool)
    if mask is not None:
        sel &= np.asarray(mask, bool)
    if t_min is not None:
        sel &= t >= t_min
    if t_max is not None:
        sel &= t <= t_max
    # drop the ends (finite differences, filter transients)
    edge = min(len(t) // 4, max(2, int(round(0.2 / dt)) if lowpass_hz else 2))
    sel[:edge] = False
    sel[len(t) - edge:] = False
    out = {}
    for ax in axes:
        if ax not in _AXES:
            raise ValueError(f"axis {ax!r}: expected one of x, y, z")
        p, f = log[f"p_{ax}"], log[f"f_{ax}"]
        pr, vr, ar = log[f"pr_{ax}"], log[f"vr_{ax}"], log[f"ar_{ax}"]
        if velocity == "logged":
            v = log[f"v_{ax}"]
        elif velocity == "position":
            v = central_difference(p, dt)
        else:
            raise ValueError(f"velocity={velocity!r}: expected logged or position")
        if acceleration == "position":
            a = second_difference(p, dt)
        elif acceleration == "velocity":
            a = central_difference(v, dt)
        elif acceleration == "logged":
            a = log[f"a_{ax}"]
        elif acceleration == "command":
            a = log[f"u_{ax}"]
        else:
            raise ValueError(f"acceleration={acceleration!r}: expected position, velocity, logged or command")
        if force_rate is True:
            fr_axes = (ax,)
        elif not force_rate:
            fr_axes = ()
        else:
            fr_axes = tuple(force_rate)

        def prep(x):
            x = _smooth(np.asarray(x, float), smooth)
            return lowpass(x, lowpass_hz, dt) if lowpass_hz else x

        sig = [prep(x) for x in (pr, vr, ar, p, v, a, f)]
        extra = []
        for b in fr_axes:
            fb = np.asarray(log[f"f_{b}"], float)
            fd = np.zeros(len(fb))
            fd[1:] = np.diff(fb) / dt
            extra.append(-prep(fd))
        corr = 1.0 / (2.0 * lowpass_hz * dt) if lowpass_hz else 1.0
        out[ax] = identify_axis(*sig, mask=sel, fit_bias=fit_bias, extra=extra, correlation=corr)
    return out


def percent_errors(est: AxisEstimate, M: float, D: float, K: float) -> dict:
    """Relative errors [%] of an estimate against the imposed values."""
    return {"M": 100.0 * (est.M - M) / M, "D": 100.0 * (est.D - D) / D, "K": 100.0 * (est.K - K) / K}
