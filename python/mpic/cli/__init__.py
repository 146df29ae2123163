"""The ``mpic`` command-line tool: one parser (:func:`parser`), one module per command, each with
``DESCRIPTION``, ``add_arguments(ap)`` and ``run(args, ap) -> exit code``.  A command that needs an
optional extra is checked first (:data:`COMMANDS`), so a missing one gives one line and exit 2."""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from mpic._extras import MissingExtra, require

USAGE = """usage: mpic COMMAND [ARGS]   (mpic COMMAND --help for its options)

commands:
  demo        closed loop on the task-space model: IC vs MPIC under the paper's limits
  simulate    simulated arm under torque control (IC or MPIC): a YAML task file (any arm) or the iiwa 14 table task
  reproduce   the paper's four experiments and Table I
  bench       per-step cost against qpOASES, DAQP, ProxQP, OSQP and PIQP (--json for a document)
  fuzz        a seeded fuzz campaign of MPIC.update and ArmController.step
  identify    Table I's least-squares identification of M_v, D_v, K_v on a CSV or MCAP log
  plot        the standard figures (path, p, v, u, f against time) of a CSV or MCAP log
  sweep       a task file over a parameter grid x Monte-Carlo seeds (local, Ray or Dask)
  run         IC / MPIC on a real robot: --robot franka --host HOST (pylibfranka, 1 kHz torque loop)
  fri-sim     the robot side of KUKA FRI (MuJoCo iiwa 14) for mpic run --robot iiwa
"""

_SIM = ("mujoco", "pinocchio", "scipy", "yaml", "pydantic", "tqdm")
#: command -> (module under mpic.cli, the modules it needs beyond the core, the extras that give them)
COMMANDS = {
    "demo": ("demo", (), ()),
    "simulate": ("simulate", _SIM, ("sim",)),
    "reproduce": ("reproduce", _SIM + ("matplotlib",), ("sim", "plots")),
    "bench": ("bench", ("scipy",), ("bench",)),
    "fuzz": ("fuzz", (), ()),
    "identify": ("identify", ("scipy",), ("sim",)),
    "plot": ("plot", ("matplotlib",), ("plots",)),
    "sweep": ("sweep", _SIM + ("pandas", "pyarrow", "matplotlib"), ("sweep",)),
    "run": ("run", (), ()),   # the driver checks its own (franka: pylibfranka)
    "fri-sim": ("fri_sim", ("mujoco",), ("sim",)),
}

_HELP = {line.split()[0]: " ".join(line.split()[1:]) for line in USAGE.splitlines()
         if line.startswith("  ") and not line.startswith("   ")}


def _module(name: str):
    return importlib.import_module(f"mpic.cli.{COMMANDS[name][0]}")


def parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``mpic`` parser; with ``command``, only that command's subparser is filled in (so that
    building it imports nothing of the other commands)."""
    ap = argparse.ArgumentParser(prog="mpic", usage=USAGE.splitlines()[0][len("usage: "):],
                                 description="Model Predictive Impedance Control")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        if command is not None and name != command:
            sub.add_parser(name, help=_HELP.get(name))
            continue
        mod = _module(name)
        sp = sub.add_parser(name, prog=f"mpic {name}", help=_HELP.get(name), description=mod.DESCRIPTION)
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run, _parser=sp)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0
    cmd = argv[0]
    if cmd not in COMMANDS:
        print(f"mpic: unknown command '{cmd}' (expected one of: {', '.join(COMMANDS)})", file=sys.stderr)
        return 2
    try:
        require(f"mpic {cmd}", COMMANDS[cmd][1], COMMANDS[cmd][2])
    except MissingExtra as e:
        print(e, file=sys.stderr)
        return 2
    args = parser(cmd).parse_args(argv)
    try:
        return args._run(args, args._parser)
    except BrokenPipeError:                  # `mpic ... | head`: the reader left
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
