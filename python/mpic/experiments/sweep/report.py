"""DIR/report.md and its figures, from the results table alone (``mpic sweep --report DIR``).

* ``metrics_vs_<param>.png``: each metric against each grid parameter, mean over the seeds
  with the seed spread (min..max as a band, +-1 std as error bars), one line per value of
  the other grid parameters;
* ``heatmap_<metric>.png`` (two-parameter grids): the seed mean of the metric per cell;
* ``pareto.png``: rms tracking error against the largest bound violation per grid point
  (seed means), the non-dominated points joined.

Grid parameters are the ``ov.*`` columns that take several values for one seed; a column
with a single value per seed is a random (Monte-Carlo) parameter.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["write_report", "grid_columns", "pareto_front", "MAIN_METRICS"]

#: a violation at or below this (SI units) counts as "held": round-off of the solver (1e-15 ..
#: 1e-12) is not plotted as a signal
VIOL_FLOOR = 1e-9

MAIN_METRICS = ("track_err_max", "track_err_rms", "viol_max", "force_peak", "update_p99_us")
_UNITS = {"track_err": ("mm", 1e3), "viol_position": ("mm", 1e3), "viol_velocity": ("mm/s", 1e3),
          "force": ("N", 1.0), "viol_force": ("N", 1.0), "update": ("us", 1.0), "time_": ("s", 1.0),
          "viol_acceleration": ("m/s^2", 1.0), "viol_delta_u": ("m/s^2", 1.0),
          "viol_speed": ("mm/s", 1e3), "slide_position": ("mm", 1e3), "ident_M": ("kg", 1.0), "ident_D": ("Ns/m", 1.0),
          "ident_K": ("N/m", 1.0)}


def _unit(metric: str):
    best = ("", 1.0)
    n = 0
    for k, v in _UNITS.items():
        if metric.startswith(k) and len(k) > n:
            best, n = v, len(k)
    if metric == "viol_max":
        return ("SI", 1.0)
    return best


def _label(metric: str) -> str:
    u, _ = _unit(metric)
    return f"{metric} [{u}]" if u else metric


def _hashable(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def grid_columns(df) -> list:
    """The ``ov.*`` columns that are grid parameters (several values within one seed)."""
    out = []
    for c in (c for c in df.columns if c.startswith("ov.")):
        vals = df[c].map(_hashable)
        per_seed = vals.groupby(df["seed"]).nunique()
        if vals.nunique() > 1 and (per_seed.max() > 1 or df["seed"].nunique() == 1):
            out.append(c)
    return out


def metric_columns(df) -> list:
    ms = [m for m in MAIN_METRICS if m in df.columns]
    ms += sorted(c for c in df.columns if c.startswith("viol_") and c != "viol_max")
    ms += sorted(c for c in df.columns if c.startswith("slide_"))
    ms += sorted(c for c in df.columns if c.startswith("ident_"))
    ms += sorted(c for c in df.columns if c.startswith("time_") and np.nansum(df[c].to_numpy(float)) > 0)
    return ms


def pareto_front(x, y) -> np.ndarray:
    """Indices of the non-dominated points (minimise both), sorted by x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.where(np.isfinite(x) & np.isfinite(y))[0]
    front = [i for i in ok if not np.any((x[ok] <= x[i]) & (y[ok] <= y[i])
                                         & ((x[ok] < x[i]) | (y[ok] < y[i])))]
    return np.array(sorted(front, key=lambda i: (x[i], y[i])), int)


def _isnum(v) -> bool:
    import numbers
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _sortkey(v):
    return (0, float(v)) if _isnum(v) else (1, str(v))


def _short(c: str) -> str:
    return c[3:] if c.startswith("ov.") else c


