"""Start the suite's three nodes with config/gains.yaml (ROS 2 Jazzy, after ``colcon build``).

    ros2 launch arm_motion arm.launch.py controller:=pdg scenario:=step mode:=realtime

Launch arguments:
  controller  ctc | pdg               -> arm_controller's control_law
  scenario    a name (pick_place, step: config/scenarios/<name>.yaml) or a YAML file path
              (absolute, or relative to the package's config/ folder) -> arm_planner's and
              arm_simulator's scenario_file (the simulator starts the arm where it starts)
  mode        lockstep | realtime     -> arm_simulator's mode (and arm_controller's loop_mode,
              which follows it: one setting, one value)
  duration    sim time s to run; '' (default) = the scenario's planned duration; 0 = forever
  dds_interfaces  loopback | all | a comma list of this machine's IPv4 addresses -> every
              node's ARM_MOTION_DDS_INTERFACES (default "": the environment's value, else
              loopback: no other host can reach the nodes; see README, Security)
Anything not given keeps the value of config/gains.yaml. The controller waits for the
planned trajectory before it acts. The planner and the controller run with use_sim_time true
(their clocks follow the simulator's /clock), the simulator, /clock's source, with false. The launch ends when the simulator does (its duration
reached, a signal, or a failure, which makes ros2 launch exit non-zero), with duration:=0 too.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from arm_control.laws import LAWS, MODES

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
    scenario = scenario_file(LaunchConfiguration("scenario").perform(context))
    mode = LaunchConfiguration("mode").perform(context)
    given = LaunchConfiguration("duration").perform(context)
    duration = planned_duration(scenario, params_file) if given == "" else float(given)
    env = interfaces_env(LaunchConfiguration("dds_interfaces").perform(context))
    # A parameter dictionary after the file overrides the file's value for that node.
    # use_sim_time: the nodes' clocks follow the simulator's /clock (it is the clock's source)
    overrides = follow_through(params_file, {
        "arm_planner": {"scenario_file": scenario, "use_sim_time": True},
        "arm_controller": {"control_law": controller, "wait_for_trajectory": True,
                           "use_sim_time": True},
        "arm_simulator": {"mode": mode, "scenario_file": scenario, "duration": duration,
                          "use_sim_time": False}})
    loop, others = cpu_prefixes()
    simulator = Node(package=PACKAGE, executable="simulator", name="arm_simulator",
                     output="screen", parameters=[params_file, overrides["arm_simulator"]],
                     additional_env=env, prefix=loop)
    actions = [
        Node(package=PACKAGE, executable="planner", name="arm_planner", output="screen",
             parameters=[params_file, overrides["arm_planner"]], additional_env=env,
             prefix=others),
        Node(package=PACKAGE, executable="controller", name="arm_controller", output="screen",
             parameters=[params_file, overrides["arm_controller"]], additional_env=env,
             prefix=loop),
        simulator,
    ]
    # the run ends with the simulator, whatever ended it (its duration, a failure, a signal):
    # the planner and controller would otherwise go on with no plant (duration 0 included)
    actions.append(RegisterEventHandler(OnProcessExit(target_action=simulator,
                                                      on_exit=simulator_ended)))
    return actions


def cpu_prefixes() -> tuple[str | None, str | None]:
    """(the simulator's and controller's prefix, the planner's): the closed loop's two
    processes on one CPU, the last this launch may use, the planner on the others, as
    ``arm-motion run`` places them (arm_motion.processes.share_one_cpu). The lockstep loop is a
    ping-pong: on one CPU each process hands the CPU to the other as it blocks, instead of
    waking an idle one (lockstep ran at 390-746 steps/s under ros2 launch without it, 3,078
    under arm-motion run with it). None, None on one CPU or without taskset."""
    import shutil
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2 or shutil.which("taskset") is None:
        return None, None
    return f"taskset -c {cpus[-1]}", "taskset -c " + ",".join(str(c) for c in cpus[:-1])


def simulator_ended(event, _context):
    """The simulator's exit ends the launch; a failed one (exit code not 0) makes the launch
    exit non-zero too: launch sets its return code when an event handler raises."""
    if event.returncode not in (0, None):
        raise RuntimeError(f"arm_simulator exited with code {event.returncode}: the run failed "
                           f"(its log above says why)")
    return [EmitEvent(event=Shutdown(reason="arm_simulator ended the run"))]


def follow_through(params_file: str, overrides: dict) -> dict:
    """The launch's overrides of each node's parameters, plus those that one setting's one
    value across the nodes asks for (``arm_loop.settings.follow``: mode:=realtime is the
    controller's loop_mode too, the simulator's rate its rate_hz)."""
    import yaml

    from arm_loop.settings import follow
    with open(params_file) as handle:
        document = yaml.safe_load(handle)
    merged = {node: {**document[node]["ros__parameters"], **values}
              for node, values in overrides.items()}
    for node, name in follow(merged):
        overrides[node][name] = merged[node][name]
    return overrides


def interfaces_env(value: str) -> dict | None:
    """The dds_interfaces argument as the nodes' environment (checked first); None for "":
    the nodes then read ARM_MOTION_DDS_INTERFACES from the launching shell, if set."""
    from arm_ros.transport import INTERFACES_VARIABLE, parse_interfaces
    if not value:
        return None
    parse_interfaces(value)  # ValueError naming the variable and what it accepts
    return {INTERFACES_VARIABLE: value}


def planned_duration(scenario: str, params_file: str) -> float:
    """The run's sim time s: the scenario as the planner plans it, with the file's planner
    parameters."""
    import yaml
    from arm_model import Robot
    from arm_model.paths import resolve_config_path
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario
    with open(params_file) as handle:
        planner = yaml.safe_load(handle)["arm_planner"]["ros__parameters"]
    robot = Robot.from_yaml(resolve_config_path(planner.get("robot_description_file", ""),
                                                "robot.yaml"))
    plan = make_plan(load_scenario(scenario, robot), robot, planner.get("spline", "clamped"),
                     planner.get("points_per_segment", 10))
    return float(plan.duration)


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="ctc", choices=list(LAWS),
                              description="Control law: computed torque (ctc) or PD plus "
                                          "gravity (pdg)"),
        DeclareLaunchArgument("scenario", default_value="pick_place",
                              description="Scenario name (config/scenarios/<name>.yaml) or "
                                          "YAML file"),
        DeclareLaunchArgument("mode", default_value="lockstep", choices=list(MODES),
                              description="Simulator clock: lockstep with the controller, or "
                                          "real time"),
        DeclareLaunchArgument("duration", default_value="",
                              description="Sim time to run, s ('' = the scenario's planned "
                                          "duration, 0 = forever: the launch then never ends)"),
        DeclareLaunchArgument("dds_interfaces", default_value="",
                              description="DDS network interfaces of the nodes: loopback (no "
                                          "other host can reach them), all, or a comma list of "
                                          "this machine's IPv4 addresses; empty: "
                                          "ARM_MOTION_DDS_INTERFACES, else loopback"),
        OpaqueFunction(function=_nodes),
    ])
