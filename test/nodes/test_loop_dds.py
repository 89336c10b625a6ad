"""The closed loop over DDS: simulator and controller as real processes, in lockstep and realtime.

The lockstep run must reproduce the same cores wired in one process (arm_loop)
to 1e-12, state by state, and the CTC step must settle below 1e-10 deg as in process.
"""
import json
import signal

import numpy as np

from nodeprobe import (LATCHED, NAMES, START_TIMEOUT, JointState, JointTrajectory,
                       assert_clean_exit, log_text, stamp_ns)

from arm_control.reference import JointTrajectory as Reference
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_ros import contract

TARGET = np.deg2rad([30.0, -20.0, 40.0, 10.0, -30.0, 20.0])
Q0 = [0.1, -0.2, 0.3, 0.0, 0.2, -0.1]


def _inproc(robot, times, positions, duration, velocities=None, start=0.0):
    reference = Reference(NAMES, times, positions, velocities)
    return run_closed_loop(LoopSettings(PlantSettings(robot, duration=duration,
                                                      initial_positions=Q0),
                                        ControllerSettings(robot)), reference,
                           trajectory_start=start)


def _final(probe, states, duration):
    """The state at t = duration (the simulator's last message), waiting for its delivery."""
    final_ns = int(round(duration * 1e9))
    assert probe.spin_until(lambda: any(stamp_ns(m) == final_ns for m in states), 10.0)
    return next(m for m in states if stamp_ns(m) == final_ns)


def _start_loop(launch, probe, sim_parameters, ctl_parameters, params_file=None):
    """Simulator first; the controller once the probe sees the simulator, so the probe is
    matched before the first state (lockstep starts when a controller is matched)."""
    simulator = launch("simulator", parameters=sim_parameters, params_file=params_file)
    assert probe.spin_until(lambda: probe.node.count_publishers(contract.JOINT_STATES.name) > 0,
                            START_TIMEOUT), simulator.log_tail()
    probe.spin_for(0.3)  # discovery is two-way: let the simulator see the probe too
    controller = launch("controller", parameters=ctl_parameters, params_file=params_file)
    return simulator, controller


def _by_step(messages, rate_hz=1000.0):
    return {int(round(stamp_ns(m) * rate_hz / 1e9)): m for m in messages}


def test_lockstep_over_dds_equals_the_inprocess_loop(launch, probe, robot, tmp_path):
    duration = 2.5
    times, positions = [0.0], [TARGET]
    states = probe.record(contract.JOINT_STATES.name, JointState)
    outputs = probe.record(contract.OUTPUT.name, JointState)
    references = probe.record(contract.REFERENCE.name, JointState)
    errors = probe.record(contract.ERROR.name, JointState)
    probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED).publish(
        probe.trajectory(times, positions))
    stats = tmp_path / "stats.json"
    simulator, controller = _start_loop(
        launch, probe, {"duration": duration, "initial_positions": Q0, "stats_file": str(stats)},
        {"wait_for_trajectory": True})
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 30.0)
    assert_clean_exit(simulator)
    assert "duration reached" in log_text(simulator)
    _final(probe, states, duration)
    probe.spin_for(0.2)  # the controller's last state messages

    truth = _inproc(robot, times, positions, duration)
    received = _by_step(states)
    steps = int(duration * 1000)
    assert steps in received, "the final state (t = duration) was not received"
    assert len(received) > 0.9 * steps, f"only {len(received)} of {steps + 1} states received"
    for k, msg in received.items():
        np.testing.assert_allclose(msg.position, truth.q[k], rtol=0, atol=1e-12,
                                   err_msg=f"step {k}")
        np.testing.assert_allclose(msg.velocity, truth.qd[k], rtol=0, atol=1e-12,
                                   err_msg=f"step {k}")
        effort = np.zeros(6) if k == 0 else truth.tau_applied[k - 1]
        np.testing.assert_allclose(msg.effort, effort, rtol=0, atol=1e-12, err_msg=f"step {k}")
        assert list(msg.name) == NAMES
    # the CTC step over DDS: every joint within 1e-10 deg after 2 s
    settled = [np.abs(np.rad2deg(TARGET - np.array(m.position))).max()
               for k, m in received.items() if k >= 2000]
    assert settled and max(settled) < 1e-10

    # controller state: stamped with the state's time, the documented fields
    for store, check in ((outputs, lambda m, k: (m.effort, truth.tau_command[k])),
                         (references, lambda m, k: (m.position, truth.q_d[k])),
                         (errors, lambda m, k: (m.position, truth.e[k]))):
        by_step = {k: m for k, m in _by_step(store).items() if k < steps}
        assert len(by_step) > 0.5 * steps
        for k, msg in list(by_step.items())[::50]:
            got, expected = check(msg, k)
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    reference = _by_step(references)[100]
    np.testing.assert_allclose(reference.velocity, truth.qd_d[100], atol=0)
    np.testing.assert_allclose(reference.effort, truth.qdd_d[100], atol=0)  # qdd_d, rad/s^2

    report = json.loads(stats.read_text())
    assert report["steps"] == steps and report["timeouts"] == 0 and report["rejected"] == 0
    controller.signal(signal.SIGTERM)
    assert_clean_exit(controller)


