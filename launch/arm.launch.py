"""Start the suite's three nodes with config/gains.yaml (ROS 2 Jazzy, after ``colcon build``).

    ros2 launch arm_motion arm.launch.py controller:=pdg scenario:=step mode:=realtime

Launch arguments:
  controller  ctc | pdg               -> arm_controller's control_law
  scenario    a name (pick_place, step: config/scenarios/<name>.yaml) or a YAML file path
              (absolute, or relative to the package's config/ folder) -> arm_planner's
              scenario_file
  mode        lockstep | realtime     -> arm_simulator's mode
Anything not given keeps the value of config/gains.yaml, except what the scenario decides:
the simulator starts the arm where the scenario starts (initial_positions) and runs for the
planned duration, and the controller waits for the planned trajectory before it acts.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "arm_motion"


def scenario_file(value: str) -> str:
    """A scenario name -> scenarios/<name>.yaml (relative to config/); a path is kept."""
    if value.endswith((".yaml", ".yml")) or os.sep in value:
        return value
    return f"scenarios/{value}.yaml"


def _nodes(context):
    # Resolved at launch time so that the scenario argument can be a name or a path.
    params_file = os.path.join(get_package_share_directory(PACKAGE), "config", "gains.yaml")
    controller = LaunchConfiguration("controller").perform(context)
    scenario = LaunchConfiguration("scenario").perform(context)
    mode = LaunchConfiguration("mode").perform(context)
    start, duration = scenario_start(scenario_file(scenario), params_file)
    # A parameter dictionary after the file overrides the file's value for that node.
    return [
        Node(package=PACKAGE, executable="planner", name="arm_planner", output="screen",
             parameters=[params_file, {"scenario_file": scenario_file(scenario)}]),
        Node(package=PACKAGE, executable="controller", name="arm_controller", output="screen",
             parameters=[params_file, {"control_law": controller, "wait_for_trajectory": True}]),
        Node(package=PACKAGE, executable="simulator", name="arm_simulator", output="screen",
             parameters=[params_file, {"mode": mode, "initial_positions": start,
                                       "duration": duration}]),
    ]


def scenario_start(scenario: str, params_file: str) -> tuple[list[float], float]:
    """(initial joint positions rad, run duration s) of a scenario as the planner plans it."""
    import yaml
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario
    planner = yaml.safe_load(open(params_file))["arm_planner"]["ros__parameters"]
    loaded = load_scenario(scenario)
    plan = make_plan(loaded, _robot(planner.get("robot_description_file", "")),
                     planner.get("spline", "clamped"), planner.get("points_per_segment", 10))
    return [float(x) for x in loaded.initial_positions], float(plan.duration)


def _robot(description: str):
    from arm_ros.nodeutil import load_robot
    return load_robot(description)


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="ctc", choices=["ctc", "pdg"],
                              description="Control law: computed torque (ctc) or PD plus "
                                          "gravity (pdg)"),
        DeclareLaunchArgument("scenario", default_value="pick_place",
                              description="Scenario name (config/scenarios/<name>.yaml) or "
                                          "YAML file"),
        DeclareLaunchArgument("mode", default_value="lockstep", choices=["lockstep", "realtime"],
                              description="Simulator clock: lockstep with the controller, or "
                                          "real time"),
        OpaqueFunction(function=_nodes),
    ])
