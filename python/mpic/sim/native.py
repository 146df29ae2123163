"""The compiled simulation tick (``mpic._core.sim``, C++ in src/sim) and the MuJoCo library it
calls: the one that the ``mujoco`` package has loaded, found next to it."""
from __future__ import annotations

import functools
import glob
import os

import mujoco

from mpic import _core

__all__ = ["sim_core", "mujoco_library"]


@functools.lru_cache(maxsize=None)
def mujoco_library() -> str:
    """Path of the ``mujoco`` package's shared library (libmujoco.so.*, .dylib or .dll)."""
    d = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(glob.glob(os.path.join(d, pattern)))
        if found:
            return found[0]
    raise RuntimeError(f"mpic.sim: no MuJoCo library (libmujoco.so*) next to the mujoco package in {d}")


@functools.lru_cache(maxsize=None)
def sim_core():
    """``mpic._core.sim`` with the MuJoCo functions resolved; RuntimeError saying what to do when
    this build has no simulation tick or the installed mujoco is not the one it was built for."""
    sim = getattr(_core, "sim", None)
    if sim is None:
        raise RuntimeError("mpic.sim: this mpic build has no simulation tick (mujoco's headers were not "
                           "found at build time): pip install mujoco==4.0.1, then reinstall mpic")
    sim.load_mujoco(mujoco_library())    # RuntimeError on a version mismatch, naming both
    return sim
