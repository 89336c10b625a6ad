"""Closed-loop behaviour of the cores wired in one process (arm_loop).

Truth is independent of the loop: the closed-form CTC error dynamics, static balances solved
here from the model's B, G and J, and the sampled-PD stability bound.
"""
import numpy as np
import pytest

from arm_control.controller import Controller
from arm_control.reference import JointTrajectory, TrajectoryError
from arm_model import Robot, config_file
from arm_model.description import read_yaml
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop


TARGET = np.deg2rad([30.0, -20.0, 40.0, 10.0, -30.0, 20.0])
KP, KV = np.full(6, 900.0), np.full(6, 60.0)   # omega_n = 30 rad/s, critically damped


def _step(robot):
    return JointTrajectory(robot.joint_names, [0.0], [TARGET])


def _smooth(robot):
    """A quintic-Hermite trajectory through samples of sines, with their v and a."""
    times = np.linspace(0.0, 2.0, 5)
    phase = np.arange(6)
    positions = np.array([0.5 * np.sin(0.5 * t + phase) for t in times])
    velocities = np.array([0.25 * np.cos(0.5 * t + phase) for t in times])
    accelerations = np.array([-0.125 * np.sin(0.5 * t + phase) for t in times])
    return JointTrajectory(robot.joint_names, times, positions, velocities, accelerations)


def _static_error(f, q_d, iterations=60):
    """Solve e = f(q_d - e) by fixed-point iteration (f is small and smooth)."""
    e = np.zeros_like(q_d)
    for _ in range(iterations):
        e = f(q_d - e)
    return e


def _scaled_masses(factor):
    data = read_yaml(config_file("robot.yaml"))
    for joint in data["joints"]:
        joint["link"]["mass"] = joint["link"]["mass"] * factor
    return Robot.from_dict(data)


def _light_wrist(rotor_inertia):
    data = read_yaml(config_file("robot.yaml"))
    data["joints"][5]["motor"]["rotor_inertia"] = rotor_inertia
    return Robot.from_dict(data)


def _without_effort_limits():
    """The default robot without its 1000 N m effort limits: the sampled loop's own stability,
    which the bounds describe (at the limits an unstable wrist chatters between them)."""
    data = read_yaml(config_file("robot.yaml"))
    for joint in data["joints"]:
        joint["limits"]["effort"] = None
    return Robot.from_dict(data)


def test_ctc_step_response_reaches_the_target(robot):
    run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.5),
                                       ControllerSettings(robot, kp=KP, kv=KV)), _step(robot))
    after = run.t >= 2.0
    assert np.abs(np.rad2deg(run.e[after])).max() < 1e-10
    assert run.divergence is None
    # the settled torque holds the arm against gravity at the target (paper fig. 10)
    np.testing.assert_allclose(run.tau_command[-1], robot.gravity(TARGET), atol=1e-9)


def test_ctc_error_follows_the_closed_form_error_dynamics(robot):
    # e'' + Kv e' + Kp e = 0, critically damped: e(t) = (e0 + (de0 + w e0) t) exp(-w t), w = 30.
    # Sampled with a zero-order hold the loop departs from it by O(T): 4x less at 4x the rate.
    deviations = []
    for rate in (1000.0, 4000.0):
        run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=1.0, rate_hz=rate),
                                           ControllerSettings(robot, kp=KP, kv=KV)), _step(robot))
        t = run.t[:, None]
        closed_form = (TARGET + 30.0 * TARGET * t) * np.exp(-30.0 * t)
        deviations.append(np.abs(run.e - closed_form).max())
    assert deviations[0] < 0.01 * np.abs(TARGET).max()
    assert 3.5 < deviations[0] / deviations[1] < 4.5


def test_continuous_ctc_follows_the_closed_form_to_integrator_accuracy(robot):
    run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=1.0),
                                       ControllerSettings(robot, kp=KP, kv=KV), hold="continuous"),
                          _step(robot))
    t = run.t[:, None]
    closed_form = (TARGET + 30.0 * TARGET * t) * np.exp(-30.0 * t)
    assert np.abs(run.e - closed_form).max() < 1e-6 * np.abs(TARGET).max()


