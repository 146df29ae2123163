"""Task references p_r(t), p_dot_r(t), p_ddot_r(t): hold, step, sinusoid, circle, waypoints
(quintic polynomial path) and any function of t, one implementation each.  The simulation and
the robot drivers sample them the same way (:class:`ReferenceTable`); the task files build
them (:meth:`mpic.tasks.TaskConfig.make_reference`).  numpy only.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from mpic._checks import check_number

__all__ = ["M_TASK", "Reference", "ReferenceTable", "ConstantReference", "StepReference",
           "SinusoidReference", "FunctionReference", "PolynomialPathReference", "CircleReference",
           "default_task_reference", "DEFAULT_TASK_IMPEDANCE", "pose6"]

M_TASK = 6  # task dimension m (3 translation + 3 rotation)


class Reference:
    """Task reference p_r(t), p_dot_r(t), p_ddot_r(t), each 6-D (task frame; the
    orientation part is relative to the reference orientation, usually 0).

    Subclasses implement :meth:`sample` for an array of times; ``ref(t)`` gives one
    time, :meth:`horizon` the H rows at t + k dt (k = 0..H-1) for MPIC.
    """

    def sample(self, t: np.ndarray):
        raise NotImplementedError

    def __call__(self, t: float):
        P, V, A = self.sample(np.array([t], float))
        return P[0], V[0], A[0]

    def horizon(self, t: float, dt: float, H: int):
        return self.sample(t + dt * np.arange(H))


class ReferenceTable:
    """The rows a control loop needs of a :class:`Reference`, sampled in blocks: the reference at
    step k is ``sample(k dt + j dt)``, j = 0..H-1 (the times of :meth:`Reference.horizon`), and a
    block of ``block`` steps is one vectorized ``sample`` call.  ``at(k)`` returns (P, V, A), each
    (H, 6) C-contiguous views; a new block is sampled when k leaves the current one or when
    ``reference`` is replaced."""

    def __init__(self, reference: Reference, dt: float, H: int, block: int = 1000):
        self.reference, self.dt, self.H, self.block = reference, float(dt), int(H), max(1, int(block))
        self._ref, self._k0, self._k1 = None, 0, 0
        self._offsets = self.dt * np.arange(self.H)

    def at(self, k: int):
        if self.reference is not self._ref or not self._k0 <= k < self._k1:
            self._ref, self._k0, self._k1 = self.reference, k, k + self.block
            ts = np.arange(self._k0, self._k1) * self.dt
            times = (ts[:, None] + self._offsets).ravel() if self.H > 1 else ts
            self._P, self._V, self._A = (np.ascontiguousarray(X).reshape(self.block, self.H, M_TASK)
                                         for X in self.reference.sample(times))
        i = k - self._k0
        return self._P[i], self._V[i], self._A[i]

    def span(self, k: int, count: int):
        """(P, V, A) of steps k .. k + c - 1, each (c, H, 6) C-contiguous, c = min(count, the
        steps left in k's block) >= 1."""
        self.at(k)
        i = k - self._k0
        j = min(i + max(1, int(count)), self.block)
        return self._P[i:j], self._V[i:j], self._A[i:j]


def pose6(p, name="p"):
    p = np.asarray(p, float).reshape(-1)
    if p.shape[0] == 3:
        p = np.r_[p, 0.0, 0.0, 0.0]
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}={p!r}: need 3 or 6 finite numbers [m (, rad)]")
    return p


class ConstantReference(Reference):
    """Hold p (3 or 6 values)."""

    def __init__(self, p):
        self.p = pose6(p)

    def sample(self, t):
        n = len(t)
        return np.tile(self.p, (n, 1)), np.zeros((n, 6)), np.zeros((n, 6))


class StepReference(Reference):
    """p0 for t < t_step, p1 afterwards (velocity and acceleration references 0)."""

    def __init__(self, p0, p1, t_step: float = 0.0):
        self.p0, self.p1, self.t_step = pose6(p0, "p0"), pose6(p1, "p1"), float(t_step)

    def sample(self, t):
        P = np.where((np.asarray(t) >= self.t_step)[:, None], self.p1, self.p0)
        return P, np.zeros_like(P), np.zeros_like(P)


class SinusoidReference(Reference):
    """p0 + amp * sin(2 pi freq t + phase), per component (6-vectors)."""

    def __init__(self, p0, amplitude, freq_hz, phase=0.0):
        self.p0 = pose6(p0, "p0")
        self.amp = np.broadcast_to(np.asarray(amplitude, float), (6,)).copy()
        self.w = 2 * np.pi * np.broadcast_to(np.asarray(freq_hz, float), (6,)).copy()
        self.phase = np.broadcast_to(np.asarray(phase, float), (6,)).copy()

    def sample(self, t):
        arg = np.outer(t, self.w) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return self.p0 + self.amp * s, self.amp * self.w * c, -self.amp * self.w ** 2 * s


