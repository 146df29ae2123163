"""Scene of the paper's Fig. 1: the iiwa 14 next to a table with a box obstacle on it.

World frame: origin at the robot base, z up.  The table top is the plane
``z = table_height``; the task frame (site ``task_frame``) has its origin on the table
top and axes aligned with the world, so the task (x, y) plane is the table top.

The robot is ``mpic/assets/iiwa14.xml`` or any arm prepared by
:class:`mpic.sim.arm.Arm` (``robot=``, e.g. the Franka FR3); the table and the obstacle
are added with ``mujoco.MjSpec``.  For another arm than the bundled iiwa 14 the default
task frame is placed under the end effector's home position and the table top
``hover`` (5 cm) below the lowest point of the tool at home (the ee point, or the tool's
geometry where it reaches lower), which is where the iiwa's home keyframe puts its tip,
so one task file fits every arm; the table's near edge keeps 0.15 m from the base axis.  Optional visual meshes come from a MuJoCo Menagerie checkout
(``kuka_iiwa_14/assets``), loaded at run time and never copied; they are visual only
(no collision, no mass), so the dynamics are identical with and without them.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from mpic.assets import FT_BODY, FT_SITE, IIWA14_XML, PAYLOAD_BODY, menagerie_iiwa_dir

__all__ = ["Box", "DEFAULT_OBSTACLE", "build_scene", "build_scene_spec", "task_frame",
           "MENAGERIE_VISUALS", "CONTACT_SOLREF", "CONTACT_SOLIMP", "OBSTACLE_SOLREF",
           "OBSTACLE_FRICTION"]

#: contact parameters of table / obstacle / probe (stiff but stable at dt <= 1 ms).
#: solref = (time constant [s], damping ratio); the time constant is raised to
#: 2*timestep if smaller (MuJoCo's own stability rule).
#: Chosen with the 500 Hz controller in the loop: stiffer/more rigid contacts (time
#: constant 4 ms, impedance 0.99) make the sampled force feedback of IC chatter.  The
#: static penetration stays around 0.1 mm at 30 N.
CONTACT_SOLREF = (0.02, 1.0)
#: solimp = (d0, dwidth, width [m], midpoint, power): impedance 0.9 -> 0.95 within 1 mm
CONTACT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
#: solref of the tool against an obstacle (the bar), from the physical estimate: a steel
#: Ø12 x 110 mm probe rod bending against the bar, 3EI/L^3 = 3 * 210e9 * (pi 0.012^4 / 64) /
#: 0.11^3 ~ 4.8e5 N/m, in series with a Hertz contact (~1e7) and the F/T sensor (1e6-1e7):
#: about 4e5 N/m, i.e. a time constant of about 0.011 s for MuJoCo's contact spring (against
#: 1.25e5 N/m with CONTACT_SOLREF). The obstacle geoms get priority 1, so that these
#: parameters (and their friction) govern the tool's contacts with them. The table keeps
#: CONTACT_SOLREF: along its normal the rod is loaded axially (far stiffer), and a table contact
#: that stiff would make the sampled force feedback chatter (see mpic.sim.sensors.RobotSensors).
OBSTACLE_SOLREF = (0.011, 1.0)
#: friction of the tool on an obstacle (default 0, as in the paper's reproduction): held against
#: the bar by ~30 N, the explicit Coulomb force's viscous stick mu f_n / v_s (3000 N s/m) held
#: over the 2 ms control period is at its stability limit (mpic.sim.contact), and the contact
#: chattered at 167 Hz (f_x std 2.1 N, f_z 1.6 N in the default task, 4.0-4.8 s; 0.012 / 0.014 N
#: frictionless). ``obstacle_friction`` (task files: ``scene.obstacle.friction``) sets another.
OBSTACLE_FRICTION = 0.0

# collision bits: robot geoms have contype 1 / conaffinity 0 (they never collide with
# each other); environment geoms have contype 0 / conaffinity 1.
_ENV_CONTYPE, _ENV_CONAFFINITY = 0, 1


@dataclass(frozen=True)
class Box:
    """A rigid box resting on the table top.

    center_xy: (x, y) of the box centre in the world frame [m]
    half_size: (hx, hy, hz) half extents [m]
    yaw: rotation about the vertical axis [rad]
    """
    center_xy: Sequence[float] = (0.55, 0.12)
    half_size: Sequence[float] = (0.10, 0.015, 0.03)
    yaw: float = 0.0

    def __post_init__(self):
        c = np.asarray(self.center_xy, dtype=float)
        h = np.asarray(self.half_size, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"Box center_xy={self.center_xy!r}: need 2 finite numbers [m]")
        if h.shape != (3,) or not np.all(h > 0) or not np.all(np.isfinite(h)):
            raise ValueError(f"Box half_size={self.half_size!r}: need 3 positive finite numbers [m]")


#: default obstacle: a bar lying on the table beside the home position
DEFAULT_OBSTACLE = Box()

#: Menagerie mesh files per body of our model, with an RGBA colour
MENAGERIE_VISUALS = {
    "base": [("link_0", (0.4, 0.4, 0.4, 1))],
    "link1": [("link_1", (0.4, 0.4, 0.4, 1))],
    "link2": [("link_2_orange", (1.0, 0.4235, 0.0392, 1)), ("link_2_grey", (0.4, 0.4, 0.4, 1))],
    "link3": [("link_3", (0.4, 0.4, 0.4, 1)), ("band", (0.6, 0.6, 0.6, 1)), ("kuka", (0, 0, 0, 1))],
    "link4": [("link_4_orange", (1.0, 0.4235, 0.0392, 1)), ("link_4_grey", (0.4, 0.4, 0.4, 1))],
    "link5": [("link_5", (0.4, 0.4, 0.4, 1)), ("band", (0.6, 0.6, 0.6, 1)), ("kuka", (0, 0, 0, 1))],
    "link6": [("link_6_orange", (1.0, 0.4235, 0.0392, 1)), ("link_6_grey", (0.4, 0.4, 0.4, 1))],
    "link7": [("link_7", (0.4, 0.4, 0.4, 1))],
}


def _check_vec(name, value, n):
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}={value!r}: need {n} finite numbers")
    return v


def build_scene_spec(obstacle: Box | dict | None = DEFAULT_OBSTACLE,
                     table_height: float | None = None,
                     timestep: float = 0.001,
                     meshes: str | os.PathLike | None = None,
                     *,
                     table: bool = True,
                     task_origin_xy: Sequence[float] | None = None,
                     table_center_xy: Sequence[float] | None = None,
                     table_half_size_xy: Sequence[float] | None = None,
                     friction: float = 0.1,
                     obstacle_friction: float = OBSTACLE_FRICTION,
                     solref: Sequence[float] = CONTACT_SOLREF,
                     solimp: Sequence[float] = CONTACT_SOLIMP,
                     robot_xml: str | os.PathLike = IIWA14_XML,
                     robot=None, hover: float = 0.05,
                     friction_model: str = "explicit",
                     payload: dict | None = None) -> mujoco.MjSpec:
    """The scene as an editable ``mujoco.MjSpec`` (see :func:`build_scene`)."""
    if robot is not None and (robot.builtin != "iiwa14" or robot.ee_site != "tip"):
        # task frame under the home ee point, table top `hover` below it (module docstring)
        if table_height is None:
            table_height = min(float(robot.ee_home[2]), robot.lowest_home_z) - float(hover)
        if task_origin_xy is None:
            task_origin_xy = tuple(float(v) for v in robot.ee_home[:2])
        ox = float(task_origin_xy[0])
        near = ox - min(0.40, max(ox - 0.15, 0.05))
        if table_center_xy is None:
            table_center_xy = (0.5 * (near + ox + 0.5), float(task_origin_xy[1]))
        if table_half_size_xy is None:
            table_half_size_xy = (0.5 * (ox + 0.5 - near), 0.60)
    table_height = 0.0 if table_height is None else table_height
    task_origin_xy = (0.55, 0.0) if task_origin_xy is None else task_origin_xy
    table_center_xy = (0.60, 0.0) if table_center_xy is None else table_center_xy
    table_half_size_xy = (0.45, 0.60) if table_half_size_xy is None else table_half_size_xy
    timestep = float(timestep)
    if not (0.0 < timestep <= 0.001):
        raise ValueError(f"timestep={timestep!r}: must be in (0, 0.001] s")
    table_height = float(table_height)
    if not np.isfinite(table_height):
        raise ValueError(f"table_height={table_height!r}: must be finite [m]")
    if isinstance(obstacle, dict):
        obstacle = Box(**obstacle)
    if obstacle is not None and not isinstance(obstacle, Box):
        raise ValueError(f"obstacle={obstacle!r}: expected a Box, a dict of Box fields, or None")
    if obstacle is not None and not table:
        raise ValueError("obstacle: the obstacle rests on the table; pass obstacle=None with table=False")
    origin_xy = _check_vec("task_origin_xy", task_origin_xy, 2)
    tc = _check_vec("table_center_xy", table_center_xy, 2)
    th = _check_vec("table_half_size_xy", table_half_size_xy, 2)
    solref = _check_vec("solref", solref, 2)
    solimp = _check_vec("solimp", solimp, 5)
    if not friction >= 0:
        raise ValueError(f"friction={friction!r}: must be >= 0")
    if not obstacle_friction >= 0:
        raise ValueError(f"obstacle_friction={obstacle_friction!r}: must be >= 0")
    solref = np.array([max(solref[0], 2.0 * timestep), solref[1]])
    if friction_model not in ("explicit", "solver"):
        raise ValueError(f"friction_model={friction_model!r}: expected 'explicit' (frictionless solver "
                         "contacts + an explicit Coulomb force, mpic.sim.contact) or 'solver' (MuJoCo's cone)")
    # explicit: normal-only solver contacts, the friction comes from mpic.sim.contact (the
    # friction coefficients stay in the geoms for it); MuJoCo's pyramidal cone also
    # degenerates with zero friction: frictionless contacts then too
    explicit = friction_model == "explicit"
    condim = 3 if friction > 0 and not explicit else 1

    if robot is None:
        spec = mujoco.MjSpec.from_file(str(robot_xml))
        spec.modelname = "mpic_iiwa14_table"
    else:
        spec = robot.spec()
        spec.modelname = f"mpic_{robot.name}_table"
    spec.option.timestep = timestep
    wb = spec.worldbody

    # the tool's contact geoms (the iiwa's probe ball, else every colliding geom of the
    # tool subtree) get the same contact parameters as the environment
    ball = spec.geom("probe_ball")
    if ball is not None:
        tool_geoms = [ball]
    else:
        top = spec.body(robot.ft_body) if robot is not None else None
        tool_geoms = [] if top is None else [g for g in _subtree_geoms(top)
                                             if g.contype or g.conaffinity]
    for g in tool_geoms:
        g.solref = solref
        g.solimp = solimp
        g.friction = [friction, 0.005, 0.0001]
        g.condim = condim

    if explicit:
        from mpic.sim.contact import DEFAULT_SLIP_SPEED, EXPLICIT_FRICTION_KEY
        spec.add_numeric(name=EXPLICIT_FRICTION_KEY, data=[DEFAULT_SLIP_SPEED], size=1)

    wb.add_light(name="top", pos=[0.5, 0.0, table_height + 2.0], dir=[0, 0, -1])
    wb.add_camera(name="overview", pos=[1.9, -1.4, table_height + 1.2],
                  xyaxes=[0.6, 0.8, 0, -0.3, 0.22, 0.93])

    if table:
        thick = 0.025  # half thickness of the table top [m]
        wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=[th[0], th[1], thick], pos=[tc[0], tc[1], table_height - thick],
                    rgba=[0.75, 0.6, 0.45, 1], contype=_ENV_CONTYPE, conaffinity=_ENV_CONAFFINITY,
                    condim=condim, friction=[friction, 0.005, 0.0001], solref=solref, solimp=solimp)
    if obstacle is not None:
        h = np.asarray(obstacle.half_size, float)
        c = np.asarray(obstacle.center_xy, float)
        body = wb.add_body(name="obstacle", pos=[c[0], c[1], table_height + h[2]],
                           quat=[np.cos(obstacle.yaw / 2), 0, 0, np.sin(obstacle.yaw / 2)])
        osolref = [max(OBSTACLE_SOLREF[0], 2.0 * timestep), OBSTACLE_SOLREF[1]]
        body.add_geom(name="obstacle", type=mujoco.mjtGeom.mjGEOM_BOX, size=h.tolist(),
                      rgba=[0.2, 0.35, 0.8, 1], contype=_ENV_CONTYPE, conaffinity=_ENV_CONAFFINITY,
                      condim=3 if obstacle_friction > 0 and not explicit else 1,
                      friction=[obstacle_friction, 0.005, 0.0001], solref=osolref, solimp=solimp,
                      priority=1)

    # task frame: origin on the table top, axes aligned with the world
    wb.add_site(name="task_frame", pos=[origin_xy[0], origin_xy[1], table_height],
                size=[0.01, 0.01, 0.01], rgba=[0, 1, 0, 0.5], group=4)

    if payload is not None:
        _add_payload(spec, payload, FT_BODY if robot is None else robot.ft_body,
                     FT_SITE if robot is None else robot.ft_site)

    if meshes is not None:
        if robot is not None and robot.builtin != "iiwa14":
            raise ValueError("meshes: Menagerie visuals exist for the iiwa 14 only "
                             "(other arms: Arm(..., visuals=True) keeps the file's own meshes)")
        mdir = menagerie_iiwa_dir(meshes)
        if mdir is None:
            raise ValueError(f"meshes={str(meshes)!r}: no kuka_iiwa_14/assets directory there")
        _add_menagerie_visuals(spec, mdir / "assets")
    return spec


#: radius [m] of the solid sphere whose inertia an unknown payload gets
PAYLOAD_RADIUS = 0.02


def _add_payload(spec: mujoco.MjSpec, payload: dict, ft_body: str, ft_site: str) -> None:
    """An unknown payload (a payload error): a solid sphere of ``mass`` [kg] and radius
    PAYLOAD_RADIUS centred at ``com`` [m] (F/T sensor frame), rigidly on the tool.  It has no
    geometry, so it adds weight and inertia, no contacts.  The F/T sensor measures it; the tool
    calibration the controller gets (mpic.sim.sensors) and the controller's model leave it out,
    so its weight reaches the impedance law as an external force."""
    unknown = set(payload) - {"mass", "com"}
    if unknown:
        raise ValueError(f"payload: unknown keys {sorted(unknown)} (expected mass, com)")
    mass = payload.get("mass", 0.0)
    com = _check_vec("payload.com", payload.get("com", (0.0, 0.0, 0.0)), 3)
    if isinstance(mass, bool) or not isinstance(mass, (int, float, np.floating)) \
            or not np.isfinite(mass) or mass < 0:
        raise ValueError(f"payload.mass={mass!r}: must be a finite number >= 0 [kg]")
    if mass == 0:
        return
    body, site = spec.body(ft_body), spec.site(ft_site)
    if body is None or site is None:
        raise ValueError(f"payload: the scene has no F/T body {ft_body!r} / site {ft_site!r}")
    if site.parent.name != body.name:
        raise ValueError(f"payload: site {ft_site!r} must be on body {ft_body!r}")
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(site.quat, float))
    pos = np.asarray(site.pos, float) + R.reshape(3, 3) @ com      # in the F/T body's frame
    i = 0.4 * float(mass) * PAYLOAD_RADIUS ** 2
    body.add_body(name=PAYLOAD_BODY, pos=pos.tolist(), mass=float(mass),
                  inertia=[i, i, i], ipos=[0.0, 0.0, 0.0])


def _subtree_geoms(body):
    out = list(body.geoms)
    for c in body.bodies:
        out += _subtree_geoms(c)
    return out


def _add_menagerie_visuals(spec: mujoco.MjSpec, assets: Path) -> None:
    """Visual-only mesh geoms (group 2, no contact, no mass) from Menagerie files."""
    names = sorted({m for v in MENAGERIE_VISUALS.values() for m, _ in v})
    for n in names:
        f = assets / f"{n}.obj"
        if not f.is_file():
            raise ValueError(f"meshes: missing mesh file {f}")
        spec.add_mesh(name=f"vis_{n}", file=str(f))
    for bname, items in MENAGERIE_VISUALS.items():
        b = spec.body(bname)
        for k, (n, rgba) in enumerate(items):
            b.add_geom(name=f"{bname}_vis{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"vis_{n}",
                       contype=0, conaffinity=0, group=2, rgba=list(rgba), mass=0.0, density=0.0)
        # primitive collision shapes stay (same contacts), but are hidden in group 3
        for g in b.geoms:
            if g.type != mujoco.mjtGeom.mjGEOM_MESH:
                g.group = 3


def build_scene(obstacle: Box | dict | None = DEFAULT_OBSTACLE,
                table_height: float | None = None,
                timestep: float = 0.001,
                meshes: str | os.PathLike | None = None,
                **kwargs) -> mujoco.MjModel:
    """Compile the table scene.

    obstacle: a :class:`Box` (or dict of its fields) fixed on the table, or None.
    table_height: z of the table top in the world (robot base) frame [m] (default 0 for
        the iiwa 14, ``hover`` below the home ee point for another ``robot``).
    timestep: physics step [s], 0 < timestep <= 1e-3.
    meshes: None for primitive geometry only, or a Menagerie root (directory holding
        ``kuka_iiwa_14/``) / the ``kuka_iiwa_14`` directory itself for visual meshes.
    Keyword-only extras: ``table`` (bool, default True), ``task_origin_xy`` (world
    (x, y) of the task-frame origin on the table top, default (0.55, 0)),
    ``table_center_xy``, ``table_half_size_xy``, ``friction``, ``obstacle_friction`` (default
    :data:`OBSTACLE_FRICTION`, 0), ``solref``, ``solimp``,
    ``robot`` (a :class:`mpic.sim.arm.Arm`; default: the bundled iiwa 14 file),
    ``hover`` [m], ``friction_model``, ``payload`` (``{"mass": kg, "com": [m] in the F/T
    sensor frame}``: an unknown payload on the tool, a payload error; see ``_add_payload``).
    """
    return build_scene_spec(obstacle, table_height, timestep, meshes, **kwargs).compile()


def task_frame(model: mujoco.MjModel) -> np.ndarray:
    """World position [m] of the task-frame origin (site ``task_frame``); axes = world."""
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "task_frame")
    if sid < 0:
        return np.zeros(3)
    return model.site_pos[sid].copy()
