"""What a ROS user does with the nodes, over real DDS: dump, describe and set parameters, run a
node alone, publish trajectories stamped as for joint_trajectory_controller, run the README's
``ros2 run ... --params-file config/gains.yaml`` recipe and its ``ros2 topic pub`` example.
Each test is one of the problems a user found (issue 10, B1-B8; issue 18, items 1 and 5) and
fails on the code before it was fixed; issue 18's sim-time problems are in test_sim_time.py.

The parameter services are called as ``ros2 param dump/describe/set`` call them
(list_parameters, get_parameters, describe_parameters, set_parameters).
"""
import importlib
import json
import math
import re
import shlex
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nodeprobe import (CLI, LATCHED, START_TIMEOUT, Float64MultiArray, JointState,
                       JointTrajectory, ParameterService, T, assert_clean_exit,
                       effort_limited_description, log_text, stamp_ns)

from arm_model import config_file
from arm_motion.schemas import SCHEMAS
from arm_ros import contract
from arm_ros.params import defaults

GAINS = config_file("gains.yaml")
ROS_OWN = ("start_type_description_service",)  # every rclpy node declares it, no schema has it


def _dump_file(path, node, values):
    """A ``ros2 param dump`` file: the fully qualified node name, then ros__parameters."""
    path.write_text(yaml.safe_dump({f"/{node}": {"ros__parameters": values}}))
    return path


@pytest.mark.timeout(120)
def test_b1_param_dump_round_trips_and_describe_shows_unit_and_range(launch, probe, tmp_path):
    executables = {contract.PLANNER: "planner", contract.CONTROLLER: "controller",
                   contract.SIMULATOR: "simulator"}
    for node, executable in executables.items():
        first = launch(executable, name=f"{executable}_first", params_file=GAINS)
        dumped = ParameterService(probe, node).dump()
        # every parameter of the schema, set, with the file's (= the schema's) values
        assert {k: v for k, v in dumped.items() if k not in ROS_OWN} == defaults(
            SCHEMAS[node]), node
        assert dumped["wait_for_readers"] == []  # an empty string array is still a value
        first.signal(signal.SIGINT)
        assert_clean_exit(first)
        # the dump, given back with --params-file, starts the node with the same values
        path = _dump_file(tmp_path / f"{node}.yaml", node, dumped)
        again = launch(executable, name=f"{executable}_again", params_file=path)
        assert probe.spin_until(lambda: node in probe.node.get_node_names(), START_TIMEOUT), (
            again.poll(), again.log_tail())
        assert ParameterService(probe, node).dump() == dumped, node
        assert again.poll() is None, again.log_tail()
    # describe: the description carries the unit, the range is a real range, read-only is said
    service = ParameterService(probe, contract.CONTROLLER)
    kp, law, tolerance, description = service.describe(
        ["kp", "control_law", "start_tolerance", "robot_description_file"])
    assert "[1/s^2 | N m/rad]" in kp.description and not kp.read_only
    assert kp.type == T.PARAMETER_DOUBLE_ARRAY
    assert [(r.from_value, r.to_value) for r in kp.floating_point_range] == [(0.0, 1e6)]
    assert "one item per joint" in kp.additional_constraints
    assert law.additional_constraints == "one of ctc, pdg"
    assert "[rad]" in tolerance.description and tolerance.read_only
    assert description.read_only and description.type == T.PARAMETER_STRING
    rate = ParameterService(probe, contract.SIMULATOR).describe(["substeps"])[0]
    assert [(r.from_value, r.to_value) for r in rate.integer_range] == [(1, 10_000)]


def _loop(launch, probe, sim, ctl):
    states = probe.record(contract.JOINT_STATES.name, JointState)
    simulator = launch("simulator", parameters=sim)
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    controller = launch("controller", parameters=ctl)
    return states, simulator, controller


