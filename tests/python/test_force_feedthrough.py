"""MpicSettings.force_feedthrough on the simulated iiwa 14 (docs/theory.md 8.9).

The example task examples/iiwa14_table.yaml lowers the tool onto the table at about 3 cm/s
under MPIC with the paper's Δu box. The oracle is the impedance law itself: IC on the same task
gives the impact that the impedance renders. With the feedthrough (the file's setting) MPIC's
impact is IC's; with the paper's box the tool presses on the table several times harder, and
with the Δu box as the only limit the arm goes unstable in contact (kN forces).
"""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from mpic.tasks import load_task  # noqa: E402

TASK = Path(__file__).resolve().parents[2] / "examples" / "iiwa14_table.yaml"


def _peak_force(overrides):
    sim = load_task(TASK, {"duration": 2.0, **overrides}).make_simulation()
    log = sim.run()
    F = np.c_[log["f_x"], log["f_y"], log["f_z"]]
    return float(np.linalg.norm(F, axis=1).max()), log


def test_the_table_impact_is_the_impedance_laws():
    ic, _ = _peak_force({"controller.type": "ic"})
    fed, log = _peak_force({})                       # the file: force_feedthrough: true
    paper, _ = _peak_force({"controller.force_feedthrough": False})
    assert 20.0 < ic < 150.0, ic                     # the impact happens within the 2 s
    assert fed < 1.1 * ic, (fed, ic)
    assert paper > 2.5 * ic, (paper, ic)             # the paper's box: several times IC's impact
    # the tool rests on the table afterwards: steady normal force near K_z * 2 cm = 1 N
    t = log["t"]
    late = t > 1.8
    assert np.all(np.abs(log["f_z"][late]) < 5.0), log["f_z"][late].min()
