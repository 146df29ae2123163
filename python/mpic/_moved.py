"""The module names of mpic 0.1 before the package was layered, kept importable for existing code:
``import mpic.sim.loop`` still works, warns once (DeprecationWarning) and gives the new module, or
for a module that was split, a module whose names come from the new ones.  Nothing of the package
imports an old name (the import contracts would not see it): this table is the only place they
live, and they go away with mpic 0.2."""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

__all__ = ["MOVED", "RENAMED", "SCRIPTS", "PACKAGES", "install"]

#: old module -> the new module(s) that hold its names
MOVED = {
    "mpic.config": ("mpic.tasks.schema",),
    "mpic.models": ("mpic.assets",),
    "mpic.robot": ("mpic.model.robot_model", "mpic.sim.arm"),
    "mpic.robot.model": ("mpic.model.robot_model",),
    "mpic.robot.arm": ("mpic.sim.arm",),
    "mpic.model.arm": ("mpic.sim.arm",),      # the MuJoCo plant moved to the simulation layer
    "mpic.robot.urdf": ("mpic.model.urdf",),
    "mpic.robot.home": ("mpic.model.home",),
    "mpic.robots": ("mpic.drivers",),
    "mpic.robots.franka": ("mpic.drivers.franka", "mpic.references", "mpic.cli.run"),
    "mpic.sim.log": ("mpic.logs.log",),
    "mpic.sim.impedance": ("mpic.schedules",),
    "mpic.sim.loop": ("mpic.sim.simulation", "mpic.sim.disturbances", "mpic.references",
                      "mpic.controllers", "mpic.cli.simulate"),
    "mpic.logplot": ("mpic.logs.figures",),
    "mpic.plots": ("mpic.experiments.figures",),
    "mpic.reproduce": ("mpic.experiments.reproduce", "mpic.cli.reproduce"),
    "mpic.identify": ("mpic.experiments.identify",),
    "mpic.bench": ("mpic.experiments.bench", "mpic.cli.bench"),
    "mpic.fuzz": ("mpic.experiments.fuzz", "mpic.cli.fuzz"),
    "mpic.fuzz_arm": ("mpic.experiments.fuzz_arm",),
    "mpic.sweep": ("mpic.experiments.sweep",),
    "mpic.sweep.cli": ("mpic.cli.sweep",),
    **{f"mpic.sweep.{m}": (f"mpic.experiments.sweep.{m}",)
       for m in ("executors", "metrics", "report", "runner", "spec", "store", "worker")},
}

#: (old module, old name) -> (new module, new name), for the names that changed
RENAMED = {
    ("mpic.sim.loop", "simulate_main"): ("mpic.cli.simulate", "main"),
    ("mpic.sim.loop", "_pose6"): ("mpic.references", "pose6"),
    ("mpic.reproduce", "reproduce_main"): ("mpic.cli.reproduce", "main"),
    ("mpic.robots.franka", "run_main"): ("mpic.cli.run", "main"),
    ("mpic.sweep.cli", "sweep_main"): ("mpic.cli.sweep", "main"),
    ("mpic.fuzz", "main"): ("mpic.cli.fuzz", "main"),
    ("mpic.bench", "main"): ("mpic.cli.bench", "main"),
}


#: old modules that ran as ``python -m OLD`` -> the ``mpic`` command they were
SCRIPTS = {"mpic.sim.loop": "simulate", "mpic.reproduce": "reproduce", "mpic.bench": "bench",
           "mpic.fuzz": "fuzz", "mpic.robots.franka": "run", "mpic.sweep.cli": "sweep"}

#: old packages (they have old submodules)
PACKAGES = {"mpic.robot", "mpic.robots", "mpic.sweep"}


class _OldModule(types.ModuleType):
    """An old module name: its attributes are looked up in the new modules, in order."""

    def __init__(self, name: str, targets: tuple):
        super().__init__(name, f"moved: {', '.join(targets)}")
        if name in PACKAGES:
            self.__path__ = []                  # so that its old submodules import too
        self._targets = targets

    def __getattr__(self, attr: str):
        if attr.startswith("__"):
            raise AttributeError(attr)
        if (self.__name__, attr) in RENAMED:
            mod, new = RENAMED[(self.__name__, attr)]
            return getattr(importlib.import_module(mod), new)
        if attr == "core_module" and self.__name__ == "mpic.sim.loop":
            return lambda: importlib.import_module("mpic._core")
        for t in self._targets:
            mod = importlib.import_module(t)
            if hasattr(mod, attr):
                return getattr(mod, attr)
        raise AttributeError(f"module {self.__name__!r} (moved to {', '.join(self._targets)}) has no "
                             f"attribute {attr!r}")

    def __dir__(self):
        names = set()
        for t in self._targets:
            names |= set(dir(importlib.import_module(t)))
        return sorted(names)


class _Loader(importlib.abc.Loader):
    def create_module(self, spec):
        targets = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {' / '.join(targets)}; the old name goes away in mpic 0.2",
                      DeprecationWarning, stacklevel=3)
        if len(targets) == 1 and not any(old == spec.name for old, _ in RENAMED):
            module = importlib.import_module(targets[0])   # the same module under its old name
            self._spec = module.__spec__
            return module
        return _OldModule(spec.name, targets)

    def exec_module(self, module):
        if not isinstance(module, _OldModule):
            module.__spec__ = self._spec                   # the import set the old name's spec

    def get_code(self, fullname):
        """``python -m OLD``: the mpic command it was."""
        if fullname not in SCRIPTS:
            return None
        return compile(f"import sys, warnings\nwarnings.warn('python -m {fullname} moved: use mpic "
                       f"{SCRIPTS[fullname]}', DeprecationWarning)\nfrom mpic.cli import main\n"
                       f"sys.exit(main([{SCRIPTS[fullname]!r}, *sys.argv[1:]]))", f"<{fullname}>", "exec")


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in MOVED:
            return importlib.machinery.ModuleSpec(name, _Loader(), is_package=name in PACKAGES)
        return None


def install() -> None:
    """Put the finder of the old names first on sys.meta_path (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
