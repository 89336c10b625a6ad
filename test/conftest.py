"""Shared fixtures. Node tests isolate themselves on a unique ROS_DOMAIN_ID per run."""
import os
import sys
from pathlib import Path

import numpy as np
import pytest

# DDS discovery never leaves this machine, even for a test that forgets.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# the node tests' probe and helpers (test/nodes/nodeprobe.py), for every test folder
sys.path.insert(0, str(Path(__file__).resolve().parent / "nodes"))


# Tests that start ROS nodes, processes of the suite or a colcon build: `make test` runs them,
# `make test-fast` (-m "not slow") does not.
_ROS_FIXTURES = {"launch", "probe", "ros_context", "ros_domain", "domain_env"}
_ROS_FOLDERS = {"nodes", "faults"}
# a build; runs, viewers and chromium; a Dask scheduler and workers
_SLOW_FILES = {"test_colcon.py", "test_view.py", "test_cluster.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = Path(str(item.fspath))
        if (_ROS_FIXTURES & set(getattr(item, "fixturenames", ())) or path.parent.name in
                _ROS_FOLDERS or path.name in _SLOW_FILES):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def robot():
    from arm_model import Robot
    return Robot.default()


@pytest.fixture(scope="session")
def friction_robot():
    from arm_model import Robot, config_file
    return Robot.from_yaml(config_file("robot_friction.yaml"))


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture
def ros_domain():
    """A fresh ROS_DOMAIN_ID for one test, with discovery on localhost only."""
    from arm_motion.processes import fresh_domain_id, release_domain_id
    domain = fresh_domain_id()
    yield domain
    release_domain_id(domain)


@pytest.fixture
def domain_env(monkeypatch, ros_domain):
    """The test's fresh domain in the environment, for an orchestrator run in the test."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture
def launch(tmp_path, ros_domain):
    """Start suite executables on the test's domain; every one is ended by PID afterwards.

    ``launch("simulator", parameters={...}, params_file=...)`` returns a NodeProcess.
    """
    from arm_motion.processes import NodeProcess, command, ros_environment
    started = []

    def start(executable, parameters=None, params_file=None, name=None, args=None):
        proc = NodeProcess(name or executable, command(executable, parameters, params_file, args),
                           ros_environment(ros_domain), tmp_path / "logs")
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop(interrupt_timeout=3.0, terminate_timeout=2.0)


@pytest.fixture
def ros_context(ros_domain):
    """An rclpy context of the test process itself, on the test's domain."""
    rclpy = pytest.importorskip("rclpy")
    from arm_ros.transport import use_fastdds_profile
    use_fastdds_profile()  # the suite's own transport policy: loopback only by default
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    yield context
    context.try_shutdown()


@pytest.fixture
def probe(ros_context):
    """The test's own node on its domain (nodeprobe.Probe), closed afterwards."""
    from nodeprobe import Probe
    p = Probe(ros_context)
    yield p
    p.close()
