"""Task files: one YAML document describes robot, impedance, controller, limits, reference
path and scene, validated with a pydantic v2 schema.

Public API (used by ``mpic simulate TASK.yaml`` and by the robot drivers, e.g.
``mpic run --robot franka --config TASK.yaml``)::

    task = mpic.tasks.load_task("examples/fr3_circle.yaml")   # TaskConfig, or ConfigError
    task.make_impedance()       # mpic.Impedance (eq. 5: M_v, D_v, K_v)
    task.make_limits(dt)        # mpic.Limits(6) (eq. 25 bounds); dt for jerk -> delta_u
    task.make_controller(dt)    # "ic" (eq. 6) or an mpic.MPIC (eq. 15-25) at period dt
    ref = task.make_reference(p0)   # mpic.references.Reference
    P, V, A = ref.horizon(t, dt, H)  # p_r, p_dot_r, p_ddot_r (H, 6) at t + k dt
    task.make_arm()             # mpic.sim.arm.Arm (MuJoCo plant + Pinocchio model)
    task.make_simulation()      # mpic.sim.Simulation of the whole task
    task.make_impedance_schedule()  # impedance.schedule (mpic.schedules) or None
    task.make_tank()            # mpic.EnergyTank of ``tank`` or None

The reference is a function of time only: ``ref(t)`` gives (p, v, a), ``ref.horizon``
the MPIC horizon.  Every offset in the file (circle centre, waypoints) is relative to
the start pose ``p0`` (6 values: task-frame position [m], orientation error [rad]), and
the reference returns task-frame values (p0 + offset), so a driver passes its own
measured start pose in its own task frame.  Position limits are in the task frame
(``limits.position_frame: task``; simulation: origin on the table top below the home
tool tip, so p0 = (0, 0, 0.05)) or relative to p0 (``position_frame: start``, then
``make_limits(dt, p0)``).

Vectors (limits, ee offsets): 3 values = x y z (the rotational axes unbounded), 6 values
= x y z rx ry rz, a single number = the same for x y z; ``null`` or ``.inf`` = no bound.
Impedance: 6 values (diagonal) or a 6 x 6 symmetric positive definite matrix.

Variable impedance (optional): ``impedance.schedule`` gives the desired impedance over the
run, piecewise in time (``type: time``, ``points`` of {t, mass?, damping?, stiffness?}) or
switched by the contact force (``type: contact``, ``force_threshold``,
``release_threshold``, ``contact: {stiffness, damping, mass}``); omitted values are the
base ones of ``impedance``.  ``tank: {energy, energy_min, energy_max}`` [J] passes each
change through an energy tank (mpic.EnergyTank).

Errors: :func:`load_task` raises :class:`ConfigError` (a ValueError) whose ``problems``
lists one message per problem, all at once, each with its YAML path, e.g.
``limits.velocity_max[2]: must be > 0, got -1``.  The section models (:mod:`mpic.tasks.sections_control`,
:mod:`mpic.tasks.sections_scene`) are the reference of
every key (defaults in the field definitions).
"""
from mpic.tasks.errors import ConfigError  # noqa: F401
from mpic.tasks.builders import TaskBuilders  # noqa: F401
from mpic.tasks.loading import load_task, parse_task  # noqa: F401
from mpic.tasks.sections_control import (ControllerConfig, ImpedanceConfig,
                                         ImpedanceScheduleConfig, ImpedanceValuesConfig,
                                         MPIC_SETTINGS_FIELDS, RobotConfig, SchedulePointConfig,
                                         TankConfig)  # noqa: F401
from mpic.tasks.sections_scene import (ArmControllerConfig, LimitsConfig, ObstacleConfig,
                                       PayloadConfig, PushConfig, ReferenceConfig, SceneConfig,
                                       SensorsConfig, SpeedLimitConfig, arm_settings_fields)  # noqa: F401
from mpic.tasks.task import TaskConfig  # noqa: F401

# The schema is split by concept: errors (ConfigError, messages), fields (value types),
# sections_control / sections_scene (the sections), task (TaskConfig), builders (make_*),
# loading (parse_task, load_task); this module keeps the public names in one place.
__all__ = ["ConfigError", "TaskConfig", "load_task", "parse_task", "RobotConfig", "ImpedanceConfig",
           "ImpedanceScheduleConfig", "SchedulePointConfig", "ImpedanceValuesConfig", "TankConfig",
           "ControllerConfig", "LimitsConfig", "SpeedLimitConfig", "ReferenceConfig", "SceneConfig",
           "ObstacleConfig"]
