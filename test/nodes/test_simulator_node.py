"""The simulator node: bad commands rejected with a named reason, only finite states published,
lockstep timeout policy, divergence, duration, clean exit on signals."""
import json
import signal

import numpy as np

from nodeprobe import (START_TIMEOUT, Float64MultiArray, JointState, assert_clean_exit,
                       log_text, stamp_ns)
from rosgraph_msgs.msg import Clock
from rclpy.qos import QoSProfile, ReliabilityPolicy
from arm_ros import contract

COMMANDS = contract.COMMANDS.name


def test_bad_commands_are_rejected_and_states_stay_finite(launch, probe, tmp_path, robot):
    # realtime at 200 Hz with the probe as a (bad, then good) controller
    states = probe.record(contract.JOINT_STATES.name, JointState)
    clocks = probe.record(contract.CLOCK_TOPIC.name, Clock, QoSProfile(depth=1000,
                                                      reliability=ReliabilityPolicy.BEST_EFFORT))
    commands = probe.publisher(COMMANDS, Float64MultiArray)
    stats = tmp_path / "stats.json"
    q0 = [0.0, 0.3, -0.2, 0.0, 0.4, 0.0]
    simulator = launch("simulator", parameters={"mode": "realtime", "rate_hz": 200.0,
                                                "duration": 1.5, "initial_positions": q0,
                                                "on_command_timeout": "hold",
                                                "command_timeout": 5.0,
                                                "stats_file": str(stats)})
    assert probe.spin_until(lambda: len(states) > 5, START_TIMEOUT), simulator.log_tail()
    hold = robot.gravity(np.array(q0))
    commands.publish(probe.command(hold))          # G(q0), held from now on
    bad = [([1.0] * 5, "data: expected 6 torques (N m) in the order ['joint1'"),
           ([0.0, 0.0, float("nan"), 0.0, 0.0, 0.0], "data[2] (joint3): expected a finite torque, "
                                                     "got nan"),
           ([float("inf")] + [0.0] * 5, "data[0] (joint1): expected a finite torque, got inf")]
    for values, reason in bad:
        probe.spin_for(0.1)
        commands.publish(probe.command(values))
        assert probe.spin_until(lambda: reason in log_text(simulator), 5.0), simulator.log_tail()
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT)
    assert_clean_exit(simulator)
    assert "duration reached" in log_text(simulator)
    assert probe.wait_for_stamp(states, 1_500_000_000)
    assert all(np.isfinite(m.position).all() and np.isfinite(m.velocity).all()
               and np.isfinite(m.effort).all() for m in states)
    # the bad commands changed nothing: the last good torque is still applied
    final = max(states, key=stamp_ns)
    assert stamp_ns(final) == 1_500_000_000
    np.testing.assert_allclose(final.effort, hold, atol=1e-12)
    report = json.loads(stats.read_text())
    assert report["rejected"] == 3 and report["steps"] == 300
    # the probe acknowledged every state before the simulator let its writer go: within the
    # 1 s wait only because config/fastdds.xml shortens the writer's heartbeat (default 3 s)
    assert report["drained"] is True, report
    # /clock carries the sim time of the states: the 5 ms grid from 0 to the duration
    clock_ns = sorted(c.clock.sec * 10 ** 9 + c.clock.nanosec for c in clocks)
    assert len(clock_ns) > 100 and clock_ns[-1] <= 1_500_000_000
    assert all(t % 5_000_000 == 0 for t in clock_ns)
    assert set(clock_ns) & {stamp_ns(m) for m in states}


def test_lockstep_timeout_policy(launch, probe):
    # nobody answers: the simulator logs once and applies the policy, or stops if told to
    probe.record(contract.JOINT_STATES.name, JointState)
    common = {"rate_hz": 100.0, "duration": 0.3, "startup_timeout": 0.5, "command_timeout": 0.02}
    goes_on = launch("simulator", name="goes_on", parameters={**common,
                                                              "on_command_timeout": "zero"})
    stops = launch("simulator", name="stops", parameters={**common,
                                                          "stop_on_command_timeout": True})
    probe.spin_until(lambda: goes_on.poll() is not None and stops.poll() is not None,
                     START_TIMEOUT + 10.0)
    assert_clean_exit(goes_on)
    log = log_text(goes_on)
    assert log.count("no command within") == 1, log
    assert "on_command_timeout = zero" in log and "duration reached" in log
    assert stops.wait(1.0) == 1  # a failure at run time (2 is for a bad configuration)
    assert "stopping: stop_on_command_timeout is set" in log_text(stops)
    assert "Traceback" not in log_text(stops)


