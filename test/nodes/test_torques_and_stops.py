"""Issue 18, items 2 and 3, over real DDS where the user met them: a simulator without a
controller, sent torques as ``ros2 topic pub`` sends them (an rclpy publisher with the QoS the
CLI offers by default: reliable, volatile, depth 1), or nothing at all. Each test fails on the
code before the fix: the simulator exited 1 (``joint1 state is not finite``, a joint beyond
the divergence bound), or let the arm fall through its joint limits (joint3 at 49.8 rad)."""
import signal

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nodeprobe import (START_TIMEOUT, Float64MultiArray, JointState, assert_clean_exit,
                       effort_limited_description, log_text, stamp_ns)

from arm_ros import contract

# what `ros2 topic pub` offers by default
CLI = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
BOUND = 30.0   # rad/s: 10 x the default robot's 3 rad/s velocity limit
LIMIT = 3.05   # rad: every joint's end stops


def _cli_publisher(probe):
    return probe.publisher(contract.COMMANDS.name, Float64MultiArray, CLI)


def _states(store):
    """(t ns, q, qd, effort) arrays of the recorded states, in time order, each stamp once."""
    by_stamp = {stamp_ns(m): m for m in store}
    stamps = sorted(by_stamp)
    pick = (lambda field: np.array([getattr(by_stamp[t], field) for t in stamps]))
    return np.array(stamps), pick("position"), pick("velocity"), pick("effort")


def _within_bounds(q, qd, effort):
    assert np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(effort).all()
    assert np.abs(qd).max() <= BOUND
    assert np.abs(q).max() <= LIMIT


def _send_until_said(probe, simulator, publisher, command, text, timeout=START_TIMEOUT):
    """Publish ``command`` as `ros2 topic pub --once -w 1` does (once a subscriber is
    matched), again every 0.2 s until the simulator's log says ``text``."""
    assert probe.spin_until(lambda: publisher.get_subscription_count() > 0, START_TIMEOUT)
    deadline = probe.node.get_clock().now().nanoseconds + int(timeout * 1e9)
    while text not in log_text(simulator):
        assert simulator.poll() is None, simulator.log_tail(30)
        assert probe.node.get_clock().now().nanoseconds < deadline, simulator.log_tail(30)
        publisher.publish(probe.command(command))
        probe.spin_for(0.2)


@pytest.mark.timeout(120)
def test_an_absurd_torque_is_clipped_and_said_and_the_simulator_lives(launch, probe):
    # The command three times, with a `ros2 topic echo /joint_states` (the probe)
    # running: lockstep waits for each state's answer (command_timeout, here 20 ms) and holds
    # the last command. Clipped at 1000 N m and held, it spins joint1 to the divergence bound;
    # each step that would pass it is refused and the arm stopped where it is, until joint1
    # rests at its end stop.
    states = probe.record(contract.JOINT_STATES.name, JointState)
    simulator = launch("simulator", parameters={"rate_hz": 200.0, "command_timeout": 0.02})
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    publisher = _cli_publisher(probe)
    absurd = [1.0e300, 0.0, 0.0, 0.0, 0.0, 0.0]
    _send_until_said(probe, simulator, publisher, absurd, "on_divergence = freeze")
    for _ in range(2):  # the second and third sends
        publisher.publish(probe.command(absurd))
        probe.spin_for(0.2)
    assert probe.spin_until(lambda: "joint1 hit its upper end stop at 3.05 rad" in
                            log_text(simulator), 20.0), simulator.log_tail(30)
    probe.spin_for(0.3)
    assert simulator.poll() is None, simulator.log_tail(30)
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator)
    log = log_text(simulator)
    assert "command saturated: joint1 at its effort limit 1000 N m (commanded 1e+300 N m)" in log
    assert "joint1 velocity" in log and "exceeds the divergence bound 30 rad/s" in log, log
    assert log.count("joint1 hit its upper end stop") == 1
    t, q, qd, effort = _states(states)
    _within_bounds(q, qd, effort)
    assert q[:, 0].max() == LIMIT
    # applied: the limit, or nothing over a refused period; never the command
    assert set(np.unique(effort[:, 0])) <= {0.0, 1000.0} and effort[:, 0].max() == 1000.0
    frozen = np.flatnonzero((effort == 0.0).all(axis=1) & (qd == 0.0).all(axis=1))
    frozen = frozen[frozen > 0]
    frozen = frozen[t[frozen] - t[frozen - 1] == 5_000_000]  # the period before it recorded
    assert len(frozen) >= 1
    np.testing.assert_array_equal(q[frozen], q[frozen - 1])  # stopped where it was


