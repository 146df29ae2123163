"""The installed package exports mpic::mpic: a C++ example builds and runs against it."""
import os
import shutil
import subprocess
import sys

import pytest

import mpic

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not found")
def test_example_builds_against_installed_package(tmp_path):
    prefix = mpic.cmake_prefix()
    assert os.path.isfile(os.path.join(prefix, "lib", "cmake", "mpic", "mpicConfig.cmake")), prefix
    cmeel = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], capture_output=True, text=True, check=True)
    paths = f"{prefix};{cmeel.stdout.strip()}"
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", os.path.join(ROOT, "examples", "cpp"), "-B", str(build),
                    f"-DCMAKE_PREFIX_PATH={paths}", "-DCMAKE_BUILD_TYPE=Release"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build), "-j2"], check=True, capture_output=True)
    run = subprocess.run([str(build / "mpic_example")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "status=" in run.stdout
