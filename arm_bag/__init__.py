"""Reading the suite's rosbag2 bags (MCAP storage) into numpy arrays, and recovering killed ones.

ROS-free: messages are decoded with the ``rosbags`` library and its ROS 2 Jazzy type store, so
the metrics, the plots and the tests work on a machine without rclpy.

Times are seconds. ``stamp`` arrays are the message header stamps (simulation time for the
suite); ``receive_time`` arrays are the bag timestamps (when the recorder received the message,
its node clock). Integer nanosecond stamps (``stamp_ns``) are kept beside the float seconds so
that topics are joined exactly, never by comparing floats.

A recorder killed by SIGKILL leaves an MCAP file without its summary and footer and no
``metadata.yaml``; ``rosbags`` refuses such a bag. ``recover_bag`` rebuilds a readable bag from
the complete records at the start of that file (see its docstring); also from the shell:
``python -m arm_bag recover BAG_DIR``.
"""
from arm_bag.read import (ArraySeries, Bag, ClockSeries, JointStateSeries, PlannedPath,
                          Tracking, Trajectory, join_tracking, planned_positions, read_bag)
from arm_bag.recover import Recovery, recover_bag
from arm_bag.types import SUITE_TOPICS, BagError
from arm_bag.write import BagWriter, check_topics, offered_qos

__all__ = ["ArraySeries", "Bag", "BagError", "BagWriter", "ClockSeries", "JointStateSeries",
           "PlannedPath", "Recovery", "SUITE_TOPICS", "Tracking", "Trajectory", "check_topics",
           "join_tracking", "offered_qos", "planned_positions", "read_bag", "recover_bag"]
