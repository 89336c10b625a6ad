"""Sim time as a ROS user meets it, over real DDS (issue 18.4): a trajectory stamped with the
wall clock (``ros2 topic pub``'s ``now``) was "accepted ... from sim time 1797472313.566157 s"
and never ran; ``ros2 param set /arm_controller use_sim_time true`` failed with "not a
parameter of arm_controller"; and a node whose clock follows /clock must not wait on it for
what only the run can advance. Each test fails on the code before the fix but the last, which
holds the bag's log times to the clock the README says.

The trajectories are published as ``ros2 topic pub --qos-durability transient_local`` does
(the README's example): reliable, transient local.
"""
import signal
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nodeprobe import (START_TIMEOUT, Float64MultiArray, JointState, JointTrajectory,
                       ParameterService, T, assert_clean_exit, log_text, stamp_ns)

from arm_bag import read_bag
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


def _reads_clock(probe, node) -> bool:
    return any(info.node_name == node
               for info in probe.node.get_subscriptions_info_by_topic(
                   contract.CLOCK_TOPIC.name))


@pytest.mark.timeout(120)
def test_use_sim_time_is_set_at_run_time_as_on_any_rclpy_node(launch, probe):
    controller = launch("controller")
    service = ParameterService(probe, contract.CONTROLLER)
    (described,) = service.describe(["use_sim_time"])
    assert described.type == T.PARAMETER_BOOL and not described.read_only
    assert "/clock's sim time" in described.description
    assert service.dump()["use_sim_time"] is False  # rclpy's default
    probe.spin_for(1.0)
    assert not _reads_clock(probe, contract.CONTROLLER)
    # ros2 param set /arm_controller use_sim_time true: its clock now follows /clock
    result = service.set("use_sim_time", T.PARAMETER_BOOL, True)
    assert result.successful, result.reason
    assert service.dump()["use_sim_time"] is True
    assert probe.spin_until(lambda: _reads_clock(probe, contract.CONTROLLER), 10.0)
    result = service.set("use_sim_time", T.PARAMETER_BOOL, False)
    assert result.successful, result.reason
    assert probe.spin_until(lambda: not _reads_clock(probe, contract.CONTROLLER), 10.0)
    # another type is refused, the value stays
    result = service.set("use_sim_time", T.PARAMETER_STRING, "yes")
    assert not result.successful
    assert service.dump()["use_sim_time"] is False
    assert controller.poll() is None, controller.log_tail()
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)
    # given another type at start: one fatal line naming it, exit 2
    bad = launch("controller", name="bad_controller", parameters={"use_sim_time": 1})
    assert bad.wait(START_TIMEOUT) == 2, bad.log_tail()
    log = log_text(bad)
    assert "use_sim_time: expected a bool (true or false), got 1, integer" in log, log
    assert "Traceback" not in log


@pytest.mark.timeout(120)
def test_the_planner_waits_on_the_wall_clock_when_its_clock_is_sim_time(launch, probe):
    # nobody publishes /clock: the planner's sim clock stands at 0, as at a run's start
    planner = launch("planner", parameters={"use_sim_time": True, "scenario_file": "step",
                                            "wait_for_readers": ["probe"]})
    assert probe.spin_until(lambda: probe.node.get_publishers_info_by_topic(
        contract.TRAJECTORY.name), START_TIMEOUT), planner.log_tail()
    probe.spin_for(1.0)  # the planner found no reader: it checks again, on a timer
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    from nav_msgs.msg import Path
    trajectories = probe.record(contract.TRAJECTORY.name, JointTrajectory, latched)
    probe.record(contract.PLANNED_PATH.name, Path, latched)
    assert probe.spin_until(lambda: trajectories, 10.0), planner.log_tail()
    assert probe.spin_until(lambda: "published scenario 'step'" in log_text(planner), 5.0)
    # a replan with no state to plan from is rejected after state_timeout of wall time
    from geometry_msgs.msg import PoseStamped
    path = Path()
    path.poses = [PoseStamped()]
    paths = probe.publisher(contract.CARTESIAN_PATH.name, Path)
    assert probe.spin_until(lambda: probe.matched(contract.CARTESIAN_PATH.name), START_TIMEOUT)
    sent = time.monotonic()
    paths.publish(path)
    assert probe.spin_until(lambda: "no /joint_states within 1 s" in log_text(planner), 10.0), \
        planner.log_tail()
    assert time.monotonic() - sent < 5.0
    planner.signal(signal.SIGINT)
    assert_clean_exit(planner)


@pytest.mark.timeout(120)
def test_the_bags_log_times_are_the_recorders_clock(launch, probe, tmp_path):
    """Wall clock by default (a run's recorder); /clock's sim time with use_sim_time."""
    clock_pub = probe.publisher(contract.CLOCK_TOPIC.name, _clock_type(),
                                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    states = probe.publisher(contract.JOINT_STATES.name, JointState)
    recorders = {sim: launch("recorder", name=f"recorder_{sim}", parameters={
        "output": str(tmp_path / f"bag_{sim}"), "topics": [contract.JOINT_STATES.name],
        "use_sim_time": sim}) for sim in (False, True)}
    for recorder in recorders.values():
        assert recorder.wait_for_log("recording 1 topics", START_TIMEOUT), recorder.log_tail()
    assert probe.spin_until(lambda: probe.matched(contract.CLOCK_TOPIC.name)
                            and states.get_subscription_count() == 2, START_TIMEOUT)
    sim_ns = 42_500_000_000
    before = time.time()
    for k in range(20):  # best effort: sent again until surely taken
        clock_pub.publish(_clock(sim_ns))
        probe.spin_for(0.05)
    states.publish(probe.joint_state(sim_ns, np.zeros(6), np.zeros(6)))
    probe.spin_for(1.0)
    after = time.time()
    for recorder in recorders.values():
        recorder.signal(signal.SIGINT)
        assert_clean_exit(recorder)
    wall = read_bag(tmp_path / "bag_False")[contract.JOINT_STATES.name]
    sim = read_bag(tmp_path / "bag_True")[contract.JOINT_STATES.name]
    assert len(wall) == len(sim) == 1
    assert before <= wall.receive_time[0] <= after
    assert sim.receive_time[0] == sim_ns / 1e9


def _clock_type():
    from rosgraph_msgs.msg import Clock
    return Clock


def _clock(t_ns):
    msg = _clock_type()()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
    return msg
