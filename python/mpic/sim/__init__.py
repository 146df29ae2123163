"""The MuJoCo simulation: scene, sensor model, closed loop, disturbances, video (the ``sim`` extra)."""
from mpic.sim.disturbances import HandPush  # noqa: F401
from mpic.sim.scene import Box, DEFAULT_OBSTACLE, build_scene, build_scene_spec, task_frame  # noqa: F401
from mpic.sim.sensors import FTSensor, JointSensor, LowPass, Measurement, RobotSensors  # noqa: F401
from mpic.sim.simulation import Simulation, StepTimes, run_closed_loop  # noqa: F401
