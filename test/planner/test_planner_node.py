"""The planner node over DDS: real processes on the test's own domain, ended by PID.

What the node publishes is compared with the ROS-free core's plan of the same scenario, so the
node is checked as the thin adapter it should be.
"""
import signal

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from arm_planner import load_scenario, plan

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from nodeprobe import LATCHED  # noqa: E402
from arm_ros import contract

TRAJECTORY = contract.TRAJECTORY.name
PLANNED_PATH = contract.PLANNED_PATH.name
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
START_TIMEOUT = 30.0  # s: rclpy and numpy import, robot and scenario load on a busy machine
MESSAGE_TIMEOUT = 10.0


def seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def as_arrays(msg):
    times = np.array([seconds(p.time_from_start) for p in msg.points])
    return (times, np.array([p.positions for p in msg.points]),
            np.array([p.velocities for p in msg.points]),
            np.array([p.accelerations for p in msg.points]))


def test_late_subscriber_receives_the_planned_scenario(launch, probe, robot):
    planner = launch("planner", parameters={"scenario_file": "scenarios/pick_place.yaml",
                                            "points_per_segment": 4, "spline": "natural",
                                            "start_delay": 0.5,
                                            "robot_description_file": "robot.yaml"})
    assert planner.wait_for_log("published scenario 'pick_place'", START_TIMEOUT), \
        planner.log_tail()
    # after the publication: transient local must still deliver it
    trajectories = probe.record(TRAJECTORY, JointTrajectory, LATCHED)
    paths = probe.record(PLANNED_PATH, Path, LATCHED)
    assert probe.spin_until(lambda: trajectories and paths, MESSAGE_TIMEOUT), \
        planner.log_tail()
    msg = trajectories[0]
    expected = plan(load_scenario("pick_place", robot), robot, "natural", 4)
    times, positions, velocities, accelerations = as_arrays(msg)
    assert list(msg.joint_names) == robot.joint_names
    assert seconds(msg.header.stamp) == pytest.approx(0.5, abs=1e-9)
    assert np.abs(times - expected.times).max() < 1e-15  # knots are whole nanoseconds
    assert np.abs(positions - expected.positions).max() < 1e-12
    assert np.abs(velocities - expected.velocities).max() < 1e-12
    assert np.abs(accelerations - expected.accelerations).max() < 1e-12
    path = paths[0]
    assert path.header.frame_id == "base_link" and len(path.poses) == len(times)
    for item, t, q in zip(path.poses, expected.times, expected.positions):
        p, o = item.pose.position, item.pose.orientation
        flange = robot.fkine(q)
        assert np.abs([p.x, p.y, p.z] - flange[:3, 3]).max() < 1e-9
        rotation = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()
        assert np.abs(rotation - flange[:3, :3]).max() < 1e-9
        assert seconds(item.header.stamp) == pytest.approx(t, abs=1e-15)  # time from start
    assert planner.poll() is None


def joint_state(names, positions, stamp, velocities=()):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int(round(stamp % 1 * 1e9))
    msg.name = list(names)
    msg.position = [float(x) for x in positions]
    msg.velocity = [float(x) for x in velocities]
    return msg


def cartesian_path(poses, frame="base_link"):
    """poses: (time s, position m, quaternion xyzw)."""
    msg = Path()
    msg.header.frame_id = frame
    for t, position, quaternion in poses:
        item = PoseStamped()
        item.header.frame_id = frame
        item.header.stamp.sec, item.header.stamp.nanosec = int(t), int(round(t % 1 * 1e9))
        item.pose.position.x, item.pose.position.y, item.pose.position.z = position
        (item.pose.orientation.x, item.pose.orientation.y, item.pose.orientation.z,
         item.pose.orientation.w) = quaternion
        msg.poses.append(item)
    return msg


DOWN = (1.0, 0.0, 0.0, 0.0)  # tool pointing down: Rx(pi)


