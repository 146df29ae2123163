"""Controller-side robot model (Pinocchio) and task-space linearization."""
from mpic.robot.model import LWA, RobotModel, rotation_error  # noqa: F401