@pytest.mark.timeout(120)
def test_b2_a_runtime_gain_that_would_diverge_is_refused_and_the_plant_lives(launch, probe):
    states, simulator, controller = _loop(
        launch, probe, {"duration": 0.0, "initial_positions": [0.0] * 6},
        {"control_law": "ctc"})
    assert probe.spin_until(lambda: len({stamp_ns(m) for m in states}) > 200, START_TIMEOUT)
    service = ParameterService(probe, contract.CONTROLLER)
    D = T.PARAMETER_DOUBLE_ARRAY
    # past the documented range
    result = service.set("kp", D, [1.0e12, 900.0, 900.0, 900.0, 900.0, 900.0])
    assert not result.successful and "kp[0]: expected a gain <= 1e+06" in result.reason
    # within the range but beyond the sampled loop's bound: CTC at 1 kHz lockstep is stable
    # only for Kv T < 2 and Kp T < 2 Kv, so Kp = 2e5 with Kv = 60 diverges (Jury's test)
    result = service.set("kp", D, [2.0e5] + [900.0] * 5)
    assert not result.successful, result.reason
    assert "beyond the sampled CTC stability bound" in result.reason
    assert "joint1" in result.reason and "spectral radius" in result.reason
    assert service.dump()["kp"] == [900.0] * 6  # the old value stays
    # the plant went on, untouched: more states, finite, no divergence
    seen = len({stamp_ns(m) for m in states})
    assert probe.spin_until(lambda: len({stamp_ns(m) for m in states}) > seen + 500, 20.0)
    assert all(np.isfinite(m.position).all() for m in states)
    assert simulator.poll() is None and "plant diverged" not in log_text(simulator)
    # a change inside the bound is taken: Kp T = 1.1e2 < 2 Kv = 120
    assert service.set("kp", D, [1.1e5] + [900.0] * 5).successful
    assert service.dump()["kp"][0] == 1.1e5
    controller.signal(signal.SIGINT)
    simulator.signal(signal.SIGINT)
    assert_clean_exit(controller)
    assert_clean_exit(simulator)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_b3_a_lone_simulator_publishes_its_state_at_once_and_says_what_it_waits_for(
        launch, probe, robot, mode):
    states = probe.record(contract.JOINT_STATES.name, JointState)
    # as `ros2 run arm_motion simulator` starts it: the schema's defaults, pick_place's start
    parameters = {"mode": mode}
    if mode == "realtime":
        parameters.update(startup_timeout=8.0, rate_hz=200.0, duration=1.5)  # discovery < 8 s
    simulator = launch("simulator", parameters=parameters)
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    # said once, right after the first publish
    assert probe.spin_until(lambda: "waiting up to startup_timeout" in log_text(simulator), 5.0)
    log = log_text(simulator)
    assert log.count("waiting up to startup_timeout") == 1, log
    assert "for a controller (a node reading /joint_states that publishes " \
           "/effort_controller/commands)" in log
    # it is the scenario's start, at rest, with zero torque
    from arm_planner.scenario import load_scenario
    start = load_scenario("pick_place", robot).initial_positions
    first = states[0]
    assert stamp_ns(first) == 0
    np.testing.assert_allclose(first.position, start, atol=1e-12)
    assert not any(first.velocity) and not any(first.effort)
    if mode == "lockstep":
        # the state stays visible while it waits: re-sent every 0.2 s, still state 0
        assert probe.spin_until(lambda: len(states) >= 5, 5.0)
        assert {stamp_ns(m) for m in states} == {0}
        simulator.signal(signal.SIGINT)
        assert_clean_exit(simulator)
    else:
        # no controller within startup_timeout: the plant runs with the timeout policy, said
        assert probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT)
        assert_clean_exit(simulator)
        assert "starting anyway with on_command_timeout = hold" in log_text(simulator)
        assert probe.wait_for_stamp(states, 1_500_000_000)
        assert max(stamp_ns(m) for m in states) == 1_500_000_000
        assert len({stamp_ns(m) for m in states}) > 250  # it stepped at its rate, falling


