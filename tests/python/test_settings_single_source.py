"""One source for every MPIC setting: the C++ struct mpic::MpicSettings, bound as
mpic.MpicSettings. Its defaults are read from the C++ object by the Python constructor and by
the task files, and every field can be set from both. The expectations below are built from
mpic.MpicSettings() itself, so a changed C++ default moves them with it."""
import math

import numpy as np
import pytest

import mpic
import mpic.tasks as C

IMP = mpic.Impedance([5.0] * 6, [77.5] * 6, [300.0] * 6)
# fields the controller resolves when it is built (0 = auto -> a value)
RESOLVED = {"max_time_gap", "max_iterations"}


def _other_value(key, default):
    """A valid value different from the default, derived from the default."""
    if key == "weight":
        return [2.0, 2.0, 2.0, 3.0, 3.0, 3.0]
    if key == "backend":
        return "qpoases" if default == mpic.QpBackend.DUAL_ACTIVE_SET else "dual_active_set"
    if key == "factorization":
        return "range_space" if default == mpic.QpFactorization.NULL_SPACE else "null_space"
    if key in ("decouple", "lookahead_steps"):
        return 0 if default != 0 else 1
    if isinstance(default, bool):
        return not default
    if isinstance(default, int):
        return default + 3
    if math.isinf(default):
        return 0.05
    return default * 2.0 if default else 0.003


def _same(key, got, want):
    if key == "weight":
        return np.allclose(got, np.diag(want))
    if key == "backend":
        return got == (mpic.QpBackend.QPOASES if want == "qpoases" else mpic.QpBackend.DUAL_ACTIVE_SET)
    if key == "factorization":
        return got == getattr(mpic.QpFactorization, want.upper()) if isinstance(want, str) else got == want
    return got == pytest.approx(want)


def test_the_task_schema_covers_every_field():
    assert set(C.MPIC_SETTINGS_FIELDS) == set(mpic.MpicSettings.FIELDS) - {"dt"}


def test_defaults_come_from_the_cpp_object():
    d = mpic.MpicSettings()
    ctl = C.parse_task({}).controller
    assert ctl.rate == pytest.approx(1.0 / d.dt)
    built = mpic.MPIC(IMP).settings
    for k in mpic.MpicSettings.FIELDS:
        want = getattr(d, k)
        if k not in ("dt", "weight"):
            got = getattr(ctl, k)
            assert (got == want.name.lower()) if k in ("backend", "factorization") else (got == want), k
        if k not in RESOLVED:
            b = getattr(built, k)
            assert (b is None and want is None) if k == "weight" else b == want, k


@pytest.mark.parametrize("key", [k for k in mpic.MpicSettings.FIELDS if k != "dt"])
def test_every_field_from_yaml_and_from_python(key):
    d = mpic.MpicSettings()
    v = _other_value(key, getattr(d, key))
    from_yaml = C.parse_task({"controller": {"type": "mpic", key: v}}).make_controller().settings
    assert _same(key, getattr(from_yaml, key), v), (key, getattr(from_yaml, key), v)
    from_py = mpic.MPIC(IMP, **{key: v}).settings
    assert _same(key, getattr(from_py, key), v)
    s = mpic.MpicSettings()
    setattr(s, key, v)
    assert _same(key, getattr(mpic.MPIC(IMP, settings=s).settings, key), v)
    for other in mpic.MpicSettings.FIELDS:          # nothing else moved
        if other not in (key, "weight", "dt") and other not in RESOLVED:
            assert getattr(from_yaml, other) == getattr(d, other), (key, other)


def test_rate_sets_dt():
    c = C.parse_task({"controller": {"rate": 1000}}).make_controller()
    assert c.settings.dt == pytest.approx(1e-3)


def test_bad_settings_name_the_field():
    with pytest.raises(TypeError, match="unknown keyword 'horizn'.*horizon"):
        mpic.MPIC(IMP, horizn=5)
    with pytest.raises(ValueError, match="^horizon: expected int, got str"):
        mpic.MPIC(IMP, horizon="5")
    with pytest.raises(ValueError, match="^soft_penalty_quadratic: must be > 0"):
        mpic.MPIC(IMP, soft_penalty_quadratic=0.0)
    with pytest.raises(ValueError, match="^time_check_interval: must be >= 1"):
        s = mpic.MpicSettings()
        s.time_check_interval = 0
        s.validate()
    with pytest.raises(C.ConfigError, match=r"controller\.force_jump_hold: must be >= 0"):
        C.parse_task({"controller": {"force_jump_hold": -1}})
    with pytest.raises(C.ConfigError, match=r"controller\.max_time_gap: must be >= 0"):
        C.parse_task({"controller": {"max_time_gap": -0.1}})


def test_settings_object_is_a_copy():
    s = mpic.MpicSettings()
    c = mpic.MPIC(IMP, settings=s, horizon=8)
    assert c.horizon == 8 and s.horizon == mpic.MpicSettings().horizon
    got = c.settings
    got.horizon = 3
    assert c.settings.horizon == 8


# ------------------------------------------------------------------ the arm controller's settings
def _other_arm_value(key, default):
    if isinstance(default, bool):
        return not default
    if math.isinf(default):
        return 500.0
    return default * 2.0 if default else 0.01


def test_arm_schema_covers_every_arm_settings_field():
    s = mpic.ArmSettings()
    public = {k for k in dir(s) if not k.startswith("_") and not callable(getattr(s, k))}
    assert set(C.arm_settings_fields()) == public - {"dt"}


@pytest.mark.parametrize("key", C.arm_settings_fields())
def test_every_arm_field_from_yaml_reaches_the_arm_controller(key):
    v = _other_arm_value(key, getattr(mpic.ArmSettings(), key))
    sim = C.parse_task({"duration": 0.1, "arm_controller": {key: v}}).make_simulation()
    got = getattr(sim.arm_controller.settings, key)
    assert got == pytest.approx(v), (key, got, v)
    base = C.parse_task({"duration": 0.1}).make_simulation().arm_controller.settings
    for other in C.arm_settings_fields():             # nothing else moved
        if other != key:
            assert getattr(sim.arm_controller.settings, other) == getattr(base, other), (key, other)


def test_bad_arm_settings_name_the_field():
    with pytest.raises(C.ConfigError, match=r"arm_controller\.torque_cutof: unknown .*did you mean 'torque_cutoff'"):
        C.parse_task({"arm_controller": {"torque_cutof": 10.0}})
    with pytest.raises(C.ConfigError, match=r"arm_controller\.brake_time_constant: must be finite and > 0"):
        C.parse_task({"arm_controller": {"brake_time_constant": 0.0}})
    with pytest.raises(C.ConfigError, match=r"arm_controller\.compensate_damping: must be true or false"):
        C.parse_task({"arm_controller": {"compensate_damping": 1}})


def test_positional_arguments_keep_their_order():
    """(impedance, dt, horizon, limits, weight) by position, as the constructor took them before."""
    W = np.diag([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    lim = mpic.Limits(6)
    c = mpic.MPIC(IMP, 0.001, 7, lim, W)
    assert c.settings.dt == pytest.approx(0.001) and c.horizon == 7
    np.testing.assert_allclose(c.settings.weight, W)
    s = mpic.MpicSettings()
    s.weight = [4.0] * 6
    np.testing.assert_allclose(mpic.MPIC(IMP, settings=s, weight=None).settings.weight, 4.0 * np.eye(6))
