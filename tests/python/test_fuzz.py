"""A short seeded fuzzing campaign through the binding (the full one is
``mpic fuzz``, 1,000,000 inputs) and the CLI's argument checks."""
import numpy as np
import pytest

from mpic.cli.fuzz import main as fuzz_main
from mpic.experiments import fuzz


@pytest.fixture(scope="module")
def campaign():
    return fuzz.run_campaign(2000 * len(fuzz.CONFIGS), seed=1)  # a chunk for every configuration


def test_short_campaign_keeps_the_contract(campaign):
    r = campaign
    assert r.ok, r.summary()
    assert r.exceptions == r.nonfinite == r.bad_status == r.du_box_violations == 0
    assert r.invalid_shape_errors == 0
    assert r.inputs + r.invalid_shape_inputs == 2000 * len(fuzz.CONFIGS)
    assert set(r.per_config) == set(fuzz.CONFIGS)
    assert all(r.kinds[k] > 0 for k in fuzz.KINDS)
    # the adversarial inputs reached the core's checks
    for s in ("INVALID_INPUT", "STALE_INPUT", "ITERATION_LIMIT", "OPTIMAL"):
        assert r.statuses.get(s, 0) > 0, s
    text = r.summary()
    assert "updates/s" in text and "result: PASS" in text


def test_budget_configurations_keep_the_twins_first_stage_limits():
    """The time-budget configurations: steps cut by the budget are checked against the
    unbudgeted twin (first-stage rows on eq. 13), and none breaks a limit the twin keeps."""
    cfg = [c for c in fuzz.CONFIGS if c in fuzz.BUDGET_CONFIGS]
    assert len(cfg) == 4
    r = fuzz.run_campaign(8000, seed=5, configs=cfg)
    assert r.ok, r.summary()
    assert r.cut_steps > 50 and r.cut_limit_breaks == 0, (r.cut_steps, r.examples)
    assert "budget cuts" in r.summary()


def test_first_stage_violation_oracle():
    """The fuzz oracle itself: the violations of eq. 13's first-stage rows in Δu units."""
    import mpic

    lim = mpic.Limits(6)
    lim.velocity_max[0] = 0.1
    lim.position_min[1] = 0.0
    lim.set_velocity_directions(np.array([[1.0, 1.0, 0, 0, 0, 0]]), np.array([0.2]))
    x0 = np.zeros(18)
    x0[0] = 0.1                                          # at the velocity bound
    u = np.zeros(6)
    u[0] = 1.0                                           # v_1 = 0.1 + 0.002: 1 m/s^2 over
    soft, hard = fuzz.first_stage_violation(lim, x0, np.zeros(6), u)
    assert np.isclose(soft, 1.0) and hard == 0.0
    x0[0], x0[7], u[:] = 0.0, -1e-6, 0.0                 # p_y 1 um below its bound
    soft, _ = fuzz.first_stage_violation(lim, x0, np.zeros(6), u)
    assert np.isclose(soft, 1e-6 / (0.5 * 0.002 ** 2))
    x0[7], x0[0], x0[1] = 0.0, 0.15, 0.15                # d^T v = 0.3 > 0.2 (|d| = sqrt 2)
    soft, _ = fuzz.first_stage_violation(lim, x0, np.zeros(6), u)
    assert np.isclose(soft, max(0.05 / 0.002, 0.1 / (0.002 * np.sqrt(2))))


def test_seeded_and_reproducible():
    cfg = ["paper_soft_H5", "coupled_spd_H1"]
    a = fuzz.run_campaign(3000, seed=7, configs=cfg)
    b = fuzz.run_campaign(3000, seed=7, configs=cfg)
    assert a.statuses == b.statuses and a.kinds == b.kinds
    c = fuzz.run_campaign(3000, seed=8, configs=cfg)
    assert c.statuses != a.statuses


def test_main_prints_summary(capsys):
    assert fuzz_main(["-n", "500", "--seed", "3", "--configs", "unconstrained_H5", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "mpic fuzz --inputs 500 --seed 3" in out and "result: PASS" in out
    assert "mpic fuzz (arm controller): 500 steps" in out and out.count("result: PASS") == 2


def test_arm_campaign_keeps_the_contract():
    """ArmController.step: never raises, finite torques within the limits, a valid status, on
    seeded random and adversarial inputs (wrong shapes and types included)."""
    from mpic.experiments.fuzz_arm import ARM_CONFIGS, KINDS, run_arm_campaign
    r = run_arm_campaign(12_000, seed=2)
    assert r.ok, r.summary()
    assert r.exceptions == r.nonfinite == r.torque_limit_violations == r.bad_status == 0
    assert r.inputs == 12_000 and set(r.per_config) == set(ARM_CONFIGS)
    assert all(r.kinds[k] > 0 for k in KINDS)
    for f in ("MALFORMED", "JOINT_INVALID", "WRENCH_INVALID", "REFERENCE_INVALID", "STALE", "BRAKE",
              "SATURATED", "RATE_LIMITED"):
        assert r.flags.get(f, 0) > 0, f
    for st in ("OPTIMAL", "INVALID_INPUT", "STALE_INPUT"):
        assert r.statuses.get(st, 0) > 0, st


@pytest.mark.parametrize("argv, message", [
    (["-n", "0"], "--inputs=0: must be >= 1"),
    (["-n", "many"], "--inputs='many': expected an integer"),
    (["--seed", "-1"], "--seed=-1: must be >= 0"),
    (["--seed", "1.5"], "--seed='1.5': expected an integer"),
    (["--configs", "paper_soft_H5,nope"], "--configs[1]='nope': unknown configuration"),
    (["--configs", ","], "--configs=',': no configuration given"),
    (["--invalid-share", "0.9"], "--invalid-share='0.9': must be in [0, 0.5]"),
    (["--invalid-share", "x"], "--invalid-share='x': expected a number"),
    (["--arm-inputs", "-3"], "--arm-inputs=-3: must be >= 0"),
])
def test_cli_validation(argv, message, capsys):
    assert fuzz_main(argv + ["--quiet"]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("kw, message", [
    (dict(n=0), r"n=0: must be an integer >= 1"),
    (dict(n=10, seed=-2), r"seed=-2: must be an integer >= 0"),
    (dict(n=10, configs=["x"]), r"configs\[0\]='x': unknown configuration"),
    (dict(n=10, configs=[]), r"configs: empty"),
    (dict(n=10, invalid_share=1.0), r"invalid_share=1.0: must be in \[0, 0.5\]"),
    (dict(n=10, invalid_share="a"), r"invalid_share='a': expected a number"),
])
def test_run_campaign_validation(kw, message):
    with pytest.raises(ValueError, match=message):
        fuzz.run_campaign(**kw)
