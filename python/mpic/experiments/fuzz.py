"""Fuzzing campaigns of the real-time entry points ``mpic.MPIC.update`` and
``mpic.ArmController.step`` (the binding; the arm campaign is :mod:`mpic.experiments.fuzz_arm`).

``mpic fuzz [-n 1000000] [--seed 0] [--configs a,b] [--arm-inputs N] [--quiet]`` feeds a
seeded sequence of inputs, random and adversarial, to several controller
configurations, and checks the real-time contract of the README:

* no exception from update() for inputs of valid shape (``exceptions`` must be 0);
* every command u, plan du, slack and solve time finite (``nonfinite`` must be 0);
* every status one of mpic.Status (``bad_status`` must be 0);
* the hard delta-u box holds whenever u_prev is a valid input (``du_box_violations``);
* inputs of INVALID shape (a small share, ``--invalid-share``) raise ValueError or
  TypeError and nothing else (``invalid_shape_errors`` must be 0);
* the time-budget configurations (``*_budget100``, ``*_budget50``: the speed polytope and the
  force limit, diagonal and coupled impedance) run beside an unbudgeted twin fed the same
  inputs; on every step the budget cut, no first-stage limit the twin's command keeps is
  broken and the largest first-stage violation is no larger than the twin's
  (``cut_limit_breaks`` must be 0; the rows are evaluated here on eq. 13: v_1 = v_0 + T_s u_0,
  p_1 = p_0 + T_s v_0 + T_s^2 u_0 / 2). Updates past the budget plus 20 us are counted
  (``over_budget``: timing, reported beside the verdict, not in it, since a shared machine's
  interruptions are not the controller's).

Input kinds (per update, seeded): realistic random values; special values (NaN, +-Inf,
+-1e300, +-5e-324, 1e6 * (1 + 1e-9), 0) in random entries; huge forces (up to 1e6 N);
reference jumps (+-10 m); u_prev far away (1e3 m/s^2); random but valid array forms
((3m,) or (H, 3m) references, lists, float32, Fortran order, strided views); and, for
the configurations that pass a time stamp, repeated / backwards / NaN / far-jumping
time stamps.  Then the arm campaign sends ``--arm-inputs`` steps (default: the same number
as ``--inputs``; 0 skips it) to ``ArmController.step``.  Exit code 0 when every count that
must be 0 is 0 in both campaigns, else 1.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from mpic import paper

__all__ = ["CONFIGS", "CampaignCounts", "FuzzResult", "run_campaign"]

M = 6
DT = 0.002
SPECIALS = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 5e-324, -5e-324,
                     1e6 * (1 + 1e-9), -1e6 * (1 + 1e-9), 0.0])
KINDS = ("random", "special", "huge_force", "ref_jump", "u_prev_far", "forms", "time")
KIND_P = np.array([0.35, 0.25, 0.1, 0.1, 0.05, 0.1, 0.05])

PAPER_M, PAPER_D, PAPER_K = (list(v) for v in (paper.MASS, paper.DAMPING, paper.STIFFNESS))


def _spd(rng, diag):
    """A coupled SPD matrix with the given diagonal scale (random rotation)."""
    Q, _ = np.linalg.qr(rng.normal(size=(M, M)))
    return Q @ np.diag(diag) @ Q.T


def paper_limits(mpic, soft=True):
    lim = mpic.Limits(M)
    lim.delta_u_min, lim.delta_u_max = -0.1, 0.1
    lim.position_min[0] = -0.006
    lim.velocity_max[:2] = 0.02
    lim.acceleration_min[1] = -0.4
    lim.soft_position = lim.soft_velocity = soft
    return lim


def _cfg_paper_soft(mpic, rng):
    lim = paper_limits(mpic, True)
    return mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=5,
                     limits=lim), False, lim


def _cfg_paper_hard(mpic, rng):
    lim = paper_limits(mpic, False)
    return mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=5,
                     limits=lim), True, lim


def _cfg_coupled_h1(mpic, rng):
    imp = mpic.Impedance(_spd(rng, PAPER_M), _spd(rng, PAPER_D), _spd(rng, PAPER_K))
    lim = mpic.Limits(M)
    lim.acceleration_min[:], lim.acceleration_max[:] = -2.0, 2.0
    lim.velocity_min[:3], lim.velocity_max[:3] = -0.2, 0.2
    return mpic.MPIC(imp, dt=DT, horizon=1, limits=lim), False, lim


def _cfg_coupled_h20_safety(mpic, rng):
    from mpic.safety import core_supports_polytope, reduced_speed_limits
    imp = mpic.Impedance(_spd(rng, PAPER_M), _spd(rng, PAPER_D), _spd(rng, PAPER_K))
    lim = mpic.Limits(M)
    lim.delta_u_min, lim.delta_u_max = -0.5, 0.5
    lim.position_min[:3], lim.position_max[:3] = -0.3, 0.3
    if core_supports_polytope(lim):
        reduced_speed_limits(force_max=140.0).apply(lim)
    return mpic.MPIC(imp, dt=DT, horizon=20, limits=lim), True, lim


def _cfg_coupled_h20_safety_budget(mpic, rng):
    """The same with the time budget max_solve_time = 200 us (the real-time issue's target:
    p99.99 <= 250 us)."""
    ctrl, stamp, lim = _cfg_coupled_h20_safety(mpic, rng)
    imp = ctrl.impedance
    return mpic.MPIC(imp, dt=DT, horizon=20, limits=lim, max_solve_time=200e-6), stamp, lim


def _cfg_diagonal_h20_safety_budget(mpic, rng):
    """The paper's (diagonal) impedance under the same safety limits and budget: the QP split
    into axis groups ({x, y, z} with the polytope, rx, ry, rz alone)."""
    _, stamp, lim = _cfg_coupled_h20_safety(mpic, rng)
    return mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=20, limits=lim,
                     max_solve_time=200e-6), stamp, lim


def _budget_cfg(coupled, budget_us):
    """The safety limits (speed polytope, force limit, position box, Δu box) with a time budget;
    run beside an unbudgeted twin (BUDGET_CONFIGS)."""
    def build(mpic, rng):
        ctrl, stamp, lim = _cfg_coupled_h20_safety(mpic, rng)
        imp = ctrl.impedance if coupled else mpic.Impedance(PAPER_M, PAPER_D, PAPER_K)
        return mpic.MPIC(imp, dt=DT, horizon=20, limits=lim, max_solve_time=budget_us * 1e-6), stamp, lim
    build.__doc__ = (f"{'Coupled' if coupled else 'Diagonal'} impedance, safety limits, "
                     f"max_solve_time = {budget_us} us, checked against an unbudgeted twin.")
    return build


def _cfg_feedthrough_h5(mpic, rng):
    """The paper's soft limits with force_feedthrough (the Δu box moved by -M_v^-1 Δf)."""
    lim = paper_limits(mpic, True)
    return mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=5, limits=lim,
                     force_feedthrough=True), True, lim