@pytest.mark.timeout(90)
def test_b4_trajectory_stamps_are_read_as_joint_trajectory_controller_reads_them(launch, probe):
    controller = launch("controller", parameters={"publish_state": True})
    references = probe.record(contract.REFERENCE.name, JointState)
    probe.record(contract.COMMANDS.name, Float64MultiArray)  # it answers once it has a reader
    states = probe.publisher(contract.JOINT_STATES.name, JointState)
    trajectories = probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED)
    q = np.array([0.1, -0.2, 0.3, 0.0, 0.2, -0.1])
    target = q + 0.2
    t_ns = [44_000_000_000]  # the arm is 44 s into its run

    def answer():
        """Publish the state at the next ms until the controller answers it; its reference."""
        while True:
            t_ns[0] += 1_000_000
            states.publish(probe.joint_state(t_ns[0], q, np.zeros(6)))
            if probe.spin_until(lambda: references and stamp_ns(references[-1]) == t_ns[0], 0.3):
                return np.array(references[-1].position)

    answer()
    # stamp 0: "now"; the one point 2 s later is reached from the measured state, no jump
    trajectories.publish(probe.trajectory([2.0], [target]))
    assert probe.spin_until(lambda: "trajectory accepted" in log_text(controller), 10.0)
    now = t_ns[0] / 1e9
    assert f"from sim time {now:.6f} s" in log_text(controller), controller.log_tail()
    # 1 ms into a straight line from where the arm is to the target in 2 s
    np.testing.assert_allclose(answer(), q + 0.2 * 0.001 / 2.0, rtol=0, atol=1e-12)
    # a trajectory whose end is already past is rejected with the reason
    trajectories.publish(probe.trajectory([2.0], [target], stamp_ns=10_000_000_000))
    assert probe.spin_until(lambda: "ends at sim time 12.000000 s, before the current" in
                            log_text(controller), 10.0), controller.log_tail()
    # one that started in the past is accepted from its current sample, with a warning
    start_ns = t_ns[0] - 1_000_000_000
    trajectories.publish(probe.trajectory([0.0, 2.0], [q, target], stamp_ns=start_ns))
    assert probe.spin_until(lambda: "started 1 s before the current sim time" in
                            log_text(controller), 10.0), controller.log_tail()
    halfway = answer()  # 1 s + 1 ms into a linear 2 s segment
    np.testing.assert_allclose(halfway, q + 0.2 * (1.0 + (t_ns[0] - start_ns - 1e9) / 1e9) / 2.0,
                               atol=1e-9)
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)


@pytest.mark.timeout(90)
def test_b5_realtime_says_when_it_falls_behind_and_sums_up_the_run(launch, probe, tmp_path):
    # 20 kHz is beyond what the loop can do here: overruns and late commands, said
    stats = tmp_path / "stats.json"
    states, simulator, controller = _loop(
        launch, probe, {"mode": "realtime", "rate_hz": 20_000.0,
                        "initial_positions": [0.0] * 6, "stats_file": str(stats),
                        "duration": 2.0},  # 40,000 periods: > 2 s of wall time, one window
        {"loop_mode": "realtime", "rate_hz": 20_000.0})
    assert probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 60.0)
    assert_clean_exit(simulator)
    log = log_text(simulator)
    assert "realtime loop behind its 20000 Hz" in log, log
    report = json.loads(stats.read_text())
    summary = next(line for line in log.splitlines() if "realtime summary:" in line)
    assert f"{report['steps']} steps" in summary
    assert f"{report['overruns']} overruns, {report['late']} late commands" in summary
    assert report["overruns"] + report["late"] > 0
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)


README = Path(__file__).resolve().parents[2] / "README.md"


def _message_class(name: str):
    """pkg/msg/Type (or pkg/Type) -> its Python class."""
    package, *_, kind = name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), kind)


def _fill(msg, values: dict):
    """The message's fields from a YAML mapping, as ``ros2 topic pub`` fills them."""
    types = msg.get_fields_and_field_types()
    for name, value in values.items():
        kind = types[name]
        element = re.fullmatch(r"sequence<(\w+/\w+)>", kind)
        if isinstance(value, dict):
            _fill(getattr(msg, name), value)
        elif element:
            items = []
            for item in value:
                items.append(_message_class(element.group(1))())
                _fill(items[-1], item)
            setattr(msg, name, items)
        elif "double" in kind or "float" in kind:
            setattr(msg, name, [float(x) for x in value] if isinstance(value, list)
                    else float(value))
        else:
            setattr(msg, name, value)


