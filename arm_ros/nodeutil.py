"""The suite's Fast DDS profile: which profiles file the nodes' participants read (chosen by
arm_ros.transport; ROS-free)."""
from __future__ import annotations

import os
import sys

from arm_ros.transport import PROFILES_VARIABLES, Policy, choose_profile  # noqa: F401


def use_fastdds_profile(environ=os.environ, node_name: str | None = None) -> Policy:
    """Point Fast DDS at the profile of the transport policy in force (loopback only unless
    ARM_MOTION_DDS_INTERFACES says otherwise; a profiles file the user set, or another RMW,
    is left alone) and return the policy. Call before rclpy.init. A bad
    ARM_MOTION_DDS_INTERFACES is one line on stderr and exit code 2."""
    try:
        return choose_profile(environ)
    except ValueError as error:
        print(f"[{node_name or 'arm_motion'}] error: {error}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
