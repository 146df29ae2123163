"""Independent reference implementations used as test oracles.

Nothing here calls the code under test: the discrete model comes from scipy's matrix
exponential, predictions from explicit rollouts, and the QP from Clarabel (interior point).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg


def random_spd(rng, m, lo, hi):
    q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    return q @ np.diag(rng.uniform(lo, hi, size=m)) @ q.T


def zoh(m, dt):
    """Exact ZOH of x' = Ac x + Bc u, x = [v; p; f] (eq. 7, 13), via the augmented exponential."""
    n = 3 * m
    Ac = np.zeros((n, n))
    Ac[m:2 * m, 0:m] = np.eye(m)
    Bc = np.zeros((n, m))
    Bc[0:m] = np.eye(m)
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = Ac
    aug[:n, n:] = Bc
    E = scipy.linalg.expm(aug * dt)
    return E[:n, :n], E[:n, n:]


def ic_gain(M, D, K):
    m = M.shape[0]
    return np.linalg.solve(M, np.hstack([D, K, np.eye(m)]))


def rollout(A, B, x0, u_prev, du):
    """States x_0..x_H and inputs u_0..u_{H-1} for a Δu plan (H, m)."""
    H = du.shape[0]
    xs = [x0]
    us = []
    u = u_prev.copy()
    for k in range(H):
        u = u + du[k]
        us.append(u)
        xs.append(A @ xs[-1] + B @ u)
    return np.array(xs), np.array(us)


def ic_rollout(A, B, Kg, x0, u_prev, x_ref, u_ref):
    """Δu plan that makes every stage obey the IC law u_k = u^r_k + K(x^r_k − x_k) (eq. 14)."""
    H = x_ref.shape[0]
    x = x0.copy()
    u_last = u_prev.copy()
    du = []
    for k in range(H):
        u = u_ref[k] + Kg @ (x_ref[k] - x)
        du.append(u - u_last)
        u_last = u
        x = A @ x + B @ u
    return np.array(du)


def prediction_matrices(A, B, H, m):
    """Affine maps of the plan Δu (flattened) to stacked x_1..x_H and u_0..u_{H-1}, by impulse rollouts."""
    n = A.shape[0]
    zero_du = np.zeros((H, m))

    def traj(x0, u_prev, du_flat):
        xs, us = rollout(A, B, x0, u_prev, du_flat.reshape(H, m))
        return xs[1:].reshape(-1), us.reshape(-1)

    cols_x, cols_u = [], []
    for j in range(m * H):
        e = np.zeros(m * H)
        e[j] = 1.0
        xj, uj = traj(np.zeros(n), np.zeros(m), e)
        cols_x.append(xj)
        cols_u.append(uj)
    return np.array(cols_x).T, np.array(cols_u).T, traj, zero_du


def mpic_qp(A, B, Kg, R, H, x0, u_prev, x_ref, u_ref):
    """Cost of eq. 15 as ½ Δuᵀ P Δu + qᵀ Δu + const, built from rollouts (no condensing formulas)."""
    m = u_prev.size
    n = A.shape[0]
    Sx_du, Su_du, traj, _ = prediction_matrices(A, B, H, m)
    x_free, u_free = traj(x0, u_prev, np.zeros(m * H))
    # stage residuals e_k = u_k + K(x_k − x^r_k) − u^r_k for k = 0..H-1 (x_0 fixed)
    X_all_du = np.vstack([np.zeros((n, m * H)), Sx_du[: n * (H - 1)]])
    X_all_free = np.concatenate([x0, x_free[: n * (H - 1)]])
    Kbar = np.kron(np.eye(H), Kg)
    Gam = Su_du + Kbar @ X_all_du
    c = u_free + Kbar @ (X_all_free - x_ref.reshape(-1)) - u_ref.reshape(-1)
    Rbar = np.kron(np.eye(H), R)
    P = Gam.T @ Rbar @ Gam
    q = Gam.T @ Rbar @ c
    return P, q, c, Sx_du, Su_du, x_free, u_free