def readme_topic_pub():
    """The README's ``ros2 topic pub`` example as the CLI reads it: (topic, QoS, message).
    Its QoS starts from what ``ros2 topic pub`` offers by default (reliable, volatile) and
    takes the example's --qos-* options; any option this does not know fails the test."""
    text = README.read_text()
    # the example of "On a ROS 2 Jazzy install" that sends the arm to the step's target
    start = text.index("ros2 topic pub ", text.index("With the three nodes running as above"))
    args = shlex.split(text[start:text.index("```", start)].replace("\\\n", ""))
    assert args[:3] == ["ros2", "topic", "pub"], args
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    positional, options = [], iter(args[3:])
    for arg in options:
        if arg in ("--once", "-1"):
            continue
        if arg in ("-w", "--wait-matching-subscriptions"):  # how many readers to wait for
            assert int(next(options)) >= 1
            continue
        if arg == "--qos-durability":
            qos.durability = DurabilityPolicy.get_from_short_key(next(options))
        elif arg == "--qos-reliability":
            qos.reliability = ReliabilityPolicy.get_from_short_key(next(options))
        else:
            assert not arg.startswith("-"), f"an option the test does not know: {arg}"
            positional.append(arg)
    topic, kind, values = positional
    msg = _message_class(kind)()
    _fill(msg, yaml.safe_load(values))
    return topic, qos, msg


@pytest.mark.timeout(150)
def test_b7_the_readme_ros2_run_recipe_starts_the_arm_where_the_scenario_starts(
        launch, probe, robot):
    # as written in the README: each node with --params-file config/gains.yaml, the planner's
    # and the controller's clocks on /clock (-p use_sim_time:=true)
    references = probe.record(contract.REFERENCE.name, JointState)
    states = probe.record(contract.JOINT_STATES.name, JointState)
    planner = launch("planner", params_file=GAINS, parameters={"use_sim_time": True})
    controller = launch("controller", params_file=GAINS, parameters={"use_sim_time": True})
    simulator = launch("simulator", params_file=GAINS)
    assert probe.spin_until(lambda: "trajectory accepted" in log_text(controller),
                            START_TIMEOUT), controller.log_tail()
    # the arm follows the pick and place from where it starts: no far first point, no step.
    # The probe's two readers are matched when discovery gets to them (seconds apart in a
    # loaded run), so wait for 1500 periods seen on both topics.
    def both_seen() -> bool:
        if min(len(states), len(references)) <= 1500:
            return False
        return len({stamp_ns(m) for m in states} & {stamp_ns(r) for r in references}) > 1500
    assert probe.spin_until(both_seen, START_TIMEOUT), (len(states), len(references))
    log = log_text(controller)
    assert "from the measured position" not in log, log
    by_stamp = {stamp_ns(m): m for m in states}
    error = max(np.abs(np.array(r.position) - np.array(by_stamp[stamp_ns(r)].position)).max()
                for r in references if stamp_ns(r) in by_stamp)
    assert error < math.radians(0.5), error  # CTC on pick_place: well under a degree
    # the README's `ros2 topic pub` example, as written: to the step target in 3 s, at rest
    topic, qos, msg = readme_topic_pub()
    assert topic == contract.TRAJECTORY.name
    pub = probe.publisher(topic, type(msg), qos)
    assert probe.spin_until(lambda: probe.matched(topic), START_TIMEOUT)  # as --once waits
    pub.publish(msg)
    accepted = re.compile(r"trajectory accepted: 1 point over 3 s from sim time (\d+\.\d+) s")
    assert probe.spin_until(lambda: accepted.findall(log_text(controller)), 10.0), \
        controller.log_tail()
    start = float(accepted.findall(log_text(controller))[-1])
    assert start > 1.0  # the current sim time, not 0
    settled_ns = int((start + 3.5) * 1e9)
    assert probe.spin_until(lambda: stamp_ns(states[-1]) >= settled_ns, START_TIMEOUT)
    final = states[-1]
    np.testing.assert_allclose(final.position, msg.points[0].positions, rtol=0, atol=1e-6)
    np.testing.assert_allclose(final.velocity, 0.0, atol=1e-5)
    # the README says: the step scenario's target (to its 4 decimals)
    from arm_planner.scenario import load_scenario
    np.testing.assert_allclose(msg.points[0].positions,
                               load_scenario("step", robot).target, atol=1e-4)
    for proc in (simulator, controller, planner):
        proc.signal(signal.SIGINT)
        assert_clean_exit(proc)