def test_bad_paths_rejected_then_a_good_one_replanned_from_the_joint_state(launch, probe, robot):
    planner = launch("planner", parameters={"scenario_file": "step", "replan_lead": 0.25,
                                            "state_timeout": 0.5})
    assert planner.wait_for_log("published scenario 'step'", START_TIMEOUT), planner.log_tail()
    trajectories = probe.record(TRAJECTORY, JointTrajectory, LATCHED)
    paths = probe.record(PLANNED_PATH, Path, LATCHED)
    assert probe.spin_until(lambda: trajectories, MESSAGE_TIMEOUT), planner.log_tail()
    assert len(trajectories[0].points) == 1  # the step: one point held from t = 0
    path_pub = probe.node.create_publisher(Path, contract.CARTESIAN_PATH.name, RELIABLE)
    assert probe.spin_until(lambda: path_pub.get_subscription_count() > 0, MESSAGE_TIMEOUT)

    def rejected(reason):
        return probe.spin_until(lambda: f"rejected: {reason}" in planner.log_path.read_text(),
                                MESSAGE_TIMEOUT)

    good = [(1.0, (0.5, -0.1, -0.3), DOWN), (2.0, (0.5, 0.1, -0.3), DOWN)]
    path_pub.publish(cartesian_path(good))  # nobody publishes /joint_states yet
    assert rejected("no /joint_states within 0.5 s"), planner.log_tail()

    # from now on the probe plays the simulator: /joint_states at 100 Hz, names in another order
    q_now = np.radians([10, -20, 40, 0, -30, 5])
    state_pub = probe.node.create_publisher(JointState, contract.JOINT_STATES.name, RELIABLE)
    state = [joint_state(reversed(robot.joint_names), q_now[::-1], 3.5)]
    probe.node.create_timer(0.01, lambda: state_pub.publish(state[0]))
    bad = [
        (cartesian_path([good[1], good[0]]), "pose 1: time: expected a time greater than pose 0's"),
        (cartesian_path(good, frame="map"), "header.frame_id: expected 'base_link', got 'map'"),
        (cartesian_path([(1.0, (0.5, 0.0, -0.3), (0.0, 0.0, 0.0, 0.0))]),
         "poses[0].pose.orientation: expected a unit quaternion"),
        (Path(), "poses: expected at least one pose, got none"),
        (cartesian_path([(1.0, (1.5, 0.0, -0.3), DOWN)]), "waypoint 0 (via point 0, t = 1 s, "
                                                          "position [1.5, 0.0, -0.3] m"),
    ]
    for msg, reason in bad:
        path_pub.publish(msg)
        assert rejected(reason), (reason, planner.log_tail())
    state[0] = joint_state(robot.joint_names[:5], q_now[:5], 3.5)
    path_pub.publish(cartesian_path(good))
    assert rejected("/joint_states: no position for joint 'joint6'"), planner.log_tail()
    probe.spin_until(lambda: False, 0.3)  # anything published for a bad path would arrive now
    assert len(trajectories) == 1 and planner.poll() is None

    state[0] = joint_state(reversed(robot.joint_names), q_now[::-1], 3.5, [0.0] * 5 + [0.2])
    path_pub.publish(cartesian_path(good))
    assert probe.spin_until(lambda: len(trajectories) == 2, MESSAGE_TIMEOUT), \
        planner.log_tail()
    msg = trajectories[1]
    times, positions, velocities, _ = as_arrays(msg)
    assert seconds(msg.header.stamp) == pytest.approx(3.5 + 0.25, abs=1e-9)
    assert times[0] == 0.0 and times[-1] == pytest.approx(2.0, abs=1e-15)
    assert np.abs(positions[0] - q_now).max() < 1e-12  # starts from the current state
    assert np.abs(velocities[[0, -1]]).max() < 1e-12   # clamped: at rest at both ends
    end = robot.fkine(positions[-1])
    assert np.abs(end[:3, 3] - [0.5, 0.1, -0.3]).max() < 1e-9
    assert np.abs(end[:3, :3] - np.diag([1.0, -1.0, -1.0])).max() < 1e-9
    assert planner.wait_for_log("the arm moves at up to 0.2 rad/s: the replan starts at rest",
                                MESSAGE_TIMEOUT), planner.log_tail()
    assert probe.spin_until(lambda: len(paths) == 2, MESSAGE_TIMEOUT)
    assert len(paths[1].poses) == len(times)
    assert planner.poll() is None


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_the_node_cleanly(launch, sig):
    planner = launch("planner", parameters={"scenario_file": "step"})
    assert planner.wait_for_log("published scenario", START_TIMEOUT), planner.log_tail()
    planner.signal(sig)
    assert planner.wait(10.0) == 0, planner.log_tail()
    assert "Traceback" not in planner.log_path.read_text()


def test_bad_start_up_input_is_one_named_error_and_exit_2(launch, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"type": "joint", "duration": 2.0, "waypoints": [
        {"time": 0.0, "positions": [0.0] * 6}, {"time": 0.0, "positions": [0.1] * 6}]}))
    cases = [  # started together, so the start-up costs are paid once
        ({"scenario_file": str(bad)},
         f"{bad}: waypoints[1].time: expected a time greater than waypoints[0].time"),
        ({"scenario_file": "step", "spline": "cubic"},
         "spline: expected one of ['clamped', 'natural'], got 'cubic'"),
        ({"scenario_file": "step", "points_per_segment": 2.5},
         "points_per_segment: expected an integer, got 2.5"),
        ({"scenario_file": "step", "robot_description_file": "missing.yaml"},
         "robot_description_file: expected an existing file, got 'missing.yaml'"),
        ({"scenario_file": "step", "wait_for_readers": 2},
         "wait_for_readers: expected a list of string"),
        ({"scenario_file": "step", "wait_for_readers": ["arm_recorder", ""]},
         "wait_for_readers: expected node names (like arm_recorder)"),
    ]
    planners = [launch("planner", parameters=p, name=f"planner{k}")
                for k, (p, _) in enumerate(cases)]
    for planner, (_, reason) in zip(planners, cases):
        assert planner.wait(START_TIMEOUT) == 2, planner.log_tail()  # a bad configuration
        text = planner.log_path.read_text()
        assert reason in text and "Traceback" not in text, text
