"""What a new user meets in the first hour: `mpic simulate` (video, bounds summary, --compare,
--set, invalid inputs), task-file validation of every number, `mpic identify` on data that do
not identify the impedance, `mpic fuzz -n` coverage, `mpic reproduce`'s exit code, and the
contact fidelity of every shipped scene and example (the sensor noise is the oracle)."""
import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from mpic.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
TABLE = EXAMPLES / "iiwa14_table.yaml"
FT_NOISE = 0.01          # [N] std of the simulated F/T noise (mpic.sim.sensors.FTSensor)


def _task_doc(path=TABLE):
    return yaml.safe_load(Path(path).read_text())


def _write(tmp_path, doc, name="task.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc))
    return p


# ------------------------------------------------------------------ 4: every number finite
@pytest.mark.parametrize("where, set_", [
    ("reference.points[0][0]", lambda d: d["reference"]["points"][0].__setitem__(0, float("nan"))),
    ("duration", lambda d: d.__setitem__("duration", float("nan"))),
    ("reference.durations[2]", lambda d: d["reference"]["durations"].__setitem__(2, float("inf"))),
    ("limits.force_max[1]", lambda d: d["limits"]["force_max"].__setitem__(1, float("nan"))),
    ("scene.obstacle.center[0]", lambda d: d["scene"]["obstacle"]["center"].__setitem__(0, float("nan"))),
])
def test_non_finite_numbers_are_rejected_by_path(tmp_path, where, set_):
    from mpic.tasks import ConfigError, load_task
    doc = _task_doc()
    set_(doc)
    with pytest.raises(ConfigError) as e:
        load_task(_write(tmp_path, doc))
    assert any(p.startswith(where + ":") and "finite" in p for p in e.value.problems), e.value.problems


def test_inf_still_means_no_bound_in_limits(tmp_path):
    from mpic.tasks import load_task
    doc = _task_doc()
    doc["limits"]["velocity_max"] = [0.15, float("inf"), None]
    t = load_task(_write(tmp_path, doc))
    assert np.isinf(np.asarray(t.make_limits().velocity_max)[1])


def test_cli_nan_waypoint_exits_2_naming_it(tmp_path, capsys):
    doc = _task_doc()
    doc["reference"]["points"][0][0] = float("nan")
    assert main(["simulate", str(_write(tmp_path, doc)), "--quiet", "--duration", "0.1"]) == 2
    assert "reference.points[0][0]: must be a finite number, got nan" in capsys.readouterr().err


def test_invalid_input_steps_are_counted_with_their_times():
    from mpic.cli.simulate import invalid_input_report
    from mpic.logs.log import SimLog
    n = 100
    log = SimLog(n)
    for _ in range(n):
        log.next_row()
    log.data[:] = 0.0
    log.data[:, log.index["t"]] = np.arange(n) * 0.002
    st = np.zeros(n)
    st[40:70] = 4                                   # Status.INVALID_INPUT
    st[80] = 2                                      # Status.INFEASIBLE
    log.data[:, log.index["status"]] = st
    msg = invalid_input_report(log)
    assert "30 steps invalid_input from t = 0.080 s to 0.138 s" in msg, msg
    assert "1 steps infeasible from t = 0.160 s" in msg, msg
    log.data[:, log.index["status"]] = np.where(st > 1, 1, 0)
    assert invalid_input_report(log) is None       # optimal / soft relaxed only: nothing to say


# ------------------------------------------------------------------ 1: video bounds
def test_video_bounds_of_a_task_every_finite_bound():
    """task_bounds lists each finite translational bound of the Limits it is given (the oracle:
    the values set), so that the video draws position walls and shows velocity bounds."""
    from mpic import _core
    from mpic.cli.simulate import task_bounds
    rng = np.random.default_rng(3)
    for _ in range(20):
        lim = _core.Limits(6)
        want = []
        for q, key in (("p", "position"), ("v", "velocity"), ("u", "acceleration")):
            lo, hi = np.full(6, -np.inf), np.full(6, np.inf)
            for i, ax in enumerate("xyz"):
                if rng.random() < 0.5:
                    lo[i] = -rng.uniform(0.01, 1)
                    want.append((f"{q}_{ax}", "min", lo[i]))
                if rng.random() < 0.5:
                    hi[i] = rng.uniform(0.01, 1)
                    want.append((f"{q}_{ax}", "max", hi[i]))
            setattr(lim, f"{key}_min", lo)
            setattr(lim, f"{key}_max", hi)
        got = task_bounds(lim)
        assert sorted(got) == sorted(want)
    assert task_bounds(None) == []


def test_cli_video_of_a_task_file_with_limits(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    from mpic.sim.video import offscreen_gl_context, read_video_info
    try:
        offscreen_gl_context(64, 64).free()
    except RuntimeError as e:
        pytest.skip(f"offscreen OpenGL unavailable: {e}")
    doc = _task_doc()
    doc["limits"]["position_min"] = [-0.03, None, None]
    path = tmp_path / "t.mp4"
    assert main(["simulate", str(_write(tmp_path, doc)), "--duration", "0.4", "--quiet",
                 "--video", str(path), "--camera", "distance=0.9"]) == 0
    assert read_video_info(path)["frames"] == 12


# ------------------------------------------------------------------ 5: bounds summary
def _bound_lines(out):
    return [ln for ln in out.splitlines() if re.match(r"^\s+(\|?[pvu]_|\|v\||\|f_)", ln)]


def test_builtin_task_shows_a_bound_ic_exceeds_and_mpic_holds(capsys, tmp_path):
    """The built-in task's velocity bound: IC's logged velocity exceeds it, MPIC's keeps it (the
    oracle: the bound's value against each log, recomputed here)."""
    from mpic.cli.simulate import BUILTIN_VELOCITY_MAX
    fig = tmp_path / "first.png"
    rc = main(["simulate", "--quiet", "--compare", "ic", "--figure", str(fig)])
    out = capsys.readouterr().out
    assert rc == 0
    assert fig.is_file() and fig.stat().st_size > 20_000
    assert main(["simulate", "--quiet", "--figure", str(fig)]) == 2       # needs --compare
    lines = _bound_lines(out)
    assert len(lines) == 4, out                       # v_x, v_y, min and max
    vx = [ln for ln in lines if ln.strip().startswith("v_x <=")][0]
    assert "IC" in vx and "EXCEEDED" in vx.split("|")[0] and "held" in vx.split("|")[1], vx
    assert f"{BUILTIN_VELOCITY_MAX * 1e3:g} mm/s" in vx


def test_builtin_logs_against_the_bound(tmp_path):
    from mpic.cli.simulate import BUILTIN_VELOCITY_MAX
    from mpic.logs.log import read_csv
    v = {}
    for c in ("ic", "mpic"):
        assert main(["simulate", "--quiet", "--controller", c, "--out", str(tmp_path / f"{c}.csv")]) == 0
        log = read_csv(tmp_path / f"{c}.csv")
        v[c] = np.abs(log.block("v")[:, :2]).max()
    assert v["ic"] > BUILTIN_VELOCITY_MAX + 0.02           # IC tracks the 0.19 m/s path
    assert v["mpic"] < BUILTIN_VELOCITY_MAX + 1e-3         # MPIC keeps the (soft) bound


def test_summary_names_position_bounds_with_their_largest_value(tmp_path, capsys):
    from mpic.logs.log import read_csv
    doc = _task_doc()
    doc["limits"]["position_min"] = [-0.03, None, None]
    doc["duration"] = 3.0
    p = _write(tmp_path, doc)
    assert main(["simulate", str(p), "--quiet", "--out", str(tmp_path / "r.csv"),
                 "--set", "limits.position_max[1]=0.5"]) == 0
    out = capsys.readouterr().out
    lines = _bound_lines(out)
    names = [ln.split("MPIC")[0].strip() for ln in lines]
    assert "p_x >= -30 mm" in names and "p_y <= 500 mm" in names, out
    log = read_csv(tmp_path / "r.csv")
    px = [ln for ln in lines if ln.strip().startswith("p_x >=")][0]
    assert f"min {log['p_x'].min() * 1e3:.4g} mm" in px, px


def test_force_max_is_reported_on_the_measured_contact_force(tmp_path, capsys):
    """force_max (20 N) is reported on the measured force through a 0.1 s running median (the
    impact peaks dropped): the value printed is that of the log (recomputed here with numpy),
    and in steady contact on the bar the force is held at 20 N."""
    from mpic.logs.log import read_csv
    doc = _task_doc()
    doc["duration"] = 5.0
    assert main(["simulate", str(_write(tmp_path, doc)), "--quiet", "--out", str(tmp_path / "f.csv")]) == 0
    out = capsys.readouterr().out
    fy = [ln for ln in _bound_lines(out) if ln.strip().startswith("|f_y| (0.1 s median) <= 20 N")]
    assert len(fy) == 1, out
    log = read_csv(tmp_path / "f.csv")
    x = log["f_y"]
    w = 51
    pad = np.pad(x, w // 2, mode="edge")
    med = np.median(np.lib.stride_tricks.sliding_window_view(pad, w), axis=1)
    assert f"max {np.abs(med).max():.4g} N" in fy[0], (fy, np.abs(med).max())
    sel = (log.t > 4.3) & (log.t < 4.8)
    assert abs(x[sel].mean() - 20.0) < 0.5


def test_set_overrides_any_field_and_rejects_bad_paths(tmp_path, capsys):
    from mpic.cli.simulate import _load_with_sets
    t = _load_with_sets(TABLE, {}, [("controller.horizon", 8), ("limits.velocity_max[1]", 0.1),
                                   ("scene.obstacle.half_size[0]", 0.05)])
    assert t.controller.horizon == 8
    assert t.limits.velocity_max[1] == 0.1 and t.limits.velocity_max[0] == 0.15
    assert t.scene.obstacle.half_size[0] == 0.05
    assert main(["simulate", str(TABLE), "--quiet", "--set", "controller.horizon=0"]) == 2
    assert "controller.horizon" in capsys.readouterr().err
    assert main(["simulate", "--quiet", "--set", "duration=1"]) == 2      # no task file


# ------------------------------------------------------------------ 3: identify
def _save(log, path):
    import csv
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(log.columns)
        w.writerows(log.data[: log.n].tolist())
    return path


def _synthetic_csv(tmp_path, name, excite=True, t_end=12.0):
    import test_identify
    old = test_identify.T_END
    test_identify.T_END = t_end
    try:
        log = test_identify.synthetic_log(5.0, 77.5, 300.0, seed=1)
    finally:
        test_identify.T_END = old
    if not excite:
        rng = np.random.default_rng(2)
        log.data[:, log.index["f_x"]] = rng.normal(0, FT_NOISE, log.n)
    return _save(log, tmp_path / name)


def test_identify_plain_default_prints_method_and_identifies(tmp_path, capsys):
    p = _synthetic_csv(tmp_path, "good.csv")
    assert main(["identify", str(p), "--axes", "x", "--imposed", "x=5,77.5,300"]) == 0
    out = capsys.readouterr().out
    assert "method: the paper's plain eq. 5 fit" in out
    assert "NOT IDENTIFIED" not in out
    assert main(["identify", str(p), "--axes", "x", "--force-rate"]) == 0
    assert "force-rate regressors" in capsys.readouterr().out


def test_identify_free_motion_is_not_identifiable(tmp_path, capsys):
    p = _synthetic_csv(tmp_path, "free.csv", excite=False)
    assert main(["identify", str(p), "--axes", "x"]) == 3
    cap = capsys.readouterr()
    assert "NOT IDENTIFIED" in cap.out
    assert "force excitation too small" in cap.err


def test_identifiability_flags_unphysical_and_uncertain_estimates():
    from mpic.experiments.identify import AxisEstimate, identifiability
    ok = AxisEstimate(M=5, D=77, K=300, bias=0, rms_residual=0.1, r2=0.99, n=1000, cond=3,
                      f_std=2.0, se=[0.1, 1.0, 2.0])
    assert identifiability(ok) == []
    neg = AxisEstimate(M=-2.3, D=30, K=-63, bias=0, rms_residual=0.1, r2=0.85, n=1000, cond=3,
                       f_std=2.0, se=[0.1, 1.0, 2.0])
    why = identifiability(neg)
    assert any(w.startswith("M = -2.3") for w in why) and any(w.startswith("K = -63") for w in why)
    unc = AxisEstimate(M=5, D=77, K=300, bias=0, rms_residual=0.1, r2=0.99, n=1000, cond=3,
                       f_std=2.0, se=[2.0, 1.0, 2.0])
    assert any("M uncertain" in w for w in identifiability(unc))
    ill = AxisEstimate(M=5, D=77, K=300, bias=0, rms_residual=0.1, r2=0.99, n=1000, cond=1e6,
                       f_std=2.0, se=[0.1, 1.0, 2.0])
    assert any("ill-conditioned" in w for w in identifiability(ill))


def test_identify_standard_errors_cover_the_truth_on_seeds():
    """The standard errors are honest: over seeds of noisy synthetic data the true values lie
    within 3 standard errors of the estimate (the data's own impedance is the oracle)."""
    import test_identify
    from mpic.experiments.identify import identify_log
    for seed in range(4):
        log = test_identify.synthetic_log(5.0, 77.5, 300.0, seed=seed)
        rng = np.random.default_rng(seed)
        log.data[:, log.index["f_x"]] += rng.normal(0, 0.3, log.n)   # a noisier sensor
        e = identify_log(log, axes=("x",), force_rate=())["x"]
        for val, true, se in zip((e.M, e.D, e.K), (5.0, 77.5, 300.0), e.se):
            assert abs(val - true) <= 3 * se + 1e-9, (seed, val, true, se)


def test_identify_imposed_per_axis(tmp_path, capsys):
    import test_identify
    from mpic.experiments.identify import identify_log, percent_errors
    p = _synthetic_csv(tmp_path, "good.csv")
    assert main(["identify", str(p), "--axes", "x", "--imposed", "x=4,70,280", "--json"]) == 0
    import json
    res = json.loads(capsys.readouterr().out)["x"]
    log = test_identify.synthetic_log(5.0, 77.5, 300.0, seed=1)
    est = identify_log(log, axes=("x",), force_rate=())["x"]
    want = percent_errors(est, 4, 70, 280)
    for k in "MDK":
        assert res["err_pct"][k] == pytest.approx(want[k], rel=1e-6, abs=1e-6)
    for bad, msg in ((["x=5,77.5"], "three numbers"), (["w=5,77.5,300"], "axis 'w'"),
                     (["x=5,77.5,300", "x=5,77.5,300"], "given twice"),
                     (["z=5,31.6,50"], "not among --axes")):
        with pytest.raises(SystemExit):
            main(["identify", str(p), "--axes", "x", "--imposed", *bad])
        assert msg in capsys.readouterr().err


# ------------------------------------------------------------------ 7: fuzz covers every configuration
@pytest.mark.parametrize("n", [20, 2000])
def test_fuzz_small_n_covers_every_configuration(n):
    from mpic.experiments.fuzz import CONFIGS, run_campaign
    res = run_campaign(n, 0, invalid_share=0.0)
    assert set(res.per_config) == set(CONFIGS)
    assert sum(c["inputs"] for c in res.per_config.values()) == n


def test_fuzz_cli_says_which_it_skipped(capsys):
    from mpic.experiments.fuzz import CONFIGS
    assert main(["fuzz", "-n", "3", "--arm-inputs", "0", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"configurations covered: 3 of {len(CONFIGS)}; skipped" in out
    skipped = out.split("skipped", 1)[1]
    assert all(c in skipped for c in list(CONFIGS)[3:])


def test_readme_fuzz_count_matches_help():
    from mpic.experiments.fuzz import CONFIGS
    text = "".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    counts = {int(m) for m in re.findall(r"(\d+) (?:controller|fuzz) configurations", text)}
    assert counts <= {len(CONFIGS)}, counts


# ------------------------------------------------------------------ 2: reproduce exit code
def test_reproduce_exits_nonzero_when_a_check_fails(monkeypatch, tmp_path, capsys):
    import mpic.cli.reproduce as cli

    def fake(out, cases, **kw):
        c = {"ic_vs_mpic_mm": {ax: {"mean": 0.0, "std": 0.0} for ax in "xy"}, "violation": {},
             "identification": {}, "acceptance": {"a": True, "b": False}}
        return {"cases": {"unconstrained": c}, "setup": {"wall_s": 1.0}}
    monkeypatch.setattr(cli, "reproduce", fake)
    assert main(["reproduce", "--quick", "--quiet", "--out", str(tmp_path)]) == 1
    assert "1 of 2 acceptance checks not met: ['unconstrained: b']" in capsys.readouterr().out


def test_force_rate_identification_is_a_diagnostic_not_a_check():
    from mpic.experiments.reproduce import CASES, _acceptance, _diagnostics
    e = {"err_pct": {"M": 12.0, "D": 0.2, "K": 0.1}}
    s = {"nolimits_vs_ic": {"max_abs_position_m": 0.0},
         "ic_vs_mpic_mm": {ax: {"mean": 0.0, "mean_abs": 0.0} for ax in "xy"}, "violation": {},
         "identification": {"ic": {"plain_eq5": {"x": {"err_pct": {"M": -6, "D": -3, "K": 0.2}}},
                                   "force_rate": {"x": e}}}}
    acc = _acceptance(CASES["unconstrained"], s)
    assert not any("force_rate" in k for k in acc)
    d = _diagnostics(CASES["unconstrained"], s)["identification_force_rate_ic"]
    assert d["within_target"] is False and "1 kHz" in d["cause"]
    assert _diagnostics(CASES["unconstrained"], s, full_path=False) == {}


# ------------------------------------------------------------------ 6: contact fidelity
def fidelity(log, window=0.1, skip=0.3, before=0.05):
    """(share of samples with the contact lost [%], largest std of the > 50 Hz part of f in a
    0.1 s window [N], at t [s]) outside the first 0.2 s and around each impact: ``before`` s
    before (the zero-phase filter spreads the step backwards) to ``skip`` s after. An impact is
    a rise of the 12 ms running mean of |f| by > 2 N within 10 ms: the mean cancels a chatter of
    period 2, 3, 4 or 6 samples, so that a chatter is never taken for impacts. Contact is
    expected while the reference is > 1 mm below the table top and the tool is at it (within
    0.1 mm: a lift-off is no hop)."""
    from scipy.signal import butter, filtfilt
    t = log.t
    dt = float(np.median(np.diff(t)))
    b, a = butter(4, 50 * 2 * dt, "high")
    F = log.block("f")
    fn = np.linalg.norm(F, axis=1)
    m = max(2, 2 * int(round(0.006 / dt)))
    fm = np.convolve(fn, np.ones(m) / m, mode="same")
    k = max(1, int(round(0.01 / dt)))
    jump = np.r_[np.zeros(k), fm[k:] - fm[:-k]] > 2.0
    bad = np.zeros(len(t), bool)
    bad[: int(round(0.2 / dt))] = True
    nb = int(round(before / dt))
    for i in np.flatnonzero(jump):
        bad[max(0, i - nb):i + int(round(skip / dt))] = True
    expect = (log["pr_z"] < -1e-3) & (log["p_z"] < 1e-4) & ~bad
    lost = 100.0 * np.count_nonzero(expect & (np.abs(F[:, 2]) < 0.05)) / max(1, np.count_nonzero(expect))
    w = int(round(window / dt))
    worst, at = 0.0, None
    H = np.c_[[filtfilt(b, a, F[:, j]) for j in range(3)]].T
    for s0 in range(0, len(t) - w, max(1, w // 2)):
        if bad[s0:s0 + w].any():
            continue
        v = float(H[s0:s0 + w].std(axis=0).max())
        if v > worst:
            worst, at = v, float(t[s0])
    return lost, worst, at


def _checked_share(log, skip=0.3, before=0.05):
    """Share of the run [%] that fidelity() checks (outside the impact windows)."""
    t = log.t
    dt = float(np.median(np.diff(t)))
    fn = np.linalg.norm(log.block("f"), axis=1)
    m = max(2, 2 * int(round(0.006 / dt)))
    fm = np.convolve(fn, np.ones(m) / m, mode="same")
    k = max(1, int(round(0.01 / dt)))
    bad = np.zeros(len(t), bool)
    bad[: int(round(0.2 / dt))] = True
    for i in np.flatnonzero(np.r_[np.zeros(k), fm[k:] - fm[:-k]] > 2.0):
        bad[max(0, i - int(round(before / dt))):i + int(round(skip / dt))] = True
    return 100.0 * np.count_nonzero(~bad) / len(t)


#: every shipped example, found on disk (a new one is checked without editing this list)
SCENES = sorted(EXAMPLES.glob("*.yaml"))


def _assert_fidelity(log, what):
    lost, hf, at = fidelity(log)
    assert _checked_share(log) >= 60.0, f"{what}: the impact windows leave too little to check"
    assert lost <= 1.0, f"{what}: contact lost in {lost:.1f} % of the contact samples"
    assert hf <= 5 * FT_NOISE, f"{what}: f above 50 Hz has std {hf:.3f} N at t = {at} s"


def test_every_example_is_checked():
    assert len(SCENES) >= 5 and TABLE in SCENES


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_shipped_example_keeps_contact_without_chatter(path):
    from mpic.tasks import load_task
    task = load_task(path)
    if path.name == "sweep_horizon.yaml":
        task = load_task(path, {"duration": 8.0})
    _assert_fidelity(task.make_simulation().run(), path.name)


@pytest.mark.parametrize("controller", ["ic", "mpic"])
def test_default_task_bar_contact_does_not_chatter(controller, tmp_path):
    """The window of the defect (4.0-4.8 s, the tool held against the bar): f above 50 Hz within
    a few times the sensor noise (it was 2.1 N on x, 1.6 N on z at 167 Hz)."""
    from scipy.signal import butter, filtfilt
    from mpic.logs.log import read_csv
    out = tmp_path / "d.csv"
    assert main(["simulate", "--quiet", "--no-limits", "--controller", controller,
                 "--duration", "5", "--out", str(out)]) == 0
    log = read_csv(out)
    b, a = butter(4, 50 * 2 * 0.002, "high")
    sel = (log.t >= 4.0) & (log.t <= 4.8)
    assert np.abs(log["f_y"][sel]).mean() > 10.0          # the tool is pressed on the bar
    for c in ("f_x", "f_z"):
        hf = filtfilt(b, a, log[c])[sel].std()
        assert hf <= 3 * FT_NOISE, (c, hf)


#: the built-in task of `mpic simulate` (no task file), as the CLI runs it
BUILTIN_RUNS = [("ic", ["--no-limits"]), ("mpic", []), ("mpic", ["--no-limits"])]


@pytest.mark.parametrize("controller, flags", BUILTIN_RUNS, ids=["ic", "mpic", "mpic-nolimits"])
def test_default_task_whole_run_keeps_contact(controller, flags, tmp_path):
    """The whole built-in task keeps the contact without chatter (it hopped at 5.4-8.3 s: contact
    lost in 7.8-10 % of the samples, 1.0 N above 50 Hz, under the paper's M_v,z = 5 kg)."""
    from mpic.logs.log import read_csv
    out = tmp_path / "d.csv"
    assert main(["simulate", "--quiet", "--controller", controller, *flags, "--out", str(out)]) == 0
    _assert_fidelity(read_csv(out), f"built-in task, {controller} {flags}")


def test_table_task_impedance_is_the_one_documented():
    """The example file and the built-in task share DEFAULT_TASK_IMPEDANCE, and along the table
    normal its virtual mass is at least half the arm's own apparent mass on the path (computed
    here from MuJoCo's mass matrix and site Jacobian along the logged joint path)."""
    import mujoco
    from mpic.references import DEFAULT_TASK_IMPEDANCE
    from mpic.sim.scene import build_scene
    from mpic.tasks import load_task
    imp = load_task(TABLE).impedance_dict()
    for k in ("mass", "damping", "stiffness"):
        assert np.allclose(imp[k], DEFAULT_TASK_IMPEDANCE[k]), k
    log = load_task(TABLE).make_simulation().run(duration=9.5)
    m = build_scene()
    d = mujoco.MjData(m)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
    jp, jr, M = np.zeros((3, m.nv)), np.zeros((3, m.nv)), np.zeros((m.nv, m.nv))
    Q = log.block("q")
    mz = []
    for q in Q[::25]:
        d.qpos[:7] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        mujoco.mj_fullM(m, d, M)
        J = np.r_[jp, jr][:, :7]
        mz.append(1.0 / (J @ np.linalg.solve(M[:7, :7], J.T))[2, 2])
    assert max(mz) > 2 * 5.0                      # the paper's 5 kg is below half of it somewhere
    assert DEFAULT_TASK_IMPEDANCE["mass"][2] >= 0.55 * max(mz), max(mz)


# ------------------------------------------------------------------ polish: mpic plot
def test_plot_draws_task_bounds_and_status_names(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from mpic.logs.figures import controller_figure, time_figure
    from mpic.logs.log import read_csv
    out = tmp_path / "r.csv"
    assert main(["simulate", str(TABLE), "--quiet", "--duration", "2.5", "--out", str(out)]) == 0
    log = read_csv(out)
    fig = time_figure(log, "v", "t", bounds=[("v_x", "max", 0.15), ("v_x", "min", -0.15), ("p_x", "min", 0)])
    ys = sorted(ln.get_ydata()[0] for ln in fig.axes[0].lines if ln.get_gid() == "bound")
    assert ys == pytest.approx([-150.0, 150.0])             # mm/s, on the v_x panel only
    assert not [ln for ln in fig.axes[1].lines if ln.get_gid() == "bound"]
    fig = controller_figure(log, "t")
    names = {t.get_text() for t in fig.axes[1].get_yticklabels()}
    want = {str(__import__("mpic")._core.Status(int(v)).name).lower()
            for v in np.unique(log["status"][np.isfinite(log["status"])])}
    assert names == want, (names, want)
    assert main(["plot", str(out), "--task", str(TABLE), "--out", str(tmp_path / "f")]) == 0
    assert (tmp_path / "f" / "r_velocity.png").is_file()


# ------------------------------------------------------------------ polish: sweep resume
def test_sweep_resume_says_how_many_runs_it_skipped(tmp_path, capsys):
    pytest.importorskip("pandas")
    args = ["sweep", str(EXAMPLES / "circle.yaml"), "--grid", "duration=0.2,0.3", "--seeds", "1",
            "--workers", "1", "--out", str(tmp_path / "s"), "--quiet"]
    assert main(args) == 0
    assert "resuming" not in capsys.readouterr().err
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "resuming: 2 of 2 runs already in" in err and "0 to run" in err, err


def test_sweep_report_does_not_plot_round_off(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("matplotlib")
    from mpic.experiments.sweep.report import write_report
    rng = np.random.default_rng(0)
    rows = []
    for h in (5, 10, 20):
        for seed in range(3):
            rows.append({"key": f"{h}-{seed}", "seed": seed, "error": "", "wall_s": 1.0,
                         "ov.controller.horizon": h, "track_err_max": 1e-3 * h, "track_err_rms": 1e-4 * h,
                         "viol_max": rng.uniform(0, 3e-15), "viol_position_min_x": rng.uniform(-1e-15, 1e-15),
                         "viol_velocity_max_y": 0.0, "force_peak": 20.0 + h, "update_p99_us": 5.0})
    df = pd.DataFrame(rows)
    rep = write_report(tmp_path, df).read_text()
    assert not (tmp_path / "pareto.png").exists()           # no front among round-off values
    assert "Held in every run" in rep
    for m in ("viol_max", "viol_position_min_x", "viol_velocity_max_y"):
        assert f"`{m}`" in rep.split("Held in every run", 1)[1].split("\n")[0]
    # a real violation is still drawn
    df.loc[df["ov.controller.horizon"] == 5, "viol_max"] = 2e-3
    rep = write_report(tmp_path / "b", df).read_text() if (tmp_path / "b").mkdir() is None else ""
    assert (tmp_path / "b" / "pareto.png").exists()
    assert "`viol_max`" not in rep.split("\n\n")[1] if "Held in every run" in rep else True


def test_compare_on_a_task_file_and_against_itself(tmp_path, capsys):
    doc = _task_doc()
    doc["duration"] = 3.0
    p = _write(tmp_path, doc)
    assert main(["simulate", str(p), "--quiet", "--compare", "ic", "--fault", "dropout@1:0.05"]) == 0
    out = capsys.readouterr().out
    vx = [ln for ln in _bound_lines(out) if ln.strip().startswith("v_x <=")][0]
    assert vx.index("IC") < vx.index("MPIC")                   # side by side, IC first
    assert "EXCEEDED" in vx.split("|")[0]                      # IC passes 0.15 m/s on +x
    assert main(["simulate", str(p), "--quiet", "--controller", "ic", "--compare", "ic"]) == 2
    assert "--compare ic: the run is IC already" in capsys.readouterr().err


# ------------------------------------------------------------------ polish: status_history under IC
def test_status_history_controller_is_a_mapping_under_ic():
    """Under IC the core has no status counts: ``controller`` is an empty mapping (it was None),
    so that a caller can iterate it whatever the controller."""
    from mpic.sim.simulation import Simulation
    from mpic.references import default_task_reference
    sim = Simulation("ic", lambda s: default_task_reference(s.p0, 0.02), duration=0.05, seed=0)
    sim.run()
    h = sim.status_history()
    assert h["controller"] == {} and isinstance(h["controller"], dict)
    assert sum(h["arm"].values()) >= 25                 # 0.05 s at 500 Hz: the arm did step
    sim = Simulation("mpic", lambda s: default_task_reference(s.p0, 0.02), duration=0.05, seed=0)
    sim.run()
    assert sum(sim.status_history()["controller"].values()) >= 25
