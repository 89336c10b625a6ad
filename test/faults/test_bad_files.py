"""Bad files at start: robot descriptions, parameter YAML and scenarios with missing keys,
wrong types or lengths, negative masses, non-physical inertias, unreachable poses. Each is one
clear line naming the file, the key and what was expected, no traceback, a non-zero exit:
from ``arm-motion run`` and from each node that reads the file."""
import copy
import os
import subprocess
import sys

import pytest
import yaml

from nodeprobe import START_TIMEOUT, log_text

from arm_model import config_file


def _load(name):
    return yaml.safe_load(config_file(name).read_text())


def _set(*path):
    *keys, last, value = path

    def change(data):
        for key in keys:
            data = data[key]
        if value is _DELETE:
            del data[last]
        else:
            data[last] = value
    return change


_DELETE = object()
CONTROLLER = ("arm_controller", "ros__parameters")
SIMULATOR = ("arm_simulator", "ros__parameters")

# name: (source file, change, text naming the key, text saying what was expected)
ROBOTS = {
    "robot_missing_key": (_set("joints", 1, "link", "mass", _DELETE),
                          "joints[1] (joint2).link", "expected key 'mass'"),
    "robot_wrong_type": (_set("joints", 0, "link", "mass", "heavy"),
                         "joints[0] (joint1).link.mass", "expected a number, got 'heavy'"),
    "robot_wrong_length": (_set("joints", 2, "link", "com", [0.0, 0.0]),
                           "joints[2] (joint3).link.com", "expected a list of 3 numbers"),
    "robot_negative_mass": (_set("joints", 1, "link", "mass", -1.0),
                            "joints[1] (joint2).link.mass", "expected a number >= 0"),
    "robot_inertia": (_set("joints", 3, "link", "inertia", [1e-4, 1e-4, 1e-3, 0.0, 0.0, 0.0]),
                      "joints[3] (joint4).link.inertia", "expected principal moments obeying the "
                                                         "triangle inequality"),
    "robot_gravity": (_set("gravity", [0.0, -9.81]), "gravity", "expected a list of 3 numbers"),
}
SCENARIOS = {
    "scenario_missing_key": ("scenarios/step.yaml", _set("target_deg", _DELETE), "target",
                             "expected key 'target' (rad) or 'target_deg' (deg)"),
    "scenario_wrong_length": ("scenarios/step.yaml", _set("target_deg", [1, 2, 3, 4, 5]),
                              "target_deg", "expected a list of 6 numbers"),
    "scenario_wrong_type": ("scenarios/step.yaml", _set("duration", "long"), "duration",
                            "expected a number, got 'long'"),
    "scenario_unreachable": ("scenarios/pick_place.yaml",
                             _set("waypoints", 2, "position", [2.0, 0.0, 0.0]),
                             "segment waypoint 1 -> 2", "is unreachable"),
}
GAINS = {
    "gains_wrong_length": (_set(*CONTROLLER, "kp", [900.0] * 5),
                           "arm_controller.ros__parameters.kp", "expected 6 gains", "kp"),
    "gains_negative": (_set(*CONTROLLER, "kv", [60.0] * 5 + [-1.0]),
                       "arm_controller.ros__parameters.kv[5]", "expected a gain >= 0", "kv[5]"),
    "gains_wrong_type": (_set(*SIMULATOR, "rate_hz", "fast"),
                         "arm_simulator.ros__parameters.rate_hz", "expected a", "rate_hz"),
    "gains_not_numbers": (_set(*CONTROLLER, "kp", "stiff"),
                          "arm_controller.ros__parameters.kp", "expected a list of 6 numbers",
                          "kp"),
    "gains_unknown_node": (_set("arm_planer", {"ros__parameters": {}}), "arm_planer",
                           "expected one of the nodes", None),
}


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    """name -> path of every bad file, each one change away from a shipped one."""
    folder = tmp_path_factory.mktemp("bad")
    files = {}
    for name, (change, *_) in ROBOTS.items():
        files[name] = (_load("robot.yaml"), change)
    for name, (source, change, *_) in SCENARIOS.items():
        files[name] = (_load(source), change)
    for name, (change, *_) in GAINS.items():
        files[name] = (_load("gains.yaml"), change)
    paths = {}
    for name, (data, change) in files.items():
        data = copy.deepcopy(data)
        change(data)
        paths[name] = folder / f"{name}.yaml"
        paths[name].write_text(yaml.safe_dump(data, sort_keys=False))
    return paths


