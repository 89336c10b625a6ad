"""Trajectory sampling as joint_trajectory_controller does, against hand-built polynomials."""
import numpy as np
import pytest

from arm_control.reference import JointTrajectory, TrajectoryError

NAMES = ("a", "b")


def test_linear_between_positions_and_hold_outside():
    traj = JointTrajectory(NAMES, [1.0, 3.0], [[0.0, 1.0], [2.0, -1.0]])
    q, qd, qdd = traj.sample(2.0)
    np.testing.assert_allclose(q, [1.0, 0.0])
    np.testing.assert_allclose(qd, [1.0, -1.0])
    np.testing.assert_allclose(qdd, 0.0)
    q, qd, _ = traj.sample(0.5)
    np.testing.assert_allclose(q, [0.0, 1.0]) and np.testing.assert_allclose(qd, 0.0)
    q, qd, _ = traj.sample(10.0)
    np.testing.assert_allclose(q, [2.0, -1.0]) and np.testing.assert_allclose(qd, 0.0)


def test_cubic_hermite_reproduces_a_cubic():
    poly = np.polynomial.Polynomial([0.3, -1.0, 2.0, -0.7])
    times = np.array([0.0, 0.4, 1.5])
    traj = JointTrajectory(("a",), times, poly(times)[:, None], poly.deriv()(times)[:, None])
    for t in np.linspace(0, 1.5, 31)[:-1]:  # [t0, t_end): from t_end on the hold applies
        q, qd, qdd = traj.sample(t)
        assert q[0] == pytest.approx(poly(t), abs=1e-12)
        assert qd[0] == pytest.approx(poly.deriv()(t), abs=1e-11)
        assert qdd[0] == pytest.approx(poly.deriv(2)(t), abs=1e-10)


def test_quintic_hermite_reproduces_a_quintic():
    poly = np.polynomial.Polynomial([0.1, 0.2, -0.3, 0.4, -0.5, 0.6])
    times = np.array([0.0, 0.7, 1.9])
    d1, d2 = poly.deriv(), poly.deriv(2)
    traj = JointTrajectory(("a",), times, poly(times)[:, None], d1(times)[:, None],
                           d2(times)[:, None])
    for t in np.linspace(0, 1.9, 39)[:-1]:
        q, qd, qdd = traj.sample(t)
        assert q[0] == pytest.approx(poly(t), abs=1e-12)
        assert qd[0] == pytest.approx(d1(t), abs=1e-11)
        assert qdd[0] == pytest.approx(d2(t), abs=1e-10)


def test_samples_are_right_limits_at_the_ends():
    """What a sampled controller holds over [t, t + T): the motion from the first knot on,
    the rest from the last knot on (the spline's end acceleration is not held past the end)."""
    times = np.array([0.0, 1.0])
    traj = JointTrajectory(("a",), times, [[0.0], [1.0]], [[0.0], [0.0]], [[2.0], [-3.0]])
    q, qd, qdd = traj.sample(0.0)
    assert (q[0], qd[0], qdd[0]) == (0.0, 0.0, 2.0)
    q, qd, qdd = traj.sample(1.0)
    assert (q[0], qd[0], qdd[0]) == (1.0, 0.0, 0.0)
    q, qd, qdd = traj.sample(np.nextafter(1.0, 0.0))
    assert q[0] == pytest.approx(1.0) and qdd[0] == pytest.approx(-3.0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(joint_names=(), times=[0.0], positions=np.zeros((1, 0))), "joint_names: expected at least one"),
    (dict(joint_names=("a", "a"), times=[0.0], positions=[[0, 0]]), "duplicated name 'a'"),
    (dict(joint_names=NAMES, times=[], positions=np.zeros((0, 2))), "at least one point"),
    (dict(joint_names=NAMES, times=[0.0, 1.0, 1.0], positions=np.zeros((3, 2))),
     r"points\[2\].time_from_start: expected strictly increasing"),
    (dict(joint_names=NAMES, times=[0.0, np.nan], positions=np.zeros((2, 2))), "finite times"),
    (dict(joint_names=NAMES, times=[0.0, 1.0], positions=np.zeros((2, 3))), r"positions: expected 2 points x 2 joints"),
    (dict(joint_names=NAMES, times=[0.0, 1.0], positions=[[0, 0], [np.inf, 0]]), r"points\[1\].positions: expected finite"),
    (dict(joint_names=NAMES, times=[0.0, 1.0], positions=np.zeros((2, 2)), accelerations=np.zeros((2, 2))),
     "accelerations given without velocities"),
])
def test_bad_trajectories_rejected_with_reason(kwargs, message):
    with pytest.raises(TrajectoryError, match=message):
        JointTrajectory(**kwargs)
