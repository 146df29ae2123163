"""Online variable impedance in the closed loop: a schedule of the desired impedance and the
energy tank that keeps its changes passive.

Each control tick of :class:`mpic.sim.Simulation` (when it has a schedule or a tank):

1. the schedule gives the desired impedance: :class:`TimeSchedule` from the time t,
   :class:`ContactSchedule` from the measured contact force (the norm of the translational
   part of the F/T wrench the controller uses, with hysteresis);
2. with a tank (:class:`mpic.EnergyTank`), the change from the impedance in use to the desired
   one is applied only as far as the tank's energy allows (stiffness and inertia interpolated;
   the damping as desired), with x = [p_dot; p] of the controller's task state and x_ref =
   [p_dot_r; p_r] of the tick's reference;
3. the impedance to apply goes to :meth:`mpic.ArmController.set_impedance` only when it
   differs from the one in use (a change of the MPIC's impedance rebuilds its condensed QP).

:class:`VariableImpedance` does steps 1-3 and keeps the log values of the tick (the columns
:data:`mpic.logs.log.IMPEDANCE_COLUMNS`).  A schedule is a callable ``schedule(t, f) ->
mpic.Impedance`` that returns the same object as long as the desired impedance stays the
same (the loop compares by identity first), so any such callable works too.
"""
from __future__ import annotations

import bisect
import math

import numpy as np

__all__ = ["TimeSchedule", "ContactSchedule", "VariableImpedance", "impedance_of"]

_KEYS = ("mass", "damping", "stiffness")


def _full(name, v) -> np.ndarray:
    a = np.asarray(v, float)
    if a.ndim == 1:
        a = np.diag(a)
    if a.shape != (6, 6):
        raise ValueError(f"{name}: need 6 values or a 6x6 matrix, got shape {np.shape(v)}")
    return a


def _matrices(name, imp) -> dict:
    if not isinstance(imp, dict) or any(k not in imp for k in _KEYS):
        raise ValueError(f"{name}: expected a dict with mass, damping, stiffness")
    return {k: _full(f"{name}.{k}", imp[k]) for k in _KEYS}


def impedance_of(mats: dict):
    """mpic.Impedance of {"mass", "damping", "stiffness"} (6 values or 6x6 each)."""
    from mpic import _core
    return _core.Impedance(mats["mass"], mats["damping"], mats["stiffness"])


class TimeSchedule:
    """Desired impedance piecewise in time.

    base: {"mass", "damping", "stiffness"} (6 values or 6x6), the impedance at t = 0;
    points: [(t, {"mass", "damping", "stiffness"}), ...] with t >= 0 strictly increasing
    (complete dicts: the caller fills omitted values with the base ones);
    interpolation: ``"constant"`` = each point's impedance from its t until the next point,
    ``"linear"`` = a linear ramp of M, D, K from the previous point (the base at t = 0) that
    reaches each point at its t (convex combinations of SPD matrices stay SPD); after the last
    point its impedance is held.
    """

    def __init__(self, base: dict, points, interpolation: str = "constant"):
        if interpolation not in ("constant", "linear"):
            raise ValueError(f"interpolation={interpolation!r}: expected 'constant' or 'linear'")
        pts = list(points)
        if not pts:
            raise ValueError("points: need at least one (t, impedance)")
        times, mats = [], []
        for i, (t, imp) in enumerate(pts):
            t = float(t)
            if not math.isfinite(t) or t < 0:
                raise ValueError(f"points[{i}].t={t!r}: must be finite and >= 0 [s]")
            if times and not t > times[-1]:
                raise ValueError(f"points[{i}].t={t!r}: must be > points[{i - 1}].t = {times[-1]!r} [s]")
            times.append(t)
            mats.append(_matrices(f"points[{i}]", imp))
        if times[0] > 0.0:                       # the base impedance is the knot at t = 0
            times.insert(0, 0.0)
            mats.insert(0, _matrices("base", base))
        self.interpolation = interpolation
        self.times = times                       # knot times [s]
        self.knots = mats                        # knot impedances (6x6 matrices)
        self._imps = [impedance_of(m) for m in mats]

    def index(self, t: float) -> int:
        """Knot in force at t: the last with time <= t (0 before the first)."""
        return max(0, bisect.bisect_right(self.times, t) - 1)

    def matrices(self, t: float) -> dict:
        """The desired {"mass", "damping", "stiffness"} 6x6 matrices at t [s]."""
        j = self.index(t)
        if self.interpolation == "constant" or j == len(self.times) - 1:
            return self.knots[j]
        s = (t - self.times[j]) / (self.times[j + 1] - self.times[j])
        a, b = self.knots[j], self.knots[j + 1]
        return {k: (1.0 - s) * a[k] + s * b[k] for k in _KEYS}

    def __call__(self, t: float, f=None):
        j = self.index(t)
        if self.interpolation == "constant" or j == len(self.times) - 1 or t == self.times[j]:
            return self._imps[j]
        return impedance_of(self.matrices(t))


