"""Recorder node ``arm_recorder``: the suite's topics into a rosbag2 bag (MCAP, via ``rosbags``).

A ``SuiteNode`` (``arm_ros.node``) like the other three: its parameters
(``arm_bag.parameters``: topics, output, flush_period, robot_description_file) are
declared with full descriptors and checked at start; a bad one is one fatal line naming it and
exit code 2. A topic outside the suite is given as ``name:type``, e.g.
``/tf:tf2_msgs/msg/TFMessage`` (recorded with reliable, volatile QoS); quote such items on the
command line: ``-p 'topics:=["/joint_states", "/tf:tf2_msgs/msg/TFMessage"]'``. The bag file is
flushed every ``flush_period``, so a SIGKILL loses at most the messages of the last period
(rebuild the bag with ``python -m arm_bag recover``).

Messages are taken serialized (raw CDR) and written as received, stamped with the node's clock
(the wall clock; the latest /clock with ``use_sim_time``, which a run leaves false: README,
Clocks). ``/tf`` (in the default topics) is not subscribed to: for every
``/joint_states`` sample the recorder writes one ``tf2_msgs/msg/TFMessage`` itself, one
transform per URDF joint of ``arm-motion urdf`` (``arm_bag.tf``) of the robot of
``robot_description_file``, stamped with the state's sim time and written with the state's bag
timestamp, so that ``ros2 bag play`` gives RViz and Foxglove the arm with
``/robot_description``. A state whose joint names are not the robot's gets no /tf (said once in
the log). SIGINT or SIGTERM closes the bag and exits 0.
"""
from __future__ import annotations

import importlib
import sys
import time
from datetime import datetime
from functools import partial

import numpy as np
from rclpy.exceptions import NameValidationException
from rclpy.serialization import deserialize_message
from rclpy.validate_full_topic_name import validate_full_topic_name
from sensor_msgs.msg import JointState

from arm_bag import SUITE_TOPICS, BagError, BagWriter, check_topics
from arm_bag.parameters import SCHEMA
from arm_ros import contract
from arm_ros.node import EXIT_OK, StartupError, SuiteNode, entry_point, load_robot
from arm_ros.subscribe import subscribe

NODE_NAME = contract.RECORDER
# After SIGINT/SIGTERM, keep taking queued messages until none came for this long (bounded).
_DRAIN_QUIET_S = 0.1
_DRAIN_MAX_S = 1.0
# Topics the recorder writes itself (derived from another topic), never subscribed to.
DERIVED = {contract.TF.name: contract.JOINT_STATES.name}


def parse_topics(entries: list[str]) -> dict[str, tuple[str, str]]:
    """``topics`` parameter -> {name: (type, QoS kind)}; StartupError naming a bad entry."""
    if not entries:
        raise StartupError("topics: expected at least one topic")
    topics = {}
    for entry in entries:
        name, _, msgtype = entry.partition(":")
        if not name.startswith("/"):
            raise StartupError(f"topics: {entry!r}: expected an absolute topic name "
                               f"('/name' or '/name:pkg/msg/Type')")
        if msgtype:
            topics[name] = (msgtype, SUITE_TOPICS.get(name, (None, contract.STREAM.name))[1])
        elif name in SUITE_TOPICS:
            topics[name] = SUITE_TOPICS[name]
        else:
            raise StartupError(f"topics: {name} is not a topic of the suite "
                               f"({', '.join(SUITE_TOPICS)}); give its type as '{name}:pkg/msg/Type'")
        try:
            validate_full_topic_name(name)  # before the bag exists, not after
        except NameValidationException as error:
            # rclpy's message goes on with the name and a caret on more lines: one line here
            reason = str(error).splitlines()[0].rstrip(": ")
            raise StartupError(f"topics: {entry!r}: {reason}") from None
    for name in topics:
        if name in DERIVED and DERIVED[name] not in topics:
            raise StartupError(f"topics: {name} is written from {DERIVED[name]}: record that too")
    return topics


def _message_class(msgtype: str):
    package, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError):
        raise StartupError(f"topics: message type {msgtype}: no Python module {package}.{kind} "
                           f"with {name} (is the package installed?)") from None


class RecorderNode(SuiteNode):
    """Subscribes raw to each topic and appends every message to the bag (see the module
    docstring)."""

    NAME = NODE_NAME
    SCHEMA = SCHEMA

    def configure(self, v: dict) -> None:
        topics = parse_topics(v["topics"])
        derived = {name for name in topics if name in DERIVED}
        subscribed = {name: spec for name, spec in topics.items() if name not in derived}
        classes = {name: _message_class(msgtype) for name, (msgtype, _) in subscribed.items()}
        try:
            check_topics(topics)
        except BagError as error:
            raise StartupError(f"topics: {error}") from None
        robot = load_robot(v["robot_description_file"])  # checked even when /tf is not recorded
        self.tf = None
        if contract.TF.name in derived:
            from arm_bag.tf import TfEncoder
            self.tf = TfEncoder(robot)
        self._tf_index = {}  # joint names of a state -> their robot order (None: unusable)
        # the bag last: a bad parameter leaves no bag behind
        try:
            self.bag = BagWriter(v["output"] or f"bag-{datetime.now():%Y%m%d-%H%M%S}", topics)
        except BagError as error:
            raise StartupError(f"output: {error}") from None
        for name, (_, kind) in subscribed.items():
            callback = (self._on_state if name == contract.JOINT_STATES.name and self.tf
                        else partial(self._on_message, name))
            # KEEP_ALL: with KEEP_LAST a burst (a lockstep simulator runs faster than real
            # time) overflows the queue and the oldest messages are dropped unrecorded; with
            # KEEP_ALL a reliable publisher keeps them until taken. The trajectory, written
            # latched or volatile, is two subscriptions that record each sample once.
            subscribe(self.node, classes[name], name, contract.QOS_KINDS[kind], callback,
                      keep_all=True, raw=True)
        self.log.info(f"recording {len(topics)} topics to {self.bag.path} "
                      f"(flush every {v['flush_period']} s)")

    def _on_message(self, topic: str, data: bytes) -> None:
        self.bag.write(topic, self.node.get_clock().now().nanoseconds, data)

    def _on_state(self, data: bytes) -> None:
        """A /joint_states sample, and its /tf with the same bag timestamp."""
        now = self.node.get_clock().now().nanoseconds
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
            self.log.warning(f"/joint_states names {list(names)} are not the robot's {expected}: "
                             f"no /tf for such states")
            return None
        return [names.index(name) for name in expected]

    def total(self) -> int:
        return sum(self.bag.counts.values())

    def run(self) -> int:
        period = self.values["flush_period"]
        try:
            next_flush = time.monotonic() + period
            while not self.stop:
                self.spin()  # short waits: a signal is noticed between them
                if time.monotonic() >= next_flush:
                    self.bag.flush()
                    next_flush = time.monotonic() + period
            # Take what the middleware already delivered before closing.
            deadline, quiet_since, seen = time.monotonic() + _DRAIN_MAX_S, time.monotonic(), -1
            while time.monotonic() < deadline and time.monotonic() - quiet_since < _DRAIN_QUIET_S:
                self.spin(0.01)
                if self.total() != seen:
                    seen, quiet_since = self.total(), time.monotonic()
        finally:
            self.close()
        return EXIT_OK

    def close(self) -> None:
        self.bag.close()
        counts = ", ".join(f"{t} {c}" for t, c in self.bag.counts.items())
        self.log.info(f"closed {self.bag.path}: {self.total()} messages ({counts})")


main = entry_point(RecorderNode)


if __name__ == "__main__":
    sys.exit(main())
