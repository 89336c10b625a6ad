"""Recorder node ``arm_recorder``: the suite's topics into a rosbag2 bag (MCAP, via ``rosbags``).

Parameters:
  topics (string[]): topics to record, default every topic of the suite (``bag.SUITE_TOPICS``).
      A topic outside the suite is given as ``name:type``, e.g. ``/tf:tf2_msgs/msg/TFMessage``
      (recorded with reliable, volatile QoS); quote such items on the command line:
      ``-p 'topics:=["/joint_states", "/tf:tf2_msgs/msg/TFMessage"]'``.
  output (string): bag directory to create; it must not exist.
  flush_period (double, s): the bag file is flushed this often, so a SIGKILL loses at most the
      messages of the last period (rebuild the bag with ``python -m arm_motion.bag recover``).
  robot_description_file (string): the plant's robot YAML ('' = config/robot.yaml, relative
      to config/), whose URDF joints ``/tf`` carries.

Messages are taken serialized (raw CDR) and written as received, stamped with the node's clock
(``use_sim_time`` as usual). ``/tf`` (in the default topics) is not subscribed to: for every
``/joint_states`` sample the recorder writes one ``tf2_msgs/msg/TFMessage`` itself, one
transform per URDF joint of ``arm-motion urdf`` (``arm_motion.tf``), stamped with the state's
sim time and written with the state's bag timestamp, so that ``ros2 bag play`` gives RViz and
Foxglove the arm with ``/robot_description``. A state whose joint names are not the robot's
gets no /tf (said once in the log). SIGINT or SIGTERM closes the bag and exits 0.
"""
from __future__ import annotations

import importlib
import signal
import sys
import time
from datetime import datetime
from functools import partial

import numpy as np

from arm_motion.bag import SUITE_TOPICS, BagError, BagWriter
from arm_ros import contract

NODE_NAME = contract.RECORDER
# After SIGINT/SIGTERM, keep taking queued messages until none came for this long (bounded).
_DRAIN_QUIET_S = 0.1
_DRAIN_MAX_S = 1.0


def parse_topics(entries: list[str]) -> dict[str, tuple[str, str]]:
    """``topics`` parameter -> {name: (type, QoS kind)}; raises BagError naming a bad entry."""
    if not entries:
        raise BagError("parameter topics: expected at least one topic")
    topics = {}
    for entry in entries:
        name, _, msgtype = entry.partition(":")
        if not name.startswith("/"):
            raise BagError(f"parameter topics: {entry!r}: expected an absolute topic name "
                           f"('/name' or '/name:pkg/msg/Type')")
        if msgtype:
            topics[name] = (msgtype, SUITE_TOPICS.get(name, (None, contract.STREAM.name))[1])
        elif name in SUITE_TOPICS:
            topics[name] = SUITE_TOPICS[name]
        else:
            raise BagError(f"parameter topics: {name} is not a topic of the suite "
                           f"({', '.join(SUITE_TOPICS)}); give its type as '{name}:pkg/msg/Type'")
    return topics


# Topics the recorder writes itself (derived from another topic), never subscribed to.
DERIVED = {contract.TF.name: contract.JOINT_STATES.name}


def _robot(value: str):
    """The robot of the robot_description_file parameter ('' = config/robot.yaml, a relative
    path that is not a file is taken in config/); BagError naming the parameter."""
    from pathlib import Path

    from arm_model import Robot, config_file
    path = config_file("robot.yaml") if not value else Path(value).expanduser()
    if value and not path.is_absolute() and not path.is_file():
        path = config_file(value)
    if not path.is_file():
        raise BagError(f"parameter robot_description_file: expected an existing file, got "
                       f"{value!r} (resolved to {path})")
    try:
        return Robot.from_yaml(path)
    except ValueError as error:  # DescriptionError names the file and key
        raise BagError(f"parameter robot_description_file: {error}") from None


def _message_class(msgtype: str):
    package, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {msgtype}: no Python module {package}.{kind} with {name} "
                       f"(is the package installed?)") from None


def _qos(kind: str):
    """KEEP_ALL: with KEEP_LAST a burst (a lockstep simulator runs faster than real time)
    overflows the queue and the oldest messages are dropped unrecorded; with KEEP_ALL a reliable
    publisher keeps them until taken."""
    from arm_ros.qos import reader_qos
    return reader_qos(contract.QOS_KINDS[kind], keep_all=True)


