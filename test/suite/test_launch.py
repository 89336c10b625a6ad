"""launch/arm.launch.py without a ROS install: it compiles, and run against recording stand-ins
for ``launch`` / ``launch_ros`` it starts the three nodes with the parameters the arguments say.

The stand-ins mirror the documented signatures (DeclareLaunchArgument(name, *, default_value,
description, choices), OpaqueFunction(*, function), LaunchConfiguration(name).perform(context),
launch_ros.actions.Node(**kwargs), RegisterEventHandler(event_handler),
launch.event_handlers.OnProcessExit(*, target_action, on_exit), EmitEvent(*, event),
launch.events.Shutdown(*, reason)); keyword-only arguments make a wrong call fail here too.
"""
import ast
import importlib.util
import py_compile
import sys
import types
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "launch" / "arm.launch.py"
SHARE = ROOT  # share/arm_motion holds config/ as the source tree does


class _Context:
    def __init__(self, arguments):
        self.launch_configurations = dict(arguments)


def _stand_ins():
    created = {"nodes": []}

    class LaunchDescription:
        def __init__(self, initial_entities=None):
            self.entities = list(initial_entities or [])

    class DeclareLaunchArgument:
        def __init__(self, name, *, default_value=None, description=None, choices=None):
            self.name, self.default_value, self.choices = name, default_value, choices
            self.description = description

    class OpaqueFunction:
        def __init__(self, *, function, args=None, kwargs=None):
            self.function = function

    class LaunchConfiguration:
        def __init__(self, variable_name, *, default=None):
            self.name = variable_name

        def perform(self, context):
            return context.launch_configurations[self.name]

    class Node:
        def __init__(self, *, executable, package=None, name=None, namespace=None,
                     parameters=None, remappings=None, arguments=None, output="log",
                     **kwargs):
            self.executable = executable
            created["nodes"].append({"executable": executable, "package": package, "name": name,
                                     "parameters": parameters, "output": output,
                                     "additional_env": kwargs.get("additional_env"),
                                     "prefix": kwargs.get("prefix")})

    class RegisterEventHandler:
        def __init__(self, event_handler, **kwargs):
            created.setdefault("handlers", []).append(event_handler)

    class OnProcessExit:
        def __init__(self, *, target_action=None, on_exit=None, **kwargs):
            self.target_action, self.on_exit = target_action, on_exit

    class EmitEvent:
        def __init__(self, *, event, **kwargs):
            self.event = event

    class Shutdown:
        def __init__(self, *, reason="reason not given", **kwargs):
            self.reason = reason

    def get_package_share_directory(package):
        assert package == "arm_motion"
        return str(SHARE)

    modules = {
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch.event_handlers": types.ModuleType("launch.event_handlers"),
        "launch.events": types.ModuleType("launch.events"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
        "ament_index_python": types.ModuleType("ament_index_python"),
        "ament_index_python.packages": types.ModuleType("ament_index_python.packages"),
    }
    modules["launch"].LaunchDescription = LaunchDescription
    modules["launch.actions"].DeclareLaunchArgument = DeclareLaunchArgument
    modules["launch.actions"].OpaqueFunction = OpaqueFunction
    modules["launch.actions"].RegisterEventHandler = RegisterEventHandler
    modules["launch.actions"].EmitEvent = EmitEvent
    modules["launch.event_handlers"].OnProcessExit = OnProcessExit
    modules["launch.events"].Shutdown = Shutdown
    modules["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    modules["launch_ros.actions"].Node = Node
    modules["ament_index_python.packages"].get_package_share_directory = \
        get_package_share_directory
    return modules, created, (DeclareLaunchArgument, OpaqueFunction)


def _launch(monkeypatch, arguments):
    """Load the launch file with the stand-ins and run it as ``ros2 launch`` would."""
    modules, created, (declare, opaque) = _stand_ins()
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("arm_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = _Context(arguments)
    declared = {}
    for entity in description.entities:
        if isinstance(entity, declare):
            declared[entity.name] = entity
            context.launch_configurations.setdefault(entity.name, entity.default_value)
            value = context.launch_configurations[entity.name]
            if entity.choices is not None and value not in entity.choices:
                raise RuntimeError(f"argument {entity.name}: {value!r} not in {entity.choices}")
        elif isinstance(entity, opaque):
            entity.function(context)
    nodes = {node["executable"]: node for node in created["nodes"]}
    nodes["handlers"] = created.get("handlers", [])
    return declared, nodes


def test_launch_file_compiles_and_names_the_three_executables():
    py_compile.compile(str(LAUNCH_FILE), doraise=True)
    tree = ast.parse(LAUNCH_FILE.read_text())
    nodes = [call for call in ast.walk(tree) if isinstance(call, ast.Call)
             and getattr(call.func, "id", None) == "Node"]
    executables = {kw.value.value for call in nodes for kw in call.keywords
                   if kw.arg == "executable"}
    assert executables == {"planner", "controller", "simulator"}
    assert "gains.yaml" in {node.value for node in ast.walk(tree)
                            if isinstance(node, ast.Constant)}


def test_defaults_start_the_nodes_with_the_parameter_file(monkeypatch):
    declared, nodes = _launch(monkeypatch, {})
    assert set(declared) == {"controller", "scenario", "mode", "duration", "dds_interfaces"}
    nodes.pop("handlers")
    assert set(nodes) == {"planner", "controller", "simulator"}
    gains = yaml.safe_load((ROOT / "config" / "gains.yaml").read_text())
    params_file = f"{SHARE}/config/gains.yaml"
    for executable, node in nodes.items():
        assert node["package"] == "arm_motion"
        # the node name is the key of its section in gains.yaml, or the file would not apply
        assert node["name"] in gains
        assert node["parameters"][0] == params_file
        # DDS interfaces: whatever the launching shell says (loopback unless it says more)
        assert node["additional_env"] is None
    # the defaults are the file's own values
    assert nodes["controller"]["parameters"][1] == {
        "control_law": gains["arm_controller"]["ros__parameters"]["control_law"],
        "wait_for_trajectory": True, "use_sim_time": True}
    assert nodes["planner"]["parameters"][1] == {
        "scenario_file": gains["arm_planner"]["ros__parameters"]["scenario_file"],
        "use_sim_time": True}
    # the arm starts where the scenario starts (the simulator reads the planner's scenario,
    # test/nodes/test_ros_user.py) and runs for its duration
    from arm_planner.scenario import load_scenario
    scenario_file = gains["arm_planner"]["ros__parameters"]["scenario_file"]
    scenario = load_scenario(scenario_file)
    simulator = nodes["simulator"]["parameters"][1]
    assert simulator["mode"] == gains["arm_simulator"]["ros__parameters"]["mode"]
    assert simulator["scenario_file"] == scenario_file
    assert gains["arm_simulator"]["ros__parameters"]["initial_positions"] == []
    assert max(abs(x) for x in scenario.initial_positions) > 0.1  # pick_place: not home
    assert simulator["duration"] == scenario.duration


def test_arguments_reach_the_node_parameters(monkeypatch):
    _, nodes = _launch(monkeypatch, {"controller": "pdg", "scenario": "step",
                                     "mode": "realtime"})
    # the controller's loop_mode follows the simulator's mode (issue: it stayed at lockstep,
    # so the sampled-stability check used the lockstep bound in a realtime run)
    assert nodes["controller"]["parameters"][1] == {"control_law": "pdg",
                                                    "wait_for_trajectory": True,
                                                    "use_sim_time": True,
                                                    "loop_mode": "realtime"}
    assert nodes["planner"]["parameters"][1] == {"scenario_file": "scenarios/step.yaml",
                                                 "use_sim_time": True}
    assert nodes["simulator"]["parameters"][1] == {"mode": "realtime",
                                                   "scenario_file": "scenarios/step.yaml",
                                                   "duration": 2.0, "use_sim_time": False}


def test_every_follower_takes_its_leaders_value_in_the_launch(monkeypatch):
    """Param.follows, as the orchestrator applies it: whatever the arguments, each node the
    launch starts gets the leader's value of every parameter that follows another."""
    from arm_motion.schemas import SCHEMAS
    gains = yaml.safe_load((ROOT / "config" / "gains.yaml").read_text())
    for mode in ("lockstep", "realtime"):
        _, nodes = _launch(monkeypatch, {"mode": mode, "scenario": "step"})
        given = {node["name"]: {**gains[node["name"]]["ros__parameters"],
                                **node["parameters"][1]}
                 for key, node in nodes.items() if key != "handlers"}
        followers = [(node, p) for node, schema in SCHEMAS.items() if node in given
                     for p in schema if p.follows]
        assert followers
        for node, param in followers:
            leader, name = param.follows.split(".")
            assert given[node][param.name] == given[leader][name], (mode, node, param.name)


def test_the_nodes_clocks_follow_the_simulators_clock(monkeypatch):
    """Issue 18.4: the nodes compared stamps with sim time but ran with use_sim_time false. In
    the launch the planner's and controller's clocks follow /clock; the simulator, its source,
    does not (as Gazebo's server), whatever config/gains.yaml says (rclpy's default, false)."""
    gains = yaml.safe_load((ROOT / "config" / "gains.yaml").read_text())
    assert {gains[node]["ros__parameters"]["use_sim_time"] for node in gains} == {False}
    _, nodes = _launch(monkeypatch, {})
    assert {key: nodes[key]["parameters"][1]["use_sim_time"]
            for key in ("planner", "controller", "simulator")} == {
        "planner": True, "controller": True, "simulator": False}


def test_the_loop_shares_one_cpu_as_under_arm_motion_run(monkeypatch):
    """The simulator and the controller on one CPU (the last), the planner on the others:
    the placement arm-motion run gives them (lockstep 390-746 steps/s under ros2 launch
    without it, 3,078 with it)."""
    import os
    import shutil
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2 or shutil.which("taskset") is None:
        pytest.skip("one CPU or no taskset: nothing to share")
    _, nodes = _launch(monkeypatch, {"scenario": "step"})
    assert nodes["simulator"]["prefix"] == nodes["controller"]["prefix"] == \
        f"taskset -c {cpus[-1]}"
    assert nodes["planner"]["prefix"] == "taskset -c " + ",".join(map(str, cpus[:-1]))
    from arm_motion.processes import loop_cpu
    assert loop_cpu() == cpus[-1]  # the CPU arm-motion run gives the loop


def test_a_scenario_path_is_kept(monkeypatch, tmp_path):
    path = tmp_path / "my_scenario.yaml"
    path.write_text(yaml.safe_dump({"type": "step", "duration": 1.5, "target_deg": [10] * 6,
                                    "initial_positions_deg": [5] * 6}))
    _, nodes = _launch(monkeypatch, {"scenario": str(path)})
    assert nodes["planner"]["parameters"][1] == {"scenario_file": str(path),
                                                 "use_sim_time": True}
    simulator = nodes["simulator"]["parameters"][1]
    assert simulator["duration"] == 1.5 and simulator["scenario_file"] == str(path)


def test_a_bad_choice_is_refused(monkeypatch):
    with pytest.raises(RuntimeError, match="argument controller: 'pid'"):
        _launch(monkeypatch, {"controller": "pid"})


def test_the_launch_ends_with_the_simulator_whatever_its_duration(monkeypatch):
    _, nodes = _launch(monkeypatch, {"scenario": "step"})
    [handler] = nodes["handlers"]
    # OnProcessExit of the simulator's own action, emitting a Shutdown of the whole launch
    assert handler.target_action.executable == "simulator"
    [emit] = handler.on_exit(types.SimpleNamespace(returncode=0), None)
    assert type(emit.event).__name__ == "Shutdown" and "arm_simulator" in emit.event.reason
    # a failed simulator fails the launch: launch sets a non-zero return code when an event
    # handler raises (it ended with 0, the planner and controller left running)
    with pytest.raises(RuntimeError, match="arm_simulator exited with code 1"):
        handler.on_exit(types.SimpleNamespace(returncode=1), None)
    # duration 0 (forever) too: a simulator that dies must not leave the planner and the
    # controller running (it did: the handler was registered only for a positive duration)
    _, forever = _launch(monkeypatch, {"scenario": "step", "duration": "0"})
    [handler] = forever["handlers"]
    assert handler.target_action.executable == "simulator"
    assert forever["simulator"]["parameters"][1]["duration"] == 0.0
    _, longer = _launch(monkeypatch, {"scenario": "step", "duration": "7.5"})
    assert longer["simulator"]["parameters"][1]["duration"] == 7.5 and longer["handlers"]


def test_dds_interfaces_reach_every_node_and_a_bad_value_is_refused(monkeypatch):
    _, nodes = _launch(monkeypatch, {"dds_interfaces": "192.168.7.20"})
    nodes.pop("handlers")
    assert {name: node["additional_env"] for name, node in nodes.items()} == {
        name: {"ARM_MOTION_DDS_INTERFACES": "192.168.7.20"}
        for name in ("planner", "controller", "simulator")}
    with pytest.raises(ValueError, match="ARM_MOTION_DDS_INTERFACES='eth0': expected"):
        _launch(monkeypatch, {"dds_interfaces": "eth0"})
