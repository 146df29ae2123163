"""mpic.Limits.FIELDS (the one table of Limits' vector fields, kLimitFields in C++): every entry is a
property of the binding, a key of the task file and a rule of the validation. The rules are
checked against a Python statement of them (the docstring of LimitRule / LimitZero), on seeded
random limits: a valid one passes, one entry broken is rejected with the field, the index and why."""
from __future__ import annotations

import math

import numpy as np
import pytest

import mpic
from mpic.tasks import ConfigError, parse_task

FIELDS = mpic.Limits.FIELDS
BOXES = [(f, g) for f, g in zip(FIELDS, FIELDS[1:]) if f["rule"] == "min"]


def test_the_table_is_the_binding():
    names = [f["name"] for f in FIELDS]
    # today's fields, and every box a min/max pair
    assert {"position_min", "position_max", "velocity_min", "velocity_max", "acceleration_min",
            "acceleration_max", "delta_u_min", "delta_u_max", "force_max"} <= set(names)
    for f, g in BOXES:
        assert g["rule"] == "max" and g["name"] == f["name"][:-4] + "_max"
    assert {f["rule"] for f in FIELDS} <= {"min", "max", "positive"}
    lim = mpic.Limits(4)
    for f in FIELDS:
        v = getattr(lim, f["name"])
        assert v.shape == (4,) and np.all(v == f["none"]), f["name"]
        assert f["none"] == (-math.inf if f["rule"] == "min" else math.inf)
        doc = getattr(mpic.Limits, f["name"]).__doc__
        assert doc.startswith(f"[{f['unit']}] ") and f["help"] in doc
        setattr(lim, f["name"], 0.5)                 # a writable view
        assert np.all(getattr(lim, f["name"]) == 0.5)
    for f in mpic.Limits.FLAGS:
        assert getattr(lim, f["name"]) is True
        setattr(lim, f["name"], False)
        assert getattr(lim, f["name"]) is False


def _valid(rng, m):
    """Random limits that keep every rule (some entries left unbounded)."""
    lim = mpic.Limits(m)
    for f, g in BOXES:
        lo, hi = np.full(m, -np.inf), np.full(m, np.inf)
        for i in range(m):
            if f["zero"] == "any":
                a, b = np.sort(rng.normal(size=2))
            else:
                a, b = -rng.uniform(0, 2), rng.uniform(0, 2)
            if rng.random() < 0.7:
                lo[i] = a
            if rng.random() < 0.7:
                hi[i] = b
        setattr(lim, f["name"], lo)
        setattr(lim, g["name"], hi)
    for f in FIELDS:
        if f["rule"] == "positive":
            setattr(lim, f["name"], np.where(rng.random(m) < 0.5, rng.uniform(0.1, 50, m), np.inf))
    return lim


def _break(rng, lim, m):
    """Breaks one rule of one entry; returns the message pattern the validation must give."""
    kinds = [("box", f, g) for f, g in BOXES] + [("pos", f, None) for f in FIELDS if f["rule"] == "positive"]
    kind, f, g = kinds[rng.integers(len(kinds))]
    i = int(rng.integers(m))
    if kind == "pos":
        v = getattr(lim, f["name"]).copy()
        v[i] = -rng.uniform(0, 5) if rng.random() < 0.7 else 0.0
        setattr(lim, f["name"], v)
        return rf"limits\.{f['name']}\[{i}\]: must be > 0"
    lo, hi = getattr(lim, f["name"]).copy(), getattr(lim, g["name"]).copy()
    how = rng.integers(3)
    if how == 0:                                     # min > max
        lo[i], hi[i] = 1.0, -1.0
        pat = rf"limits\.{f['name']}\[{i}\]: min > max \(1 > -1\)"
    elif how == 1:
        lo[i] = np.inf
        pat = rf"limits\.{f['name']}\[{i}\]: (must not be \+inf|min > max)"
    else:
        hi[i] = -np.inf
        pat = rf"limits\.({g['name']}\[{i}\]: must not be -inf|{f['name']}\[{i}\]: min > max)"
    setattr(lim, f["name"], lo)
    setattr(lim, g["name"], hi)
    return pat


@pytest.mark.parametrize("seed", range(6))
def test_validation_follows_each_fields_rule(seed):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        m = int(rng.integers(1, 7))
        lim = _valid(rng, m)
        lim.validate(m)                              # every rule kept: no error
        pat = _break(rng, lim, m)
        with pytest.raises(ValueError, match=pat):
            lim.validate(m)


