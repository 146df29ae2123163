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
    task.make_arm()             # mpic.model.arm.Arm (MuJoCo plant + Pinocchio model)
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
``limits.velocity_max[2]: must be > 0, got -1``.  The schema below is the reference of
every key (defaults in the field definitions).
"""
from __future__ import annotations

import difflib
import math
import os
from pathlib import Path
from typing import Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mpic import paper

__all__ = ["ConfigError", "TaskConfig", "load_task", "parse_task", "RobotConfig", "ImpedanceConfig",
           "ImpedanceScheduleConfig", "SchedulePointConfig", "ImpedanceValuesConfig", "TankConfig",
           "ControllerConfig", "LimitsConfig", "SpeedLimitConfig", "ReferenceConfig", "SceneConfig",
           "ObstacleConfig"]


class ConfigError(ValueError):
    """Invalid task file: ``problems`` = list of "yaml.path: message" strings."""

    def __init__(self, problems, source: str = "task"):
        self.problems = list(problems)
        self.source = source
        n = len(self.problems)
        super().__init__(f"{source}: {n} problem{'s' * (n != 1)}:\n  " + "\n  ".join(self.problems))


class _Problems(ValueError):
    """Several problems found by one validator: list of (sub-path tuple, message)."""

    def __init__(self, items):
        self.items = list(items)
        super().__init__("; ".join(m for _, m in self.items))


def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:g}"
    if isinstance(v, str):
        return repr(v)
    return repr(v) if not isinstance(v, (int, bool)) else str(v)


class _Base(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


# ------------------------------------------------------------------------- vectors
def _vector(v, name_hint=None, sizes=(3, 6)):
    """Scalar -> [v, v, v]; list kept; None kept. Entries None -> inf (caller decides sign)."""
    if v is None:
        return None
    if isinstance(v, bool):
        raise ValueError(f"must be a number or a list of {' or '.join(map(str, sizes))} numbers, "
                         f"got {_fmt(v)}")
    if isinstance(v, (int, float)):
        return [float(v)] * 3
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"must be a number or a list of {' or '.join(map(str, sizes))} numbers, "
                         f"got {_fmt(v)}")
    if len(v) not in sizes:
        raise ValueError(f"must have {' or '.join(map(str, sizes))} values, got {len(v)}")
    return list(v)


def _numbers(v, path=()):
    """Check that every entry is a finite number or None/inf; returns problems."""
    out = []
    for i, x in enumerate(v):
        if x is None:
            continue
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            out.append((path + (i,), f"must be a number or null, got {_fmt(x)}"))
        elif math.isnan(x):
            out.append((path + (i,), "must not be NaN"))
    return out


def _six(v, fill) -> np.ndarray:
    """3 or 6 entries (None = fill) -> (6,) array, rotational axes = fill when 3 given."""
    a = np.full(6, fill, float)
    for i, x in enumerate(v):
        a[i] = fill if x is None else float(x)
    return a


def _matrix_or_vector(name, v, positive=True):
    """6 values or a 6x6 SPD matrix; returns (value as ndarray, problems)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v] * 6
    if not isinstance(v, (list, tuple)):
        return None, [((), f"must be 6 values or a 6x6 matrix, got {_fmt(v)}")]
    if len(v) == 6 and all(isinstance(r, (list, tuple)) for r in v):
        probs = []
        for i, r in enumerate(v):
            if len(r) != 6:
                probs.append(((i,), f"matrix row must have 6 values, got {len(r)}"))
                continue
            for j, x in enumerate(r):
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    probs.append(((i, j), f"must be a finite number, got {_fmt(x)}"))
        if probs:
            return None, probs
        a = np.array(v, float)
        if np.abs(a - a.T).max() > 1e-9 * max(1.0, np.abs(a).max()):
            return None, [((), "matrix must be symmetric")]
        if np.linalg.eigvalsh(a).min() <= 0:
            return None, [((), f"matrix must be positive definite (smallest eigenvalue "
                               f"{np.linalg.eigvalsh(a).min():g})")]
        return a, []
    if len(v) != 6:
        return None, [((), f"must be 6 values (x y z rx ry rz) or a 6x6 matrix, got {len(v)} values")]
    probs = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            probs.append(((i,), f"must be a finite number, got {_fmt(x)}"))
        elif positive and not x > 0:
            probs.append(((i,), f"must be > 0, got {_fmt(x)}"))
    return (None if probs else np.array(v, float)), probs


# ------------------------------------------------------------------------- sections
class RobotConfig(_Base):
    """robot: the arm (built-in name or MJCF/URDF path, relative to the task file)."""
    model: str = "iiwa14"
    ee_frame: Optional[str] = None           # site/body (MJCF) or link (URDF); default per built-in
    ee_offset: Optional[list[float]] = None  # ee point in ee_frame [m]
    home: Any = None                         # keyframe name or n joint angles [rad]
    torque_limits: Optional[list[float]] = None   # [Nm]; default from the file
    friction: Literal["compensated", "keep"] = "compensated"
    controller_model: Optional[str] = None   # URDF/MJCF for the controller (default: model)
    controller_ee_frame: Optional[str] = None
    controller_ee_offset: Optional[list[float]] = None
    # URDF: directories searched first for package:// URIs (relative to the task file), then
    # ROS_PACKAGE_PATH and AMENT_PREFIX_PATH/share (mpic.model.urdf)
    package_dirs: list[str] = []
    collision: Literal["mesh", "none"] = "mesh"   # none: no collision geometry (no contacts)

    @model_validator(mode="after")
    def _check(self, info):
        from mpic.assets import BUILTIN_ARMS
        base = (info.context or {}).get("base_dir")
        probs = []
        for key in ("model", "controller_model"):
            v = getattr(self, key)
            if v is None or (key == "model" and v in BUILTIN_ARMS):
                continue
            p = Path(v).expanduser()
            if not p.is_absolute() and base is not None:
                p = Path(base) / p
            if not p.is_file():
                hint = f" (built-in names: {', '.join(BUILTIN_ARMS)})" if key == "model" else ""
                probs.append(((key,), f"no such file {str(p)!r}{hint}"))
            elif p.suffix.lower() not in (".xml", ".mjcf", ".urdf"):
                probs.append(((key,), f"expected an MJCF (.xml) or URDF (.urdf) file, got {v!r}"))
        for key in ("ee_offset", "controller_ee_offset"):
            v = getattr(self, key)
            if v is not None and len(v) != 3:
                probs.append(((key,), f"must have 3 values [m], got {len(v)}"))
        if self.controller_model is not None and self.controller_ee_frame is None:
            probs.append((("controller_ee_frame",), "required with controller_model"))
        if self.torque_limits is not None:
            for i, t in enumerate(self.torque_limits):
                if not t > 0:
                    probs.append((("torque_limits", i), f"must be > 0, got {_fmt(t)}"))
        h = self.home
        if h is not None and not isinstance(h, str):
            if not isinstance(h, list):
                probs.append((("home",), f"must be a keyframe name or a list of joint angles, got {_fmt(h)}"))
            else:
                for i, x in enumerate(h):
                    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                        probs.append((("home", i), f"must be a finite number [rad], got {_fmt(x)}"))
        if probs:
            raise _Problems(probs)
        return self


