"""KUKA LBR iiwa driver: IC or MPIC over FRI (Fast Robot Interface) in joint-torque mode.

Transport (UDP, the robot sends first): the driver binds ``port`` (default 30200) and waits for
the robot's first monitoring datagram.  The session logic is C++ (``mpic._core.fri.FriClient``,
src/fri): decoding, the session states the robot decides, sequence-counter reflection, the
receive multiplier, the answer of each state and the version (``"auto"``: 2.7 when the datagram
is a valid length/CRC-32 frame, else 1.x when it carries monitorData.commandedJointPosition,
else 2.5; or set ``version`` to ``"1"``, ``"2.5"``, ``"2.7"``).
The UDP socket and the per-tick path are C++ as well (``mpic._core.fri.FriLink``,
src/fri/link.cpp and driver_tick.cpp): one call per tick waits (bounded) for the robot's
datagram, decodes it and, in COMMANDING_ACTIVE, runs the wrench, the ArmController step, the
answer's encoding and its sending, and fills a preallocated log record; Python handles the
state changes, the ends of a run and the log rows.  With an F/T sensor or a variable impedance
the step stays on the Python path (``IiwaDriver.step``), the socket in C++.

Who it listens to: the driver locks onto one robot address, ``host`` when given (its IP, any
source port), else the source (IP and port) of the first valid datagram that starts a session
(a non-IDLE state).  Datagrams from any other source are dropped, counted (``foreign``) and
never answered; the network between the controller PC and the robot must be a direct cable or
an isolated segment (docs/iiwa.md).

Per answered datagram (every ``receiveMultiplier``-th, period dt = sendPeriod x multiplier):

1. state: measured joint angles (no joint velocity on FRI: the arm controller estimates q' by
   its filtered derivative, ``velocity_cutoff``, the paper's 50 Hz) and externalTorque; the time
   is the robot's sequence counter since commanding began, so a lost datagram is a time gap (the
   estimate restarts over the real elapsed time);
2. wrench: an F/T sensor when given (``ft``: an object with ``read() -> (6,)``, the wrench the
   tool exerts on the environment, world axes, about the ee point), else the fallback
   f = -(J^T)^+ tau_ext from FRI's externalTorque, with J of the previous step (tau_ext taken as
   the environment's torque on the joints, J^T F_env; f_ext = -F_env), else zero.  An F/T
   reading flagged faulted or stale (the RDT client's ``STATUS``, ``STALE`` or ``NO_DATA``) is
   not used: that tick takes the externalTorque wrench instead (counted, ``ft_fallback``); the
   flags of every tick are logged (``ft_flags``); a sequence ``GAP`` alone (records lost, the
   reading fresh) keeps the reading;
3. the C++ step of :class:`mpic.ArmController`: IC / MPIC, eqs. 1-4 **without G** (the iiwa
   compensates gravity itself, with the load data of the Sunrise application:
   ``robot_adds_gravity``), the iiwa 14 torque limits and a torque-rate limit on the last
   torque sent (zero at the start of commanding);
4. the answer: COMMANDING_ACTIVE: jointPosition (the interpolator set-point, ``position="ipo"``,
   or the measured angles, ``"measured"``) and jointTorque; COMMANDING_WAIT: the set-point and
   zero torques; MONITORING_*: the vendor client's answer (1.x: the position echo; 2.x: the
   header).

End of a run (``RunStats.end``, ``exit_code``):

* 0: the robot ended the session (IDLE, or MONITORING after commanding, safety state normal),
  or ``duration`` of commanding passed (then the driver brakes for ``stop_time`` and stops
  answering: the Sunrise application ends the FRI motion);
* 1: the robot left commanding with a safety stop, or the controller failed;
* 3: no datagram from the robot within ``timeout`` (waiting for the session);
* 4: the robot went silent while commanding (no valid datagram for ``silence``; the line says
  when malformed datagrams were arriving instead);
* 5: the connection quality dropped to POOR while commanding.

A malformed datagram (short, wrong id, bad protobuf, CRC mismatch, NaN, ...) is never answered:
it is counted by kind (``RunStats.quirks["fri"]["errors"]``) and the next steps brake for
``MALFORMED_BRAKE`` (the arm controller's braking command).

The log (CSV or MCAP) has the columns of ``mpic simulate``, ``compute_time`` (receive ->
decode -> step -> encode -> send, [s]), ``fri_state`` and ``fri_quality``; it is kept on every
exit.  Python API: :class:`IiwaDriver`; CLI: ``mpic run --robot iiwa``.
"""
from __future__ import annotations

