"""URDF files as robot description packages ship them: ``package://`` and ``file://`` URIs,
meshes MuJoCo cannot read, and optional collision geometry.

:func:`prepare_urdf` reads a URDF and writes a resolved copy, which both models load (MuJoCo
for the plant, Pinocchio for the controller), so that both see the same file:

* **URIs.** ``package://NAME/rest`` is looked up, as ROS tools do, in the directories given
  (``--package-dirs``, ``robot.package_dirs`` of a task file), then in ``ROS_PACKAGE_PATH``,
  then in ``<prefix>/share`` of every ``AMENT_PREFIX_PATH`` prefix. Such a directory holds
  package folders (Pinocchio's ``package_dirs`` meaning) or is a package itself; a package is
  the folder named NAME, or a folder whose ``package.xml`` has ``<name>NAME</name>``.
  ``file://`` URIs and relative paths resolve against the URDF's folder.
* **Meshes.** Every mesh is linked into a private folder under a unique name, so that two
  files of the same name (``visual/link1.stl`` and ``collision/link1.stl``) stay two meshes
  (MuJoCo names a URDF mesh by its file name). A visual that MuJoCo cannot load (COLLADA or
  another format than STL, OBJ or MSH, or a missing file) takes the link's collision geometry
  instead, else a small sphere; a collision mesh in such a format becomes a sphere of the
  link. Each substitution is reported in :attr:`PreparedUrdf.warnings` (one line per run).
  A collision mesh file that does not exist is an error.
* **Collision geometry** comes from the ``<collision>`` elements; ``collision="none"`` drops
  them (the arm then has no contacts at all).
"""
from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

__all__ = ["PreparedUrdf", "UrdfError", "find_package", "package_search_path", "prepare_urdf",
           "MUJOCO_MESH_FORMATS"]

#: mesh file formats MuJoCo reads
MUJOCO_MESH_FORMATS = (".stl", ".obj", ".msh")
#: radius [m] of the sphere that stands in for a mesh nothing else can replace
FALLBACK_SPHERE_RADIUS = 0.02


class UrdfError(ValueError):
    """A URDF that cannot be prepared: unknown package, missing mesh, bad XML."""


def _split(value: str | None) -> list:
    return [p for p in (value or "").split(os.pathsep) if p]


def package_search_path(package_dirs: Sequence[str | os.PathLike] = (), env=None) -> list:
    """The directories searched for ``package://`` URIs, in order: ``package_dirs``, then
    ``ROS_PACKAGE_PATH``, then ``<prefix>/share`` of each ``AMENT_PREFIX_PATH`` prefix."""
    env = os.environ if env is None else env
    out = []
    for d in package_dirs:
        out += _split(str(d)) if isinstance(d, str) and os.pathsep in d else [str(d)]
    out += _split(env.get("ROS_PACKAGE_PATH"))
    out += [str(Path(p) / "share") for p in _split(env.get("AMENT_PREFIX_PATH"))]
    seen, dirs = set(), []
    for d in out:
        p = Path(d).expanduser()
        if str(p) not in seen:
            seen.add(str(p))
            dirs.append(p)
    return dirs


def _package_name(folder: Path) -> str | None:
    try:
        el = ET.parse(folder / "package.xml").getroot().find("name")
    except (OSError, ET.ParseError):
        return None
    return el.text.strip() if el is not None and el.text else None


def find_package(name: str, dirs: Sequence[Path]) -> Path | None:
    """The folder of package ``name`` in ``dirs`` (see the module docstring), or None."""
    for d in dirs:
        if not d.is_dir():
            continue
        if d.name == name or _package_name(d) == name:        # the directory is the package
            return d
        if (d / name).is_dir():
            return d / name
    for d in dirs:                    # package.xml names that differ from the folder's
        if not d.is_dir():
            continue
        for pxml in sorted(d.glob("*/package.xml")) + sorted(d.glob("*/*/package.xml")):
            if _package_name(pxml.parent) == name:
                return pxml.parent
    return None


@dataclass
class PreparedUrdf:
    """A resolved copy of a URDF (``path``) and what was done to it."""
    source: Path                       # the URDF as given
    path: Path                         # the resolved copy (absolute mesh paths)
    package_dirs: list                 # the search path used for package:// URIs
    warnings: list = field(default_factory=list)   # one line per substitution kind
    collision: str = "mesh"            # "mesh" or "none"
    replaced_visuals: list = field(default_factory=list)     # mesh files not loadable by MuJoCo
    replaced_collisions: list = field(default_factory=list)


def _resolve(uri: str, base: Path, dirs: Sequence[Path], what: str) -> Path:
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        name, _, rel = rest.partition("/")
        pkg = find_package(name, dirs)
        if pkg is None:
            where = ", ".join(str(d) for d in dirs) or "nothing (no --package-dirs, ROS_PACKAGE_PATH " \
                                                       "or AMENT_PREFIX_PATH)"
            raise UrdfError(f"{what}: package {name!r} of {uri!r} not found in {where}")
        return (pkg / rel).resolve()
    if uri.startswith("file://"):
        p = Path(uri[len("file://"):])
        return (p if p.is_absolute() else base / p).resolve()
    p = Path(uri).expanduser()
    return (p if p.is_absolute() else base / p).resolve()


