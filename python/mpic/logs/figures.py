"""Standard figures of one closed-loop log (CSV or MCAP), for ``mpic plot LOG``.

:func:`plot_log` draws, from a :class:`mpic.logs.log.SimLog`:

* ``trajectory``: the end-effector path in the table plane (x, y) with the reference;
* ``position``, ``velocity``: p and v against time, per axis, reference overlaid;
* ``acceleration``: the commanded acceleration u with the measured one (thin) and the
  reference acceleration (feed-forward) overlaid;
* ``force``: the measured force f (end effector on the environment);
* ``controller``: update time and status of every step.

Units on the axes: mm, mm/s, m/s^2, N, us (the styles and helpers of
:mod:`mpic.logs.style`, shared with the paper's figures).  Rendering uses the Agg backend (no display needed).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from mpic.logs.style import REF_STYLE, UNITS as _UNITS, pyplot as _plt, save, wrap as _wrap

__all__ = ["FIGURES", "FORMATS", "plot_log", "trajectory_figure", "time_figure",
           "controller_figure", "MEASURED_STYLE"]

#: figure names, in the order :func:`plot_log` writes them
FIGURES = ("trajectory", "position", "velocity", "acceleration", "force", "controller")
#: output formats accepted by :func:`plot_log`
FORMATS = ("png", "svg", "pdf")

MEASURED_STYLE = dict(color="tab:blue", lw=1.3, label="measured")
_REF = {"p": "pr", "v": "vr", "u": "ar", "f": None}
_QUANTITY = {"position": "p", "velocity": "v", "acceleration": "u", "force": "f"}


def _duration(log) -> float:
    return float(log.t[-1] - log.t[0]) if log.n else 0.0


def trajectory_figure(log, title: str):
    """(x, y) path [mm] with the reference, equal axes; start and end marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 5.4))
    ax.plot(1e3 * log["pr_x"], 1e3 * log["pr_y"], **REF_STYLE)
    ax.plot(1e3 * log["p_x"], 1e3 * log["p_y"], **MEASURED_STYLE)
    if log.n:
        ax.plot(1e3 * log["p_x"][0], 1e3 * log["p_y"][0], "o", color="tab:green", ms=6, label="start")
        ax.plot(1e3 * log["p_x"][-1], 1e3 * log["p_y"][-1], "s", color="tab:red", ms=6, label="end")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("end-effector path (table plane)", fontsize=10)
    fig.suptitle(_wrap(title, 80), fontsize=10)
    fig.tight_layout()
    return fig


def time_figure(log, quantity: str, title: str, axes_: Sequence[str] = ("x", "y", "z"),
                bounds=None):
    """``quantity`` ("p", "v", "u", "f") against time, one panel per axis, reference
    overlaid; with "u" also the measured acceleration (thin).  bounds: (signal, "min"|"max",
    value) triples (e.g. ``("v_x", "max", 0.15)``, SI units), drawn as red dash-dot lines."""
    plt = _plt()
    name, unit, scale = _UNITS[quantity]
    fig, axs = plt.subplots(len(axes_), 1, figsize=(8.5, 2.3 * len(axes_) + 0.8), sharex=True,
                            squeeze=False)
    t = log.t
    for ax, a in zip(axs[:, 0], axes_):
        r = _REF[quantity]
        if quantity == "u":
            ax.plot(t, log[f"a_{a}"], color="tab:green", lw=0.6, alpha=0.5, label="measured a")
        ax.plot(t, scale * log[f"{quantity}_{a}"],
                **{**MEASURED_STYLE, "label": "commanded u" if quantity == "u" else "measured"})
        if r is not None:
            ax.plot(t, scale * log[f"{r}_{a}"], **{**REF_STYLE, "lw": 1.3})
        first = True
        for sig, kind, val in bounds or ():
            if sig == f"{quantity}_{a}":
                ax.axhline(scale * val, color="tab:red", ls="-.", lw=1.1, gid="bound",
                           label="bound" if first else None)
                first = False
        ax.set_ylabel(f"{quantity}_{a} [{unit}]")
        ax.grid(True, alpha=0.3)
    axs[-1, 0].set_xlabel("t [s]")
    if len(t) > 1:
        axs[-1, 0].set_xlim(t[0], t[-1])
    h, lab = axs[0, 0].get_legend_handles_labels()   # one legend, above the panels
    hf = fig.get_figheight()
    top = 1.0 - 0.30 / hf          # tight_layout keeps the suptitle clear itself
    fig.legend(h, lab, loc="upper center", bbox_to_anchor=(0.5, 1.0 - 0.36 / hf), ncol=len(h),
               fontsize=8, frameon=False)
    fig.suptitle(_wrap(f"{name}: {title}", 90), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, top))
    return fig


