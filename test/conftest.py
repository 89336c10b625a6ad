"""Shared fixtures. Node tests isolate themselves on a unique ROS_DOMAIN_ID per run."""
import os

import numpy as np
import pytest

# DDS discovery never leaves this machine, even for a test that forgets.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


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
