"""Via points (straight line, slerp), IK round trip, singularities, branch jumps, unwrapping."""
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from arm_model import Robot, config_file
from arm_planner import (CartesianPath, LimitError, PlanningError, load_scenario, plan,
                         plan_from_state, solve_via_points)
from arm_planner.cartesian import arm_jacobians
from arm_planner.errors import PathError


def pose(position, zyz_deg):
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("ZYZ", zyz_deg, degrees=True).as_matrix()
    out[:3, 3] = position
    return out


def two_pose_path():
    return CartesianPath.from_matrices([0.5, 1.5], [pose([0.5, -0.1, -0.3], [0, 180, 180]),
                                                    pose([0.5, 0.1, -0.25], [0, 180, 120])])


def test_via_points_divide_each_segment_on_a_line_and_by_slerp():
    path = two_pose_path()
    via = path.via_points(4)
    assert np.allclose(via.times, [0.5, 0.75, 1.0, 1.25, 1.5], atol=1e-15)
    assert np.allclose(via.positions, np.linspace(path.positions[0], path.positions[1], 5),
                       atol=1e-15)
    # Independent slerp: the rotation from pose 0 to pose 1 is 60 deg about the tool z axis
    # (Rz(180) -> Rz(120) after Ry(180)), so via point k is pose 0 turned by -15 k deg about it.
    start = path.rotations[0]
    for k in range(5):
        expected = start * Rotation.from_euler("z", -15.0 * k, degrees=True)
        assert (expected.inv() * via.rotations[k]).magnitude() < 1e-12
    assert via.label(2).startswith("segment waypoint 0 -> 1, step 2/4 (via point 2, t = 1 s")
    assert via.label(4).startswith("waypoint 1 (via point 4")


def test_smooth_profile_stops_at_waypoints():
    path = two_pose_path()
    via = path.via_points(10, "smooth")
    fraction = (via.positions[:, 1] - path.positions[0, 1]) / np.ptp(path.positions[:, 1])
    tau = np.linspace(0.0, 1.0, 11)
    assert np.allclose(fraction, 3 * tau ** 2 - 2 * tau ** 3, atol=1e-12)
    with pytest.raises(PathError, match="profile: expected one of"):
        path.via_points(10, "cubic")


def test_pick_place_via_points_round_trip_through_fkine(robot):
    scenario = load_scenario("pick_place", robot)
    via = scenario.path.via_points(20, scenario.profile)
    joints = solve_via_points(robot, via, scenario.initial_positions)
    poses = via.poses()
    for q, target in zip(joints, poses):
        reached = robot.fkine(q)
        assert np.abs(reached[:3, 3] - target[:3, 3]).max() < 1e-9
        assert np.abs(reached[:3, :3] - target[:3, :3]).max() < 1e-9
    # the trajectory's knots are those solutions, so the planned motion passes every via pose
    trajectory = plan(scenario, robot, "clamped", 20)
    assert np.abs(trajectory.positions - joints).max() < 1e-12


def test_pick_place_stays_clear_of_the_wrist_singularity(robot):
    scenario = load_scenario("pick_place", robot)
    trajectory = plan(scenario, robot, "clamped", 20)
    grid = np.linspace(0.0, trajectory.duration, 3001)
    q5 = np.array([trajectory.sample(t)[0][4] for t in grid])
    assert np.abs(np.sin(q5)).min() > math.sin(math.radians(15.0))  # |q5| >= 15 deg throughout
    # tool pointing down at every via point: flange z axis = -z of the base
    via = scenario.path.via_points(20, scenario.profile)
    assert np.abs(via.poses()[:, :3, 2] - [0.0, 0.0, -1.0]).max() < 1e-12


def joint_line_path(robot, q_a, q_b, steps=40):
    """Waypoints at fkine of a straight joint-space line: IK follows it on its branch."""
    qs = np.linspace(q_a, q_b, steps + 1)
    return CartesianPath.from_matrices(np.linspace(0.0, 2.0, steps + 1),
                                       [robot.fkine(q) for q in qs])


