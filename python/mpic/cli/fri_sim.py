"""``mpic fri-sim``: the robot side of KUKA FRI (MuJoCo iiwa 14), see :mod:`mpic.sim.fri_sim`."""
from __future__ import annotations

import argparse
import math
import sys

DESCRIPTION = ("The robot side of KUKA FRI for trying mpic run --robot iiwa without a robot: the "
               "MuJoCo iiwa 14 in joint-torque mode (gravity compensated inside), real-time paced, "
               "session states, connection quality from the answer timing, joint-limit / torque-limit / "
               "position-check stops, the F/T sensor over ATI RDT, and fault options.")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--client", required=True, metavar="HOST:PORT", help="the FRI client (e.g. 127.0.0.1:30200)")
    ap.add_argument("--bind", default="0.0.0.0", metavar="ADDR[:PORT]",
                    help="local address; the port defaults to the client's port when ADDR is an address of "
                         "its own (as the robot sends: KUKA's client given a host accepts only that source "
                         "port), else (default 0.0.0.0, or ADDR = the client's) an ephemeral port")
    ap.add_argument("--fri-version", default="2.7", help="1.15, 2.5 or 2.7 (default 2.7)")
    ap.add_argument("--period-ms", default="2", help="send period [ms], 1..5 (default 2)")
    ap.add_argument("--receive-multiplier", default="1", help="answer every N-th datagram (default 1)")
    ap.add_argument("--duration", default="10", help="session length [s]; IDLE after it (default 10)")
    ap.add_argument("--log", default=None, metavar="CSV", help="t, session_state, quality, q1..q7, tau_cmd1..7")
    ap.add_argument("--ft-port", default=None, help="serve the F/T sensor over RDT on this UDP port")
    ap.add_argument("--ft-counts", default="1000000,1000000", metavar="CPF,CPT", help="RDT counts per N, per N m")
    ap.add_argument("--command-after", default="0.2", help="[s] in MONITORING_READY before commanding starts")
    ap.add_argument("--position-tolerance", default="0.1", help="[rad] commanded vs measured joint position stop")
    ap.add_argument("--late-tolerance", default="1", help="answer periods an answer may take and count as "
                                                          "on time (quality policy; default 1)")
    ap.add_argument("--quality-window", default="100", help="expected answers the quality is judged over "
                                                            "(quality policy; default 100)")
    ap.add_argument("--quality-misses", default="1,10,25", metavar="E,G,F",
                    help="most missed answers of the window for EXCELLENT, GOOD, FAIR (else POOR; default 1,10,25)")
    ap.add_argument("--poor-after", default="10", help="this many missed answers in a row -> POOR (default 10)")
    ap.add_argument("--loss", default="0", help="fault: probability of dropping each datagram (both ways)")
    ap.add_argument("--delay-ms", default="0", help="fault: extra latency of every monitoring datagram [ms]")
    ap.add_argument("--corrupt", default="0", help="fault: probability of one flipped bit per monitoring datagram")
    ap.add_argument("--fault-at", default="0", help="[s] when --loss and --delay-ms start (default 0)")
    ap.add_argument("--end-at", default=None, help="fault: end the session (IDLE) at this time [s]")
    ap.add_argument("--silence-at", default=None, help="fault: send nothing from this time on [s]")
    ap.add_argument("--corrupt-kind", default="bit", choices=("bit", "nan", "id", "truncate"),
                    help="what --corrupt does: one flipped bit (default), a NaN joint angle, a wrong message "
                         "identifier, the datagram cut in half (valid 2.7 frames otherwise)")
    ap.add_argument("--ft-status-at", default=None, help="fault: RDT records with a nonzero status word "
                                                         "(and saturated counts) from this time on [s]")
    ap.add_argument("--rt-priority", default="0", help="SCHED_FIFO priority 1..99 of the simulator (0 = off)")
    ap.add_argument("--seed", default="0", help="random seed of the loss fault")


