"""Live stream of a running simulation (or robot) to Foxglove: ``mpic simulate --live``.

A :class:`LiveStream` starts a Foxglove WebSocket server (``foxglove-sdk``) and a publisher
thread.  The control loop does nothing for it: the loop fills its preallocated log rows as it
always does, and the thread reads the rows completed since its last pass (every 1/``rate`` s of
wall time), publishes them with :class:`mpic.viz.foxglove_stream.FoxglovePublisher` (the same
topics as a Foxglove MCAP of the run): the time series of every row, the 3D topics (moving
frames, joint states, markers) at most ``tf_rate`` times a simulated second.  The thread
publishes in slices of 10 rows and, while the stream runs, the interpreter's switch interval is
0.5 ms, so the control thread waits at most that long for the interpreter.  Connect with Foxglove (open connection, Foxglove WebSocket, ``ws://127.0.0.1:8765``).

Why Foxglove (not Rerun) by default: the stream and the MCAP file are one code path with the
same well-known schemas, so a layout made on a file works live and back; the server is inside a
pip wheel, binds one address and port, and speaks a published protocol that any WebSocket client
can read (the tests read it with the ``websockets`` library).  Rerun files come from
:func:`mpic.viz.export.write_rrd`.

Safety: the server binds 127.0.0.1 unless another host is asked for (a warning is printed then:
anyone who reaches that address sees the robot's state).  It advertises no capability (no
client publishing, parameters or services): whatever a client sends is dropped by the server, and
nothing in the stream has a path back to the controller, the reference or the robot.

Message times are the wall clock at the start of the stream plus the simulated time, so the
Foxglove timeline shows the run as it happens.
"""
from __future__ import annotations

import ipaddress
import sys
import threading
import time

import numpy as np

__all__ = ["LiveStream", "check_host", "parse_address", "DEFAULT_PORT"]

DEFAULT_PORT = 8765
#: wall time [s] the server keeps serving after the last message when a client is subscribed:
#: the SDK sends from its own queue, and stopping the server drops what is still queued (the
#: last rows of a run), and it has no call that waits for the queue to empty
DRAIN_S = 0.5


def check_host(host: str) -> str | None:
    """None for a loopback host, else the warning to print before serving it."""
    if host in ("localhost",):
        return None
    try:
        if ipaddress.ip_address(host).is_loopback:
            return None
    except ValueError:
        pass
    return (f"warning: the live stream serves {host}, not only this machine: anyone who can reach "
            "that address sees the robot's state (the stream only publishes; nothing received "
            "changes the controller)")


def parse_address(text: str | None) -> tuple:
    """``PORT``, ``HOST:PORT`` or ``HOST`` (None or "": 127.0.0.1:8765) -> (host, port)."""
    if text is None or text == "":
        return "127.0.0.1", DEFAULT_PORT
    host, sep, port = str(text).rpartition(":")
    if not sep:
        if text.isdigit():
            host, port = "127.0.0.1", text
        else:
            host, port = text, str(DEFAULT_PORT)
    host = host.strip("[]") or "127.0.0.1"
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--live={text!r}: port {port!r} is not a number (expected PORT, "
                         "HOST:PORT or HOST)") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"--live={text!r}: port {p} not in 0..65535")
    return host, p


class _Listener:
    """Marks that the static scene must be sent again when a client subscribes."""

    def __init__(self):
        self.resend = threading.Event()
        self.subscriptions = 0

    def on_subscribe(self, client, channel):
        self.subscriptions += 1
        self.resend.set()

    def on_unsubscribe(self, client, channel):
        return None

    def drain(self) -> None:
        """Before ``server.stop()``: give the server time to send its queue when a client is
        subscribed (nothing to wait for otherwise)."""
        if self.subscriptions:
            time.sleep(DRAIN_S)


class _PassThread:
    """A thread that runs ``_pass(final)`` every 1/rate s of wall time off the control thread,
    with the interpreter's switch interval at 0.5 ms while it runs: the control thread gets the
    interpreter back that fast (the default, 5 ms, would be a 5 ms stall).  Errors end the thread
    with one line on stderr (the stream must never stop the run), kept in ``error``."""

    @staticmethod
    def _check_rates(rate, tf_rate) -> None:
        if not (isinstance(rate, (int, float)) and 0 < rate <= 1000):
            raise ValueError(f"rate={rate!r}: must be in (0, 1000] passes per second")
        if not (isinstance(tf_rate, (int, float)) and tf_rate > 0):
            raise ValueError(f"tf_rate={tf_rate!r}: must be > 0 Hz")

    def _start_thread(self, name: str) -> None:
        self.error = None
        self._stop = threading.Event()
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, 5e-4))
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        period = 1.0 / self.rate
        try:
            while True:
                stopping = self._stop.wait(period)
                w = time.perf_counter()
                self._pass(final=stopping)
                self.pass_times.append(time.perf_counter() - w)
                if stopping:
                    break
        except Exception as e:  # noqa: BLE001 - the stream must never stop the run
            self.error = f"{type(e).__name__}: {e}"
            print(f"mpic: live stream stopped: {self.error}", file=sys.stderr)

    def _stop_thread(self) -> None:
        """The last pass, then the thread ends; the switch interval is restored (idempotent)."""
        if getattr(self, "_thread", None) is not None:
            self._stop.set()
            self._thread.join(timeout=10.0)
            self._thread = None
        if getattr(self, "_switch", None) is not None:
            sys.setswitchinterval(self._switch)
            self._switch = None

    def __exit__(self, *exc):
        self.close()
        return False


