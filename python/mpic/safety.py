"""Speed and force limits for contact with a person (power and force limiting).

Sources
-------
* ISO/TS 15066:2016, *Robots and robotic devices -- Collaborative robots*, Annex A:
  Table A.2 (biomechanical limits: maximum permissible quasi-static force per body
  region; transient contact may reach twice that value, clause 5.5.5.4 / A.3.2),
  Table A.3 (effective spring constant k and effective mass m_H of the body model),
  clause A.3.2 (energy transfer E = F^2 / (2 k) = 1/2 mu v^2, reduced mass
  mu = (1/m_H + 1/m_R)^-1, robot effective mass m_R = M/2 + m_L, maximum relative
  speed v_max = F_max / sqrt(mu k)).  The same method and tables are in
  ISO 10218-2:2025, Annex A.  The values below were cross-checked against
  secondary references that reproduce the tables (public PFL calculators listing
  F_transient = 2 F_quasi-static per region; spring-constant and effective-mass
  lists of public human-robot collision code); the transient column of those
  calculators omits the head regions (skull/forehead, face) and the neck, which
  ISO/TS 15066 excludes from transient contact.  Use the standard itself for a
  certification: these numbers are a design-phase estimate, and a contact still
  has to be measured (ISO/PAS 5672).
* ISO 10218-1:2011, reduced speed: the tool centre point speed does not exceed
  250 mm/s (:data:`ISO10218_REDUCED_SPEED`).

Units: forces [N], spring constants stored as in the standard [N/mm] and converted to
[N/m] in every formula, masses [kg], speeds [m/s].

What goes into the controller
-----------------------------
:func:`speed_limits_for` / :func:`reduced_speed_limits` return a :class:`SpeedLimits`
with the speed bound v_max, a polytope inscribed in the ball ||v|| <= v_max (unit face
normals ``directions`` (r x m) and ``offsets`` (r,): d_i^T v <= b_i), and per-axis
force bounds ``force_max`` (m,) for the impedance spring force |K_v (p_r - p)|.
:meth:`SpeedLimits.apply` writes them into an :class:`mpic.Limits`: the polytope rows
into ``Limits.velocity_directions`` / ``velocity_direction_max`` and the force bounds
into ``Limits.force_max`` when the core provides them; otherwise (older core) it falls
back to the per-axis box |v_i| <= v_max / sqrt(d) (the cube inscribed in the ball,
conservative) and reports that the force bound was not applied.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import combinations

import numpy as np

__all__ = [
    "BodyRegion", "BODY_REGIONS", "REGION_ALIASES", "body_region",
    "IIWA14_MOVING_MASS", "ISO10218_REDUCED_SPEED",
    "effective_robot_mass", "reduced_mass", "max_speed", "max_energy",
    "speed_polytope", "SpeedPolytope", "SpeedLimits", "speed_limits_for",
    "reduced_speed_limits", "core_supports_polytope",
]

#: ISO 10218-1:2011 reduced speed: TCP speed <= 250 mm/s  [m/s]
ISO10218_REDUCED_SPEED = 0.25

#: moving mass of the KUKA LBR iiwa 14 (links 1-7 of python/mpic/assets/iiwa14.xml,
#: 5.76 + 6.35 + 3 x 3.5 + 1.8 + 1.2 kg; the base does not move)  [kg]
IIWA14_MOVING_MASS = 25.61


@dataclass(frozen=True)
class BodyRegion:
    """One body region of ISO/TS 15066:2016 Annex A.

    quasi_static_force: maximum permissible quasi-static contact force F [N] (Table A.2);
    spring_constant: effective spring constant k [N/mm] (Table A.3);
    effective_mass: effective mass of the body region m_H [kg] (Table A.3);
    transient_permitted: False for regions where the standard gives no transient value
    (skull/forehead, face, neck): transient contact there must be prevented.
    """
    name: str
    quasi_static_force: float
    spring_constant: float
    effective_mass: float
    transient_permitted: bool = True

    @property
    def transient_force(self) -> float:
        """Maximum permissible transient force [N]: 2 x quasi-static (ISO/TS 15066,
        A.3.2); NaN where transient contact is not permitted."""
        return 2.0 * self.quasi_static_force if self.transient_permitted else math.nan

    @property
    def k(self) -> float:
        """Effective spring constant in SI units [N/m] (= N/mm x 1000)."""
        return self.spring_constant * 1e3

    def force(self, transient: bool) -> float:
        """F_max [N] for a transient or a quasi-static contact."""
        if transient and not self.transient_permitted:
            raise ValueError(f"region={self.name!r}: ISO/TS 15066 gives no transient force "
                             "for this region (transient contact must be prevented); "
                             "use transient=False")
        return self.transient_force if transient else self.quasi_static_force


# ISO/TS 15066:2016 Table A.2 (F quasi-static [N]) and Table A.3 (k [N/mm], m_H [kg]).
# Where Table A.2 lists several specific areas for one region, they share the region's
# force value (e.g. all hand/finger areas 140 N).
BODY_REGIONS: dict[str, BodyRegion] = {r.name: r for r in (
    BodyRegion("skull_forehead", 130.0, 150.0, 4.4, transient_permitted=False),
    BodyRegion("face", 65.0, 75.0, 4.4, transient_permitted=False),
    BodyRegion("neck", 150.0, 50.0, 1.2, transient_permitted=False),
    BodyRegion("back_shoulders", 210.0, 35.0, 40.0),
    BodyRegion("chest", 140.0, 25.0, 40.0),
    BodyRegion("abdomen", 110.0, 10.0, 40.0),
    BodyRegion("pelvis", 180.0, 25.0, 40.0),
    BodyRegion("upper_arm_elbow", 150.0, 30.0, 3.0),
    BodyRegion("lower_arm_wrist", 160.0, 40.0, 2.0),
    BodyRegion("hand_finger", 140.0, 75.0, 0.6),
    BodyRegion("thigh_knee", 220.0, 50.0, 75.0),
    BodyRegion("lower_leg", 130.0, 60.0, 75.0),
)}

#: short names accepted by :func:`body_region`
REGION_ALIASES = {
    "skull": "skull_forehead", "forehead": "skull_forehead", "head": "skull_forehead",
    "back": "back_shoulders", "shoulders": "back_shoulders", "shoulder": "back_shoulders",
    "belly": "abdomen", "upper_arm": "upper_arm_elbow", "elbow": "upper_arm_elbow",
    "lower_arm": "lower_arm_wrist", "forearm": "lower_arm_wrist", "wrist": "lower_arm_wrist",
    "hand": "hand_finger", "finger": "hand_finger", "fingers": "hand_finger",
    "hands": "hand_finger", "thigh": "thigh_knee", "knee": "thigh_knee",
    "shin": "lower_leg", "calf": "lower_leg",
}


def body_region(region) -> BodyRegion:
    """A :class:`BodyRegion` from a name in :data:`BODY_REGIONS`, an alias, or itself."""
    if isinstance(region, BodyRegion):
        return region
    if not isinstance(region, str):
        raise ValueError(f"region={region!r}: expected a body-region name (str) or a BodyRegion")
    key = region.strip().lower().replace(" ", "_").replace("/", "_").replace("-", "_")
    key = REGION_ALIASES.get(key, key)
    if key not in BODY_REGIONS:
        raise ValueError(f"region={region!r}: unknown body region (known: "
                         f"{', '.join(BODY_REGIONS)}; aliases: {', '.join(REGION_ALIASES)})")
    return BODY_REGIONS[key]


# ---------------------------------------------------------------------------- validation
def _positive(name: str, value, *, allow_zero: bool = False, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r}: expected a number") from None
    if math.isnan(v):
        raise ValueError(f"{name}={value!r}: is NaN")
    if math.isinf(v) and not (allow_inf and v > 0):
        raise ValueError(f"{name}={value!r}: must be finite")
    if v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name}={value!r}: must be {'>= 0' if allow_zero else '> 0'}")
    return v


def _int_in(name: str, value, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}={value!r}: expected an integer")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name}={value!r}: must be {rng}")
    return v


# ---------------------------------------------------------------------------- formulas
def effective_robot_mass(M_robot_moving: float, payload: float = 0.0) -> float:
    """m_R = M/2 + m_L [kg] (ISO/TS 15066, A.3.2): M = total mass of the robot's moving
    parts [kg], m_L = effective payload, tool and workpiece included [kg]."""
    M = _positive("M_robot_moving", M_robot_moving, allow_zero=True, allow_inf=True)
    mL = _positive("payload", payload, allow_zero=True)
    mR = M / 2.0 + mL
    if mR == 0:
        raise ValueError(f"M_robot_moving={M_robot_moving!r}, payload={payload!r}: "
                         "the effective robot mass M/2 + m_L must be > 0")
    return mR


def reduced_mass(m_H: float, m_R: float) -> float:
    """mu = (1/m_H + 1/m_R)^-1 [kg], the two-body reduced mass (ISO/TS 15066, A.3.2);
    m_R = inf (a robot that does not yield) gives mu = m_H."""
    mH = _positive("m_H", m_H, allow_inf=True)
    mR = _positive("m_R", m_R, allow_inf=True)
    return 1.0 / (1.0 / mH + 1.0 / mR)


def max_speed(region, robot_mass: float = IIWA14_MOVING_MASS, payload: float = 0.0,
              transient: bool = True) -> float:
    """Maximum relative speed [m/s] at which a contact with ``region`` keeps the force
    below F_max (ISO/TS 15066, A.3.2):

        the body region is a spring k [N/m]; all the kinetic energy of the relative
        motion, 1/2 mu v^2, goes into it, E = F^2 / (2 k)  =>  v_max = F_max / sqrt(mu k).

    robot_mass: M, the moving mass of the robot [kg] (default: the iiwa 14);
    payload: m_L [kg]; transient: True = transient contact (F_max = 2 x quasi-static),
    False = quasi-static (clamping) force.
    """
    r = body_region(region)
    mu = reduced_mass(r.effective_mass, effective_robot_mass(robot_mass, payload))   # [kg]
    return r.force(bool(transient)) / math.sqrt(mu * r.k)                            # [m/s]


def max_energy(region, transient: bool = True) -> float:
    """Maximum energy transfer E = F_max^2 / (2 k) [J] for ``region`` (ISO/TS 15066,
    A.3.2, k in N/m)."""
    r = body_region(region)
    return r.force(bool(transient)) ** 2 / (2.0 * r.k)


# ---------------------------------------------------------------------------- polytope
def _unit_rows(D: np.ndarray) -> np.ndarray:
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    ph = np.pi * (1.0 + 5 ** 0.5) * i
    return np.c_[r * np.cos(ph), r * np.sin(ph), z]


def _repel(D: np.ndarray, iters: int = 1500) -> np.ndarray:
    """Spread unit vectors on the sphere (Thomson problem, deterministic gradient steps)."""
    D = D.copy()
    for _ in range(iters):
        diff = D[:, None, :] - D[None, :, :]
        d = np.linalg.norm(diff, axis=2) + np.eye(len(D))
        D += 0.01 * (diff / d[..., None] ** 3).sum(axis=1)
        D = _unit_rows(D)
    return D


def _vertices(D: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Vertices of the bounded polytope {x : D x <= b} (r faces in dim 2 or 3, the origin inside):
    every dim-subset of faces that meets in one point inside all faces, each point once (numpy
    only; at most C(16, 3) = 560 small solves)."""
    r, dim = D.shape
    out = []
    for S in combinations(range(r), dim):
        A = D[list(S)]
        if abs(np.linalg.det(A)) < 1e-12:
            continue
        x = np.linalg.solve(A, b[list(S)])
        if np.all(D @ x <= b + tol * max(1.0, float(np.abs(b).max()))) and \
                not any(np.linalg.norm(x - y) <= tol * max(1.0, np.linalg.norm(x)) for y in out):
            out.append(x)
    return np.array(out)


