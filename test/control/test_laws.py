"""The control laws against the model's quantities computed separately, and the checks around."""
import numpy as np
import pytest

from arm_control.laws import (GainError, computed_torque, pd_gravity, sampled_pd_bounds, saturate,
                              validate_gains)


def test_ctc_is_b_times_v_plus_n(friction_robot, rng):
    # eq. (42) from the Euler-Lagrange pieces (Christoffel C, numpy), not from the RNEA shortcut
    robot = friction_robot
    for _ in range(10):
        q, qd = rng.uniform(-1.5, 1.5, 6), rng.uniform(-1.0, 1.0, 6)
        q_d, qd_d, qdd_d = rng.uniform(-1.5, 1.5, 6), rng.uniform(-1, 1, 6), rng.uniform(-5, 5, 6)
        kp, kv = rng.uniform(100, 1000, 6), rng.uniform(10, 60, 6)
        wrench = rng.uniform(-10, 10, 6)
        v = qdd_d + kv * (qd_d - qd) + kp * (q_d - q)
        n_term = (robot.coriolis(q, qd) @ qd + robot.friction(qd) + robot.gravity(q)
                  + robot.jacobian(q).T @ wrench)
        expected = robot.inertia(q) @ v + n_term
        got = computed_torque(robot, q, qd, q_d, qd_d, qdd_d, kp, kv, wrench)
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_pd_gravity_hand_values(robot):
    q = np.array([0.0, 0.3, -0.2, 0.0, 0.1, 0.0])
    qd = np.array([0.1, 0.0, 0.0, -0.2, 0.0, 0.0])
    q_d = q + np.array([0.01, 0.0, 0.02, 0.0, 0.0, -0.01])
    qd_d = np.zeros(6)
    kp, kv = np.full(6, 900.0), np.full(6, 60.0)
    pd = np.array([9.0 - 6.0, 0.0, 18.0, 12.0, 0.0, -9.0])
    np.testing.assert_allclose(pd_gravity(robot, q, qd, q_d, qd_d, kp, kv, gravity=False), pd,
                               atol=1e-12)
    np.testing.assert_allclose(pd_gravity(robot, q, qd, q_d, qd_d, kp, kv),
                               pd + robot.gravity(q), atol=1e-12)


def test_saturate():
    limits = np.array([1.0, np.inf, 2.0])
    np.testing.assert_array_equal(saturate(np.array([-3.0, 1e9, 1.5]), limits), [-1.0, 1e9, 1.5])


@pytest.mark.parametrize("kp, kv, message", [
    ([900.0] * 5, [60.0] * 6, "kp: expected 6 gains"),
    ([900.0] * 6, [60.0] * 7, "kv: expected 6 gains"),
    ([900.0] * 5 + [-1.0], [60.0] * 6, r"kp\[5\]: expected a gain >= 0, got -1.0"),
    ([900.0] * 6, [60.0, np.nan] + [60.0] * 4, "kv: expected finite gains"),
    ([900.0] * 6, [60.0, np.inf] + [60.0] * 4, "kv: expected finite gains"),
])
def test_bad_gains_name_the_parameter(kp, kv, message):
    with pytest.raises(GainError, match=message):
        validate_gains(kp, kv, 6)


def test_sampling_bound_of_the_default_arm(robot):
    # reflected rotor inertia >= 0.1 kg m2 on every joint: Kv T / B_ii <= 0.6 at 1 kHz
    q = np.zeros(6)
    assert sampled_pd_bounds(robot, q, np.full(6, 60.0), 1000.0, "lockstep") == []
    assert sampled_pd_bounds(robot, q, np.full(6, 60.0), 1000.0, "realtime") == []
    # at 500 Hz realtime the three wrist joints (B_ii ~ 0.1) pass a = 1.2 > 1
    bad = sampled_pd_bounds(robot, q, np.full(6, 60.0), 500.0, "realtime")
    assert [i for i, _, _ in bad] == [3, 4, 5]
    b = np.diag(robot.inertia(q))
    for i, ratio, bound in bad:
        assert ratio == pytest.approx(60.0 * 0.002 / b[i]) and bound == 1.0
    # the same gains in lockstep at 500 Hz are within a < 2
    assert sampled_pd_bounds(robot, q, np.full(6, 60.0), 500.0, "lockstep") == []