class LiveStream(_PassThread):
    """Foxglove WebSocket stream of a :class:`mpic.sim.Simulation` while it runs.

    sim: the simulation (its log is read, never written); host, port: where to serve (port 0: a
    free port, see ``port``); rate: publisher passes per second of wall time; tf_rate: the moving
    frames at most this often [Hz of simulated time]; bounds: (signal, kind, value) triples to
    publish on ``/bounds`` (default: the controller's translational limits); realtime: pace the
    simulation to the wall clock (as a robot runs), else it runs as fast as it can.

    Use: ``start()`` before ``sim.run()``, ``close()`` after (or ``with LiveStream(sim):``);
    start() installs :meth:`tick` as the simulation's callback (:meth:`attach`).
    """

    def __init__(self, sim, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, rate: float = 50.0,
                 tf_rate: float = 60.0, bounds=None, quiet: bool = False, name: str = "mpic",
                 realtime: bool = True):
        from mpic.viz.export import frame_tree, run_bounds
        self._check_rates(rate, tf_rate)
        self.sim = sim
        self.host, self.port = str(host), int(port)
        self.rate, self.quiet, self.name = float(rate), bool(quiet), str(name)
        self.tf_every = max(1, int(round(1.0 / (sim.dt * float(tf_rate)))))
        self.tree = frame_tree(sim)
        self.bounds = run_bounds(sim) if bounds is None else list(bounds)
        self.warning = check_host(self.host)
        self.server = None
        self.publisher = None
        self.time_offset_ns = 0
        self.pass_times = []          # wall time [s] of each publisher pass
        self.published = 0
        self._thread = self._switch = None
        self.error = None
        self.slice_rows = 10
        self._sent = 0
        self.realtime = bool(realtime)
        self.speed = 1.0               # simulated seconds per wall second when realtime
        self._inner = None
        self._log = self._log_seen = None
        self._done = 0
        self._w0 = time.perf_counter()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "LiveStream":
        import foxglove
        from mpic.viz.foxglove_stream import FoxglovePublisher
        if self.warning:
            print(f"mpic: {self.warning}", file=sys.stderr)
        self.ctx = foxglove.Context()
        self.listener = _Listener()
        try:
            self.server = foxglove.start_server(name=self.name, host=self.host, port=self.port,
                                                capabilities=[], context=self.ctx,
                                                server_listener=self.listener)
        except Exception as e:  # noqa: BLE001 - the server's own message (port in use, ...)
            raise RuntimeError(f"--live: cannot serve {self.host}:{self.port}: {e}") from None
        self.port = int(self.server.port)
        self.time_offset_ns = time.time_ns()
        cols = self._columns()
        from mpic.viz.export import reference_path_of
        self.publisher = FoxglovePublisher(self.ctx, self.tree, cols, bounds=self.bounds,
                                           path=reference_path_of(self.sim),
                                           time_offset_ns=self.time_offset_ns)
        self.publisher.publish_static(0.0)
        if not self.quiet:
            print(f"live: Foxglove WebSocket on ws://{self.host}:{self.port} (Foxglove: Open "
                  "connection > Foxglove WebSocket; 3D panel fixed frame 'world')")
        self.attach()
        self._sent = 0
        self._start_thread("mpic-live")          # the publisher, off the control thread
        return self

    def _columns(self):
        from mpic.logs.log import FAULT_COLUMNS, IMPEDANCE_COLUMNS, columns
        sim = self.sim
        return (columns(sim.n) + (list(FAULT_COLUMNS) if sim.log_flags else [])
                + (list(IMPEDANCE_COLUMNS) if sim.variable_impedance is not None else []))

    def _pass(self, final: bool) -> None:
        if self.listener.resend.is_set():
            self.listener.resend.clear()
            self.publisher.publish_static(self.sim.t)
        self._sent = self._publish_new(self._sent)

    def _publish_new(self, sent: int) -> int:
        """Publish the log rows completed since ``sent`` (the loop's callback counts them)."""
        log, done = self._log, self._done
        if log is None:
            return sent
        if log is not self._log_seen:             # a new run: from its first row
            self._log_seen, sent = log, 0
        done = min(done, log.n)
        # in slices, letting the control thread take the interpreter between them
        while done > sent:
            k = min(done, sent + self.slice_rows)
            self.publisher.publish_rows(log.data[sent:k], tf_every=self.tf_every)
            self.published += k - sent
            sent = k
            time.sleep(0)
        return sent

    # ------------------------------------------------------------------ the loop's side
    def attach(self) -> None:
        """Install :meth:`tick` as the simulation's callback (wrapping the one it has)."""
        self._inner = self.sim.callback
        self.sim.callback = self.tick

    def tick(self, sim, k: int) -> None:
        """The simulation's callback after step k: the count of completed rows (one store) and,
        with ``realtime``, a sleep when the simulation is ahead of the wall clock."""
        if self._inner is not None:
            self._inner(sim, k)
        if k == 0 or sim.log is not self._log:
            self._log = sim.log
            self._w0 = time.perf_counter() - sim.dt
        self._done = k + 1
        if self.realtime:
            ahead = (k + 1) * sim.dt / self.speed - (time.perf_counter() - self._w0)
            if ahead > 2e-3:
                time.sleep(ahead)

    def close(self) -> None:
        """Publish what is left, stop the thread and the server (idempotent)."""
        self._stop_thread()
        if self.server is not None:
            self.listener.drain()
            self.server.stop()
            self.server = None

    def __enter__(self):
        return self.start() if self.server is None else self

    def stats(self) -> str:
        """One line: rows published and the publisher's pass times (median, p99, max)."""
        pt = np.asarray(self.pass_times) * 1e3
        if not len(pt):
            return f"live: {self.published} rows published"
        return (f"live: {self.published} rows published in {len(pt)} passes; pass time median "
                f"{np.median(pt):.2f} ms, p99 {np.percentile(pt, 99):.2f} ms, max {pt.max():.2f} ms "
                "(publisher thread)")