@pytest.mark.timeout(120)
def test_a_limit_torque_held_on_a_lone_simulator_brings_the_wrist_to_its_stop(launch, probe):
    # `ros2 topic pub -r 10` of the wrist's limit torque to a realtime simulator: ~1e4 rad/s^2
    # on the light wrist, which passed the 30 rad/s bound in 3 ms and ended the simulator
    states = probe.record(contract.JOINT_STATES.name, JointState)
    simulator = launch("simulator", parameters={"mode": "realtime"})
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    publisher = _cli_publisher(probe)
    held = [0.0, 0.0, 0.0, 0.0, 0.0, 1000.0]
    assert probe.spin_until(lambda: publisher.get_subscription_count() > 0, START_TIMEOUT)
    for _ in range(20):  # 2 s at 10 Hz
        publisher.publish(probe.command(held))
        probe.spin_for(0.1)
        assert simulator.poll() is None, simulator.log_tail(30)
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator)
    log = log_text(simulator)
    assert "joint6 velocity" in log and "on_divergence = freeze" in log, log
    assert log.count("the arm stopped where it is") <= 3  # said at most once a second
    assert log.count("joint6 hit its upper end stop at 3.05 rad") == 1, log
    t, q, qd, effort = _states(states)
    _within_bounds(q, qd, effort)
    pressed = q[:, 5] == LIMIT
    assert pressed[-100:].all() and (qd[-100:, 5] == 0.0).all()  # it rests there


@pytest.mark.timeout(120)
def test_without_effort_limits_a_torque_that_overflows_the_state_is_refused(launch, probe,
                                                                              tmp_path):
    # effort: null on every joint: 1e300 N m would make the state non-finite (it did, and the
    # simulator exited 1). Refused and said, the arm stays where it was, at rest, as long as
    # that command is held; a sane one moves it again.
    path = effort_limited_description(tmp_path, [None] * 6)
    states = probe.record(contract.JOINT_STATES.name, JointState)
    simulator = launch("simulator", parameters={"mode": "realtime",
                                                "robot_description_file": str(path)})
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    publisher = _cli_publisher(probe)
    _send_until_said(probe, simulator, publisher, [1.0e300, 0.0, 0.0, 0.0, 0.0, 0.0],
                     "state is not finite")
    probe.spin_for(0.5)
    assert simulator.poll() is None, simulator.log_tail(30)  # it lives, the arm at rest
    _send_until_said(probe, simulator, publisher, [0.0] * 6, "plant moves again at t = ")
    probe.spin_for(0.3)
    assert simulator.poll() is None, simulator.log_tail(30)
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator)
    log = log_text(simulator)
    assert "joint1 state is not finite" in log and "on_divergence = freeze" in log, log
    assert "command saturated" not in log
    t, q, qd, effort = _states(states)
    _within_bounds(q, qd, effort)
    # the longest run of states at rest in one place: the refused periods, 0.5 s and more
    still = (np.diff(q, axis=0) == 0.0).all(axis=1) & (qd[1:] == 0.0).all(axis=1)
    longest = max(len(run) for run in np.split(still, np.flatnonzero(~still)) if len(run))
    assert longest > 400, longest
    assert (qd[-50:] != 0.0).any()  # and it moves again


@pytest.mark.timeout(120)
def test_a_lone_simulator_stops_each_joint_at_its_limits(launch, probe):
    # No controller, no command: the arm falls from the pick-and-place start under gravity,
    # deterministically (every period steps with zero torque). joint3 swings into its upper
    # end stop at t = 1.585 s and is stopped there; the states equal the in-process plant's.
    from arm_model import Robot
    from arm_planner.scenario import start_positions
    from arm_sim.loop import SteppingPolicy
    from arm_sim.plant import Plant
    states = probe.record(contract.JOINT_STATES.name, JointState)
    simulator = launch("simulator", parameters={"mode": "realtime", "rate_hz": 200.0,
                                                "duration": 2.0})
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 20.0)
    assert_clean_exit(simulator)
    assert probe.wait_for_stamp(states, 2_000_000_000)
    log = log_text(simulator)
    assert log.count("joint3 hit its upper end stop at 3.05 rad at t = 1.585000 s") == 1, log
    t, q, qd, effort = _states(states)
    _within_bounds(q, qd, effort)
    assert q[:, 2].max() == LIMIT and (effort == 0.0).all()
    robot = Robot.default()
    plant = Plant(robot, start_positions("scenarios/pick_place.yaml", robot), rate_hz=200.0)
    policy = SteppingPolicy(plant)
    expected = {0: plant.q.copy()}
    for k in range(1, 401):
        policy.step(None)
        expected[k * 5_000_000] = plant.q.copy()
    seen = [k for k in range(len(t)) if t[k] in expected]
    assert len(seen) > 300
    np.testing.assert_allclose(q[seen], [expected[t[k]] for k in seen], rtol=0.0, atol=1e-12)