_IMP_KEYS = ("mass", "damping", "stiffness")


def _impedance_problems(obj, need_one: bool) -> list:
    """Problems of the optional mass / damping / stiffness of obj (None = not given)."""
    probs = []
    for k in _IMP_KEYS:
        v = getattr(obj, k)
        if v is not None:
            probs += [((k,) + sub, m) for sub, m in _matrix_or_vector(k, v)[1]]
    if need_one and all(getattr(obj, k) is None for k in _IMP_KEYS):
        probs.append(((), "must give at least one of mass, damping, stiffness"))
    return probs


class ImpedanceValuesConfig(_Base):
    """impedance.schedule.contact: the impedance in contact; each of mass, damping,
    stiffness as in ``impedance`` (omitted = the base value of ``impedance``)."""
    mass: Any = None
    damping: Any = None
    stiffness: Any = None

    @model_validator(mode="after")
    def _check(self):
        probs = _impedance_problems(self, need_one=True)
        if probs:
            raise _Problems(probs)
        return self

    def arrays(self, base: dict) -> dict:
        """{"mass", "damping", "stiffness"} arrays, the omitted ones from ``base``."""
        return {k: base[k] if getattr(self, k) is None else _matrix_or_vector(k, getattr(self, k))[0]
                for k in _IMP_KEYS}


class SchedulePointConfig(ImpedanceValuesConfig):
    """impedance.schedule.points[i]: the impedance from time t [s] on."""
    t: float = Field(ge=0, allow_inf_nan=False)


class ImpedanceScheduleConfig(_Base):
    """impedance.schedule: the desired impedance over the run (mpic.schedules).

    ``type: time``: piecewise in time, ``points`` = [{t, mass?, damping?, stiffness?}, ...]
    with t strictly increasing; ``interpolation: constant`` holds each point's impedance
    until the next point, ``linear`` ramps from the previous point (the base impedance at
    t = 0) to each point, reaching it at its t.  ``type: contact``: the ``contact``
    impedance while the contact force norm |f_xyz| exceeds ``force_threshold`` [N], the
    base again once it falls below ``release_threshold`` [N] (<= force_threshold;
    default: force_threshold)."""
    type: Literal["time", "contact"]
    # time
    interpolation: Literal["constant", "linear"] = "constant"
    points: Optional[list[SchedulePointConfig]] = None
    # contact
    force_threshold: Optional[float] = Field(None, gt=0, allow_inf_nan=False)      # [N]
    release_threshold: Optional[float] = Field(None, ge=0, allow_inf_nan=False)    # [N]
    contact: Optional[ImpedanceValuesConfig] = None

    @model_validator(mode="after")
    def _check(self):
        probs = []
        given = self.model_fields_set
        if self.type == "time":
            if self.points is None:
                probs.append((("points",), "required for type time"))
            elif not self.points:
                probs.append((("points",), "needs at least one point"))
            else:
                for i in range(1, len(self.points)):
                    a, b = self.points[i - 1].t, self.points[i].t
                    if not b > a:
                        probs.append((("points", i, "t"), f"must be > points[{i - 1}].t ({_fmt(a)} s): "
                                                          f"times strictly increasing, got {_fmt(b)}"))
        else:
            for k in ("force_threshold", "contact"):
                if getattr(self, k) is None:
                    probs.append(((k,), "required for type contact"))
            th, rel = self.force_threshold, self.release_threshold
            if th is not None and rel is not None and rel > th:
                probs.append((("release_threshold",), f"must be <= force_threshold ({_fmt(th)} N), "
                                                      f"got {_fmt(rel)}"))
        own = {"time": ("interpolation", "points"),
               "contact": ("force_threshold", "release_threshold", "contact")}
        for kind, keys in own.items():
            if kind != self.type:
                for k in keys:
                    if k in given:
                        probs.append(((k,), f"only for type {kind} (type is {self.type})"))
        if probs:
            raise _Problems(probs)
        return self


class ImpedanceConfig(_Base):
    """impedance (eq. 5): 6 values (diagonal, x y z rx ry rz) or 6x6 SPD matrices; with
    ``schedule`` these are the base impedance (at t = 0, and out of contact)."""
    mass: Any = Field(default_factory=lambda: list(paper.MASS))          # mpic.paper
    damping: Any = Field(default_factory=lambda: list(paper.DAMPING))
    stiffness: Any = Field(default_factory=lambda: list(paper.STIFFNESS))
    schedule: Optional[ImpedanceScheduleConfig] = None

    @model_validator(mode="after")
    def _check(self):
        probs = []
        for k in _IMP_KEYS:
            a, p = _matrix_or_vector(k, getattr(self, k))
            probs += [((k,) + sub, m) for sub, m in p]
        if probs:
            raise _Problems(probs)
        return self

    def arrays(self) -> dict:
        """{"mass", "damping", "stiffness"} as (6,) or (6, 6) arrays."""
        return {k: _matrix_or_vector(k, getattr(self, k))[0] for k in _IMP_KEYS}