def test_nodes_start_in_any_order_and_the_controller_restarts(launch, probe, robot):
    # simulator first; controller later, killed by SIGINT mid-run and started again: the
    # lockstep run still equals the in-process loop (no step lost, none answered twice).
    # The trajectory has an absolute time zero (1 ms): stamped 0 ("now", as JTC) it would
    # start again from the restarted controller's now.
    duration = 3.0
    times, positions = [0.0, 3.0], [Q0, TARGET]
    velocities = [np.zeros(6), np.zeros(6)]
    states = probe.record(contract.JOINT_STATES.name, JointState)
    probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED).publish(
        probe.trajectory(times, positions, velocities=velocities, stamp_ns=1_000_000))
    simulator = launch("simulator", parameters={"duration": duration, "initial_positions": Q0,
                                                "command_timeout": 20.0})
    probe.spin_for(1.0)
    # wait_for_trajectory: answers follow the trajectory from the first one, however late
    # the latched trajectory is discovered
    first = launch("controller", name="controller_first", parameters={"wait_for_trajectory": True})
    assert probe.spin_until(lambda: any(stamp_ns(m) >= 500_000_000 for m in states),
                            START_TIMEOUT)
    first.signal(signal.SIGINT)
    assert_clean_exit(first)
    probe.spin_for(0.5)
    # the simulator waits while no controller answers
    assert simulator.poll() is None
    assert max(stamp_ns(m) for m in states) < duration * 1e9
    second = launch("controller", name="controller_second",
                    parameters={"wait_for_trajectory": True})
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 30.0)
    assert_clean_exit(simulator)
    truth = _inproc(robot, times, positions, duration, velocities, start=0.001)
    final = _final(probe, states, duration)
    np.testing.assert_allclose(final.position, truth.q[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(final.velocity, truth.qd[-1], rtol=0, atol=1e-12)
    assert "no command within" not in log_text(simulator)
    second.signal(signal.SIGINT)
    assert_clean_exit(second)


def test_realtime_loop_holds_the_arm_and_reports_latency(launch, probe, tmp_path):
    states = probe.record(contract.JOINT_STATES.name, JointState)
    stats = tmp_path / "stats.json"
    simulator, controller = _start_loop(
        launch, probe, {"mode": "realtime", "duration": 2.0, "initial_positions": Q0,
                        "stats_file": str(stats)}, {"loop_mode": "realtime"})
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 30.0)
    assert_clean_exit(simulator)
    report = json.loads(stats.read_text())
    assert report["mode"] == "realtime" and report["steps"] == 2000
    # most states are answered within the period even on a loaded machine
    assert report["answers"] > 1000 and report["latency_p50_us"] < 1000.0
    assert report["late"] + report["answers"] >= 1999  # state 0 is answered before the clock
    # CTC holds the first measured position: a one-period delay costs a little accuracy only
    final = _final(probe, states, 2.0)
    np.testing.assert_allclose(final.position, Q0, atol=1e-3)
    assert np.isfinite(final.effort).all()
    controller.signal(signal.SIGTERM)
    assert_clean_exit(controller)


def test_gains_file_disturbance_and_wrench_over_dds_equal_inprocess(launch, probe, robot):
    # the shipped parameter file, with a seeded noise disturbance and a payload wrench the
    # controller is told of: node plumbing and YAML types, checked against the cores
    from arm_model import config_file
    duration = 1.0
    magnitude = [0.5, 0.5, 0.3, 0.05, 0.05, 0.02]
    wrench = [0.0, 0.0, 15.0, 0.2, 0.0, 0.0]
    states = probe.record(contract.JOINT_STATES.name, JointState)
    probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED).publish(
        probe.trajectory([0.0], [TARGET]))
    gains = config_file("gains.yaml")
    simulator, controller = _start_loop(
        launch, probe, {"duration": duration, "initial_positions": Q0,
                        "disturbance_type": "noise", "disturbance_seed": 42,
                        "disturbance_magnitude": magnitude, "wrench": wrench,
                        "wrench_start": 0.2, "wrench_stop": 0.7},
        {"wait_for_trajectory": True, "wrench": wrench, "wrench_start": 0.2,
         "wrench_stop": 0.7}, params_file=gains)
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 30.0)
    assert_clean_exit(simulator)
    plant = PlantSettings(robot, duration=duration, initial_positions=Q0,
                          disturbance_type="noise", disturbance_magnitude=magnitude,
                          disturbance_seed=42, wrench=wrench, wrench_start=0.2, wrench_stop=0.7)
    told = ControllerSettings(robot, wrench=wrench, wrench_start=0.2, wrench_stop=0.7)
    truth = run_closed_loop(LoopSettings(plant, told), Reference(NAMES, [0.0], [TARGET]))
    final = _final(probe, states, duration)
    np.testing.assert_allclose(final.position, truth.q[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(final.velocity, truth.qd[-1], rtol=0, atol=1e-12)
    # the noise really acted: the applied torque differs from the command by it
    assert np.abs(truth.tau_applied - truth.tau_command).max() > 0.1
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)
