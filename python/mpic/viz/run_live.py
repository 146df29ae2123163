"""Live stream of a robot run: ``mpic run --robot franka|iiwa --live``.

The topics of ``mpic simulate --live``, from the same publisher
(:class:`mpic.viz.foxglove_stream.FoxglovePublisher`): the task state and reference, the
bounds, the measured wrench, u and Δu, the status and the solve time, the joint states and the
frame tree of the arm with its geoms.  The server is Foxglove's WebSocket server, on 127.0.0.1
unless another address is asked for (then with a warning), with no capability: publish only.

Off the control loop, in another process: the driver's loop does nothing for the stream (it
fills the next row of its preallocated log, as always).  A small thread of the driver's process
reads the log every 1/``rate`` s and writes the rows before the last one (the last may still be
being filled; it goes on the next pass, or when the run ends) to the publisher process's stdin:
a memory copy and a pipe write.  The publisher process (``python -m mpic.viz.run_live --serve``)
has its own interpreter: the encoding (protobuf, JSON, the robot's meshes when a client
subscribes) never holds the control loop's interpreter.  When the driver runs at SCHED_FIFO
(``--rt-priority``), the feeding thread takes the same policy (no priority inversion on the
interpreter); the publisher process keeps the normal one.
The per-tick cost is measured by ``python -m mpic.viz.bench_live --robot iiwa|franka``, side by
side with the stream off.

The arm's frames come from the robot's MuJoCo model (the iiwa 14 MJCF of mpic.assets, the FR3
MJCF of franky_sim with the hand TCP as ``tool``), whose first 7 hinge joints in model order are the driver's
q1..q7; the task frame is the robot's base frame (the driver's p is in it).  Message times are
the wall clock at the start of the stream plus the robot time of the row.
"""
from __future__ import annotations

import json
import struct
import sys
import threading

import numpy as np

from mpic.viz.live import DEFAULT_PORT, _PassThread

__all__ = ["RunStream", "robot_frame_tree"]


def robot_frame_tree(driver):
    """The :class:`mpic.viz.robot.FrameTree` of a driver's arm (its first 7 hinge joints are the
    log's q1..q7; ``tool`` at the model's ee site when it has one)."""
    import mujoco
    from mpic.viz.robot import FrameTree
    name = getattr(driver, "name", "")
    if name == "iiwa":
        from mpic.assets import IIWA14_XML, TIP_SITE
        m = mujoco.MjModel.from_xml_path(str(IIWA14_XML))
        site = TIP_SITE
    elif name == "franka":
        from mpic.sim.arm import load_arm
        arm = load_arm("fr3", visuals=True)      # franky_sim's MJCF, its meshes found
        m = arm.spec().compile()
        site = arm.ee_site                       # the hand TCP (Franka's default F_T_EE)
    else:
        raise ValueError(f"driver {name!r}: no robot model for the live stream (franka or iiwa)")
    hinge = [int(m.jnt_qposadr[j]) for j in range(m.njnt)
             if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE][:7]
    if len(hinge) != 7:
        raise ValueError(f"driver {name!r}: the robot model has {len(hinge)} hinge joints, expected 7")
    if site is not None and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
        site = None
    return FrameTree(m, hinge, site, (0.0, 0.0, 0.0))