class TankConfig(_Base):
    """tank: the energy tank that keeps impedance changes passive (mpic.EnergyTank): initial
    ``energy``, floor ``energy_min`` and cap ``energy_max`` [J] (omitted or .inf = no cap)."""
    energy: float = Field(ge=0, allow_inf_nan=False)         # [J]
    energy_min: float = Field(ge=0, allow_inf_nan=False)     # [J]
    energy_max: Optional[float] = None                       # [J]; None = inf

    @field_validator("energy_max")
    @classmethod
    def _emax(cls, v):
        if v is not None and math.isnan(v):
            raise ValueError("must not be NaN")
        return v

    @model_validator(mode="after")
    def _check(self):
        probs = []
        e, lo = self.energy, self.energy_min
        hi = math.inf if self.energy_max is None else self.energy_max
        if lo > e:
            probs.append((("energy_min",), f"must be <= energy ({_fmt(e)} J), got {_fmt(lo)}"))
        if hi < e:
            probs.append((("energy_max",), f"must be >= energy ({_fmt(e)} J), got {_fmt(hi)}"))
        if probs:
            raise _Problems(probs)
        return self

    @property
    def cap(self) -> float:
        """energy_max [J] (inf when omitted)."""
        return math.inf if self.energy_max is None else float(self.energy_max)


def _cpp_value(key, v):
    """A task file's value of MpicSettings field `key` as the binding takes it (the factorization's
    name as its enum value)."""
    if key == "factorization" and isinstance(v, str):
        from mpic import _core
        return getattr(_core.QpFactorization, v.upper())
    return v


#: the mpic.MpicSettings fields a task file sets under ``controller`` (dt is 1 / rate)
MPIC_SETTINGS_FIELDS = ("horizon", "weight", "backend", "max_iterations", "soft_penalty_linear",
                        "soft_penalty_quadratic", "max_abs_input", "lookahead_steps", "decouple",
                        "factorization", "max_force_jump", "force_jump_hold", "max_time_gap", "max_solve_time",
                        "time_check_interval", "force_feedthrough", "soft_speed_first")


class ControllerConfig(_Base):
    """controller: IC (eq. 6) or MPIC (eq. 23) at ``rate``, and any field of
    :class:`mpic.MpicSettings` (listed in MPIC_SETTINGS_FIELDS). A field left out takes the C++
    default, read from ``mpic.MpicSettings()``, so that every default is defined once, in C++;
    its range is checked by ``MpicSettings.validate`` (C++) too."""
    type: Literal["ic", "mpic"] = "mpic"
    rate: Optional[float] = Field(None, gt=0)    # [Hz]; default 1 / MpicSettings().dt
    horizon: Optional[int] = None                # H (eq. 15)
    weight: Any = None                           # R of the QP: null (I), a number, 6 values or 6x6
    backend: Optional[Literal["dual_active_set", "qpoases"]] = None
    max_iterations: Optional[int] = None         # 0 = auto
    soft_penalty_linear: Optional[float] = None
    soft_penalty_quadratic: Optional[float] = None
    max_abs_input: Optional[float] = None
    lookahead_steps: Optional[int] = None        # -1 = auto
    decouple: Optional[int] = None               # -1 = auto, 0 = off, 1 = required
    factorization: Optional[Literal["null_space", "range_space"]] = None  # the QP solver's (same solution)
    max_force_jump: Optional[float] = None       # [N]; .inf = off
    force_jump_hold: Optional[int] = None
    max_time_gap: Optional[float] = None         # [s]; 0 = auto
    max_solve_time: Optional[float] = None       # time budget of one update [s]; .inf = none
    time_check_interval: Optional[int] = None
    force_feedthrough: Optional[bool] = None     # the Δu box passes the answer to a force change (eq. 6)
    soft_speed_first: Optional[bool] = None      # soft speed rows kept whenever they can be (theory 8.1)

    @field_validator("weight")
    @classmethod
    def _weight(cls, v):
        if v is None:
            return v
        a, p = _matrix_or_vector("weight", v)
        if p:
            raise _Problems(p)
        return v

    @field_validator(*[k for k in MPIC_SETTINGS_FIELDS if k != "weight"])
    @classmethod
    def _cpp_range(cls, v, info):
        """The C++ range check of the one field (MpicSettings.validate), so that a bad value is
        reported beside the problems of other fields."""
        if v is None:
            return v
        from mpic import _core
        s, key = _core.MpicSettings(), info.field_name
        try:
            setattr(s, key, _cpp_value(key, v))
            s.validate()
        except (TypeError, ValueError) as e:
            msg = str(e)
            raise ValueError(msg[len(key) + 2:] if msg.startswith(key + ": ") else msg) from None
        return v

    @model_validator(mode="after")
    def _defaults_from_cpp(self):
        from mpic import _core
        d = _core.MpicSettings()
        if self.rate is None:
            self.rate = 1.0 / d.dt
        for k in MPIC_SETTINGS_FIELDS:
            if getattr(self, k) is None and k != "weight":
                v = getattr(d, k)
                setattr(self, k, v.name.lower() if k in ("backend", "factorization") else v)
        try:
            self.settings(1.0 / self.rate).validate()
        except ValueError as e:
            key, _, msg = str(e).partition(": ")
            path = (key,) if key in MPIC_SETTINGS_FIELDS else ()
            raise _Problems([(path, msg if path else str(e))]) from None
        return self

    def settings(self, dt: float):
        """The mpic.MpicSettings of this section at period dt [s]."""
        from mpic import _core
        s = _core.MpicSettings()
        s.dt = float(dt)
        for k in MPIC_SETTINGS_FIELDS:
            v = getattr(self, k)
            if k == "weight":
                s.weight = None if v is None else _matrix_or_vector("weight", v)[0]
            elif v is not None:
                setattr(s, k, _cpp_value(k, v))
        return s


