"""The setup of ``mpic reproduce`` (section IV-B): the path, the obstacle, the scene, the four
cases with their bounds, the paper's figures for comparison, the controllers."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpic import paper


# ---------------------------------------------------------------------------- setup
DT = paper.DT         # control period [s] (500 Hz)
HORIZON = paper.HORIZON
DELTA_U = paper.DELTA_U   # |du| <= 0.1 (paper IV-B)
DEPTH = 0.02          # reference below the table top [m]
APPROACH_HEIGHT = 0.001   # the descent rests this high above the table top before going in [m]
TASK_ORIGIN_XY = (0.55, 0.0)   # world xy of the task frame (scene default)


@dataclass(frozen=True)
class PathSpec:
    """Closed path on the table plane: task-frame (x, y) waypoints [m], rest-to-rest
    quintic (minimum-jerk) segments of the given durations [s] (PolynomialPathReference).
    The path starts by going down from the initial pose to the first waypoint."""
    waypoints: tuple
    durations: tuple
    descent: float = 2.5   # [s] from the start pose to the first waypoint
    t0: float = 0.3        # [s] rest before the descent
    settle: float = 1.0    # [s] rest at the end

    @property
    def duration(self) -> float:
        return self.t0 + self.descent + float(sum(self.durations)) + self.settle


#: the path of all four experiments: +x, +y into the bar, -x along the bar, down-left to
#: the x-extremum (where the position bound is crossed slowly), back to the start
PATH = PathSpec(
    waypoints=((0.0, 0.0), (0.10, 0.0), (0.10, 0.15), (0.01, 0.15), (-0.015, 0.04), (0.0, 0.0)),
    durations=(3.0, 3.5, 3.5, 3.0, 2.5),
)
#: --quick: a shorter loop with the same features: diagonally into the bar, back to the
#: x-extremum, home
QUICK_PATH = PathSpec(
    waypoints=((0.0, 0.0), (0.06, 0.14), (-0.015, 0.05), (0.0, 0.0)),
    durations=(2.0, 2.5, 1.0), descent=1.5, settle=0.3,
)


def _obstacle():
    from mpic.sim.scene import Box
    # a rigid bar across the +y segment, rotated -35 deg so that the contact force has an
    # x and a y component of similar size
    return Box(center_xy=(TASK_ORIGIN_XY[0] + 0.06, 0.15), half_size=(0.10, 0.01, 0.03),
               yaw=float(np.deg2rad(-35.0)))


OBSTACLE = _obstacle()
#: friction of the tool on the bar (the bar's contact parameters take priority).  The
#: table keeps the scene friction (0.1); a frictionless bar avoids stick-slip of the tool
#: sliding along it under 10-15 N (see report.md).
OBSTACLE_FRICTION = 0.0


def build_spec(obstacle=OBSTACLE, obstacle_friction: float = OBSTACLE_FRICTION):
    """The MuJoCo scene as an MjSpec (build_model compiles it; mpic fri-sim takes the spec)."""
    from mpic.sim.scene import build_scene_spec
    spec = build_scene_spec(obstacle=obstacle)
    if obstacle is not None and obstacle_friction is not None:
        g = spec.geom("obstacle")
        g.priority = 1
        g.friction = [float(obstacle_friction), 0.005, 0.0001]
        if g.condim != 1:  # solver friction (friction_model="solver"): a cone only with friction
            g.condim = 1 if obstacle_friction == 0 else 3
    return spec


def build_model(obstacle=OBSTACLE, obstacle_friction: float = OBSTACLE_FRICTION):
    """Compiled MuJoCo scene: table, iiwa 14, the bar (its contacts use
    ``obstacle_friction``; None keeps the scene's)."""
    return build_spec(obstacle, obstacle_friction).compile()


def make_reference(p0, path: PathSpec = PATH, depth: float = DEPTH):
    """PolynomialPathReference from the start pose p0 (6,) down to the table and round
    the path (orientation reference 0 = keep the initial orientation)."""
    from mpic.references import PolynomialPathReference
    p0 = np.asarray(p0, float).reshape(-1)
    z = -abs(depth)
    x0, y0 = path.waypoints[0]
    # the descent in two rest-to-rest segments: to 1 mm above the table (60 % of the time), then
    # slowly into it, so that the tool lands at about 1.5 cm/s instead of 4.5 cm/s (under the du
    # box a fast landing makes MPIC press much harder than IC: it may change u only by du per step)
    W = ([np.r_[p0[:3], 0, 0, 0], np.r_[x0, y0, APPROACH_HEIGHT, 0, 0, 0]]
         + [np.r_[x, y, z, 0, 0, 0] for x, y in path.waypoints])
    W = np.array(W)
    W[0, 3:] = p0[3:]
    d = path.descent
    return PolynomialPathReference(W, (0.6 * d, 0.4 * d) + tuple(path.durations), t0=path.t0)


# ---------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Bound:
    """One bound of a case: signal column, "min" or "max", value (SI)."""
    signal: str
    kind: str
    value: float

    def violation(self, log) -> float:
        """Largest violation over the log (> 0: violated) [SI units]."""
        x = log[self.signal]
        return float((self.value - x).max() if self.kind == "min" else (x - self.value).max())

    def describe(self) -> str:
        op = ">=" if self.kind == "min" else "<="
        return f"{self.signal} {op} {self.value:g}"


@dataclass(frozen=True)
class Case:
    name: str
    title: str
    figure: str
    bounds: tuple = ()
    tolerance: float = 0.0    # allowed MPIC violation (acceptance)
    unit: str = ""

    def apply(self, L) -> None:
        """Set the case's bounds on a mpic.Limits (the du box is set by make_limits)."""
        for b in self.bounds:
            q, ax = b.signal.split("_")
            i = "xyz".index(ax)
            attr = {"p": "position", "v": "velocity", "u": "acceleration"}[q] + "_" + b.kind
            arr = np.array(getattr(L, attr), float)
            arr[i] = b.value
            setattr(L, attr, arr)


CASES = {
    "unconstrained": Case("unconstrained", "Case 1: no active constraint (MPIC: du box only), "
                          "obstacle on the path", "fig2"),
    "position": Case("position", "Case 2: MPIC with the position constraint p_x >= -0.006 m",
                     "fig3", (Bound("p_x", "min", paper.POSITION_MIN_X),), 0.5e-3, "m"),
    "velocity": Case("velocity", "Case 3: MPIC with the velocity constraints v_x <= 0.02 m/s, "
                     "v_y <= 0.02 m/s", "fig4",
                     (Bound("v_x", "max", paper.VELOCITY_MAX_XY), Bound("v_y", "max", paper.VELOCITY_MAX_XY)), 2e-3, "m/s"),
    "input": Case("input", "Case 4: MPIC with the input constraint a_y >= -0.4 m/s^2",
                  "fig5", (Bound("u_y", "min", paper.ACCELERATION_MIN_Y),), 1e-9, "m/s^2"),
}

IMPOSED = {"M": paper.MASS[0], "D": paper.DAMPING[0], "K": paper.STIFFNESS[0]}   # x and y (= the paper's x)
assert paper.MASS[1] == paper.MASS[0] and paper.DAMPING[1] == paper.DAMPING[0] \
    and paper.STIFFNESS[1] == paper.STIFFNESS[0]
#: further IC runs (sensor-noise seeds) of case 1 for the spread of the identification
IDENT_EXTRA_SEEDS = (1, 2, 3)

#: the paper's numbers (section IV-C, Table I)
PAPER = {
    "ic_vs_mpic_mean_mm": {"x": 0.24, "y": 0.12},
    "ic_vs_mpic_std_mm": {"x": 1.3, "y": 0.7},
    "table1": {"x": {"M": 5.40, "K": 290.04, "D": 76.72}, "y": {"M": 5.39, "K": 280.27, "D": 72.80}},
    "max_identification_error_pct": {"M": 8.0, "K": 6.6, "D": 6.1},
}


def make_limits(case: Case | None, delta_u: float | None = DELTA_U):
    """mpic.Limits(6) with the du box (None: none) and the case's bounds."""
    import mpic
    L = mpic.Limits(6)
    if delta_u is not None:
        L.delta_u_min, L.delta_u_max = -delta_u, delta_u
    if case is not None:
        case.apply(L)
    return L


def make_mpic(limits):
    import mpic
    imp = paper.impedance()
    return mpic.MPIC(imp, dt=DT, horizon=HORIZON, limits=limits)


# ---------------------------------------------------------------------------- runs