class FunctionReference(Reference):
    """Wrap ``fn(t_array) -> (P, V, A)`` with arrays of shape (len(t), 6)."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def sample(self, t):
        return self.fn(np.asarray(t, float))


class PolynomialPathReference(Reference):
    """Smooth path through waypoints: quintic (minimum-jerk) segments with zero
    velocity and acceleration at every waypoint.

    waypoints: (k, 3) or (k, 6) task poses; durations: (k-1,) segment times [s];
    t0: start time [s] (the first waypoint is held before t0, the last after the end).
    """

    def __init__(self, waypoints, durations, t0: float = 0.0):
        W = np.asarray(waypoints, float)
        if W.ndim != 2 or W.shape[1] not in (3, 6) or len(W) < 2:
            raise ValueError(f"waypoints: need shape (k >= 2, 3 or 6), got {W.shape}")
        if W.shape[1] == 3:
            W = np.hstack([W, np.zeros((len(W), 3))])
        T = np.asarray(durations, float).reshape(-1)
        if T.shape != (len(W) - 1,) or not np.all(T > 0):
            raise ValueError(f"durations: need {len(W) - 1} positive values [s], got {T}")
        self.W, self.T, self.t0 = W, T, float(t0)
        self.tk = self.t0 + np.r_[0.0, np.cumsum(T)]

    @property
    def t_end(self) -> float:
        return float(self.tk[-1])

    def sample(self, t):
        t = np.asarray(t, float)
        i = np.minimum(np.maximum(np.searchsorted(self.tk, t, side="right") - 1, 0), len(self.T) - 1)
        T = self.T[i]
        s = np.minimum(np.maximum((t - self.tk[i]) / T, 0.0), 1.0)
        # minimum-jerk profile: 10 s^3 - 15 s^4 + 6 s^5 and its derivatives
        h = s ** 3 * (10 - 15 * s + 6 * s * s)
        hd = 30 * s ** 2 * (1 - s) ** 2 / T
        hdd = 60 * s * (1 - s) * (1 - 2 * s) / T ** 2
        D = self.W[i + 1] - self.W[i]
        return self.W[i] + h[:, None] * D, hd[:, None] * D, hdd[:, None] * D


_PLANES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2), "zx": (2, 0), "yx": (1, 0), "zy": (2, 1)}


class CircleReference(Reference):
    """Circle in a task-frame plane, started and stopped smoothly.

    p0: start pose (3 or 6); radius [m]; period [s] of one turn at full speed;
    plane: two task axes, e.g. ``"xy"`` (the circle runs from the first axis towards the
    second); center: circle centre relative to p0 (default: p0 lies on the circle, at
    angle 0, i.e. centre = p0 - radius * e1); t0: start time [s]; ramp: time [s] over
    which the angular speed rises from 0 to 2 pi / period (smoothstep, so velocity and
    acceleration references are continuous), and falls again before ``t0 + duration``
    (None = circle for ever); approach: when ``center`` puts p0 off the circle, a
    minimum-jerk move of this length [s] to the start point precedes the circle.

    Angle: theta_dot = w sigma(t / ramp) with sigma = 3 s^2 - 2 s^3, so during the ramp
    theta = w ramp (s^3 - s^4 / 2); afterwards theta grows at w.  Position
    c + r (cos theta e1 + sin theta e2), velocity r theta_dot (-sin, cos), acceleration
    r theta_ddot (-sin, cos) - r theta_dot^2 (cos, sin).
    """

    def __init__(self, p0, radius: float, period: float, plane: str = "xy", center=None,
                 t0: float = 0.0, ramp: float = 1.0, duration: float | None = None,
                 approach: float = 1.0):
        self.p0 = pose6(p0, "p0")
        for name, v, lo_open in (("radius", radius, True), ("period", period, True),
                                 ("t0", t0, False), ("ramp", ramp, False),
                                 ("approach", approach, True)):
            check_number(name, v, lo=0.0, lo_open=lo_open)
        if plane not in _PLANES:
            raise ValueError(f"plane={plane!r}: expected one of {', '.join(_PLANES)}")
        self.r, self.w = float(radius), 2 * np.pi / float(period)
        self.i, self.j = _PLANES[plane]
        self.ramp = float(ramp)
        self.t0 = float(t0)
        e1 = np.zeros(6)
        e1[self.i] = 1.0
        if center is None:
            self.c = self.p0 - self.r * e1
            self.pre = None
        else:
            c = np.asarray(center, float).reshape(-1)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ValueError(f"center={center!r}: need 3 finite numbers [m] (relative to p0)")
            self.c = self.p0 + np.r_[c, 0, 0, 0]
            start = self.c + self.r * e1
            self.pre = PolynomialPathReference(np.vstack([self.p0, start]), [float(approach)],
                                               t0=self.t0)
            self.t0 += float(approach)
        self.t_stop = None
        if duration is not None:
            check_number("duration", duration, lo=2 * self.ramp, unit="s")
            self.t_stop = self.t0 + float(duration)

    def _theta(self, t):
        """theta, theta_dot, theta_ddot at times t (array) since the start of the circle."""
        T, w = self.ramp, self.w

        def up(tau):
            if T <= 0:
                return w * tau, np.full_like(tau, w), np.zeros_like(tau)
            s = np.clip(tau / T, 0.0, 1.0)
            th = np.where(tau < T, w * T * (s ** 3 - 0.5 * s ** 4), w * (0.5 * T + (tau - T)))
            return th, w * s * s * (3 - 2 * s), w * 6 * s * (1 - s) / T * (tau < T)

        tau = np.maximum(t - self.t0, 0.0)
        th, thd, thdd = up(tau)
        if self.t_stop is not None:
            # the ramp down mirrors the ramp up: theta_dot(t) = w - (w - up'(t - t_down))
            td = self.t_stop - T - self.t0
            late = tau > td
            th_d, thd_d, thdd_d = up(np.minimum(tau - td, T) * late)
            th_end = w * (0.5 * T + (td - T)) if T > 0 else w * td
            th = np.where(late, th_end + w * np.minimum(tau - td, T) - th_d, th)
            thd = np.where(late, w - thd_d, thd)
            thdd = np.where(late, -thdd_d, thdd)
        return th, thd, thdd

    def sample(self, t):
        t = np.asarray(t, float)
        n = len(t)
        th, thd, thdd = self._theta(t)
        c, s = np.cos(th), np.sin(th)
        P = np.tile(self.c, (n, 1))
        V, A = np.zeros((n, 6)), np.zeros((n, 6))
        r, i, j = self.r, self.i, self.j
        P[:, i] += r * c
        P[:, j] += r * s
        V[:, i], V[:, j] = -r * s * thd, r * c * thd
        A[:, i] = -r * s * thdd - r * c * thd ** 2
        A[:, j] = r * c * thdd - r * s * thd ** 2
        if self.pre is not None:
            before = t < self.t0
            if np.any(before):
                Pp, Vp, Ap = self.pre.sample(t[before])
                P[before], V[before], A[before] = Pp, Vp, Ap
        return P, V, A


#: the impedance (eq. 5) of the built-in table task (and of examples/iiwa14_table.yaml): the
#: paper's (section IV-B) except along the table normal z, M_v,z = 10 kg, K_v,z = 100 N/m and
#: D_v,z = 2 sqrt(M K) = 63.2 N s/m (damping ratio 1, as the paper's). Why: with eq. 2's
#: J^T f_ext and eq. 6's M_v^-1 f_ext, the force measured one sample earlier returns on a stiff
#: contact with the gain d (m_z / M_v,z - 1), m_z the arm's own apparent mass along the contact
#: normal and d ~ 0.9 the share of a push that the contact answers at once. On this path m_z is
#: 8.4-11.2 kg (10.9-11.2 kg at x = -0.05 m): with the paper's 5 kg the gain is about -1, and
#: with the table friction the sampled force alternated (contact lost in 9 % of the samples,
#: 1.0 N above 50 Hz); 10 kg gives -0.1 or less. K_v,z = 100 N/m presses 2 N at the 2 cm
#: set-point: with 1 N the probe, sliding at 0.15 m/s, loses the contact for single samples.
#: See docs/performance.md, "Contact fidelity of the default task".
DEFAULT_TASK_IMPEDANCE = {"mass": (5.0, 5.0, 10.0, 2.0, 2.0, 2.0),
                          "damping": (77.5, 77.5, 63.2, 63.2, 63.2, 63.2),
                          "stiffness": (300.0, 300.0, 100.0, 500.0, 500.0, 500.0)}


def default_task_reference(p0, depth: float = 0.02) -> PolynomialPathReference:
    """The CLI's table task (Fig. 1 style): from the start pose p0 go down to ``depth``
    below the table top, trace a 0.15 x 0.2 m rectangle on the table that crosses the
    default obstacle twice, come back.  About 9.5 s long."""
    p0 = pose6(p0, "p0")
    z = -abs(depth)
    pts = [p0[:3], (0, 0, z), (0.1, 0, z), (0.1, 0.2, z), (-0.05, 0.2, z), (-0.05, 0, z), (0, 0, z)]
    W = np.hstack([np.array(pts, float), np.zeros((len(pts), 3))])
    W[0, 3:] = p0[3:]
    return PolynomialPathReference(W, [1.5, 1.0, 2.0, 1.5, 2.0, 1.0], t0=0.3)
