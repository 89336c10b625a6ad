"""The live viewer's node ``arm_viewer`` (``arm-motion view --live``): the suite's newest state,
reference and planned path as numpy arrays, for a caller that polls (ROS plumbing only).

The state and reference readers are best effort, depth 1 (the clock's QoS kind): the viewer only
ever wants the newest sample and must never hold up a reliable writer of the loop; the planned
path is read latched, so a viewer started late still gets it. Discovery stays on this machine:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set before the node exists.
"""
from __future__ import annotations

import os
import threading

import numpy as np

from arm_ros import contract

NODE_NAME = "arm_viewer"


def _transport(name: str) -> None:
    """The suite's DDS transport settings for a node process, before rclpy.init."""
    from arm_ros.node import transport_policy
    transport_policy(name)


class LiveFeed:
    """Subscribes to /joint_states, the controller's reference and the planned path.

    ``joint_names``: the order the arrays are given in (the viewer's robot's). ``take()``
    returns what arrived since the last call: newest state (stamp s, q (n,) rad) or None, every
    state's q received since (list), newest reference q_d (n,) rad or None, and the planned
    path (P, 3) m, base frame, when a new one came (else None); plus a problem (str) to show
    once, e.g. joint names that are not the robot's.
    """

    def __init__(self, joint_names: list[str], domain: int | None = None):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before any node exists
        _transport(NODE_NAME)
        import rclpy
        from nav_msgs.msg import Path
        from sensor_msgs.msg import JointState

        from arm_ros.qos import reader_qos

        self.joint_names = list(joint_names)
        self._rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(NODE_NAME, context=self.context)
        newest = reader_qos(contract.CLOCK)  # best effort, depth 1
        self.node.create_subscription(JointState, contract.JOINT_STATES.name, self._on_state,
                                      newest)
        self.node.create_subscription(JointState, contract.REFERENCE.name, self._on_reference,
                                      newest)
        self.node.create_subscription(Path, contract.PLANNED_PATH.name, self._on_path,
                                      reader_qos(contract.LATCHED))
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._state = None
        self._states: list[np.ndarray] = []
        self._reference = None
        self._path = None
        self._problem = None
        self._index: dict[tuple[str, ...], list[int] | None] = {}

    def _order(self, names) -> list[int] | None:
        names = tuple(names)
        if names not in self._index:
            if sorted(names) != sorted(self.joint_names):
                self._index[names] = None
                self._problem = (f"joint names {list(names)} are not the robot's "
                                 f"{self.joint_names}")
            else:
                self._index[names] = [names.index(n) for n in self.joint_names]
        return self._index[names]

    def _on_state(self, msg) -> None:
        index = self._order(msg.name)
        if index is None or len(msg.position) != len(msg.name):
            return
        q = np.asarray(msg.position, dtype=float)[index]
        with self._lock:
            self._state = (msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, q)
            self._states.append(q)

    def _on_reference(self, msg) -> None:
        index = self._order(msg.name)
        if index is not None and len(msg.position) == len(msg.name):
            with self._lock:
                self._reference = np.asarray(msg.position, dtype=float)[index]

    def _on_path(self, msg) -> None:
        with self._lock:
            self._path = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                                   for p in msg.poses]).reshape(-1, 3)

    def spin(self, timeout: float) -> None:
        """Take the messages that arrive within ``timeout`` s."""
        import time
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, deadline - time.monotonic()))

    def take(self):
        with self._lock:
            out = (self._state, self._states, self._reference, self._path, self._problem)
            self._states, self._path, self._problem = [], None, None
        return out

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
