"""Sim time as a ROS user meets it, over real DDS (issue 18.4): a trajectory stamped with the
wall clock (``ros2 topic pub``'s ``now``) was "accepted ... from sim time 1797472313.566157 s"
and never ran. Each test fails on the code before the fix.

The trajectories are published as ``ros2 topic pub --qos-durability transient_local`` does
(the README's example): reliable, transient local.
"""
import signal
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nodeprobe import (START_TIMEOUT, Float64MultiArray, JointState, JointTrajectory,
                       assert_clean_exit, log_text, stamp_ns)

from arm_ros import contract

# what `ros2 topic pub --qos-durability transient_local` offers (depth from its default preset)
TOPIC_PUB = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _answering(probe, q):
    """A function that publishes the state at the next ms (from 44.001 s) until the controller
    answers it; it returns that answer's reference position."""
    references = probe.record(contract.REFERENCE.name, JointState)
    probe.record(contract.COMMANDS.name, Float64MultiArray)  # the controller answers a reader
    states = probe.publisher(contract.JOINT_STATES.name, JointState)
    t_ns = [44_000_000_000]  # the arm is 44 s into its run

    def answer():
        while True:
            t_ns[0] += 1_000_000
            states.publish(probe.joint_state(t_ns[0], q, np.zeros(6)))
            if probe.spin_until(lambda: references and stamp_ns(references[-1]) == t_ns[0], 0.3):
                return np.array(references[-1].position)
    return answer


@pytest.mark.timeout(120)
def test_a_wall_clock_stamp_is_rejected_naming_both_times(launch, probe):
    # as the README runs it: the controller's clock follows /clock
    controller = launch("controller", parameters={"use_sim_time": True})
    trajectories = probe.publisher(contract.TRAJECTORY.name, JointTrajectory, TOPIC_PUB)
    assert probe.spin_until(lambda: probe.matched(contract.TRAJECTORY.name), START_TIMEOUT), \
        controller.log_tail()
    q = np.array([0.1, -0.2, 0.3, 0.0, 0.2, -0.1])
    target = q + 0.2
    # header: {stamp: now} of a CLI: its own clock, the wall clock, before any state came
    wall_ns = time.time_ns()
    trajectories.publish(probe.trajectory([2.0], [target], stamp_ns=wall_ns))
    assert probe.spin_until(lambda: "before any /joint_states" in log_text(controller), 20.0), \
        controller.log_tail()
    answer = _answering(probe, q)
    answer()
    wall = _said(wall_ns)
    assert probe.spin_until(lambda: "current sim time 44.001000 s" in log_text(controller), 5.0), \
        controller.log_tail()
    log = log_text(controller)
    assert f"{contract.TRAJECTORY.name} rejected: header.stamp: {wall} is " in log, log
    assert "more than the 3600 s a stamp of this clock may lie ahead" in log
    assert "trajectory accepted" not in log
    np.testing.assert_array_equal(answer(), q)  # the measured position stays the reference
    # while the states come: rejected the same way, both times said
    wall_ns = time.time_ns()
    trajectories.publish(probe.trajectory([2.0], [target], stamp_ns=wall_ns))
    answer()
    wall = _said(wall_ns)
    assert probe.spin_until(lambda: f"rejected: header.stamp: {wall} is " in log_text(controller),
                            5.0), controller.log_tail()
    np.testing.assert_array_equal(answer(), q)
    # stamp 0, what the README's example sends: started at the current sim time and followed
    trajectories.publish(probe.trajectory([2.0], [target]))
    assert probe.spin_until(lambda: "trajectory accepted" in log_text(controller), 5.0)
    assert "trajectory accepted: 1 point over 2 s from sim time 44.0" in log_text(controller)
    assert np.all(np.abs(answer() - q) > 0)  # on its way to the target
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)


def _said(t_ns: int) -> str:
    """A stamp as the log says it: seconds to the microsecond."""
    return f"sim time {t_ns // 1_000_000_000 + t_ns % 1_000_000_000 / 1e9:.6f} s"