def test_a_box_that_must_hold_zero_is_checked_and_a_rate_box_may_not_hold_it():
    for f, g in BOXES:
        for m in (1, 3, 6):
            lim = mpic.Limits(m)
            lo = np.full(m, -1.0)
            lo[m - 1] = 0.25                         # [0.25, 1]: no 0 inside
            setattr(lim, f["name"], lo)
            setattr(lim, g["name"], np.ones(m))
            if f["zero"] == "required":
                base = f["name"][:-4]
                with pytest.raises(ValueError, match=rf"limits\.{base}_min/max\[{m - 1}\]: the .* box must contain 0"):
                    lim.validate(m)
            else:                                    # the core accepts it (a choice made in code)
                lim.validate(m)


def test_a_wrong_size_names_the_field():
    with pytest.raises(ValueError, match=rf"limits\.{FIELDS[0]['name']}: wrong size, expected 6, got 3"):
        mpic.Limits(3).validate(6)
    for f in FIELDS:
        with pytest.raises(ValueError, match=rf"limits\.{f['name']}: expected a scalar or shape \(2,\)"):
            setattr(mpic.Limits(2), f["name"], [1.0, 2.0, 3.0])


def test_the_task_file_has_every_field_and_checks_it_by_its_rule():
    rng = np.random.default_rng(11)
    p0 = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.0])
    for f in FIELDS:
        n = int(rng.choice([3, 6]))
        sign = -1.0 if f["rule"] == "min" else 1.0
        vals = list(sign * rng.uniform(0.1, 2.0, n))
        for frame in ("task", "start"):
            task = parse_task({"limits": {f["name"]: vals, "position_frame": frame}})
            lim = task.make_limits(0.002, p0)
            want = np.full(6, f["none"])
            want[:n] = vals
            if frame == "start" and f["zero"] == "any" and f["rule"] != "positive":
                want = want + p0                     # a pose's box moves with the start pose
            np.testing.assert_array_equal(getattr(lim, f["name"]), want)
        if f["zero"] != "any" or f["rule"] == "positive":   # the wrong sign at entry 1
            bad = list(vals)
            bad[1] = -bad[1]
            with pytest.raises(ConfigError, match=rf"limits\.{f['name']}\[1\]: must be [<>] 0"):
                parse_task({"limits": {f["name"]: bad}})
        with pytest.raises(ConfigError, match=rf"limits\.{f['name']}\[0\]: must be a number or null"):
            parse_task({"limits": {f["name"]: ["x", 1, 1]}})
    for flag in mpic.Limits.FLAGS:
        assert getattr(parse_task({"limits": {flag["name"]: False}}).make_limits(), flag["name"]) is False


@pytest.mark.parametrize("seed", range(3))
def test_the_split_path_keeps_every_field(seed):
    """Per-axis sub-problems (decouple=1) get every box of the table: the same command as the
    coupled QP (decouple=0), with the box active (the command differs from the unbounded one)."""
    rng = np.random.default_rng(seed)
    imp = mpic.Impedance(rng.uniform(1, 3, 3), rng.uniform(20, 60, 3), rng.uniform(200, 600, 3))
    x0, u = np.zeros(9), np.zeros(3)
    xr = np.r_[np.zeros(3), rng.uniform(0.1, 0.3, 3) * rng.choice([-1, 1], 3), np.zeros(3)]
    free = mpic.MPIC(imp, dt=0.002, horizon=10).update(x0, u, xr, np.zeros(3)).u
    for f, g in BOXES:
        lim = mpic.Limits(3)
        b = 0.001 if f["zero"] == "any" else 0.05
        i = int(rng.integers(3))
        lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        lo[i], hi[i] = -b, b
        setattr(lim, f["name"], lo)
        setattr(lim, g["name"], hi)
        split = mpic.MPIC(imp, dt=0.002, horizon=10, limits=lim, decouple=1).update(x0, u, xr, np.zeros(3)).u
        coupled = mpic.MPIC(imp, dt=0.002, horizon=10, limits=lim, decouple=0).update(x0, u, xr, np.zeros(3)).u
        assert abs(coupled[i] - free[i]) > 1e-6, f["name"]           # the box is active
        np.testing.assert_allclose(split, coupled, rtol=0, atol=1e-7, err_msg=f["name"])
