"""Task files (mpic.tasks): schema validation messages with YAML paths, builders, CLI."""
from pathlib import Path

import numpy as np
import pytest

import mpic
from mpic.tasks import ConfigError, load_task, parse_task
from mpic.references import CircleReference, ConstantReference, PolynomialPathReference
from mpic.cli.simulate import main as simulate_main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _write(tmp_path, text, name="task.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# (YAML text, expected message substrings: one per problem, each with its YAML path)
BAD = [
    ("limits: {velocity_max: [0.1, 0.1, -1]}", ["limits.velocity_max[2]: must be > 0, got -1"]),
    ("limits: {velocity_min: [0.1, -0.1, -0.1]}", ["limits.velocity_min[0]: must be < 0, got 0.1"]),
    ("limits: {acceleration_max: 0}", ["limits.acceleration_max[0]: must be > 0, got 0"]),
    ("limits: {delta_u_min: [-0.1, -0.1, 'x']}", ["limits.delta_u_min[2]: must be a number or null, got 'x'"]),
    ("limits: {jerk_max: [1, 2]}", ["limits.jerk_max: must have 3 or 6 values, got 2"]),
    ("limits: {position_min: [0, 0, 0.1], position_max: [1, 1, 0]}",
     ["limits.position_min[2]: must be < position_max[2], got 0.1 >= 0"]),
    ("limits: {position_min: [0, 0, 0], position_max: [1, 1, 1, 1, 1, 1]}",
     ["limits.position_max: must have as many values as position_min (3), got 6"]),
    ("limits: {delta_u_max: 0.1, jerk_max: 50}", ["limits.jerk_max: give either delta_u_max or jerk_max, not both"]),
    ("limits: {force_max: [10, -1, 10]}", ["limits.force_max[1]: must be > 0, got -1"]),
    ("limits: {soft_position: maybe}", ["limits.soft_position: must be true or false, got 'maybe'"]),
    ("limits: {position_frame: world}", ["limits.position_frame: must be one of 'task' or 'start', got 'world'"]),
    ("limits: {speed_limit: {preset: chestt}}", ["limits.speed_limit.preset: unknown preset 'chestt' (did you mean 'chest'?)"]),
    ("limits: {speed_limit: {preset: hand, payload: -1}}", ["limits.speed_limit.payload: must be >= 0, got -1"]),
    ("limits: {speed_limit: {}}", ["limits.speed_limit.preset: required"]),
    ("limits: {velocty_max: 1}", ["limits.velocty_max: unknown key (did you mean 'velocity_max'?)"]),
    ("impedance: {mass: [5, 5, 5, 2, 2]}", ["impedance.mass: must be 6 values (x y z rx ry rz) or a 6x6 matrix, got 5 values"]),
    ("impedance: {damping: [1, 1, 0, 1, 1, 1]}", ["impedance.damping[2]: must be > 0, got 0"]),
    ("impedance: {stiffness: [[1,2,0,0,0,0],[0,1,0,0,0,0],[0,0,1,0,0,0],[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,1]]}",
     ["impedance.stiffness: matrix must be symmetric"]),
    ("impedance: {stiffness: [[1,2,0,0,0,0],[2,1,0,0,0,0],[0,0,1,0,0,0],[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,1]]}",
     ["impedance.stiffness: matrix must be positive definite"]),
    ("impedance: {mass: [[1,0,0,0,0,0],[0,1,0,0,0],[0,0,1,0,0,0],[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,1]]}",
     ["impedance.mass[1]: matrix row must have 6 values, got 5"]),
    ("impedance: {mass: [1, 1, 1, 1, 1, .nan]}", ["impedance.mass[5]: must be a finite number, got nan"]),
    ("controller: {type: pid}", ["controller.type: must be one of 'ic' or 'mpic', got 'pid'"]),
    ("controller: {horizon: 0}", ["controller.horizon: must be >= 1, got 0"]),
    ("controller: {horizon: 2.5}", ["controller.horizon: must be an integer, got 2.5"]),
    ("controller: {rate: -500}", ["controller.rate: must be > 0, got -500"]),
    ("controller: {rate: fast}", ["controller.rate: must be a number, got 'fast'"]),
    ("controller: {weight: [1, 1, 1]}", ["controller.weight: must be 6 values (x y z rx ry rz) or a 6x6 matrix, got 3 values"]),
    ("controller: {lookahead_steps: -2}", ["controller.lookahead_steps: must be -1 (auto) or in 0..10000, got -2"]),
    ("controller: {backend: osqp}", ["controller.backend: must be one of 'dual_active_set' or 'qpoases', got 'osqp'"]),
    ("robot: {model: nosuch.xml}", ["robot.model: no such file", "built-in names: iiwa14, fr3"]),
    ("robot: {model: task.yaml}", ["robot.model: expected an MJCF (.xml) or URDF (.urdf) file"]),
    ("robot: {ee_offset: [0, 0]}", ["robot.ee_offset: must have 3 values [m], got 2"]),
    ("robot: {torque_limits: [1, 0]}", ["robot.torque_limits[1]: must be > 0, got 0"]),
    ("robot: {home: [0, 0, x]}", ["robot.home[2]: must be a finite number [rad], got 'x'"]),
    ("robot: {home: 3}", ["robot.home: must be a keyframe name or a list of joint angles, got 3"]),
    ("robot: {friction: none}", ["robot.friction: must be one of 'compensated' or 'keep', got 'none'"]),
    ("robot: {controller_model: task.yaml}", ["robot.controller_ee_frame: required with controller_model",
                                              "robot.controller_model: expected an MJCF"]),
    ("reference: {type: spiral}", ["reference.type: must be one of 'hold', 'circle' or 'waypoints', got 'spiral'"]),
    ("reference: {type: circle}", ["reference.radius: required for type circle", "reference.period: required for type circle"]),
    ("reference: {type: circle, radius: -0.1, period: 2}", ["reference.radius: must be > 0, got -0.1"]),
    ("reference: {type: circle, radius: 0.1, period: 2, plane: xw}", ["reference.plane: must be one of"]),
    ("reference: {type: circle, radius: 0.1, period: 2, center: [0, 0]}", ["reference.center: must have 3 values [m], got 2"]),
    ("reference: {type: hold, radius: 0.1}", ["reference.radius: only for type circle (type is hold)"]),
    ("reference: {type: waypoints}", ["reference.points: required for type waypoints", "reference.durations: required for type waypoints"]),
    ("reference: {type: waypoints, points: [[0, 0, 0.1], [0, 0]], durations: [1, 0]}",
     ["reference.points[1]: must have 3 or 6 values, got 2", "reference.durations[1]: must be > 0 [s], got 0"]),
    ("reference: {type: waypoints, points: [[0, 0, 0.1]], durations: [1, 1]}",
     ["reference.durations: must have one value per point (1), got 2"]),
    ("reference: {start: -1}", ["reference.start: must be >= 0, got -1"]),
    ("scene: {timestep: 0.002}", ["scene.timestep: must be <= 0.001, got 0.002"]),
    ("scene: {table: false, obstacle: {center: [0, 0]}}", ["scene.obstacle: needs table: true"]),
    ("scene: {obstacle: {center: [0], half_size: [0.1, 0, 0.1]}}",
     ["scene.obstacle.center: must have 2 values (x, y) [m], got 1", "scene.obstacle.half_size[1]: must be > 0, got 0"]),
    ("scene: {obstacle: 3}", ["scene.obstacle: must be a mapping (key: value), got 3"]),
    ("duration: 0", ["duration: must be > 0, got 0"]),
    ("limits: [1, 2]", ["limits: must be a mapping (key: value), got [1, 2]"]),
    ("[1, 2]", ["(top level): must be a mapping (key: value), got [1, 2]"]),
    ("limits: {velocity_max: [1, 1\n", ["YAML syntax error: line"]),
    ("colour: red", ["colour: unknown key"]),
]


@pytest.mark.parametrize("text, expected", BAD, ids=[b[1][0].split(":")[0] + f"-{i}" for i, b in enumerate(BAD)])
def test_bad_file_gives_message_with_yaml_path(tmp_path, text, expected):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load_task(p)
    msg = str(ei.value)
    assert isinstance(ei.value, ValueError)
    for sub in expected:
        assert sub in msg, msg
    # one message per problem: as many lines as problems
    assert len(ei.value.problems) >= 1 and msg.count("\n  ") == len(ei.value.problems)


def test_all_problems_at_once(tmp_path):
    p = _write(tmp_path, """
limits: {velocity_max: [0.1, 0.1, -1], force_max: -3}
controller: {horizon: 0, type: mpc}
impedance: {mass: [1, 1, 1, 1, 1, -1]}
reference: {type: circle, radius: 0.1}
scene: {timestep: 0.01}
""")
    with pytest.raises(ConfigError) as ei:
        load_task(p)
    got = ei.value.problems
    want = ["limits.velocity_max[2]: must be > 0, got -1", "limits.force_max[0]: must be > 0, got -3",
            "controller.horizon: must be >= 1, got 0", "controller.type: must be one of",
            "impedance.mass[5]: must be > 0, got -1", "reference.period: required for type circle",
            "scene.timestep: must be <= 0.001, got 0.01"]
    for w in want:
        assert any(w in g for g in got), (w, got)
    assert len(got) == len(want) + 2     # force_max -3 -> x, y, z


def test_missing_file():
    with pytest.raises(ConfigError, match="no such file"):
        load_task("/nonexistent/task.yaml")


def test_cli_prints_every_problem_and_exits_2(tmp_path, capsys):
    p = _write(tmp_path, "limits: {velocity_max: [0.1, 0.1, -1]}\ncontroller: {horizon: 0}\n")
    assert simulate_main([str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "limits.velocity_max[2]: must be > 0, got -1" in err
    assert "controller.horizon: must be >= 1, got 0" in err
    assert simulate_main([str(EXAMPLES / "circle.yaml"), "--depth", "0.01"]) == 2
    assert "--depth: only for the built-in table task" in capsys.readouterr().err


def test_builders_defaults():
    t = parse_task({})
    assert t.make_controller(0.002).horizon == 5
    imp = t.make_impedance()
    assert isinstance(imp, mpic.Impedance)
    assert isinstance(t.make_reference(np.zeros(6)), ConstantReference)
    t_ic = parse_task({"controller": {"type": "ic"}})
    assert t_ic.make_controller(0.001) == "ic"


def test_make_limits_fields_and_units():
    t = parse_task({"limits": {
        "position_min": [-0.1, None, -0.2], "position_max": 0.3,
        "velocity_min": -0.05, "velocity_max": [0.05, 0.05, 0.05, 1, 1, 1],
        "acceleration_min": [-2, -2, -2], "jerk_min": -50, "jerk_max": [40, 40, 40, 40, 40, 40],
        "force_max": 10, "soft_velocity": False}, "controller": {"rate": 1000}})
    lim = t.make_limits()
    assert np.allclose(lim.position_min, [-0.1, -np.inf, -0.2, -np.inf, -np.inf, -np.inf])
    assert np.allclose(lim.position_max, [0.3, 0.3, 0.3, np.inf, np.inf, np.inf])
    assert np.allclose(lim.velocity_max, [0.05, 0.05, 0.05, 1, 1, 1])
    assert np.allclose(lim.delta_u_min[:3], -50 * 0.001) and np.allclose(lim.delta_u_max, 0.04)
    assert np.all(np.isinf(lim.delta_u_min[3:]))
    assert np.allclose(lim.force_max[:3], 10) and not lim.soft_velocity and lim.soft_position
    assert np.allclose(t.make_limits(0.002).delta_u_max, 0.08)          # jerk * dt
    s = parse_task({"limits": {"position_frame": "start", "position_min": [-0.01, -0.01, -0.01]}})
    with pytest.raises(ValueError, match="position_frame"):
        s.make_limits()
    assert np.allclose(s.make_limits(0.002, [1, 2, 3]).position_min[:3], [0.99, 1.99, 2.99])
    sp = parse_task({"limits": {"speed_limit": {"preset": "reduced"}}}).make_limits()
    assert len(sp.velocity_direction_max) >= 12


def test_matrix_impedance_and_weight():
    K = (np.eye(6) * 300 + 10 * (np.ones((6, 6)) - np.eye(6)) / 5).tolist()
    t = parse_task({"impedance": {"stiffness": K}, "controller": {"weight": 2.0}})
    out = t.make_controller(0.002).update(np.zeros(18), np.zeros(6), np.zeros(18), np.zeros(6))
    assert np.all(np.isfinite(out.u))


def test_references_relative_to_p0():
    p0 = np.array([0.1, -0.2, 0.05, 0, 0, 0])
    c = parse_task({"reference": {"type": "circle", "radius": 0.05, "period": 4, "start": 0.5,
                                  "turns": 1, "ramp": 1}}).make_reference(p0)
    assert isinstance(c, CircleReference)
    P, V, A = c.horizon(0.0, 0.002, 5)
    assert P.shape == (5, 6) and np.allclose(P, p0) and np.allclose(V, 0)
    t = np.linspace(0, 6, 6001)
    P, V, A = c.sample(t)
    r = np.linalg.norm(P[:, :2] - (p0[:2] - [0.05, 0]), axis=1)
    assert np.allclose(r, 0.05) and np.allclose(P[-1], p0, atol=1e-9)   # one turn, back at p0
    assert np.abs(np.gradient(P[:, 1], t) - V[:, 1]).max() < 1e-3
    assert np.abs(V[:, :2]).max() == pytest.approx(2 * np.pi * 0.05 / 4, rel=1e-3)
    w = parse_task({"reference": {"type": "waypoints", "points": [[0, 0, -0.1], [0.1, 0, -0.1]],
                                  "durations": [1, 2]}}).make_reference(p0)
    assert isinstance(w, PolynomialPathReference)
    assert np.allclose(w(3.0)[0][:3], p0[:3] + [0.1, 0, -0.1]) and np.allclose(w(0.0)[0], p0)


def test_examples_validate():
    for f in sorted(EXAMPLES.glob("*.yaml")):
        t = load_task(f)
        assert t.make_reference(np.zeros(6)) is not None
        if t.controller.type == "mpic":
            assert t.make_controller().horizon == t.controller.horizon


def test_overrides_apply_before_validation():
    t = load_task(EXAMPLES / "circle.yaml", {"controller.type": "ic", "duration": 1.0})
    assert t.controller.type == "ic" and t.duration == 1.0
    with pytest.raises(ConfigError, match="controller.horizon: must be >= 1"):
        load_task(EXAMPLES / "circle.yaml", {"controller.horizon": 0})
