"""The controller of a control loop by name: ``"ic"`` (eq. 6 as the state feedback of eq. 14) or
``"mpic"`` (eq. 15-25), both the C++ core's.  The simulation and the robot drivers build their
controller here; a task file builds it with :meth:`mpic.tasks.TaskConfig.make_controller`."""
from __future__ import annotations

from mpic import _core, paper
from mpic.references import M_TASK

__all__ = ["PAPER_IMPEDANCE", "STATUS_BRAKE", "make_controller", "safety_messages"]

#: status logged for a step where the loop applied its braking command (the value of
#: mpic.Status.STALE_INPUT, the core's status for "stale input: braking command")
STATUS_BRAKE = int(_core.Status.STALE_INPUT.value)

#: impedance of the paper, section IV-B (defined in mpic.paper)
PAPER_IMPEDANCE = paper.PAPER_IMPEDANCE


def make_controller(kind: str = "ic", impedance: dict | None = None, dt: float = 0.002,
                    horizon: int = 5, limits=None, weight=None):
    """Build ``"ic"`` (:class:`mpic.ImpedanceController`) or ``"mpic"`` (:class:`mpic.MPIC`) of
    the impedance ``{mass, damping, stiffness}`` (default: the paper's) on the 6-D task."""
    imp = dict(PAPER_IMPEDANCE if impedance is None else impedance)
    for k in ("mass", "damping", "stiffness"):
        if k not in imp:
            raise ValueError(f"impedance: missing {k!r} (need mass, damping, stiffness)")
    if kind == "ic":
        return _core.ImpedanceController(_core.Impedance(imp["mass"], imp["damping"], imp["stiffness"]))
    if kind == "mpic":
        if limits is None:
            limits = _core.Limits(M_TASK)
        return _core.MPIC(_core.Impedance(imp["mass"], imp["damping"], imp["stiffness"]),
                          dt=dt, horizon=horizon, limits=limits, weight=weight)
    raise ValueError(f"kind={kind!r}: expected 'ic' or 'mpic'")


def safety_messages(arm_controller, joint_names=None) -> list[str]:
    """The messages of :meth:`Simulation.safety_messages` from an ``mpic.ArmController``'s
    ``events()`` (the simulation and the drivers)."""
    e = arm_controller.events()
    dt = float(arm_controller.settings.dt)
    names = list(joint_names or [])

    def joint(i: int) -> str:
        return f"joint {i + 1}" + (f" ({names[i]})" if 0 <= i < len(names) else "")

    out = []
    if e["joint_limit_steps"]:
        out.append(f"{joint(e['joint_limit_joint'])} at its limit from t = {e['joint_limit_t']:.3f} s "
                   f"(its range less the margin; held back {e['joint_limit_steps'] * dt:.2f} s in all)")
    if e["joint_velocity_steps"]:
        out.append(f"{joint(e['joint_velocity_joint'])} at its limit from t = {e['joint_velocity_t']:.3f} s "
                   f"(velocity limit; held back {e['joint_velocity_steps'] * dt:.2f} s in all)")
    if e.get("task_velocity_steps"):
        out.append(f"task speed bound held from t = {e['task_velocity_t']:.3f} s (IC safety filter; "
                   f"held back {e['task_velocity_steps'] * dt:.2f} s in all)")
    if e["singular_steps"]:
        out.append(f"singular pose from t = {e['singular_t']:.3f} s (damped inverse active "
                   f"{e['singular_steps'] * dt:.2f} s in all)")
    if e.get("collision_joint", -1) >= 0:           # (CD3), docs/safety-edges.md
        react = ("stopped (braking)" if e["collision_reaction"] == "stop"
                 else "compliant: zero stiffness, gravity held")
        out.append(f"collision at t = {e['collision_t']:.3f} s ({joint(e['collision_joint'])}: unexplained "
                   f"torque rose by {abs(e['collision_torque']):.1f} N m, threshold "
                   f"{e['collision_threshold']:.1f} N m; {react} until the controller is reset)")
    if e.get("mismatch_steps", 0):                   # (CD4)
        react = ("stopped (braking)" if e["mismatch_reaction"] == "stop"
                 else f"kept running, flagged {e['mismatch_steps'] * dt:.2f} s in all")
        out.append(f"model mismatch at t = {e['mismatch_t']:.3f} s ({joint(e['mismatch_joint'])}: sustained "
                   f"unexplained torque {e['mismatch_torque']:+.1f} N m, threshold "
                   f"{e['mismatch_threshold']:.1f} N m; {react}; check the payload, the model, the joint friction)")
    return out