@pytest.mark.timeout(90)
def test_b8_a_saturated_command_is_said(launch, probe, tmp_path, robot):
    # joint1 (vertical axis, no gravity) limited to 2 N m; the others hold gravity
    limits = [2.0, 100.0, 100.0, 100.0, 100.0, 100.0]
    path = effort_limited_description(tmp_path, limits)
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.publisher(contract.COMMANDS.name, Float64MultiArray)
    simulator = launch("simulator", parameters={
        "robot_description_file": str(path), "mode": "realtime", "rate_hz": 200.0,
        "duration": 1.0, "initial_positions": [0.0] * 6, "command_timeout": 5.0})
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    command = robot.gravity(np.zeros(6))
    command[0] = 1.0e300
    commands.publish(probe.command(command))
    assert probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT)
    assert_clean_exit(simulator)
    assert "command saturated: joint1 at its effort limit 2 N m (commanded 1e+300 N m)" in \
        log_text(simulator), simulator.log_tail()
    assert probe.wait_for_stamp(states, 1_000_000_000)
    # applied clipped: the effort of the states is the limit, never the command
    assert max(m.effort[0] for m in states) == 2.0


def test_b8_fk_at_the_wrist_singularity_is_one_clear_line():
    import subprocess
    import sys
    result = subprocess.run([sys.executable, "-m", "arm_motion", "fk", "0", "0", "0", "0", "0",
                             "0"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    notes = [line for line in result.stdout.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "only the sum (or difference)" in notes[0]
    assert "UserWarning" not in result.stdout


@pytest.mark.timeout(60)
def test_live_tf_is_said_off_where_tf2_msgs_is_missing_and_equals_fkine_where_it_is(
        launch, probe, robot):
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        TFMessage = None
    states = probe.record(contract.JOINT_STATES.name, JointState)
    transforms = probe.record(contract.TF.name, TFMessage) if TFMessage else []
    simulator = launch("simulator", parameters={"initial_positions": [0.3, -0.4, 0.5, 0.2, 0.6,
                                                                      -0.2]})
    assert probe.spin_until(lambda: states and (TFMessage is None or transforms), START_TIMEOUT)
    if TFMessage is None:
        assert probe.spin_until(lambda: "publish_tf: tf2_msgs is not installed" in
                                log_text(simulator), 5.0), simulator.log_tail()
        assert log_text(simulator).count("publish_tf:") == 1
    else:  # a ROS 2 install: base_link -> tool0 composed from the live /tf is fkine(q)
        from arm_bag.tf import matrix
        msg = transforms[-1]
        pose = np.eye(4)
        for item in msg.transforms:  # in URDF order, base_link first
            t, r = item.transform.translation, item.transform.rotation
            pose = pose @ matrix([t.x, t.y, t.z], [r.x, r.y, r.z, r.w])
        np.testing.assert_allclose(pose, robot.fkine(np.array(states[0].position)), atol=1e-9)
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator)


def _same_stamp(states, references, outputs):
    """{stamp ns: (state, reference, output)} of the periods the probe saw on all three."""
    by_state = {stamp_ns(m): m for m in states}
    by_reference = {stamp_ns(m): m for m in references}
    return {stamp_ns(m): (by_state[stamp_ns(m)], by_reference[stamp_ns(m)], m) for m in outputs
            if stamp_ns(m) in by_state and stamp_ns(m) in by_reference}


def _law_torque(robot, law, state, reference):
    """The paper's law (eq. 42 or 44, gains of gains.yaml) for this state and reference."""
    from arm_control.laws import computed_torque, pd_gravity
    q, qd = np.array(state.position), np.array(state.velocity)
    q_d, qd_d = np.array(reference.position), np.array(reference.velocity)
    kp, kv = np.full(6, 900.0), np.full(6, 60.0)
    if law == "ctc":
        return computed_torque(robot, q, qd, q_d, qd_d, np.array(reference.effort), kp, kv)
    return pd_gravity(robot, q, qd, q_d, qd_d, kp, kv)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_i18_5_a_law_set_on_a_fresh_install_leaves_no_gap_in_the_commands(
        launch, probe, robot, tmp_path, monkeypatch, mode):
    # issue 18, item 5: `ros2 param set /arm_controller control_law pdg` after colcon build
    # compiled PD+G's B(q) inside the parameter callback: no command for 5-8 s
    stats = tmp_path / "stats.json"
    states = probe.record(contract.JOINT_STATES.name, JointState)
    references = probe.record(contract.REFERENCE.name, JointState)
    outputs = probe.record(contract.OUTPUT.name, JointState)
    # a moving reference, so that CTC's torque and PD+G's differ
    probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED).publish(
        probe.trajectory([4.0], [[0.3, -0.3, 0.3, 0.3, 0.3, 0.3]]))
    simulator = launch("simulator", parameters={
        "mode": mode, "initial_positions": [0.0] * 6, "stats_file": str(stats),
        "startup_timeout": 120.0})  # the controller below compiles first
    # the controller as after colcon build: numba's cache holds nothing (the simulator's is
    # warm, as a fresh install's plant compile is not what this is about)
    cache = tmp_path / "numba_cache"
    cache.mkdir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    controller = launch("controller", parameters={"loop_mode": mode, "control_law": "ctc"})
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    seen = (lambda: max((stamp_ns(m) for m in outputs), default=-1))
    assert probe.spin_until(lambda: seen() > 500_000_000, 120.0), (controller.log_tail(),
                                                                  simulator.log_tail())
    before = seen()
    result = ParameterService(probe, contract.CONTROLLER).set("control_law", T.PARAMETER_STRING,
                                                             "pdg")
    assert result.successful, result.reason
    after = seen()
    # 2 s of sim time more under PD+G
    assert probe.spin_until(lambda: seen() > after + 2_000_000_000, 60.0), simulator.log_tail()
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator)  # exit 0: it did not diverge
    report = json.loads(stats.read_text())
    # no period went without its answer: lockstep waited for none longer than command_timeout
    # (0.5 s), realtime never held a command older than that
    assert report["timeouts"] == 0 and report["stale"] == 0, (report, simulator.log_tail(30))
    assert "diverged" not in log_text(simulator)
    # the set took effect: CTC's torque before it, PD+G's after, recomputed from what the
    # controller measured and referenced
    periods = _same_stamp(states, references, outputs)
    ctc = [s for s in periods if s < before]
    pdg = [s for s in periods if s > after]
    assert ctc and pdg, (len(ctc), len(pdg))
    for stamps, law in ((ctc[-50:], "ctc"), (pdg[-50:], "pdg")):
        for s in stamps:
            state, reference, output = periods[s]
            np.testing.assert_allclose(output.effort, _law_torque(robot, law, state, reference),
                                       rtol=0, atol=1e-9, err_msg=f"{law} at {s} ns")
    # numba really compiled into the empty cache: the controller's start was a cold one
    assert list(cache.rglob("*.nbi")), "nothing compiled into NUMBA_CACHE_DIR"
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)


