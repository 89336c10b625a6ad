"""Node crashes and restarts over DDS: a killed controller, planner or simulator, each with the
outcome the other nodes must show (policy applied and logged once, takeover without a hidden
torque spike, the trajectory kept, commands stopped and resumed)."""
import re
import signal

import numpy as np
import pytest

from nodeprobe import (LATCHED, NAMES, START_TIMEOUT, Float64MultiArray, JointState,
                       JointTrajectory, assert_clean_exit, log_text, stamp_ns)

from arm_control.reference import JointTrajectory as Reference
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_ros import contract

Q0 = np.array([0.1, -0.2, 0.3, 0.0, 0.4, -0.1])
TARGET = np.deg2rad([30.0, -20.0, 40.0, 10.0, -30.0, 20.0])
KP, KV = 900.0, 60.0   # the controller's default gains (config/gains.yaml)
MS = 1_000_000


def _finite(states):
    return all(np.isfinite(m.position).all() and np.isfinite(m.velocity).all()
               and np.isfinite(m.effort).all() for m in states)


def _steps(messages):
    """{step k (1 kHz): message}, the last one received per stamp."""
    return {stamp_ns(m) // MS: m for m in messages}


@pytest.mark.timeout(90)
@pytest.mark.parametrize("policy", ["hold", "zero"])
def test_killed_controller_policy_then_restart_takes_over_without_spike(launch, probe, robot,
                                                                         policy):
    duration = 2.0
    times, positions, velocities = [0.0, 2.0], [Q0, TARGET], [np.zeros(6), np.zeros(6)]
    reference = Reference(NAMES, times, positions, velocities)
    states = probe.record(contract.JOINT_STATES.name, JointState)
    outputs = probe.record(contract.OUTPUT.name, JointState)
    # an absolute time zero (1 ms) that the restarted controller follows on; stamped 0
    # ("now", as JTC) the trajectory would start again from the restart
    start_ms = 1
    probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED).publish(
        probe.trajectory(times, positions, velocities=velocities, stamp_ns=start_ms * MS))
    simulator = launch("simulator", parameters={
        "duration": duration, "initial_positions": Q0.tolist(), "command_timeout": 0.05,
        "on_command_timeout": policy, "wait_for_readers": ["probe"]})  # the controller and the probe
    assert probe.spin_until(lambda: probe.node.count_publishers(contract.JOINT_STATES.name) > 0,
                            START_TIMEOUT), simulator.log_tail()
    first = launch("controller", name="controller_first", parameters={"wait_for_trajectory": True})
    assert probe.spin_until(lambda: any(stamp_ns(m) >= 400 * MS for m in states),
                            START_TIMEOUT), first.log_tail()
    first.signal(signal.SIGKILL)
    assert first.wait(5.0) == -signal.SIGKILL
    assert simulator.wait_for_log("no command within", 10.0), simulator.log_tail()
    # let the outage last 15 steps: each step now waits command_timeout = 50 ms of wall time
    assert probe.spin_until(lambda: max(stamp_ns(m) for m in states)
                            >= max(stamp_ns(m) for m in outputs) + 15 * MS, 20.0)
    restart_index = len(outputs)
    second = launch("controller", name="controller_second",
                    parameters={"wait_for_trajectory": True})
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 30.0)
    assert_clean_exit(simulator)
    assert probe.spin_until(lambda: any(stamp_ns(m) == int(duration * 1e9) for m in states), 10.0)
    probe.spin_for(0.2)

    assert _finite(states)
    by_step = _steps(states)
    last_first = max(stamp_ns(m) for m in outputs[:restart_index]) // MS
    second_outputs = _steps(outputs[restart_index:])
    takeover = min(second_outputs)
    assert takeover > last_first + 8
    # the outage is noticed and logged once, with the policy, and its end is logged
    log = log_text(simulator)
    noticed = [float(t) for t in re.findall(r"no command within [\d.]+ s at t = ([\d.]+) s", log)]
    during = [t for t in noticed if last_first / 1000 < t <= takeover / 1000]
    assert len(during) == 1, log
    assert f"on_command_timeout = {policy}" in log and "commands resumed at" in log
    # the policy over the outage: states k + 1 carry the torque applied over step k
    # (step last_first + 1 may still have been answered by the dying controller)
    outage = [by_step[k] for k in range(last_first + 3, takeover + 1) if k in by_step]
    assert len(outage) >= 5
    held = np.array(by_step[last_first + 2].effort)
    for msg in outage:
        expected = held if policy == "hold" else np.zeros(6)
        np.testing.assert_array_equal(msg.effort, expected)
    if policy == "hold":
        assert np.abs(held).max() > 1.0  # a real torque (gravity at least) was held

    # takeover: every torque of the restarted controller is the law's on the state it
    # answered, reference from the trajectory (not a stale hold), so no hidden spike; the
    # part beyond feed-forward B qdd_d + N is bounded by the gains acting on the error the
    # outage left: |B (Kv de + Kp e)| <= ||B||_2 (Kv |de| + Kp |e|)
    spikes = []
    for k, out in sorted(second_outputs.items())[:200]:
        state = by_step[k]
        q, qd = np.array(state.position), np.array(state.velocity)
        q_d, qd_d, qdd_d = reference.sample((k - start_ms) / 1000.0)
        law = robot.inverse_dynamics(q, qd, qdd_d + KV * (qd_d - qd) + KP * (q_d - q))
        np.testing.assert_allclose(out.effort, law, rtol=1e-9, atol=1e-9, err_msg=f"step {k}")
        feedforward = robot.inverse_dynamics(q, qd, qdd_d)
        bound = np.linalg.norm(robot.inertia(q), 2) * (
            KV * np.linalg.norm(qd_d - qd) + KP * np.linalg.norm(q_d - q))
        spikes.append((np.linalg.norm(np.array(out.effort) - feedforward), bound))
    print(f"takeover at step {takeover} ({policy}): |tau - feed-forward| = {spikes[0][0]:.4g} "
          f"N m, gain bound {spikes[0][1]:.4g} N m; largest over 200 steps "
          f"{max(s for s, _ in spikes):.4g} N m")
    for measured, bound in spikes:
        assert measured <= bound * (1 + 1e-9) + 1e-9
    # the bound is a real constraint: at takeover the error is not zero
    assert spikes[0][1] > 1e-3
    # and the restarted controller brings the arm back onto the trajectory
    final = by_step[int(duration * 1000)]
    np.testing.assert_allclose(final.position, reference.sample(duration - start_ms / 1000)[0],
                               atol=1e-6)
    second.signal(signal.SIGINT)
    assert_clean_exit(second)