def _expectations():
    for name, (_, key, expected) in ROBOTS.items():
        yield name, "--robot", key, expected
    for name, (_, _, key, expected) in SCENARIOS.items():
        yield name, "--scenario", key, expected
    for name, (_, key, expected, _) in GAINS.items():
        yield name, "--gains", key, expected


@pytest.mark.timeout(120)
def test_arm_motion_run_names_file_key_and_expected_value(bad_files, tmp_path, ros_domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    runs = {}
    for name, option, key, expected in _expectations():
        scenario = [] if option == "--scenario" else ["--scenario", "step"]
        cmd = [sys.executable, "-m", "arm_motion", "run", option, str(bad_files[name]), *scenario,
               "--out", str(tmp_path / name), "--quiet", "--no-plots"]
        runs[name] = (subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True), key, expected)
    for name, (proc, key, expected) in runs.items():
        _, stderr = proc.communicate(timeout=90)
        assert proc.returncode == 2, (name, proc.returncode, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in stderr, (name, stderr)
        line = lines[0]
        assert line.startswith("arm-motion: error: ") and f"{name}.yaml" in line, (name, line)
        assert key in line and expected in line, (name, line)
        assert not (tmp_path / name / "logs").exists(), f"{name}: nodes were started"


@pytest.mark.timeout(120)
def test_nodes_name_file_key_and_expected_value(bad_files, launch):
    cases = []   # (executable, parameters, params file, texts the one error line must hold)
    for name, (_, key, expected) in ROBOTS.items():
        for exe in ("simulator", "controller", "planner"):
            if name in ("robot_missing_key", "robot_inertia") or exe == "simulator":
                cases.append((exe, {"robot_description_file": str(bad_files[name])}, None,
                              (f"{name}.yaml", key, expected)))
    for name, (_, _, key, expected) in SCENARIOS.items():
        cases.append(("planner", {"scenario_file": str(bad_files[name])}, None,
                      (f"{name}.yaml", key, expected)))
    for name, exe in (("gains_wrong_length", "controller"), ("gains_negative", "controller"),
                      ("gains_wrong_type", "simulator")):
        _, _, expected, parameter = GAINS[name]
        cases.append((exe, None, bad_files[name], (f"{name}.yaml", f"{parameter}: {expected}")))
    procs = [(launch(exe, parameters=parameters, params_file=params, name=f"{exe}_{i}"), texts)
             for i, (exe, parameters, params, texts) in enumerate(cases)]
    for proc, texts in procs:
        code = proc.wait(START_TIMEOUT + 30.0)
        log = log_text(proc)
        assert code not in (None, 0), (proc.name, code, log)
        assert "Traceback" not in log, (proc.name, log)
        errors = [x for x in log.splitlines() if x.startswith(("[FATAL]", "[ERROR]"))]
        assert len(errors) == 1, (proc.name, log)
        assert all(text in errors[0] for text in texts), (proc.name, texts, errors[0])


@pytest.mark.timeout(60)
def test_a_node_names_the_parameter_file_of_a_bad_value(bad_files, launch):
    proc = launch("controller", params_file=bad_files["gains_wrong_length"])
    assert proc.wait(START_TIMEOUT) == 2
    assert "gains_wrong_length.yaml" in log_text(proc)
