"""Fuzzing campaign of the arm controller's real-time entry point ``mpic.ArmController.step``
(the binding), run by ``mpic fuzz`` next to the core campaign.

Each configuration (an iiwa 14 under IC, under MPIC with the paper's constraints and the
Franka-style output stage, and an external-dynamics model fed by a second controller) gets a
seeded sequence of joint states near a working posture, wrenches, references over its
horizon and time stamps, mixed with adversarial inputs: NaN, +-Inf, +-1e300 and denormals in
q, dq, the wrench, the feed-forward wrench, the reference, tau_last, u and the dynamics
terms; huge wrenches; reference jumps; repeated, backward, NaN and far-jumping time stamps;
brake requests; inputs of the wrong shape or type (lists, strings, None, (H+1, 6)
references, short vectors, dicts with missing terms); and the edges of the model ("edge"):
joint states at, near and up to 0.3 rad beyond the ends of their ranges, moving at up to twice
the velocity limit, and singular poses (elbow stretched, joint axes aligned), where the
joint-limit rows and the singular zone act.  The contract checked on every call:

* ``step`` never raises (``exceptions`` must be 0), whatever the input;
* tau, u, p, v finite (``nonfinite`` must be 0);
* |tau| within the torque limits (``torque_limit_violations`` must be 0);
* the status one of mpic.Status (``bad_status`` must be 0).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from mpic.experiments.fuzz import CampaignCounts, round_robin

__all__ = ["ARM_CONFIGS", "ArmFuzzResult", "run_arm_campaign"]

DT = 0.002
SPECIALS = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 5e-324, -5e-324, 1e6 * (1 + 1e-9), 0.0])
KINDS = ("random", "special", "huge_wrench", "ref_jump", "time", "brake", "shape", "options", "edge")
KIND_P = np.array([0.27, 0.2, 0.07, 0.08, 0.08, 0.04, 0.08, 0.1, 0.08])
Q_HOME = np.array([0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0])
TAU_MAX = np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0])   # iiwa 14 data sheet [N m]


def _iiwa(mpic):
    from mpic.assets import IIWA14_XML
    arm = mpic.ArmModel(str(IIWA14_XML), "tip")
    arm.torque_limits = TAU_MAX
    return arm


def _imp(mpic):
    from mpic.controllers import PAPER_IMPEDANCE as P
    return mpic.Impedance(P["mass"], P["damping"], P["stiffness"])


def _cfg_ic(mpic):
    ctl = mpic.ArmController(_iiwa(mpic), _imp(mpic), DT, compensate_damping=True, velocity_lead=0.004,
                             task_velocity_filter=True)
    ctl.posture = (Q_HOME, 10.0, 4.0)
    # the IC's task speed filter (TV1)-(TV2) on the translation axes, through the same inputs
    inf = float("inf")
    ctl.task_velocity_limits = ([-0.25] * 3 + [-inf] * 3, [0.25] * 3 + [inf] * 3)
    return ctl, None


def _cfg_mpic_franka_stage(mpic):
    from mpic.experiments.fuzz import paper_limits
    imp = _imp(mpic)
    mp = mpic.MPIC(imp, dt=DT, horizon=5, limits=paper_limits(mpic))
    arm = _iiwa(mpic)
    arm.coulomb_friction = 0.3
    ctl = mpic.ArmController(arm, imp, DT, controller=mp, torque_cutoff=100.0, max_torque_rate=1000.0,
                             velocity_cutoff=50.0, compensate_coulomb=True, robot_adds_gravity=True)
    ctl.posture = (None, 10.0, 2.0)
    return ctl, None


def _cfg_external(mpic):
    ext = mpic.ArmModel.external(7)
    ext.torque_limits = TAU_MAX
    imp = _imp(mpic)
    ctl = mpic.ArmController(ext, imp, DT)
    return ctl, mpic.ArmController(_iiwa(mpic), imp, DT)     # the dynamics source


#: name -> builder(mpic) -> (controller, dynamics source or None)
ARM_CONFIGS: dict[str, Callable] = {
    "arm_ic_iiwa14": _cfg_ic,
    "arm_mpic_paper_franka_stage": _cfg_mpic_franka_stage,
    "arm_external_dynamics": _cfg_external,
}


@dataclass
class ArmFuzzResult(CampaignCounts):
    torque_limit_violations: int = 0            # |tau| beyond the torque limits
    flags: dict = field(default_factory=dict)   # ArmFlag name -> steps that set it

    @property
    def ok(self) -> bool:
        return not (self.exceptions or self.nonfinite or self.torque_limit_violations or self.bad_status)

    TITLE, CALLS, RATE = "mpic fuzz (arm controller)", "steps", "steps/s"

    def _counts(self) -> list:
        return [f"  exceptions:                {self.exceptions}",
                f"  non-finite outputs:        {self.nonfinite}",
                f"  |tau| beyond the limits:   {self.torque_limit_violations}",
                f"  invalid status:            {self.bad_status}"]

    def _seen(self) -> list:
        return ["  flags seen:  " + ", ".join(f"{k} {v:,}" for k, v in sorted(self.flags.items()))]

    def _config_line(self, name: str, c: dict) -> str:
        return (f"  {name:30s} {c['inputs']:>9,} steps  step median {c['step_median_us']:.1f} us, "
                f"p99 {c['step_p99_us']:.0f} us, max {c['step_max_us']:.0f} us (C++ step_time)")


def _special(rng, a):
    a = np.array(a, float)
    flat = a.reshape(-1)
    k = rng.integers(1, 3)
    flat[rng.integers(flat.size, size=k)] = SPECIALS[rng.integers(len(SPECIALS), size=k)]
    return a


def _bad_shape(rng, args, H):
    """One argument of the wrong shape or type (the step must still answer)."""
    key = ["q", "dq", "wrench", "p_ref", "v_ref", "a_ref", "wrench_ff", "tau_last", "u", "dynamics"][rng.integers(10)]
    bad = [None, "not an array", np.zeros(5), np.zeros((H + 1, 6)), [1.0, 2.0], np.zeros((2, 3, 1)),
           {"M": np.eye(7)}, np.zeros(8, np.float32)][rng.integers(8)]
    if key in ("q", "dq", "wrench", "p_ref", "v_ref", "a_ref") and bad is None:
        bad = "None"
    args[key] = bad
    return key


def run_arm_campaign(n: int = 1_000_000, seed: int = 0, configs: Sequence[str] | None = None,
                     progress: Callable | None = None) -> ArmFuzzResult:
    """Run the arm campaign (see the module docstring); n steps in all, round robin."""
    import mpic
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n={n!r}: must be an integer >= 1 (number of steps)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r}: must be an integer >= 0")
    names = list(ARM_CONFIGS) if configs is None else list(configs)
    for i, c in enumerate(names):
        if c not in ARM_CONFIGS:
            raise ValueError(f"configs[{i}]={c!r}: unknown arm configuration (known: {', '.join(ARM_CONFIGS)})")
    root = np.random.default_rng(seed + 7919)
    valid = {int(s.value) for s in mpic.Status.__members__.values()}
    sname = {int(s.value): k for k, s in mpic.Status.__members__.items()}
    fname = {int(f.value): k for k, f in mpic.ArmFlag.__members__.items() if int(f.value)}
    res = ArmFuzzResult(kinds={k: 0 for k in KINDS})
    streams = []
    for name in names:
        ctl, source = ARM_CONFIGS[name](mpic)
        streams.append(dict(name=name, ctl=ctl, src=source, rng=np.random.default_rng(root.integers(2 ** 63)),
                            t=0.0, n=0, steps=[], wall=0.0, lim=np.asarray(ctl.torque_limits, float)))
    res.wall = round_robin(streams, n, lambda s, m: _run_chunk(s, m, res, valid, sname, fname), progress)
    for s in streams:
        if s["n"]:
            st = np.array(s["steps"]) * 1e6
            res.per_config[s["name"]] = dict(inputs=s["n"], step_median_us=float(np.median(st)),
                                             step_p99_us=float(np.percentile(st, 99)), step_max_us=float(st.max()),
                                             status_counts=dict(s["ctl"].status_counts()))
    return res


def _edge_state(rng, lo, hi, vmax):
    """A joint state at the edges of the model: some joints at, near or beyond an end of their
    range and moving toward it, or a singular pose of the iiwa (elbow stretched, axes aligned)."""
    q = Q_HOME + rng.normal(0, 0.3, 7)
    dq = rng.normal(0, 0.3, 7)
    if rng.random() < 0.6:
        for j in rng.choice(7, size=rng.integers(1, 4), replace=False):
            side = rng.choice([-1.0, 1.0])
            end = hi[j] if side > 0 else lo[j]
            q[j] = end + side * [0.0, rng.uniform(-0.1, 0.0), rng.uniform(0.0, 0.3)][rng.integers(3)]
            dq[j] = side * rng.uniform(0.0, 2.0) * vmax[j]
    else:
        for j in rng.choice([1, 3, 5], size=rng.integers(1, 4), replace=False):   # q2, q4, q6 = 0
            q[j] = rng.normal(0, 1e-3) if rng.random() < 0.7 else 0.0
    return q, dq


def _run_chunk(s, m, res, valid, sname, fname):
    rng, ctl, src, lim = s["rng"], s["ctl"], s["src"], s["lim"]
    if "edges" not in s:
        import mpic
        ref = _iiwa(mpic)
        s["edges"] = (ref.position_lower, ref.position_upper, ref.velocity_limits)
    H = ctl.horizon
    kinds = rng.choice(len(KINDS), size=m, p=KIND_P)
    isfinite = np.isfinite
    for i in range(m):
        kind = KINDS[kinds[i]]
        q = Q_HOME + rng.normal(0, 0.3, 7)
        dq = rng.normal(0, 0.5, 7)
        P = np.tile(rng.normal(0, 0.05, 6), (H, 1))
        V = np.tile(rng.normal(0, 0.1, 6), (H, 1))
        A = np.tile(rng.normal(0, 0.5, 6), (H, 1))
        args = dict(q=q, dq=dq, wrench=rng.normal(0, 20.0, 6), p_ref=P, v_ref=V, a_ref=A)
        t = s["t"] + DT
        if src is not None:
            src.task_state(q, dq)
            args["dynamics"] = src.last_dynamics()
        if kind == "edge":
            q, dq = _edge_state(rng, *s["edges"])
            args["q"], args["dq"] = q, dq
            if src is not None:
                src.task_state(q, dq)
                args["dynamics"] = src.last_dynamics()
        elif kind == "special":
            key = ["q", "dq", "wrench", "p_ref", "v_ref", "a_ref"][rng.integers(6)]
            args[key] = _special(rng, args[key])
        elif kind == "huge_wrench":
            args["wrench"] = rng.choice([-1.0, 1.0], 6) * 10.0 ** rng.uniform(3, 7, 6)
        elif kind == "ref_jump":
            args["p_ref"] = P + rng.choice([-10.0, 10.0], 6)
        elif kind == "time":
            t = [s["t"], s["t"] - DT, np.nan, s["t"] + 1.0, np.inf, -np.inf][rng.integers(6)]
        elif kind == "brake":
            args["brake"] = True
        elif kind == "shape":
            _bad_shape(rng, args, H)
        elif kind == "options":
            opt = rng.integers(4)
            if opt == 0:
                args["wrench_ff"] = _special(rng, rng.normal(0, 5, 6)) if rng.random() < 0.5 else rng.normal(0, 5, 6)
            elif opt == 1:
                args["tau_last"] = _special(rng, rng.normal(0, 20, 7)) if rng.random() < 0.5 else rng.normal(0, 20, 7)
            elif opt == 2:
                args["u"] = _special(rng, rng.normal(0, 2, 6)) if rng.random() < 0.5 else rng.normal(0, 2, 6)
            elif src is not None:
                d = dict(args["dynamics"])
                k = ["M", "nle", "J", "Jdot_qdot", "rotation"][rng.integers(5)]
                d[k] = _special(rng, d[k])
                args["dynamics"] = d
        res.kinds[kind] += 1
        w = time.perf_counter()
        try:
            out = ctl.step(t, **args)
        except Exception as e:  # noqa: BLE001 - counted and reported
            s["wall"] += time.perf_counter() - w
            res.exceptions += 1
            if len(res.examples) < 5:
                res.examples.append(f"{s['name']}/{kind}: {type(e).__name__}: {e}")
            continue
        s["wall"] += time.perf_counter() - w
        s["n"] += 1
        res.inputs += 1
        tau = out.tau
        if not (isfinite(tau).all() and isfinite(out.u).all() and isfinite(out.p).all() and isfinite(out.v).all()):
            res.nonfinite += 1
            if len(res.examples) < 5:
                res.examples.append(f"{s['name']}/{kind}: non-finite output tau={tau}")
        elif np.any(np.abs(tau) > lim * (1 + 1e-12)):
            res.torque_limit_violations += 1
            if len(res.examples) < 5:
                res.examples.append(f"{s['name']}/{kind}: |tau| beyond the limits: {tau}")
        st = int(out.status.value)
        if st not in valid:
            res.bad_status += 1
        nm = sname.get(st, str(st))
        res.statuses[nm] = res.statuses.get(nm, 0) + 1
        fl = int(out.flags)
        for bit, name in fname.items():
            if fl & bit:
                res.flags[name] = res.flags.get(name, 0) + 1
        s["steps"].append(out.step_time)
        if kind != "time":
            s["t"] = t
        elif t == s["t"] + 1.0:
            s["t"] = t
