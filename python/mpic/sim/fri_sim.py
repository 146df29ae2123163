"""``mpic fri-sim``: the robot side of KUKA FRI, for tests and for trying the iiwa driver
without a robot.  The package's MuJoCo iiwa 14 (``mpic/assets/iiwa14.xml``) behind FRI,
paced in real time, and its F/T sensor served over ATI's RDT.

What it models (the robot controller is closed; these are the simulator's documented policies):

* **Session states.** MONITORING_WAIT -> MONITORING_READY when the quality is >= GOOD ->
  COMMANDING_WAIT ``command_after`` s later (the Sunrise application starting its FRI
  motion) -> COMMANDING_ACTIVE after ``wait_answers`` consecutive on-time answers that carry
  jointPosition and jointTorque -> IDLE after ``duration`` s (then it sends 3 IDLE
  datagrams and ends).  Quality POOR while commanding ends commanding (-> MONITORING_WAIT).
* **Connection quality from the answer timing.** An answer is expected for every
  ``receive_multiplier``-th (N-th) monitoring datagram; the slot of datagram s covers the
  datagrams (s - N, s].  It is on time when a command whose reflected sequence counter lies in
  (s - N, s + N) has arrived within ``late_tolerance`` answer periods (default 1: before the
  next expected-answer datagram is sent), else it counts as missed (a late answer stays
  missed).  The window of N is there because the client counts the datagrams it *received*:
  after one lost datagram its answers reflect another datagram of the same answer period, for
  the rest of the session.  The command applied is the newest answer reflecting a counter
  > (newest expected - N).  Over the last ``quality_window`` (default 100) expected answers:
  <= ``quality_misses`` = (1, 10, 25) missed -> EXCELLENT / GOOD / FAIR, more -> POOR;
  ``poor_after`` (default 10) missed in a row -> POOR at once.  It starts with the window all
  missed.  The robot's real thresholds are not published: these are configurable policy.
* **Torque mode.** ControlMode JOINT_IMPEDANCE with zero stiffness and ClientCommandMode
  TORQUE: gravity is compensated inside (MuJoCo gravity compensation of every body, the
  "load data"), the commanded torque is added; the joint damping of the model stays.  Outside
  COMMANDING_ACTIVE the robot holds the arm (joint PD on the pose held: where the arm was when
  monitoring began or when commanding ended, by a stop or at the session's end).  ipoData.jointPosition
  in commanding is the measured position of that cycle (the interpolator of a zero-stiffness
  overlay follows the arm).
* **Stops** (safetyState SAFETY_STOP_LEVEL_0, commanding ends -> MONITORING_READY, the arm is
  held where it is): a commanded jointPosition more than ``position_tolerance`` rad from the
  measured one; a joint within ``JOINT_LIMIT_MARGIN`` of its range; a joint torque
  (commanded + gravity) beyond the iiwa 14 limit.
* **F/T over RDT** (``ft_port``): the MuJoCo force/torque sensor on ``ft_site`` (the wrench
  the robot exerts on the tool, sensor frame) in counts (``ft_counts`` per N and per N m), one
  record per cycle to the address that sent the start request.
* **Faults**: ``loss`` (probability of dropping each datagram, both directions), ``delay_ms``
  (extra latency of every monitoring datagram), ``corrupt`` (probability of one flipped bit in a
  monitoring datagram), all from ``fault_at`` s on; ``end_at`` (IDLE
  at that time), ``silence_at`` (nothing sent from then on); ``ft_status_at`` (the RDT records
  carry a nonzero status word and saturated counts from then on).

Log (``log``, CSV): ``t, session_state, quality, q1..q7, tau_cmd1..tau_cmd7`` (the torques
received), one row per cycle.
"""
from __future__ import annotations

import csv
import math
import random
import socket
import struct
import time
import zlib
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from mpic import _core
from mpic.assets import IIWA14_XML, TORQUE_LIMITS

__all__ = ["FriSim", "QUALITY_WINDOW", "QUALITY_MISSES", "MISSED_IN_A_ROW", "parse_address"]