def _accepted(proc) -> int:
    return log_text(proc).count("trajectory accepted")


@pytest.mark.timeout(90)
def test_i18_1_a_trajectory_from_ros2_topic_pub_is_followed_and_so_is_the_same_one_again(
        launch, probe):
    # issue 18, item 1: `ros2 topic pub --once -w 1` (reliable, volatile) waited for a
    # subscriber forever, the controller reading transient local only
    controller = launch("controller", parameters={"publish_state": True})
    references = probe.record(contract.REFERENCE.name, JointState)
    probe.record(contract.COMMANDS.name, Float64MultiArray)  # it answers once it has a reader
    states = probe.publisher(contract.JOINT_STATES.name, JointState)
    trajectories = probe.publisher(contract.TRAJECTORY.name, JointTrajectory, CLI)
    q = np.array([0.1, -0.2, 0.3, 0.0, 0.2, -0.1])
    target = q + 0.2
    t_ns = [7_000_000_000]

    def answer(step_ns=1_000_000):
        """Publish the state step_ns later until the controller answers it; its reference."""
        while True:
            t_ns[0] += step_ns
            step_ns = 1_000_000
            states.publish(probe.joint_state(t_ns[0], q, np.zeros(6)))
            if probe.spin_until(lambda: references and stamp_ns(references[-1]) == t_ns[0], 0.3):
                return np.array(references[-1].position)

    answer()
    # -w 1: the publisher waits until a subscriber matches it
    assert probe.spin_until(lambda: probe.matched(contract.TRAJECTORY.name), START_TIMEOUT), \
        controller.log_tail()
    assert "incompatible QoS" not in log_text(controller)
    trajectories.publish(probe.trajectory([2.0], [target]))
    assert probe.spin_until(lambda: _accepted(controller) == 1, 10.0), controller.log_tail()
    # followed: 1 ms into a straight line from where the arm is to the target in 2 s
    np.testing.assert_allclose(answer(), q + 0.2 * 0.001 / 2.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(answer(500_000_000), q + 0.2 * 0.501 / 2.0, rtol=0, atol=1e-12)
    # the same message again is a new trajectory (JTC replaces the current one with it): it
    # starts over from now, where the arm is
    trajectories.publish(probe.trajectory([2.0], [target]))
    assert probe.spin_until(lambda: _accepted(controller) == 2, 10.0), controller.log_tail()
    np.testing.assert_allclose(answer(), q + 0.2 * 0.001 / 2.0, rtol=0, atol=1e-12)
    probe.spin_for(0.5)
    assert _accepted(controller) == 2, controller.log_tail()
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)