def _make_node(context=None):
    from rclpy.node import Node
    from rclpy.validate_full_topic_name import validate_full_topic_name

    class Recorder(Node):
        """Subscribes raw to each topic and appends every message to the bag."""

        def __init__(self):
            super().__init__(NODE_NAME, context=context)
            entries = self.declare_parameter("topics", list(SUITE_TOPICS)).value
            output = self.declare_parameter("output", "").value
            self.flush_period = float(self.declare_parameter("flush_period", 0.5).value)
            if not self.flush_period > 0.0:
                raise BagError(f"parameter flush_period: expected a positive number of seconds, "
                               f"got {self.flush_period}")
            if not output:
                output = f"bag-{datetime.now():%Y%m%d-%H%M%S}"
            description = self.declare_parameter("robot_description_file", "").value
            topics = parse_topics(list(entries))
            for name in topics:
                validate_full_topic_name(name)  # before the bag exists, not after
            derived = {name for name in topics if name in DERIVED}
            for name in derived:
                if DERIVED[name] not in topics:
                    raise BagError(f"parameter topics: {name} is written from "
                                   f"{DERIVED[name]}: record that too")
            self.tf = None
            if contract.TF.name in derived:
                from arm_motion.tf import TfEncoder
                self.tf = TfEncoder(_robot(description))
            self._tf_index = {}  # joint names of a state -> their robot order (None: unusable)
            subscribed = {name: spec for name, spec in topics.items() if name not in derived}
            classes = {name: _message_class(msgtype)
                       for name, (msgtype, _) in subscribed.items()}
            self.bag = BagWriter(output, topics)
            for name, (_, kind) in subscribed.items():
                callback = (self._on_state if name == contract.JOINT_STATES.name and self.tf
                            else partial(self._on_message, name))
                self.create_subscription(classes[name], name, callback, _qos(kind), raw=True)
            self.get_logger().info(f"recording {len(topics)} topics to {self.bag.path} "
                                   f"(flush every {self.flush_period} s)")

        def _on_message(self, topic: str, data: bytes) -> None:
            self.bag.write(topic, self.get_clock().now().nanoseconds, data)

        def _on_state(self, data: bytes) -> None:
            """A /joint_states sample, and its /tf with the same bag timestamp."""
            from rclpy.serialization import deserialize_message
            from sensor_msgs.msg import JointState

            now = self.get_clock().now().nanoseconds
            self.bag.write(contract.JOINT_STATES.name, now, data)
            msg = deserialize_message(data, JointState)
            names = tuple(msg.name)
            if names not in self._tf_index:
                self._tf_index[names] = self._robot_order(names)
            index = self._tf_index[names]
            if index is None or len(msg.position) != len(names):
                return
            position = np.asarray(msg.position, dtype=float)[index]
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.bag.write(contract.TF.name, now, self.tf.cdr(position, stamp))

        def _robot_order(self, names: tuple[str, ...]):
            expected = self.tf.robot.joint_names
            if sorted(names) != sorted(expected):
                self.get_logger().warning(
                    f"/joint_states names {list(names)} are not the robot's {expected}: no /tf "
                    f"for such states")
                return None
            return [names.index(name) for name in expected]

        def total(self) -> int:
            return sum(self.bag.counts.values())

        def close(self) -> None:
            self.bag.close()
            counts = ", ".join(f"{t} {c}" for t, c in self.bag.counts.items())
            self.get_logger().info(f"closed {self.bag.path}: {self.total()} messages ({counts})")

    return Recorder()


def _executor():
    """The C++ events executor where rclpy has it (the Jazzy wheels' 7.1.5 do): it takes
    messages about twice as fast as the Python SingleThreadedExecutor (measured here: ~18k vs
    ~10k JointState/s), which decides whether the recorder keeps up with a lockstep simulator."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    return EventsExecutor()


def main(args=None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from arm_ros.node import transport_policy
    transport_policy(NODE_NAME)
    # Our own handlers: a signal only sets a flag, so the loop below closes the bag itself
    # (rclpy's handlers would shut the context down under our feet).
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's RCLError, e.g. a --ros-args value that is not YAML
        print(f"[{NODE_NAME}] error: cannot start ROS: {exc}", file=sys.stderr, flush=True)
        return 1
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda number, _frame: stopping.append(number))
    from rclpy.exceptions import NameValidationException, ParameterException
    try:
        node = _make_node()
    except (BagError, ParameterException, NameValidationException) as exc:
        # a user's mistake (a parameter of the wrong type, a bad topic name, an existing output)
        print(f"[{NODE_NAME}] error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 1
    executor = _executor()
    executor.add_node(node)
    next_flush = time.monotonic() + node.flush_period
    try:
        while not stopping and rclpy.ok():
            # Short waits: Python runs the signal handler only between them.
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() >= next_flush:
                node.bag.flush()
                next_flush = time.monotonic() + node.flush_period
        # Take what the middleware already delivered before closing.
        deadline, quiet_since, seen = time.monotonic() + _DRAIN_MAX_S, time.monotonic(), -1
        while time.monotonic() < deadline and time.monotonic() - quiet_since < _DRAIN_QUIET_S:
            executor.spin_once(timeout_sec=0.01)
            if node.total() != seen:
                seen, quiet_since = node.total(), time.monotonic()
    finally:
        node.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