fri = _core.fri
IDLE, MON_WAIT, MON_READY, CMD_WAIT, CMD_ACTIVE = range(5)
POOR, FAIR, GOOD, EXCELLENT = range(4)
STATES = ("IDLE", "MONITORING_WAIT", "MONITORING_READY", "COMMANDING_WAIT", "COMMANDING_ACTIVE")
#: quality policy defaults: the window of expected answers judged
QUALITY_WINDOW = 100
#: missed answers of the window -> EXCELLENT / GOOD / FAIR (else POOR)
QUALITY_MISSES = (1, 10, 25)
#: this many missed answers in a row -> POOR at once
MISSED_IN_A_ROW = 10
JOINT_LIMIT_MARGIN = math.radians(1.0)
TORQUE = 3
RDT_HEADER = 0x1234
#: kinds of the ``corrupt`` fault: one flipped bit (2.7: the CRC catches it), a NaN joint angle,
#: a wrong message identifier, the datagram cut in half (2.7 frames re-framed with a valid CRC)
CORRUPT_KINDS = ("bit", "nan", "id", "truncate")


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def parse_address(text: str, default_port: int | None = None) -> tuple[str, int]:
    """'HOST:PORT' or 'HOST' (with default_port) -> (host, port); ValueError naming the text."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, None
    if not host:
        raise ValueError(f"{text!r}: expected HOST:PORT")
    if port is None:
        if default_port is None:
            raise ValueError(f"{text!r}: expected HOST:PORT")
        return host, default_port
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"{text!r}: port {port!r} is not a number") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"{text!r}: port {p} out of range")
    return host, p


@dataclass
class SimStats:
    cycles: int = 0
    sent: int = 0
    answers: int = 0
    on_time: int = 0
    missed: int = 0
    malformed: int = 0
    foreign: int = 0
    stop: str = ""
    end: str = ""
    max_state: int = 0
    overruns: int = 0


class FriSim:
    """The robot side (see the module docstring).  ``run()`` returns SimStats."""

    def __init__(self, client=("127.0.0.1", 30200), bind=("0.0.0.0", 0), version: str = "2.7",
                 period_ms: int = 2, receive_multiplier: int = 1, duration: float = 10.0, log=None,
                 ft_port: int | None = None, ft_counts=(1e6, 1e6), loss: float = 0.0, delay_ms: float = 0.0,
                 end_at: float | None = None, silence_at: float | None = None, command_after: float = 0.2,
                 wait_answers: int = 10, position_tolerance: float = 0.1, seed: int = 0, q0=None,
                 model: str | None = None, fault_at: float = 0.0, late_tolerance: int = 1, rt_priority: int = 0, corrupt: float = 0.0, say=None,
                 quality_window: int = QUALITY_WINDOW, quality_misses=QUALITY_MISSES,
                 poor_after: int = MISSED_IN_A_ROW, bind_fallback: bool = False,
                 ft_status_at: float | None = None, corrupt_kind: str = "bit"):
        if version not in ("1", "1.15", "2.5", "2.7"):
            raise ValueError(f"version={version!r}: expected 1.15, 2.5 or 2.7")
        self.version = "1" if version in ("1", "1.15") else version
        if not (isinstance(period_ms, int) and 1 <= period_ms <= 5):
            raise ValueError(f"period_ms={period_ms!r}: expected an integer 1..5 [ms]")
        if not (isinstance(receive_multiplier, int) and receive_multiplier >= 1):
            raise ValueError(f"receive_multiplier={receive_multiplier!r}: expected an integer >= 1")
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss={loss!r}: expected a probability in [0, 1)")
        if not delay_ms >= 0:
            raise ValueError(f"delay_ms={delay_ms!r}: must be >= 0")
        if not duration > 0:
            raise ValueError(f"duration={duration!r}: must be > 0 [s]")
        if not (isinstance(quality_window, int) and quality_window >= 1):
            raise ValueError(f"quality_window={quality_window!r}: expected an integer >= 1 (answers)")
        qm = tuple(quality_misses)
        if not (len(qm) == 3 and all(isinstance(x, int) and 0 <= x for x in qm) and qm[0] <= qm[1] <= qm[2]):
            raise ValueError(f"quality_misses={quality_misses!r}: expected 3 integers 0 <= E <= G <= F "
                             "(missed answers for EXCELLENT, GOOD, FAIR)")
        if not (isinstance(poor_after, int) and poor_after >= 1):
            raise ValueError(f"poor_after={poor_after!r}: expected an integer >= 1 (missed answers in a row)")
        self.quality_window, self.quality_misses, self.poor_after = quality_window, qm, poor_after
        self.bind_fallback = bool(bind_fallback)
        self.ft_status_at = ft_status_at             # fault: RDT records with a nonzero status from then     # the port was a default: an ephemeral one if taken
        self.client, self.bind = tuple(client), tuple(bind)
        # resolved once here (no name lookup in the loop); answers are accepted from this IP only
        self.client_ip = socket.gethostbyname(self.client[0])
        self.period_ms, self.mult = period_ms, receive_multiplier
        self.period = period_ms * 1e-3
        self.duration, self.log_path, self.ft_port = float(duration), log, ft_port
        self.cpf, self.cpt = (float(c) for c in ft_counts)
        self.loss, self.delay = float(loss), float(delay_ms) * 1e-3
        self.end_at, self.silence_at = end_at, silence_at
        self.fault_at = float(fault_at)
        if not (isinstance(late_tolerance, int) and late_tolerance >= 1):
            raise ValueError(f"late_tolerance={late_tolerance!r}: expected an integer >= 1 (answer periods)")
        self.late_tolerance = late_tolerance
        self.rt_priority = int(rt_priority)
        if not 0.0 <= corrupt < 1.0:
            raise ValueError(f"corrupt={corrupt!r}: expected a probability in [0, 1)")
        self.corrupt = float(corrupt)
        if corrupt_kind not in CORRUPT_KINDS:
            raise ValueError(f"corrupt_kind={corrupt_kind!r}: expected one of {', '.join(CORRUPT_KINDS)}")
        self.corrupt_kind = corrupt_kind
        self.command_after, self.wait_answers = float(command_after), int(wait_answers)
        self.tol = float(position_tolerance)
        self.rng = random.Random(seed)
        self.say = say or (lambda s: print(s, flush=True))
        # model: an MJCF path, or a mujoco.MjSpec (e.g. a scene with a table; not compiled yet)
        spec = model if isinstance(model, mujoco.MjSpec) else mujoco.MjSpec.from_file(str(model or IIWA14_XML))
        for b in spec.bodies:                # gravity compensated inside the robot ("load data")
            b.gravcomp = 1.0
        m = spec.compile()
        if m.nu != 7 or m.njnt < 7:
            raise ValueError("the FRI simulator needs the 7-joint iiwa model with 7 motors")
        self.m, self.d = m, mujoco.MjData(m)
        self.substeps = max(1, int(round(self.period / m.opt.timestep)))
        if q0 is None:
            k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
            q0 = m.key_qpos[k][:7] if k >= 0 else np.zeros(7)
        self.d.qpos[:7] = np.asarray(q0, float)
        mujoco.mj_forward(m, self.d)
        self.lo, self.hi = m.jnt_range[:7, 0].copy(), m.jnt_range[:7, 1].copy()
        self.tau_max = np.asarray(TORQUE_LIMITS, float)
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")
        tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")
        self.ft_adr = (m.sensor_adr[sid], m.sensor_adr[tid]) if sid >= 0 and tid >= 0 else None
        self.stats = SimStats()
        self._refl = 0                      # last command sequenceCounter received
        self._last_answer = (None, False)

    # ------------------------------------------------------------------
    def _hold_torque(self, q_hold):
        d = self.d
        return np.clip(400.0 * (q_hold - d.qpos[:7]) - 40.0 * d.qvel[:7], -self.tau_max, self.tau_max)

    def _gravity(self):
        """The gravity torque the robot compensates (MuJoCo's gravity compensation forces)."""
        return self.d.qfrc_gravcomp[:7].copy()

    def run(self) -> SimStats:
        m, d, st = self.m, self.d, self.stats
        if self.rt_priority:
            import os
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.rt_priority))
            except (AttributeError, OSError, ValueError) as e:
                self.say(f"fri-sim: warning: real-time priority {self.rt_priority} refused: {e}")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(self.bind)
        except OSError as e:
            if not (self.bind_fallback and self.bind[1]):
                sock.close()
                raise
            self.say(f"fri-sim: warning: cannot send from {self.bind[0]}:{self.bind[1]} ({e}; does the client "
                     f"bind all addresses of this host?): an ephemeral port instead, which KUKA's client given "
                     f"a host drops")
            sock.bind((self.bind[0], 0))
        sock.setblocking(False)
        ft_sock = None
        if self.ft_port is not None:
            ft_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            ft_sock.bind((self.bind[0], self.ft_port))
            ft_sock.setblocking(False)
        ft_dest, ft_left, rdt_seq, ft_seq = None, 0, 0, 0
        logf = writer = None
        if self.log_path:
            logf = open(self.log_path, "w", newline="")
            writer = csv.writer(logf)
            writer.writerow(["t", "session_state", "quality"] + [f"q{i}" for i in range(1, 8)]
                            + [f"tau_cmd{i}" for i in range(1, 8)])
        state, quality = MON_WAIT, POOR
        QW, QM, poor_after = self.quality_window, self.quality_misses, self.poor_after
        window = [False] * QW       # True = on time
        wi, missed_row = 0, 0
        seq = 0
        nonidle = 0
        outstanding = deque()           # [sequence counter, deadline cycle, answered] awaited
        last_expected = None
        last_applied = None             # reflected counter of the command in force
        mult = self.mult
        ready_since = None
        wait_ok = 0
        tau_cmd = np.zeros(7)
        q_cmd = None
        q_hold = d.qpos[:7].copy()
        safety = 0
        pending = []                    # delayed datagrams (send_time, bytes)
        idle_sent = 0
        version = self.version
        period = self.period
        t0 = time.perf_counter()
        k = 0
        self.say(f"fri-sim: FRI {version} robot -> {self.client[0]}:{self.client[1]}, send period "
                 f"{self.period_ms} ms, receive multiplier {self.mult}, duration {self.duration:g} s"
                 + (f", RDT on UDP {self.ft_port}" if ft_sock else ""))
        try:
            while True:
                t = k * period
                # ---- pace to the robot's clock
                target = t0 + t
                now = time.perf_counter()
                if now - target > period:
                    # the simulator overran (a loaded machine): no burst of back-to-back cycles,
                    # which would leave the client no time to answer; the wall clock slips
                    t0 += now - target
                    st.overruns += 1
                else:
                    while now < target:
                        if target - now > 4e-4:
                            time.sleep(target - now - 3e-4)
                        now = time.perf_counter()
                # ---- answers that arrived during the last cycle
                while True:
                    try:
                        data, src = sock.recvfrom(2048)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    if src[1] != self.client[1] or src[0] != self.client_ip:
                        st.foreign += 1
                        continue
                    if self.loss and t >= self.fault_at and self.rng.random() < self.loss:
                        continue
                    err, c = fri.decode_command(data, version)
                    if err != "ok":
                        st.malformed += 1
                        continue
                    st.answers += 1
                    self._refl = c["header"]["sequenceCounter"]
                    r = c["header"]["reflectedSequenceCounter"]
                    for e in outstanding:       # the earliest open slot (s - N, s + N) it falls in
                        if not e[2] and ((r - e[0] + mult - 1) & 0xFFFFFFFF) < 2 * mult - 1:
                            e[2] = True
                            break
                    # the newest answer of the current answer period carries the command in force
                    if (last_expected is not None and ((r - last_expected + mult - 1) & 0xFFFFFFFF) < 2 * mult - 1
                            and (last_applied is None or 0 < ((r - last_applied) & 0xFFFFFFFF) < 0x80000000)):
                        last_applied = r
                        cd = c.get("commandData", {})
                        jp, jt = cd.get("jointPosition"), cd.get("jointTorque")
                        q_cmd = np.asarray(jp["value"]) if jp else None
                        if state == CMD_ACTIVE and jt is not None:
                            tau_cmd[:] = jt["value"]
                        self._last_answer = (q_cmd, jt is not None)
                # ---- judge the awaited answers whose deadline has come
                while outstanding and outstanding[0][1] <= k:
                    _, _, answered = outstanding.popleft()
                    window[wi] = answered
                    wi = (wi + 1) % QW
                    missed_row = 0 if answered else missed_row + 1
                    if answered:
                        st.on_time += 1
                    else:
                        st.missed += 1
                    misses = QW - sum(window)
                    quality = (EXCELLENT if misses <= QM[0] else GOOD if misses <= QM[1]
                               else FAIR if misses <= QM[2] else POOR)
                    if missed_row >= poor_after:
                        quality = POOR
                    if state == CMD_WAIT:
                        qa, ta = self._last_answer if answered else (None, False)
                        wait_ok = wait_ok + 1 if (answered and qa is not None and ta) else 0
                # ---- the session
                if state != IDLE:
                    if t >= self.duration or (self.end_at is not None and t >= self.end_at):
                        st.end = "duration" if t >= self.duration else f"session ended at {t:.3f} s (end_at)"
                        # the robot holds the arm where the session ended (not at the pose held
                        # before commanding: pulling it back there was a jump at every end)
                        state, q_hold = IDLE, d.qpos[:7].copy()
                    elif state == MON_WAIT and quality >= GOOD:
                        state, ready_since = MON_READY, t
                    elif state == MON_READY and quality >= GOOD and safety == 0 and t - ready_since >= self.command_after:
                        state, wait_ok = CMD_WAIT, 0
                    elif state == CMD_WAIT and wait_ok >= self.wait_answers:
                        state = CMD_ACTIVE
                    elif state in (CMD_WAIT, CMD_ACTIVE) and quality == POOR:
                        self._stop("connection quality POOR while commanding: commanding ended", t)
                        state, q_hold = MON_WAIT, d.qpos[:7].copy()
                        tau_cmd[:] = 0
                    elif state == MON_READY and quality < GOOD:
                        state = MON_WAIT
                # ---- safety checks while commanding
                if state == CMD_ACTIVE:
                    q = d.qpos[:7]
                    g = self._gravity()
                    reason = None
                    if q_cmd is not None and np.abs(q_cmd - q).max() > self.tol:
                        j = int(np.argmax(np.abs(q_cmd - q)))
                        reason = (f"commanded joint position {j + 1} is {abs(q_cmd[j] - q[j]):.3f} rad from the "
                                  f"measured one (tolerance {self.tol:g} rad)")
                    elif np.any(q < self.lo + JOINT_LIMIT_MARGIN) or np.any(q > self.hi - JOINT_LIMIT_MARGIN):
                        j = int(np.argmax(np.maximum(self.lo + JOINT_LIMIT_MARGIN - q, q - self.hi + JOINT_LIMIT_MARGIN)))
                        reason = f"joint {j + 1} at {q[j]:.3f} rad reached its limit"
                    elif np.any(np.abs(tau_cmd + g) > self.tau_max):
                        j = int(np.argmax(np.abs(tau_cmd + g) - self.tau_max))
                        reason = (f"joint {j + 1} torque {tau_cmd[j] + g[j]:.1f} Nm beyond the limit "
                                  f"{self.tau_max[j]:g} Nm")
                    if reason:
                        self._stop(reason, t)
                        safety, state, q_hold = 1, MON_READY, d.qpos[:7].copy()
                        tau_cmd[:] = 0
                st.max_state = max(st.max_state, state)
                # ---- physics over one period
                if state == CMD_ACTIVE:
                    d.ctrl[:7] = np.clip(tau_cmd, -self.tau_max, self.tau_max)
                for _ in range(self.substeps):
                    if state != CMD_ACTIVE:
                        d.ctrl[:7] = self._hold_torque(q_hold)
                    mujoco.mj_step(m, d)
                # ---- the monitoring datagram
                silent = self.silence_at is not None and t >= self.silence_at
                if state == IDLE:
                    if idle_sent >= 3 or silent:
                        break
                    idle_sent += 1
                msg = self._message(seq, state, quality, safety, tau_cmd)
                payload = fri.encode_monitoring(msg, version)
                if self.corrupt and t >= self.fault_at and self.rng.random() < self.corrupt:
                    payload = self._corrupt(payload, msg)
                if state != IDLE:
                    nonidle += 1
                    if nonidle % self.mult == 0:
                        outstanding.append([seq, k + self.mult * self.late_tolerance, False])
                        last_expected = seq
                seq = (seq + 1) & 0xFFFFFFFF
                if not silent:
                    if self.loss and t >= self.fault_at and self.rng.random() < self.loss:
                        pass
                    elif self.delay > 0 and t >= self.fault_at:
                        pending.append((time.perf_counter() + self.delay, payload))
                    else:
                        sock.sendto(payload, self.client)
                        st.sent += 1
                if pending:
                    now = time.perf_counter()
                    while pending and pending[0][0] <= now:
                        sock.sendto(pending.pop(0)[1], self.client)
                        st.sent += 1
                # ---- RDT
                if ft_sock is not None:
                    while True:
                        try:
                            req, src = ft_sock.recvfrom(64)
                        except (BlockingIOError, InterruptedError, OSError):
                            break
                        if len(req) == 8:
                            hdr, cmd, count = struct.unpack(">HHI", req)
                            if hdr == RDT_HEADER and cmd in (2, 3):
                                ft_dest, ft_left = src, count or -1
                            elif hdr == RDT_HEADER and cmd == 0:
                                ft_dest = None
                    ft_seq += self.substeps
                    if ft_dest is not None and ft_left != 0 and self.ft_adr is not None:
                        fa, ta = self.ft_adr
                        w = np.r_[d.sensordata[fa:fa + 3] * self.cpf, d.sensordata[ta:ta + 3] * self.cpt]
                        rdt_seq += 1
                        status = 0
                        if self.ft_status_at is not None and t >= self.ft_status_at:
                            status, w = 0x00010000, np.full(6, 2e9)   # a faulted box: saturated counts
                        rec = struct.pack(">III6i", rdt_seq & 0xFFFFFFFF, ft_seq & 0xFFFFFFFF, status,
                                          *np.clip(np.round(w), -2**31, 2**31 - 1).astype(np.int64))
                        try:
                            ft_sock.sendto(rec, ft_dest)
                        except OSError:
                            pass
                        if ft_left > 0:
                            ft_left -= 1
                if writer is not None:
                    writer.writerow([f"{t:.4f}", state, quality] + [f"{x:.6f}" for x in d.qpos[:7]]
                                    + [f"{x:.4f}" for x in tau_cmd])
                st.cycles += 1
                k += 1
                if silent and t > self.duration:
                    break
        finally:
            sock.close()
            if ft_sock is not None:
                ft_sock.close()
            if logf is not None:
                logf.close()
        if not st.end:
            st.end = "silence" if self.silence_at is not None else "stopped"
        self.say(f"fri-sim: {st.cycles} cycles, {st.sent} datagrams sent, {st.answers} answers "
                 f"({st.on_time} on time, {st.missed} missed), {st.overruns} overruns, highest state {STATES[st.max_state]}"
                 + (f"; stop: {st.stop}" if st.stop else "") + f"; end: {st.end}")
        return st

    def _corrupt(self, payload: bytes, msg) -> bytes:
        """A malformed datagram of ``corrupt_kind`` made from a valid one."""
        kind = self.corrupt_kind
        if kind == "bit":
            b = bytearray(payload)
            i = self.rng.randrange(len(b))
            b[i] ^= 1 << self.rng.randrange(8)
            return bytes(b)
        framed = self.version == "2.7"
        body = payload[4:-4] if framed else payload
        if kind == "nan":           # the first measured joint angle (an unpacked double) -> NaN
            x = struct.pack("<d", msg["monitorData"]["measuredJointPosition"]["value"][0])
            i = body.find(x)
            body = body[:i] + struct.pack("<d", float("nan")) + body[i + 8:] if i >= 0 else body
        elif kind == "id":          # messageIdentifier 0x245142 -> 0x245143 (same varint length)
            old = bytes([0x08]) + _varint(fri.MONITOR_MESSAGE_ID)
            body = body.replace(old, bytes([0x08]) + _varint(fri.MONITOR_MESSAGE_ID + 1), 1)
        else:                       # truncate: the first half
            if framed:
                return payload[:len(payload) // 2]
            body = body[:len(body) // 2]
        if framed:
            return struct.pack("<I", len(body)) + body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)
        return body

    def _stop(self, reason, t):
        self.stats.stop = f"t={t:.3f} s: {reason}"
        self.say(f"fri-sim: stop at t={t:.3f} s: {reason}")

    @staticmethod
    def _timestamp():
        """sec and nanosec of one reading of the wall clock."""
        ns = time.time_ns()
        return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}

    def _message(self, seq, state, quality, safety, tau_cmd):
        d = self.d
        q = [float(x) for x in d.qpos[:7]]
        g = self._gravity()
        jv = lambda v: {"value": [float(x) for x in v]}          # noqa: E731
        md = {"measuredJointPosition": jv(q), "measuredTorque": jv(tau_cmd + g),
              "commandedTorque": jv(tau_cmd), "externalTorque": jv(d.qfrc_constraint[:7]),
              "timestamp": self._timestamp()}
        if self.version == "1":
            md["commandedJointPosition"] = jv(q)
        msg = {"header": {"messageIdentifier": fri.MONITOR_MESSAGE_ID, "sequenceCounter": seq,
                          "reflectedSequenceCounter": self._refl},
               "robotInfo": {"numberOfJoints": 7, "safetyState": safety, "driveState": [2] * 7,
                             "operationMode": 2, "controlMode": 2},
               "monitorData": md,
               "connectionInfo": {"sessionState": state, "quality": quality, "sendPeriod": self.period_ms,
                                  "receiveMultiplier": self.mult}}
        if state in (CMD_WAIT, CMD_ACTIVE):
            msg["ipoData"] = {"jointPosition": jv(q), "clientCommandMode": TORQUE, "overlayType": 1,
                              "trackingPerformance": 1.0 if state == CMD_ACTIVE else 0.0}
        return msg