class SpeedLimitConfig(_Base):
    """limits.speed_limit: a preset of :mod:`mpic.safety` as a speed polytope (+ force)."""
    preset: str                                  # "reduced" (ISO 10218) or an ISO/TS 15066 body region
    payload: float = Field(0.0, ge=0)            # [kg]
    robot_mass: Optional[float] = Field(None, gt=0)   # moving mass [kg] (default: the iiwa 14's)
    transient: bool = True
    n_faces: int = Field(12, ge=4)
    plane: Literal["xyz", "xy", "xz", "yz"] = "xyz"

    @field_validator("preset")
    @classmethod
    def _preset(cls, v):
        from mpic import safety
        names = ["reduced"] + list(safety.BODY_REGIONS) + list(safety.REGION_ALIASES)
        if v not in names:
            close = difflib.get_close_matches(v, names, 1)
            raise ValueError(f"unknown preset {v!r}" + (f" (did you mean {close[0]!r}?)" if close
                                                         else f" (one of: {', '.join(names)})"))
        return v


_LIMIT_VECTORS = ("position_min", "position_max", "velocity_min", "velocity_max",
                  "acceleration_min", "acceleration_max", "delta_u_min", "delta_u_max",
                  "jerk_min", "jerk_max", "force_max")


class LimitsConfig(_Base):
    """limits (eq. 25), fields of mpic.Limits; units m, m/s, m/s^2, m/s^2 per step (delta_u),
    m/s^3 (jerk, turned into delta_u with the control period), N (force_max)."""
    position_min: Any = None        # [m, rad], eq. 25 on p
    position_max: Any = None
    velocity_min: Any = None        # [m/s, rad/s], on p_dot
    velocity_max: Any = None
    acceleration_min: Any = None    # [m/s^2, rad/s^2], on u
    acceleration_max: Any = None
    delta_u_min: Any = None         # [m/s^2 per step], on the input rate
    delta_u_max: Any = None
    jerk_min: Any = None            # [m/s^3], becomes the delta_u box with the period
    jerk_max: Any = None
    force_max: Any = None           # [N], on |K_v (p_r - p)| per axis (reference shaping)
    soft_position: bool = True
    soft_velocity: bool = True
    position_frame: Literal["task", "start"] = "task"
    speed_limit: Optional[SpeedLimitConfig] = None

    @field_validator(*_LIMIT_VECTORS, mode="before")
    @classmethod
    def _vec(cls, v):
        return _vector(v)

    @model_validator(mode="after")
    def _check(self):
        probs = []
        for k in _LIMIT_VECTORS:
            v = getattr(self, k)
            if v is not None:
                probs += _numbers(v, (k,))
        if probs:
            raise _Problems(probs)
        for k in _LIMIT_VECTORS:
            v = getattr(self, k)
            if v is None or k.startswith("position"):
                continue
            for i, x in enumerate(v):
                if x is None:
                    continue
                if (k.endswith("_max") and not x > 0) or (k.endswith("_min") and not x < 0):
                    probs.append(((k, i), f"must be {'>' if k.endswith('_max') else '<'} 0, got {_fmt(x)}"))
        lo, hi = self.position_min, self.position_max
        if lo is not None and hi is not None:
            if len(lo) != len(hi):
                probs.append((("position_max",), f"must have as many values as position_min "
                                                  f"({len(lo)}), got {len(hi)}"))
            else:
                for i, (a, b) in enumerate(zip(lo, hi)):
                    if a is not None and b is not None and not a < b:
                        probs.append((("position_min", i), f"must be < position_max[{i}], got "
                                                           f"{_fmt(a)} >= {_fmt(b)}"))
        for a, b in (("delta_u_min", "jerk_min"), ("delta_u_max", "jerk_max")):
            if getattr(self, a) is not None and getattr(self, b) is not None:
                probs.append(((b,), f"give either {a} or {b}, not both"))
        if probs:
            raise _Problems(probs)
        return self


_PLANES = ("xy", "yz", "xz", "zx", "yx", "zy")
_CIRCLE_KEYS = ("radius", "period", "plane", "center", "ramp", "turns", "approach")
_WAYPOINT_KEYS = ("points", "durations")


class ReferenceConfig(_Base):
    """reference: ``hold`` (p0), ``circle`` or ``waypoints`` (minimum-jerk segments), all
    relative to the start pose p0, starting at ``start`` [s]."""
    type: Literal["hold", "circle", "waypoints"] = "hold"
    start: float = Field(0.0, ge=0)
    # circle
    radius: Optional[float] = Field(None, gt=0)          # [m]
    period: Optional[float] = Field(None, gt=0)          # [s] per turn at full speed
    plane: Literal[_PLANES] = "xy"                       # noqa: F821
    center: Optional[list[float]] = None                 # relative to p0 [m]; default: p0 on the circle
    ramp: float = Field(1.0, ge=0)                       # speed ramp up/down [s]
    turns: Optional[float] = Field(None, gt=0)           # None = for ever
    approach: float = Field(1.0, gt=0)                   # move to the circle when center is given [s]
    # waypoints
    points: Optional[list[list[float]]] = None           # (k, 3 or 6) offsets from p0
    durations: Optional[list[float]] = None              # (k,) segment times [s]

    @model_validator(mode="after")
    def _check(self):
        probs = []
        given = self.model_fields_set
        if self.type == "circle":
            for k in ("radius", "period"):
                if getattr(self, k) is None:
                    probs.append(((k,), "required for type circle"))
            if self.center is not None and len(self.center) != 3:
                probs.append((("center",), f"must have 3 values [m], got {len(self.center)}"))
        if self.type == "waypoints":
            if self.points is None:
                probs.append((("points",), "required for type waypoints"))
            if self.durations is None:
                probs.append((("durations",), "required for type waypoints"))
            if self.points is not None:
                if not self.points:
                    probs.append((("points",), "needs at least one point"))
                for i, p in enumerate(self.points):
                    if len(p) not in (3, 6):
                        probs.append((("points", i), f"must have 3 or 6 values, got {len(p)}"))
            if self.durations is not None:
                for i, d in enumerate(self.durations):
                    if not d > 0:
                        probs.append((("durations", i), f"must be > 0 [s], got {_fmt(d)}"))
                if self.points is not None and len(self.durations) != len(self.points):
                    probs.append((("durations",), f"must have one value per point "
                                                  f"({len(self.points)}), got {len(self.durations)}"))
        own = {"circle": _CIRCLE_KEYS, "waypoints": _WAYPOINT_KEYS, "hold": ()}[self.type]
        for k in _CIRCLE_KEYS + _WAYPOINT_KEYS:
            if k in given and k not in own:
                kind = "circle" if k in _CIRCLE_KEYS else "waypoints"
                probs.append(((k,), f"only for type {kind} (type is {self.type})"))
        if probs:
            raise _Problems(probs)
        return self