def test_ctc_tracks_a_smooth_trajectory_from_matching_initial_conditions(robot):
    trajectory = _smooth(robot)
    q0, qd0, _ = trajectory.sample(0.0)
    # the paper's continuous-time set-up: RMS error below 1e-8 deg
    run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.0, initial_positions=q0,
                                                     initial_velocities=qd0),
                                       ControllerSettings(robot), hold="continuous"), trajectory)
    assert np.sqrt(np.mean(np.rad2deg(run.e) ** 2, axis=0)).max() < 1e-8
    # sampled at T with a hold, the torque lags the moving gravity and inertia terms: an
    # error proportional to T (here ~1e-4 deg at 1 kHz), halved at twice the rate
    rms = []
    for rate in (1000.0, 2000.0):
        run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.0, rate_hz=rate,
                                                         initial_positions=q0,
                                                         initial_velocities=qd0),
                                           ControllerSettings(robot)), trajectory)
        rms.append(np.sqrt(np.mean(np.rad2deg(run.e) ** 2)))
    assert rms[0] < 1e-3
    assert 1.8 < rms[0] / rms[1] < 2.2


def test_pd_gravity_converges_and_plain_pd_sags_by_its_static_balance(robot):
    with_g = run_closed_loop(LoopSettings(PlantSettings(robot, duration=3.0),
                                          ControllerSettings(robot, control_law="pdg", kp=KP,
                                                             kv=KV)), _step(robot))
    assert np.abs(np.rad2deg(with_g.e[-1])).max() < 1e-9
    without = run_closed_loop(LoopSettings(PlantSettings(robot, duration=6.0),
                                           ControllerSettings(robot, control_law="pdg",
                                                              gravity_compensation=False, kp=KP,
                                                              kv=KV)), _step(robot))
    # at rest Kp e = G(q_d - e): the arm hangs below the target by that much
    expected = _static_error(lambda q: robot.gravity(q) / KP, TARGET)
    np.testing.assert_allclose(without.e[-1], expected, atol=1e-9)
    assert np.rad2deg(np.abs(expected[1])) > 1.0   # joint 2 sags visibly (> 1 deg)


def test_light_joint_diverges_at_a_low_rate_and_converges_at_a_high_one():
    # a wrist rotor of 2e-6 kg m2 x 100^2: B_66 ~ 0.02 kg m2, Kv T / B_66 = 3 at 1 kHz (> 2),
    # 0.6 at 5 kHz: sampled PD+G diverges on that joint, then holds; CTC is immune
    light = _light_wrist(2.0e-6)
    b66 = light.inertia(TARGET)[5, 5]
    assert 60.0 / (1000.0 * b66) > 2.0 > 60.0 / (5000.0 * b66)
    from arm_control.laws import sampled_pd_bounds
    assert [i for i, _, _ in sampled_pd_bounds(light, np.zeros(6), KV, 1000.0, "lockstep")] == [5]
    assert sampled_pd_bounds(light, np.zeros(6), KV, 5000.0, "lockstep") == []
    slow = run_closed_loop(LoopSettings(PlantSettings(light, duration=1.0, rate_hz=1000.0),
                                        ControllerSettings(light, control_law="pdg", kp=KP,
                                                           kv=KV)), _step(light))
    assert slow.divergence is not None and slow.divergence.joint == "joint6"
    fast = run_closed_loop(LoopSettings(PlantSettings(light, duration=1.0, rate_hz=5000.0),
                                        ControllerSettings(light, control_law="pdg", kp=KP,
                                                           kv=KV)), _step(light))
    assert fast.divergence is None and np.abs(fast.e[-1]).max() < 1e-3
    ctc = run_closed_loop(LoopSettings(PlantSettings(light, duration=2.0, rate_hz=1000.0),
                                       ControllerSettings(light, control_law="ctc", kp=KP, kv=KV)),
                          _step(light))
    assert ctc.divergence is None and np.abs(np.rad2deg(ctc.e[-1])).max() < 1e-10


def test_realtime_delay_halves_the_margin():
    # one period of delay: the default wrist (B ~ 0.1) at 500 Hz has Kv T / B = 1.2 > 1 and
    # diverges; at 1 kHz (0.6) it holds, as measured on the prototype
    robot = _without_effort_limits()
    pdg = ControllerSettings(robot, control_law="pdg", kp=KP, kv=KV)
    slow = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.0, rate_hz=500.0,
                                                      mode="realtime"), pdg), _step(robot))
    assert slow.divergence is not None and slow.divergence.joint in ("joint4", "joint5", "joint6")
    fast = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.0, rate_hz=1000.0,
                                                      mode="realtime"), pdg), _step(robot))
    assert fast.divergence is None and np.abs(np.rad2deg(fast.e[-1])).max() < 1e-3
    # without the delay, 500 Hz is inside a < 2
    lockstep = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.0, rate_hz=500.0),
                                            pdg), _step(robot))
    assert lockstep.divergence is None


