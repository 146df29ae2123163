"""Collision and model-mismatch detection (include/mpic/arm/collision.hpp, docs/safety-edges.md)
against what the simulation really applies: MuJoCo's generalized force of a hand pushing a
link (HandPush(body=...)), MuJoCo's joint velocities and gravity forces, and a controller model
whose links 3-7 are 40 % too heavy (MuJoCo's gravity of both models as the oracle)."""
from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

import mpic
import mpic.assets
from mpic.sim import HandPush, Simulation
from mpic.sim.sensors import FaultFlag
from mpic.tasks import load_task, parse_task

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
IIWA_XML = Path(mpic.assets.__file__).parent / "iiwa14.xml"
N = 7


def _run_push(body, direction, force, duration=0.6, t0=0.5, total=1.5, **settings):
    push = HandPush(t0, duration=duration, force=force, direction=direction, body=body)
    rec = {"true": [], "qd": [], "tau": [], "bias": [], "flags": [], "t": []}

    def cb(sim, k):
        rec["true"].append(push.joint_torque(sim)[:N])
        rec["qd"].append(sim.data.qvel[:N].copy())
        rec["tau"].append(np.array(sim._loop[1].output.tau))
        rec["bias"].append(sim.data.qfrc_bias[:N].copy())
        rec["flags"].append(int(sim._loop[1].output.flags))
        rec["t"].append(sim.t)

    sim = Simulation("ic", None, duration=total, disturbance=push, callback=cb,
                     arm_settings=settings or None)
    sim.run()
    return sim, push, {k: np.array(v) for k, v in rec.items()}


def _lag(x, k, dt):
    """The observer's own first-order response to the true torque (as in test_observer)."""
    y = np.zeros_like(x)
    a = 1.0 - np.exp(-k * dt)
    for i in range(1, len(x)):
        y[i] = y[i - 1] + a * (x[i - 1] - y[i - 1])
    return y


@pytest.mark.parametrize("body, direction", [("link4", (0, 1, 0)), ("link6", (1, 0, 0)), ("link5", (0, -1, 0))])
def test_a_push_on_a_link_is_detected_within_0_1_s(body, direction):
    sim, push, r = _run_push(body, direction, 80.0)
    e = sim.arm_controller.events()
    assert e["collision_joint"] >= 0, sim.safety_messages()
    # stated: detected within 0.1 s of the push's start (the hand's force rises over ~80 ms)
    assert 0.5 < e["collision_t"] <= 0.6, e
    j = e["collision_joint"]
    thr = sim.arm_controller.detection_thresholds["collision"]
    assert e["collision_threshold"] == pytest.approx(thr[j])
    # oracle: the torque MuJoCo applies on that joint, through the observer's lag, had reached
    # the threshold (less 15 % + 0.5 N m for the model's and the filter's error) when detected
    ref = _lag(r["true"], sim.arm_controller.settings.observer_gain, sim.dt)
    k = int(np.searchsorted(r["t"], e["collision_t"] - 1e-9)) + 1
    assert np.abs(ref[: k + 1, j]).max() >= 0.85 * thr[j] - 0.5, (np.abs(ref[:k + 1, j]).max(), thr[j])
    # and nothing before the push
    assert not np.any(r["flags"][np.array(r["t"]) < 0.5] & int(mpic.ArmFlag.COLLISION))
    msg = [m for m in sim.safety_messages() if m.startswith("collision at t = ")]
    assert len(msg) == 1 and "stopped (braking)" in msg[0], sim.safety_messages()


def test_a_light_touch_below_the_threshold_is_no_collision():
    sim, push, r = _run_push("link4", (0, 1, 0), 20.0)
    assert sim.arm_controller.events()["collision_joint"] == -1
    assert not [m for m in sim.safety_messages() if m.startswith("collision")]


