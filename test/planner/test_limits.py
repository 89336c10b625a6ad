"""Limit reports against hand-computed values, and uniform time scaling."""
import math

import numpy as np
import pytest

from arm_planner import (LimitError, LimitOptions, check_limits, joint_spline, spline_trajectory,
                         time_scale)

NAMES = ["joint1", "joint2"]


def rest_to_rest(duration, stroke):
    """Two-point clamped spline: q = stroke (3 s^2 - 2 s^3), s = t / T, joint1 only moves.

    By hand: max |qd| = 1.5 stroke / T at t = T / 2; max |qdd| = 6 stroke / T^2 at t = 0 and T.
    """
    return joint_spline([0.0, duration], [[0.0, 0.2], [stroke, 0.2]], "clamped")


def test_velocity_and_acceleration_excess_named_with_time_and_amount():
    spline = rest_to_rest(0.4, 1.0)  # 3.75 rad/s at 0.2 s, 37.5 rad/s^2 at 0 s and 0.4 s
    violations = check_limits(spline, NAMES, [None, None], np.array([3.0, 3.0]),
                              np.array([20.0, 20.0]))
    assert [(v.joint, v.quantity) for v in violations] == [("joint1", "velocity"),
                                                           ("joint1", "acceleration")]
    velocity, acceleration = violations
    assert velocity.time == pytest.approx(0.2, abs=1e-12)
    assert velocity.value == pytest.approx(3.75, rel=1e-12)
    assert velocity.excess == pytest.approx(0.75, rel=1e-9)
    assert acceleration.time in (pytest.approx(0.0, abs=1e-12), pytest.approx(0.4, abs=1e-12))
    assert acceleration.value == pytest.approx(37.5, rel=1e-12)
    assert acceleration.excess == pytest.approx(17.5, rel=1e-9)
    assert "joint1 velocity |3.75| rad/s at t = 0.2 s exceeds its limit 3 rad/s by 0.75 rad/s" \
        in str(velocity)


def test_within_limits_reports_nothing():
    spline = rest_to_rest(1.0, 1.0)  # 1.5 rad/s, 6 rad/s^2
    assert check_limits(spline, NAMES, [(-1.0, 1.5), (-1.0, 1.0)], np.array([1.6, 1.6]),
                        np.array([6.1, 6.1])) == []


def test_position_excess_between_knots_is_found():
    # Natural spline through 0, 1, 0 at t = 0, 1, 2 peaks at t = 1 (1 rad) only at the knot;
    # through 0, 1, 1, 0 at t = 0, 1, 2, 3 it overshoots between the knots 1 and 2.
    spline = joint_spline([0.0, 1.0, 2.0, 3.0], [[0.0, 0], [1.0, 0], [1.0, 0], [0.0, 0]],
                          "natural")
    peak = spline(1.5)[0]  # symmetric: the maximum is at t = 1.5 s
    assert peak > 1.0
    violations = check_limits(spline, NAMES, [(-0.5, 1.0), None], np.full(2, np.inf))
    assert len(violations) == 1
    v = violations[0]
    assert (v.joint, v.quantity) == ("joint1", "position")
    assert v.time == pytest.approx(1.5, abs=1e-12)
    assert v.value == pytest.approx(peak, rel=1e-12)
    assert v.excess == pytest.approx(peak - 1.0, rel=1e-9)
    below = check_limits(spline, NAMES, [(0.1, 2.0), None], np.full(2, np.inf))
    assert [(x.time, x.value, x.limit) for x in below] == [(0.0, 0.0, 0.1)]


class TwoJointRobot:
    joint_names = NAMES
    position_limits = [(-3.0, 3.0), (-3.0, 3.0)]
    velocity_limits = np.array([3.0, 3.0])


