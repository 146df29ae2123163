"""The task file's sections of the motion and the world: ``limits`` (with ``speed_limit``),
``reference``, ``scene`` (obstacles, payload), ``arm_controller``, ``sensors``, ``push``."""
from __future__ import annotations

import difflib
import math
from typing import Annotated, Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, create_model, field_validator, model_validator

from mpic import _core

from mpic.tasks.errors import _fmt, _Problems
from mpic.tasks.fields import _Base, _numbers, _vector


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


# The vector fields of mpic.Limits (one table in C++: kLimitFields of include/mpic/mpc/limits.hpp,
# exposed as mpic.Limits.FIELDS), and the task file's own jerk box, which make_limits turns into
# the Δu box with the control period.
_LIMIT_FIELDS = tuple(_core.Limits.FIELDS) + (
    {"name": "jerk_min", "unit": "m/s^3", "rule": "min", "zero": "required", "symbol": "jerk",
     "help": "lower bound on the jerk; becomes delta_u_min = dt jerk_min", "none": -math.inf},
    {"name": "jerk_max", "unit": "m/s^3", "rule": "max", "zero": "required", "symbol": "jerk",
     "help": "upper bound on the jerk; becomes delta_u_max = dt jerk_max", "none": math.inf},
)
_LIMIT_VECTORS = tuple(f["name"] for f in _LIMIT_FIELDS)
_LIMIT_FLAGS = tuple(_core.Limits.FLAGS)           # soft_position, soft_velocity (kLimitFlags)
_Vector = Annotated[Any, BeforeValidator(_vector)]  # 3 or 6 values, a scalar, null = no bound


class _LimitsChecks(_Base):
    """The checks of the ``limits`` section, by each field's rule (mpic.Limits.FIELDS)."""
    position_frame: Literal["task", "start"] = "task"
    speed_limit: Optional[SpeedLimitConfig] = None

    @model_validator(mode="after")
    def _check(self):
        probs = []
        for k in _LIMIT_VECTORS:
            v = getattr(self, k)
            if v is not None:
                probs += _numbers(v, (k,))
        if probs:
            raise _Problems(probs)
        for f in _LIMIT_FIELDS:            # a rate's box holds 0, a one-sided bound is > 0
            k, v = f["name"], getattr(self, f["name"])
            if v is None or (f["zero"] == "any" and f["rule"] != "positive"):
                continue
            for i, x in enumerate(v):
                if x is None:
                    continue
                if (f["rule"] != "min" and not x > 0) or (f["rule"] == "min" and not x < 0):
                    probs.append(((k, i), f"must be {'<' if f['rule'] == 'min' else '>'} 0, got {_fmt(x)}"))
        for f in _LIMIT_FIELDS:            # a pose's box may lie anywhere: min < max
            if f["rule"] != "min" or f["zero"] != "any":
                continue
            a, b = f["name"], f["name"][:-4] + "_max"
            lo, hi = getattr(self, a), getattr(self, b)
            if lo is None or hi is None:
                continue
            if len(lo) != len(hi):
                probs.append(((b,), f"must have as many values as {a} ({len(lo)}), got {len(hi)}"))
                continue
            for i, (x, y) in enumerate(zip(lo, hi)):
                if x is not None and y is not None and not x < y:
                    probs.append(((a, i), f"must be < {b}[{i}], got {_fmt(x)} >= {_fmt(y)}"))
        for a, b in (("delta_u_min", "jerk_min"), ("delta_u_max", "jerk_max")):
            if getattr(self, a) is not None and getattr(self, b) is not None:
                probs.append(((b,), f"give either {a} or {b}, not both"))
        if probs:
            raise _Problems(probs)
        return self


LimitsConfig = create_model(
    "LimitsConfig", __base__=_LimitsChecks, __module__=__name__,
    **{f["name"]: (_Vector, Field(None, description=f"[{f['unit']}] {f['help']}")) for f in _LIMIT_FIELDS},
    **{f["name"]: (bool, Field(True, description=f["help"])) for f in _LIMIT_FLAGS})
LimitsConfig.__doc__ = (
    "limits (eq. 25): the fields of mpic.Limits (mpic.Limits.FIELDS, FLAGS) with jerk_min/max, "
    "position_frame and speed_limit; units: "
    + ", ".join(f"{f['name']} [{f['unit']}]" for f in _LIMIT_FIELDS) + ".")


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
