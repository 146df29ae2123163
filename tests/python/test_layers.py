"""The package's layers import downward only (the import-linter contracts in pyproject.toml), and
the contracts can fail: a copy of the package with one upward import, one cycle, one MuJoCo
import in the Franka driver or one import across the C++-mirroring areas breaks them."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("importlinter")

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "python" / "mpic"

# Runs the linter on the package found first on sys.path (the copy), not the installed one.
_LINT = """
import sys
sys.meta_path = [f for f in sys.meta_path if "Redirect" not in type(f).__name__]
sys.path.insert(0, sys.argv[1])
for m in [m for m in sys.modules if m == "mpic" or m.startswith("mpic.")]:
    del sys.modules[m]
from importlinter.cli import lint_imports
sys.exit(lint_imports(config_filename=sys.argv[2], no_cache=True, no_logo=True))
"""


def _lint(src: Path, tmp_path: Path):
    return subprocess.run([sys.executable, "-c", _LINT, str(src), str(ROOT / "pyproject.toml")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)


def _copy(tmp_path: Path) -> Path:
    dst = tmp_path / "src"
    shutil.copytree(PACKAGE, dst / "mpic", ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    return dst


def test_the_package_keeps_its_layer_contracts(tmp_path):
    r = _lint(_copy(tmp_path), tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "8 kept, 0 broken" in r.stdout


@pytest.mark.parametrize("module, line, contract", [
    # a layer importing one above it
    ("references.py", "from mpic.sim import Simulation", "layers import downward only"),
    ("model/robot_model.py", "import mpic.tasks", "layers import downward only"),
    # two layers of one level importing each other
    ("sim/scene.py", "import mpic.drivers.franka", "layers import downward only"),
    # a cycle inside one layer
    ("experiments/identify.py", "import mpic.experiments.reproduce", "no import cycles"),
    # the driver and MuJoCo
    ("drivers/franka.py", "import mujoco", "robot drivers run without the simulation"),
    # the controller model and the plant
    ("model/urdf.py", "import mujoco", "the controller model runs without MuJoCo"),
    ("model/robot_model.py", "import mpic.sim.arm", "the controller model runs without MuJoCo"),
    # the numpy-only core and matplotlib
    ("controllers.py", "import matplotlib", "the core needs numpy only"),
    # the C++ areas: the control core and the log, the simulation and a driver, the arm model and a driver
    ("safety.py", "import mpic.logs.log", "C++ areas: the control core"),
    ("sim/scene.py", "import mpic.drivers.franka", "C++ areas: the simulation and the drivers"),
    ("model/robot_model.py", "import mpic.drivers.base", "C++ areas: the arm model"),
])
def test_a_forbidden_import_breaks_a_contract(tmp_path, module, line, contract):
    src = _copy(tmp_path)
    p = src / "mpic" / module
    p.write_text(p.read_text() + f"\n\ndef _added():\n    {line}  # noqa\n")
    r = _lint(src, tmp_path)
    assert r.returncode != 0, r.stdout
    broken = [ln for ln in r.stdout.splitlines() if ln.endswith("BROKEN")]
    assert any(ln.startswith(contract) for ln in broken), r.stdout
