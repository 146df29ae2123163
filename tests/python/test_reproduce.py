"""`mpic reproduce --quick` end to end: files, summary keys and the acceptance numbers a
short run supports (paper section IV)."""
import json

import numpy as np
import pytest

from mpic.logs.log import COLUMNS, read_csv

CASES = ("unconstrained", "position", "velocity", "input")
FIGURES = ("fig2a_trajectories", "fig2b_velocities", "fig2c_accelerations", "fig3_position",
           "fig4a_trajectories", "fig4b_velocities", "fig5a_accelerations", "fig5b_force")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    from mpic.cli import main
    out = tmp_path_factory.mktemp("reproduce")
    rc = main(["reproduce", "--quick", "--quiet", "--out", str(out)])
    assert rc == 0
    return out, json.loads((out / "summary.json").read_text())


def test_files(quick_run):
    out, _ = quick_run
    for c in CASES:
        for ctrl in ("ic", "mpic"):
            log = read_csv(out / c / f"{ctrl}.csv")
            assert log.columns == list(COLUMNS)
            assert log.n > 1000 and np.all(np.isfinite(log.data))
    assert (out / "unconstrained" / "mpic_nolimits.csv").is_file()
    for f in FIGURES:
        p = out / "figures" / f"{f}.png"
        assert p.is_file() and p.stat().st_size > 10_000, p
    rep = (out / "report.md").read_text()
    assert "Table I" in rep and "290.04" in rep and "fig3_position.png" in rep


def test_summary_keys(quick_run):
    _, s = quick_run
    assert set(s["cases"]) == set(CASES)
    for c in CASES:
        cs = s["cases"][c]
        for k in ("ic_vs_mpic_mm", "violation", "identification", "peaks", "acceptance",
                  "mpic_status_counts", "mpic_solve_time_us"):
            assert k in cs, (c, k)
        for ax in ("x", "y"):
            assert set(cs["ic_vs_mpic_mm"][ax]) >= {"mean", "std", "max_abs"}
            for ctrl in ("ic", "mpic"):
                e = cs["identification"][ctrl]["force_rate"][ax]
                assert set(e) >= {"M", "D", "K", "err_pct"}
        for ctrl in ("ic", "mpic"):
            assert cs["peaks"][ctrl]["force_xy_N"] > 0 and cs["peaks"][ctrl]["speed_xy_mps"] > 0
    assert s["paper"]["table1"]["x"]["K"] == 290.04


def test_no_limits_mpic_equals_ic(quick_run):
    _, s = quick_run
    assert s["cases"]["unconstrained"]["nolimits_vs_ic"]["max_abs_position_m"] <= 1e-6


def test_unconstrained_mean_difference_below_paper(quick_run):
    _, s = quick_run
    d = s["cases"]["unconstrained"]["ic_vs_mpic_mm"]
    print(d)
    assert abs(d["x"]["mean"]) < 0.24 and abs(d["y"]["mean"]) < 0.12


# On the short --quick path the tool bounces on the table (contact is lost and regained
# under IC and MPIC alike: f_z jumps by 4-15 N within a step), and each impact kicks the
# measured v_x by ~1.5 mm/s per control step for 3-4 steps while the du box limits the
# braking to 0.1 m/s^2 per step: no controller on the prediction model can prevent it. How far
# a kick goes depends on the phase of the impact, which is chaotic: mathematically equal
# controllers (results equal to 1e-12 per step) gave peaks from 2.5 to 5.1 mm/s on this path.
# The velocity case is therefore checked away from the impacts (test_velocity_held_between_impacts);
# the 2 mm/s acceptance on every sample is checked on the full path (test_full_velocity_case).
@pytest.mark.parametrize("case,tol", [("position", 0.5e-3), ("input", 1e-9)])
def test_constraint_violated_by_ic_held_by_mpic(quick_run, case, tol):
    _, s = quick_run
    for bound, v in s["cases"][case]["violation"].items():
        print(case, bound, v)
        assert v["ic"] > tol, (bound, v)          # the path does exceed the limit under IC
        assert v["mpic"] <= tol, (bound, v)       # MPIC holds it


