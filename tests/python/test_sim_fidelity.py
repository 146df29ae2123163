"""The simulation behaves like the paper's real setup (the table task of `mpic reproduce`,
full path): the tool does not hop on the table, MPIC equals IC at acceleration level when no
constraint is active, MPIC slides along a position bound, and the plain eq. 5 fit identifies
the imposed impedance. The metrics are computed here from the logs (numpy), against the
thresholds of the acceptance criteria; the impedance law itself is the oracle of the fit."""
from __future__ import annotations

import numpy as np
import pytest

from mpic.experiments import reproduce as R

M_IMP, D_IMP, K_IMP = 5.0, 77.5, 300.0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("fidelity")
    model = R.build_model()
    logs = {}
    for name in ("unconstrained", "position"):
        _, lg = R.run_case(R.CASES[name], out, R.PATH, model, progress=False)
        logs[name] = lg
    return logs


def _sliding_window(log, t0=3.0, t1=19.0, around=0.3):
    t = log["t"]
    fxy = np.hypot(log["f_x"], log["f_y"])
    sel = (t >= t0) & (t <= t1)
    for i in np.where((fxy[1:] > 1.0) & (fxy[:-1] <= 1.0))[0] + 1:   # impacts with the bar
        sel &= np.abs(t - t[i]) > around
    return sel


@pytest.mark.parametrize("ctrl", ["ic", "mpic"])
def test_no_hopping_while_sliding_on_the_table(runs, ctrl):
    log = runs["unconstrained"][ctrl]
    sel = _sliding_window(log)
    assert sel.sum() > 5000
    fz = log["f_z"][sel]
    assert np.mean(np.abs(fz) < 0.05) <= 0.01          # contact lost in <= 1 % of the samples
    assert np.std(fz) <= 0.3                            # [N]
    du = np.abs(np.diff(log["u_z"]))[sel[1:] & sel[:-1]]
    assert np.mean(du <= 0.1) >= 0.99                   # |du_z| <= 0.1 m/s^2 per step
    assert np.median(-fz) == pytest.approx(50.0 * 0.02, rel=0.2)  # K_v,z x 2 cm below the top = 1 N


def test_mpic_equals_ic_at_acceleration_level_without_active_constraints(runs):
    ic, mp = runs["unconstrained"]["ic"], runs["unconstrained"]["mpic"]
    sel = (ic["t"] >= 3.0) & (ic["t"] <= 5.0)
    for ax in ("x", "y"):
        a, b = ic[f"u_{ax}"][sel], mp[f"u_{ax}"][sel]
        rms = lambda x: np.sqrt(np.mean(x ** 2))  # noqa: E731
        assert rms(b) <= 1.3 * rms(a), ax
        assert rms(b - a) <= 0.02, ax


def test_mpic_slides_along_the_position_bound(runs):
    mp = runs["position"]["mpic"]
    b = -0.006
    px, pr = mp["p_x"], mp["pr_x"]
    near = np.where(px <= b + 5e-4)[0]
    assert len(near)
    beyond = (pr < b - 2e-3) & (np.arange(len(px)) >= near[0])
    assert beyond.sum() > 500
    assert np.max(np.abs(px[beyond] - b)) <= 1e-3        # within 1 mm of the bound, no rebounds
    assert b - px.min() <= 5e-4                          # violation <= 0.5 mm


def _lowpass(x, hz, dt):
    from scipy.signal import butter, filtfilt
    bb, aa = butter(2, hz * 2 * dt)
    return filtfilt(bb, aa, x)


def _plain_fit(log, ax, dt=R.DT):
    """Eq. 5 by least squares, independently of mpic.experiments.identify: a = second difference of p, v
    and f as logged, all through the same 5 Hz zero-phase low-pass, no extra regressor, on the
    samples in contact with the table (|f_z| > 0.2 N), edges dropped."""
    p, v, f = log[f"p_{ax}"], log[f"v_{ax}"], log[f"f_{ax}"]
    pr, vr, ar = log[f"pr_{ax}"], log[f"vr_{ax}"], log[f"ar_{ax}"]
    a = np.zeros_like(p)
    a[1:-1] = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt ** 2
    F = [_lowpass(x, 5.0, dt) for x in (ar - a, vr - v, pr - p, f)]
    sel = np.abs(log["f_z"]) > 0.2
    sel[:200] = sel[-200:] = False
    A = np.c_[F[0], F[1], F[2]][sel]
    return np.linalg.lstsq(A, F[3][sel], rcond=None)[0]


@pytest.mark.parametrize("ax", ["x", "y"])
def test_plain_eq5_fit_identifies_the_imposed_impedance(runs, ax):
    M, D, K = _plain_fit(runs["unconstrained"]["ic"], ax)
    assert abs(M / M_IMP - 1) <= 0.15, M
    assert abs(D / D_IMP - 1) <= 0.04, D
    assert abs(K / K_IMP - 1) <= 0.01, K


def test_force_rate_diagnostic_damping(runs):
    """The force-rate fit (mpic.experiments.identify, as in the report) keeps D_v within 2 %. (Its mass is
    not a target: see the report's notes.)"""
    from mpic.experiments.identify import identify_log
    est = identify_log(runs["unconstrained"]["ic"], ("x", "y"), force_rate=("x", "y", "z"), lowpass_hz=5.0)
    for ax, e in est.items():
        assert abs(e.D / D_IMP - 1) <= 0.02, (ax, e.D)