class ObstacleConfig(_Base):
    """scene.obstacle: a box resting on the table; center (x, y) in the task frame [m]."""
    center: list[float] = Field(default_factory=lambda: [0.0, 0.12])
    half_size: list[float] = Field(default_factory=lambda: [0.10, 0.015, 0.03])
    yaw: float = 0.0
    friction: float = Field(0.0, ge=0)   # of the tool on it (mpic.sim.scene.OBSTACLE_FRICTION)

    @model_validator(mode="after")
    def _check(self):
        probs = []
        if len(self.center) != 2:
            probs.append((("center",), f"must have 2 values (x, y) [m], got {len(self.center)}"))
        if len(self.half_size) != 3:
            probs.append((("half_size",), f"must have 3 values [m], got {len(self.half_size)}"))
        for i, h in enumerate(self.half_size):
            if not h > 0:
                probs.append((("half_size", i), f"must be > 0, got {_fmt(h)}"))
        if probs:
            raise _Problems(probs)
        return self


class PayloadConfig(_Base):
    """scene.payload: an unknown payload on the tool, i.e. a payload error. The simulated
    plant carries it (a 2 cm solid sphere, no contacts); the controller's model and the F/T
    tool calibration do not, so its weight and inertia reach the impedance law as an external
    force (a sag of m g / K_z at rest)."""
    mass: float = Field(0.0, ge=0)                          # [kg]
    com: list = Field(default_factory=lambda: [0.0, 0.0, 0.0])   # F/T sensor frame [m]

    @field_validator("com")
    @classmethod
    def _com(cls, v):
        if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in v):
            raise ValueError(f"must be 3 finite numbers [m], got {_fmt(v)}")
        return [float(x) for x in v]


class SceneConfig(_Base):
    """scene: table (top = task xy plane), optional obstacle, physics step, and an unknown
    payload on the tool (a payload error)."""
    table: bool = True
    table_height: Optional[float] = None        # world z [m]; default: hover below the home ee
    hover: float = Field(0.05, ge=0)            # home ee height above the table [m] (not iiwa14)
    obstacle: Optional[ObstacleConfig] = None
    timestep: float = Field(0.001, gt=0, le=0.001)
    friction: float = Field(0.1, ge=0)
    payload: PayloadConfig = Field(default_factory=PayloadConfig)

    @model_validator(mode="after")
    def _check(self):
        if self.obstacle is not None and not self.table:
            raise _Problems([(("obstacle",), "needs table: true (the box rests on the table)")])
        return self


def arm_settings_fields() -> tuple:
    """The mpic.ArmSettings fields a task file sets under ``arm_controller`` (dt is 1 / rate)."""
    from mpic import _core
    s = _core.ArmSettings()
    return tuple(k for k in dir(s) if not k.startswith("_") and k not in ("validate", "dt")
                 and not callable(getattr(s, k)))


class ArmControllerConfig(BaseModel):
    """arm_controller: any field of :class:`mpic.ArmSettings` (the C++ arm controller's
    settings: pseudo-inverse damping, friction compensation, output low-pass and rate limit,
    braking, ...). A field left out keeps the value the simulation (or driver) chooses, whose
    own default is the C++ one; each value is range-checked by ``ArmSettings.validate`` (C++)."""
    model_config = ConfigDict(extra="allow")

    @model_validator(mode="after")
    def _check(self):
        from mpic import _core
        fields = arm_settings_fields()
        probs = []
        for k, v in (self.model_extra or {}).items():
            if k not in fields:
                near = difflib.get_close_matches(k, fields, n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                probs.append(((k,), f"unknown arm controller setting{hint}; the fields of mpic.ArmSettings: "
                                    + ", ".join(fields)))
                continue
            st = _core.ArmSettings()
            cur = getattr(st, k)
            if isinstance(v, bool) != isinstance(cur, bool) or not isinstance(v, (int, float)):
                probs.append(((k,), f"must be {'true or false' if isinstance(cur, bool) else 'a number'}, "
                                    f"got {_fmt(v)}"))
                continue
            try:
                setattr(st, k, bool(v) if isinstance(cur, bool) else float(v))
                st.validate()
            except (TypeError, ValueError) as e:
                msg = str(e)
                probs.append(((k,), msg.split(": ", 1)[1] if ": " in msg else msg))
        if probs:
            raise _Problems(probs)
        return self

    def overrides(self) -> dict:
        """{field: value} of the fields the file sets."""
        return dict(self.model_extra or {})


class SensorsConfig(_Base):
    """sensors: the simulated sensor model (mpic.sim.sensors.RobotSensors); the defaults are
    the paper-like setup (50 Hz filtered velocity, raw F/T wrench, ATI Mini40 noise)."""
    velocity_cutoff_hz: float = Field(50.0, gt=0)            # joint velocity filter [Hz]
    force_cutoff_hz: Optional[float] = Field(None, gt=0)     # F/T low-pass [Hz]; null = raw
    ft_fresh: bool = False                                   # F/T sample age 0 (default: 1 physics step)
    ft_noise_force: float = Field(0.01, ge=0)                # F/T noise std [N]
    ft_noise_torque: float = Field(2.5e-4, ge=0)             # F/T noise std [N m]
    ft_bias: Optional[list] = None                           # 6 values [N, N m]; null = random (seeded)

    @field_validator("ft_bias")
    @classmethod
    def _bias(cls, v):
        if v is None:
            return v
        if not isinstance(v, (list, tuple)) or len(v) != 6 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in v):
            raise ValueError(f"must be 6 finite numbers [N, N m], got {_fmt(v)}")
        return [float(x) for x in v]

    def kwargs(self) -> dict:
        kw = dict(cutoff_hz=self.velocity_cutoff_hz, force_cutoff_hz=self.force_cutoff_hz,
                  ft_fresh=self.ft_fresh, ft_noise_std=(self.ft_noise_force, self.ft_noise_torque))
        if self.ft_bias is not None:
            kw["ft_bias"] = np.asarray(self.ft_bias, float)
        return kw


