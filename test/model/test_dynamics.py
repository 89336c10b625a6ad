"""Dynamics against physical laws, finite differences and a second method.

Two ways in the code are held to each other (the paper's Euler-Lagrange form in
arm_model.lagrange, the Newton-Euler fast path in arm_model.fast); both are held
to independent truth: the Lagrangian differentiated numerically, the kinetic
energy from numerically differentiated body motion, energy conservation.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from arm_model import lagrange


def _richardson(f, x, direction, h=1e-3):
    """Fourth-order central difference of f along ``direction`` at x (step h in norm)."""
    h = h / max(1.0, float(np.linalg.norm(direction)))
    d = direction * h
    return (8 * (f(x + d) - f(x - d)) - (f(x + 2 * d) - f(x - 2 * d))) / (12 * h)


def _states(rng, count=20):
    for _ in range(count):
        yield rng.uniform(-3, 3, 6), rng.normal(0, 1.5, 6), rng.normal(0, 3, 6)


def test_inertia_symmetric_positive_definite(robot, rng):
    for q, _, _ in _states(rng, 50):
        b = robot.inertia(q)
        np.testing.assert_allclose(b, b.T, atol=1e-15)
        assert np.linalg.eigvalsh(b).min() > 0.05  # reflected rotor inertia >= 0.1 on the diagonal


def test_inertia_at_home_by_hand_for_the_last_joint(robot):
    # joint 6 moves only link 6 (about its own z through the com) and rotor 6 (k^2 I_m):
    # b66 = Izz6 + k6^2 Im6 = 1e-4 + 100^2 * 1e-5
    assert robot.inertia(np.zeros(6))[5, 5] == pytest.approx(1e-4 + 0.1, abs=1e-15)


def test_gravity_at_home_by_hand(robot):
    # At home links 2..6 and motors 3..6 hang from joint 2, whose axis is -y0 through
    # O1 = [0, 0, 0.201]. Their com x-coordinates: link2 0.39-0.195, motor3 at O2 x = 0.39,
    # link3..6 and motors 4..6 on the vertical forearm at x = 0.39.
    masses_at_a2 = 2.5 + 0.4 + 0.3 + 0.2 + 1.0 + 0.6 + 0.5 + 0.4
    moment = 9.81 * (3.5 * 0.195 + masses_at_a2 * 0.390)
    # torque about -y0 needed to hold weight at +x: tau2 = (r x F).(-y0) with F = +m g z0 support
    np.testing.assert_allclose(robot.gravity(np.zeros(6)), [0, moment, 0, 0, 0, 0], atol=1e-12)


def test_fast_path_equals_euler_lagrange_reference(friction_robot, rng):
    robot = friction_robot
    for q, qd, qdd in _states(rng, 30):
        wrench = rng.normal(0, 5, 6)
        b = lagrange.inertia(robot.dh, robot.body_list, q)
        c = lagrange.coriolis(robot.dh, robot.body_list, q, qd)
        g = lagrange.gravity(robot.dh, robot.body_list, q, robot.gravity_vector)
        tau_reference = b @ qdd + c @ qd + robot.friction(qd) + g + robot.jacobian(q).T @ wrench
        np.testing.assert_allclose(robot.inertia(q), b, atol=1e-10)
        np.testing.assert_allclose(robot.gravity(q), g, atol=1e-10)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd, wrench), tau_reference,
                                   atol=1e-10)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau_reference, wrench), qdd,
                                   atol=1e-10)


def test_inertia_derivative_equals_finite_differences(robot, rng):
    for q, _, _ in _states(rng, 10):
        analytic = lagrange.inertia_derivative(robot.dh, robot.body_list, q)
        for k in range(6):
            numeric = _richardson(robot.inertia, q, np.eye(6)[k])
            np.testing.assert_allclose(analytic[k], numeric, atol=1e-10)


def test_bdot_minus_2c_is_skew_symmetric(robot, rng):
    for q, qd, _ in _states(rng, 20):
        b_dot = _richardson(robot.inertia, q, qd)  # dB/dt along qd, numerically
        n = b_dot - 2 * robot.coriolis(q, qd)
        np.testing.assert_allclose(n, -n.T, atol=1e-10)


def test_gravity_is_the_gradient_of_potential_energy(robot, rng):
    for q, _, _ in _states(rng, 20):
        numeric = np.array([_richardson(robot.potential_energy, q, e) for e in np.eye(6)])
        np.testing.assert_allclose(robot.gravity(q), numeric, atol=1e-9)


def test_kinetic_energy_from_numerical_body_motion(robot, rng):
    """K = 1/2 qd^T B qd equals the sum of body energies from differentiated poses."""
    for q, qd, _ in _states(rng, 10):
        def poses(t):
            return robot.frames(q + t * qd)
        h = 1e-5
        plus, minus, now = poses(h), poses(-h), poses(0.0)
        energy = 0.0
        for body in robot.body_list:
            frame = body.carrier
            com = lambda p: p[frame, :3, 3] + p[frame, :3, :3] @ body.com
            velocity = (com(plus) - com(minus)) / (2 * h)
            rotation = now[frame, :3, :3]
            spin = (plus[frame, :3, :3] - minus[frame, :3, :3]) / (2 * h) @ rotation.T
            omega = np.array([spin[2, 1], spin[0, 2], spin[1, 0]])
            if body.spin is not None:
                joint, ratio = body.spin
                omega = omega + ratio * qd[joint - 1] * rotation[:, 2]
            tensor = rotation @ body.inertia @ rotation.T
            energy += 0.5 * body.mass * velocity @ velocity + 0.5 * omega @ tensor @ omega
        assert robot.kinetic_energy(q, qd) == pytest.approx(energy, rel=1e-8)


def test_equation_of_motion_equals_euler_lagrange_of_the_lagrangian(robot, rng):
    """tau = d/dt dL/dqd - dL/dq, every derivative taken numerically of L = K - U."""
    def lagrangian(q, qd):
        return robot.kinetic_energy(q, qd) - robot.potential_energy(q)

    for q, qd, qdd in _states(rng, 10):
        def momentum(t):  # dL/dqd along q(t) = q + qd t + qdd t^2 / 2
            qt, qdt = q + qd * t + 0.5 * qdd * t * t, qd + qdd * t
            return np.array([_richardson(lambda v: lagrangian(qt, v), qdt, e) for e in np.eye(6)])
        d_momentum = _richardson(momentum, 0.0, 1.0)
        d_position = np.array([_richardson(lambda x: lagrangian(x, qd), q, e) for e in np.eye(6)])
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), d_momentum - d_position,
                                   atol=1e-7)


def _integrate(robot, q0, qd0, duration, tau=None):
    zero = np.zeros(robot.n)

    def rhs(_, x):
        q, qd = x[:6], x[6:]
        return np.concatenate([qd, robot.forward_dynamics(q, qd, zero if tau is None else tau)])

    return solve_ivp(rhs, (0.0, duration), np.concatenate([q0, qd0]), method="DOP853",
                     rtol=1e-12, atol=1e-12, dense_output=False,
                     t_eval=np.linspace(0, duration, 101))


def _energy(robot, x):
    return robot.kinetic_energy(x[:6], x[6:]) + robot.potential_energy(x[:6])


def test_energy_is_conserved_without_torque_or_friction(robot):
    q0, qd0 = np.radians([10, -40, 70, 20, 50, -30]), np.array([0.5, -0.3, 0.8, 1.0, -0.5, 0.7])
    solution = _integrate(robot, q0, qd0, 10.0)
    energies = np.array([_energy(robot, x) for x in solution.y.T])
    scale = np.abs(energies).max()
    assert np.abs(energies - energies[0]).max() / scale < 1e-8


def test_friction_dissipates_energy(friction_robot, rng):
    # Integrated with viscous friction only: Coulomb's sign switch would stall a
    # tight-tolerance integrator at every velocity reversal.
    from arm_model import Robot, config_file
    import yaml
    doc = yaml.safe_load(config_file("robot_friction.yaml").read_text())
    for joint in doc["joints"]:
        joint["friction"]["coulomb"] = 0.0
    viscous_robot = Robot.from_dict(doc)
    q0, qd0 = np.radians([10, -40, 70, 20, 50, -30]), np.array([0.5, -0.3, 0.8, 1.0, -0.5, 0.7])
    solution = _integrate(viscous_robot, q0, qd0, 2.0)
    energies = np.array([_energy(viscous_robot, x) for x in solution.y.T])
    assert np.all(np.diff(energies) < 1e-9)
    assert energies[-1] < energies[0] - 0.1
    # With Coulomb friction too, the rate of energy change is minus the friction power,
    # dE/dt = -qd . (Fv qd + Fs sgn qd), at any state.
    robot = friction_robot
    for q, qd, _ in _states(rng, 10):
        qdd = robot.forward_dynamics(q, qd, np.zeros(6))
        power = _richardson(lambda s: _energy(robot, np.concatenate([q + qd * s + 0.5 * qdd * s * s,
                                                                       qd + qdd * s])), 0.0, 1.0,
                            h=1e-4)
        assert -qd @ robot.friction(qd) < 0
        assert power == pytest.approx(-qd @ robot.friction(qd), rel=1e-6, abs=1e-9)


def test_wrench_enters_as_jacobian_transpose(robot, rng):
    for q, qd, qdd in _states(rng, 10):
        wrench = rng.normal(0, 10, 6)
        difference = robot.inverse_dynamics(q, qd, qdd, wrench) - robot.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(difference, robot.jacobian(q).T @ wrench, atol=1e-11)


def test_compiled_coriolis_equals_the_christoffel_reference(friction_robot, rng):
    from arm_model import fast
    robot = friction_robot
    for q, qd, _ in _states(rng, 20):
        np.testing.assert_allclose(fast.inertia_derivative(robot._params, q),
                                   lagrange.inertia_derivative(robot.dh, robot.body_list, q),
                                   atol=1e-10)
        np.testing.assert_allclose(robot.coriolis(q, qd),
                                   lagrange.coriolis(robot.dh, robot.body_list, q, qd), atol=1e-10)
        # and C qd is Newton-Euler's velocity product term
        np.testing.assert_allclose(robot.coriolis(q, qd) @ qd,
                                   robot.nonlinear_effects(q, qd) - robot.gravity(q)
                                   - robot.friction(qd), atol=1e-10)
