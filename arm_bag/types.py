"""The suite's message types in a bag, the topics it records, and the bag's error."""
from __future__ import annotations

from arm_ros import contract


def typestore():
    """rosbags' ROS 2 Jazzy type store: every message type the bags hold."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
PATH = "nav_msgs/msg/Path"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"
DECODED_TYPES = (JOINT_STATE, FLOAT64_MULTI_ARRAY, JOINT_TRAJECTORY, PATH, CLOCK, STRING)

# Every topic the suite's nodes publish: name -> (type, QoS kind name). The recorder's default.
SUITE_TOPICS: dict[str, tuple[str, str]] = {t.name: (t.type, t.qos.name) for t in contract.RECORDED}


class BagError(RuntimeError):
    """A bag that cannot be read or recovered; the message names the bag and the topic or field."""
