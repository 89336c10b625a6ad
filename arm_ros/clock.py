"""A small node of the orchestrator's own: the latest /clock, for a progress bar in sim time."""
from __future__ import annotations

import os

import rclpy
from rosgraph_msgs.msg import Clock

from arm_ros import contract
from arm_ros.node import transport_policy
from arm_ros.qos import reader_qos


class ClockWatcher:
    """Subscribes /clock on ``domain`` (discovery on this machine only); ``spin(timeout)``
    returns the newest sim time s, or None before the first message."""

    def __init__(self, domain: int, name: str = "arm_orchestrator"):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        transport_policy(name)
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.now = None
        self.node.create_subscription(Clock, contract.CLOCK_TOPIC.name, self._on_clock,
                                      reader_qos(contract.CLOCK_TOPIC.qos))
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_clock(self, msg) -> None:
        self.now = msg.clock.sec + msg.clock.nanosec * 1e-9

    def spin(self, timeout: float):
        self.executor.spin_once(timeout_sec=timeout)
        return self.now

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