def _save(fig, path, title):
    """Lay out, write (110 dpi) and close a figure; (title, path) for the report."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return title, path


def write_report(out_dir, df=None) -> Path:
    """Draw the figures and write DIR/report.md from ``df`` (default: DIR/results.parquet)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    out = Path(out_dir)
    if df is None:
        df = pd.read_parquet(out / "results.parquet")
    df = df.copy()
    for c in df.columns:
        if c.startswith("ov."):
            df[c] = df[c].map(_hashable)
    ok = df[df["error"].fillna("") == ""] if "error" in df.columns else df
    ok = ok.copy()
    grid = grid_columns(df)
    metrics = metric_columns(ok)
    for m in metrics:               # the floor for "held": round-off is not a violation
        if m.startswith("viol") and ok[m].dtype.kind == "f":
            ok[m] = ok[m].where(~(ok[m].abs() <= VIOL_FLOOR), 0.0)
    held = [m for m in metrics if m.startswith("viol") and ok[m].notna().any()
            and (ok[m].fillna(0) == 0).all()]
    figs = []
    # ---- each metric against each grid parameter
    for g in grid:
        others = [o for o in grid if o != g]
        ms = [m for m in metrics if ok[m].notna().any() and m not in held]   # no empty panels
        ncol = 3
        nrow = max(1, -(-len(ms) // ncol))
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.3 * nrow), squeeze=False)
        xs = sorted(ok[g].unique(), key=_sortkey)
        numeric = all(_isnum(v) for v in xs)
        xpos = {v: (float(v) if numeric else i) for i, v in enumerate(xs)}
        groups = list(ok.groupby(others, sort=True)) if others else [((), ok)]
        for ax, m in zip(axes.flat, ms):
            _, scale = _unit(m)
            for gi, (gkey, sub) in enumerate(groups):
                st = sub.groupby(g)[m].agg(["mean", "std", "min", "max"])
                st = st.loc[sorted(st.index, key=_sortkey)]
                X = np.array([xpos[v] for v in st.index])
                if not isinstance(gkey, tuple):
                    gkey = (gkey,)
                lab = ", ".join(f"{_short(o)}={v}" for o, v in zip(others, gkey)) or None
                line = ax.errorbar(X, st["mean"] * scale, yerr=st["std"].fillna(0) * scale, marker="o",
                                   ms=4, capsize=3, label=lab)
                ax.fill_between(X, st["min"] * scale, st["max"] * scale, alpha=0.12,
                                color=line[0].get_color())
            ax.set_xlabel(_short(g))
            ax.set_ylabel(_label(m))
            if not numeric:
                ax.set_xticks(range(len(xs)), [str(v) for v in xs])
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(ms):]:
            ax.axis("off")
        if others and len(groups) > 1:
            axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"metrics against {_short(g)} (mean, +-1 std error bars, min..max band over seeds)")
        name = _short(g).replace('.', '_').replace('[', '').replace(']', '')
        figs.append(_save(fig, out / f"metrics_vs_{name}.png", f"Metrics against `{_short(g)}`"))
    # ---- heat maps for a two-parameter grid
    if len(grid) == 2:
        a, b = grid
        hm = [m for m in ("track_err_rms", "viol_max", "force_peak") if m in ok.columns]
        hm += sorted(c for c in ok.columns if c.startswith("slide_") and ok[c].notna().any())
        for m in hm:
            _, scale = _unit(m)
            piv = ok.pivot_table(index=a, columns=b, values=m, aggfunc="mean")
            piv = piv.loc[sorted(piv.index, key=_sortkey), sorted(piv.columns, key=_sortkey)]
            fig, ax = plt.subplots(figsize=(5.6, 4.4))
            Z = piv.to_numpy(float) * scale
            im = ax.imshow(Z, origin="lower", cmap="viridis", aspect="auto")
            ax.set_xticks(range(Z.shape[1]), [str(v) for v in piv.columns])
            ax.set_yticks(range(Z.shape[0]), [str(v) for v in piv.index])
            ax.set_xlabel(_short(b))
            ax.set_ylabel(_short(a))
            finite = Z[np.isfinite(Z)]
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0
            for i in range(Z.shape[0]):
                for j in range(Z.shape[1]):
                    if np.isfinite(Z[i, j]):
                        ax.text(j, i, f"{Z[i, j]:.3g}", ha="center", va="center", fontsize=9,
                                color="black" if Z[i, j] > mid else "white")
            fig.colorbar(im, ax=ax, label=_label(m))
            ax.set_title(f"{m}: mean over seeds")
            figs.append(_save(fig, out / f"heatmap_{m}.png", f"Heat map of `{m}`"))
    # ---- Pareto front
    summary = None
    if grid and {"track_err_rms", "viol_max"} <= set(ok.columns) and len(ok):
        summary = ok.groupby(grid).agg(**{f"{m}_{s}": (m, s) for m in
                                          [x for x in MAIN_METRICS if x in ok.columns]
                                          for s in ("mean", "std")}).reset_index()
        summary["n"] = ok.groupby(grid).size().to_numpy()
        x = summary["track_err_rms_mean"].to_numpy(float) * 1e3
        y = summary["viol_max_mean"].to_numpy(float)
        if np.isfinite(y).any() and np.nanmax(y) > 0:    # all held: no trade-off to draw
            front = pareto_front(x, y)
            fig, (ax, tx) = plt.subplots(1, 2, figsize=(10.5, 4.8), gridspec_kw={"width_ratios": [3, 2]})
            ax.scatter(x, y, c="0.6", s=25, label="grid points (seed means)")
            if len(front):
                ax.plot(x[front], y[front], "o-", c="C3", label="Pareto front")
            names = [_short(c).split("+")[-1].split(".")[-1] for c in grid]
            lines = []
            for i in range(len(summary)):
                ax.annotate(str(i + 1), (x[i], y[i]), fontsize=8, xytext=(3, 3), textcoords="offset points")
                star = " *" if i in set(front.tolist()) else ""
                lines.append(f"{i + 1:2d}: " + ", ".join(f"{n}={summary[c].iloc[i]}" for n, c in zip(names, grid)) + star)
            tx.axis("off")
            tx.text(0, 1, "\n".join(lines + ["", "* on the Pareto front"]), va="top", family="monospace",
                    fontsize=8, transform=tx.transAxes)
            ax.axhline(0, c="k", lw=0.6)
            ax.set_xlabel("rms tracking error [mm]")
            ax.set_ylabel("largest bound violation (viol_max) [SI: m, m/s, m/s^2, N]")
            ax.set_title("tracking error against bound violation")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            figs.append(_save(fig, out / "pareto.png",
                              "Pareto front: tracking error against the largest bound violation"))
    # ---- report.md
    L = ["# Sweep report", "",
         f"{len(df)} runs, {len(df) - len(ok)} failed; grid parameters: "
         + (", ".join(f"`{_short(g)}`" for g in grid) or "none")
         + f"; seeds: {df['seed'].nunique()}; wall time per run: median "
         f"{np.nanmedian(df['wall_s'].to_numpy(float)):.2f} s.", ""]
    if held:
        L += [f"Held in every run (violation <= {VIOL_FLOOR:g} in SI units, round-off included), so "
              "not plotted: " + ", ".join(f"`{m}`" for m in held) + ".", ""]
    if summary is not None:
        cols = [c for c in ("track_err_max", "track_err_rms", "viol_max", "force_peak", "update_p99_us")
                if f"{c}_mean" in summary.columns]
        L += ["## Per grid point (mean +- std over the seeds)", "",
              "| " + " | ".join(_short(g) for g in grid) + " | n | " + " | ".join(_label(c) for c in cols) + " |",
              "|" + "---|" * (len(grid) + 1 + len(cols))]
        for i in range(len(summary)):
            cells = [str(summary[g].iloc[i]) for g in grid] + [str(summary["n"].iloc[i])]
            for c in cols:
                _, sc = _unit(c)
                mu, sd = summary[f"{c}_mean"].iloc[i] * sc, summary[f"{c}_std"].iloc[i] * sc
                cells.append(f"{mu:.4g} +- {0 if not np.isfinite(sd) else sd:.2g}")
            L.append("| " + " | ".join(cells) + " |")
        L.append("")
    for title, p in figs:
        L += [f"## {title}", "", f"![{title}]({p.name})", ""]
    bad = df[df["error"].fillna("") != ""] if "error" in df.columns else df.iloc[:0]
    if len(bad):
        L += ["## Failed runs", "", "| key | seed | overrides | error |", "|---|---|---|---|"]
        ovc = [c for c in df.columns if c.startswith("ov.")]
        for _, r in bad.iterrows():
            ov = ", ".join(f"{_short(c)}={r[c]}" for c in ovc)
            L.append(f"| {r['key']} | {r['seed']} | {ov} | {str(r['error']).replace('|', '/')} |")
        L.append("")
    p = out / "report.md"
    p.write_text("\n".join(L))
    return p
