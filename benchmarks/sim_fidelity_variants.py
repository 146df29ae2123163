"""The table task of `mpic reproduce` (full path, IC, unconstrained case) under variants of
the contact model and of the F/T signal fed to eqs. 1-2 and 6: contact quality while sliding
and the plain eq. 5 fit (and the force-rate diagnostic), to explain the remaining mass bias.

    python benchmarks/sim_fidelity_variants.py [--quick]

Rows: the default (explicit Coulomb friction on frictionless solver contacts, raw F/T, sample
age one physics step, 500 Hz), MuJoCo's own friction cone with the former 30 Hz F/T filter,
a 30 Hz and a 200 Hz F/T filter, a fresh F/T sample (age 0: one mj_forward per tick), a
1 kHz loop (J^T f held 1 ms instead of 2 ms), the former softer bar (solref 0.02 s), and, as a
diagnosis only, a frictionless table (the task keeps mu = 0.1).
"""
from __future__ import annotations

import argparse
import sys
import time


def run(variant: dict, quick: bool):
    from mpic.experiments import reproduce as R
    from mpic.experiments.identify import identify_log
    from mpic.sim import Simulation
    from mpic.sim.scene import build_scene_spec

    spec = build_scene_spec(obstacle=R.OBSTACLE, friction_model=variant.get("friction", "explicit"))
    g = spec.geom("obstacle")
    g.friction = [R.OBSTACLE_FRICTION, 0.005, 0.0001]
    g.condim = 1                                  # the frictionless bar of mpic reproduce
    if "bar_solref" in variant:
        g.solref = variant["bar_solref"]
    model = spec.compile()
    if "mu" in variant:                           # every geom's sliding friction (diagnosis only)
        model.geom_friction[:, 0] = variant["mu"]
    path = R.QUICK_PATH if quick else R.PATH
    rate = variant.get("rate", 500.0)
    sensors = {"force_cutoff_hz": variant.get("ft_hz"), "ft_fresh": variant.get("fresh", False)}
    sim = Simulation("ic", lambda s: R.make_reference(s.p0, path), model=model, duration=path.duration,
                     control_rate=rate, horizon=1, sensors=sensors)
    w = time.perf_counter()
    log = sim.run()
    w = time.perf_counter() - w
    c = R.contact_quality(log)
    fits = {}
    for meth, kw in (("plain", dict(force_rate=(), lowpass_hz=5.0)),
                     ("force_rate", dict(force_rate=("x", "y", "z"), lowpass_hz=5.0))):
        fits[meth] = identify_log(log, ("x", "y"), **kw)
    return c, fits, w


VARIANTS = [
    ("default: explicit friction, raw F/T (age 1 step), 500 Hz", {}),
    ("MuJoCo friction cone, F/T 30 Hz (before)", {"friction": "solver", "ft_hz": 30.0}),
    ("explicit friction, F/T 30 Hz", {"ft_hz": 30.0}),
    ("explicit friction, F/T 200 Hz", {"ft_hz": 200.0}),
    ("explicit friction, raw F/T, fresh sample (age 0)", {"fresh": True}),
    ("explicit friction, raw F/T, 1 kHz loop (J^T f held 1 ms)", {"rate": 1000.0}),
    ("explicit friction, raw F/T, softer bar (solref 0.02 s)", {"bar_solref": [0.02, 1.0]}),
    ("frictionless table (mu = 0, a diagnosis), raw F/T, 500 Hz", {"mu": 0.0}),
]


def free_space_gain(duration: float = 8.0) -> dict:
    """IC in free space (no table, no bar) on a 5 cm sinusoid: the least-squares gain of the
    realised acceleration (second difference of p) on the command u, per axis, both through the
    5 Hz zero-phase low-pass of the fits; 1 when the linearization of eqs. 1-4 is exact."""
    import numpy as np

    from mpic.experiments.identify import lowpass, second_difference
    from mpic.references import SinusoidReference
    from mpic.sim import Simulation

    sim = Simulation("ic", lambda s: SinusoidReference(s.p0, [0.05, 0.05, 0.02, 0, 0, 0], [0.5, 0.7, 0.3, 0, 0, 0]),
                     duration=duration, scene=dict(table=False, obstacle=None))
    log = sim.run()
    dt = sim.dt
    keep = slice(int(1.0 / dt), -int(0.5 / dt))   # without the start and the filter's ends
    out = {}
    for ax in "xyz":
        a = lowpass(second_difference(log[f"p_{ax}"], dt), 5.0, dt)[keep]
        u = lowpass(np.asarray(log[f"u_{ax}"], float), 5.0, dt)[keep]
        out[ax] = float(a @ u / (u @ u))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the short path (less excitation)")
    ap.add_argument("--only", type=int, nargs="*", default=None,
                    help=f"rows to run, 0..{len(VARIANTS) - 1} (default: all)")
    ap.add_argument("--free-space", action="store_true",
                    help="only the free-space check of the linearization (gain of a on u)")
    a = ap.parse_args(argv)
    if a.free_space:
        g = free_space_gain()
        print("free space, IC: gain of the realised acceleration on u: "
              + ", ".join(f"{ax} {v:.4f}" for ax, v in g.items()))
        return 0
    for i in a.only or ():
        if not 0 <= i < len(VARIANTS):
            ap.error(f"--only {i}: expected a row 0..{len(VARIANTS) - 1}")
    print("| variant | contact lost % | f_z std [N] | plain M_v x / y | plain D_v x / y | plain K_v x / y | "
          "force-rate M_v x / y | force-rate D_v x / y | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for i, (name, v) in enumerate(VARIANTS):
        if a.only is not None and i not in a.only:
            continue
        c, f, w = run(v, a.quick)
        p, r = f["plain"], f["force_rate"]
        print(f"| {name} | {c['contact_lost_pct']:.1f} | {c['f_z_std_N']:.3f} | "
              f"{p['x'].M:.2f} / {p['y'].M:.2f} | {p['x'].D:.1f} / {p['y'].D:.1f} | {p['x'].K:.1f} / {p['y'].K:.1f} | "
              f"{r['x'].M:.2f} / {r['y'].M:.2f} | {r['x'].D:.1f} / {r['y'].D:.1f} | {w:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
