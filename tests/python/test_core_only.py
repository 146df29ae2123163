"""``pip install .`` without extras is the controller: numpy and the compiled core. Checked twice:
in this environment with every module of an extra hidden (fast), and in a fresh virtual
environment that installs the package's wheel without extras (the real thing, ~30 s)."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from urdf_fixtures import six_dof_package

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CHECK = HERE / "core_only_check.py"

# `mpic simulate` with the extras hidden, in this interpreter
_CLI_BLOCKED = """
import sys
sys.path.insert(0, {here!r})
from core_only_check import _Block
sys.meta_path.insert(0, _Block())
from mpic.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.fixture(scope="module")
def urdf(tmp_path_factory):
    return six_dof_package(tmp_path_factory.mktemp("arm"))


def _hint_ok(r, extra):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    m = re.search(r"pip install 'mpic\[([a-z,]+)\]'", lines[0])
    assert m and extra in m.group(1).split(","), lines[0]


def test_the_core_runs_with_every_extra_hidden(urdf):
    r = subprocess.run([sys.executable, str(CHECK), str(urdf), "--block"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "core only: ok" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("argv, extra", [(["simulate"], "sim"), (["reproduce", "--quick"], "sim"),
                                         (["plot", "log.csv"], "plots"), (["sweep", "t.yaml"], "sweep"),
                                         (["run", "--robot", "franka", "--host", "h"], "franka")])
def test_a_command_without_its_extra_prints_one_line_and_exits_2(argv, extra, tmp_path):
    r = subprocess.run([sys.executable, "-c", _CLI_BLOCKED.format(here=str(HERE)), *argv],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    _hint_ok(r, extra)


def test_core_commands_run_with_every_extra_hidden(tmp_path):
    r = subprocess.run([sys.executable, "-c", _CLI_BLOCKED.format(here=str(HERE)), "demo", "--steps", "200"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0 and "MPIC update: median" in r.stdout, r.stdout + r.stderr


@pytest.mark.packaging
def test_a_fresh_venv_with_pip_install_without_extras(urdf, tmp_path):
    """The wheel of this checkout (built in the setup's build tree: incremental), installed with
    its core dependencies only, from the package index, in a virtual environment of its own."""
    dist = tmp_path / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-build-isolation", "--no-deps",
                        str(ROOT), "-w", str(dist)], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    wheel = next(dist.glob("mpic-*.whl"))
    venv = tmp_path / "core"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py, mpic_exe = venv / "bin" / "python", venv / "bin" / "mpic"
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], capture_output=True,
                       text=True, timeout=1800)
    if r.returncode != 0 and ("connection" in r.stderr.lower() or "no matching distribution" in r.stderr.lower()):
        pytest.skip(f"the package index is not reachable: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, r.stderr[-2000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([str(py), "-c", "import importlib.util as u; print([m for m in ('mujoco', 'matplotlib', "
                        "'scipy', 'yaml', 'pydantic', 'pinocchio') if u.find_spec(m)])"],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr           # mujoco and the rest are absent
    r = subprocess.run([str(py), str(CHECK), str(urdf)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0 and "core only: ok" in r.stdout, r.stdout + r.stderr
    r = subprocess.run([str(mpic_exe), "simulate"], capture_output=True, text=True, env=env, cwd=tmp_path,
                       timeout=120)
    _hint_ok(r, "sim")