class ContactSchedule:
    """Desired impedance switched by the contact force: ``contact`` while |f_xyz| [N] is above
    ``force_threshold``, ``base`` again once it falls below ``release_threshold`` (<=
    force_threshold: hysteresis).  A non-finite force keeps the state.  ``contact`` (bool) is
    the state after the last call."""

    def __init__(self, base: dict, contact: dict, force_threshold: float,
                 release_threshold: float | None = None):
        th = float(force_threshold)
        rel = th if release_threshold is None else float(release_threshold)
        if not (math.isfinite(th) and th > 0):
            raise ValueError(f"force_threshold={force_threshold!r}: must be finite and > 0 [N]")
        if not (math.isfinite(rel) and 0 <= rel <= th):
            raise ValueError(f"release_threshold={release_threshold!r}: must be in [0, "
                             f"force_threshold = {th:g}] [N]")
        self.force_threshold, self.release_threshold = th, rel
        self.base, self.contact_matrices = _matrices("base", base), _matrices("contact", contact)
        self._base, self._contact = impedance_of(self.base), impedance_of(self.contact_matrices)
        self.contact = False

    def reset(self) -> None:
        self.contact = False

    def __call__(self, t: float, f):
        fn = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        if self.contact:
            if fn < self.release_threshold:
                self.contact = False
        elif fn > self.force_threshold:
            self.contact = True
        return self._contact if self.contact else self._base


class VariableImpedance:
    """Steps 1-3 of the module docstring, once per control tick.

    schedule: ``fn(t, f) -> mpic.Impedance`` or None (the initial impedance throughout);
    tank: an :class:`mpic.EnergyTank` holding ``initial`` (or None); initial: the
    mpic.Impedance the arm controller was built with; dt: control period [s].

    :meth:`update` returns the impedance to set on the arm controller, or None when the one
    in use stays; ``row`` then holds the tick's log values in the order of
    :data:`mpic.logs.log.IMPEDANCE_COLUMNS`: tank energy [J] (NaN without a tank), tank limited
    (0/1), the diagonal of the desired K_v and of the applied K_v (x y z rx ry rz).
    ``changes`` counts the impedances set, ``limited_steps`` the ticks the tank limited.
    """

    def __init__(self, schedule, tank, initial, dt: float):
        from mpic import _core
        if schedule is not None and not callable(schedule):
            raise ValueError(f"impedance_schedule={schedule!r}: expected fn(t, f) -> mpic.Impedance "
                             "(mpic.schedules.TimeSchedule, ContactSchedule)")
        if tank is not None and not isinstance(tank, _core.EnergyTank):
            raise ValueError(f"tank={tank!r}: expected a mpic.EnergyTank")
        if tank is not None and tank.dim != 6:
            raise ValueError(f"tank: dimension {tank.dim}, the arm controller's impedance is 6-D")
        self.schedule, self.tank, self.dt = schedule, tank, float(dt)
        self.initial = initial
        self.applied = initial                  # the impedance in use
        self._mats = self._arrays(initial)
        self._desired = initial
        self._k_des = np.diag(initial.stiffness).copy()
        self.row = np.full(14, np.nan)
        self.row[1] = 0.0
        self.row[2:8] = self._k_des
        self.row[8:14] = self._k_des
        if tank is not None:
            self.row[0] = tank.energy
        self._x = np.zeros(12)
        self._xr = np.zeros(12)
        self.changes = 0
        self.limited_steps = 0

    @staticmethod
    def _arrays(imp):
        return imp.mass, imp.damping, imp.stiffness

    def _differs(self, imp) -> bool:
        M, D, K = self._arrays(imp)
        M0, D0, K0 = self._mats
        return not (np.array_equal(K, K0) and np.array_equal(D, D0) and np.array_equal(M, M0))

    def update(self, t: float, f, arm, q, dq, p_ref, v_ref):
        """One tick: t [s], f the wrench the controller uses (6,), arm the mpic.ArmController,
        q, dq the measured joint state, p_ref, v_ref the tick's reference (6,)."""
        desired = self._desired if self.schedule is None else self.schedule(t, f)
        row = self.row
        if desired is not self._desired:
            self._desired = desired
            self._k_des = np.diag(desired.stiffness)
            row[2:8] = self._k_des
        tank = self.tank
        new = None
        if tank is None:
            if desired is not self.applied:
                if self._differs(desired):
                    new = desired
                else:
                    self.applied = desired      # the same values: nothing to set
        else:
            try:
                p, v = arm.task_state(q, dq)
                ok = True
            except ValueError:                  # non-finite joint state: keep what is in use
                ok = False
            if ok:
                x, xr = self._x, self._xr
                x[0:6], x[6:12] = v, p
                xr[0:6], xr[6:12] = v_ref, p_ref
                applied = tank.step(desired, x, xr, self.dt)
                if tank.limited:
                    self.limited_steps += 1
                    if self._differs(applied):
                        new = applied
                elif desired is not self.applied:
                    if self._differs(desired):
                        new = desired           # not limited: the tank applied the desired one
                    else:
                        self.applied = desired
            row[0] = tank.energy
            row[1] = 1.0 if (ok and tank.limited) else 0.0
        if new is not None:
            self.applied = new
            self._mats = self._arrays(new)
            row[8:14] = np.diag(self._mats[2])
            self.changes += 1
        return new
