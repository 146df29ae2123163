"""Figures of the paper's section IV (Figs. 2-5) from simulation logs.

Every function takes :class:`mpic.logs.log.SimLog` objects (IC and MPIC of one case),
draws IC and MPIC overlaid with the reference (and the bound, when there is one) and
returns a matplotlib Figure; :func:`save` writes it as PNG and SVG.  Units on the axes:
mm, mm/s, m/s^2, N (the paper's figures use the same quantities).
:func:`variable_impedance_figure` shows one run with online variable impedance (schedule,
energy tank; ``mpic simulate`` writes it as ``LOG_CONTROLLER_variable_impedance.png``).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from mpic.logs.style import (BOUND_STYLE, IC_STYLE, MPIC_STYLE, REF_STYLE, UNITS as _UNITS, pyplot as _plt,  # noqa: F401
                             save, wrap as _wrap)

__all__ = ["trajectory_figure", "time_figure", "variable_impedance_figure", "save", "obstacle_outline",
           "IC_STYLE", "MPIC_STYLE", "REF_STYLE", "BOUND_STYLE"]

def obstacle_outline(center_xy, half_size, yaw, origin_xy=(0.0, 0.0)):
    """(5, 2) closed outline [m] of a yawed box footprint, in the task frame
    (center_xy in world coordinates, origin_xy = world xy of the task-frame origin)."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    hx, hy = half_size[0], half_size[1]
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    return corners @ R.T + np.asarray(center_xy, float) - np.asarray(origin_xy, float)


def trajectory_figure(ic, mpic, title: str, obstacle=None, x_bounds: Sequence[float] = (),
                      y_bounds: Sequence[float] = (), extra_panel: str | None = None,
                      probe_radius: float | None = None, zoom=None):
    """(x, y) end-effector paths [mm] of IC and MPIC with the reference.

    obstacle: (k, 2) outline [m] in the task frame; x_bounds / y_bounds: bound lines [m];
    extra_panel: "p_x" or "p_y" adds the coordinate against time with the bounds;
    zoom: (t0, t1) [s] adds that panel once more over the given time window.
    """
    plt = _plt()
    ncol = 1 + (1 if extra_panel else 0) + (1 if extra_panel and zoom is not None else 0)
    fig, axes = plt.subplots(1, ncol, figsize={1: (6.4, 5.0), 2: (11.5, 5.0), 3: (16.5, 5.0)}[ncol],
                             squeeze=False)
    ax = axes[0, 0]
    ax.plot(1e3 * ic["pr_x"], 1e3 * ic["pr_y"], **REF_STYLE)
    ax.plot(1e3 * ic["p_x"], 1e3 * ic["p_y"], **IC_STYLE)
    ax.plot(1e3 * mpic["p_x"], 1e3 * mpic["p_y"], **MPIC_STYLE)
    if obstacle is not None:
        ob = 1e3 * np.asarray(obstacle)
        ax.fill(ob[:, 0], ob[:, 1], color="0.6", alpha=0.5, label="obstacle")
        if probe_radius:
            ax.annotate(f"(tool tip: ball of radius {probe_radius * 1e3:.0f} mm)",
                        xy=(0.02, 0.02), xycoords="axes fraction", fontsize=8, color="0.3")
    for i, b in enumerate(x_bounds):
        ax.axvline(1e3 * b, **(BOUND_STYLE if i == 0 else {**BOUND_STYLE, "label": None}))
    for i, b in enumerate(y_bounds):
        ax.axhline(1e3 * b, **(BOUND_STYLE if i == 0 and not x_bounds else {**BOUND_STYLE, "label": None}))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("end-effector path (table plane)")
    for j in range(1, ncol):
        ax2 = axes[0, j]
        c = extra_panel
        t = ic.t
        ax2.plot(t, 1e3 * ic["pr" + c[1:]], **REF_STYLE)
        ax2.plot(t, 1e3 * ic[c], **IC_STYLE)
        ax2.plot(mpic.t, 1e3 * mpic[c], **MPIC_STYLE)
        for i, b in enumerate(x_bounds if c == "p_x" else y_bounds):
            ax2.axhline(1e3 * b, gid="bound", **(BOUND_STYLE if i == 0 else {**BOUND_STYLE, "label": None}))
        ax2.set_xlabel("t [s]")
        ax2.set_ylabel(f"{c} [mm]")
        ax2.grid(True, alpha=0.3)
        ax2.set_title(f"{c} against time")
        if j == 2:
            ax2.set_xlim(*zoom)
            _autoscale_y(ax2, zoom)
            ax2.set_title(f"zoom {zoom[0]:.2f} - {zoom[1]:.2f} s")
        ax2.legend(loc="best", fontsize=8)
    fig.suptitle(_wrap(title, 95 if ncol == 1 else 150), fontsize=10)
    fig.tight_layout()
    return fig


