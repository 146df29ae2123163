"""The driver lifecycle and the registry of ``mpic run --robot``.

Every robot driver has the same five phases, whatever its transport:

1. ``connect()``: open the robot's interface (pylibfranka's torque control; the FRI UDP port)
   and wait for the first state;
2. ``read_state()``: the next measured state (blocking on the robot's clock), or None when
   the robot has ended the run;
3. ``step(state)``: the control math, one :class:`mpic.ArmController` step (C++), nothing of
   the transport;
4. ``write(command)``: send the command of that state;
5. ``stop()``: leave the robot in a safe state and close the interface.

:meth:`Driver.run` is the loop over them for a duration, with the log (CSV or MCAP, the
columns of ``mpic simulate`` plus the driver's own) and a :class:`RunStats`.  The math stays
apart from the plumbing: ``step`` sees arrays only.

:data:`DRIVERS` maps ``--robot`` names to ``module:class``; :func:`driver_class` imports one.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field

__all__ = ["DRIVERS", "driver_class", "Driver", "RunStats", "set_realtime_priority", "realtime_setup", "rt_throttled",
           "busy_poll_spin", "SPIN_SHARE"]

#: ``mpic run --robot NAME`` -> the driver class (imported on demand: a driver's own
#: dependencies, e.g. pylibfranka, are needed only when it is picked)
DRIVERS = {
    "franka": "mpic.drivers.franka:FrankaDriver",
    "iiwa": "mpic.drivers.iiwa:IiwaDriver",
}


def driver_class(name: str):
    """The driver class registered as ``name`` (ValueError naming the known ones)."""
    if name not in DRIVERS:
        raise ValueError(f"robot={name!r}: unknown robot (supported: {', '.join(DRIVERS)})")
    mod, _, cls = DRIVERS[name].partition(":")
    return getattr(importlib.import_module(mod), cls)


@dataclass
class RunStats:
    """What one run did.  steps: control steps; robot_time: sum of the state periods [s];
    wall_time [s]; missed: ticks the loop did not see; recoveries; quirks: robot-specific
    checks at start; wrench: the wrench source used; errors: text of every error; ok:
    finished without an unrecovered error; end: why the run ended (one line)."""
    steps: int = 0                  # control steps run
    robot_time: float = 0.0         # [s], the sum of the robot's state periods
    wall_time: float = 0.0          # [s]
    missed: int = 0                 # ticks the loop did not see
    recoveries: int = 0             # automatic error recoveries
    quirks: dict = field(default_factory=dict)
    wrench: str = ""                # the wrench source in use
    errors: list = field(default_factory=list)
    max_compute: float = 0.0        # [s], the longest tick
    compute: list = field(default_factory=list)   # per-tick compute time [s]
    ok: bool = False
    end: str = ""                   # why the run ended
    exit_code: int = 0              # what the CLI returns

    @property
    def rate(self) -> float:
        """Control steps per second of robot time [Hz]."""
        return self.steps / self.robot_time if self.robot_time > 0 else 0.0

    @property
    def realtime_factor(self) -> float:
        """Robot time per wall time (1 = real time)."""
        return self.robot_time / self.wall_time if self.wall_time > 0 else 0.0


def set_realtime_priority(priority: int, say=print):
    """SCHED_FIFO at ``priority`` (1..99) for this process, as a robot loop should run; 0 = leave
    the scheduler alone.  Returns a function that restores the previous policy (a no-op when
    nothing changed); prints one line when the system refuses it."""
    if not priority:
        return lambda: None
    import os
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (AttributeError, OSError, ValueError) as e:
        say(f"warning: real-time priority {priority} (SCHED_FIFO) refused: {e}; running without it")
        return lambda: None

    def restore():
        try:
            os.sched_setscheduler(0, old[0], old[1])
        except OSError:
            pass
    return restore


def realtime_setup(priority: int = 0, cpu: int | None = None, lock_memory: bool | None = None,
                   say=print, stack_bytes: int = 512 * 1024):
    """What a real-time robot loop does before it starts, each part an option:

    * ``priority``: SCHED_FIFO at 1..99 (:func:`set_realtime_priority`; 0 = off);
    * ``cpu``: pin the process to this CPU (``os.sched_setaffinity``; None = any CPU);
    * ``lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)``, no heap trimming or mmap'ed
      allocations (mallopt), ``stack_bytes`` of the stack prefaulted (``mpic._core.fri.lock_memory``):
      no page faults in the loop.  None (default): on exactly when ``priority`` is set.

    Each refusal (no permission, RLIMIT_MEMLOCK, a CPU that does not exist) prints one line and
    the rest goes on.  Returns a function that undoes all of it."""
    import os
    undo = []
    if cpu is not None:
        try:
            old_cpus = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {int(cpu)})
            undo.append(lambda: os.sched_setaffinity(0, old_cpus))
        except (AttributeError, OSError, ValueError) as e:
            say(f"warning: CPU affinity {cpu} refused: {e}; running on any CPU")
    if lock_memory is None:
        lock_memory = bool(priority)
    if lock_memory:
        from mpic import _core
        err = _core.fri.lock_memory(int(stack_bytes))
        if err:
            say(f"warning: mlockall refused: {err}; memory not locked (raise RLIMIT_MEMLOCK, "
                f"e.g. 'ulimit -l unlimited' or limits.conf memlock)")
        undo.append(_core.fri.unlock_memory)
    undo.append(set_realtime_priority(priority, say))

    def restore():
        for f in reversed(undo):
            try:
                f()
            except OSError:
                pass
    return restore


class Driver:
    """The lifecycle every driver implements (see the module docstring)."""

    #: the ``--robot`` name
    name = ""

    def connect(self) -> None:
        raise NotImplementedError

    def read_state(self):
        raise NotImplementedError

    def step(self, state):
        raise NotImplementedError

    def write(self, command) -> None:
        raise NotImplementedError

    def stop(self) -> None:
        raise NotImplementedError

    def request_stop(self, *_):
        """Finish at the next step (signal handler)."""
        self._stop = True


SPIN_SHARE = 0.8   # busy-poll at most this share of the send period under SCHED_FIFO with RT throttling on


def rt_throttled() -> bool:
    """The kernel keeps part of each CPU for normal tasks (kernel.sched_rt_runtime_us != -1)."""
    try:
        with open("/proc/sys/kernel/sched_rt_runtime_us") as f:
            return int(f.read().strip()) >= 0
    except (OSError, ValueError):
        return False


def busy_poll_spin(spin: float, period: float, rt_priority: int, say=print) -> float:
    """The busy-poll spin [s] a driver may use: ``spin``, cut to SPIN_SHARE of the period (with one
    line) under SCHED_FIFO when the kernel's real-time throttling is on. A SCHED_FIFO loop that
    never sleeps is stopped by the kernel for up to 50 ms per second (its 5 % for normal tasks):
    some 25 answers missed at 500 Hz, the robot's connection quality POOR."""
    if spin > SPIN_SHARE * period and rt_priority > 0 and rt_throttled():
        say(f"warning: busy-poll {spin * 1e6:g} us cut to {SPIN_SHARE * period * 1e6:g} us: spinning the whole "
            f"{period * 1e3:g} ms period under SCHED_FIFO, the kernel's real-time throttling "
            f"(kernel.sched_rt_runtime_us != -1) would stop the driver for up to 50 ms a second; the whole "
            f"period needs an isolated CPU and sysctl kernel.sched_rt_runtime_us=-1")
        return SPIN_SHARE * period
    return spin