def run(a: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    from mpic.sim.fri_sim import FriSim, parse_address

    def num(flag, text, lo=None, opt=False):
        if text is None and opt:
            return None
        try:
            v = float(text)
        except (TypeError, ValueError):
            ap.error(f"{flag}={text!r}: expected a number")
        if not math.isfinite(v) or (lo is not None and v < lo):
            ap.error(f"{flag}={text!r}: must be finite" + (f" and >= {lo:g}" if lo is not None else ""))
        return v

    def integer(flag, text, lo, hi=None):
        try:
            v = int(text)
        except (TypeError, ValueError):
            ap.error(f"{flag}={text!r}: expected an integer")
        if v < lo or (hi is not None and v > hi):
            ap.error(f"{flag}={text!r}: must be in {lo}..{hi if hi is not None else 'inf'}")
        return v

    try:
        client = parse_address(a.client)
        bind = parse_address(a.bind, 0)
        defaulted = a.bind.rpartition(":")[1] == "" and bind[0] not in ("0.0.0.0", "", client[0])
        if defaulted:
            bind = (bind[0], client[1])          # an address of its own: send from the client's port
    except ValueError as e:
        ap.error(f"--client/--bind: {e}")
    try:
        misses = tuple(int(x) for x in a.quality_misses.split(","))
        if len(misses) != 3 or not 0 <= misses[0] <= misses[1] <= misses[2]:
            raise ValueError
    except ValueError:
        ap.error(f"--quality-misses={a.quality_misses!r}: expected three integers 0 <= E <= G <= F "
                 "(most missed answers for EXCELLENT, GOOD, FAIR)")
    if a.fri_version not in ("1.15", "1", "2.5", "2.7"):
        ap.error(f"--fri-version={a.fri_version!r}: expected 1.15, 2.5 or 2.7")
    period = integer("--period-ms", a.period_ms, 1, 5)
    mult = integer("--receive-multiplier", a.receive_multiplier, 1)
    duration = num("--duration", a.duration, 0.0)
    if duration <= 0:
        ap.error(f"--duration={a.duration!r}: must be > 0")
    ft_port = None if a.ft_port is None else integer("--ft-port", a.ft_port, 0, 65535)
    try:
        cpf, cpt = (float(x) for x in a.ft_counts.split(","))
    except ValueError:
        ap.error(f"--ft-counts={a.ft_counts!r}: expected CPF,CPT")
    loss = num("--loss", a.loss, 0.0)
    if loss >= 1:
        ap.error(f"--loss={a.loss!r}: must be < 1")
    try:
        sim = FriSim(client, bind, a.fri_version, period, mult, duration, a.log, ft_port, (cpf, cpt), loss,
                     num("--delay-ms", a.delay_ms, 0.0), num("--end-at", a.end_at, 0.0, True),
                     num("--silence-at", a.silence_at, 0.0, True), num("--command-after", a.command_after, 0.0),
                     position_tolerance=num("--position-tolerance", a.position_tolerance, 0.0),
                     seed=integer("--seed", a.seed, 0), fault_at=num("--fault-at", a.fault_at, 0.0),
                     late_tolerance=integer("--late-tolerance", a.late_tolerance, 1),
                     rt_priority=integer("--rt-priority", a.rt_priority, 0, 99),
                     corrupt=num("--corrupt", a.corrupt, 0.0),
                     quality_window=integer("--quality-window", a.quality_window, 1),
                     quality_misses=misses, poor_after=integer("--poor-after", a.poor_after, 1),
                     bind_fallback=defaulted, corrupt_kind=a.corrupt_kind, ft_status_at=num("--ft-status-at", a.ft_status_at, 0.0, True))
    except (ValueError, OSError) as e:
        print(f"mpic fri-sim: error: {e}", file=sys.stderr)
        return 2
    try:
        st = sim.run()
    except OSError as e:
        print(f"mpic fri-sim: error: {e}", file=sys.stderr)
        return 1
    return 0 if not st.stop else 1
