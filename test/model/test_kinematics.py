"""Forward and inverse kinematics against hand-computed poses, finite differences and scipy."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from arm_model import IKError
from arm_model.kinematics import wrist_euler_zyz

DOWN = np.diag([1.0, -1.0, -1.0])  # flange axes at home: x = x0, y = -y0, z = -z0


def _pose(rotation, position):
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, position
    return out


def test_fkine_home_by_hand(robot):
    # O1 = [0,0,d1]; O2 = O1 + d2 z1 + a2 x1 with z1 = -y0; O3 = O2 + d3 z2;
    # z3 = -z0, so O4 = O3 - d4 z0; frames 4-5 share the origin; O6 = O5 + d6 z5, z5 = -z0.
    expected = _pose(DOWN, [0.390, 0.065 - 0.065, 0.201 - 0.380 - 0.083])
    np.testing.assert_allclose(robot.fkine(np.zeros(6)), expected, atol=1e-15)


def test_fkine_shoulder_up_by_hand(robot):
    # q2 = 90 deg turns link 2 up (x2 = z0); the forearm then points along x0 (z3 = x0)
    # and with q4 = q5 = 0 the flange axis z6 = z3 = x0.
    pose = robot.fkine(np.radians([0, 90, 0, 0, 0, 0]))
    np.testing.assert_allclose(pose[:3, 3], [0.380 + 0.083, 0.0, 0.201 + 0.390], atol=1e-15)
    np.testing.assert_allclose(pose[:3, 2], [1.0, 0.0, 0.0], atol=1e-15)


def test_fkine_base_rotation_by_hand(robot):
    pose = robot.fkine(np.radians([90, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(pose[:3, 3], [0.0, 0.390, -0.262], atol=1e-15)


def test_jacobian_equals_finite_differences_of_fkine(robot, rng):
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(-3, 3, 6)
        jac = robot.jacobian(q)
        numeric = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            plus, minus = robot.fkine(q + dq), robot.fkine(q - dq)
            numeric[:3, j] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
            d_rot = (plus[:3, :3] - minus[:3, :3]) / (2 * h) @ robot.fkine(q)[:3, :3].T
            numeric[3:, j] = [d_rot[2, 1], d_rot[0, 2], d_rot[1, 0]]
        np.testing.assert_allclose(jac, numeric, atol=1e-8)


def test_wrist_euler_matches_scipy_zyz(rng):
    for rotation in Rotation.random(200, random_state=1):
        phi, theta, psi, _ = wrist_euler_zyz(rotation.as_matrix())
        reference = rotation.as_euler("ZYZ")
        np.testing.assert_allclose(Rotation.from_euler("ZYZ", [phi, theta, psi]).as_matrix(),
                                   rotation.as_matrix(), atol=1e-12)
        assert theta == pytest.approx(reference[1], abs=1e-10)


def _random_configurations(robot, rng, count):
    """Random joint vectors inside the limits, clear of the wrist singularity and of the
    elbow and shoulder singularities, where the nearest branch is well defined."""
    out = []
    while len(out) < count:
        q = rng.uniform(-3.0, 3.0, 6)
        if abs(math.sin(q[4])) < 0.05 or abs(math.cos(q[2])) < 0.05:
            continue
        centre = robot.frames(q)[4, :3, 3]
        if math.hypot(centre[0], centre[1]) < 0.05:
            continue
        out.append(q)
    return out


def test_ikine_round_trip_on_thousands_of_poses_every_branch(robot, rng):
    branches = set()
    for q in _random_configurations(robot, rng, 2000):
        pose = robot.fkine(q)
        solution = robot.ikine(pose, q + rng.normal(0, 0.02, 6))
        np.testing.assert_allclose(robot.fkine(solution), pose, atol=1e-10)
        np.testing.assert_allclose(solution, q, atol=1e-7)
        centre = robot.frames(q)[4, :3, 3]
        shoulder = np.sign(centre[0] * math.cos(q[0]) + centre[1] * math.sin(q[0]))
        branches.add((shoulder, np.sign(math.cos(q[2])), np.sign(q[4])))
    assert len(branches) == 8  # shoulder x elbow x wrist flip, all exercised


def test_ikine_from_far_seed_reaches_the_pose(robot, rng):
    for q in _random_configurations(robot, rng, 200):
        pose = robot.fkine(q)
        solution = robot.ikine(pose)  # seeded at zeros
        np.testing.assert_allclose(robot.fkine(solution), pose, atol=1e-10)


def test_ikine_picks_the_wrist_branch_nearest_the_seed(robot):
    q = np.radians([10, -30, 50, 40, 60, -20])
    flipped = q + np.radians([0, 0, 0, 180, 0, 180])
    flipped[4] = -q[4]
    flipped[3] -= 2 * math.pi if flipped[3] > math.pi else 0
    pose = robot.fkine(q)
    np.testing.assert_allclose(robot.fkine(flipped), pose, atol=1e-12)
    np.testing.assert_allclose(robot.ikine(pose, q + 0.1), q, atol=1e-9)
    np.testing.assert_allclose(robot.ikine(pose, flipped + 0.1), flipped, atol=1e-9)


def test_wrist_singularity_keeps_q4_at_seed(robot):
    q = np.radians([20, -40, 70, 0, 0, 0])
    q[3], q[5] = 0.7, -0.2
    pose = robot.fkine(q)
    solution = robot.ikine(pose, np.array([0.2, -0.7, 1.2, 0.3, 0.1, 0.0]))
    assert solution[3] == pytest.approx(0.3, abs=1e-12)
    assert solution[4] == pytest.approx(0.0, abs=1e-12)
    assert solution[3] + solution[5] == pytest.approx(0.5, abs=1e-9)
    np.testing.assert_allclose(robot.fkine(solution), pose, atol=1e-10)


def test_unreachable_pose_says_how_far(robot):
    # the wrist centre reaches at most a2 + d4 = 0.77 m from the shoulder O1 = [0, 0, 0.201]
    pose = _pose(DOWN, [1.5, 0.0, 0.201 - 0.083])  # wrist centre [1.5, 0, 0.201]
    with pytest.raises(IKError, match="unreachable") as info:
        robot.ikine(pose)
    distance = float(str(info.value).split("is ")[-1].split(" m")[0])
    assert distance == pytest.approx(1.5 - 0.77, abs=1e-6)


@pytest.mark.parametrize("pose, message", [
    (np.full((4, 4), np.nan), "finite 4x4"),
    (np.eye(3), "finite 4x4"),
    (_pose(np.diag([1.0, 1.0, -1.0]), [0.4, 0, 0]), "orthonormal with determinant"),
])
def test_ikine_rejects_malformed_poses(robot, pose, message):
    with pytest.raises(IKError, match=message):
        robot.ikine(pose)


def test_ikine_is_continuous_along_a_path(robot):
    start, end = np.radians([-20, -30, 60, 10, 50, 0]), np.radians([40, -60, 80, -30, 70, 45])
    previous = start
    for s in np.linspace(0, 1, 200):
        pose = robot.fkine(start + s * (end - start))
        solution = robot.ikine(pose, previous)
        assert np.abs(solution - previous).max() < 0.05
        previous = solution
    np.testing.assert_allclose(previous, end, atol=1e-9)


def test_compiled_kinematics_equal_the_numpy_reference(robot, rng):
    from arm_model import kinematics, oracle
    for q in _random_configurations(robot, rng, 100):
        np.testing.assert_allclose(robot.frames(q), oracle.frames(robot.dh, q), atol=1e-14)
        np.testing.assert_allclose(robot.jacobian(q), oracle.jacobian(robot.dh, q), atol=1e-14)
        pose, seed = robot.fkine(q), q + 0.03
        reference = kinematics.ikine(robot.dh, pose, seed, robot.position_limits,
                                     oracle.solve_wrist_position, oracle.frames)
        np.testing.assert_allclose(robot.ikine(pose, seed), reference, atol=1e-12)
