"""The generalized-momentum observer of the external joint torque (include/mpic/arm/observer.hpp)
against the true generalized force the simulation applies: a hand pushing a link of the arm
(HandPush(body=...), push.body in task files), which the F/T sensor does not measure."""
from __future__ import annotations

import numpy as np
import pytest

import mpic
import mpic.tasks as C
from mpic.sim import HandPush, Simulation


def _first_order(x, k, dt):
    """The observer's own dynamics r' = K (tau - r) applied to the true torque (the oracle's
    filter; the comparison then measures the model, not the filter)."""
    y = np.zeros_like(x)
    a = 1.0 - np.exp(-k * dt)
    for i in range(1, len(x)):
        y[i] = y[i - 1] + a * (x[i - 1] - y[i - 1])
    return y


@pytest.mark.parametrize("body, direction", [("link4", (0, 1, 0)), ("link6", (1, 0, 0)), ("link3", (0, 0, -1))])
def test_observer_against_the_push_the_simulation_applies(body, direction):
    push = HandPush(0.4, duration=0.8, force=25.0, direction=direction, body=body)
    true, est, free = [], [], []

    def cb(sim, k):
        out = sim._loop[1].output
        true.append(push.joint_torque(sim)[:7])
        est.append(np.array(out.tau_unexplained))
        free.append(np.array(out.tau_ext))

    sim = Simulation("ic", None, duration=1.6, disturbance=push, callback=cb)
    sim.run()
    true, est = np.array(true), np.array(est)
    k = sim.arm_controller.settings.observer_gain
    ref = _first_order(true, k, sim.dt)
    peak = np.abs(true).max()
    assert peak > 2.0                                  # the push does load the joints
    err = np.abs(est - ref).max()
    # stated accuracy: within 10 % of the push's peak joint torque, plus 0.3 N m
    assert err <= 0.1 * peak + 0.3, (body, err, peak)
    # and quiet before the push: the model explains the arm at rest (tool on the sensor)
    t = np.arange(len(est)) * sim.dt
    assert np.abs(est[(t > 0.1) & (t < 0.35)]).max() < 0.3


def test_push_body_in_a_task_file_pushes_a_link():
    t = C.parse_task({"duration": 0.2, "push": {"t0": 0.1, "force": 10, "body": "link4"}})
    sim = t.make_simulation()
    assert sim.disturbance.body == "link4"
    with pytest.raises(ValueError, match="push body='nolink': no such body"):
        C.parse_task({"duration": 0.2, "push": {"t0": 0.0, "force": 10, "body": "nolink"}}).make_simulation().run()


def test_observer_off_and_its_setting():
    s = mpic.ArmSettings()
    assert s.observer_gain > 0
    s.observer_gain = -1.0
    with pytest.raises(ValueError, match="observer_gain"):
        s.validate()
