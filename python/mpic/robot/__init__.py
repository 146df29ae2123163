"""Controller-side robot model (Pinocchio), task-space linearization, any-arm loading."""
from mpic.robot.model import LWA, RobotModel, rotation_error  # noqa: F401
from mpic.robot.arm import Arm, load_arm, resolve_model  # noqa: F401
