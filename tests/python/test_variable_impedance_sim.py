"""Online variable impedance in task files and the simulation: impedance.schedule (time or
contact), the energy tank (tank:), the log columns (CSV and MCAP) and the figure.

The expected stiffness of every tick is computed here from the schedule's definition (and, for
the contact schedule, from the logged force with the hysteresis rule), not copied from outputs.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

import mpic
from mpic.tasks import ConfigError, load_task, parse_task
from mpic.logs.log import COLUMNS, IMPEDANCE_COLUMNS, columns, read_csv, read_mcap
from mpic.sim import HandPush
from mpic.cli.simulate import main as simulate_main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "variable_stiffness.yaml"

BASE_K = [300.0, 300.0, 50.0, 500.0, 500.0, 500.0]     # the default impedance of a task file
K_A = [600.0, 500.0, 100.0, 500.0, 500.0, 500.0]
K_B = [200.0, 250.0, 80.0, 400.0, 400.0, 400.0]
D_B = [60.0, 60.0, 30.0, 60.0, 60.0, 60.0]


def _problems(data):
    with pytest.raises(ConfigError) as ei:
        parse_task(data)
    return ei.value.problems


# ---------------------------------------------------------------------------- validation
BAD = [
    ({"impedance": {"schedule": {"type": "time", "points": [{"t": 2.0, "stiffness": K_A},
                                                            {"t": 1.0, "stiffness": K_B}]}}},
     "impedance.schedule.points[1].t: must be > points[0].t (2 s)"),
    ({"impedance": {"schedule": {"type": "time", "points": [{"t": 1.0, "stiffness": K_A},
                                                            {"t": 1.0, "stiffness": K_B}]}}},
     "impedance.schedule.points[1].t: must be > points[0].t (1 s)"),
    ({"impedance": {"schedule": {"type": "time", "points": [{"t": -1.0, "stiffness": K_A}]}}},
     "impedance.schedule.points[0].t: must be >= 0, got -1"),
    ({"impedance": {"schedule": {"type": "time", "points": [{"stiffness": K_A}]}}},
     "impedance.schedule.points[0].t: required"),
    ({"impedance": {"schedule": {"type": "time", "points": [{"t": 1.0}]}}},
     "impedance.schedule.points[0]: must give at least one of mass, damping, stiffness"),
    ({"impedance": {"schedule": {"type": "time"}}}, "impedance.schedule.points: required for type time"),
    ({"impedance": {"schedule": {"type": "time", "points": []}}},
     "impedance.schedule.points: needs at least one point"),
    ({"impedance": {"schedule": {"points": [{"t": 1.0, "stiffness": K_A}]}}},
     "impedance.schedule.type: required"),
    ({"impedance": {"schedule": {"type": "ramp"}}},
     "impedance.schedule.type: must be one of 'time' or 'contact', got 'ramp'"),
    ({"impedance": {"schedule": {"type": "time", "interpolation": "cubic",
                                 "points": [{"t": 1.0, "stiffness": K_A}]}}},
     "impedance.schedule.interpolation: must be one of 'constant' or 'linear', got 'cubic'"),
    ({"impedance": {"schedule": {"type": "time", "points": [{"t": 1.0, "stiffness": [1, 1, -1, 1, 1, 1]}]}}},
     "impedance.schedule.points[0].stiffness[2]: must be > 0, got -1"),
    ({"impedance": {"schedule": {"type": "contact", "contact": {"stiffness": K_B}}}},
     "impedance.schedule.force_threshold: required for type contact"),
    ({"impedance": {"schedule": {"type": "contact", "force_threshold": 3.0}}},
     "impedance.schedule.contact: required for type contact"),
    ({"impedance": {"schedule": {"type": "contact", "force_threshold": 3.0, "release_threshold": 4.0,
                                 "contact": {"stiffness": K_B}}}},
     "impedance.schedule.release_threshold: must be <= force_threshold (3 N), got 4"),
    ({"impedance": {"schedule": {"type": "contact", "force_threshold": 0.0, "contact": {"stiffness": K_B}}}},
     "impedance.schedule.force_threshold: must be > 0, got 0"),
    ({"impedance": {"schedule": {"type": "contact", "force_threshold": 3.0,
                                 "contact": {"stiffness": [1, 2, 3, 4, 5]}}}},
     "impedance.schedule.contact.stiffness: must be 6 values (x y z rx ry rz) or a 6x6 matrix, got 5 values"),
    ({"impedance": {"schedule": {"type": "contact", "force_threshold": 3.0, "contact": {}}}},
     "impedance.schedule.contact: must give at least one of mass, damping, stiffness"),
    ({"impedance": {"schedule": {"type": "contact", "force_threshold": 3.0, "contact": {"stiffness": K_B},
                                 "points": [{"t": 1.0, "stiffness": K_A}]}}},
     "impedance.schedule.points: only for type time (type is contact)"),
    ({"impedance": {"schedule": {"type": "contact", "force_treshold": 3.0}}},
     "impedance.schedule.force_treshold: unknown key (did you mean 'force_threshold'?)"),
    ({"tank": {"energy": 0.1, "energy_min": 0.2}}, "tank.energy_min: must be <= energy (0.1 J), got 0.2"),
    ({"tank": {"energy": 1.0, "energy_min": 0.2, "energy_max": 0.5}},
     "tank.energy_max: must be >= energy (1 J), got 0.5"),
    ({"tank": {"energy_min": 0.2}}, "tank.energy: required"),
    ({"tank": {"energy": 1.0}}, "tank.energy_min: required"),
    ({"tank": {"energy": 1.0, "energy_min": -0.1}}, "tank.energy_min: must be >= 0, got -0.1"),
    ({"tank": {"energy": 1.0, "energy_min": 0.1, "energy_max": float("nan")}},
     "tank.energy_max: must not be NaN"),
]


@pytest.mark.parametrize("data, expected", BAD, ids=[b[1].split(":")[0] + f"-{i}" for i, b in enumerate(BAD)])
def test_bad_schedule_or_tank_named_with_its_path(data, expected):
    probs = _problems(data)
    assert any(expected in p for p in probs), probs


def test_good_sections_parse_and_build():
    t = parse_task({"impedance": {"schedule": {"type": "time", "interpolation": "linear",
                                               "points": [{"t": 0.0, "damping": D_B}, {"t": 1.0, "stiffness": K_A}]}},
                    "tank": {"energy": 1.0, "energy_min": 0.5}})
    assert t.variable_impedance and t.tank.cap == np.inf
    tank = t.make_tank()
    assert isinstance(tank, mpic.EnergyTank) and tank.energy == 1.0 and tank.energy_min == 0.5
    sched = t.make_impedance_schedule()
    # the omitted values of a point are the base ones (not the previous point's)
    assert np.allclose(np.diag(sched(0.0).damping), D_B) and np.allclose(np.diag(sched(0.0).stiffness), BASE_K)
    assert np.allclose(np.diag(sched(1.0).stiffness), K_A)
    assert np.allclose(np.diag(sched(1.0).damping), [77.5, 77.5, 31.6, 63.2, 63.2, 63.2])
    assert np.allclose(np.diag(sched(0.25).stiffness), 0.75 * np.array(BASE_K) + 0.25 * np.array(K_A))
    assert not parse_task({}).variable_impedance
    assert parse_task({}).make_tank() is None and parse_task({}).make_impedance_schedule() is None


def test_cli_exits_2_on_a_bad_tank(tmp_path, capsys):
    p = tmp_path / "task.yaml"
    p.write_text("tank: {energy: 0.1, energy_min: 0.2}\n"
                 "impedance: {schedule: {type: contact, force_threshold: 2, release_threshold: 3, "
                 "contact: {stiffness: [100, 100, 100, 500, 500, 500]}}}\n")
    assert simulate_main([str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "tank.energy_min: must be <= energy (0.1 J), got 0.2" in err
    assert "impedance.schedule.release_threshold: must be <= force_threshold (2 N), got 3" in err


# ---------------------------------------------------------------------------- simulation
def _diag_of_controller(store):
    """callback recording the diagonal of K_v the MPIC holds after every step"""
    def cb(sim, k):
        store.append(np.diag(sim.controller.impedance.stiffness).copy())
    return cb


@pytest.mark.parametrize("interpolation", ["constant", "linear"])
def test_time_schedule_applied_stiffness_follows_the_definition(interpolation):
    t1, t2 = 0.2, 0.4
    task = parse_task({"duration": 0.6, "impedance": {"schedule": {
        "type": "time", "interpolation": interpolation,
        "points": [{"t": t1, "stiffness": K_A}, {"t": t2, "stiffness": K_B, "damping": D_B}]}}})
    held = []
    sim = task.make_simulation(callback=_diag_of_controller(held))
    log = sim.run()
    assert log.columns == columns(7) + list(IMPEDANCE_COLUMNS)
    t = log.t
    base, A, B = np.array(BASE_K), np.array(K_A), np.array(K_B)
    if interpolation == "constant":
        want = np.where((t < t1)[:, None], base, np.where((t < t2)[:, None], A, B))
        away = np.min(np.abs(t[:, None] - np.array([t1, t2])), axis=1) > 1e-9   # not on a switch
    else:
        s1 = np.clip(t / t1, 0, 1)[:, None]
        s2 = np.clip((t - t1) / (t2 - t1), 0, 1)[:, None]
        want = np.where((t < t1)[:, None], (1 - s1) * base + s1 * A, (1 - s2) * A + s2 * B)
        away = np.ones(len(t), bool)
    got = np.hstack([log.block("stiffness_applied"), log.data[:log.n, [log.index[f"stiffness_applied_r{a}"]
                                                                          for a in "xyz"]]])
    assert np.allclose(got[away], want[away], rtol=1e-12, atol=1e-9)
    assert np.allclose(log.block("stiffness_desired")[away], want[away, :3], rtol=1e-12, atol=1e-9)
    # the controller itself holds what the log says (set_impedance reached the MPIC)
    assert np.allclose(np.array(held)[away], want[away], rtol=1e-12, atol=1e-9)
    assert np.allclose(np.diag(sim.controller.impedance.damping), D_B)
    assert np.all(np.isnan(log["tank_energy"])) and np.all(log["tank_limited"] == 0)
    n_ramp = int(round((t2 - 0.0) / task.dt))
    assert sim.variable_impedance.changes == (2 if interpolation == "constant" else n_ramp)


def test_no_schedule_no_tank_keeps_the_columns_and_the_run():
    plain = parse_task({"duration": 0.3})
    sim = plain.make_simulation()
    log = sim.run()
    assert sim.variable_impedance is None and log.columns == list(COLUMNS)
    # a schedule whose only point equals the base: same run (up to the wall-clock column), no change
    same = parse_task({"duration": 0.3, "impedance": {"schedule": {"type": "time", "points": [
        {"t": 0.1, "stiffness": BASE_K}]}}}).make_simulation()
    log2 = same.run()
    assert same.variable_impedance.changes == 0
    keep = [i for i, c in enumerate(COLUMNS) if c != "solve_time"]
    assert np.array_equal(log.data[:, keep], log2.data[:, keep])


def test_schedule_needs_the_core_controller():
    from oracles import NumpyImpedanceController
    from mpic.sim import Simulation
    from mpic.controllers import PAPER_IMPEDANCE
    ctrl = NumpyImpedanceController(**PAPER_IMPEDANCE)
    sched = parse_task({"impedance": {"schedule": {"type": "time", "points": [{"t": 0.1, "stiffness": K_A}]}}})
    with pytest.raises(ValueError, match="impedance_schedule / tank: need the core IC or MPIC"):
        Simulation(ctrl, duration=0.1, impedance_schedule=sched.make_impedance_schedule())


CONTACT = {
    "duration": 1.6,
    "impedance": {"mass": [5, 5, 5, 2, 2, 2], "damping": [155, 155, 155, 63.2, 63.2, 63.2],
                  "stiffness": [1200, 1200, 1200, 500, 500, 500],
                  "schedule": {"type": "contact", "force_threshold": 3.0, "release_threshold": 0.3,
                               "contact": {"stiffness": [300, 300, 250, 500, 500, 500],
                                           "damping": [77.5, 77.5, 70.7, 63.2, 63.2, 63.2]}}},
    "controller": {"type": "ic"},
    "reference": {"type": "waypoints", "start": 0.1, "points": [[0, 0, -0.075], [0, 0, 0]],
                  "durations": [0.8, 0.6]},
}


def test_contact_schedule_softens_at_contact():
    task = parse_task(CONTACT)
    log = task.make_simulation().run()
    fn = np.linalg.norm(log.block("f"), axis=1)         # the force the schedule saw (meas.f)
    state, want = False, []
    for x in fn:                                         # the hysteresis rule of the definition
        state = (x >= 0.3) if state else (x > 3.0)
        want.append(state)
    want = np.array(want)
    assert want.any() and not want[0], "the tool should touch the table and start in free motion"
    K = np.where(want[:, None], [300, 300, 250], [1200, 1200, 1200])
    assert np.array_equal(log.block("stiffness_applied"), K)
    k0 = int(np.argmax(want))                            # first contact tick: soft from there
    assert np.all(log.block("stiffness_applied")[:k0] == 1200)
    assert np.allclose(log.block("stiffness_applied")[k0], [300, 300, 250])
    assert log["p_z"][k0] < 0.002                         # at the table top (task z = 0)
    assert want[-1] == False  # noqa: E712  (lifted off at the end: stiff again)


def _pushed_tank_task(tank):
    d = {"duration": 0.8, "controller": {"type": "ic"},
         "impedance": {"schedule": {"type": "time", "points": [
             {"t": 0.5, "stiffness": [3000, 3000, 3000, 500, 500, 500], "damping": [250, 250, 250, 63.2, 63.2, 63.2]}]}}}
    if tank is not None:
        d["tank"] = tank
    return parse_task(d)


def test_tank_limits_the_stiffening_and_stays_above_energy_min():
    tank = {"energy": 0.3, "energy_min": 0.2, "energy_max": 0.4}
    push = HandPush(0.1, duration=2.0, force=15.0, direction=(1, 0, 0))   # stretches the x spring
    sim = _pushed_tank_task(tank).make_simulation(disturbance=push)
    log = sim.run()
    E, lim = log["tank_energy"], log["tank_limited"]
    assert np.all(np.isfinite(E)) and E[0] == pytest.approx(0.3, abs=1e-3)
    assert lim.max() == 1 and set(np.unique(lim)) <= {0.0, 1.0}
    assert np.all(E >= 0.2 - 1e-9) and np.all(E <= 0.4 + 1e-12)
    ka, kd = log.block("stiffness_applied"), log.block("stiffness_desired")
    t = log.t
    assert np.all(kd[t >= 0.5] == 3000) and np.all(kd[t < 0.5] == BASE_K[:3])
    k = int(np.argmax(lim > 0))
    assert t[k] == pytest.approx(0.5)                    # the first change is the limited one
    assert np.all(ka[k] < 3000) and np.all(ka[k] >= BASE_K[:3])
    # the stiffening the tank paid at that tick: 1/2 e' (K_new - K_old) e (the mass did not change)
    # is what the tank held above energy_min
    e = log.block("pr")[k] - log.block("p")[k]
    spent = 0.5 * np.sum((ka[k] - ka[k - 1]) * e ** 2)
    assert spent == pytest.approx(E[k - 1] - 0.2, rel=1e-6)
    # the same run without a tank jumps to the desired stiffness at once
    free = _pushed_tank_task(None).make_simulation(disturbance=HandPush(0.1, duration=2.0, force=15.0,
                                                                       direction=(1, 0, 0))).run()
    assert np.all(free.block("stiffness_applied")[free.t >= 0.5] == 3000)
    assert np.all(np.isnan(free["tank_energy"]))


def test_tank_without_schedule_never_changes_the_impedance():
    sim = parse_task({"duration": 0.4, "tank": {"energy": 1.0, "energy_min": 0.5}}).make_simulation()
    log = sim.run()
    assert sim.variable_impedance.changes == 0 and np.all(log["tank_limited"] == 0)
    assert np.all(log.block("stiffness_applied") == BASE_K[:3]) and np.all(log["tank_energy"] >= 1.0 - 1e-9)


# ---------------------------------------------------------------------------- logs and figure
def test_new_columns_round_trip_mcap_and_csv(tmp_path):
    d = copy.deepcopy(CONTACT)
    d["duration"] = 1.0
    d["tank"] = {"energy": 0.01, "energy_min": 0.005, "energy_max": 0.015}
    task = parse_task(d)
    log_m = task.make_simulation(out=tmp_path / "run.mcap").run()
    log_c = task.make_simulation(out=tmp_path / "run.csv").run()
    back = read_mcap(tmp_path / "run.mcap")
    assert back.columns == log_m.columns and back.n == log_m.n
    for c in IMPEDANCE_COLUMNS:
        assert np.array_equal(back[c], log_m[c], equal_nan=True), c
    assert np.array_equal(back.data[:, 1:], log_m.data[:, 1:], equal_nan=True)   # MCAP: exact
    assert np.allclose(back.t, log_m.t, rtol=0, atol=1e-12)                       # t from log_time [ns]
    csv = read_csv(tmp_path / "run.csv")
    assert csv.columns == log_c.columns
    for c in IMPEDANCE_COLUMNS:
        assert np.allclose(csv[c], log_c[c], rtol=1e-9, equal_nan=True), c
    # the MCAP has the /impedance channel with the four fields
    from mcap.reader import make_reader
    with open(tmp_path / "run.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    chans = {ch.topic: ch for ch in summary.channels.values()}
    assert chans["/impedance"].metadata["columns"].split(",") == [
        *(f"stiffness_desired_{a}" for a in ("x", "y", "z", "rx", "ry", "rz")),
        *(f"stiffness_applied_{a}" for a in ("x", "y", "z", "rx", "ry", "rz")), "tank_energy", "tank_limited"]
    # no tank: tank_energy NaN, written as null and read back as NaN
    d.pop("tank")
    parse_task(d).make_simulation(out=tmp_path / "notank.mcap").run()
    nt = read_mcap(tmp_path / "notank.mcap")
    assert np.all(np.isnan(nt["tank_energy"])) and np.all(nt["tank_limited"] == 0)


def test_example_writes_the_figure_and_shows_a_limited_change(tmp_path, capsys):
    out = tmp_path / "vs"
    assert simulate_main([str(EXAMPLE), "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    png = out / "variable_stiffness_mpic_variable_impedance.png"
    assert png.is_file() and png.stat().st_size > 20_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"figure: {png}" in text
    log = read_csv(out / "variable_stiffness.csv")
    cfg = yaml.safe_load(EXAMPLE.read_text())
    base = np.array(cfg["impedance"]["stiffness"][:3], float)
    soft = np.array(cfg["impedance"]["schedule"]["contact"]["stiffness"][:3], float)
    ka = log.block("stiffness_applied")
    assert np.any(np.all(ka == soft, axis=1)), "softened at contact"
    first_soft = int(np.argmax(np.all(ka == soft, axis=1)))
    assert np.all(ka[:first_soft] == base)
    assert log["tank_limited"].max() == 1, "the tank limited a change"
    assert np.nanmin(log["tank_energy"]) >= cfg["tank"]["energy_min"] - 1e-9
    assert np.all(ka[-1] == base)                        # stiff again at the end


def test_figure_next_to_a_log_file_and_none_without_a_schedule(tmp_path, capsys):
    d = copy.deepcopy(CONTACT)
    d["duration"] = 0.4
    p = tmp_path / "task.yaml"
    p.write_text(yaml.safe_dump(d))
    assert simulate_main([str(p), "--out", str(tmp_path / "logs" / "run.mcap"), "--quiet"]) == 0
    assert (tmp_path / "logs" / "run_ic_variable_impedance.png").is_file()
    # an MPIC run of the same task gets its own figure, the IC one stays
    assert simulate_main([str(p), "--out", str(tmp_path / "logs" / "run.mcap"), "--quiet",
                          "--controller", "mpic"]) == 0
    assert (tmp_path / "logs" / "run_mpic_variable_impedance.png").is_file()
    assert (tmp_path / "logs" / "run_ic_variable_impedance.png").is_file()
    assert (tmp_path / "logs" / "run.mcap").is_file()
    q = tmp_path / "plain.yaml"
    q.write_text("duration: 0.2\n")
    assert simulate_main([str(q), "--out", str(tmp_path / "plain"), "--quiet"]) == 0
    assert (tmp_path / "plain" / "plain.csv").is_file()
    assert not (tmp_path / "plain" / "variable_impedance.png").exists()
    capsys.readouterr()


def test_variable_impedance_figure_reads_a_log(tmp_path):
    from mpic.experiments import figures as plots
    d = copy.deepcopy(CONTACT)
    d["duration"] = 0.3
    log = parse_task(d).make_simulation().run()
    fig = plots.variable_impedance_figure(log, force_threshold=3.0, release_threshold=0.3, title="t")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["stiffness $K_v$ [N/m]", "tank energy [J]", "contact force norm [N]"]
    paths = plots.save(fig, tmp_path / "vi", formats=("png",))
    assert paths[0].is_file()


def test_robot_driver_takes_the_schedule_and_tank_of_a_task_file(tmp_path):
    import argparse
    from mpic.cli.run import _from_config
    p = tmp_path / "task.yaml"
    p.write_text(yaml.safe_dump(CONTACT))
    ap = argparse.ArgumentParser(prog="mpic run")
    ctrl, ref, online = _from_config(ap, str(p), 0.001)
    assert online["impedance_schedule"] is not None
    q = tmp_path / "plain.yaml"
    q.write_text("controller: {type: ic}\n")
    c, _, online = _from_config(ap, str(q), 0.001)
    assert c is not None and online == {"impedance_schedule": None, "tank": None, "arm_settings": {}}

