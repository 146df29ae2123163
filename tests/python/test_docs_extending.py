"""docs/extending.md: its code blocks run (in file order, one namespace) and their results hold
against oracles of their own: the example driver against forward kinematics, the torques its
robot received and a replay through a fresh ArmController; the sensor model against the run
without it; the QP oracle against a closed-form optimum. Every file the page names exists."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "extending.md"


def _python_blocks(text: str) -> list:
    return re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)


@pytest.fixture(scope="module")
def ns(tmp_path_factory):
    import os
    cwd = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("extending"))
    try:
        ns = {"__name__": "docs_extending"}
        for i, code in enumerate(_python_blocks(PAGE.read_text(encoding="utf-8"))):
            exec(compile(code, f"extending.md block {i}", "exec"), ns)
        return ns
    finally:
        os.chdir(cwd)


def test_every_named_file_exists():
    text = PAGE.read_text(encoding="utf-8")
    paths = set(re.findall(r"`((?:python|src|include|bindings|tests|docs)/[^`<>* ]+\.(?:py|cpp|hpp|md))`", text))
    paths |= set(re.findall(r"`(CMakeLists\.txt|pyproject\.toml)`", text))
    assert len(paths) >= 15, paths
    missing = sorted(p for p in paths if not (ROOT / p).is_file())
    assert not missing, f"docs/extending.md names files that do not exist: {missing}"


def test_blocks_ran(ns):
    for name in ("drv", "robot", "log", "biased", "clean", "peak", "brute_force_qp"):
        assert name in ns, name


def test_driver_log_is_the_map_and_the_robot_got_the_logged_torques(ns):
    from mpic.drivers.iiwa import iiwa_arm_model
    from mpic.logs.log import COLUMNS

    log, robot = ns["log"], ns["robot"]
    assert log.columns == COLUMNS
    tau = log.block("tau")
    np.testing.assert_array_equal(tau, np.array(robot.received)[:len(tau)])
    arm = iiwa_arm_model()                               # a model object of its own
    q = log.block("q")
    for k in range(0, log.n, 30):
        np.testing.assert_allclose(log.block("p")[k], arm.frame_placement(q[k])[1], atol=1e-9)


def test_driver_step_replays_through_a_fresh_arm_controller(ns):
    """The driver hands the controller the logged state unchanged: a new ArmController fed the
    logged t, q, dq and reference rows computes the logged torques."""
    from mpic import _core
    from mpic.controllers import make_controller

    drv, log = ns["drv"], ns["log"]
    ctrl = make_controller("mpic", dt=drv.dt)
    ac = _core.ArmController(drv.arm, ctrl.impedance, dt=drv.dt, controller=ctrl, robot_adds_gravity=True)
    ac.R_ref = drv.arm_controller.R_ref
    q, dq, t = log.block("q"), log.block("dq"), log.t
    for k in range(log.n):
        P, V, A = drv.reference.horizon(t[k], drv.dt, drv.H)
        out = ac.step(t[k], q[k], dq[k], np.zeros(6), P, V, A)
        np.testing.assert_allclose(out.tau, log.block("tau")[k], rtol=0, atol=1e-12, err_msg=f"step {k}")


def test_sensor_model_changes_nothing_before_it_starts(ns):
    clean, biased = ns["clean"], ns["biased"]
    before = biased.t < 0.2 - 1e-9
    np.testing.assert_array_equal(biased.data[:biased.n][before][:, :27], clean.data[:clean.n][before][:, :27])


def test_qp_oracle_on_a_known_optimum(ns):
    """The enumeration finds the unconstrained minimum -P^-1 q when it lies inside the bounds,
    and the box corner when the minimum lies beyond it."""
    bf = ns["brute_force_qp"]
    P, q = np.diag([2.0, 4.0]), np.array([-1.0, 2.0])
    G, big = np.zeros((0, 2)), np.full(2, 10.0)
    np.testing.assert_allclose(bf(P, q, G, -big, big, np.zeros(0), np.zeros(0)), [0.5, -0.5], atol=1e-12)
    np.testing.assert_allclose(bf(P, q, G, np.array([-1.0, -0.1]), np.array([0.2, 1.0]), np.zeros(0),
                                  np.zeros(0)), [0.2, -0.1], atol=1e-12)
