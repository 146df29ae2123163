"""The task file's sections of the robot and its control: ``robot``, ``impedance`` (with its
``schedule``), ``tank``, ``controller``."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal, Optional

from pydantic import Field, field_validator, model_validator

from mpic import paper
from mpic.tasks.errors import _fmt, _Problems
from mpic.tasks.fields import _Base, _matrix_or_vector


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