def _cfg_unconstrained_h5(mpic, rng):
    return mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=5), True, None


def _cfg_cap1_h5(mpic, rng):
    lim = paper_limits(mpic, True)
    c = mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=5, limits=lim)
    c.set_max_iterations(1)
    return c, True, lim


def _cfg_hard_h20_cap1(mpic, rng):
    lim = paper_limits(mpic, False)
    lim.velocity_min[:3] = -0.02
    c = mpic.MPIC(mpic.Impedance(PAPER_M, PAPER_D, PAPER_K), dt=DT, horizon=20, limits=lim)
    c.set_max_iterations(1)
    return c, False, lim


#: name -> builder(mpic, rng) -> (controller, pass_time_stamp, limits or None)
CONFIGS: dict[str, Callable] = {
    "paper_soft_H5": _cfg_paper_soft,
    "paper_hard_H5": _cfg_paper_hard,
    "coupled_spd_H1": _cfg_coupled_h1,
    "coupled_spd_H20_speed_force": _cfg_coupled_h20_safety,
    "coupled_spd_H20_speed_force_budget200": _cfg_coupled_h20_safety_budget,
    "diagonal_H20_speed_force_budget200": _cfg_diagonal_h20_safety_budget,
    "unconstrained_H5": _cfg_unconstrained_h5,
    "paper_soft_H5_feedthrough": _cfg_feedthrough_h5,
    "paper_soft_H5_cap1": _cfg_cap1_h5,
    "paper_hard_H20_cap1": _cfg_hard_h20_cap1,
    "diagonal_H20_speed_force_budget100": _budget_cfg(False, 100),
    "diagonal_H20_speed_force_budget50": _budget_cfg(False, 50),
    "coupled_spd_H20_speed_force_budget100": _budget_cfg(True, 100),
    "coupled_spd_H20_speed_force_budget50": _budget_cfg(True, 50),
}
#: the configurations checked against an unbudgeted twin, with their budget [us]
BUDGET_CONFIGS = {"diagonal_H20_speed_force_budget100": 100.0, "diagonal_H20_speed_force_budget50": 50.0,
                  "coupled_spd_H20_speed_force_budget100": 100.0, "coupled_spd_H20_speed_force_budget50": 50.0}