@pytest.mark.timeout(90)
def test_killed_simulator_stops_commands_and_a_restarted_one_is_picked_up(launch, probe):
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.record(contract.COMMANDS.name, Float64MultiArray)
    controller = launch("controller", parameters={"state_timeout": 0.3})
    assert probe.spin_until(lambda: probe.node.count_publishers(contract.COMMANDS.name) > 0,
                            START_TIMEOUT), controller.log_tail()
    first = launch("simulator", name="simulator_first",
                   parameters={"initial_positions": Q0.tolist(), "duration": 0.0,
                               "wait_for_readers": ["probe"]})
    assert probe.spin_until(lambda: any(stamp_ns(m) >= 200 * MS for m in states),
                            START_TIMEOUT), first.log_tail()
    first.signal(signal.SIGKILL)
    assert first.wait(5.0) == -signal.SIGKILL
    assert controller.wait_for_log("no valid /joint_states for state_timeout = 0.3 s", 10.0), \
        controller.log_tail()
    probe.spin_for(0.3)  # take what was published before the log line (0.3 s after the kill)
    silent_from = len(commands)
    probe.spin_for(0.5)
    assert len(commands) == silent_from, "commands published with no simulator"
    log = log_text(controller)
    assert log.count("no valid /joint_states") == 1
    assert controller.poll() is None

    q1 = np.array([-0.2, 0.3, -0.1, 0.2, -0.5, 0.3])
    states.clear()
    second = launch("simulator", name="simulator_second",
                    parameters={"initial_positions": q1.tolist(), "duration": 0.5,
                                "command_timeout": 2.0, "wait_for_readers": ["probe"]})
    probe.spin_until(lambda: second.poll() is not None, START_TIMEOUT + 10.0)
    assert_clean_exit(second)
    assert "no command within" not in log_text(second)   # every state answered
    log = log_text(controller)
    assert "/joint_states again at sim time" in log and "the simulator restarted" in log
    assert probe.spin_until(lambda: any(stamp_ns(m) == 500 * MS for m in states), 10.0)
    final = next(m for m in states if stamp_ns(m) == 500 * MS)
    # the controller holds the new simulator's first position, not the old one's
    np.testing.assert_allclose(final.position, q1, atol=1e-9)
    controller.signal(signal.SIGTERM)
    assert_clean_exit(controller)


@pytest.mark.timeout(90)
def test_controller_keeps_following_after_the_planner_dies(launch, probe, robot):
    trajectories = probe.record(contract.TRAJECTORY.name, JointTrajectory, LATCHED)
    states = probe.record(contract.JOINT_STATES.name, JointState)
    planner = launch("planner", parameters={"scenario_file": "pick_place"})
    controller = launch("controller", parameters={"wait_for_trajectory": True})
    assert controller.wait_for_log("trajectory accepted", START_TIMEOUT), controller.log_tail()
    assert probe.spin_until(lambda: trajectories, 10.0)
    planner.signal(signal.SIGKILL)
    assert planner.wait(5.0) == -signal.SIGKILL
    from arm_control.node import trajectory_from_msg
    reference, start = trajectory_from_msg(trajectories[-1])
    duration = 1.5   # the approach and descent: the arm moves all along
    q0 = reference.positions[0]
    simulator = launch("simulator", parameters={"initial_positions": q0.tolist(),
                                                "duration": duration,
                                                "wait_for_readers": ["probe"]})  # + the probe
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 20.0)
    assert_clean_exit(simulator)
    assert "no command within" not in log_text(simulator)
    assert probe.spin_until(lambda: any(stamp_ns(m) == int(duration * 1e9) for m in states), 10.0)
    final = next(m for m in states if stamp_ns(m) == int(duration * 1e9))
    truth = run_closed_loop(LoopSettings(PlantSettings(robot, duration=duration,
                                                       initial_positions=q0),
                                         ControllerSettings(robot)), reference,
                            trajectory_start=start)
    assert np.abs(truth.q[-1] - q0).max() > 0.1   # the arm really moved
    np.testing.assert_allclose(final.position, truth.q[-1], atol=1e-12)
    assert controller.poll() is None
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)
