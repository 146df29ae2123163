"""``mpic reproduce``: the paper's four experiments and Table I (:mod:`mpic.experiments.reproduce`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mpic.experiments.reproduce import CASES, reproduce

DESCRIPTION = ("The paper's four experiments (section IV) on the "
               "simulated iiwa 14: CSV logs, figures, Table I, summary.")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--out", default="results", help="output directory (default: results/)")
    ap.add_argument("--case", nargs="+", choices=list(CASES), default=None,
                    help="cases to run (default: all)")
    ap.add_argument("--quick", action="store_true", help="short path, PNG only (for tests)")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    ap.add_argument("--jobs", type=int, default=None,
                    help="cases in parallel processes (default: one per core; 1 = serial)")
    ap.add_argument("--video", action="store_true",
                    help="also render the MPIC run of each case to DIR/videos/<case>.mp4 "
                         "(H.264, 30 fps, 640x480, offscreen)")
    ap.add_argument("--over-fri", action="store_true",
                    help="case 2 (--case position) with the plant behind KUKA FRI: mpic fri-sim on the "
                         "table scene and the iiwa driver over loopback UDP, F/T over RDT")
    from mpic.viz.cli import add_reproduce_arguments   # --viewer CASE (mpic.viz)
    add_reproduce_arguments(ap)


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    if a.viewer is not None:
        from mpic.viz.cli import reproduce_viewer
        return reproduce_viewer(a)
    cases = a.case or list(CASES)
    if a.over_fri:
        if cases != ["position"]:
            ap.error("--over-fri: the paper's case 2 only (--case position)")
        from mpic.experiments.reproduce_fri import run_position_over_fri
        try:
            r = run_position_over_fri(Path(a.out), quick=a.quick)
        except (RuntimeError, ValueError, OSError) as e:
            print(f"mpic reproduce: error: {e}", file=sys.stderr)
            return 2
        fails = [k for k, v in r["acceptance"].items() if not v]
        print(f"wrote {a.out}/position/ic_fri.csv, mpic_fri.csv, fri_summary.json; "
              + (f"{len(fails)} of {len(r['acceptance'])} acceptance checks not met: {fails}" if fails
                 else f"all {len(r['acceptance'])} acceptance checks met"))
        if fails:
            print("mpic reproduce: error: acceptance checks not met over FRI", file=sys.stderr)
            return 1
        return 0
    try:
        s = reproduce(Path(a.out), cases, quick=a.quick, progress=not a.quiet, video=a.video, jobs=a.jobs)
    except (RuntimeError, ValueError) as e:
        print(f"mpic reproduce: error: {e}", file=sys.stderr)
        return 2
    first = next(iter(s["cases"]), None)
    for name, c in s["cases"].items():
        d = c["ic_vs_mpic_mm"]
        line = (f"{name:13s} IC-MPIC mean {d['x']['mean']:+.3f}/{d['y']['mean']:+.3f} mm "
                f"std {d['x']['std']:.3f}/{d['y']['std']:.3f} mm")
        for k, v in c["violation"].items():
            line += f" | {k}: IC {v['ic']:+.4g} MPIC {v['mpic']:+.4g} {v['unit']}"
        if "nolimits_vs_ic" in c:
            line += f" | no-limits vs IC {c['nolimits_vs_ic']['max_abs_position_m']:.1e} m"
        print(line)
        if name != first:      # the IC run is the same in every case: its Table I once
            continue
        if a.quick:
            print(" " * 14 + "identification: the --quick path is too short to identify the "
                  "impedance (not checked); run without --quick for Table I")
            continue
        for meth, label in (("plain_eq5", "plain eq. 5"), ("force_rate", "force-rate diagnostic")):
            idn = c["identification"]["ic"][meth]
            print(" " * 14 + f"identified (IC, {label}): " + "; ".join(
                f"{ax}: M {e['M']:.3f} D {e['D']:.2f} K {e['K']:.2f} "
                f"({e['err_pct']['M']:+.1f}/{e['err_pct']['D']:+.1f}/{e['err_pct']['K']:+.1f} %)"
                for ax, e in idn.items()))
    for n, c in s["cases"].items():
        for k, d in c.get("diagnostics", {}).items():
            print(f"diagnostic (reported, not checked): {n}: {k}: " + "; ".join(
                f"{ax} M {e['M']:+.1f} % D {e['D']:+.1f} %" for ax, e in d["err_pct"].items())
                + f" (former target {d['target']}; report.md, Diagnostics)")
    fails = [f"{n}: {k}" for n, c in s["cases"].items() for k, v in c["acceptance"].items() if not v]
    n_acc = sum(len(c["acceptance"]) for c in s["cases"].values())
    print(f"wrote {a.out}/summary.json, {a.out}/report.md ({s['setup']['wall_s']:.1f} s)"
          + (f"; {len(fails)} of {n_acc} acceptance checks not met: {fails}" if fails
             else f"; all {n_acc} acceptance checks met"))
    if fails:
        print("mpic reproduce: error: acceptance checks not met (report.md, Acceptance checks)",
              file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    """``mpic reproduce ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["reproduce", *(argv or [])])
