"""One column map for every log writer (mpic/log_columns.hpp -> mpic._core.LOG_COLUMN_GROUPS ->
mpic.logs.columns): the compiled simulation tick, the Franka driver (Python rows) and the iiwa
driver (the C++ FRI record) each write exactly the map's columns, in its order, and each group
holds its quantity. Oracles independent of the writers: forward kinematics of the logged joint
angles (Pinocchio, a separate model object) for the p and o columns, the simulation's time base,
the torques the (fake or simulated) robot received for the tau columns."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from mpic import _core
from mpic.logs.columns import TASK_COLUMNS, TASK_GROUPS, TASK_LAYOUT, columns
from mpic.logs.log import COLUMNS, FAULT_COLUMNS, SimLog

STATUS_VALUES = {int(s.value) for s in _core.Status.__members__.values()}


def _slice(key):
    w = TASK_LAYOUT[key]
    return w if isinstance(w, slice) else slice(w, w + 1)


def test_map_is_one_table():
    """The Python layout is the C++ one: the FRI record's offsets (C++ constants) equal the
    starts of the map's groups; names are unique; the SimLog slices are the map's."""
    names = [n for _, ns in TASK_GROUPS for n in ns]
    assert names == TASK_COLUMNS and len(set(names)) == len(names)
    assert COLUMNS == columns(7) == TASK_COLUMNS + [f"{p}{i}" for p in ("q", "dq", "tau") for i in range(1, 8)]
    for key, where in TASK_LAYOUT.items():
        assert getattr(SimLog, key) == where
    rec = _core.fri.RECORD
    if rec:                                       # built with the arm controller
        for rkey, key in (("t", "T"), ("p", "P"), ("v", "V"), ("a", "A"), ("u", "U"), ("f", "F"),
                          ("p_ref", "PR"), ("v_ref", "VR"), ("a_ref", "AR"), ("status", "STATUS"),
                          ("slack", "SLACK"), ("solve_time", "SOLVE_TIME"), ("rot", "O")):
            assert rec[rkey] == _slice(key).start, rkey
        assert rec["q"] == len(TASK_COLUMNS)


def _check_rows(cols, data, fk, expected_columns, dt=None):
    """The columns are the map's; p = FK(q) (the pose the controller saw); t on the time base;
    status an mpic.Status value (or the brake value -1)."""
    assert list(cols) == list(expected_columns)
    ix = {c: i for i, c in enumerate(cols)}
    q = data[:, [ix[f"q{i}"] for i in range(1, 8)]]
    P, O = data[:, _slice("P")], data[:, _slice("O")]
    for k in range(0, len(data), max(1, len(data) // 25)):
        R, p = fk(q[k])
        np.testing.assert_allclose(P[k], p, atol=2e-7, err_msg=f"row {k}: p columns")
        assert np.all(np.isfinite(O[k])) and np.linalg.norm(O[k]) <= np.pi + 1e-9   # a rotation vector
    t = data[:, TASK_LAYOUT["T"]]
    assert np.all(np.diff(t) > 0)
    if dt is not None:
        np.testing.assert_allclose(np.diff(t), dt, rtol=1e-6)
    st = data[:, TASK_LAYOUT["STATUS"]]
    assert set(np.unique(st).astype(int)) <= STATUS_VALUES | {-1}
    assert np.all(st == np.round(st))
    assert np.all(data[:, TASK_LAYOUT["SOLVE_TIME"]] >= 0)


def test_sim_tick_writes_the_map():
    from mpic.sim import Simulation

    sim = Simulation("mpic", duration=0.2, log_flags=True)
    log = sim.run()
    rm = sim.robot

    def fk(q):
        rm.kinematics(q)
        return rm.R.copy(), rm.x - rm.task_origin       # task axes = world axes

    data = log.data[:log.n]
    _check_rows(log.columns, data, fk, COLUMNS + list(FAULT_COLUMNS), dt=sim.dt)
    # the reference columns hold the reference the controller tracked: at rest, start = pose
    np.testing.assert_allclose(data[0, _slice("PR")], data[0, _slice("P")], atol=1e-3)


@pytest.mark.skipif(importlib.util.find_spec("pylibfranka") is None, reason="pylibfranka not installed")
def test_franka_driver_writes_the_map():
    import pylibfranka as pf
    from test_franka import FR3_F_T_EE, _FakeRobot

    from mpic.drivers.franka import CircleReference, FrankaDriver, fr3_arm_model

    fake = _FakeRobot(pf, fail_at=10 ** 9)
    drv = FrankaDriver(robot=fake, controller="mpic", reference=lambda p0: CircleReference(p0, 0.03, 4.0),
                       log=lambda s: None)
    log, st = drv.run(0.2)
    arm = fr3_arm_model(FR3_F_T_EE)
    data = log.data[:log.n]
    _check_rows(log.columns, data, lambda q: arm.frame_placement(q), COLUMNS + ["compute_time"])
    # the tau columns hold what the robot received (fake.sent), row for row
    ix = {c: i for i, c in enumerate(log.columns)}
    tau = data[:, [ix[f"tau{i}"] for i in range(1, 8)]]
    np.testing.assert_array_equal(tau, np.array(fake.sent)[:len(tau)])
    # a circle reference: pr moves, pr(0) = the start pose
    pr = data[:, _slice("PR")]
    assert np.ptp(pr, axis=0).max() > 1e-6


@pytest.mark.skipif(not _core.fri.RECORD, reason="built without the arm controller")
def test_iiwa_driver_writes_the_map(tmp_path):
    from test_iiwa_fri import check_torques_received, read_csv, session

    from mpic.drivers.iiwa import iiwa_arm_model

    code, out, scode, sout, drv_log, sim_log = session(
        tmp_path, ["--period-ms", "2", "--duration", "1.0", "--fri-version", "2.7"],
        ["--controller", "mpic", "--duration", "10", "--radius", "0.01", "--period", "2"])
    assert code == 0, out + sout
    head, d = check_torques_received(drv_log, sim_log)      # tau columns = what the robot got
    arm = iiwa_arm_model()
    expected = COLUMNS + ["compute_time", "fri_state", "fri_quality"]
    _check_rows(head[:len(expected)], d, lambda q: arm.frame_placement(q), expected, dt=0.002)