#: the bound of an update past the budget (what a cut step's safety QP and checks cost) [us]
BUDGET_MARGIN_US = 20.0


def first_stage_violation(lim, x0, u_prev, u):
    """The largest violation of the first-stage rows by the command u [Δu units, m/s^2] (eq. 13:
    v_1 = v_0 + T_s u, p_1 = p_0 + T_s v_0 + T_s^2 u / 2; each row's violation over its
    sensitivity to Δu_0), soft and hard: (soft, hard)."""
    v0, p0 = x0[:M], x0[M:2 * M]
    v1, p1 = v0 + DT * u, p0 + DT * v0 + 0.5 * DT * DT * u
    soft_v, soft_p = bool(lim.soft_velocity), bool(lim.soft_position)
    viol = {True: [0.0], False: [0.0]}
    vlo, vhi = np.asarray(lim.velocity_min), np.asarray(lim.velocity_max)
    plo, phi = np.asarray(lim.position_min), np.asarray(lim.position_max)
    with np.errstate(invalid="ignore"):
        viol[soft_v] += list(np.nan_to_num(np.maximum(vlo - v1, v1 - vhi) / DT, nan=0.0, neginf=0.0))
        viol[soft_p] += list(np.nan_to_num(np.maximum(plo - p1, p1 - phi) / (0.5 * DT * DT), nan=0.0, neginf=0.0))
    d = np.asarray(lim.velocity_directions)
    if d.size:
        b = np.asarray(lim.velocity_direction_max)
        nrm = np.linalg.norm(d, axis=1)
        viol[soft_v] += list((d @ v1 - b) / (DT * nrm))
    amin, amax = np.asarray(lim.acceleration_min), np.asarray(lim.acceleration_max)
    viol[False] += list(np.nan_to_num(np.maximum(amin - u, u - amax), nan=0.0, neginf=0.0) / 1.0)
    return max(0.0, max(viol[True])), max(0.0, max(viol[False]))