import math
import os
import socket
import time
from typing import Callable

import numpy as np

from mpic import _core
from mpic.controllers import PAPER_IMPEDANCE, STATUS_BRAKE, make_controller
from mpic.drivers.base import SPIN_SHARE, Driver, RunStats, busy_poll_spin, realtime_setup  # noqa: F401 (SPIN_SHARE re-exported)
from mpic.drivers.base import rt_throttled as _rt_throttled  # noqa: F401 (re-exported)
from mpic.logs.log import COLUMNS, IMPEDANCE_COLUMNS, TASK_COLUMNS, SimLog
from mpic.references import ConstantReference, Reference, ReferenceTable

__all__ = ["IIWA_TORQUE_LIMITS", "MAX_TORQUE_RATE", "DEFAULT_PORT", "IiwaDriver", "EXIT_CODES", "iiwa_arm_model"]

from mpic.drivers.iiwa_model import (DEFAULT_PORT, EXIT_CODES, FRI_COLUMNS, FT_FAULT,  # noqa: F401 (re-exported)
                                     IIWA_TORQUE_LIMITS, MALFORMED_BRAKE, MAX_TORQUE_RATE, QUALITIES,
                                     SESSION_STATES, iiwa_arm_model)

IDLE, MON_WAIT, MON_READY, CMD_WAIT, CMD_ACTIVE = range(5)


class _State:
    """What read_state() hands to step(): views of the FRI client's arrays (no copies)."""
    __slots__ = ("q", "tau_ext", "tau_cmd", "t", "period")

    def __init__(self):
        self.q = self.tau_ext = self.tau_cmd = None
        self.t = self.period = 0.0


