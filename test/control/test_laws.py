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


def test_sampled_spectral_radius_agrees_with_jurys_test(rng):
    # a double integrator under PD with the torque held over T: by Jury's test (worked out by
    # hand for z^2 - (2 - Kp T^2/2 - Kv T) z + (1 - Kv T + Kp T^2/2)) it is stable exactly
    # when Kv T < 2 and Kp T < 2 Kv (Kp > 0)
    from arm_control.laws import sampled_spectral_radius
    period = 1e-3
    checked = 0
    for _ in range(2000):
        kp, kv = rng.uniform(1.0, 3e5), rng.uniform(0.0, 2500.0)
        margins = (2.0 - kv * period, 2.0 * kv - kp * period)
        if min(abs(m) for m in margins) < 1e-3:
            continue  # too close to the boundary to call
        stable = min(margins) > 0.0
        radius = sampled_spectral_radius([kp], [kv], [1.0], 1.0 / period, "lockstep")[0]
        assert (radius < 1.0) == stable, (kp, kv, radius)
        checked += 1
    assert checked > 1500


def test_sampled_spectral_radius_with_one_period_of_delay_predicts_the_simulated_loop(rng):
    # realtime: u_k acts over period k + 1; simulate the recursion itself and compare growth
    from arm_control.laws import sampled_spectral_radius
    period, mass = 1e-3, 0.2
    for kp, kv in [(900.0, 60.0), (900.0, 190.0), (900.0, 210.0), (5.0e4, 150.0), (1e5, 60.0)]:
        radius = sampled_spectral_radius([kp], [kv], [mass], 1.0 / period, "realtime")[0]
        x, v, u_late = 1e-3, 0.0, 0.0
        trace = []
        for _ in range(1200):
            u = -(kp * x + kv * v)
            x, v = x + period * v + period ** 2 / 2 * u_late / mass, v + period * u_late / mass
            u_late = u
            trace.append(abs(x))
        # the envelope over the last 200 steps against the one before: the radius's power
        rate = (max(trace[1000:]) / max(trace[800:1000])) ** (1.0 / 200)
        assert rate == pytest.approx(radius, rel=2e-3), (kp, kv)
        assert (rate > 1.0) == (radius > 1.0)
    # Kp -> 0: the known bound Kv T / m < 1 of sampled_pd_bounds
    assert sampled_spectral_radius([1e-9], [0.99 * mass / period], [mass], 1e3, "realtime")[0] < 1
    assert sampled_spectral_radius([1e-9], [1.01 * mass / period], [mass], 1e3, "realtime")[0] > 1
