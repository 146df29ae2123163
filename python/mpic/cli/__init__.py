"""The ``mpic`` command-line tool: one parser, one module per command.

  mpic demo        closed loop on the task-space model: IC vs MPIC under the paper's limits
  mpic simulate    simulated arm under torque control (IC or MPIC): a YAML task file (any arm) or the iiwa 14 table task
  mpic reproduce   the paper's four experiments and Table I (see ``mpic reproduce --help``)
  mpic bench       per-step cost against qpOASES, DAQP, ProxQP and OSQP (``--json`` for a document)
  mpic fuzz        a seeded fuzz campaign of MPIC.update (non-finite outputs, exceptions, statuses)
  mpic identify    Table I's least-squares identification of M_v, D_v, K_v on a CSV log
  mpic plot        the standard figures (path, p, v, u, f against time) of a CSV or MCAP log
  mpic sweep       a task file over a parameter grid x Monte-Carlo seeds (local, Ray or Dask)
  mpic run         IC / MPIC on a real robot: --robot franka --host HOST (pylibfranka, 1 kHz torque loop)

A command whose optional extra is not installed prints one line naming it and exits 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from mpic._extras import MissingExtra, require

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
    "run": ("run", ("pylibfranka",), ("franka",)),
}

_HELP = {line.split()[1]: " ".join(line.split()[2:])
         for line in (__doc__ or "").splitlines() if line.startswith("  mpic ")}


def _module(name: str):
    return importlib.import_module(f"mpic.cli.{COMMANDS[name][0]}")


def parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``mpic`` parser; with ``command``, only that command's subparser is filled in (so that
    building it imports nothing of the other commands)."""
    ap = argparse.ArgumentParser(prog="mpic", description=(__doc__ or "").split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join((__doc__ or "").splitlines()[2:]))
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        if command is not None and name != command:
            sub.add_parser(name, help=_HELP.get(name))
            continue
        mod = _module(name)
        sp = sub.add_parser(name, help=_HELP.get(name), description=mod.DESCRIPTION)
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run, _parser=sp)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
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
    return args._run(args, args._parser)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
