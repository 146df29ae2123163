"""The module names before the layered package still import, with a DeprecationWarning, and give
the same objects as the new modules (mpic._moved)."""
from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import pytest

from mpic import _moved


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_an_old_module_name_imports_with_a_warning(old):
    code = (f"import warnings, importlib\nwarnings.simplefilter('always')\nimport mpic\n"
            f"with warnings.catch_warnings(record=True) as w:\n    warnings.simplefilter('always')\n"
            f"    m = importlib.import_module({old!r})\n"
            f"assert any(issubclass(x.category, DeprecationWarning) and 'moved' in str(x.message) for x in w), w\n"
            f"print(sorted(n for n in dir(m) if not n.startswith('_'))[:3])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("old, name, new, new_name", [
    ("mpic.sim.loop", "Simulation", "mpic.sim.simulation", "Simulation"),
    ("mpic.sim.loop", "CircleReference", "mpic.references", "CircleReference"),
    ("mpic.sim.loop", "make_controller", "mpic.controllers", "make_controller"),
    ("mpic.sim.loop", "HandPush", "mpic.sim.disturbances", "HandPush"),
    ("mpic.sim.loop", "simulate_main", "mpic.cli.simulate", "main"),
    ("mpic.config", "parse_task", "mpic.tasks", "parse_task"),
    ("mpic.robot", "RobotModel", "mpic.model.robot_model", "RobotModel"),
    ("mpic.robot", "load_arm", "mpic.sim.arm", "load_arm"),
    ("mpic.model.arm", "Arm", "mpic.sim.arm", "Arm"),
    ("mpic.robots.franka", "FrankaDriver", "mpic.drivers.franka", "FrankaDriver"),
    ("mpic.robots.franka", "run_main", "mpic.cli.run", "main"),
    ("mpic.reproduce", "reproduce_main", "mpic.cli.reproduce", "main"),
    ("mpic.sweep", "run", "mpic.experiments.sweep", "run"),
    ("mpic.models", "IIWA14_XML", "mpic.assets", "IIWA14_XML"),
])
def test_an_old_name_is_the_new_object(old, name, new, new_name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert getattr(importlib.import_module(old), name) is getattr(importlib.import_module(new), new_name)


def test_an_unknown_name_of_an_old_module_says_where_it_moved():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        m = importlib.import_module("mpic.sim.loop")
    with pytest.raises(AttributeError, match="moved to mpic.sim.simulation"):
        m.no_such_name  # noqa: B018


def test_python_dash_m_of_an_old_module_runs_its_command():
    r = subprocess.run([sys.executable, "-m", "mpic.fuzz", "-n", "300", "--arm-inputs", "0", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "result: PASS" in r.stdout, r.stdout + r.stderr