def test_the_stop_keeps_the_braking_limits():
    """Default reaction: the braking path on the measured state, q_dot -> q_dot e^{-t/T_b}
    with gravity held; checked on MuJoCo's true joint velocities once the hand lets go."""
    sim, push, r = _run_push("link6", (1, 0, 0), 80.0, duration=0.15, total=1.6)
    e = sim.arm_controller.events()
    t = np.asarray(r["t"])
    assert np.isfinite(e["collision_t"])
    brake = (r["flags"] & int(mpic.ArmFlag.BRAKE)) != 0
    assert brake[t > e["collision_t"] + 1e-9].all()                   # braking from then on
    assert (sim.flags[: sim.log.n][t > e["collision_t"] + 1e-9] & FaultFlag.COLLISION).all()
    lim = sim.arm_controller.torque_limits
    assert np.all(np.abs(r["tau"]) <= lim + 1e-9)
    Tb = sim.arm_controller.settings.brake_time_constant
    t1 = push.t0 + push.duration + 0.01                              # the hand has let go
    i1 = int(np.searchsorted(t, t1))
    s = np.abs(r["qd"]).max(axis=1)
    bound = s[i1] * np.exp(-(t[i1:] - t[i1]) / Tb) * 1.25 + 2e-3
    assert np.all(s[i1:] <= bound), float(np.max(s[i1:] - bound))
    assert s[-1] < 2e-3                                               # at rest
    # gravity held: at rest the command is MuJoCo's own bias force (gravity of arm and tool)
    assert np.abs(r["tau"][-1] - r["bias"][-1]).max() <= 0.02 * np.abs(r["bias"][-1]).max() + 0.3


def test_the_compliant_reaction_holds_gravity_with_zero_stiffness():
    sim, push, r = _run_push("link4", (0, 1, 0), 80.0, duration=0.4, total=3.0, collision_compliant=True)
    e = sim.arm_controller.events()
    t = np.asarray(r["t"])
    assert np.isfinite(e["collision_t"]) and e["collision_t"] < 0.6
    assert not np.any(r["flags"] & int(mpic.ArmFlag.BRAKE))          # no braking command
    msg = [m for m in sim.safety_messages() if m.startswith("collision")]
    assert "compliant" in msg[0]
    # the arm comes to rest where the hand left it (no spring pulls it back) ...
    p = np.c_[sim.log["p_x"], sim.log["p_y"], sim.log["p_z"]]
    moved = np.linalg.norm(p[-1] - p[int(np.searchsorted(t, 0.5))])
    assert moved > 0.005, moved
    last = t > t[-1] - 0.5
    speed = np.abs(r["qd"]).max(axis=1)
    assert speed[last].max() < 0.5 * speed[t > push.t0 + push.duration].max()   # coming to rest, damped
    assert abs(p[last][-1, 2] - p[last][0, 2]) < 1e-3                 # and does not sink
    # ... and holds gravity: the command is MuJoCo's gravity (+ tool) force at rest
    assert np.abs(r["tau"][-1] - r["bias"][-1]).max() <= 0.02 * np.abs(r["bias"][-1]).max() + 0.3


def _heavy_model(tmp_path, factor=1.4, links=("link3", "link4", "link5", "link6", "link7")) -> Path:
    """The bundled iiwa 14 with the mass and inertia of `links` scaled (a wrong controller model)."""
    s = IIWA_XML.read_text()
    for b in links:
        i = s.index(f'<body name="{b}"')
        j = s.index("<inertial", i)
        k = s.index("/>", j)
        el = re.sub(r'mass="([^"]+)"', lambda m: f'mass="{float(m.group(1)) * factor:.6g}"', s[j:k])
        el = re.sub(r'diaginertia="([^"]+)"',
                    lambda m: 'diaginertia="' + " ".join(f"{float(x) * factor:.6g}" for x in m.group(1).split()) + '"', el)
        s = s[:j] + el + s[k:]
    p = tmp_path / "iiwa14_heavy.xml"
    p.write_text(s)
    return p


def _gravity(xml: Path, q) -> np.ndarray:
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    d.qpos[:N] = q
    mujoco.mj_forward(m, d)
    return d.qfrc_bias[:N].copy()