class RunStream(_PassThread):
    """The live stream of a driver's run, published by another process.

    start() (before ``driver.run``) starts the publisher process (``python -m mpic.viz.run_live
    --serve``: the Foxglove server and :class:`FoxglovePublisher`) and waits until it serves;
    a small thread of this process then reads the driver's log every 1/``rate`` s and writes
    the completed rows to the process's stdin (a memory copy and a pipe write; all encoding is
    in the other process, which has its own interpreter).  close() (after the run) sends the
    last rows, ends the process and keeps its statistics line (:meth:`stats`).

    driver: a :class:`mpic.drivers.base.Driver` with ``log``, ``dt``, ``kind``, ``controller``
    and ``reference`` once connected; duration [s]: the commanded time (the reference path
    drawn in the scene covers it); host, port (0: a free port, see ``port``).
    """

    def __init__(self, driver, duration: float, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 *, rate: float = 50.0, tf_rate: float = 60.0, quiet: bool = False,
                 robot: str | None = None):
        from mpic.viz.live import check_host
        self._check_rates(rate, tf_rate)
        self.driver, self.duration = driver, float(duration)
        # the robot's name (its model in the scene); the driver may be set after start()
        self.robot = str(robot if robot is not None else getattr(driver, "name", ""))
        self._switch = None
        self.host, self.port = str(host), int(port)
        self.rate, self.tf_rate, self.quiet = float(rate), float(tf_rate), bool(quiet)
        self.warning = check_host(self.host)
        self.proc = None
        self.sent = 0
        self.pass_times = []          # wall time [s] of each pass of this process's thread
        self.error = None
        self._thread = None
        self._header = self._path_sent = False
        self._stats = ""
        self.policy = "normal"        # the feeding thread's scheduling policy

    def start(self) -> "RunStream":
        import subprocess
        import time

        # imported now, not in the feeding thread while the robot runs (mpic.viz.robot loads
        # mujoco: an import holds the interpreter)
        from mpic.viz.robot import bounds_from_limits
        self._bounds_from_limits = bounds_from_limits
        if self.warning:
            print(f"mpic: {self.warning}", file=sys.stderr)
        self.time_offset_ns = time.time_ns()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mpic.viz.run_live", "--serve", self.host, str(self.port),
             self.robot, str(self.time_offset_ns), str(self.tf_rate)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=False)
        line = self.proc.stdout.readline().decode().strip()      # "serving PORT" or "error: ..."
        if not line.startswith("serving "):
            self.proc.wait(timeout=10)
            self.proc = None
            raise RuntimeError(f"--live: cannot serve {self.host}:{self.port}: "
                               f"{line.removeprefix('error: ') or 'the publisher process ended'}")
        self.port = int(line.split()[1])
        if not self.quiet:
            print(f"live: Foxglove WebSocket on ws://{self.host}:{self.port} (Foxglove: Open "
                  "connection > Foxglove WebSocket; 3D panel fixed frame 'world')", flush=True)
        self._start_thread("mpic-live-feed")     # the feeding thread, off the control thread
        return self

    # ------------------------------------------------------------------ this process's side
    def _send(self, kind: bytes, payload: bytes) -> None:
        self.proc.stdin.write(kind + struct.pack("<I", len(payload)) + payload)
        self.proc.stdin.flush()

    def _pass(self, final: bool) -> None:
        drv = self.driver
        log = getattr(drv, "log", None)
        if log is None or not getattr(drv, "dt", None):
            return                    # not connected yet: the log exists once the robot answered
        if not self._header:
            self._share_policy()
            bounds_from_limits = self._bounds_from_limits
            ctrl = getattr(drv, "controller", None)
            bounds = bounds_from_limits(getattr(ctrl, "limits", None)) if drv.kind == "mpic" else []
            self._send(b"H", json.dumps({"columns": list(log.columns), "dt": float(drv.dt),
                                         "bounds": bounds}).encode())
            self._header = True
        # rows before the last are complete (the loop fills row n-1 after next_row()); after
        # the run, all of them
        n = log.n if final else max(0, log.n - 1)
        if n > self.sent and not self._path_sent:
            path = _reference_samples(getattr(drv, "reference", None), self.duration)
            if path is not None:        # thinned by the publisher process
                self._send(b"P", np.ascontiguousarray(path, "<f8").tobytes())
                self._path_sent = True
        if n > self.sent:
            self._send(b"R", np.ascontiguousarray(log.data[self.sent:n], "<f8").tobytes())
            self.sent = n

    def _share_policy(self) -> None:
        """Give this thread the control thread's policy when that is SCHED_FIFO (the driver sets
        it in run(), before its log exists): the thread holds the interpreter for tens of us per
        pass, and at a lower priority the system could preempt it while it holds it, so that the
        control thread would wait for the interpreter that long (priority inversion)."""
        import os
        try:
            tid = threading.main_thread().native_id
            pol = os.sched_getscheduler(tid)
            if pol == os.SCHED_FIFO:
                os.sched_setscheduler(0, pol, os.sched_getparam(tid))
                self.policy = f"SCHED_FIFO {os.sched_getparam(0).sched_priority}"
        except (AttributeError, OSError):
            pass

    def close(self) -> None:
        """Send the last rows, end the publisher process (idempotent)."""
        self._stop_thread()
        if self.proc is not None:
            try:        # closes the publisher's stdin: it publishes what it has and ends
                out = self.proc.communicate(timeout=30)[0]
            except Exception:  # noqa: BLE001 - a hung publisher is ended
                self.proc.kill()
                out = self.proc.communicate()[0]
            self._stats = (out or b"").decode().strip().splitlines()[-1:] or [""]
            self._stats = self._stats[0]
            self.proc = None

    def __enter__(self):
        return self.start() if self.proc is None else self

    def stats(self) -> str:
        """One line: rows published and the pass times of the feeding thread (this process)
        and of the publisher (the other process)."""
        pt = np.asarray(self.pass_times) * 1e3
        feed = (f"; feed pass (this process, {self.policy}) median {np.median(pt):.3f} ms, max "
                f"{pt.max():.3f} ms" if len(pt) else "")
        return (self._stats or f"live: {self.sent} rows sent to the publisher") + feed