def test_limits_reported_as_an_error_unless_time_scaling_slows_it():
    times, joints = [0.0, 0.4], [[0.0, 0.2], [1.0, 0.2]]
    limits = LimitOptions(acceleration=np.array([20.0, 20.0]))
    with pytest.raises(LimitError, match="joint1 velocity .*joint1 acceleration") as caught:
        spline_trajectory(TwoJointRobot(), times, joints, "clamped", limits, "test.yaml")
    assert "test.yaml" in str(caught.value) and "time_scaling: true" in str(caught.value)
    assert len(caught.value.violations) == 2

    scaled = LimitOptions(acceleration=np.array([20.0, 20.0]), time_scaling=True)
    trajectory, factor = spline_trajectory(TwoJointRobot(), times, joints, "clamped", scaled)
    # by hand: velocity needs 3.75 / 3 = 1.25x, acceleration sqrt(37.5 / 20) = 1.369x
    assert factor == pytest.approx(math.sqrt(37.5 / 20.0), rel=1e-8)
    assert trajectory.duration == pytest.approx(0.4 * factor, abs=0.5e-9)  # whole nanoseconds
    assert np.abs(trajectory.accelerations).max() <= 20.0
    assert np.abs(trajectory.accelerations).max() == pytest.approx(20.0, rel=1e-6)
    assert np.abs(trajectory.positions - np.array(joints)).max() < 1e-15  # same knots, slower


def test_time_scale_factor_by_hand():
    spline = rest_to_rest(0.5, 1.0)  # 3 rad/s, 24 rad/s^2
    violations = check_limits(spline, NAMES, [None, None], np.array([2.0, 2.0]),
                              np.array([100.0, 100.0]))
    assert time_scale(violations) == pytest.approx(1.5, rel=1e-8)
    assert time_scale([]) == 1.0


def test_position_excess_is_not_scaled_away():
    limits = LimitOptions(time_scaling=True)
    with pytest.raises(LimitError, match="joint1 position") as caught:
        spline_trajectory(TwoJointRobot(), [0.0, 5.0], [[0.0, 0.0], [3.2, 0.0]], "clamped", limits)
    assert caught.value.violations[0].value == pytest.approx(3.2)


@pytest.mark.parametrize("kind", ["clamped", "natural"])
def test_exact_worst_values_match_a_dense_search(rng, kind):
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 0.5, size=7))])
    spline = joint_spline(times, rng.uniform(-2.0, 2.0, size=(8, 2)), kind)
    violations = check_limits(spline, NAMES, [(-0.01, 0.01)] * 2, np.full(2, 1e-3),
                              np.full(2, 1e-3))  # tiny limits: every worst value is reported
    grid = np.union1d(np.linspace(times[0], times[-1], 200001), times)
    for v in violations:
        j = NAMES.index(v.joint)
        order = {"position": 0, "velocity": 1, "acceleration": 2}[v.quantity]
        values = spline(grid, order)[:, j]
        if v.quantity == "position":
            dense = values.max() if v.limit > 0 else values.min()
            assert v.value == pytest.approx(dense, abs=1e-8)
        else:
            assert v.value == pytest.approx(np.abs(values).max(), rel=1e-8)
            assert v.value >= np.abs(values).max() - 1e-12  # never below a sampled value
        assert abs(spline(v.time, order)[j]) == pytest.approx(abs(v.value), rel=1e-12)
    assert len(violations) == 8  # both position bounds, velocity, acceleration, two joints


def test_time_scaling_keeps_the_path_in_joint_space(rng):
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 0.3, size=5))])
    joints = rng.uniform(-1.0, 1.0, size=(6, 2))
    limits = LimitOptions(acceleration=np.array([5.0, 5.0]), time_scaling=True)
    fast = joint_spline(times, joints, "natural")
    trajectory, factor = spline_trajectory(TwoJointRobot(), times, joints, "natural", limits)
    assert factor > 1.0
    assert np.abs(trajectory.positions - joints).max() < 1e-15  # the same via points
    # Stretched knots are rounded to whole nanoseconds (0.5 ns at most), which moves the curve
    # by about its rate times that; allow ten times it.
    shift = 0.5e-9
    bound_q = 10.0 * np.abs(fast(np.linspace(0, times[-1], 1001), 1)).max() / factor * shift
    bound_qd = 10.0 * np.abs(fast(np.linspace(0, times[-1], 1001), 2)).max() / factor * shift
    for t in np.linspace(0.0, times[-1], 301):
        q, qd, _ = trajectory.sample(t * factor)
        assert np.abs(q - fast(t)).max() < bound_q
        assert np.abs(qd * factor - fast(t, 1)).max() < bound_qd * factor