class IiwaDriver(Driver):
    """IC / MPIC on a KUKA LBR iiwa over FRI (see the module docstring).

    port, host, version ("auto", "1", "2.5", "2.7"), bind (local address): the FRI link.
    controller: "mpic", "ic", a core controller, or ``fn(dt) -> controller`` (dt is the FRI
    answer period, known after the first datagram); reference: a Reference or
    ``fn(p0) -> Reference`` (default: hold the pose at the start of commanding); horizon,
    impedance, limits: as in the simulation.  ft: F/T sensor object with ``read()`` (e.g.
    :class:`mpic.drivers.rdt.RdtClient`); wrench: "auto" (ft, else externalTorque), "torque",
    "none".  position: "ipo" or "measured" (jointPosition in COMMANDING_ACTIVE).
    ft_frame, tool_mass [kg], tool_com [m, sensor frame]: the F/T sensor frame and the tool it
    carries (defaults: the bundled model's).  The F/T sensor is tared when commanding starts.
    timeout [s]: for the first datagram and between datagrams outside commanding; silence [s]:
    between datagrams while commanding; stop_time [s]: braking after ``duration``.
    rt_priority: SCHED_FIFO priority of the process during run() (0 = off); cpu: pin it to this
    CPU (None: any); lock_memory: mlockall + stack prefault (None: on with rt_priority; see
    :func:`mpic.drivers.base.realtime_setup`); busy_poll [s]: spin on the socket this long around
    each datagram's due time instead of sleeping (0 = off; holds the core up to 2 x busy_poll per
    send period; busy_poll >= the send period: the whole period); warm_up [s]: this long before
    each datagram is due, run the tick's work once on the last datagram into scratch outputs
    (caches and predictors warm when it comes; nothing sent; 0 = off; it spins after the warm-up:
    busy_poll is at least 2 x warm_up).
    arm_settings: fields of mpic.ArmSettings over the driver's own (task files: arm_controller).
    """

    name = "iiwa"

    def __init__(self, port: int = DEFAULT_PORT, host: str | None = None, *, version: str = "auto",
                 bind: str = "0.0.0.0", controller="mpic", reference=None, horizon: int = 5,
                 impedance: dict | None = None, limits=None, model=None, ft=None, wrench: str = "auto",
                 position: str = "ipo", posture=(10.0, 2.0), timeout: float = 10.0, silence: float = 0.25,
                 stop_time: float = 0.3, max_torque_rate: float = MAX_TORQUE_RATE, velocity_cutoff: float = 50.0,
                 log: Callable[[str], None] | None = None, impedance_schedule=None, tank=None,
                 arm_settings: dict | None = None, ft_frame: str = "ft_site", tool_mass: float = 0.15,
                 tool_com=(0.0, 0.0, 0.0313), rt_priority: int = 0, cpu: int | None = None,
                 lock_memory: bool | None = None, busy_poll: float = 0.0, warm_up: float = 0.0):
        if version not in ("auto", "1", "2.5", "2.7"):
            raise ValueError(f"version={version!r}: expected 'auto', '1', '2.5' or '2.7'")
        if not (isinstance(port, int) and 1 <= port <= 65535):
            raise ValueError(f"port={port!r}: expected an integer in 1..65535")
        if wrench not in ("auto", "torque", "none"):
            raise ValueError(f"wrench={wrench!r}: expected 'auto', 'torque' or 'none'")
        if position not in ("ipo", "measured"):
            raise ValueError(f"position={position!r}: expected 'ipo' or 'measured'")
        for nm, v in (("timeout", timeout), ("silence", silence), ("max_torque_rate", max_torque_rate),
                      ("velocity_cutoff", velocity_cutoff)):
            if not float(v) > 0:
                raise ValueError(f"{nm}={v!r}: must be > 0")
        if not float(stop_time) >= 0:
            raise ValueError(f"stop_time={stop_time!r}: must be >= 0 [s]")
        if ft is not None and not callable(getattr(ft, "read", None)):
            raise ValueError(f"ft={ft!r}: needs a read() method returning 6 values")
        self.host_ip = None
        if host is not None:
            try:
                self.host_ip = socket.gethostbyname(host)
            except OSError as e:
                raise ValueError(f"host={host!r}: cannot resolve: {e}") from e
        self.port, self.host, self.version, self.bind = port, host, version, bind
        self.say = log or (lambda s: print(s, flush=True))
        self.ft, self.position = ft, position
        self.wrench_mode = wrench
        self.timeout, self.silence, self.stop_time = float(timeout), float(silence), float(stop_time)
        self.max_torque_rate, self.velocity_cutoff = float(max_torque_rate), float(velocity_cutoff)
        self.kp_posture, self.kd_posture = (float(v) for v in posture)
        self._controller_spec, self._reference_spec = controller, reference
        self.horizon_arg, self.impedance_arg, self.limits_arg = int(horizon), impedance, limits
        self.impedance_schedule, self.tank = impedance_schedule, tank
        self.arm_settings = dict(arm_settings or {})
        self.arm = iiwa_arm_model(model)
        self.rt_priority = int(rt_priority)
        if cpu is not None and not (isinstance(cpu, int) and cpu >= 0):
            raise ValueError(f"cpu={cpu!r}: expected a CPU number >= 0 or None")
        if not 0.0 <= float(busy_poll) <= 5e-3:
            raise ValueError(f"busy_poll={busy_poll!r}: expected 0 <= busy_poll <= 0.005 [s] (the longest send "
                             f"period; from the send period on: the whole period)")
        if not 0.0 <= float(warm_up) < 5e-3:
            raise ValueError(f"warm_up={warm_up!r}: expected 0 <= warm_up < 0.005 [s]")
        self.cpu, self.lock_memory, self.busy_poll = cpu, lock_memory, float(busy_poll)
        self.warm_up = float(warm_up)
        self.profile = 0            # > 0: profile this many C++ ticks (link.profile_data; benchmarks)
        self.ft_frame, self.tool_mass, self.tool_com = ft_frame, float(tool_mass), np.asarray(tool_com, float)
        self.client = _core.fri.FriClient(version, position)
        self.link = None            # the UDP link (C++: mpic._core.fri.FriLink), opened by connect()
        self.peer = None            # the locked robot address (ip, port)
        self.dt = None
        self._stop = False
        self._state = _State()
        self.kind = None
        self.wrench = None

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        """Bind the FRI port and wait for the robot's first valid datagram (TimeoutError after
        ``timeout``); the answer period and the controller are set up from it."""
        try:
            bind_ip = socket.gethostbyname(self.bind)
        except OSError as e:
            raise RuntimeError(f"cannot bind UDP {self.bind}:{self.port}: {e}") from e
        # the socket, the robot-address lock and the per-tick path in C++ (src/fri/link.cpp,
        # driver_tick.cpp); RuntimeError "cannot bind UDP ADDR:PORT: why"
        self.link = link = _core.fri.FriLink(self.client, bind_ip, self.port)
        if self.host_ip is not None:
            link.set_host(self.host_ip)
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                k = self.client.counters
                if k["received"]:
                    raise TimeoutError(
                        f"no valid FRI session datagram within {self.timeout:g} s on UDP port {self.port}: "
                        f"{k['received']} received, {k['malformed']} malformed (last: {self.client.last_error}), "
                        f"{k['received'] - k['malformed']} IDLE (check --fri-version, now {self.version})")
                raise TimeoutError(f"no FRI datagram from {self.host or 'the robot'} on UDP port {self.port} "
                                   f"within {self.timeout:g} s (is the Sunrise application's FRI session "
                                   f"opened towards this PC's address and port?)")
            result = link.receive(left)
            if result is None:
                continue
            if result != "ok":
                continue
            if self.client.session_state == IDLE:
                continue
            src = link.last_source
            link.lock_peer(*src)
            self.peer = src
            break
        if self.host_ip is not None and src[1] != self.port:
            # KUKA's client given a host accepts only source port = its own port (FRI §1)
            self.say(f"warning: the robot sends from port {src[1]}, not {self.port}: accepted, but KUKA's own "
                     f"client given a host (--fri-host) would drop these datagrams")
        period = self.client.sample_time
        mult = max(1, self.client.receive_multiplier)
        if not period > 0:
            raise RuntimeError("the robot reports no sendPeriod (connectionInfo.sendPeriod): cannot set "
                               "the control period")
        self.dt = period * mult
        self._setup_controller()
        self._warm_up()
        if self.wrench == "ft" and hasattr(self.ft, "tare"):
            # tare at rest (monitoring, the robot holds the arm): the reading becomes the tool's
            # modelled weight in the sensor frame
            q = np.array(self.client.measured_position)
            R_s, _ = self.arm.frame_placement(q, self.ft_frame)
            fg = R_s.T @ np.array([0.0, 0.0, -9.81 * self.tool_mass])
            self.ft.tare(rest=-np.r_[fg, np.cross(self.tool_com, fg)])
        self.say(f"FRI {self.client.version} session from {src[0]}:{src[1]}: "
                 f"{SESSION_STATES[self.client.session_state]}, quality {QUALITIES[self.client.quality]}, "
                 f"send period {period * 1e3:g} ms x receive multiplier {mult} -> control period "
                 f"{self.dt * 1e3:g} ms")

    @property
    def foreign(self) -> int:
        """Datagrams from other sources than the robot: dropped, never answered."""
        return 0 if self.link is None else self.link.counters["foreign"]

    @property
    def foreign_sources(self) -> list:
        """The first 16 distinct foreign sources, "ip:port"."""
        return [] if self.link is None else self.link.foreign_sources

    @property
    def send_errors(self) -> int:
        return 0 if self.link is None else self.link.counters["send_errors"]

    @property
    def t_rx(self) -> float:
        """When the last datagram was there [s, time.perf_counter's clock]."""
        return 0.0 if self.link is None else self.link.t_rx

    def read_state(self, timeout: float):
        """The next accepted datagram: 'ok', an error text (malformed, counted), or None on
        timeout."""
        return self.link.receive(timeout)

    def write(self, datagram: bytes) -> None:
        if datagram:
            self.link.send(datagram)      # an error (full buffer, unreachable robot) is counted

    def stop(self) -> None:
        if self.link is not None:
            self.link.close()

    # ------------------------------------------------------------------ setup after connect
    def _setup_controller(self):
        dt = self.dt
        spec = self._controller_spec
        if callable(spec) and not hasattr(spec, "update"):
            spec = spec(dt)
        if isinstance(spec, str):
            if spec not in ("ic", "mpic"):
                raise ValueError(f"controller={spec!r}: expected 'ic' or 'mpic'")
            self.kind = spec
            spec = make_controller(spec, self.impedance_arg or PAPER_IMPEDANCE, dt, self.horizon_arg,
                                   self.limits_arg if spec == "mpic" else None)
        else:
            self.kind = "mpic" if isinstance(spec, _core.MPIC) else "ic"
        self.controller = spec
        if isinstance(spec, _core.MPIC):
            imp, inner = spec.impedance, spec
        elif isinstance(spec, _core.ImpedanceController):
            imp, inner = spec.impedance, None
        else:
            raise ValueError(f"controller={spec!r}: expected 'mpic', 'ic' or a mpic.MPIC")
        self.horizon = int(spec.horizon) if inner is not None else 1
        # time from the robot's sequence counter: a lost datagram is a time gap, and the
        # velocity estimate restarts over the real elapsed time (not one dt)
        kw = dict(robot_adds_gravity=True, max_torque_rate=self.max_torque_rate,
                  velocity_cutoff=self.velocity_cutoff, max_time_gap=1.25 * dt)
        kw.update(self.arm_settings)
        self.arm_controller = _core.ArmController(self.arm, imp, dt=dt, controller=inner, **kw)
        if inner is None and self.limits_arg is not None:   # the IC's task speed filter
            self.arm_controller.task_velocity_limits = (self.limits_arg.velocity_min, self.limits_arg.velocity_max)
        self.variable_impedance = None
        if self.impedance_schedule is not None or self.tank is not None:
            from mpic.schedules import VariableImpedance
            self.variable_impedance = VariableImpedance(self.impedance_schedule, self.tank, imp, dt)
        if self.ft is not None:
            self.wrench = "ft"
            # the tool the sensor carries (the bundled model: sensor housing + probe, one body)
            self.arm_controller.set_ft_sensor(self.ft_frame, self.tool_mass, self.tool_com)
        elif self.wrench_mode == "none":
            self.wrench = "none"
        else:
            self.wrench = "torque"     # FRI externalTorque through the Jacobian (the fallback)

    def _warm_up(self):
        """One step at the current pose and a reset (the first Pinocchio / QP call costs most)."""
        q = np.array(self.client.measured_position)
        R, x = self.arm.frame_placement(q)
        p = np.r_[x, 0.0, 0.0, 0.0]
        self.arm_controller.R_ref = R
        H = self.horizon if self.kind == "mpic" else 1
        P, Z = np.tile(p, (H, 1)), np.zeros((H, 6))
        self.arm_controller.step(0.0, q, np.zeros(7), np.zeros(6), P, Z, Z)
        self.arm_controller.reset()

    def _start_commanding(self):
        """At the first COMMANDING_WAIT (or ACTIVE) datagram: the reference from the pose the
        robot holds."""
        q = np.array(self.client.measured_position)
        R, x = self.arm.frame_placement(q)
        self.arm_controller.R_ref = R
        self.arm_controller.reset()
        if self.kp_posture != 0.0 or self.kd_posture != 0.0:
            self.arm_controller.posture = (q, self.kp_posture, self.kd_posture)
        self.p0 = np.r_[x, 0.0, 0.0, 0.0]
        ref = self._reference_spec
        if ref is None:
            ref = ConstantReference(self.p0)
        elif not isinstance(ref, Reference) and callable(ref):
            ref = ref(self.p0.copy())
        if not isinstance(ref, Reference):
            raise ValueError("reference: expected a mpic.references.Reference or fn(p0) -> Reference")
        self.reference = ref
        self._table = ReferenceTable(ref, self.dt, self.horizon if self.kind == "mpic" else 1)
        self._table.at(0)                       # the first block of reference rows, sampled now
        self.say(f"commanding: {self.kind} from p0 = " + np.array2string(self.p0[:3], precision=4) + " m")

    # ------------------------------------------------------------------ the control step
    def step(self, state: _State, brake: bool = False):
        """One ArmController step at the measured state: the ArmOutput (tau without G)."""
        arm = self.arm_controller
        q = state.q
        f = self._wrench(q, state.tau_ext)
        P, V, A = self._table.at(int(round(state.t / self.dt)))
        vi = self.variable_impedance
        if vi is not None:
            imp_new = vi.update(state.t, f, arm, q, self._zero7, P[0], V[0])
            if imp_new is not None:
                arm.set_impedance(imp_new)
        return arm.step(state.t, q, self._zero7, f, P, V, A, brake=brake, tau_last=state.tau_cmd), f

    def _wrench(self, q, tau_ext):
        src = self.wrench
        if src == "none":
            return self._zero6
        if src == "ft":      # sensor frame, robot on tool -> f_ext (tool weight added back)
            w = np.asarray(self.ft.read(), float).reshape(6)
            flags = int(getattr(self.ft, "flags", 0))
            self.ft_flags = flags
            if not flags & FT_FAULT:
                return self.arm_controller.sensor_wrench(q, w)[0]
            self.ft_fallback += 1       # a faulted / stale sensor: the robot's external torque instead
        # f_ext = -(J^T)^+ tau_ext, with J of the previous step (C++, in place)
        _core.fri.wrench_from_joint_torque(self.arm_controller, tau_ext, self._f)
        return self._f

    # ------------------------------------------------------------------ the loop
    def run(self, duration: float, out: str | os.PathLike | None = None) -> tuple[SimLog, RunStats]:
        """Connect, control ``duration`` seconds of COMMANDING_ACTIVE robot time, stop.
        Returns (log, stats); stats.exit_code and stats.end tell how it ended."""
        if not float(duration) > 0:
            raise ValueError(f"duration={duration!r}: must be > 0 [s]")
        stats = RunStats()
        self.stats = stats
        self.ft_flags = self.ft_fallback = 0
        w0 = time.perf_counter()
        log = None
        restore = realtime_setup(self.rt_priority, self.cpu, self.lock_memory, self.say)
        try:
            try:
                self.connect()
            except TimeoutError as e:
                stats.end, stats.exit_code = str(e), EXIT_CODES["timeout"]
                log = SimLog(0, out, columns=self._columns())
                return log, stats
            stats.wrench = self.wrench
            n_rows = int(math.ceil((duration + self.stop_time) / self.dt)) + 16
            # written when the run ends (every exit path): a flush inside the loop would cost an
            # answer period or more
            log = SimLog(n_rows, out, flush_rows=n_rows + 1, columns=self._columns())
            self.log = log
            self._loop(duration, log, stats)
        except Exception as e:       # noqa: BLE001 - report it; the log is kept
            stats.errors.append(f"{type(e).__name__}: {e}")
            stats.end, stats.exit_code = f"error: {type(e).__name__}: {e}", EXIT_CODES["error"]
        finally:
            self.stop()
            restore()
            stats.wall_time = time.perf_counter() - w0
            if log is not None:
                log.close()
        stats.ok = stats.exit_code == 0
        stats.quirks = {"foreign": self.foreign, "ft_fallback": self.ft_fallback, "foreign_sources": sorted(self.foreign_sources),
                        "fri": dict(self.client.counters), "version": self.client.version,
                        "send_errors": self.send_errors}
        return log, stats

    def _columns(self):
        vi = [] if getattr(self, "variable_impedance", None) is None else list(IMPEDANCE_COLUMNS)
        ft = ["ft_flags"] if self.wrench == "ft" else []
        return COLUMNS + ["compute_time"] + FRI_COLUMNS + ft + vi

    def _loop(self, duration: float, log: SimLog, stats: RunStats) -> None:
        client, st, link = self.client, self._state, self.link
        LS, LQL = log.index["fri_state"], log.index["fri_quality"]
        LFT = log.index.get("ft_flags")
        vi = self.variable_impedance
        if vi is not None:
            i0 = log.index[IMPEDANCE_COLUMNS[0]]
            LVI = slice(i0, i0 + len(IMPEDANCE_COLUMNS))
        self._zero6, self._zero7 = np.zeros(6), np.zeros(7)
        self._zero6.flags.writeable = False
        self._f = np.zeros(6)
        # the log row of a tick is the C++ record (fri.RECORD) in one fancy-index assignment:
        # the task columns of the column map (mpic.logs.columns), then q, dq, tau, compute, state, quality
        idx = lambda sl: list(range(sl.start, sl.stop)) if isinstance(sl, slice) else list(sl)  # noqa: E731
        dst = np.array(list(range(len(TASK_COLUMNS))) + idx(log.Q) + idx(log.DQ) + idx(log.TAU)
                       + [log.index["compute_time"], LS, LQL], dtype=np.intp)
        rec = link.record
        # the whole COMMANDING_ACTIVE tick in C++ (FriLink.tick: receive -> decode -> step ->
        # encode -> send) unless the wrench or the impedance needs Python per tick
        fast = self.wrench in ("torque", "none") and vi is None
        dt = self.dt
        period = client.sample_time if client.sample_time > 0 else dt
        link.configure(self.arm_controller, period, dt, self.wrench if fast else "none", float(STATUS_BRAKE))
        warm = min(self.warm_up, 0.9 * period) if fast else 0.0
        if warm > 0:                # the warm-up ends in the spin: the core does not idle again before the datagram
            link.set_warm_up(warm)
        spin = busy_poll_spin(min(max(self.busy_poll, 2.0 * warm), period), period, self.rt_priority, self.say)
        if spin > 0:
            link.set_busy_poll(spin, period)
        if self.profile:
            link.profile(int(self.profile))
        table = self._table_span = None
        st.q, st.tau_ext = client.measured_position, client.external_torque
        st.tau_cmd = link.tau_sent          # the last torques sent (the rate limit's reference)
        pc, mono = time.perf_counter, time.monotonic
        commanding = False          # reached COMMANDING_WAIT / ACTIVE at least once
        armed = False               # commanding set up and the C++ tick may step by itself
        active_ticks = 0
        t_end_brake = None
        brake_until = 0             # braking after a malformed datagram, up to this tick
        last_rx = mono()
        first = True
        compute_list = stats.compute
        r = 2                       # the first datagram was accepted in connect()
        while True:
            braking = t_end_brake is not None or active_ticks < brake_until
            if first:
                first = False
            else:
                wait = self.silence if commanding else self.timeout
                left = wait - (mono() - last_rx)
                r = link.tick(left, armed, braking) if left > 0 else 0
                if r == 0:
                    if mono() - last_rx >= wait:
                        bad = client.counters["malformed_in_a_row"]
                        why = (f" ({bad} malformed datagrams in a row, last: {client.last_error})" if bad else "")
                        if commanding and bad:
                            stats.end = (f"the robot's datagrams turned malformed: no valid FRI datagram for {wait:g} s "
                                         f"while {SESSION_STATES[client.session_state]}{why}")
                            stats.exit_code = EXIT_CODES["silence"]
                        elif commanding:
                            stats.end = (f"the robot went silent: no valid FRI datagram for {wait:g} s while "
                                         f"{SESSION_STATES[client.session_state]}")
                            stats.exit_code = EXIT_CODES["silence"]
                        else:
                            stats.end = f"no valid FRI datagram for {wait:g} s (waiting for commanding){why}"
                            stats.exit_code = EXIT_CODES["timeout"]
                        return
                    continue
                if r == 1:               # counted by the client; never answered; the steps brake
                    if len(stats.errors) < 20:
                        stats.errors.append(f"malformed datagram: {link.error}")
                    brake_until = active_ticks + max(1, int(round(MALFORMED_BRAKE / dt)))
                    continue
                last_rx = mono()
            if r == 2:                   # a datagram for Python: states, ends, other answers
                s, qual = client.session_state, client.quality
                if client.state_changed:
                    self.say(f"FRI session: {SESSION_STATES[client.previous_state]} -> {SESSION_STATES[s]} "
                             f"(quality {QUALITIES[qual]})")
                if commanding and qual == 0:
                    stats.end = (f"the FRI connection quality dropped to POOR while commanding "
                                 f"({SESSION_STATES[s]})")
                    stats.exit_code = EXIT_CODES["quality"]
                    return
                if s in (CMD_WAIT, CMD_ACTIVE):
                    if not commanding:
                        # the overlay starts: reference from the pose the robot holds now, before the
                        # first COMMANDING_ACTIVE tick (which then costs one step only)
                        self._start_commanding()
                        link.start_commanding()
                        table = self._table
                        self._set_reference(0)
                    commanding = True
                    if not client.torque_mode:
                        stats.end = ("the robot's FRI overlay is not in TORQUE client command mode "
                                     "(ipoData.clientCommandMode); set ClientCommandMode.TORQUE in the Sunrise application")
                        stats.exit_code = EXIT_CODES["error"]
                        return
                    armed = fast
                elif commanding or s == IDLE:
                    safety = client.message.get("robotInfo", {}).get("safetyState", 0)
                    if safety:
                        stats.end = (f"the robot left commanding with a safety stop (safetyState {safety}): "
                                     f"{SESSION_STATES[s]}")
                        stats.exit_code = EXIT_CODES["safety"]
                    else:
                        stats.end = f"the robot ended the session ({SESSION_STATES[s]})"
                        stats.exit_code = EXIT_CODES["ended"]
                    return
                if not client.answer_due:
                    continue
                if s != CMD_ACTIVE:
                    self.write(client.answer(None, None))
                    continue
                # COMMANDING_ACTIVE on this path: the robot's clock (its sequence counter since the
                # first COMMANDING_ACTIVE tick times the send period; a lost datagram advances it)
                t, tick = link.advance_time()
                if not link.covers(tick):
                    self._set_reference(tick)
                if fast:
                    link.step(braking)
                else:
                    st.t = t
                    out, f = self.step(st, brake=braking)
                    self.write(client.answer(out.tau, None))
                    link.record_step(f, pc() - link.t_rx)
            elif r == 4:                 # stepped by C++ up to its reference rows: the next block
                self._set_reference(link.tick_index)
                link.step(braking)
            # ---- a COMMANDING_ACTIVE tick done (r == 3, or above): log it
            compute = rec[61]
            t = rec[0]
            active_ticks += 1
            stats.steps += 1
            stats.robot_time = active_ticks * dt
            row = log.next_row()
            row[dst] = rec
            if LFT is not None:
                row[LFT] = self.ft_flags
            if vi is not None:
                row[LVI] = vi.row
            if compute > stats.max_compute:
                stats.max_compute = compute
            compute_list.append(compute)
            if t_end_brake is None and (self._stop or t + dt > duration + 1e-9):
                t_end_brake = t + self.stop_time
            if t_end_brake is not None and t >= t_end_brake:
                stats.end = (f"{'stop requested' if self._stop else f'duration {duration:g} s reached'}: braked "
                             f"{self.stop_time:g} s, stopped answering (end the FRI motion in the Sunrise application)")
                stats.exit_code = EXIT_CODES["duration"]
                return
            if log.n >= len(log.data):
                stats.end = "log full"
                return

    def _set_reference(self, tick: int) -> None:
        """The C++ tick's reference rows: the ReferenceTable's block from ``tick`` on."""
        P, V, A = self._table.span(tick, self._table.block)
        self.link.set_reference(P, V, A, tick)
