"""Impedance identification (Table I) on synthetic data with known parameters: eq. 5
integrated with scipy, sampled at 500 Hz, small measurement noise."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mpic.experiments.identify import (identify_axis, identify_log, lowpass, percent_errors,
                           second_difference)
from mpic.logs.log import SimLog

DT = 0.002
T_END = 12.0


def _reference(t):
    """Smooth reference p_r(t) and its derivatives (two sinusoids)."""
    w1, w2 = 2 * np.pi * 0.25, 2 * np.pi * 0.6
    p = 0.05 * np.sin(w1 * t) + 0.01 * np.sin(w2 * t + 0.3)
    v = 0.05 * w1 * np.cos(w1 * t) + 0.01 * w2 * np.cos(w2 * t + 0.3)
    a = -0.05 * w1 ** 2 * np.sin(w1 * t) - 0.01 * w2 ** 2 * np.sin(w2 * t + 0.3)
    return p, v, a


def _force(t):
    """External force [N] (ee on environment): smooth pushes and a contact-like pulse."""
    pulse = 8.0 / (1 + np.exp(-(t - 4.0) / 0.05)) * (1 - 1 / (1 + np.exp(-(t - 6.0) / 0.08)))
    return 2.0 * np.sin(2 * np.pi * 0.9 * t) + pulse + 1.5 * np.sin(2 * np.pi * 2.3 * t + 1.0)


def synthetic_log(M, D, K, seed=0, noise=True):
    """SimLog of x-axis data obeying M (ar - a) + D (vr - v) + K (pr - p) = f."""
    def rhs(t, s):
        p, v = s
        pr, vr, ar = _reference(t)
        a = ar + (D * (vr - v) + K * (pr - p) - _force(t)) / M
        return [v, a]

    t = np.arange(0.0, T_END, DT)
    sol = solve_ivp(rhs, (0, T_END), [0.0, _reference(0.0)[1]], t_eval=t, method="DOP853",
                    rtol=1e-10, atol=1e-12)
    assert sol.success
    p, v = sol.y
    pr, vr, ar = _reference(t)
    f = _force(t)
    rng = np.random.default_rng(seed)
    if noise:
        p = p + rng.normal(0, 1e-6, len(t))        # 1 um position noise
        v = v + rng.normal(0, 1e-4, len(t))        # 0.1 mm/s velocity noise
        f = f + rng.normal(0, 0.01, len(t))        # 0.01 N force noise (F/T)
    log = SimLog(len(t))
    for k in range(len(t)):
        log.next_row()
    idx = log.index
    log.data[:, :] = 0.0
    for name, x in (("t", t), ("p_x", p), ("v_x", v), ("f_x", f), ("pr_x", pr), ("vr_x", vr),
                    ("ar_x", ar)):
        log.data[:, idx[name]] = x
    return log


@pytest.mark.parametrize("M,D,K", [(5.0, 77.5, 300.0), (2.0, 40.0, 500.0), (8.0, 60.0, 150.0)])
@pytest.mark.parametrize("force_rate", [None, ("x",)])
def test_identify_recovers_known_impedance_within_1_percent(M, D, K, force_rate):
    log = synthetic_log(M, D, K, seed=int(M))
    est = identify_log(log, axes=("x",), force_rate=force_rate)["x"]
    err = percent_errors(est, M, D, K)
    print(f"M={M} D={D} K={K} force_rate={force_rate}: {est.M:.4f} {est.D:.3f} {est.K:.3f} -> {err}")
    assert all(abs(e) < 1.0 for e in err.values()), err
    assert est.r2 > 0.999
    if force_rate:
        assert abs(est.extra[0]) < 1e-3        # no sensor lag in this data: c ~ 0


def test_identify_axis_exact_without_noise():
    rng = np.random.default_rng(1)
    n = 500
    ar, a, vr, v, pr, p = rng.normal(size=(6, n))
    f = 5.0 * (ar - a) + 77.5 * (vr - v) + 300.0 * (pr - p) + 0.7
    e = identify_axis(pr, vr, ar, p, v, a, f, fit_bias=True)
    assert np.allclose([e.M, e.D, e.K, e.bias], [5.0, 77.5, 300.0, 0.7], rtol=1e-10, atol=1e-10)
    assert e.n == n and e.r2 == pytest.approx(1.0)
    m = np.arange(n) % 2 == 0
    assert identify_axis(pr, vr, ar, p, v, a, f, mask=m, fit_bias=True).n == n // 2


def write_csv(log, path):
    """The rows of a SimLog as a CSV file with its header."""
    import csv
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(log.columns)
        w.writerows(log.data[: log.n].tolist())
    return path


def test_identify_accepts_csv_and_rejects_bad_input(tmp_path):
    log = synthetic_log(5.0, 77.5, 300.0, noise=False)
    path = write_csv(log, tmp_path / "log.csv")
    est = identify_log(path, axes=("x",))["x"]
    assert abs(percent_errors(est, 5.0, 77.5, 300.0)["M"]) < 1.0
    with pytest.raises(ValueError, match="axis"):
        identify_log(log, axes=("q",))
    with pytest.raises(ValueError, match="acceleration"):
        identify_log(log, axes=("x",), acceleration="bogus")
    with pytest.raises(ValueError, match="same length"):
        identify_axis(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="cutoff"):
        lowpass(np.zeros(100), 400.0, DT)


def test_second_difference_and_lowpass_are_zero_phase():
    t = np.arange(0, 4, DT)
    x = np.sin(2 * np.pi * 0.5 * t)
    a = second_difference(x, DT)
    assert np.allclose(a[5:-5], -(2 * np.pi * 0.5) ** 2 * x[5:-5], atol=1e-4)
    y = lowpass(x, 5.0, DT)
    assert np.abs(y - x)[200:-200].max() < 1e-3       # no delay at 0.5 Hz


def test_cli_identify_on_a_csv_log(tmp_path, capsys):
    """`mpic identify LOG` recovers known parameters from a CSV of synthetic eq. 5 data and
    rejects bad arguments with a message naming the argument."""
    import json

    from mpic.cli import main
    path = write_csv(synthetic_log(2.0, 40.0, 500.0, noise=False), tmp_path / "log.csv")
    assert main(["identify", str(path), "--axes", "x", "--imposed", "2,40,500", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert all(abs(e) < 1.0 for e in res["x"]["err_pct"].values())
    assert res["x"]["K"] == pytest.approx(500.0, rel=0.01)
    for argv, msg in ((["--axes", "x,w"], "--axes[1]='w'"), (["--imposed", "1,2"], "--imposed='1,2'"),
                      (["--imposed", "1,-2,3"], "--imposed D=-2.0"), (["--lowpass", "-1"], "--lowpass=-1.0")):
        with pytest.raises(SystemExit):
            main(["identify", str(path)] + argv)
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["identify", str(tmp_path / "missing.csv")])
    assert "no such file" in capsys.readouterr().err
