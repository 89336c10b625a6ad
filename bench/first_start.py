"""How long a start takes until the arm is seen: wall s from starting COMMAND to the first
/joint_states and to the first state that moved (stamp > 0), seen by a probe node on the
command's ROS domain (reserved here, as the tests do); then the command is ended by PID.

    .venv/bin/python bench/first_start.py CODE_DIR -- COMMAND...

CODE_DIR goes on the command's PYTHONPATH (a fresh clone, or a colcon install's
site-packages), and its config/fastdds.xml is the DDS profile unless
FASTRTPS_DEFAULT_PROFILES_FILE is set. The command's output goes to first_start.log in the
working directory. Used for the README's first-start figures (numba's cache empty or warm).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

LIMIT_S = 300.0


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") != 1 or len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    code_dir, command = Path(argv[0]).resolve(), argv[2:]
    sys.path.insert(0, str(code_dir))
    from arm_motion.processes import fresh_domain_id, release_domain_id
    domain = fresh_domain_id()
    profile = os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE",
                             str(code_dir / "config" / "fastdds.xml"))
    ros = {"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "FASTRTPS_DEFAULT_PROFILES_FILE": profile}
    os.environ.update(ros)  # the probe's own participant, before rclpy starts
    import rclpy
    from sensor_msgs.msg import JointState

    from arm_ros import contract
    from arm_ros.qos import reader_qos

    rclpy.init()
    node = rclpy.create_node("first_start_probe")
    seen: dict[str, float] = {}
    started = time.monotonic()

    def on_state(msg):
        now = time.monotonic() - started
        seen.setdefault("first state", now)
        if msg.header.stamp.sec or msg.header.stamp.nanosec:
            seen.setdefault("first movement", now)

    topic = contract.JOINT_STATES
    node.create_subscription(JointState, topic.name, on_state, reader_qos(topic.qos, depth=1000))
    env = dict(os.environ, PYTHONPATH=str(code_dir), **ros)
    try:
        with open("first_start.log", "wb") as log:
            started = time.monotonic()
            proc = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                                    start_new_session=True)
            while ("first movement" not in seen and proc.poll() is None
                   and time.monotonic() - started < LIMIT_S):
                rclpy.spin_once(node, timeout_sec=0.05)
            for sig, wait in ((signal.SIGINT, 20.0), (signal.SIGKILL, 5.0)):
                if proc.poll() is None:
                    proc.send_signal(sig)
                    try:
                        proc.wait(wait)
                    except subprocess.TimeoutExpired:
                        pass
    finally:
        node.destroy_node()
        rclpy.shutdown()
        release_domain_id(domain)
    print(", ".join(f"{key} after {value:.1f} s" for key, value in seen.items())
          or f"no state within {LIMIT_S:g} s")
    return 0 if "first movement" in seen else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