def clarabel_qp(P, q, Gin, hin, tol=1e-11):
    """min ½zᵀPz + qᵀz s.t. Gin z ≤ hin with Clarabel (interior point)."""
    import clarabel
    from scipy import sparse

    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = tol
    s.tol_gap_rel = tol
    s.tol_feas = tol
    s.tol_ktratio = 1e-9
    s.max_iter = 500
    # unit-norm rows: position rows have coefficients ~dt², which an interior-point method
    # resolves poorly without this equilibration
    nrm = np.linalg.norm(Gin, axis=1)
    nrm[nrm == 0] = 1.0
    Gin, hin = Gin / nrm[:, None], hin / nrm
    Pu = sparse.triu(sparse.csc_matrix(P), format="csc")
    solver = clarabel.DefaultSolver(Pu, q, sparse.csc_matrix(Gin), hin, [clarabel.NonnegativeConeT(Gin.shape[0])], s)
    sol = solver.solve()
    z = np.array(sol.x)
    # Polish: take the active set the interior-point solution reveals and solve its KKT system
    # exactly; keep the polished point only if it is primal and dual feasible.
    act = Gin @ z - hin > -1e-7
    n, na = z.size, int(act.sum())
    if na:
        Ga = Gin[act]
        kkt = np.block([[P, Ga.T], [Ga, np.zeros((na, na))]])
        sol2 = np.linalg.lstsq(kkt, np.r_[-q, hin[act]], rcond=None)[0]
        zp, lam = sol2[:n], sol2[n:]
        if np.all(Gin @ zp - hin <= 1e-10) and np.all(lam >= -1e-9):
            z = zp
    return z, str(sol.status)


def kkt_residual(qp, z, y):
    """Largest KKT residual of a solution z with multipliers y (P z + q = y_b + G^T y_c) of the QP
    dict of ``CondensedProblem.qp``: stationarity and complementarity relative to max(1, |q|),
    primal feasibility of the bounds and rows absolute, dual signs through the complementarity."""
    n = z.size
    Gz = qp["G"] @ z
    scale = max(1.0, np.abs(qp["q"]).max())
    stat = qp["P"] @ z + qp["q"] - y[:n] - qp["G"].T @ y[n:]
    r = [np.abs(stat).max() / scale,
         max(0.0, (qp["lb"] - z).max(), (z - qp["ub"]).max()),
         max(0.0, (qp["lbA"] - Gz).max(initial=0.0), (Gz - qp["ubA"]).max(initial=0.0))]
    for val, lo, hi, yy in ((z, qp["lb"], qp["ub"], y[:n]), (Gz, qp["lbA"], qp["ubA"], y[n:])):
        pos, neg = yy > 0, yy < 0
        r.append(max(0.0, float(np.max(yy[pos] * (val[pos] - lo[pos]), initial=0.0)) / scale))
        r.append(max(0.0, float(np.max(yy[neg] * (hi[neg] - val[neg]), initial=0.0)) / scale))
    return float(max(r))


class NumpyImpedanceController:
    """Eq. 6 in numpy, u = u_r + M_v^-1 (D_v (v_r - v) + K_v (p_r - p) - f), with the core's call
    ``update(x0, x_ref, u_ref)``, x0 = [p_dot, p, f_ext], x_ref = [p_dot_r, p_r, 0], u_ref = p_ddot_r.
    In a Simulation it is a custom law: the arm step takes its u as the command."""

    def __init__(self, mass, damping, stiffness):
        M, D, K = (np.diag(np.asarray(v, float)) if np.ndim(v) == 1 else np.asarray(v, float)
                   for v in (mass, damping, stiffness))
        self.Minv = np.linalg.inv(M)
        self.K = self.Minv @ np.hstack([D, K, np.eye(len(M))])   # eq. 11

    def update(self, x0, x_ref, u_ref):
        return u_ref + self.K @ (x_ref - x0)                     # eqs. 8-10


# ---------------------------------------------------------------- sensor model (former Python)
class JointSensorOracle:
    """Encoders + filtered finite-difference velocity at the control rate, as the sensor model
    was written in Python before its C++ port (src/sim/sim_sensors.cpp)."""

    def __init__(self, n, dt, cutoff_hz=50.0, resolution=None, q0=None):
        self.n, self.dt, self.resolution = int(n), float(dt), resolution
        self.alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt)
        self.q = np.zeros(n)
        self.q_prev = np.zeros(n)
        self.y = np.zeros(n)
        self.reset(np.zeros(n) if q0 is None else q0)

    def quantize(self, q):
        r = self.resolution
        return q if r is None else np.round(q / r) * r

    def reset(self, q0):
        self.q[:] = self.quantize(np.asarray(q0, float))
        self.q_prev[:] = self.q
        self.y[:] = 0.0

    def measure(self, q_true):
        self.q[:] = self.quantize(q_true)
        self.y += self.alpha * ((self.q - self.q_prev) / self.dt - self.y)
        self.q_prev[:] = self.q
        return self.q, self.y


