"""The plant's end stops and what a refused step does (issue 18, items 2 and 3): a plastic stop
at each position limit, held to energy and to the impulse computed here from the paper's
Lagrange model; the effort limits of the default robot; the freeze of ``on_divergence``."""
import numpy as np
import pytest

from arm_model import Robot, config_file, lagrange
from arm_model.description import read_yaml
from arm_sim.loop import SteppingPolicy
from arm_sim.plant import Plant, PlantDivergence


def _robot(gravity=None, positions=True, effort=1000.0):
    data = read_yaml(config_file("robot.yaml"))
    if gravity is not None:
        data["gravity"] = gravity
    for joint in data["joints"]:
        if not positions:
            joint["limits"].pop("position")
        joint["limits"]["effort"] = effort
    return Robot.from_dict(data)


def _energy(robot, plant):
    return robot.kinetic_energy(plant.q, plant.qd) + robot.potential_energy(plant.q)


def test_a_joint_stopped_alone_keeps_the_velocities_of_the_plastic_impact():
    # No gravity, joint1 (the base's vertical axis: B does not depend on q1) spinning into its
    # upper stop, the others free. The free plant's step gives the state the stop meets; the
    # stop's impulse acts on joint1 alone and leaves it at rest:
    # qd+ = qd - B^-1 e1 qd_1 / (B^-1)_11, with B from the Lagrange model, not the fast path.
    space = _robot(gravity=[0.0, 0.0, 0.0])
    free = _robot(gravity=[0.0, 0.0, 0.0], positions=False)
    q0 = np.array([3.048, -0.4, 0.9, 0.3, -0.5, 0.2])
    qd0 = np.array([2.5, 0.1, -0.2, 0.3, 0.0, -0.1])
    stopped, ahead = Plant(space, q0, qd0), Plant(free, q0, qd0)
    stopped.step(np.zeros(6))
    ahead.step(np.zeros(6))
    assert ahead.q[0] > 3.05 and ahead.qd[0] > 0.0  # it did cross the limit in this step
    q_at = ahead.q.copy()
    q_at[0] = 3.05
    b = lagrange.inertia(space.dh, space.body_list, q_at)
    column = np.linalg.solve(b, np.eye(6)[0])
    expected = ahead.qd - column * ahead.qd[0] / column[0]
    np.testing.assert_array_equal(stopped.q, q_at)
    assert stopped.qd[0] == 0.0
    np.testing.assert_allclose(stopped.qd, expected, rtol=0.0, atol=1e-12)
    assert stopped.stops.tolist() == [1, 0, 0, 0, 0, 0]
    # kinetic energy lost: 1/2 qd_1^2 / (B^-1)_11, none gained by the free joints' share
    lost = space.kinetic_energy(ahead.q, ahead.qd) - space.kinetic_energy(stopped.q, stopped.qd)
    assert lost == pytest.approx(0.5 * ahead.qd[0] ** 2 / column[0], rel=1e-9)


def test_energy_never_increases_at_a_stop():
    # A lone arm, no torque, no friction, thrown about from rest positions with fast joints:
    # every joint meets its stops many times. Between stops K + U is conserved to RK4's error;
    # a step in which a stop acts may only lose energy (to that same error).
    robot = Robot.default()
    plant = Plant(robot, np.zeros(6), np.array([2.0, 5.0, -4.0, 5.0, -6.0, 8.0]))
    free, stopped = [], []
    joints = set()
    for _ in range(3000):
        before = _energy(robot, plant)
        plant.step(np.zeros(6))
        change = _energy(robot, plant) - before
        (stopped if plant.stops.any() else free).append(change)
        joints |= set(np.flatnonzero(plant.stops))
        assert np.all(np.abs(plant.q) <= 3.05)
    free, stopped = np.array(free), np.array(stopped)
    assert joints == {0, 2, 3, 4, 5} and len(free) > 500 and len(stopped) > 200
    integrator = np.abs(free).max()
    assert integrator < 1e-9
    assert stopped.max() <= integrator
    assert -stopped.sum() > 10.0  # J, of the throw's 26 J of kinetic energy


def test_a_torque_into_a_stop_holds_the_joint_there_at_rest():
    robot = Robot.default()
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 3.0])
    plant = Plant(robot, q0)
    command = robot.gravity(q0)
    command[5] = 1000.0  # the limit, into the upper stop of the light wrist
    for k in range(50):
        plant.step(command)
    assert plant.q[5] == 3.05 and plant.qd[5] == 0.0 and plant.stops[5] == 1


