"""RK4 with the torque held over the step, against scipy's DOP853 and against physics."""
import numpy as np
import pytest

from arm_sim.integrate import dop853_step, rk4_step, rk4_step_reference


def _random_state(rng, n=6):
    return rng.uniform(-1.5, 1.5, n), rng.uniform(-1.0, 1.0, n), rng.uniform(-20.0, 20.0, n)


def test_rk4_matches_dop853_over_one_control_period(robot, rng):
    # One 1 ms period, random state and held torque: RK4's local error is O(h^5) ~ 1e-13.
    for _ in range(20):
        q, qd, tau = _random_state(rng)
        wrench = rng.uniform(-5.0, 5.0, 6)
        q1, qd1 = rk4_step(robot, q, qd, tau, wrench, 1e-3)
        q2, qd2 = dop853_step(robot, q, qd, tau, wrench, 1e-3)
        np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd1, qd2, rtol=0, atol=1e-9)


def test_rk4_is_fourth_order(robot, rng):
    # Over a 20 ms hold the global error shrinks 2^4 = 16 times per halving of the sub-step.
    q, qd, tau = _random_state(rng)
    exact = dop853_step(robot, q, qd, tau, None, 0.02)
    errors = []
    for substeps in (1, 2, 4):
        qn, qdn = rk4_step(robot, q, qd, tau, None, 0.02, substeps)
        errors.append(np.abs(np.concatenate((qn, qdn)) - np.concatenate(exact)).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(12.0 < r < 20.0 for r in ratios), (errors, ratios)


def test_compiled_rk4_is_the_reference_arithmetic(robot, rng):
    q, qd, tau = _random_state(rng)
    wrench = rng.uniform(-5.0, 5.0, 6)
    a = rk4_step(robot, q, qd, tau, wrench, 1e-3, 3)
    b = rk4_step_reference(robot, q, qd, tau, wrench, 1e-3, 3)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-14)


def _energy(robot, q, qd):
    return robot.kinetic_energy(q, qd) + robot.potential_energy(q)


def test_free_motion_conserves_energy(robot, rng):
    # No torque, no friction: 2 s at 1 kHz keeps K + U to 1e-8 relative to the energy swing.
    q, qd = rng.uniform(-1.0, 1.0, 6), rng.uniform(-0.5, 0.5, 6)
    e0 = _energy(robot, q, qd)
    k0 = robot.kinetic_energy(q, qd)
    zero = np.zeros(6)
    drift = 0.0
    for _ in range(2000):
        q, qd = rk4_step(robot, q, qd, zero, None, 1e-3)
        drift = max(drift, abs(_energy(robot, q, qd) - e0))
    scale = max(abs(e0), k0, 1.0)
    assert drift / scale < 1e-8


def test_friction_dissipates(friction_robot, rng):
    q, qd = rng.uniform(-1.0, 1.0, 6), rng.uniform(-0.5, 0.5, 6)
    zero = np.zeros(6)
    energies = [_energy(friction_robot, q, qd)]
    for _ in range(500):
        q, qd = rk4_step(friction_robot, q, qd, zero, None, 1e-3)
        energies.append(_energy(friction_robot, q, qd))
    assert np.all(np.diff(energies) < 1e-9)
    assert energies[-1] < energies[0] - 1e-3


def test_held_gravity_torque_keeps_the_arm_still(robot, rng):
    q = rng.uniform(-1.0, 1.0, 6)
    tau = robot.gravity(q)
    q1, qd1 = rk4_step(robot, q, np.zeros(6), tau, None, 0.1, 10)
    np.testing.assert_allclose(q1, q, atol=1e-12)
    np.testing.assert_allclose(qd1, 0.0, atol=1e-11)


def test_short_step_from_rest_follows_constant_acceleration(robot, rng):
    # From rest q(h) = q0 + a h^2 / 2 + O(h^3) with a = B^-1 (tau - G), solved here by numpy.
    q = rng.uniform(-1.0, 1.0, 6)
    tau = rng.uniform(-5.0, 5.0, 6)
    a = np.linalg.solve(robot.inertia(q), tau - robot.gravity(q))
    h = 1e-4
    q1, qd1 = rk4_step(robot, q, np.zeros(6), tau, None, h)
    np.testing.assert_allclose(q1, q + 0.5 * a * h * h, atol=1e-10 * max(1.0, np.abs(a).max()))
    np.testing.assert_allclose(qd1, a * h, rtol=1e-3, atol=1e-9)


@pytest.mark.parametrize("substeps", [1, 4])
def test_payload_wrench_enters_as_joint_load(robot, rng, substeps):
    # Holding tau = G + J^T F_e (J from the kinematics, not the dynamics) keeps the arm still.
    q = rng.uniform(-1.0, 1.0, 6)
    wrench = np.array([0.0, 0.0, 2.0 * 9.81, 0.3, -0.2, 0.1])
    tau = robot.gravity(q) + robot.jacobian(q).T @ wrench
    q1, qd1 = rk4_step(robot, q, np.zeros(6), tau, wrench, 0.05, substeps)
    np.testing.assert_allclose(q1, q, atol=1e-12)
    np.testing.assert_allclose(qd1, 0.0, atol=1e-11)