@dataclass
class CampaignCounts:
    """What every fuzz campaign counts (the core's here, the arm controller's in fuzz_arm)."""
    inputs: int = 0                                 # calls made
    exceptions: int = 0                             # raised for an input of valid shape
    nonfinite: int = 0                              # outputs with a NaN or an inf
    bad_status: int = 0                             # statuses outside the enum
    wall: float = 0.0                               # [s] of the whole campaign
    kinds: dict = field(default_factory=dict)       # input kind -> calls
    statuses: dict = field(default_factory=dict)    # status name -> calls
    per_config: dict = field(default_factory=dict)  # configuration -> its counts and timings
    examples: list = field(default_factory=list)    # first few failures (for the report)

    TITLE, CALLS, RATE = "mpic fuzz", "inputs", "updates/s"

    @property
    def ok(self) -> bool:
        raise NotImplementedError

    def _counts(self) -> list:
        """The failure counters' lines of the summary."""
        raise NotImplementedError

    def _config_line(self, name: str, c: dict) -> str:
        raise NotImplementedError

    def _seen(self) -> list:
        return []

    def summary(self) -> str:
        thr = self.inputs / self.wall if self.wall > 0 else float("nan")
        L = [f"{self.TITLE}: {self.inputs:,} {self.CALLS} over {len(self.per_config)} configurations "
             f"in {self.wall:.1f} s ({thr:,.0f} {self.RATE})"]
        L += self._counts()
        L += ["  input kinds: " + ", ".join(f"{k} {v:,}" for k, v in self.kinds.items()),
              "  statuses:    " + ", ".join(f"{k} {v:,}" for k, v in sorted(self.statuses.items()))]
        L += self._seen()
        L += [self._config_line(name, c) for name, c in self.per_config.items()]
        L += [f"  example failure: {e}" for e in self.examples]
        L.append("  result: " + ("PASS" if self.ok else "FAIL"))
        return "\n".join(L)


@dataclass
class FuzzResult(CampaignCounts):
    du_box_violations: int = 0          # |u - u_prev| beyond the hard delta-u box
    invalid_shape_inputs: int = 0       # inputs of a wrong shape sent
    invalid_shape_errors: int = 0       # of those, not rejected with ValueError / TypeError
    cut_steps: int = 0                  # budget configurations: steps the budget cut, twin solved
    cut_limit_breaks: int = 0           # ... of those, breaking a first-stage limit the twin keeps
    over_budget: int = 0                # updates past the budget + BUDGET_MARGIN_US (timing)

    @property
    def ok(self) -> bool:
        return not (self.exceptions or self.nonfinite or self.bad_status
                    or self.du_box_violations or self.invalid_shape_errors or self.cut_limit_breaks)

    def _counts(self) -> list:
        return [f"  exceptions (valid shapes): {self.exceptions}",
                f"  non-finite outputs:        {self.nonfinite}",
                f"  invalid status:            {self.bad_status}",
                f"  delta-u box violations:    {self.du_box_violations}",
                f"  invalid shapes: {self.invalid_shape_inputs} sent, "
                f"{self.invalid_shape_errors} not rejected with ValueError/TypeError",
                f"  budget cuts: {self.cut_steps} checked against the unbudgeted twin, "
                f"{self.cut_limit_breaks} broke a first-stage limit the twin keeps",
                f"  updates past budget + {BUDGET_MARGIN_US:g} us: {self.over_budget} (timing, not in the verdict)"]

    def _config_line(self, name: str, c: dict) -> str:
        return (f"  {name:30s} {c['inputs']:>9,} inputs  {c['rate']:>9,.0f} updates/s  "
                f"solve median {c['solve_median_us']:.1f} us, p99 {c['solve_p99_us']:.0f} us, "
                f"p99.99 {c['solve_p9999_us']:.0f} us, max {c['solve_max_us']:.0f} us")


class _Stream:
    """State of one configuration's input sequence."""

    def __init__(self, name, ctrl, pass_time, rng, du_lo, du_hi):
        self.name, self.ctrl, self.pass_time, self.rng = name, ctrl, pass_time, rng
        self.H = int(ctrl.horizon)
        self.t = 0.0
        self.du_lo, self.du_hi = du_lo, du_hi
        self.u_prev = np.zeros(M)
        self.n = 0
        self.solve = []
        self.wall = 0.0
        self.twin = self.lim = None   # budget configurations: the unbudgeted twin, the limits
        self.budget_us = None