def test_divergence_stops_the_plant_naming_joint_and_time(launch, probe):
    # the probe answers every state with a torque no joint can take: clipped at joint6's
    # 1000 N m, it passes the wrist's divergence bound within the first 10 ms period
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.publisher(COMMANDS, Float64MultiArray)
    huge = probe.command([0.0, 0.0, 0.0, 0.0, 0.0, 1.0e4])
    probe.node.create_subscription(JointState, contract.JOINT_STATES.name,
                                   lambda _msg: commands.publish(huge),
                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    exits = launch("simulator", name="exits", parameters={"rate_hz": 100.0, "duration": 1.0,
                                                          "on_divergence": "exit"})
    probe.spin_until(lambda: exits.poll() is not None, START_TIMEOUT)
    assert exits.wait(1.0) == 1
    log = log_text(exits)
    assert "plant diverged at t = 0.010000 s: joint6 velocity" in log, log
    assert "on_divergence = exit: the plant is stopped" in log
    assert "Traceback" not in log
    # freeze (the default): each period's step is refused, the arm held where it is, at rest,
    # and the simulator goes on to its duration, then says the run failed (exit 1)
    states.clear()
    freezes = launch("simulator", name="freezes", parameters={"rate_hz": 100.0,
                                                              "duration": 1.0})
    probe.spin_until(lambda: freezes.poll() is not None, START_TIMEOUT)
    assert freezes.wait(1.0) == 1
    log = log_text(freezes)
    assert "plant diverged at t = 0.010000 s: joint6 velocity" in log, log
    assert "on_divergence = freeze: the step is refused and the arm stopped where it is" in log
    assert "100 steps of the run were refused and the arm stopped" in log, log
    assert "duration reached" in log and "Traceback" not in log
    assert probe.wait_for_stamp(states, 1_000_000_000)
    q0 = states[0].position
    assert all(m.position == q0 and not any(m.velocity) for m in states)


def test_sigint_ends_a_waiting_simulator_cleanly(launch, probe):
    simulator = launch("simulator", parameters={"duration": 0.0})
    assert probe.spin_until(lambda: "lockstep at 1000 Hz" in log_text(simulator), START_TIMEOUT)
    assert probe.spin_until(lambda: "waiting up to startup_timeout" in log_text(simulator), 10.0)
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator, timeout=5.0)


def test_realtime_stale_command_policy(launch, probe, tmp_path):
    # one command, then silence: after command_timeout the realtime loop applies "zero"
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.publisher(COMMANDS, Float64MultiArray)
    stats = tmp_path / "stats.json"
    simulator = launch("simulator", parameters={"mode": "realtime", "rate_hz": 200.0,
                                                "duration": 1.0, "command_timeout": 0.2,
                                                "on_command_timeout": "zero",
                                                "stats_file": str(stats)})
    assert probe.spin_until(lambda: len(states) > 0, START_TIMEOUT), simulator.log_tail()
    commands.publish(probe.command([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]))
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT)
    assert_clean_exit(simulator)
    assert "newest command older than command_timeout = 0.2 s" in log_text(simulator)
    assert probe.wait_for_stamp(states, 1_000_000_000)
    efforts = [np.array(m.effort) for m in sorted(states, key=stamp_ns)]
    assert any(np.allclose(e, [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]) for e in efforts)
    np.testing.assert_array_equal(efforts[-1], np.zeros(6))
    report = json.loads(stats.read_text())
    # about 0.8 s of the 1 s run without a fresh command: ~160 of 200 steps stale
    assert 100 < report["stale"] < 200


def test_start_waits_for_the_named_reader_not_for_any_reader(launch, probe, ros_context):
    # The probe plays the controller and a stray `ros2 topic echo /joint_states`; the
    # simulator must still wait for the node it was told to wait for, then miss nothing.
    import rclpy
    from nodeprobe import RECORD
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.publisher(COMMANDS, Float64MultiArray)
    simulator = launch("simulator", parameters={"mode": "realtime", "rate_hz": 200.0,
                                                "duration": 0.5,
                                                "wait_for_readers": ["late_recorder"]})
    assert probe.spin_until(lambda: probe.matched(COMMANDS), START_TIMEOUT), simulator.log_tail()
    probe.spin_for(1.5)
    # the initial state is visible at once, but nothing steps before late_recorder reads
    assert states and {stamp_ns(m) for m in states} == {0}, "stepped before late_recorder read"
    recorder = rclpy.create_node("late_recorder", context=ros_context)
    recorded = []
    recorder.create_subscription(JointState, contract.JOINT_STATES.name, recorded.append, RECORD)
    probe.executor.add_node(recorder)
    try:
        assert probe.spin_until(lambda: len(states) > 0, START_TIMEOUT), simulator.log_tail()
        commands.publish(probe.command([0.0] * 6))  # answers state 0: the clock starts
        assert probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT)
        assert_clean_exit(simulator)
        probe.spin_for(0.2)
    finally:
        probe.executor.remove_node(recorder)
        recorder.destroy_node()
    assert "starting anyway" not in log_text(simulator)
    # every state of the run, from the first: 0 to 0.5 s on the 5 ms grid
    assert sorted({stamp_ns(m) for m in recorded}) == [k * 5_000_000 for k in range(101)]
