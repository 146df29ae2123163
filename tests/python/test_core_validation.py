"""Setup errors name the parameter, index and reason (ValueError)."""
import numpy as np
import pytest

import mpic


def imp6():
    return mpic.Impedance([5, 5, 5, 2, 2, 2], [77.5, 77.5, 31.6, 63.2, 63.2, 63.2], [300, 300, 50, 500, 500, 500])


@pytest.mark.parametrize(
    "args, match",
    [
        (([5, -1, 5], [1, 1, 1], [1, 1, 1]), r"mass\[1\]: must be finite and > 0"),
        (([5, 1, 5], [1, np.nan, 1], [1, 1, 1]), r"damping\[1\]"),
        (([5, 1, 5], [1, 1, 1], [1, 1]), r"stiffness: wrong size"),
        ((np.eye(7), np.eye(7), np.eye(7)), r"1\.\.6"),
        ((np.eye(2), np.eye(2), np.array([[1.0, 0.5], [0.0, 1.0]])), r"stiffness\[0,1\]: not symmetric"),
        ((np.eye(2), np.diag([1.0, -1.0]), np.eye(2)), r"damping: not positive definite"),
        ((np.eye(2), np.array([[1.0, 2.0], [2.0, 1.0]]), np.eye(2)), r"damping: not positive definite"),
        ((np.ones((2, 2, 2)), np.eye(2), np.eye(2)), r"mass: must be a length-m vector or an m x m matrix"),
    ],
)
def test_impedance_errors(args, match):
    with pytest.raises(ValueError, match=match):
        mpic.Impedance(*args)


def test_settings_errors():
    with pytest.raises(ValueError, match=r"dt: must be > 0"):
        mpic.MPIC(imp6(), dt=0.0)
    with pytest.raises(ValueError, match=r"dt: must be > 0"):
        mpic.MPIC(imp6(), dt=-0.002)
    with pytest.raises(ValueError, match=r"dt: must be > 0"):
        mpic.MPIC(imp6(), dt=float("nan"))
    with pytest.raises(ValueError, match=r"horizon: must be >= 1"):
        mpic.MPIC(imp6(), horizon=0)
    with pytest.raises(ValueError, match=r"weight\[0\]: must be finite and > 0"):
        mpic.MPIC(imp6(), weight=-np.ones(6))
    with pytest.raises(ValueError, match=r"weight: not positive definite"):
        mpic.MPIC(imp6(), weight=-np.eye(6))
    with pytest.raises(ValueError, match=r"weight: wrong size"):
        mpic.MPIC(imp6(), weight=np.eye(3))
    with pytest.raises(ValueError, match=r"backend: unknown backend 'foo'"):
        mpic.MPIC(imp6(), backend="foo")
    with pytest.raises(ValueError, match=r"max_iterations: must be >= 0"):
        mpic.MPIC(imp6(), max_iterations=-1)


def test_limits_errors():
    lim = mpic.Limits(6)
    lim.position_min[2], lim.position_max[2] = 0.1, 0.0
    with pytest.raises(ValueError, match=r"limits\.position_min\[2\]: min > max \(0\.1 > 0\)"):
        mpic.MPIC(imp6(), limits=lim)
    lim = mpic.Limits(6)
    with pytest.raises(ValueError, match=r"limits\.velocity_max\[4\]: must not be NaN"):
        v = np.full(6, np.inf)
        v[4] = np.nan
        lim.velocity_max = v
    with pytest.raises(ValueError, match=r"limits\.acceleration_min: expected a scalar or shape \(6,\)"):
        lim.acceleration_min = [1.0, 2.0]
    with pytest.raises(ValueError, match=r"wrong size"):
        mpic.MPIC(imp6(), limits=mpic.Limits(3))
    with pytest.raises(ValueError, match=r"Limits: task dimension m must be in 1\.\.6, got 0"):
        mpic.Limits(0)
    lim = mpic.Limits(6)
    lim.delta_u_min[1] = 0.05
    with pytest.raises(ValueError, match=r"delta_u_min/max\[1\]: the Δu box must contain 0"):
        mpic.MPIC(imp6(), limits=lim)


def test_update_shape_errors_are_value_errors():
    ctrl = mpic.MPIC(imp6())
    with pytest.raises(ValueError, match=r"x0: expected shape \(18,\)"):
        ctrl.update(np.zeros(17), np.zeros(6), np.zeros(18), np.zeros(6))
    with pytest.raises(ValueError, match=r"x_ref: expected shape \(18,\) or \(5, 18\)"):
        ctrl.update(np.zeros(18), np.zeros(6), np.zeros((4, 18)), np.zeros(6))


def test_limits_views_write_through_and_jerk():
    lim = mpic.Limits(3)
    lim.position_min[0] = -0.006
    assert lim.position_min[0] == -0.006
    lim.velocity_max = 0.02
    assert np.all(lim.velocity_max == 0.02)
    lim.set_jerk([-50, -50, -50], [50, 50, 50], 0.002)
    assert np.allclose(lim.delta_u_max, 0.1)
