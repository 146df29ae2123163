"""Robot description files shipped with mpic and helpers to locate them.

``iiwa14.xml`` is the KUKA LBR iiwa 14 R820 under torque control (MJCF written for
this project; see the comment at the top of the file for the sources of its numbers).
"""
from __future__ import annotations

import os
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
IIWA14_XML = MODELS_DIR / "iiwa14.xml"

#: names used throughout the simulation
TIP_SITE = "tip"            # end-effector frame (outer pole of the probe ball)
FT_SITE = "ft_site"         # F/T sensor frame (tool-side face of the sensor)
FT_BODY = "ft_sensor"       # body whose subtree is the tool after the sensor
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 8))
LINK_NAMES = ("base",) + tuple(f"link{i}" for i in range(1, 8))

#: torque limits of the iiwa 14 R820 [Nm]
TORQUE_LIMITS = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0)


def model_path(name: str = "iiwa14") -> Path:
    """Absolute path of a bundled model file (``name`` without ``.xml``)."""
    p = MODELS_DIR / f"{name}.xml"
    if not p.is_file():
        raise ValueError(f"model name={name!r}: no file {p} (available: "
                         f"{sorted(x.stem for x in MODELS_DIR.glob('*.xml'))})")
    return p


def menagerie_iiwa_dir(root: str | os.PathLike | None = None) -> Path | None:
    """Directory ``<root>/kuka_iiwa_14`` of a MuJoCo Menagerie checkout, or None.

    ``root`` defaults to the environment variable ``MENAGERIE_ROOT``.  Only the mesh
    files of that directory are used (loaded at run time, never copied).
    """
    if root is None:
        root = os.environ.get("MENAGERIE_ROOT")
        if not root:
            return None
    p = Path(root).expanduser()
    if p.name != "kuka_iiwa_14":
        p = p / "kuka_iiwa_14"
    return p if (p / "assets").is_dir() else None
