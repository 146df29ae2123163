"""The look shared by every figure of mpic: line styles, units on the axes, the Agg backend,
and :func:`save` (matplotlib, the ``plots`` extra, is imported on first use)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

__all__ = ["IC_STYLE", "MPIC_STYLE", "REF_STYLE", "BOUND_STYLE", "UNITS", "pyplot", "wrap", "save"]

IC_STYLE = dict(color="tab:blue", lw=1.4, label="IC")
MPIC_STYLE = dict(color="tab:orange", lw=1.4, ls="--", label="MPIC")
REF_STYLE = dict(color="0.35", lw=1.0, ls=":", label="reference")
BOUND_STYLE = dict(color="tab:red", lw=1.2, ls="-.", label="constraint")


def pyplot():
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def wrap(title: str, width: int = 95) -> str:
    import textwrap
    return "\n".join(textwrap.wrap(title, width))


#: quantity letter of a log block -> (axis label, unit, scale from SI)
UNITS = {"p": ("position", "mm", 1e3), "v": ("velocity", "mm/s", 1e3),
          "u": ("commanded acceleration u", "m/s$^2$", 1.0),
          "a": ("measured acceleration", "m/s$^2$", 1.0), "f": ("force f", "N", 1.0)}


def save(fig, stem: str | Path, formats: Sequence[str] = ("png", "svg"), dpi: int = 130) -> list[Path]:
    """Write ``stem.png`` / ``stem.svg`` and close the figure; returns the paths."""
    plt = pyplot()
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for fmt in formats:
        p = stem.with_suffix("." + fmt)
        fig.savefig(p, dpi=dpi)
        out.append(p)
    plt.close(fig)
    return out
