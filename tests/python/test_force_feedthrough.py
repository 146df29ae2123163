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


def _peak_force(overrides, hint=False):
    sim = load_task(TASK, {"duration": 2.0, **overrides}).make_simulation()
    log = sim.run()
    F = np.c_[log["f_x"], log["f_y"], log["f_z"]]
    peak = float(np.linalg.norm(F, axis=1).max())
    if hint:
        from mpic.cli.simulate import feedthrough_hint
        return peak, log, feedthrough_hint(sim, log)
    return peak, log


def test_the_table_impact_is_the_impedance_laws():
    ic, _ = _peak_force({"controller.type": "ic"})
    fed, log, hint_fed = _peak_force({}, hint=True)  # the file: force_feedthrough: true
    paper, _, hint_paper = _peak_force({"controller.force_feedthrough": False}, hint=True)
    # mpic simulate's note points at the setting when the box rate-limited the force's answer
    assert hint_fed is None and "force_feedthrough: true" in hint_paper, hint_paper
    assert 20.0 < ic < 150.0, ic                     # the impact happens within the 2 s
    assert fed < 1.1 * ic, (fed, ic)
    assert paper > 2.5 * ic, (paper, ic)             # the paper's box: several times IC's impact
    # the tool rests on the table afterwards: steady normal force near K_z * 2 cm = 2 N
    t = log["t"]
    late = t > 1.8
    assert np.all(np.abs(log["f_z"][late]) < 5.0), log["f_z"][late].min()


def test_sweep_metric_measures_the_moved_box():
    """mpic sweep's viol_delta_u_*: with force_feedthrough the box is Δu + M_v^-1 Δf, which
    the command keeps, while its plain Δu leaves ±0.1 at the bar impact."""
    from mpic.experiments.sweep.metrics import run_metrics
    task = load_task(TASK.parent / "sweep_horizon.yaml",
                     {"duration": 10.0, "controller.force_feedthrough": True})
    sim = task.make_simulation()
    log = sim.run()
    m = run_metrics(task, sim, log)
    du = np.abs(np.diff(np.c_[log["u_x"], log["u_y"], log["u_z"]], axis=0)).max()
    assert du > 0.5, du                               # the force's answer passed the box
    assert m["viol_max"] <= 1e-9, m["viol_max"]       # the moved box held
