"""``mpic fuzz``: a seeded fuzz campaign of MPIC.update and ArmController.step
(:mod:`mpic.experiments.fuzz`)."""
from __future__ import annotations

import argparse
import sys
import time

from mpic.experiments import fuzz
from mpic.experiments.fuzz import CONFIGS, run_campaign

DESCRIPTION = (fuzz.__doc__.split('\n\n')[0])


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("-n", "--inputs", type=str, default="1000000",
                    help="number of inputs (default 1,000,000)")
    ap.add_argument("--seed", type=str, default="0", help="random seed (default 0)")
    ap.add_argument("--configs", default=None,
                    help="comma-separated configurations (default: all): " + ", ".join(CONFIGS))
    ap.add_argument("--invalid-share", type=str, default="0.001",
                    help="share of inputs with an invalid shape (default 0.001)")
    ap.add_argument("--arm-inputs", type=str, default=None,
                    help="steps of the arm controller campaign (default: --inputs; 0 = skip)")
    ap.add_argument("--quiet", action="store_true", help="no progress output")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    """``mpic fuzz``: run the campaign, print the summary; exit 0 on PASS, 1 on FAIL,
    2 on bad arguments."""
    try:
        n = _parse_int("--inputs", a.inputs.replace("_", "").replace(",", ""), 1)
        seed = _parse_int("--seed", a.seed, 0)
        try:
            share = float(a.invalid_share)
        except ValueError:
            raise ValueError(f"--invalid-share={a.invalid_share!r}: expected a number") from None
        if not 0.0 <= share <= 0.5:
            raise ValueError(f"--invalid-share={a.invalid_share!r}: must be in [0, 0.5]")
        arm_n = n if a.arm_inputs is None else _parse_int(
            "--arm-inputs", a.arm_inputs.replace("_", "").replace(",", ""), 0)
        cfgs = None
        if a.configs is not None:
            cfgs = [c.strip() for c in a.configs.split(",") if c.strip()]
            for i, c in enumerate(cfgs):
                if c not in CONFIGS:
                    raise ValueError(f"--configs[{i}]={c!r}: unknown configuration (known: "
                                     f"{', '.join(CONFIGS)})")
            if not cfgs:
                raise ValueError(f"--configs={a.configs!r}: no configuration given")
    except ValueError as e:
        print(f"mpic fuzz: error: {e}", file=sys.stderr)
        return 2
    last = [0.0]

    def prog(done, total):
        now = time.perf_counter()
        if not a.quiet and (now - last[0] > 5.0 or done == total):
            last[0] = now
            print(f"  {done:,} / {total:,}", file=sys.stderr, flush=True)

    res = run_campaign(n, seed, cfgs, share, progress=prog)
    names = cfgs or list(CONFIGS)
    print(f"mpic fuzz --inputs {n} --seed {seed}")
    print(res.summary())
    covered = [c for c in names if res.per_config.get(c, {}).get("inputs", 0) > 0]
    skipped = [c for c in names if c not in covered]
    print(f"configurations covered: {len(covered)} of {len(names)}"
          + (f"; skipped (too few inputs, -n {n} < {len(names)} configurations, or every input of "
             f"the share had an invalid shape): {', '.join(skipped)}" if skipped else ""))
    ok = res.ok
    if arm_n:
        from mpic.experiments.fuzz_arm import run_arm_campaign
        arm = run_arm_campaign(arm_n, seed, progress=prog)
        print(arm.summary())
        ok = ok and arm.ok
    return 0 if ok else 1




def _parse_int(name: str, text: str, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise ValueError(f"{name}={text!r}: expected an integer") from None
    if v < lo:
        raise ValueError(f"{name}={v}: must be >= {lo}")
    return v


def main(argv=None) -> int:
    """``mpic fuzz ARGS``, from Python: the exit code."""
    from mpic.cli import main as cli_main
    return cli_main(["fuzz", *(argv or [])])