def test_unmodelled_friction_leaves_ctc_in_the_coulomb_band(robot, friction_robot):
    # plant with friction, controller without: CTC converges until B Kp e balances the
    # Coulomb friction F_s of the creeping joints, the static balance of the two models
    run = run_closed_loop(LoopSettings(PlantSettings(friction_robot, duration=4.0),
                                       ControllerSettings(robot, kp=KP, kv=KV)), _step(robot))
    assert run.divergence is None
    coulomb = np.array([j.friction.coulomb for j in friction_robot.joints])
    balance = robot.inertia(run.q[-1]) @ (KP * run.e[-1])
    np.testing.assert_allclose(np.abs(balance), coulomb, rtol=1e-6)
    assert np.abs(run.qd[-1]).max() < 1e-9
    assert np.abs(run.e[-1]).max() < 1e-4 * np.abs(TARGET).max() * 100  # < 1 % of the step


def test_mass_error_gives_the_predicted_bounded_error(robot):
    # controller's links 20 % heavier: at rest B^ Kp e = G(q) - G^(q), with q = q_d - e
    heavy = _scaled_masses(1.2)
    run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=3.0),
                                       ControllerSettings(heavy, kp=KP, kv=KV)), _step(robot))
    expected = _static_error(
        lambda q: np.linalg.solve(heavy.inertia(q), robot.gravity(q) - heavy.gravity(q)) / KP,
        TARGET)
    np.testing.assert_allclose(run.e[-1], expected, atol=1e-10)
    assert np.abs(expected).max() > 1e-4          # the error is real ...
    q0, qd0, _ = _smooth(robot).sample(0.0)
    tracking = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.0,
                                                          initial_positions=q0,
                                                          initial_velocities=qd0),
                                            ControllerSettings(heavy)), _smooth(robot))
    assert np.abs(np.rad2deg(tracking.e)).max() < 1.0   # ... and bounded


def test_payload_wrench_known_or_not_to_the_controller(robot):
    payload = (0.0, 0.0, 2.0 * 9.81, 0.0, 0.0, 0.0)  # F_e, N and N m, base frame
    told = run_closed_loop(LoopSettings(PlantSettings(robot, duration=2.5, wrench=payload),
                                        ControllerSettings(robot, wrench=payload)),
                           _step(robot))
    assert np.abs(np.rad2deg(told.e[-1])).max() < 1e-10
    blind = run_closed_loop(LoopSettings(PlantSettings(robot, duration=3.0, wrench=payload),
                                         ControllerSettings(robot)), _step(robot))
    # at rest B Kp e = J^T F_e (J from the kinematics)
    expected = _static_error(
        lambda q: np.linalg.solve(robot.inertia(q), robot.jacobian(q).T @ np.array(payload)) / KP,
        TARGET)
    np.testing.assert_allclose(blind.e[-1], expected, atol=1e-10)
    assert np.abs(expected).max() > 1e-4


def test_step_disturbance_gives_its_static_error(robot):
    d = np.array([1.0, -2.0, 1.5, 0.2, -0.3, 0.1])
    plant = PlantSettings(robot, duration=3.0, disturbance_type="step",
                          disturbance_magnitude=d, disturbance_start=0.5)
    run = run_closed_loop(LoopSettings(plant, ControllerSettings(robot)), _step(robot))
    # B qdd + N = tau + d at rest: B Kp e = -d
    expected = _static_error(lambda q: -np.linalg.solve(robot.inertia(q), d) / KP, TARGET)
    np.testing.assert_allclose(run.e[-1], expected, atol=1e-10)
    # and the applied torque records the disturbance from its start
    np.testing.assert_allclose(run.tau_applied - run.tau_command,
                               np.where(run.t[:, None] >= 0.5, d, 0.0), atol=1e-12)