def _calm(log, window=10, jump=2.0):
    """Samples not within `window` control steps after a single-step f_z jump > `jump` N
    (an impact of the tool on the table)."""
    fz = log["f_z"]
    hit = np.flatnonzero(np.abs(np.diff(fz)) > jump) + 1
    near = np.zeros(len(fz), bool)
    for k in hit:
        near[k:k + window] = True
    return ~near


def test_velocity_held_between_impacts(quick_run):
    out, s = quick_run
    tol = 2e-3   # the paper's acceptance, as on the full path
    logs = {c: read_csv(out / "velocity" / f"{c}.csv") for c in ("ic", "mpic")}
    for bound, v in s["cases"]["velocity"]["violation"].items():
        sig, lim = bound.split(" <= ")
        calm = {c: float((L[sig][_calm(L)] - float(lim)).max()) for c, L in logs.items()}
        print(bound, v, calm, _calm(logs["mpic"]).mean())
        assert calm["ic"] > 10 * tol, (bound, calm)   # IC exceeds it away from impacts too
        assert calm["mpic"] <= tol, (bound, calm)      # MPIC holds it there
        assert v["mpic"] < 0.25 * v["ic"], (bound, v)  # and, impacts included, stays far below IC


def test_path_features_under_ic(quick_run):
    """The path is designed so that IC crosses every bound: p_x < -6 mm, speeds over
    20 mm/s, and the bar gives a commanded a_y below -0.4 m/s^2."""
    _, s = quick_run
    p = s["cases"]["unconstrained"]["peaks"]["ic"]
    assert p["p_x_min_m"] < -0.006
    assert p["v_x_max_mps"] > 0.02 and p["v_y_max_mps"] > 0.02
    assert p["u_y_min_mps2"] < -0.4
    assert p["force_xy_N"] > 5.0                # the bar is hit


def test_identification_on_quick_run(quick_run):
    """The short run reports both fits (plain eq. 5 first, force rate with its delay) with
    finite values; their accuracy is checked on the full path (test_sim_fidelity.py), since the
    quick path is excited mostly by one impact with the bar, and the quick summary leaves the
    identification checks out."""
    _, s = quick_run
    idn = s["cases"]["unconstrained"]["identification"]["ic"]
    assert list(idn) == ["plain_eq5", "force_rate"]
    for meth, e in idn.items():
        for ax in ("x", "y"):
            assert all(np.isfinite(e[ax][k]) for k in ("M", "D", "K")), (meth, ax)
            assert abs(e[ax]["err_pct"]["K"]) < 5.0
    assert all(np.isfinite(idn["force_rate"][ax]["delay_ms"]) for ax in ("x", "y"))
    acc = s["cases"]["unconstrained"]["acceptance"]
    assert not any(k.startswith("identification") for k in acc)
    assert acc["no_hopping[ic]"] and acc["no_hopping[mpic]"]


def test_position_hold_reported(quick_run):
    _, s = quick_run
    h = s["cases"]["position"]["mpic_hold"]["p_x >= -0.006"]
    assert h["window_s"] > 0.2 and 0 <= h["mean_gap_mm"] <= h["max_gap_mm"]


def test_case_subset_and_bad_case(tmp_path, capsys):
    from mpic.cli.reproduce import main as reproduce_main
    with pytest.raises(SystemExit):
        reproduce_main(["--case", "bogus", "--out", str(tmp_path)])
    assert reproduce_main(["--case", "input", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert list(s["cases"]) == ["input"]
    assert (tmp_path / "figures" / "fig5b_force.png").is_file()
    assert "input" in capsys.readouterr().out


def test_full_velocity_case(tmp_path):
    """The main run's velocity case (full path): IC exceeds v_x, v_y <= 0.02 m/s, MPIC holds
    both within 2 mm/s."""
    from mpic.experiments.reproduce import reproduce
    s = reproduce(tmp_path, cases=("velocity",), progress=False)
    for bound, v in s["cases"]["velocity"]["violation"].items():
        assert v["ic"] > 2e-3 and v["mpic"] <= 2e-3, (bound, v)