def _sphere(radius: float = FALLBACK_SPHERE_RADIUS) -> ET.Element:
    g = ET.Element("geometry")
    ET.SubElement(g, "sphere", radius=repr(float(radius)))
    return g


def _loadable(p: Path) -> bool:
    return p.suffix.lower() in MUJOCO_MESH_FORMATS and p.is_file()


def prepare_urdf(path: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] = (), *,
                 collision: str = "mesh", out_dir: str | os.PathLike | None = None,
                 env=None) -> PreparedUrdf:
    """Resolve a URDF for MuJoCo and Pinocchio (see the module docstring).

    package_dirs: directories searched first for ``package://`` URIs; collision: ``"mesh"``
    (the URDF's collision elements) or ``"none"``; out_dir: where the copy and the mesh links
    go (default: a new temporary folder). Raises :class:`UrdfError` naming the problem."""
    src = Path(path).expanduser().resolve()
    if collision not in ("mesh", "none"):
        raise UrdfError(f"collision={collision!r}: expected 'mesh' or 'none'")
    try:
        tree = ET.parse(src)
    except ET.ParseError as e:
        raise UrdfError(f"{src.name}: not valid XML ({e})") from None
    except OSError as e:
        raise UrdfError(f"{src}: cannot read ({e.strerror})") from None
    root = tree.getroot()
    if root.tag != "robot":
        raise UrdfError(f"{src.name}: the root element is <{root.tag}>, expected <robot>")
    dirs = package_search_path(package_dirs, env)
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="mpic_urdf_"))
    mesh_dir = out / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    prep = PreparedUrdf(src, out / src.name, dirs, collision=collision)
    links: dict = {}      # resolved file -> linked name (one link per distinct file)

    def link(p: Path) -> str:
        if p not in links:
            dst = mesh_dir / f"m{len(links):03d}_{p.name}"
            try:
                os.symlink(p, dst)
            except OSError:
                import shutil
                shutil.copyfile(p, dst)
            links[p] = str(dst)
        return links[p]

    missing_collision = []
    for ln in root.iter("link"):
        lname = ln.get("name", "?")
        cols = ln.findall("collision")
        if collision == "none":
            for c in cols:
                ln.remove(c)
            cols = []
        good_col = None         # a collision <geometry> usable as a visual stand-in
        for c in cols:
            g = c.find("geometry")
            mesh = None if g is None else g.find("mesh")
            if mesh is None:
                if g is not None and good_col is None:
                    good_col = g
                continue
            p = _resolve(mesh.get("filename", ""), src.parent, dirs, f"link {lname!r} collision mesh")
            if not p.is_file():
                missing_collision.append(str(p))
                continue
            if p.suffix.lower() not in MUJOCO_MESH_FORMATS:
                prep.replaced_collisions.append(str(p))
                c.remove(g)
                c.append(_sphere())
                continue
            mesh.set("filename", link(p))
            if good_col is None:
                good_col = g
        for v in ln.findall("visual"):
            g = v.find("geometry")
            mesh = None if g is None else g.find("mesh")
            if mesh is None:
                continue
            p = _resolve(mesh.get("filename", ""), src.parent, dirs, f"link {lname!r} visual mesh")
            if _loadable(p):
                mesh.set("filename", link(p))
                continue
            prep.replaced_visuals.append(str(p))
            v.remove(g)
            if good_col is not None:
                import copy
                v.append(copy.deepcopy(good_col))
            else:
                v.append(_sphere())
    if missing_collision:
        raise UrdfError(f"{src.name}: collision mesh files not found: "
                        f"{', '.join(missing_collision[:3])}" + (" ..." if len(missing_collision) > 3 else ""))
    if prep.replaced_visuals:
        names = sorted({Path(p).name for p in prep.replaced_visuals})
        prep.warnings.append(
            f"{src.name}: {len(prep.replaced_visuals)} visual mesh(es) MuJoCo cannot load "
            f"({', '.join(names[:4])}{' ...' if len(names) > 4 else ''}) shown as the link's "
            "collision geometry (or a sphere)")
    if prep.replaced_collisions:
        names = sorted({Path(p).name for p in prep.replaced_collisions})
        prep.warnings.append(
            f"{src.name}: {len(prep.replaced_collisions)} collision mesh(es) in a format MuJoCo cannot "
            f"load ({', '.join(names[:4])}{' ...' if len(names) > 4 else ''}) replaced by "
            f"spheres of radius {FALLBACK_SPHERE_RADIUS} m")
    if collision == "none":
        prep.warnings.append(f"{src.name}: collision geometry dropped (robot.collision: none): "
                             "the arm has no contacts")
    tree.write(prep.path, encoding="unicode")
    return prep