def test_initial_positions_beyond_a_stop_are_refused():
    with pytest.raises(ValueError, match=r"initial_positions\[2\] \(joint3\): expected a "
                                         r"position within its limits \[-3.05, 3.05\] rad"):
        Plant(Robot.default(), [0.0, 0.0, 3.1, 0.0, 0.0, 0.0])


def test_the_default_robot_clips_an_absurd_command_at_its_limits(robot):
    plant = Plant(robot, np.zeros(6))
    command = np.array([1e300, -1e300, 999.0, -1000.0, 1000.5, 0.0])
    assert plant.saturates(command)
    np.testing.assert_array_equal(plant.applied_torque(command),
                                  [1000.0, -1000.0, 999.0, -1000.0, 1000.0, 0.0])
    assert not plant.saturates(np.full(6, 942.5))  # the most the paper's step asks: unclipped


def test_a_held_limit_torque_stops_the_arm_at_each_refused_step_until_the_wrist_rests_at_its_stop(
        robot):
    # 1e300 N m held on the wrist, clipped at 1000 N m: B_66 ~ 0.1 kg m^2, ~1e4 rad/s^2, past
    # the 30 rad/s bound in a few periods. The step that would pass it is refused and the arm
    # stopped where it is; the next period steps from rest, so the wrist works its way to its
    # upper stop, where the torque holds it.
    plant = Plant(robot, np.zeros(6))
    policy = SteppingPolicy(plant, on_divergence="freeze")
    held = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1e300])
    said = []
    for k in range(1000):
        q = plant.q.copy()
        out = policy.step(held)
        said += [text for _, text in out.events]
        if out.frozen:
            assert out.divergence is not None and out.tau.tolist() == [0.0] * 6
            np.testing.assert_array_equal(plant.q, q)
            assert plant.qd.tolist() == [0.0] * 6
        else:
            assert out.saturated and out.tau[5] == 1000.0  # the command, clipped
        assert np.all(np.abs(plant.qd) <= 30.0) and np.all(np.abs(plant.q) <= 3.05)
        if k == 3:  # 10, 20, 29.97 rad/s, then 39.97: refused
            assert policy.frozen == 1 and policy.divergence.joint == "joint6"
    assert 20 < policy.frozen < 200
    refusals = [x for x in said if "on_divergence = freeze" in x]
    assert len(refusals) == 1 and "joint6 velocity" in refusals[0], said  # 1 s: said once
    assert sum("joint6 hit its upper end stop at 3.05 rad" in x for x in said) == 1, said
    for _ in range(100):
        assert not policy.step(held).frozen and plant.q[5] == 3.05 and plant.qd[5] == 0.0


def test_on_divergence_exit_ends_the_run_at_the_refused_step(robot):
    plant = Plant(robot, np.zeros(6))
    policy = SteppingPolicy(plant, on_divergence="exit")
    outcomes = [policy.step(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1000.0])) for _ in range(4)]
    last = next(o for o in outcomes if o.divergence is not None)
    assert not last.frozen and last.tau[5] == 1000.0 and policy.frozen == 0
    assert "on_divergence = exit" in last.events[0][1]


def test_without_effort_limits_a_torque_that_overflows_the_state_is_refused():
    # effort: null on every joint: 1e300 N m is integrated to a non-finite state (the
    # Coriolis terms of the first RK4 stage overflow); the step is refused, the state kept
    robot = _robot(effort=None)
    q0 = np.array([0.1, -0.4, 0.8, 0.0, 0.5, 0.0])
    plant = Plant(robot, q0)
    policy = SteppingPolicy(plant)
    out = policy.step(np.array([1e300, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert out.frozen and not out.saturated and "state is not finite" in str(out.divergence)
    assert "joint" in out.events[0][1] and out.events[0][0] == "error"
    np.testing.assert_array_equal(plant.q, q0)
    np.testing.assert_array_equal(plant.qd, np.zeros(6))
    with pytest.raises(PlantDivergence):  # the plant alone raises and keeps its state
        Plant(robot, q0).step(np.array([1e300, 0.0, 0.0, 0.0, 0.0, 0.0]))
    sane = robot.gravity(q0)
    assert not policy.step(sane).frozen
    np.testing.assert_allclose(plant.q, q0, atol=1e-12)  # held against gravity: stays put
