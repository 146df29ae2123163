"""A short seeded fuzzing campaign through the binding (the full one is
``mpic fuzz``, 1,000,000 inputs) and the CLI's argument checks."""
import numpy as np
import pytest

from mpic.cli.fuzz import main as fuzz_main
from mpic.experiments import fuzz


@pytest.fixture(scope="module")
def campaign():
    return fuzz.run_campaign(20_000, seed=1)


def test_short_campaign_keeps_the_contract(campaign):
    r = campaign
    assert r.ok, r.summary()
    assert r.exceptions == r.nonfinite == r.bad_status == r.du_box_violations == 0
    assert r.invalid_shape_errors == 0
    assert r.inputs + r.invalid_shape_inputs == 20_000
    assert set(r.per_config) == set(fuzz.CONFIGS)
    assert all(r.kinds[k] > 0 for k in fuzz.KINDS)
    # the adversarial inputs reached the core's checks
    for s in ("INVALID_INPUT", "STALE_INPUT", "ITERATION_LIMIT", "OPTIMAL"):
        assert r.statuses.get(s, 0) > 0, s
    text = r.summary()
    assert "updates/s" in text and "result: PASS" in text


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
