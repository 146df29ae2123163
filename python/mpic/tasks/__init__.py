"""YAML task files: one schema (:mod:`mpic.tasks.schema`) that validates a task and builds the
objects of the layers below it (controller, limits, reference, arm, simulation).  Nothing below
imports it."""
from mpic.tasks.schema import *  # noqa: F401,F403
from mpic.tasks.schema import MPIC_SETTINGS_FIELDS, __all__, arm_settings_fields  # noqa: F401
