"""The closed loop in one process (ROS-free): its settings as one value and the runner.

``LoopSettings`` (``arm_loop.settings``) describes a run: built from the nodes' parameters by
``LoopSettings.from_parameters``, or field by field; ``run_closed_loop`` (``arm_loop.run``)
runs it. The orchestrator (both transports) and the sweep build the same value.
"""
from arm_loop.run import ENGINES, LoopResult, run_closed_loop
from arm_loop.settings import (HOLDS, ControllerSettings, LoopSettings, PlantSettings,
                               SettingsError)

__all__ = ["ENGINES", "HOLDS", "ControllerSettings", "LoopResult", "LoopSettings",
           "PlantSettings", "SettingsError", "run_closed_loop"]
