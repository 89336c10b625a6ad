"""The plant: zero-order hold, applied torque, effort saturation, sim clock, divergence."""
import numpy as np
import pytest

from arm_model import Robot, config_file
from arm_model.description import read_yaml
from arm_sim.disturbance import Disturbance, FlangeWrench
from arm_sim.integrate import dop853_step
from arm_sim.plant import Plant, PlantDivergence, seconds, step_time_ns


def _robot_with(**limits):
    data = read_yaml(config_file("robot.yaml"))
    for joint in data["joints"]:
        joint["limits"].update(limits)
    return Robot.from_dict(data)


def test_sim_clock_is_integer_nanoseconds():
    assert step_time_ns(0, 1000.0) == 0
    assert step_time_ns(1234, 1000.0) == 1_234_000_000
    assert step_time_ns(1, 3.0) == 333_333_333
    assert seconds(1_500_000_000) == 1.5
    assert seconds(step_time_ns(500, 1000.0)) == 0.5


def test_step_holds_the_torque_over_the_period(robot, rng):
    # The plant's step equals DOP853 with the same torque held constant over 1 ms.
    q0 = rng.uniform(-1.0, 1.0, 6)
    plant = Plant(robot, q0, rate_hz=1000.0)
    command = rng.uniform(-10.0, 10.0, 6)
    applied = plant.step(command)
    np.testing.assert_array_equal(applied, command)
    q_ref, qd_ref = dop853_step(robot, q0, np.zeros(6), command, None, 1e-3)
    np.testing.assert_allclose(plant.q, q_ref, atol=1e-12)
    np.testing.assert_allclose(plant.qd, qd_ref, atol=1e-9)
    assert plant.k == 1 and plant.t == 0.001


def test_dop853_plant_agrees_with_rk4_plant_over_a_second(robot):
    # Gravity-driven swing with a sine disturbance: two integrators, one trajectory.
    runs = []
    for integrator in ("rk4", "dop853"):
        plant = Plant(robot, [0.0, 0.4, -0.3, 0.2, 0.5, 0.0], rate_hz=200.0,
                      integrator=integrator, substeps=4,
                      disturbance=Disturbance("sine", [1.0, 2.0, 1.0, 0.1, 0.1, 0.1], 0.0, 2.0,
                                              n=6))
        for _ in range(200):
            plant.step(robot.gravity(plant.q) * 0.5)
        runs.append(np.concatenate((plant.q, plant.qd)))
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-9)


def test_applied_torque_is_saturated_command_plus_disturbance():
    robot = _robot_with(effort=5.0)
    plant = Plant(robot, np.zeros(6), disturbance=Disturbance("step", [1.0] * 6, 0.0, n=6))
    applied = plant.applied_torque(np.array([10.0, -10.0, 4.0, -4.0, 0.0, 5.5]))
    np.testing.assert_array_equal(applied, [6.0, -4.0, 5.0, -3.0, 1.0, 6.0])


def test_wrench_is_applied_only_in_its_window(robot):
    wrench = FlangeWrench([0.0, 0.0, 20.0, 0.0, 0.0, 0.0], start=0.002, stop=0.004)
    q = np.array([0.0, 0.5, 0.3, 0.0, 0.4, 0.0])
    plant = Plant(robot, q, rate_hz=1000.0, wrench=wrench)
    held = robot.gravity(q) + robot.jacobian(q).T @ wrench.wrench
    # before the window the held torque G + J^T F accelerates the arm; inside it holds it
    plant.step(held)
    assert np.abs(plant.qd).max() > 1e-4
    plant = Plant(robot, q, rate_hz=1000.0, wrench=wrench)
    plant.k = 2
    plant.step(held)
    np.testing.assert_allclose(plant.qd, 0.0, atol=1e-12)


def test_divergence_names_the_joint_and_time(robot):
    plant = Plant(robot, np.zeros(6), rate_hz=100.0)
    with pytest.raises(PlantDivergence) as caught:
        for _ in range(100):
            plant.step(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1e4]))
    error = caught.value
    assert error.joint == "joint6"
    # joint6 ~ 0.1 kg m2: 1e5 rad/s^2 passes 10 x 3 rad/s within the first period
    assert error.t == 0.01
    assert "joint6" in str(error) and "t = 0.010000 s" in str(error)
    assert plant.k == 0 and np.all(plant.q == 0.0)  # the failed step is not taken


def test_non_finite_command_is_refused_before_integrating(robot):
    plant = Plant(robot, np.zeros(6))
    with pytest.raises(ValueError, match=r"command\[2\] \(joint3\): expected a finite torque"):
        plant.step(np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]))
    assert plant.k == 0


def test_non_finite_state_is_divergence(robot):
    plant = Plant(robot, np.zeros(6))
    plant.qd = np.array([0.0, np.inf, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(PlantDivergence, match="state is not finite"):
        plant.step(np.zeros(6))


@pytest.mark.parametrize("kwargs, message", [
    ({"rate_hz": 0.0}, "rate_hz"),
    ({"integrator": "euler"}, "integrator"),
    ({"substeps": 0}, "substeps"),
    ({"velocity_factor": 0.5}, "velocity_factor"),
])
def test_bad_settings_name_the_field(robot, kwargs, message):
    with pytest.raises(ValueError, match=message):
        Plant(robot, np.zeros(6), **kwargs)


def test_bad_initial_state_names_the_field(robot):
    with pytest.raises(ValueError, match="initial_positions: expected 6 values"):
        Plant(robot, np.zeros(5))
    with pytest.raises(ValueError, match="initial_velocities: expected finite"):
        Plant(robot, np.zeros(6), [0.0, np.inf, 0, 0, 0, 0])