class SensorOracle:
    """RobotSensors.measure on delivered packets, the former Python implementation: stale and
    invalid packets, the gap restart, the F/T plausibility check and hold, the optional force
    low-pass. to_ee(q, w) -> (f_ext, f_ff); rest(q) -> the reading at rest (sensor frame)."""

    def __init__(self, n, dt, to_ee, rest, cutoff_hz=50.0, resolution=None, force_alpha=None,
                 max_jump=(200.0, 20.0), jump_hold=2):
        self.joints = JointSensorOracle(n, dt, cutoff_hz, resolution)
        self.dt, self.to_ee, self.rest = float(dt), to_ee, rest
        self.max_jump = np.repeat(np.asarray(max_jump, float), 3)
        self.jump_hold = int(jump_hold)
        self.force_alpha = force_alpha

    def reset(self, q, t):
        self.joints.reset(q)
        self.last_fresh = None
        self.w_ok, self.w_ok_stamp, self.w_rej, self.n_rej, self.last = None, t, None, 0, None
        if self.force_alpha:
            self.ff_y = np.zeros(6)
            self.f_y = np.zeros(6)
            f_w, _ = self.to_ee(self.joints.q, np.zeros(6))
            self.ff_y = -f_w

    def _check(self, w):
        flags = 0
        if not np.isfinite(w.sum()):
            flags |= 1
        elif self.w_ok is not None and (np.abs(w - self.w_ok) > self.max_jump).any():
            confirmed = self.w_rej is not None and (np.abs(w - self.w_rej) <= self.max_jump).all()
            if confirmed or self.n_rej >= self.jump_hold:
                self.n_rej, self.w_rej = 0, None
                return w, flags
            self.n_rej += 1
            self.w_rej = w.copy()
            flags |= 2
        else:
            self.n_rej, self.w_rej = 0, None
            return w, flags
        if self.w_ok is None:
            return self.rest(self.joints.q), flags
        return self.w_ok, flags

    def measure(self, seq, stamp, q, w, now):
        """dict(q, dq, f, f_ff, wrench_raw, stamp, seq, stale, age, ft_age, flags)."""
        q = np.array(q, float)
        last = self.last_fresh
        flags = 0
        if last is not None and (seq <= last[1] or not stamp > last[0]):
            flags |= 4
        if not np.isfinite(q.sum()):
            flags |= 8
        if flags & 8 and self.last is None:
            q = self.joints.q.copy()
        elif flags and self.last is not None:
            m = dict(self.last)
            m.update(stale=True, age=now - m["stamp"], ft_age=now - self.w_ok_stamp, flags=flags)
            return m
        gap = 0.0 if last is None else stamp - last[0]
        self.last_fresh = (stamp, seq)
        j = self.joints
        if gap > 1.5 * self.dt:
            j.q[:] = j.quantize(q)
            j.y[:] = (j.q - j.q_prev) / gap
            j.q_prev[:] = j.q
            flags |= 16
        else:
            j.measure(q)
        raw, wflags = self._check(np.array(w, float))
        flags |= wflags
        if not wflags:
            self.w_ok = raw.copy()
            self.w_ok_stamp = stamp
        f, f_ff = self.to_ee(j.q, raw)
        if self.force_alpha:
            self.f_y = self.f_y + self.force_alpha * (f - self.f_y)
            self.ff_y = self.ff_y + self.force_alpha * (f_ff - self.ff_y)
            f, f_ff = self.f_y.copy(), self.ff_y.copy()
        m = dict(q=j.q.copy(), dq=j.y.copy(), f=np.array(f), f_ff=np.array(f_ff), wrench_raw=raw.copy(),
                 stamp=stamp, seq=seq, stale=False, age=0.0, ft_age=stamp - self.w_ok_stamp, flags=flags)
        self.last = m
        return m