@lru_cache(maxsize=64)
def _directions(n_faces: int, dim: int) -> tuple:
    """Unit face normals (n_faces x dim) whose polytope is closest to the ball."""
    if dim == 2:
        a = 2.0 * np.pi * np.arange(n_faces) / n_faces
        return tuple(map(tuple, np.c_[np.cos(a), np.sin(a)]))
    cands = [_fibonacci(n_faces), _repel(_fibonacci(n_faces))]
    if n_faces == 8:       # cube vertices -> octahedron
        cands.append(np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float))
    if n_faces == 12:      # icosahedron vertices -> dodecahedron
        g = (1 + 5 ** 0.5) / 2
        cands.append(np.array([p for s1 in (-1, 1) for s2 in (-1, 1)
                               for p in ((0, s1, s2 * g), (s1, s2 * g, 0), (s2 * g, 0, s1))], float))
    if n_faces == 14:      # cube + octahedron normals -> truncated octahedron
        cands.append(np.vstack([np.eye(3), -np.eye(3),
                                [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]]))
    best, best_ratio = None, -1.0
    for C in cands:
        C = _unit_rows(np.asarray(C, float))
        ratio = 1.0 / np.linalg.norm(_vertices(C, np.ones(len(C))), axis=1).max()
        if ratio > best_ratio:
            best, best_ratio = C, ratio
    return tuple(map(tuple, best))