def test_singular_wrist_named_with_the_via_point(robot):
    q_a = np.array([0.2, -0.3, 0.6, 0.3, 0.35, 0.1])
    q_b = q_a * [1, 1, 1, 1, -1, 1]  # q5 passes through 0
    path = joint_line_path(robot, q_a, q_b)
    with pytest.raises(PlanningError, match=r"file.yaml: .*via point \d+, t = .* s, position "
                                            r"\[.*\] m, zyz \[.*\] deg\): singular: q5 = .* deg "
                                            r"is within 5 deg of the wrist singularity"):
        solve_via_points(robot, path.via_points(1), q_a, source="file.yaml")
    # without the margin the step across q5 = 0 is still caught, as a wrist branch change
    with pytest.raises(PlanningError, match=r"branch jump: the wrist \(sign of q5\)"):
        solve_via_points(robot, path.via_points(1), q_a, wrist_margin=0.0)


def test_singular_elbow_and_arm_branch_jump(robot):
    q_a = np.array([0.1, -0.3, 1.35, 0.2, 0.6, 0.0])
    q_b = q_a + [0, 0, 0.45, 0, 0, 0]  # q3 crosses +90 deg: the arm stretched out
    path = joint_line_path(robot, q_a, q_b)
    with pytest.raises(PlanningError, match=r"singular: the wrist-centre Jacobian's smallest "
                                            r"singular value is .* m/rad"):
        solve_via_points(robot, path.via_points(1), q_a)
    with pytest.raises(PlanningError, match=r"arm \(shoulder/elbow\)"):
        solve_via_points(robot, path.via_points(1), q_a, arm_margin=0.0)


def test_unreachable_pose_names_waypoint_pose_and_distance(robot):
    # By hand: the wrist centre [1.5, 0, -0.217] m is sqrt(1.5^2 + 0.418^2) = 1.5571 m from the
    # shoulder axis at z = 0.201 m; the arm reaches 0.39 + 0.38 = 0.77 m: 0.787 m short.
    path = CartesianPath.from_matrices([0.0, 1.0], [pose([0.5, 0.0, -0.3], [0, 180, 180]),
                                                    pose([1.5, 0.0, -0.3], [0, 180, 180])])
    with pytest.raises(PlanningError, match=r"^waypoint 1 \(via point 1, t = 1 s, position "
                                            r"\[1.5, 0.0, -0.3\] m, zyz \[0.0, 180.0, 180.0\] "
                                            r"deg\): no IK solution: wrist centre .* is "
                                            r"unreachable: .* 0.787\d* m away"):
        solve_via_points(robot, path.via_points(1), np.array([0, 0, 0, 0, -0.3, 0.0]))


def wide_wrist_robot():
    data = yaml.safe_load(config_file("robot.yaml").read_text())
    data["joints"][5]["limits"]["position"] = [-4.0, 3.2]
    return Robot.from_dict(data, "wide_wrist")


def test_no_two_pi_detour_a_joint_past_its_limit_is_reported_instead():
    robot = wide_wrist_robot()
    q_a = np.array([0.0, -0.2, 0.6, 0.0, -0.5, 3.0])
    q_b = q_a + [0, 0, 0, 0, 0, 0.3]  # q6 to 3.3 rad: only 3.3 - 2 pi = -2.98 is within limits
    path = joint_line_path(robot, q_a, q_b, steps=6)
    joints = solve_via_points(robot, path.via_points(1), q_a)
    assert np.abs(np.diff(joints, axis=0)).max() < 0.06  # each step 0.05 rad, no 2 pi swing
    assert joints[-1, 5] == pytest.approx(3.3, abs=1e-9)
    with pytest.raises(LimitError, match=r"joint6 position 3.3 rad at t = 2 s exceeds its "
                                         r"limit 3.2 rad by 0.1 rad"):
        plan_from_state(robot, path, q_a, "clamped", 1)


