"""MuJoCo simulation of the iiwa 14 table task: scene, sensors, closed loop, logs."""
from mpic.sim.scene import Box, DEFAULT_OBSTACLE, build_scene, build_scene_spec, task_frame  # noqa: F401
from mpic.sim.log import COLUMNS, SimLog, read_csv  # noqa: F401
from mpic.sim.sensors import FTSensor, JointSensor, LowPass, Measurement, RobotSensors  # noqa: F401
from mpic.sim.loop import (  # noqa: F401
    PAPER_IMPEDANCE, ConstantReference, FunctionReference, NumpyImpedanceController,
    PolynomialPathReference, Reference, SinusoidReference, Simulation, StepReference,
    default_task_reference, make_controller, run_closed_loop, simulate_main,
)