def test_before_any_trajectory_the_first_position_is_held(robot):
    q0 = np.array([0.2, -0.3, 0.4, 0.0, 0.3, -0.1])
    run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=0.5, initial_positions=q0),
                                       ControllerSettings(robot)))
    np.testing.assert_allclose(run.q_d, np.tile(q0, (len(run.t), 1)))
    np.testing.assert_allclose(run.q[-1], q0, atol=1e-12)


def test_trajectory_time_zero_is_its_start_stamp(robot):
    # a trajectory starting at sim time 0.25 s holds its first point before that
    trajectory = JointTrajectory(robot.joint_names, [0.0, 1.0], [np.zeros(6), TARGET],
                                 [np.zeros(6)] * 2)
    run = run_closed_loop(LoopSettings(PlantSettings(robot, duration=0.5),
                                       ControllerSettings(robot)), trajectory,
                          trajectory_start=0.25)
    np.testing.assert_array_equal(run.q_d[run.t < 0.25], 0.0)
    k = int(np.searchsorted(run.t, 0.4))
    expected = trajectory.sample(0.4 - 0.25)[0]
    assert np.abs(expected).min() > 1e-3
    np.testing.assert_allclose(run.q_d[k], expected, rtol=1e-12)


def test_far_first_point_is_flagged_or_rejected(robot):
    controller = Controller(robot, start_tolerance=0.1, on_start_error="accept")
    controller.update(0.0, np.zeros(6), np.zeros(6))
    warning = controller.set_trajectory(_step(robot), 0.0)
    assert "points[0].positions: joint3 is 0.698132 rad from the measured position" in warning
    strict = Controller(robot, start_tolerance=0.1, on_start_error="reject")
    strict.update(0.0, np.zeros(6), np.zeros(6))
    with pytest.raises(TrajectoryError, match="joint3 .* rejected"):
        strict.set_trajectory(_step(robot), 0.0)
    assert strict.trajectory is None


def test_a_stamp_more_than_an_hour_ahead_is_rejected_naming_both_times(robot):
    # issue 18.4: a wall-clock stamp (ros2 topic pub's "now") was followed from sim time
    # 1797472313.566157 s, decades after the simulation's 12.5 s
    controller = Controller(robot)
    q = np.zeros(6)
    now = 12.5
    controller.update(now, q, q)
    wall = 1797472313.566157
    from_here = JointTrajectory(robot.joint_names, [0.0, 1.0], [q, TARGET])
    with pytest.raises(TrajectoryError, match=r"header\.stamp: sim time 1797472313\.566157 s is "
                       r"1\.79747e\+09 s after the current sim time 12\.500000 s, more than the "
                       r"3600 s"):
        controller.set_trajectory(from_here, wall, q, now)
    assert controller.trajectory is None  # the held position stays the reference
    np.testing.assert_array_equal(controller.reference(now)[0], q)
    # the horizon itself is still this clock's; a microsecond beyond it is not
    assert controller.set_trajectory(from_here, now + 3600.0, q, now) is None
    assert controller.start == now + 3600.0
    with pytest.raises(TrajectoryError, match="more than the 3600 s"):
        controller.set_trajectory(from_here, now + 3600.000001, q, now)
    assert controller.start == now + 3600.0  # the accepted one stays


def test_trajectory_joints_are_matched_by_name(robot):
    names = robot.joint_names
    shuffled = JointTrajectory(names[::-1], [0.0], [TARGET[::-1]])
    controller = Controller(robot)
    controller.set_trajectory(shuffled, 0.0)
    np.testing.assert_array_equal(controller.reference(1.0)[0], TARGET)
    with pytest.raises(TrajectoryError, match="unknown joint 'elbow'"):
        controller.set_trajectory(JointTrajectory(names[:5] + ["elbow"], [0.0], [TARGET]), 0.0)
    with pytest.raises(TrajectoryError, match="missing joint 'joint6'"):
        controller.set_trajectory(JointTrajectory(names[:5], [0.0], [TARGET[:5]]), 0.0)


def test_effort_limits_saturate_the_command():
    data = read_yaml(config_file("robot.yaml"))
    for joint in data["joints"]:
        joint["limits"]["effort"] = 20.0
    limited = Robot.from_dict(data)
    run = run_closed_loop(LoopSettings(PlantSettings(limited, duration=0.2),
                                       ControllerSettings(limited)), _step(limited))
    assert np.abs(run.tau_command).max() == 20.0