def test_replan_from_state_moves_to_a_later_first_pose(robot):
    q_now = np.array([0.2, -0.3, 0.6, 0.1, -0.5, 0.1])
    path = two_pose_path()  # first pose at 0.5 s
    trajectory, factor = plan_from_state(robot, path, q_now, "clamped", 5)
    assert factor == 1.0
    assert trajectory.times[0] == 0.0 and trajectory.times[1] == pytest.approx(0.5)
    assert np.abs(trajectory.positions[0] - q_now).max() < 1e-15
    assert np.abs(trajectory.velocities[0]).max() < 1e-12  # clamped: starts at rest
    end = robot.fkine(trajectory.positions[-1])
    assert np.abs(end[:3, 3] - path.positions[-1]).max() < 1e-9


def test_replan_first_pose_at_zero_must_be_the_current_pose(robot):
    q_now = np.array([0.2, -0.3, 0.6, 0.1, -0.5, 0.1])
    here = robot.fkine(q_now)
    there = here.copy()
    there[0, 3] += 0.05
    path = CartesianPath.from_matrices([0.0, 1.0], [here, there])
    trajectory, _ = plan_from_state(robot, path, q_now, "natural", 4)
    assert np.abs(trajectory.positions[0] - q_now).max() < 1e-9
    away = CartesianPath.from_matrices([0.0, 1.0], [there, here])
    with pytest.raises(PlanningError, match=r"pose 0 at t = 0 s is 0.05 m and 0 deg from the "
                                            r"current flange pose .* give it a time > 0 s"):
        plan_from_state(robot, away, q_now, "natural", 4)


@pytest.mark.parametrize("times, positions, match", [
    ([0.0, 1.0, 1.0], np.zeros((3, 3)), r"pose 2: time: expected a time greater than pose 1's"),
    ([-1.0, 1.0], np.zeros((2, 3)), r"pose 0: time: expected a time >= 0 s"),
    ([0.0, np.nan], np.zeros((2, 3)), r"pose 1: time: expected a finite number"),
    ([0.0, 1.0], [[0, 0, 0], [0, np.nan, 0]], r"pose 1: position: expected finite coordinates"),
])
def test_malformed_cartesian_paths(times, positions, match):
    with pytest.raises(PathError, match=match):
        CartesianPath(times, positions, Rotation.identity(len(times)))


@settings(max_examples=40, deadline=None)
@given(start=arrays(np.float64, 6, elements=st.floats(-1.0, 1.0)),
       step=arrays(np.float64, 6, elements=st.floats(-0.15, 0.15)))
def test_round_trip_on_random_well_conditioned_segments(start, step):
    # q2, q3, q5 kept where the arm and wrist are well conditioned; the end pose is a small
    # joint step away, so the straight Cartesian segment stays on the same branch.
    robot = Robot.default()
    q_a = np.array([start[0], -0.4 + 0.3 * start[1], 0.7 + 0.4 * start[2], start[3],
                    0.8 + 0.3 * start[4], start[5]])
    q_b = q_a + step
    path = CartesianPath.from_matrices([0.0, 1.0], [robot.fkine(q_a), robot.fkine(q_b)])
    via = path.via_points(5)
    joints = solve_via_points(robot, via, q_a)
    assert np.abs(joints[0] - q_a).max() < 1e-9 and np.abs(joints[-1] - q_b).max() < 1e-9
    for q, target in zip(joints, via.poses()):
        assert np.abs(robot.fkine(q) - target).max() < 1e-9


def test_arm_jacobians_are_the_wrist_centre_derivatives(robot, rng):
    q = rng.uniform(-2.0, 2.0, size=(20, 6))
    step = 1e-6

    def centre(x):  # DH frame 4's origin: the wrist centre
        return robot.frames(x)[4, :3, 3]

    expected = np.array([[(centre(x + step * e) - centre(x - step * e)) / (2 * step)
                          for e in np.eye(6)[:3]] for x in q]).transpose(0, 2, 1)
    assert np.abs(arm_jacobians(robot, q) - expected).max() < 1e-8