def _random_input(rng, H):
    x0 = np.r_[rng.normal(0, 0.3, M), rng.normal(0, 0.05, M), rng.normal(0, 20.0, M)]
    xr = np.zeros((H, 3 * M))
    xr[:, :M] = rng.normal(0, 0.3, M)
    xr[:, M:2 * M] = rng.normal(0, 0.05, M) + np.outer(np.arange(H) * DT, xr[0, :M])
    ur = np.tile(rng.normal(0, 1.0, M), (H, 1))
    return x0, xr, ur


def _forms(rng, xr, ur):
    """The same reference in a random valid array form."""
    k = rng.integers(6)
    if k == 0:
        return xr[0].copy(), ur[0].copy()                        # (3m,), (m,)
    if k == 1:
        return xr.tolist(), ur.tolist()                          # lists
    if k == 2:
        return xr.astype(np.float32), ur.astype(np.float32)      # float32
    if k == 3:
        return np.asfortranarray(xr), np.asfortranarray(ur)      # Fortran order
    if k == 4:
        big = np.zeros((xr.shape[0], 2 * xr.shape[1]))
        big[:, ::2] = xr
        return big[:, ::2], ur[:, ::-1][:, ::-1]                 # strided views
    return xr, ur[0].tolist()                                    # mixed


def _invalid(rng, H, x0, u_prev, xr, ur):
    k = rng.integers(5)
    if k == 0:
        return x0[:-1], u_prev, xr, ur
    if k == 1:
        return x0, np.r_[u_prev, 0.0], xr, ur
    if k == 2:
        return x0, u_prev, np.zeros((H + 1, 3 * M)), ur
    if k == 3:
        return x0, u_prev, xr, np.zeros((H, M, 1))
    return x0, u_prev, "not an array", ur


def run_campaign(n: int = 1_000_000, seed: int = 0, configs: Sequence[str] | None = None,
                 invalid_share: float = 0.001, progress: Callable | None = None) -> FuzzResult:
    """Run the campaign; see the module docstring.  progress(done, total) is called
    every chunk."""
    import mpic
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n={n!r}: must be an integer >= 1 (number of inputs)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r}: must be an integer >= 0")
    try:
        share = float(invalid_share)
    except (TypeError, ValueError):
        raise ValueError(f"invalid_share={invalid_share!r}: expected a number") from None
    if not 0.0 <= share <= 0.5:
        raise ValueError(f"invalid_share={invalid_share!r}: must be in [0, 0.5]")
    names = list(CONFIGS) if configs is None else list(configs)
    if not names:
        raise ValueError("configs: empty (known: " + ", ".join(CONFIGS) + ")")
    for i, c in enumerate(names):
        if c not in CONFIGS:
            raise ValueError(f"configs[{i}]={c!r}: unknown configuration (known: "
                             f"{', '.join(CONFIGS)})")
    root = np.random.default_rng(seed)
    valid_status = {int(s.value) for s in mpic.Status.__members__.values()}
    status_name = {int(s.value): n for n, s in mpic.Status.__members__.items()}
    streams = []
    for name in names:
        rng = np.random.default_rng(root.integers(2 ** 63))
        ctrl, pass_time, lim = CONFIGS[name](mpic, rng)
        lo = hi = None
        if lim is not None:       # the hard delta-u box, for the invariant check
            lo, hi = np.array(lim.delta_u_min, float), np.array(lim.delta_u_max, float)
            if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
                lo = hi = None
        streams.append(_Stream(name, ctrl, pass_time, rng, lo, hi))
        if name in BUDGET_CONFIGS:
            st = streams[-1]
            st.twin = mpic.MPIC(ctrl.impedance, dt=DT, horizon=int(ctrl.horizon), limits=lim)
            st.lim, st.budget_us = lim, BUDGET_CONFIGS[name]
    res = FuzzResult()
    res.kinds = {k: 0 for k in KINDS + ("invalid_shape",)}
    res.wall = round_robin(streams, n, lambda s, m: _run_chunk(s, m, res, share, valid_status, status_name),
                           progress)
    for s in streams:
        if s.n == 0:
            continue
        st = np.array(s.solve) * 1e6 if s.solve else np.zeros(1)
        res.per_config[s.name] = dict(inputs=s.n, rate=s.n / max(s.wall, 1e-12),
                                      solve_median_us=float(np.median(st)),
                                      solve_p99_us=float(np.percentile(st, 99)),
                                      solve_p9999_us=float(np.percentile(st, 99.99)),
                                      solve_max_us=float(st.max()),
                                      status_counts=dict(s.ctrl.status_counts()))
    return res


