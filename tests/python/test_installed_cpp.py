"""The installed package exports mpic::mpic: a C++ example builds and runs against it."""
import os
import shutil
import subprocess
import sys

import pytest

import mpic

pytestmark = pytest.mark.packaging      # builds C++ against the installed package (tier of its own)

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


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not found")
def test_arm_example_with_mujoco_runs_a_closed_loop(tmp_path):
    """Acceptance 5 of the arm controller: examples/cpp_arm (the iiwa 14 under mpic::arm with
    MuJoCo's C API from the mujoco wheel) builds against the installed package and runs 2 s of
    closed loop: MPIC on a circle, the 40 mm/s bound held, no braking, finite torques."""
    import mujoco

    from mpic.assets import IIWA14_XML

    prefix = mpic.cmake_prefix()
    cmeel = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], capture_output=True, text=True, check=True)
    build = tmp_path / "build"
    cfg = subprocess.run(["cmake", "-S", os.path.join(ROOT, "examples", "cpp_arm"), "-B", str(build),
                          f"-DCMAKE_PREFIX_PATH={prefix};{cmeel.stdout.strip()}", "-DCMAKE_BUILD_TYPE=Release",
                          f"-DMUJOCO_DIR={os.path.dirname(mujoco.__file__)}"], capture_output=True, text=True)
    assert cfg.returncode == 0, cfg.stdout[-3000:] + cfg.stderr[-3000:]
    b = subprocess.run(["cmake", "--build", str(build), "-j2"], capture_output=True, text=True)
    assert b.returncode == 0, b.stdout[-3000:] + b.stderr[-3000:]
    run = subprocess.run([str(build / "mpic_arm_mujoco"), str(IIWA14_XML), "2.0"], capture_output=True,
                         text=True, timeout=120)
    print(run.stdout)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "1000 steps (2.0 s)" in run.stdout and "0 braked" in run.stdout