def _autoscale_y(ax, tr):
    """Fit the y limits to the data inside the x window tr."""
    lo, hi = np.inf, -np.inf
    for ln in ax.get_lines():
        x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        if ln.get_gid() == "bound":   # bound lines (axhline): keep them in view
            y = y[np.isfinite(y)]
        else:
            y = y[(x >= tr[0]) & (x <= tr[1])]
        if len(y):
            lo, hi = min(lo, y.min()), max(hi, y.max())
    if np.isfinite(lo) and hi > lo:
        pad = 0.06 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)


_REF = {"p": "pr", "v": "vr", "u": "ar", "a": "ar", "f": None}


def time_figure(ic, mpic, quantity: str, title: str, axes_: Sequence[str] = ("x", "y"),
                bounds: dict | None = None, t_range=None, measured: bool = False,
                zoom=None):
    """Time histories of ``quantity`` ("p", "v", "u", "a", "f") for the given axes,
    IC and MPIC overlaid with the reference.  bounds: {axis: [values]} in SI units.
    measured: with quantity "u", also draw the measured acceleration (thin lines).
    zoom: (t0, t1) [s] adds a second column showing that time window."""
    plt = _plt()
    name, unit, scale = _UNITS[quantity]
    ncol = 2 if zoom is not None else 1
    fig, axs = plt.subplots(len(axes_), ncol, figsize=(8.0 if ncol == 1 else 12.5, 2.6 * len(axes_) + 0.7),
                            sharex="col", squeeze=False)
    panels = [(axs[i, 0], a, t_range) for i, a in enumerate(axes_)]
    if zoom is not None:
        panels += [(axs[i, 1], a, zoom) for i, a in enumerate(axes_)]
    for ax, a, tr in panels:
        r = _REF[quantity]
        if r is not None:
            ax.plot(ic.t, scale * ic[f"{r}_{a}"], **REF_STYLE)
        if measured and quantity == "u":
            ax.plot(ic.t, ic[f"a_{a}"], color="tab:blue", lw=0.6, alpha=0.35, label="IC measured a")
            ax.plot(mpic.t, mpic[f"a_{a}"], color="tab:orange", lw=0.6, alpha=0.35,
                    label="MPIC measured a")
        ax.plot(ic.t, scale * ic[f"{quantity}_{a}"], **IC_STYLE)
        ax.plot(mpic.t, scale * mpic[f"{quantity}_{a}"], **MPIC_STYLE)
        for i, b in enumerate((bounds or {}).get(a, [])):
            ax.axhline(scale * b, gid="bound",
                       **(BOUND_STYLE if i == 0 else {**BOUND_STYLE, "label": None}))
        ax.set_ylabel(f"{quantity}_{a} [{unit}]")
        ax.grid(True, alpha=0.3)
        if tr is not None:
            ax.set_xlim(*tr)
            if tr is zoom:
                _autoscale_y(ax, tr)
                ax.set_title(f"zoom {tr[0]:.2f} - {tr[1]:.2f} s", fontsize=9)
        ax.legend(loc="best", fontsize=8, ncol=2)
    for j in range(ncol):
        axs[-1, j].set_xlabel("t [s]")
    fig.suptitle(_wrap(title, 95 if ncol == 1 else 150), fontsize=10)
    fig.tight_layout()
    return fig