def round_robin(streams, n: int, run_chunk: Callable, progress: Callable | None = None,
                chunk: int = 2000) -> float:
    """Feed ``n`` inputs to the streams in turns of ``chunk``: ``run_chunk(stream, m)``; calls
    ``progress(done, n)`` after each turn.  Returns the wall time [s].  The turn is shortened
    so that every stream gets its share of ``n`` (each one input at least, when n allows)."""
    w0 = time.perf_counter()
    done = 0
    if streams:       # floor: every stream gets a turn before any gets a second one
        chunk = max(1, min(chunk, n // len(streams)))
    while done < n:
        for s in streams:
            if done >= n:
                break
            m = min(chunk, n - done)
            run_chunk(s, m)
            done += m
            if progress is not None:
                progress(done, n)
    return time.perf_counter() - w0


def _run_chunk(s: _Stream, m: int, res: FuzzResult, share: float, valid_status, status_name):
    import mpic
    rng, ctrl, H = s.rng, s.ctrl, s.H
    FEEDTHROUGH, WITHHELD = int(mpic.Flag.FORCE_FEEDTHROUGH), int(mpic.Flag.FEEDTHROUGH_WITHHELD)
    kinds = rng.choice(len(KINDS), size=m, p=KIND_P)
    invalid = rng.random(m) < share
    isfinite = np.isfinite
    for i in range(m):
        x0, xr, ur = _random_input(rng, H)
        u_prev = s.u_prev
        kind = KINDS[kinds[i]]
        t = s.t + DT
        if kind == "special":
            for arr in (x0, xr, ur):
                k = rng.integers(1, 4)
                flat = arr.reshape(-1)
                flat[rng.integers(flat.size, size=k)] = SPECIALS[rng.integers(len(SPECIALS), size=k)]
            if rng.random() < 0.3:
                u_prev = u_prev.copy()
                u_prev[rng.integers(M)] = SPECIALS[rng.integers(len(SPECIALS))]
        elif kind == "huge_force":
            x0[2 * M:] = rng.choice([-1.0, 1.0], M) * 10.0 ** rng.uniform(3, 6, M)
        elif kind == "ref_jump":
            xr[:, M:2 * M] += rng.choice([-10.0, 10.0], M)
        elif kind == "u_prev_far":
            u_prev = rng.choice([-1e3, 1e3], M)
        elif kind == "forms":
            xr, ur = _forms(rng, xr, ur)
        elif kind == "time":
            t = [s.t, s.t - DT, np.nan, s.t + 1.0, np.inf, -np.inf][rng.integers(6)]
        if invalid[i]:
            res.invalid_shape_inputs += 1
            res.kinds["invalid_shape"] += 1
            args = _invalid(rng, H, x0, u_prev, xr, ur)
            try:
                ctrl.update(*args)
            except (ValueError, TypeError):
                pass
            except Exception as e:  # noqa: BLE001 - counted and reported
                res.invalid_shape_errors += 1
                if len(res.examples) < 5:
                    res.examples.append(f"{s.name}: invalid shape raised {type(e).__name__}: {e}")
            else:
                res.invalid_shape_errors += 1
                if len(res.examples) < 5:
                    res.examples.append(f"{s.name}: invalid shape accepted")
            continue
        res.kinds[kind] += 1
        w = time.perf_counter()
        try:
            out = ctrl.update(x0, u_prev, xr, ur, t) if s.pass_time else ctrl.update(x0, u_prev, xr, ur)
        except Exception as e:  # noqa: BLE001 - counted and reported
            s.wall += time.perf_counter() - w
            res.exceptions += 1
            if len(res.examples) < 5:
                res.examples.append(f"{s.name}/{kind}: {type(e).__name__}: {e}")
            continue
        s.wall += time.perf_counter() - w
        s.n += 1
        res.inputs += 1
        u = np.asarray(out.u)
        ok = (isfinite(u).all() and isfinite(np.asarray(out.du)).all()
              and isfinite(out.slack) and isfinite(out.solve_time))
        if not ok:
            res.nonfinite += 1
            if len(res.examples) < 5:
                res.examples.append(f"{s.name}/{kind}: non-finite output u={u}")
        st = int(getattr(out.status, "value", out.status))
        if st not in valid_status:
            res.bad_status += 1
        name = status_name.get(st, str(st))
        res.statuses[name] = res.statuses.get(name, 0) + 1
        s.solve.append(out.solve_time)
        if s.twin is not None:
            _check_cut(s, res, out, kind, x0, u_prev, xr, ur, t, mpic)
        # hard delta-u box, when u_prev was a valid input (around u_prev - M_v^-1 Δf, which the
        # campaign does not know, when the force feedthrough moved it)
        up = np.asarray(u_prev, float)
        moved = (int(out.flags) & FEEDTHROUGH) and not (int(out.flags) & WITHHELD)
        if s.du_lo is not None and not moved and isfinite(up).all() and np.abs(up).max() <= 1e6:
            du = u - up
            tol = 1e-9 * (1.0 + np.abs(up))
            if np.any(du < s.du_lo - tol) or np.any(du > s.du_hi + tol):
                res.du_box_violations += 1
                if len(res.examples) < 5:
                    res.examples.append(f"{s.name}/{kind}: delta-u box violated, du={du}")
        if ok and kind != "u_prev_far":
            s.u_prev = u.copy()               # the command is applied: next u_{-1}
        if kind != "time":
            s.t = t                           # normal time base
        elif t == s.t + 1.0:
            s.t = t                           # a jump forward moves the time base


def _check_cut(s: _Stream, res: FuzzResult, out, kind, x0, u_prev, xr, ur, t, mpic):
    """A budget configuration's step against its unbudgeted twin, fed the same input."""
    if out.solve_time * 1e6 > s.budget_us + BUDGET_MARGIN_US:
        res.over_budget += 1
    twin = s.twin.update(x0, u_prev, xr, ur, t) if s.pass_time else s.twin.update(x0, u_prev, xr, ur)
    if out.status != mpic.Status.TIME_LIMIT or twin.status not in (
            mpic.Status.OPTIMAL, mpic.Status.SOFT_CONSTRAINTS_RELAXED):
        return
    up = np.asarray(u_prev, float)
    x = np.asarray(x0, float)
    if not (np.isfinite(up).all() and np.isfinite(x).all()):
        return
    if np.abs(up).max() > 1e6 or np.abs(x).max() > 1e6:
        return
    res.cut_steps += 1
    soft, hard = first_stage_violation(s.lim, x, up, np.asarray(out.u))
    soft_t, hard_t = first_stage_violation(s.lim, x, up, np.asarray(twin.u))
    tol = 1e-6 * (1.0 + soft_t)
    broke = hard > hard_t + tol or soft > soft_t + tol
    if broke:
        res.cut_limit_breaks += 1
        if len(res.examples) < 5:
            res.examples.append(f"{s.name}/{kind}: cut first-stage violation soft {soft:.3g} hard {hard:.3g}, "
                                f"twin {soft_t:.3g} / {hard_t:.3g} (flags {int(out.flags)})")
