"""From a second host (a network namespace, see conftest.py): the suite as shipped can be
neither seen nor commanded; the way out (ARM_MOTION_DDS_INTERFACES), when chosen, lets the
two hosts talk.

The intruder is a plain rclpy node there with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and this
machine's veth address as ROS_STATIC_PEERS, on the test's ROS_DOMAIN_ID. It publishes a
valid torque command on /effort_controller/commands all along; the test's own probe (on this
machine) reads /joint_states, whose effort is the torque the simulator applied.
"""
import numpy as np

from conftest import intruder_report
from nodeprobe import START_TIMEOUT, Float64MultiArray, JointState, log_text
from arm_ros import contract

TORQUE = [0.25, -0.5, 0.75, -1.0, 1.25, -1.5]   # N m, a command nobody else sends
SIMULATOR = {"mode": "realtime", "rate_hz": 100.0, "duration": 120.0,
             "on_command_timeout": "hold", "command_timeout": 300.0}


def applied(states) -> bool:
    return any(len(m.effort) == 6 and np.allclose(m.effort, TORQUE, atol=1e-12) for m in states)


def start_simulator(launch, probe):
    """The simulator as shipped, with the probe as its controller that never commands (the
    simulator starts once someone reads its states and publishes commands)."""
    states = probe.record(contract.JOINT_STATES.name, JointState)
    probe.publisher(contract.COMMANDS.name, Float64MultiArray)
    simulator = launch("simulator", parameters=SIMULATOR)
    assert probe.spin_until(lambda: len(states) > 5, START_TIMEOUT), simulator.log_tail()
    return simulator, states


def test_an_intruder_on_another_host_neither_sees_nor_commands_the_suite(
        second_host, launch, probe, ros_domain, tmp_path):
    simulator, states = start_simulator(launch, probe)
    intruder = second_host.run_intruder(ros_domain, tmp_path / "logs", 10.0,
                                        "--command", ",".join(map(str, TORQUE)))
    assert probe.spin_until(lambda: intruder.poll() is not None, 60.0), intruder.log_tail()
    report = intruder_report(intruder)
    assert report["commands_published"] >= 100, report          # it kept trying for 10 s
    assert report["nodes"] == [], report                        # no node of the suite (nor probe)
    assert report["command_subscribers"] == 0, report           # its command matched no reader
    assert report["state_publishers"] == 0 and report["states_received"] == 0, report
    # and the simulator, still stepping for the local probe, never applied its torque
    count = len(states)
    probe.spin_for(0.5)
    assert len(states) > count and simulator.poll() is None
    assert not applied(states)
    log = log_text(simulator)
    assert "rejected" not in log and log.count("DDS transport: loopback only") == 1, log


def test_the_way_out_when_chosen_lets_the_second_host_in(
        second_host, launch, probe, ros_domain, tmp_path, monkeypatch):
    # as README says for several machines: this machine's address on the shared network
    # in ARM_MOTION_DDS_INTERFACES, the other machine in ROS_STATIC_PEERS
    monkeypatch.setenv("ARM_MOTION_DDS_INTERFACES", second_host.host_address)
    monkeypatch.setenv("ROS_STATIC_PEERS", second_host.address)
    simulator, states = start_simulator(launch, probe)
    intruder = second_host.run_intruder(ros_domain, tmp_path / "logs", 40.0, "--until-seen",
                                        "arm_simulator", "--command", ",".join(map(str, TORQUE)))
    assert probe.spin_until(lambda: intruder.poll() is not None, 80.0), intruder.log_tail()
    report = intruder_report(intruder)
    assert "arm_simulator" in report["nodes"], report
    assert report["command_subscribers"] >= 1 and report["states_received"] > 0, report
    assert probe.spin_until(lambda: applied(states), 5.0)       # its torque was applied
    assert f"DDS transport: UDPv4 on 127.0.0.1, {second_host.host_address} and shared memory" \
        in log_text(simulator)
