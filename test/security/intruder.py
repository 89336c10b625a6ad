"""A plain rclpy node on another host (run inside the test's network namespace): what it can
see of the suite and whether its commands get through.

    python intruder.py SECONDS [--until-seen NODE] [--command T1,...,Tn]

Watches the ROS graph for SECONDS s, publishes ``--command`` (N m) on
/effort_controller/commands every 50 ms, reads /joint_states, and prints one JSON line:
the node names it saw, how many subscribers its command publisher matched, how many
/joint_states publishers it found and how many states it received. With ``--until-seen`` it
stops as soon as that node appears and a publisher and a reader matched.
"""
import argparse
import json
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

COMMANDS = "/effort_controller/commands"
STATES = "/joint_states"


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("seconds", type=float)
    parser.add_argument("--until-seen", default=None)
    parser.add_argument("--command", default="")
    args = parser.parse_args()
    torques = [float(x) for x in args.command.split(",") if x]

    rclpy.init()
    node = rclpy.create_node("intruder")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    publisher = node.create_publisher(Float64MultiArray, COMMANDS, qos)
    states = []
    node.create_subscription(JointState, STATES, states.append, qos)
    seen, matched, state_publishers, published = set(), 0, 0, 0
    deadline = time.monotonic() + args.seconds
    next_command = time.monotonic()
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)
        seen.update(name for name, _ns in node.get_node_names_and_namespaces())
        matched = max(matched, publisher.get_subscription_count())
        state_publishers = max(state_publishers, node.count_publishers(STATES))
        if torques and time.monotonic() >= next_command:
            msg = Float64MultiArray()
            msg.data = torques
            publisher.publish(msg)
            published += 1
            next_command = time.monotonic() + 0.05
        if args.until_seen in seen and matched and states and published >= 20:
            break
    seen.discard("intruder")
    print(json.dumps({"nodes": sorted(seen), "command_subscribers": matched,
                      "state_publishers": state_publishers, "states_received": len(states),
                      "commands_published": published}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