def controller_figure(log, title: str):
    """Update time [us] (with its median) and status of every step."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8.5, 5.0), sharex=True,
                                 gridspec_kw=dict(height_ratios=(2, 1)))
    t = log.t
    st = 1e6 * log["solve_time"]
    a1.plot(t, st, color="tab:blue", lw=0.8, label="update time")
    fin = st[np.isfinite(st)]
    if len(fin):
        a1.axhline(np.median(fin), color="0.35", ls=":", lw=1.2, label=f"median {np.median(fin):.1f} us")
    a1.set_ylabel("update time [us]")
    a1.grid(True, alpha=0.3)
    a1.legend(loc="upper right", fontsize=8)
    st_all = log["status"]
    a2.step(t, st_all, where="post", color="tab:purple", lw=1.0)
    vals = np.unique(st_all[np.isfinite(st_all)]).astype(int)
    a2.set_yticks(vals)
    a2.set_yticklabels([_status_name(v) for v in vals], fontsize=7)
    a2.set_ylim(min(vals.min(initial=0), 0) - 0.5, max(vals.max(initial=1), 1) + 0.5)
    a2.set_ylabel("status")
    a2.set_xlabel("t [s]")
    a2.grid(True, alpha=0.3)
    fig.suptitle(_wrap(f"controller: {title}", 90), fontsize=10)
    fig.tight_layout()
    return fig


def _status_name(v: int) -> str:
    """mpic.Status name of a logged status value (e.g. 0 -> "optimal")."""
    try:
        from mpic import _core
        return _core.Status(int(v)).name.lower()
    except (ImportError, ValueError, TypeError):
        return str(int(v))


def plot_log(log, out_dir: str | Path, stem: str = "log", formats: Sequence[str] = ("png",),
             title: str | None = None, dpi: int = 130, bounds=None) -> list[Path]:
    """Write the figures of :data:`FIGURES` as ``out_dir/stem_<figure>.<format>``; returns
    the paths.  log: a :class:`mpic.logs.log.SimLog` or a path (CSV or MCAP).  bounds:
    (signal, "min"|"max", value) triples drawn on the time figures (e.g. a task's limits)."""
    from mpic.logs.log import read_log

    if isinstance(log, (str, Path)):
        stem = stem if stem != "log" else Path(log).stem
        log = read_log(log)
    formats = list(formats)
    if not formats:
        raise ValueError("formats: empty (expected some of " + ", ".join(FORMATS) + ")")
    for i, f in enumerate(formats):
        if f not in FORMATS:
            raise ValueError(f"formats[{i}]={f!r}: expected one of {', '.join(FORMATS)}")
    if log.n == 0:
        raise ValueError("log: no rows to plot")
    title = title or f"{stem}, {log.n} steps, {_duration(log):.2f} s"
    out_dir = Path(out_dir)
    out = []
    for name in FIGURES:
        if name == "trajectory":
            fig = trajectory_figure(log, title)
        elif name == "controller":
            fig = controller_figure(log, title)
        else:
            fig = time_figure(log, _QUANTITY[name], title, bounds=bounds)
        out += save(fig, out_dir / f"{stem}_{name}", formats=formats, dpi=dpi)
    return out
