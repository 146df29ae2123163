"""Robot description packages written by the tests, in the layout of a ROS description package:

    <root>/<name>/package.xml
    <root>/<name>/urdf/<robot>.urdf          (meshes as package://<name>/meshes/...)
    <root>/<name>/meshes/visual/*.dae        (COLLADA: MuJoCo cannot read them)
    <root>/<name>/meshes/collision/*.stl     (binary STL boxes written here)

* :func:`six_dof_package`: a 6-DoF arm with continuous base and flange joints, joint
  ``<dynamics damping friction>`` and effort limits; its zero pose is bent (non-singular).
* :func:`fr3_like_package`: a 7-DoF arm with the FR3's published kinematics (Franka's
  modified DH parameters: d1 = 0.333, d3 = 0.316, a4 = 0.0825, a5 = -0.0825, d5 = 0.384,
  a7 = 0.088, flange 0.107 m) and link masses of the FR3 datasheet order (2.4-2.9 kg), the
  inertias of solid cylinders of those masses; a leading ``world`` link, a hand with two
  prismatic fingers, the second a ``<mimic>`` of the first.
"""
from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np


def write_stl_box(path: Path, half=(0.03, 0.03, 0.05)) -> None:
    """A binary STL of an axis-aligned box (12 triangles) centred at the origin."""
    hx, hy, hz = half
    v = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    out = bytearray(b"mpic test box".ljust(80, b" "))
    out += struct.pack("<I", len(faces))
    for a, b, c in faces:
        n = np.cross(v[b] - v[a], v[c] - v[a])
        n = n / np.linalg.norm(n)
        out += struct.pack("<12fH", *n, *v[a], *v[b], *v[c], 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(out))