class PushConfig(_Base):
    """push: a simulated hand pushing the tool (mpic.sim.HandPush)."""
    t0: float = Field(..., ge=0)                  # start [s]
    duration: float = Field(0.5, gt=0)            # [s]
    force: float = Field(40.0, ge=0)              # [N]
    direction: list = Field(default_factory=lambda: [1.0, 0.0, 0.0])   # world axes
    body: Optional[str] = None                    # MuJoCo body pushed (default the tool), e.g. a link

    @field_validator("direction")
    @classmethod
    def _dir(cls, v):
        if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in v) \
                or not any(x != 0 for x in v):
            raise ValueError(f"must be a nonzero 3-vector, got {_fmt(v)}")
        return [float(x) for x in v]


class TaskConfig(_Base):
    """A whole task file (see the module docstring for the API)."""
    name: Optional[str] = None
    description: Optional[str] = None
    duration: float = Field(10.0, gt=0)          # simulated time [s]
    seed: int = 0
    robot: RobotConfig = Field(default_factory=RobotConfig)
    impedance: ImpedanceConfig = Field(default_factory=ImpedanceConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    limits: LimitsConfig = Field(default_factory=LimitsConfig)
    reference: ReferenceConfig = Field(default_factory=ReferenceConfig)
    scene: SceneConfig = Field(default_factory=SceneConfig)
    tank: Optional[TankConfig] = None
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    arm_controller: ArmControllerConfig = Field(default_factory=ArmControllerConfig)
    push: Optional[PushConfig] = None

    _base_dir: Optional[str] = None
    _source: str = "task"

    # ----------------------------------------------------------------- builders
    @property
    def dt(self) -> float:
        """Control period of the file [s] (1 / controller.rate)."""
        return 1.0 / self.controller.rate

    def impedance_dict(self) -> dict:
        """Impedance as {"mass", "damping", "stiffness"} arrays (the Simulation's form)."""
        return self.impedance.arrays()

    def make_impedance(self):
        """mpic.Impedance of eq. 5 (M_v, D_v, K_v)."""
        from mpic import _core
        a = self.impedance.arrays()
        return _core.Impedance(a["mass"], a["damping"], a["stiffness"])

    @property
    def variable_impedance(self) -> bool:
        """The file has an impedance schedule or an energy tank."""
        return self.impedance.schedule is not None or self.tank is not None

    def make_impedance_schedule(self):
        """The desired impedance over the run (mpic.schedules.TimeSchedule or
        ContactSchedule), or None without ``impedance.schedule``."""
        from mpic.schedules import ContactSchedule, TimeSchedule
        s = self.impedance.schedule
        if s is None:
            return None
        base = self.impedance.arrays()
        if s.type == "time":
            return TimeSchedule(base, [(p.t, p.arrays(base)) for p in s.points], s.interpolation)
        rel = s.force_threshold if s.release_threshold is None else s.release_threshold
        return ContactSchedule(base, s.contact.arrays(base), s.force_threshold, rel)

    def make_tank(self):
        """mpic.EnergyTank of ``tank`` holding the base impedance, or None without it."""
        if self.tank is None:
            return None
        from mpic import _core
        T = self.tank
        return _core.EnergyTank(T.energy, T.energy_min, T.cap, self.make_impedance())

    def make_limits(self, dt: float | None = None, p0=None):
        """mpic.Limits(6) from ``limits``; dt [s] (default 1/rate) turns jerk into the
        Δu box (Δu = jerk dt); p0 needed with ``position_frame: start``."""
        from mpic import _core
        dt = self.dt if dt is None else float(dt)
        L = self.limits
        lim = _core.Limits(6)
        shift = np.zeros(6)
        if L.position_frame == "start":
            if p0 is None:
                raise ValueError("limits.position_frame: start needs make_limits(dt, p0)")
            shift = np.asarray(p0, float).reshape(-1)
            shift = np.r_[shift, np.zeros(6 - len(shift))][:6]
        for k in ("position", "velocity", "acceleration", "delta_u"):
            lo, hi = getattr(L, f"{k}_min"), getattr(L, f"{k}_max")
            if lo is not None:
                v = _six(lo, -np.inf) + (shift if k == "position" else 0.0)
                setattr(lim, f"{k}_min", v)
            if hi is not None:
                v = _six(hi, np.inf) + (shift if k == "position" else 0.0)
                setattr(lim, f"{k}_max", v)
        if L.jerk_min is not None or L.jerk_max is not None:
            jmin = _six(L.jerk_min, -np.inf) if L.jerk_min is not None else np.asarray(lim.delta_u_min) / dt
            jmax = _six(L.jerk_max, np.inf) if L.jerk_max is not None else np.asarray(lim.delta_u_max) / dt
            lim.set_jerk(jmin, jmax, dt)          # Δu box = dt [jerk_min, jerk_max]
        if L.force_max is not None:
            lim.force_max = _six(L.force_max, np.inf)
        lim.soft_position, lim.soft_velocity = L.soft_position, L.soft_velocity
        if L.speed_limit is not None:
            self.make_speed_limits().apply(lim)
        return lim

    def make_speed_limits(self):
        """``limits.speed_limit`` as an :class:`mpic.safety.SpeedLimits`, or None without one."""
        from mpic import safety
        if self.limits.speed_limit is None:
            return None
        s = self.limits.speed_limit
        if s.preset == "reduced":
            return safety.reduced_speed_limits(n_faces=s.n_faces, plane=s.plane)
        kw = dict(payload=s.payload, transient=s.transient, n_faces=s.n_faces, plane=s.plane)
        if s.robot_mass is not None:
            kw["robot_mass"] = s.robot_mass
        return safety.speed_limits_for(s.preset, **kw)

    def make_controller(self, dt: float | None = None):
        """``"ic"`` (impedance control, eq. 6: build it from :meth:`make_impedance`) or an
        mpic.MPIC (eq. 15-25) with the file's limits and settings (every mpic.MpicSettings
        field of ``controller``) at period dt [s] (default 1/rate)."""
        if self.controller.type == "ic":
            return "ic"
        from mpic import _core
        dt = self.dt if dt is None else float(dt)
        c = self.controller
        return _core.MPIC(self.make_impedance(), limits=self.make_limits(dt), settings=c.settings(dt))

    def make_reference(self, p0):
        """The reference (mpic.references.Reference) starting at the pose p0 (3 or 6 values,
        task frame): ``ref(t)`` -> (p, v, a), ``ref.horizon(t, dt, H)``."""
        from mpic import references as refs
        r = self.reference
        p0 = refs.pose6(p0, "p0")
        if r.type == "hold":
            return refs.ConstantReference(p0)
        if r.type == "circle":
            dur = None if r.turns is None else r.turns * r.period + r.ramp
            return refs.CircleReference(p0, r.radius, r.period, r.plane, center=r.center,
                                        t0=r.start, ramp=r.ramp, duration=dur, approach=r.approach)
        W = [p0]
        for p in r.points:
            q = np.r_[np.asarray(p, float), np.zeros(6 - len(p))]
            W.append(p0 + q)
        return refs.PolynomialPathReference(np.array(W), r.durations, t0=r.start)

    def make_arm(self):
        """The arm (mpic.model.arm.Arm) of ``robot``."""
        from mpic.model.arm import load_arm
        rb = self.robot
        return load_arm(rb.model, rb.ee_frame, ee_offset=rb.ee_offset, home=rb.home,
                        torque_limits=rb.torque_limits, friction=rb.friction,
                        base_dir=self._base_dir, package_dirs=tuple(rb.package_dirs),
                        collision=rb.collision)

    def scene_kwargs(self, arm=None) -> dict:
        """Keyword arguments of mpic.sim.scene.build_scene for ``scene``."""
        from mpic.sim.scene import Box
        s = self.scene
        kw = dict(table=s.table, timestep=s.timestep, friction=s.friction, hover=s.hover,
                  table_height=s.table_height, obstacle=None)
        if arm is not None:
            kw["robot"] = arm
        if s.payload.mass > 0:
            kw["payload"] = dict(mass=s.payload.mass, com=list(s.payload.com))
        if s.obstacle is not None:
            if arm is not None and (arm.builtin != "iiwa14" or arm.ee_site != "tip"):
                origin = np.asarray(arm.ee_home[:2], float)
            else:
                origin = np.array([0.55, 0.0])
            o = s.obstacle
            kw["obstacle"] = Box(center_xy=tuple(origin + np.asarray(o.center, float)),
                                 half_size=tuple(o.half_size), yaw=o.yaw)
            kw["obstacle_friction"] = o.friction
        return kw

    def make_simulation(self, *, out=None, seed=None, duration=None, **kw):
        """The whole task as a mpic.sim.Simulation (extra keywords go to it)."""
        from mpic.sim import Simulation
        arm = self.make_arm()
        rb = self.robot
        scene = self.scene_kwargs(arm)
        robot = None
        if rb.controller_model is not None:
            from mpic.sim.scene import build_scene, task_frame
            model = build_scene(**scene)
            kw.setdefault("model", model)
            robot = arm.robot_model(rb.controller_model, rb.controller_ee_frame,
                                    rb.controller_ee_offset, base_dir=self._base_dir,
                                    task_origin=task_frame(model))
        dt = self.dt
        ctrl = self.make_controller(dt)
        if "impedance_schedule" not in kw:
            kw["impedance_schedule"] = self.make_impedance_schedule()
        if "tank" not in kw:
            kw["tank"] = self.make_tank()
        sensors = dict(self.sensors.kwargs())
        sensors.update(kw.pop("sensors", None) or {})
        kw["sensors"] = sensors
        arm_settings = self.arm_controller.overrides()
        arm_settings.update(kw.pop("arm_settings", None) or {})
        if arm_settings:
            kw["arm_settings"] = arm_settings
        L = self.limits
        if self.controller.type == "ic" and "task_velocity_limits" not in kw and \
                (L.velocity_min is not None or L.velocity_max is not None):
            # IC: the file's speed bound for the safety filter (arm_controller.task_velocity_filter)
            kw["task_velocity_limits"] = (_six(L.velocity_min, -np.inf) if L.velocity_min is not None
                                          else np.full(6, -np.inf),
                                          _six(L.velocity_max, np.inf) if L.velocity_max is not None
                                          else np.full(6, np.inf))
        if self.push is not None and "disturbance" not in kw:
            from mpic.sim import HandPush
            p = self.push
            kw["disturbance"] = HandPush(p.t0, duration=p.duration, force=p.force, direction=p.direction,
                                         body=p.body)
        return Simulation(ctrl, lambda sim: self.make_reference(sim.p0),
                          duration=self.duration if duration is None else duration,
                          control_rate=self.controller.rate, timestep=self.scene.timestep,
                          impedance=self.impedance_dict(), horizon=self.controller.horizon,
                          scene=scene, arm=arm, robot=robot, out=out,
                          seed=self.seed if seed is None else seed, **kw)


# ------------------------------------------------------------------------- errors
def _all_fields(model=TaskConfig, seen=None) -> set:
    seen = set() if seen is None else seen
    out = set()
    for name, f in model.model_fields.items():
        out.add(name)
        ann = f.annotation
        for cand in (ann, *getattr(ann, "__args__", ())):
            if isinstance(cand, type) and issubclass(cand, BaseModel) and cand not in seen:
                seen.add(cand)
                out |= _all_fields(cand, seen)
    return out


def _path(loc) -> str:
    s = ""
    for x in loc:
        if isinstance(x, int):
            s += f"[{x}]"
        else:
            s += ("." if s else "") + str(x)
    return s or "(top level)"


def _message(e) -> list:
    """pydantic error dict -> list of (loc, message)."""
    t, loc, inp, ctx = e["type"], tuple(e["loc"]), e.get("input"), e.get("ctx") or {}
    err = ctx.get("error")
    if isinstance(err, _Problems):
        return [(loc + sub, m) for sub, m in err.items]
    if t == "missing":
        return [(loc, "required")]
    if t == "extra_forbidden":
        close = difflib.get_close_matches(str(loc[-1]), sorted(_all_fields()), 1)
        return [(loc, "unknown key" + (f" (did you mean {close[0]!r}?)" if close else ""))]
    if t in ("float_parsing", "float_type"):
        return [(loc, f"must be a number, got {_fmt(inp)}")]
    if t in ("int_parsing", "int_type", "int_from_float"):
        return [(loc, f"must be an integer, got {_fmt(inp)}")]
    if t in ("bool_parsing", "bool_type"):
        return [(loc, f"must be true or false, got {_fmt(inp)}")]
    if t == "string_type":
        return [(loc, f"must be a string, got {_fmt(inp)}")]
    if t == "list_type":
        return [(loc, f"must be a list, got {_fmt(inp)}")]
    if t in ("model_type", "model_attributes_type", "dict_type"):
        return [(loc, f"must be a mapping (key: value), got {_fmt(inp)}")]
    if t == "literal_error":
        return [(loc, f"must be one of {ctx.get('expected')}, got {_fmt(inp)}")]
    for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if key in ctx and t in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            return [(loc, f"must be {op} {_fmt(ctx[key])}, got {_fmt(inp)}")]
    if t == "finite_number":
        return [(loc, f"must be finite, got {_fmt(inp)}")]
    msg = e["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    return [(loc, msg)]


def parse_task(data: Any, base_dir: str | os.PathLike | None = None, source: str = "task") -> TaskConfig:
    """Validate a task given as a dict (the parsed YAML); raises :class:`ConfigError`."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([f"(top level): must be a mapping (key: value), got {_fmt(data)}"], source)
    nonfinite = _nonfinite_problems(data)
    try:
        cfg = TaskConfig.model_validate(data, context={"base_dir": None if base_dir is None
                                                       else str(base_dir)})
        if nonfinite:
            raise ConfigError(nonfinite, source)
    except ValidationError as ex:
        problems, seen = list(nonfinite), set(nonfinite)
        for e in ex.errors(include_url=False):
            for loc, m in _message(e):
                line = f"{_path(loc)}: {m}"
                if line not in seen:
                    seen.add(line)
                    problems.append(line)
        raise ConfigError(problems, source) from None
    cfg._base_dir = None if base_dir is None else str(base_dir)
    cfg._source = source
    return cfg


#: where .inf is a value of its own ("no bound", "no cap", "off"); NaN is never one
_INF_ALLOWED = ("limits", "tank.energy_max", "controller.max_force_jump",
                "controller.max_solve_time")


def _nonfinite_problems(data, path=()) -> list:
    """One "yaml.path: ..." line per NaN anywhere in the document, and per infinity outside
    the places where .inf means "no bound" (:data:`_INF_ALLOWED`)."""
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _nonfinite_problems(v, path + (k,))
    elif isinstance(data, (list, tuple)):
        for i, v in enumerate(data):
            out += _nonfinite_problems(v, path + (i,))
    elif isinstance(data, float) and not math.isfinite(data):
        dotted = ".".join(str(p) for p in path if not isinstance(p, int))
        if math.isnan(data):
            out.append(f"{_path(path)}: must be a finite number, got nan")
        elif not any(dotted == a or dotted.startswith(a + ".") for a in _INF_ALLOWED):
            out.append(f"{_path(path)}: must be a finite number, got {_fmt(data)}")
    return out


def _set_dotted(d: dict, key: str, value) -> None:
    parts = key.split(".")
    for p in parts[:-1]:
        if not isinstance(d.get(p), dict):
            d[p] = {}
        d = d[p]
    d[parts[-1]] = value


def load_task(path: str | os.PathLike, overrides: dict | None = None) -> TaskConfig:
    """Read and validate a YAML task file.  ``overrides``: {"controller.type": "ic", ...}
    applied to the document before validation (command-line flags).  Raises
    :class:`ConfigError` (file missing, YAML syntax, or every schema problem at once)."""
    import yaml
    p = Path(path)
    if not p.is_file():
        raise ConfigError([f"no such file {str(p)!r}"], str(path))
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise ConfigError([f"YAML syntax error: {where}{getattr(e, 'problem', None) or e}"],
                          str(path)) from None
    if data is None:
        data = {}
    for k, v in (overrides or {}).items():
        if isinstance(data, dict):
            _set_dotted(data, k, v)
    return parse_task(data, base_dir=p.resolve().parent, source=str(path))