@dataclass
class SpeedPolytope:
    """{v : directions v <= offsets} inside the ball ||v|| <= v_max (conservative).

    directions: (r, dim) unit face normals; offsets: (r,) [m/s]; vertices: (nv, dim)
    [m/s], the farthest at exactly v_max; inradius = min(offsets) [m/s], the radius of
    the ball the polytope contains; half_angle [rad]: the largest angle between a
    vertex and the normals of its faces, inradius = v_max cos(half_angle).
    """
    v_max: float
    directions: np.ndarray
    offsets: np.ndarray
    vertices: np.ndarray

    @property
    def inradius(self) -> float:
        return float(self.offsets.min())

    @property
    def half_angle(self) -> float:
        return float(math.acos(min(1.0, self.inradius / self.v_max))) if self.v_max > 0 else 0.0

    def contains(self, v, tol: float = 1e-12) -> np.ndarray:
        """Whether the rows of v (k x dim) satisfy every face."""
        v = np.atleast_2d(np.asarray(v, float))
        return np.all(v @ self.directions.T <= self.offsets + tol, axis=1)


def speed_polytope(v_max: float, n_faces: int = 12, dim: int = 3) -> SpeedPolytope:
    """Polytope of ``n_faces`` faces (8-16 in 3-D, 3-16 in 2-D) inscribed in the ball
    ||v|| <= v_max [m/s]: unit normals spread over the sphere (circle), offsets scaled
    so that the farthest vertex lies on the ball."""
    vm = _positive("v_max", v_max)
    dim = _int_in("dim", dim, 2, 3)
    n = _int_in("n_faces", n_faces, 8 if dim == 3 else 3, 16)
    D = np.array(_directions(n, dim))
    V1 = _vertices(D, np.ones(n))                       # vertices for unit offsets
    scale = vm / np.linalg.norm(V1, axis=1).max()       # farthest vertex -> v_max
    b = np.full(n, scale)
    return SpeedPolytope(vm, D, b, V1 * scale)