@pytest.mark.parametrize("kind", ["mpic", "ic"])
def test_a_wrong_model_is_reported_as_model_mismatch(tmp_path, kind):
    heavy = _heavy_model(tmp_path)
    task = load_task(EXAMPLES / "circle.yaml", {"robot.controller_model": str(heavy), "robot.controller_ee_frame": "tip",
                                                "controller.type": kind, "duration": 2.0})
    sim = task.make_simulation()
    sim.run()
    e = sim.arm_controller.events()
    msgs = sim.safety_messages()
    assert not [m for m in msgs if m.startswith("collision")], msgs    # a wrong model is no collision
    mm = [m for m in msgs if m.startswith("model mismatch at t = ")]
    assert len(mm) == 1 and "kept running" in mm[0], msgs
    s = sim.arm_controller.settings
    # warm-up, then sustained for mismatch_time (+ the observer's rise)
    assert s.detection_warmup_time + s.mismatch_time - 0.01 <= e["mismatch_t"] <= s.detection_warmup_time + s.mismatch_time + 0.1
    fl = sim.flags[: sim.log.n]
    assert not np.any(fl & FaultFlag.BRAKE)                           # default: keeps running
    assert np.count_nonzero(fl & FaultFlag.MODEL_MISMATCH) == e["mismatch_steps"] > 0
    # oracle: the gravity torque the heavy model adds (MuJoCo on both files) at the pose then
    j = e["mismatch_joint"]
    k = int(np.searchsorted(sim.log.t, e["mismatch_t"]))
    qk = np.array([sim.log[f"q{i + 1}"][k] for i in range(N)])
    dg = _gravity(heavy, qk) - _gravity(IIWA_XML, qk)   # r = tau_ext: what the model expects, less what acts
    assert np.argmax(np.abs(dg) / sim.arm_controller.detection_thresholds["mismatch"]) == j
    assert e["mismatch_torque"] == pytest.approx(dg[j], rel=0.25, abs=1.0), (e["mismatch_torque"], dg)


def test_mismatch_stop_and_the_task_file_settings():
    t = parse_task({"duration": 0.2, "arm_controller": {"collision_compliant": True, "mismatch_stop": True,
                                                        "collision_fraction": 0.08}})
    s = t.make_simulation().arm_controller.settings
    assert s.collision_compliant and s.mismatch_stop and s.collision_fraction == 0.08
    with pytest.raises(ValueError, match=r"collision_max: must be >= collision_min"):
        parse_task({"duration": 0.2, "arm_controller": {"collision_max": 0.5}})
    with pytest.raises(ValueError, match="must be true or false"):
        parse_task({"duration": 0.2, "arm_controller": {"collision_compliant": 3}})


# ---------------------------------------------------------------- no false alarms
def _no_alarm(sim):
    sim.run()
    fl = sim.flags[: sim.log.n]
    alarms = [m for m in sim.safety_messages() if m.startswith(("collision", "model mismatch"))]
    assert not alarms, alarms
    assert not np.any(fl & (FaultFlag.COLLISION | FaultFlag.MODEL_MISMATCH))
    assert not np.any(fl & FaultFlag.BRAKE)


@pytest.mark.parametrize("task", sorted(p.name for p in EXAMPLES.glob("*.yaml")))
def test_no_false_alarm_on_the_example_tasks(task):
    """Every example task (the table and bar contacts of iiwa14_table.yaml, which the F/T sensor
    measures; the FR3 circle; variable stiffness) runs without a collision or mismatch alarm."""
    _no_alarm(load_task(EXAMPLES / task).make_simulation())


@pytest.mark.parametrize("kind", ["ic", "mpic"])
def test_no_false_alarm_on_the_fr3_at_the_table_and_bar(kind):
    """The FR3 (1 kHz) on the table task with the bar: the lighter arm's thresholds are lower
    (5.2 N m on joints 1-4); measured margin: 0.68 of the threshold under IC."""
    _no_alarm(load_task(EXAMPLES / "iiwa14_table.yaml", {"robot.model": "fr3", "controller.rate": 1000,
                                                         "controller.type": kind}).make_simulation())


def _paper_case(name, kind):
    from mpic.experiments import reproduce as R
    ctrl = "ic" if kind == "ic" else R.make_mpic(R.make_limits(R.CASES[name]))
    return Simulation(ctrl, lambda s: R.make_reference(s.p0, R.PATH), model=R.build_model(),
                      duration=R.PATH.duration, control_rate=1.0 / R.DT, horizon=R.HORIZON, seed=0)


@pytest.mark.parametrize("kind", ["ic", "mpic"])
def test_no_false_alarm_on_the_paper_case_with_the_bar(kind):
    """The paper's case 1 (mpic reproduce): the probe pressed into the table and over the bar."""
    _no_alarm(_paper_case("unconstrained", kind))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["position", "velocity", "input"])
@pytest.mark.parametrize("kind", ["ic", "mpic"])
def test_no_false_alarm_on_the_other_paper_cases(name, kind):
    _no_alarm(_paper_case(name, kind))