def write_dae(path: Path) -> None:
    """A minimal COLLADA document (a visual mesh file MuJoCo cannot load)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('<?xml version="1.0"?>\n<COLLADA xmlns="http://www.collada.org/2005/11/'
                    'COLLADASchema" version="1.4.1"><asset><unit meter="1"/></asset>'
                    '<library_geometries/></COLLADA>\n')


def _cyl_inertia(m, r, h, axis="z"):
    ia = 0.5 * m * r * r
    it = m * (3 * r * r + h * h) / 12.0
    d = {"x": (ia, it, it), "y": (it, ia, it), "z": (it, it, ia)}[axis]
    return d


def _link(name, pkg, mass=None, com=(0, 0, 0), inertia=None, box=(0.03, 0.03, 0.05), mesh=True,
          visual_dae=True):
    s = f'  <link name="{name}">\n'
    if mass is not None:
        ixx, iyy, izz = inertia
        s += (f'    <inertial><origin xyz="{com[0]} {com[1]} {com[2]}" rpy="0 0 0"/><mass value="{mass}"/>'
              f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>\n')
    if mesh:
        if visual_dae:
            s += (f'    <visual><geometry><mesh filename="package://{pkg}/meshes/visual/{name}.dae"/>'
                  '</geometry></visual>\n')
        s += (f'    <collision><origin xyz="{com[0]} {com[1]} {com[2]}"/><geometry>'
              f'<mesh filename="package://{pkg}/meshes/collision/{name}.stl"/></geometry></collision>\n')
    return s + "  </link>\n"


def _joint(name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=(0, 0, 1), lower=None,
           upper=None, effort=50.0, velocity=2.0, damping=0.2, friction=0.05, mimic=None):
    s = (f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
         f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>')
    if kind != "fixed":
        s += f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
        if kind == "continuous":
            s += f'<limit effort="{effort}" velocity="{velocity}"/>'
        else:
            s += f'<limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="{velocity}"/>'
        s += f'<dynamics damping="{damping}" friction="{friction}"/>'
        if mimic:
            s += f'<mimic joint="{mimic}" multiplier="1" offset="0"/>'
    return s + "</joint>\n"


def _package(root: Path, pkg: str, robot: str, body: str, boxes: dict) -> Path:
    d = Path(root) / pkg
    (d / "urdf").mkdir(parents=True, exist_ok=True)
    (d / "package.xml").write_text(
        f'<?xml version="1.0"?>\n<package format="3"><name>{pkg}</name><version>0.0.1</version>'
        f'<description>test arm</description><maintainer email="t@example.org">t</maintainer>'
        f'<license>BSD</license></package>\n')
    for link, half in boxes.items():
        write_stl_box(d / "meshes" / "collision" / f"{link}.stl", half)
        write_dae(d / "meshes" / "visual" / f"{link}.dae")
    p = d / "urdf" / f"{robot}.urdf"
    p.write_text(f'<?xml version="1.0"?>\n<robot name="{robot}">\n{body}</robot>\n')
    return p


def six_dof_package(root: Path, pkg: str = "sixdof_description") -> Path:
    """The 6-DoF arm (see the module docstring); returns the URDF path. ee link: ``tool0``."""
    pi2 = math.pi / 2
    L = [("base_link", 4.0, 0.05, 0.10), ("link1", 3.7, 0.06, 0.15), ("link2", 8.0, 0.05, 0.40),
         ("link3", 2.8, 0.04, 0.35), ("link4", 1.4, 0.035, 0.10), ("link5", 1.3, 0.035, 0.10),
         ("link6", 0.4, 0.03, 0.05)]
    body, boxes = "", {}
    for name, m, r, h in L:
        body += _link(name, pkg, m, (0, 0, h / 2 if name in ("link2",) else 0.0), _cyl_inertia(m, r, h),
                      box=(r, r, h / 2))
        boxes[name] = (r, r, h / 2)
    body += _link("tool0", pkg, mesh=False)
    body += _joint("joint1", "continuous", "base_link", "link1", xyz=(0, 0, 0.15), effort=150)
    body += _joint("joint2", "revolute", "link1", "link2", xyz=(0, 0, 0.10), axis=(0, 1, 0),
                   lower=-2.5, upper=2.5, effort=150)
    # elbow bent by 90 deg at zero: the forearm points forward (x)
    body += _joint("joint3", "revolute", "link2", "link3", xyz=(0, 0, 0.40), rpy=(0, pi2, 0), axis=(0, 1, 0),
                   lower=-2.8, upper=2.8, effort=150)
    body += _joint("joint4", "revolute", "link3", "link4", xyz=(0, 0, 0.35), axis=(0, 0, 1),
                   lower=-3.0, upper=3.0, effort=28)
    # the wrist pitch turns the tool to point down at zero
    body += _joint("joint5", "revolute", "link4", "link5", xyz=(0, 0, 0.10), rpy=(0, pi2, 0), axis=(0, 1, 0),
                   lower=-3.0, upper=3.0, effort=28)
    body += _joint("joint6", "continuous", "link5", "link6", xyz=(0, 0, 0.10), effort=28)
    body += _joint("tool0_joint", "fixed", "link6", "tool0", xyz=(0, 0, 0.05))
    return _package(root, pkg, "sixdof", body, boxes)


# Franka's modified DH parameters of the FR3 (a_{i-1}, d_i, alpha_{i-1}) [m, rad]
FR3_DH = [(0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2),
          (0.0825, 0.0, math.pi / 2), (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2),
          (0.088, 0.0, math.pi / 2)]
FR3_FLANGE = 0.107
FR3_LIMITS = [(-2.7437, 2.7437), (-1.7837, 1.7837), (-2.9007, 2.9007), (-3.0421, -0.1518),
              (-2.8065, 2.8065), (0.5445, 4.5169), (-3.0159, 3.0159)]
FR3_EFFORT = [87, 87, 87, 87, 12, 12, 12]
FR3_MASS = [2.9, 2.9, 2.4, 2.4, 2.6, 2.3, 1.8]


def fr3_like_package(root: Path, pkg: str = "fr3like_description") -> Path:
    """The 7-DoF arm with gripper (see the module docstring); returns the URDF path.
    ee link: ``hand_tcp``."""
    body, boxes = "", {}
    body += '  <link name="world"/>\n'
    body += _link("base", pkg, 2.4, (0, 0, 0.05), _cyl_inertia(2.4, 0.06, 0.1))
    boxes["base"] = (0.06, 0.06, 0.05)
    body += _joint("world_joint", "fixed", "world", "base")
    parent = "base"
    for i, ((a, d, al), (lo, hi), eff, m) in enumerate(zip(FR3_DH, FR3_LIMITS, FR3_EFFORT, FR3_MASS), 1):
        name = f"link{i}"
        body += _link(name, pkg, m, (0.0, 0.0, 0.0), _cyl_inertia(m, 0.05, 0.12))
        boxes[name] = (0.04, 0.04, 0.05)
        # modified DH: Rot_x(alpha) Trans_x(a) then Trans_z(d) Rot_z(q)
        body += _joint(f"joint{i}", "revolute", parent, name, xyz=(a, 0.0, 0.0) if d == 0 else
                       (a, -d * math.sin(al), d * math.cos(al)), rpy=(al, 0, 0), axis=(0, 0, 1),
                       lower=lo, upper=hi, effort=eff, damping=0.1, friction=0.3)
        parent = name
    body += _link("flange", pkg, mesh=False)
    body += _joint("flange_joint", "fixed", "link7", "flange", xyz=(0, 0, FR3_FLANGE))
    body += _link("hand", pkg, 0.73, (0, 0, 0.03), _cyl_inertia(0.73, 0.04, 0.08))
    boxes["hand"] = (0.02, 0.08, 0.03)
    body += _joint("hand_joint", "fixed", "flange", "hand", rpy=(0, 0, -math.pi / 4))
    for side, sgn in (("left", 1), ("right", -1)):
        body += _link(f"{side}finger", pkg, 0.015, (0, 0, 0.02), (2e-6, 2e-6, 1e-6))
        boxes[f"{side}finger"] = (0.01, 0.01, 0.02)
    body += _joint("finger_joint1", "prismatic", "hand", "leftfinger", xyz=(0, 0, 0.0584), axis=(0, 1, 0),
                   lower=0.0, upper=0.04, effort=20, velocity=0.2)
    body += _joint("finger_joint2", "prismatic", "hand", "rightfinger", xyz=(0, 0, 0.0584), axis=(0, -1, 0),
                   lower=0.0, upper=0.04, effort=20, velocity=0.2, mimic="finger_joint1")
    body += _link("hand_tcp", pkg, mesh=False)
    body += _joint("hand_tcp_joint", "fixed", "hand", "hand_tcp", xyz=(0, 0, 0.1034))
    return _package(root, pkg, "fr3like", body, boxes)


def wrist_tool_package(root: Path, pkg: str = "wristtool_description", gripper_mass: float = 0.8,
                       gripper_com=(0.0, 0.0, 0.06)) -> Path:
    """The 6-DoF arm of :func:`six_dof_package` without its ``tool0`` frame: the end effector is
    the last (wrist) link ``link6`` itself, and a ``gripper`` link of ``gripper_mass`` [kg]
    (centre of mass ``gripper_com`` in link6, a solid box, its collision box there) is fixed on
    it.  Returns the URDF path."""
    p = six_dof_package(root, pkg)
    text = p.read_text()
    text = text.replace(_link("tool0", pkg, mesh=False), "")
    text = "\n".join(ln for ln in text.splitlines() if 'name="tool0_joint"' not in ln) + "\n"
    a, b, c = 0.04, 0.04, 0.06   # half sizes of the gripper box [m]
    m = gripper_mass
    inertia = (m * (b * b + c * c) / 3.0, m * (a * a + c * c) / 3.0, m * (a * a + b * b) / 3.0)
    grip = _link("gripper", pkg, m, gripper_com, inertia, box=(a, b, c), visual_dae=False)
    write_stl_box(p.parents[1] / "meshes" / "collision" / "gripper.stl", (a, b, c))
    grip += _joint("gripper_joint", "fixed", "link6", "gripper")
    text = text.replace("</robot>", grip + "</robot>")
    p.write_text(text)
    return p