# ---------------------------------------------------------------------------- presets
def core_supports_polytope(limits=None) -> bool:
    """True if the compiled core's Limits has velocity_directions, velocity_direction_max
    and force_max (the speed-polytope rows and the spring-force limit)."""
    if limits is None:
        import mpic
        limits = mpic.Limits
    return all(hasattr(limits, a) for a in ("set_velocity_directions", "velocity_direction_max",
                                            "force_max"))


_PLANES = {"xyz": (0, 1, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


@dataclass
class SpeedLimits:
    """Numbers for the controller, task axes [x y z (rx ry rz)].

    v_max [m/s]: bound on the translational speed ||v|| (over ``axes``);
    directions (r, m), offsets (r,): polytope rows d^T v <= b inscribed in that ball;
    box (m,): per-axis speed |v_i| <= box_i, the cube inscribed in the ball (fallback);
    force_max (m,): per-axis bound [N] on the impedance spring force |K_v (p_r - p)|
    (quasi-static limit of the region on the translational axes, inf elsewhere);
    source: what the numbers come from.
    """
    v_max: float
    directions: np.ndarray
    offsets: np.ndarray
    box: np.ndarray
    force_max: np.ndarray
    axes: tuple
    polytope: SpeedPolytope
    source: str = ""
    applied: dict = field(default_factory=dict)

    def apply(self, limits, *, use_polytope: bool | None = None, force: bool = True):
        """Write the bounds into ``limits`` (an mpic.Limits of dimension m), in place.

        use_polytope: None = the polytope rows if the core supports them, else the box;
        True = require the polytope (ValueError if the core lacks it); False = the box.
        force: also set Limits.force_max when the core supports it.
        Returns ``limits``; ``self.applied`` says what was set.
        """
        m = int(limits.dim)
        if m != len(self.box):
            raise ValueError(f"limits.dim={m}: these speed limits are for m={len(self.box)}")
        has = core_supports_polytope(limits)
        if use_polytope and not has:
            raise ValueError("use_polytope=True: this build of mpic.Limits has no "
                             "velocity_directions / velocity_direction_max (needs the newer core)")
        poly = has if use_polytope is None else bool(use_polytope)
        self.applied = {}
        if poly:
            # rows d_j^T v_k <= b_j on the predicted velocities (soft with soft_velocity)
            limits.set_velocity_directions(self.directions, self.offsets)
            self.applied["velocity_directions"] = len(self.offsets)
        else:
            vmin, vmax = np.array(limits.velocity_min), np.array(limits.velocity_max)
            for i in self.axes:
                vmax[i] = min(vmax[i], self.box[i])
                vmin[i] = max(vmin[i], -self.box[i])
            limits.velocity_min, limits.velocity_max = vmin, vmax
            self.applied["velocity_box"] = float(self.box[self.axes[0]])
        if force and has and np.isfinite(self.force_max).any():
            limits.force_max = self.force_max
            self.applied["force_max"] = True
        elif force:
            self.applied["force_max"] = "not supported by this core (not applied)"
        return limits

    def limits(self, **kw):
        """A new mpic.Limits(m) with these bounds (see :meth:`apply`)."""
        import mpic
        return self.apply(mpic.Limits(len(self.box)), **kw)


def _make_limits(v_max: float, m: int, n_faces: int, plane: str, force_xyz: float,
                 source: str) -> SpeedLimits:
    m = _int_in("m", m, 2)
    if plane not in _PLANES:
        raise ValueError(f"plane={plane!r}: expected one of {', '.join(_PLANES)}")
    axes = _PLANES[plane]
    if max(axes) >= m:
        raise ValueError(f"plane={plane!r}: needs task dimension m > {max(axes)}, got m={m}")
    poly = speed_polytope(v_max, n_faces, len(axes))
    D = np.zeros((len(poly.offsets), m))
    D[:, list(axes)] = poly.directions
    box = np.full(m, np.inf)
    box[list(axes)] = v_max / math.sqrt(len(axes))      # cube inscribed in the ball
    fmax = np.full(m, np.inf)
    fmax[: min(3, m)] = force_xyz
    return SpeedLimits(float(v_max), D, poly.offsets.copy(), box, fmax, axes, poly, source)


def speed_limits_for(region, robot_mass: float = IIWA14_MOVING_MASS, payload: float = 0.0,
                     transient: bool = True, *, m: int = 6, n_faces: int = 12,
                     plane: str = "xyz", safety_factor: float = 1.0) -> SpeedLimits:
    """Speed and force limits for possible contact with ``region`` (ISO/TS 15066 A.3.2).

    v_max = max_speed(...) / safety_factor [m/s]; the polytope has ``n_faces`` faces in
    ``plane`` ("xyz", or a 2-D plane "xy" / "xz" / "yz"); force_max = the region's
    quasi-static force [N] on x, y, z (the spring force of the impedance is a
    quasi-static push, e.g. clamping), inf on the rotation axes.
    """
    sf = _positive("safety_factor", safety_factor)
    if sf < 1.0:
        raise ValueError(f"safety_factor={safety_factor!r}: must be >= 1 (it divides v_max)")
    r = body_region(region)
    v = max_speed(r, robot_mass, payload, transient) / sf
    src = (f"ISO/TS 15066 A.3.2, {r.name}, {'transient' if transient else 'quasi-static'}, "
           f"M={robot_mass} kg, m_L={payload} kg, safety factor {sf}")
    return _make_limits(v, m, n_faces, plane, r.quasi_static_force, src)


def reduced_speed_limits(m: int = 6, n_faces: int = 12, plane: str = "xyz",
                         force_max: float = math.inf) -> SpeedLimits:
    """ISO 10218-1 reduced speed (0.25 m/s TCP) as a speed polytope; optional per-axis
    spring-force bound ``force_max`` [N] (default: none)."""
    fm = _positive("force_max", force_max, allow_inf=True)
    return _make_limits(ISO10218_REDUCED_SPEED, m, n_faces, plane, fm,
                        "ISO 10218-1:2011 reduced speed 250 mm/s")
