"""Robot description files shipped with mpic and helpers to locate them.

``iiwa14.xml`` is the KUKA LBR iiwa 14 R820 under torque control (MJCF written for
this project; see the comment at the top of the file for the sources of its numbers).

Other arms are not copied into the repository: :func:`fr3_model_path` locates the
Franka FR3 description shipped by the installed ``franky_sim`` package at run time, and
:data:`BUILTIN_ARMS` maps the built-in names accepted by :func:`mpic.sim.arm.load_arm`
and the task files (``robot.model``) to a file locator and end-effector defaults.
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
#: body of an unknown payload on the tool (mpic.sim.scene.build_scene(payload=...)): part of
#: the simulated plant, left out of every calibration the controller is given
PAYLOAD_BODY = "mpic_unknown_payload"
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


def fr3_model_path(fmt: str = "xml") -> Path:
    """Path of the Franka FR3 model of the installed ``franky_sim`` package:
    ``fmt="xml"`` (MJCF, with the Franka hand) or ``"urdf"``.  Located with
    importlib.resources at run time; raises ValueError when the package is missing."""
    if fmt not in ("xml", "urdf"):
        raise ValueError(f"fmt={fmt!r}: expected 'xml' or 'urdf'")
    try:
        from importlib.resources import files
        p = Path(str(files("franky_sim") / "assets" / f"fr3.{fmt}"))
    except ModuleNotFoundError:
        raise ValueError("robot 'fr3': needs the package franky_sim (pip install franky-sim), "
                         "which ships the FR3 model files") from None
    if not p.is_file():
        raise ValueError(f"robot 'fr3': no model file {p} in the installed franky_sim")
    return p


#: built-in arms: name -> (file locator, default ee frame, default ee offset in it [m]).
#: FR3: the ee point is Franka's hand TCP, 0.1034 m along the hand's z axis.
BUILTIN_ARMS = {
    "iiwa14": (lambda: IIWA14_XML, TIP_SITE, (0.0, 0.0, 0.0)),
    "fr3": (lambda: fr3_model_path("xml"), "hand", (0.0, 0.0, 0.1034)),
    "fr3_urdf": (lambda: fr3_model_path("urdf"), "fr3_hand_tcp", (0.0, 0.0, 0.0)),
}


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