def _runs(mask: np.ndarray):
    """(start, stop) index pairs of the runs of True in a boolean array."""
    m = np.r_[False, np.asarray(mask, bool), False]
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[0::2], d[1::2]))


_AXIS_COLORS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}


def variable_impedance_figure(log, energy_min: float | None = None, energy_max: float | None = None,
                              force_threshold: float | None = None,
                              release_threshold: float | None = None, title: str | None = None):
    """Online variable impedance of one run (a log with the columns of
    :data:`mpic.logs.log.IMPEDANCE_COLUMNS`): (a) the translational stiffness desired by the
    schedule and applied after the energy tank [N/m], (b) the tank energy with energy_min
    (and energy_max) [J, or mJ below 1 J], (c) the contact force norm |f_xyz| [N] with the
    contact schedule's thresholds.  Steps where the tank limited the change are shaded."""
    plt = _plt()
    t = log.t
    fig, axs = plt.subplots(3, 1, figsize=(10.0, 8.2), sharex=True)
    limited = np.asarray(log["tank_limited"]) > 0.5
    spans = [(t[a], t[b - 1] + (t[1] - t[0] if len(t) > 1 else 0.0)) for a, b in _runs(limited)]

    def shade(ax, label):
        for i, (a, b) in enumerate(spans):
            ax.axvspan(a, b, color="tab:red", alpha=0.15, lw=0,
                       label="tank limited" if (i == 0 and label) else None)

    ax = axs[0]
    for a in ("x", "y", "z"):
        c = _AXIS_COLORS[a]
        ax.plot(t, log[f"stiffness_desired_{a}"], color=c, lw=1.0, ls="--", label=f"$K_{a}$ desired")
        ax.plot(t, log[f"stiffness_applied_{a}"], color=c, lw=1.6, alpha=0.85, label=f"$K_{a}$ applied")
    shade(ax, True)
    ax.set_ylabel("stiffness $K_v$ [N/m]")
    ax.set_title("(a) translational stiffness: desired (schedule) and applied (after the tank)", fontsize=9)

    ax = axs[1]
    E = np.asarray(log["tank_energy"], float)
    if np.any(np.isfinite(E)):
        big = np.nanmax(np.abs(E)) >= 1.0
        scale, unit = (1.0, "J") if big else (1e3, "mJ")
        ax.plot(t, scale * E, color="tab:purple", lw=1.4, label="tank energy")
        if energy_min is not None:
            ax.axhline(scale * energy_min, **{**BOUND_STYLE, "label": f"energy_min {scale * energy_min:g} {unit}"})
        if energy_max is not None and np.isfinite(energy_max):
            ax.axhline(scale * energy_max, color="0.4", lw=1.0, ls=":",
                       label=f"energy_max {scale * energy_max:g} {unit}")
        ax.set_ylabel(f"tank energy [{unit}]")
        shade(ax, True)
    else:
        ax.text(0.5, 0.5, "no energy tank (tank: not in the task)", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
        ax.set_ylabel("tank energy [J]")
    ax.set_title("(b) energy tank", fontsize=9)

    ax = axs[2]
    fn = np.linalg.norm(log.block("f"), axis=1)
    ax.plot(t, fn, color="0.2", lw=1.0, label="$|f_{xyz}|$ measured")
    if force_threshold is not None:
        ax.axhline(force_threshold, color="tab:red", lw=1.1, ls="-.",
                   label=f"force_threshold {force_threshold:g} N")
    if release_threshold is not None:
        ax.axhline(release_threshold, color="tab:blue", lw=1.1, ls="-.",
                   label=f"release_threshold {release_threshold:g} N")
    shade(ax, False)
    ax.set_ylabel("contact force norm [N]")
    ax.set_xlabel("t [s]")
    ax.set_title("(c) contact force (translational part of the F/T wrench the controller uses)", fontsize=9)
    for ax in axs:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.suptitle(_wrap(title or "online variable impedance", 95), fontsize=10)
    fig.tight_layout()
    return fig
