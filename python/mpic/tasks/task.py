"""The whole task file: :class:`TaskConfig` (its sections; the builders come from
:mod:`mpic.tasks.builders`)."""
from __future__ import annotations

from typing import Optional

from pydantic import Field

from mpic.tasks.builders import TaskBuilders
from mpic.tasks.fields import _Base
from mpic.tasks.sections_control import ControllerConfig, ImpedanceConfig, RobotConfig, TankConfig
from mpic.tasks.sections_scene import (ArmControllerConfig, LimitsConfig, PushConfig, ReferenceConfig, SceneConfig,
                                      SensorsConfig)


class TaskConfig(TaskBuilders, _Base):
    """A whole task file (see the module docstring for the API)."""
    name: Optional[str] = None
    description: Optional[str] = None
    duration: float = Field(10.0, gt=0)          # simulated time [s]
    seed: int = 0
    robot: RobotConfig = Field(default_factory=RobotConfig)
    impedance: ImpedanceConfig = Field(default_factory=ImpedanceConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    limits: LimitsConfig = Field(default_factory=LimitsConfig)
    reference: ReferenceConfig = Field(default_factory=ReferenceConfig)
    scene: SceneConfig = Field(default_factory=SceneConfig)
    tank: Optional[TankConfig] = None
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    arm_controller: ArmControllerConfig = Field(default_factory=ArmControllerConfig)
    push: Optional[PushConfig] = None

    _base_dir: Optional[str] = None
    _source: str = "task"