@pytest.mark.timeout(120)
def test_i18_1_a_latched_trajectory_is_followed_once_by_a_controller_started_before_or_after_it(
        launch, probe):
    # the controller reads the trajectory twice, transient local and volatile: a latched
    # writer's sample reaches both readers of a controller matched before it is written, and
    # only the transient-local one of a controller started after it
    earlier = launch("controller", name="controller_earlier")
    latched = probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED)

    def readers() -> int:
        return sum(info.node_name == contract.CONTROLLER for info in
                   probe.node.get_subscriptions_info_by_topic(contract.TRAJECTORY.name))

    def all_matched() -> bool:
        return readers() >= 1 and latched.get_subscription_count() == readers()

    assert probe.spin_until(all_matched, START_TIMEOUT), earlier.log_tail()
    probe.spin_for(0.5)  # the controller's readers, made together, are discovered together
    assert all_matched(), (readers(), latched.get_subscription_count())
    latched.publish(probe.trajectory([1.0, 2.0], [[0.1] * 6, [0.2] * 6]))
    assert probe.spin_until(lambda: _accepted(earlier) >= 1, 10.0), earlier.log_tail()
    probe.spin_for(1.0)
    assert _accepted(earlier) == 1, earlier.log_tail()
    earlier.signal(signal.SIGINT)
    assert_clean_exit(earlier)
    probe.node.destroy_publisher(latched)
    # the planner's scenario, published before the controller exists
    planner = launch("planner")
    assert planner.wait_for_log("published scenario", START_TIMEOUT), planner.log_tail()
    points = re.search(r"published scenario .*: (\d+ points)", log_text(planner)).group(1)
    later = launch("controller", name="controller_later")
    assert probe.spin_until(lambda: _accepted(later) >= 1, START_TIMEOUT), later.log_tail()
    probe.spin_for(1.0)
    log = log_text(later)
    assert log.count("trajectory accepted") == 1, log
    assert f"trajectory accepted: {points}" in log, log
    planner.signal(signal.SIGINT)
    later.signal(signal.SIGINT)
    assert_clean_exit(planner)
    assert_clean_exit(later)
