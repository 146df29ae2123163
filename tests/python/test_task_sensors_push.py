"""Task-file sections of the sensor model (`sensors:`), a hand push (`push:`) and an unknown
payload (`scene.payload`, a payload error): validated with dotted paths, passed to the
simulation, and reachable as sweep paths."""
import subprocess
import sys

import numpy as np
import pytest

import mpic.tasks as C


def test_sensors_and_push_reach_the_simulation():
    t = C.parse_task({"duration": 0.2, "sensors": {"force_cutoff_hz": 200, "velocity_cutoff_hz": 30,
                                                  "ft_noise_force": 0.0, "ft_bias": [0, 0, 0.1, 0, 0, 0]},
                      "push": {"t0": 0.1, "force": 10, "direction": [0, 0, 1]}})
    sim = t.make_simulation()
    dt = sim.dt
    assert sim.sensors.force_filter.alpha == pytest.approx(1 - np.exp(-2 * np.pi * 200 * dt))
    assert sim.sensors.joints.filter.alpha == pytest.approx(1 - np.exp(-2 * np.pi * 30 * dt))
    assert type(sim.disturbance).__name__ == "HandPush" and sim.disturbance.force == 10.0
    default = C.parse_task({"duration": 0.2}).make_simulation()
    assert default.sensors.force_filter is None and default.disturbance is None   # raw F/T, no push


def test_a_push_in_the_task_file_pushes_the_tool():
    base = {"duration": 1.0, "controller": {"type": "ic"}, "scene": {"table": False}}
    quiet = C.parse_task(base).make_simulation().run()
    pushed = C.parse_task({**base, "push": {"t0": 0.3, "duration": 0.4, "force": 20,
                                           "direction": [1, 0, 0]}}).make_simulation().run()
    t = pushed["t"]
    w = (t > 0.45) & (t < 0.65)
    # the tool yields along +x against the push (IC: eq. 5 with the hand's force), the quiet run holds
    assert np.abs(quiet["p_x"][w]).max() < 1e-3
    assert pushed["p_x"][w].min() > 0.01


@pytest.mark.parametrize("doc, path", [
    ({"sensors": {"force_cutoff_hz": 0}}, "sensors.force_cutoff_hz"),
    ({"sensors": {"ft_bias": [1, 2, 3]}}, "sensors.ft_bias"),
    ({"sensors": {"ft_noise_force": -0.1}}, "sensors.ft_noise_force"),
    ({"push": {"force": 5}}, "push.t0"),
    ({"push": {"t0": 1, "direction": [0, 0, 0]}}, "push.direction"),
    ({"scene": {"payload": {"mass": -0.1}}}, "scene.payload.mass"),
    ({"scene": {"payload": {"mass": 1, "com": [0, 0]}}}, "scene.payload.com"),
    ({"scene": {"payload": {"weight": 1}}}, "scene.payload.weight"),
])
def test_bad_sensor_and_push_values_are_named(doc, path):
    with pytest.raises(C.ConfigError, match=path.replace(".", r"\.")):
        C.parse_task(doc)


def test_sweep_accepts_sensor_paths_and_rejects_bad_values(tmp_path):
    task = tmp_path / "t.yaml"
    task.write_text("duration: 0.1\ncontroller: {type: ic}\nscene: {table: false}\n")
    bad = subprocess.run([sys.executable, "-m", "mpic.cli", "sweep", str(task), "--grid",
                          "sensors.force_cutoff_hz=-5", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "force_cutoff_hz" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    ok = subprocess.run([sys.executable, "-m", "mpic.cli", "sweep", str(task), "--grid",
                         "sensors.force_cutoff_hz=30,200", "--workers", "1", "--quiet",
                         "--out", str(tmp_path / "ok")], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "ok" / "results.csv").is_file()


def test_an_unknown_payload_sags_the_tool_by_its_weight_over_the_stiffness():
    """Oracle: eq. 5 at rest, K_v (p_r - p) = f_ext with f_ext = m g along +z (the tool holds
    the payload up): the hold pose sinks by m g / K_z.  The controller's tool calibration and
    model leave the payload out (only the plant carries it)."""
    base = {"duration": 3.0, "controller": {"type": "ic"}, "scene": {"table": False},
            "sensors": {"ft_noise_force": 0.0, "ft_noise_torque": 0.0}}
    m = 0.4
    t0 = C.parse_task(base)
    t1 = C.parse_task({**base, "scene": {"table": False, "payload": {"mass": m, "com": [0.0, 0.0, 0.02]}}})
    s0, s1 = t0.make_simulation(), t1.make_simulation()
    assert s1.sensors.ft.tool_mass == pytest.approx(s0.sensors.ft.tool_mass, abs=1e-12)
    np.testing.assert_allclose(s1.sensors.ft.tool_com, s0.sensors.ft.tool_com, atol=1e-12)
    l0, l1 = s0.run(), s1.run()
    w = l0["t"] > 2.5
    k_z = t0.impedance_dict()["stiffness"][2]
    sag = l0["p_z"][w].mean() - l1["p_z"][w].mean()
    assert sag == pytest.approx(m * 9.81 / k_z, rel=0.02)
    assert l1["f_z"][w].mean() == pytest.approx(m * 9.81, rel=0.02)