def _reference_samples(ref, duration: float):
    """The reference positions over the run every 20 ms (task frame; one vectorised call), None
    before the driver has its reference (the iiwa's starts with commanding)."""
    if ref is None or not hasattr(ref, "sample"):
        return None
    ts = np.arange(0.0, duration + 1e-9, 0.02)
    return np.asarray(ref.sample(ts)[0], float)[:, :3]


def _thin(P, spacing: float = 2e-3):
    """Points of P at least ``spacing`` apart (the path drawn in the scene)."""
    keep = [0]
    for i in range(1, len(P)):
        if np.linalg.norm(P[i] - P[keep[-1]]) > spacing:
            keep.append(i)
    return P[keep]


def _read_exact(f, n: int) -> bytes | None:
    buf = b""
    while len(buf) < n:
        chunk = f.read(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return buf


class _Robot:
    """What robot_frame_tree needs of a driver: its name."""

    def __init__(self, name):
        self.name = name


def serve(host: str, port: int, robot: str, time_offset_ns: int, tf_rate: float) -> int:
    """The publisher process: serve, then publish what arrives on stdin until it closes."""
    import sys
    import time

    import foxglove

    from mpic.viz.foxglove_stream import FoxglovePublisher
    from mpic.viz.live import _Listener
    import signal
    # Ctrl-C in the terminal reaches this process too: the driver stops the robot and then
    # closes this process's stdin, which ends it (after the last rows)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    out = sys.stdout
    try:
        tree = robot_frame_tree(_Robot(robot))
        ctx = foxglove.Context()
        listener = _Listener()
        server = foxglove.start_server(name=f"mpic run --robot {robot}", host=host, port=port,
                                       capabilities=[], context=ctx, server_listener=listener)
    except Exception as e:  # noqa: BLE001 - the server's own message (port in use, ...)
        out.write(f"error: {e}\n")
        out.flush()
        return 2
    out.write(f"serving {server.port}\n")
    out.flush()
    inp = sys.stdin.buffer
    pub = None
    cols = 0
    passes, published, t_last = [], 0, 0.0
    try:
        while True:
            head = _read_exact(inp, 5)
            if head is None:
                break
            kind, size = head[:1], struct.unpack("<I", head[1:])[0]
            payload = _read_exact(inp, size)
            if payload is None:
                break
            w = time.perf_counter()
            if kind == b"H":
                h = json.loads(payload)
                cols = len(h["columns"])
                tf_every = max(1, int(round(1.0 / (h["dt"] * tf_rate))))
                pub = FoxglovePublisher(ctx, tree, h["columns"], bounds=[tuple(b) for b in h["bounds"]],
                                        time_offset_ns=time_offset_ns)
                pub.publish_static(0.0)
            elif kind == b"P" and pub is not None:
                pub.path = _thin(np.frombuffer(payload, "<f8").reshape(-1, 3))
                pub.publish_static(t_last)
            elif kind == b"R" and pub is not None:
                rows = np.frombuffer(payload, "<f8").reshape(-1, cols)
                if listener.resend.is_set():
                    listener.resend.clear()
                    pub.publish_static(t_last)
                pub.publish_rows(rows, tf_every=tf_every)
                published += len(rows)
                t_last = float(rows[-1, 0])
            passes.append(time.perf_counter() - w)
    finally:
        listener.drain()
        server.stop()
    pt = np.asarray(passes) * 1e3
    line = f"live: {published} rows published"
    if len(pt):
        line += (f" in {len(pt)} passes; publisher process pass median {np.median(pt):.2f} ms, "
                 f"max {pt.max():.2f} ms")
    out.write(line + "\n")
    out.flush()
    return 0


def run_with_stream(address, driver, duration: float, out=None, say=print):
    """``driver.run(duration, out)`` with the live stream on ``address`` (``[HOST:]PORT``, None
    or "": 127.0.0.1:8765): (log, stats).  RuntimeError (one line) when the stream cannot start
    (the robot is not touched then)."""
    from mpic.viz.live import parse_address
    try:
        host, port = parse_address(address)
    except ValueError as e:
        raise RuntimeError(str(e)) from None
    stream = RunStream(driver, duration, host, port).start()
    try:
        return driver.run(duration, out)
    finally:
        stream.close()
        say(stream.stats())


if __name__ == "__main__":
    if len(sys.argv) == 7 and sys.argv[1] == "--serve":
        sys.exit(serve(sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5]), float(sys.argv[6])))
    print("usage: python -m mpic.viz.run_live --serve HOST PORT ROBOT TIME_OFFSET_NS TF_RATE "
          "(started by mpic run --live)", file=sys.stderr)
    sys.exit(2)
