"""Optional extras: which PyPI extra of mpic provides which module, and the one-line hint a
missing one gives.  ``pip install mpic`` is the controller alone (numpy, and the Pinocchio and
qpOASES libraries that the compiled core links, no Python binding of them); the rest comes with an extra:

=========  ==============================================================================
extra      adds
=========  ==============================================================================
sim        the MuJoCo simulation, task files, logs and identification (mujoco, scipy,
           pyyaml, pydantic, tqdm, mcap, imageio-ffmpeg)
franka     the Franka driver (pylibfranka), task files and logs
plots      figures (matplotlib)
bench      the QP solvers that ``mpic bench`` measures against (daqp, osqp, proxsuite, piqp)
sweep      ``mpic sweep`` results tables (pandas, pyarrow); ray and dask add the executors
viz        Foxglove MCAP files and live streams (foxglove-sdk), Rerun .rrd files (rerun-sdk)
all        all of the above
=========  ==============================================================================
"""
from __future__ import annotations

import importlib.util

__all__ = ["EXTRAS", "PYPI_NAMES", "MissingExtra", "missing", "require"]

#: import name -> the extra that installs it (the first of several that do)
EXTRAS = {
    "mujoco": "sim", "pinocchio": "sim", "scipy": "sim", "yaml": "sim", "pydantic": "sim", "tqdm": "sim", "mcap": "sim",
    "imageio_ffmpeg": "sim", "pylibfranka": "franka", "matplotlib": "plots", "daqp": "bench",
    "osqp": "bench", "proxsuite": "bench", "piqp": "bench", "pandas": "sweep", "pyarrow": "sweep",
    "ray": "ray", "dask": "dask", "distributed": "dask",
    "foxglove": "viz", "rerun": "viz",
}


#: import name -> PyPI name, where they differ
PYPI_NAMES = {"yaml": "pyyaml", "imageio_ffmpeg": "imageio-ffmpeg", "pinocchio": "pin",
              "foxglove": "foxglove-sdk", "rerun": "rerun-sdk"}


class MissingExtra(ImportError):
    """A module of an optional extra is not installed; ``str()`` is the one-line hint."""


def _absent(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is None
    except (ImportError, ValueError):     # a broken or blocked installation counts as absent
        return True


def missing(*modules: str) -> list[str]:
    """The modules among ``modules`` that cannot be imported."""
    return [m for m in modules if _absent(m)]


def require(what: str, modules, extras=None) -> None:
    """Raise :class:`MissingExtra` when one of ``modules`` is missing; the hint names ``extras``
    (default: the extras that install the missing modules)."""
    gone = missing(*modules)
    if gone:
        spec = ",".join(extras or sorted({EXTRAS.get(m, "all") for m in gone}))
        names = ", ".join(PYPI_NAMES.get(m, m) for m in gone)
        raise MissingExtra(f"{what} needs {names}, which {'is' if len(gone) == 1 else 'are'} "
                           f"not installed: pip install 'mpic[{spec}]' (or 'mpic[all]')")
