"""Recorder node over DDS: what the test process publishes is what the bag holds.

The test publishes messages of every type of the suite from its own rclpy context, stops the
recorder (SIGINT, or SIGKILL for the flush/recovery behaviour) and reads the bag back with
rosbags: every topic, the exact counts, the exact serialized bytes and the decoded values.
"""
import signal
import time

import numpy as np
import pytest

from arm_bag import SUITE_TOPICS, BagError, read_bag, recover_bag

rclpy = pytest.importorskip("rclpy")

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from arm_ros import contract
from nodeprobe import CLI, START_TIMEOUT  # noqa: E402

NAMES = [f"joint{i}" for i in range(1, 7)]
LATCHED_TOPICS = (contract.TRAJECTORY.name, contract.PLANNED_PATH.name,
                  contract.ROBOT_DESCRIPTION.name)


def _stamp(msg_stamp, t):
    msg_stamp.sec, msg_stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))


def _joint_state(k, scale):
    from sensor_msgs.msg import JointState
    msg = JointState()
    _stamp(msg.header.stamp, 0.001 * k)
    msg.name = NAMES
    msg.position = [scale * (k + 0.1 * j) for j in range(6)]
    msg.velocity = [-scale * (k + 0.2 * j) for j in range(6)]
    msg.effort = [scale * 0.5 * k + j for j in range(6)]
    return msg


def _messages():
    """Topic -> list of messages, distinct contents on every topic."""
    from nav_msgs.msg import Path
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, String
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    trajectory = JointTrajectory()
    _stamp(trajectory.header.stamp, 2.5)
    trajectory.joint_names = NAMES
    for p in range(4):
        point = JointTrajectoryPoint()
        point.positions = [0.1 * p + j for j in range(6)]
        point.velocities = [0.01 * p] * 6
        point.accelerations = [-0.02 * p] * 6
        point.time_from_start.sec, point.time_from_start.nanosec = p, 250_000_000
        trajectory.points.append(point)
    path = Path()
    path.header.frame_id = "base_link"
    for p in range(5):
        pose = PoseStamped()
        pose.header.frame_id = "base_link"
        _stamp(pose.header.stamp, 0.5 * p)
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 0.4, 0.1 * p, 0.3
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    clocks = []
    for k in range(20):
        clock = Clock()
        _stamp(clock.clock, 0.001 * k)
        clocks.append(clock)
    commands = [Float64MultiArray(data=[0.25 * k + j for j in range(6)]) for k in range(30)]
    return {
        contract.JOINT_STATES.name: [_joint_state(k, 1.0) for k in range(50)],
        contract.CLOCK_TOPIC.name: clocks,
        contract.COMMANDS.name: commands,
        contract.TRAJECTORY.name: [trajectory],
        contract.REFERENCE.name: [_joint_state(k, 2.0) for k in range(20)],
        contract.ERROR.name: [_joint_state(k, 3.0) for k in range(20)],
        contract.OUTPUT.name: [_joint_state(k, 4.0) for k in range(20)],
        contract.PLANNED_PATH.name: [path],
        contract.ROBOT_DESCRIPTION.name: [String(data="<robot name='paper_arm'/>")],
    }


def _publisher(node, topic):
    kind = SUITE_TOPICS[topic][1]
    # Deeper than any batch: a reliable writer drops what falls out of its history unacknowledged.
    qos = QoSProfile(depth=100)
    qos.reliability = (ReliabilityPolicy.BEST_EFFORT if kind == "clock"
                       else ReliabilityPolicy.RELIABLE)
    qos.durability = (DurabilityPolicy.TRANSIENT_LOCAL if contract.QOS_KINDS[kind].latched
                      else DurabilityPolicy.VOLATILE)
    return node.create_publisher(type(_messages()[topic][0]), topic, qos)


def _wait_matched(publishers, timeout=15.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= 1 for p in publishers.values()):
            # Discovery is two-sided: the recorder's readers may match our writers a moment
            # after ours matched theirs, and best-effort /clock samples sent before are lost.
            time.sleep(0.3)
            return
        time.sleep(0.05)
    missing = [t for t, p in publishers.items() if p.get_subscription_count() < 1]
    pytest.fail(f"the recorder did not subscribe to {missing} within {timeout} s")


def _publish_volatile(publishers, messages, slice_=slice(None)):
    for topic, msgs in messages.items():
        if topic in LATCHED_TOPICS:
            continue
        for msg in msgs[slice_]:
            publishers[topic].publish(msg)
            # Best-effort /clock: space the messages so a burst cannot overrun a queue.
            time.sleep(0.002 if topic == contract.CLOCK_TOPIC.name else 0.0)


def _recorded(bag_path, messages):
    """Topic -> the bag's messages decoded by rclpy (CDR padding bytes are not deterministic,
    so messages are compared decoded, field by field, with the published ones)."""
    from rosbags.rosbag2 import Reader
    out = {}
    with Reader(bag_path) as reader:
        for connection, _, data in reader.messages():
            if connection.topic not in messages:
                continue  # /tf: the recorder's own, checked against fkine
            kind = type(messages[connection.topic][0])
            out.setdefault(connection.topic, []).append(deserialize_message(bytes(data), kind))
    return out


def _recording(launch, ros_context, tmp_path):
    """A probe publishing every suite topic and a recorder matched to it; the latched messages
    go out before the recorder exists, so transient local must deliver them."""
    node = rclpy.create_node("probe", context=ros_context)
    messages = _messages()
    publishers = {topic: _publisher(node, topic) for topic in messages}
    for topic in LATCHED_TOPICS:
        publishers[topic].publish(messages[topic][0])
    bag_path = tmp_path / "bag"
    recorder = launch("recorder", parameters={"output": str(bag_path), "flush_period": 0.2})
    assert recorder.wait_for_log("recording 10 topics", 20.0), recorder.log_tail()
    _wait_matched(publishers)
    return node, messages, publishers, bag_path, recorder


@pytest.mark.timeout(60)
def test_recorder_writes_every_topic_exactly(launch, ros_context, tmp_path):
    node, messages, publishers, bag_path, recorder = _recording(launch, ros_context, tmp_path)
    _publish_volatile(publishers, messages)
    time.sleep(1.0)  # delivery to the recorder's queue
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.log_tail()
    log = recorder.log_tail(50)
    assert "Traceback" not in log
    n_states = len(messages[contract.JOINT_STATES.name])
    total = sum(len(msgs) for msgs in messages.values()) + n_states  # and one /tf per state
    assert "closed" in log and f"{total} messages" in log, log

    recorded = _recorded(bag_path, messages)
    assert set(recorded) == set(SUITE_TOPICS) - {contract.TF.name}
    for topic, msgs in messages.items():
        assert recorded[topic] == msgs, topic

    bag = read_bag(bag_path)
    assert bag.counts == {**{topic: len(msgs) for topic, msgs in messages.items()},
                          contract.TF.name: n_states}
    assert bag.types == {topic: spec[0] for topic, spec in SUITE_TOPICS.items()}
    states = bag[contract.JOINT_STATES.name]
    assert states.names == NAMES
    np.testing.assert_array_equal(states.stamp_ns, np.arange(50) * 1_000_000)
    np.testing.assert_array_equal(states.position,
                                  [m.position for m in messages[contract.JOINT_STATES.name]])
    np.testing.assert_array_equal(bag[contract.OUTPUT.name].effort,
                                  [m.effort for m in
                                   messages[contract.OUTPUT.name]])
    np.testing.assert_array_equal(bag[contract.COMMANDS.name].data,
                                  [m.data for m in messages[contract.COMMANDS.name]])
    np.testing.assert_array_equal(bag[contract.CLOCK_TOPIC.name].clock_ns, np.arange(20) * 1_000_000)
    (trajectory,) = bag[contract.TRAJECTORY.name]
    assert trajectory.stamp == 2.5 and trajectory.joint_names == NAMES
    np.testing.assert_allclose(trajectory.time_from_start, np.arange(4) + 0.25, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(trajectory.positions[2], [0.2 + j for j in range(6)])
    np.testing.assert_array_equal(trajectory.accelerations[:, 0], [0.0, -0.02, -0.04, -0.06])
    (path,) = bag[contract.PLANNED_PATH.name]
    assert path.frame_id == "base_link"
    np.testing.assert_array_equal(path.position[:, 1], [0.0, 0.1, 0.2, 0.30000000000000004, 0.4])
    assert bag[contract.ROBOT_DESCRIPTION.name] == ["<robot name='paper_arm'/>"]
    # Bag timestamps are the recorder's receive times: non-decreasing on each topic.
    assert np.all(np.diff(states.receive_time) >= 0.0)
    # /tf: one message per state, its stamp, base_link -> tool0 = fkine of its positions
    from arm_model import Robot
    from arm_bag.tf import read_tf
    robot = Robot.default()
    tf = read_tf(bag_path)
    assert [sample.stamp_ns for sample in tf] == list(states.stamp_ns)
    for sample, msg in zip(tf, messages[contract.JOINT_STATES.name]):
        np.testing.assert_allclose(sample.compose("base_link", "tool0"), robot.fkine(msg.position),
                                   rtol=0, atol=1e-9)
    node.destroy_node()


@pytest.mark.timeout(60)
def test_recorder_killed_keeps_everything_flushed(launch, ros_context, tmp_path):
    node, messages, publishers, bag_path, recorder = _recording(launch, ros_context, tmp_path)
    first = slice(0, 10)
    _publish_volatile(publishers, messages, first)
    time.sleep(1.5)  # several flush periods: all of the first batch is in the file
    _publish_volatile(publishers, messages, slice(10, None))
    recorder.signal(signal.SIGKILL)
    assert recorder.wait(5.0) == -signal.SIGKILL

    with pytest.raises(BagError, match="recover"):
        read_bag(bag_path)
    result = recover_bag(bag_path)
    assert result.recovered and result.original.is_file()
    recorded = _recorded(bag_path, messages)
    for topic, published in messages.items():
        kept = recorded.get(topic, [])
        # Everything published before the last flush is kept, in order; of the second batch,
        # sent just before the kill, a prefix may be there too (whatever was flushed).
        must = published[:1] if topic in LATCHED_TOPICS else published[first]
        assert kept[:len(must)] == must, topic
        assert kept == published[:len(kept)], topic
        assert result.counts[topic] == len(kept)
    assert recover_bag(bag_path).recovered is False  # a closed bag is left alone
    node.destroy_node()


@pytest.mark.timeout(60)
def test_a_volatile_writers_trajectory_is_recorded_and_a_latched_one_once(launch, ros_context,
                                                                         tmp_path):
    # issue 18, item 1: the recorder read the trajectory transient local only, which a volatile
    # writer (`ros2 topic pub`, any joint_trajectory_controller client) does not match
    import copy
    from trajectory_msgs.msg import JointTrajectory
    node, messages, publishers, bag_path, recorder = _recording(launch, ros_context, tmp_path)
    topic = contract.TRAJECTORY.name
    (before,) = messages[topic]  # latched, published before the recorder existed
    latched = publishers[topic]
    volatile = node.create_publisher(JointTrajectory, topic, CLI)
    _wait_matched({topic: volatile})
    deadline = time.monotonic() + 15.0
    while latched.get_subscription_count() < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert latched.get_subscription_count() == 2  # both readers: it delivers to each
    again, typed = copy.deepcopy(before), copy.deepcopy(before)
    _stamp(again.header.stamp, 3.5)
    _stamp(typed.header.stamp, 0.0)
    typed.points = typed.points[:1]
    sent = [before]
    for publisher, msg in ((latched, again), (volatile, typed), (volatile, typed)):
        publisher.publish(msg)
        sent.append(msg)
        time.sleep(0.3)  # the bag's order is the publish order, across writers too
    time.sleep(0.5)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.log_tail()
    # the volatile writer's both, the latched writer's each once
    assert _recorded(bag_path, {topic: sent})[topic] == sent
    assert read_bag(bag_path).counts[topic] == 4
    node.destroy_node()


@pytest.mark.timeout(60)
def test_sigterm_closes_the_bag_and_extra_topics_take_their_type(launch, ros_context, tmp_path):
    from std_msgs.msg import String
    node = rclpy.create_node("probe", context=ros_context)
    publisher = node.create_publisher(String, "/extra", QoSProfile(depth=100))
    bag_path = tmp_path / "bag"
    # quoted YAML: a ':' inside a flow list would not parse unquoted
    recorder = launch("recorder", parameters={
        "output": str(bag_path), "topics": f'["{contract.JOINT_STATES.name}", "/extra:std_msgs/msg/String"]'})
    assert recorder.wait_for_log("recording 2 topics", 20.0), recorder.log_tail()
    _wait_matched({"/extra": publisher})
    sent = [String(data=f"m{k}") for k in range(3)]
    for msg in sent:
        publisher.publish(msg)
    time.sleep(0.5)
    recorder.signal(signal.SIGTERM)
    assert recorder.wait(10.0) == 0, recorder.log_tail()
    assert "Traceback" not in recorder.log_tail(50)
    bag = read_bag(bag_path)
    assert bag.counts == {contract.JOINT_STATES.name: 0, "/extra": 3}
    assert bag["/extra"] == ["m0", "m1", "m2"]
    node.destroy_node()


@pytest.mark.timeout(60)
def test_states_of_another_robot_get_no_tf_and_one_warning(launch, ros_context, tmp_path):
    from sensor_msgs.msg import JointState
    node = rclpy.create_node("probe", context=ros_context)
    publisher = node.create_publisher(JointState, contract.JOINT_STATES.name, QoSProfile(depth=100))
    bag_path = tmp_path / "bag"
    recorder = launch("recorder", parameters={"output": str(bag_path)})
    assert recorder.wait_for_log("recording 10 topics", 20.0), recorder.log_tail()
    _wait_matched({contract.JOINT_STATES.name: publisher})
    for k in range(3):
        publisher.publish(JointState(name=list("abcdef"), position=[0.1 * k] * 6))
    time.sleep(0.5)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.log_tail()
    log = recorder.log_tail(50)
    assert log.count("are not the robot's") == 1, log
    bag = read_bag(bag_path)
    assert bag.counts[contract.JOINT_STATES.name] == 3 and bag.counts[contract.TF.name] == 0
    node.destroy_node()


def _one_error_line(proc) -> str:
    """The one fatal line a node says on a bad configuration (the skeleton's convention)."""
    log = proc.log_tail(50)
    assert "Traceback" not in log, log
    errors = [line for line in log.splitlines() if line.startswith(("[FATAL]", "[ERROR]"))]
    assert len(errors) == 1, log
    return errors[0]


@pytest.mark.timeout(120)
def test_bad_parameters_exit_2_with_one_line_naming_the_parameter(launch, tmp_path):
    cases = [  # (parameters, the start of what the line says after the node's name)
        ({"topics": ["joint_states"]}, "topics: 'joint_states': expected an absolute"),
        ({"topics": ["/unknown"]}, "topics: /unknown is not a topic of the suite"),
        ({"topics": '["/x:std_msgs/msg/Nope"]'}, "topics: message type std_msgs/msg/Nope"),
        ({"topics": f'["{contract.TF.name}"]'}, "topics: /tf is written from /joint_states"),
        ({"topics": '["/a b:std_msgs/msg/String"]'},
         "topics: '/a b:std_msgs/msg/String': Invalid topic name"),
        ({"topics": [""]}, "topics: expected topic names"),
        ({"flush_period": 0.0}, "flush_period: expected a number > 0, got 0.0"),
        ({"flush_period": "soon"}, "flush_period: expected a float, got 'soon'"),
        ({"robot_description_file": "nope.yaml"},
         "robot_description_file: expected an existing file, got 'nope.yaml'"),
    ]
    procs = [(launch("recorder", name=f"recorder_{i}", parameters={
        "output": str(tmp_path / f"bag{i}"), **parameters}), i, text)
        for i, (parameters, text) in enumerate(cases)]
    for proc, i, text in procs:
        assert proc.wait(30.0) == 2, proc.log_tail()
        line = _one_error_line(proc)
        assert f"[{contract.RECORDER}]: {text}" in line, (text, line)
        assert not (tmp_path / f"bag{i}").exists()  # checked before the bag is made


@pytest.mark.timeout(60)
def test_a_parameter_value_ros_cannot_parse_exits_2(launch, tmp_path):
    recorder = launch("recorder", parameters={"output": str(tmp_path / "bag"),
                                              "topics": "[/joint_states"})
    assert recorder.wait(20.0) == 2, recorder.log_tail()
    assert "cannot start ROS" in recorder.log_tail(50)
    assert not (tmp_path / "bag").exists()


@pytest.mark.timeout(60)
def test_an_existing_output_is_not_overwritten(launch, tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "mine").write_text("kept")
    recorder = launch("recorder", parameters={"output": str(tmp_path / "bag")})
    assert recorder.wait(20.0) == 2, recorder.log_tail()
    line = _one_error_line(recorder)
    assert f"[{contract.RECORDER}]: output: " in line and "exists already" in line, line
    assert (tmp_path / "bag" / "mine").read_text() == "kept"


def _call(probe, kind, service, request):
    client = probe.node.create_client(kind, f"/{contract.RECORDER}/{service}")
    assert client.wait_for_service(timeout_sec=START_TIMEOUT)
    # a node serves its parameters once it spins, and Fast DDS drops a response sent before
    # the server has matched the client's reader: ask again if no answer came
    for _ in range(4):
        future = client.call_async(request)
        if probe.spin_until(future.done, START_TIMEOUT / 4):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f"no answer from {service}")


@pytest.mark.timeout(90)
def test_parameters_are_declared_with_descriptors_and_every_one_has_a_value(launch, probe,
                                                                          tmp_path):
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
    from arm_bag.parameters import SCHEMA
    from arm_ros.params import defaults
    from arm_model import config_file
    # with the suite's parameter file, as the README's recipe starts the other nodes
    recorder = launch("recorder", params_file=config_file("gains.yaml"),
                      parameters={"output": str(tmp_path / "bag")})
    assert recorder.wait_for_log("recording 10 topics", START_TIMEOUT), recorder.log_tail()
    # ros2 param dump: every parameter of the schema is set, to its default but the one given
    names = list(_call(probe, ListParameters, "list_parameters",
                       ListParameters.Request()).result.names)
    values = _call(probe, GetParameters, "get_parameters",
                   GetParameters.Request(names=names)).values
    dumped = {name: value for name, value in zip(names, values)
              if name != "start_type_description_service"}  # rclpy's, in no schema
    expected = {**defaults(SCHEMA), "output": str(tmp_path / "bag")}
    assert set(dumped) == set(expected)
    assert list(dumped["topics"].string_array_value) == expected["topics"]
    assert dumped["topics"].string_array_value[-1] == contract.TF.name
    assert dumped["flush_period"].double_value == 0.5
    assert dumped["output"].string_value == str(tmp_path / "bag")
    assert dumped["robot_description_file"].string_value == ""
    # ros2 param describe: type, description with its unit, range, read-only
    topics, output, flush, robot = _call(
        probe, DescribeParameters, "describe_parameters", DescribeParameters.Request(
            names=["topics", "output", "flush_period", "robot_description_file"])).descriptors
    assert topics.type == T.PARAMETER_STRING_ARRAY and "/name:pkg/msg/Type" in topics.description
    assert output.type == T.PARAMETER_STRING and "must not exist" in output.description
    assert flush.type == T.PARAMETER_DOUBLE and flush.description.endswith("[s]")
    assert flush.additional_constraints == "in (0, inf]"
    assert robot.type == T.PARAMETER_STRING and "config/robot.yaml" in robot.description
    assert all(d.read_only for d in (topics, output, flush, robot))
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.log_tail()


@pytest.mark.timeout(60)
def test_a_relative_robot_file_in_config_and_in_the_working_directory_is_config_s(
        launch, probe, tmp_path, monkeypatch):
    """The suite's one file rule (arm_model.paths): a relative name is taken in config/ if the
    file is there, before the working directory."""
    import yaml
    from sensor_msgs.msg import JointState
    from arm_model import Robot, config_file
    from arm_bag.tf import read_tf
    name = "robot_friction.yaml"
    shipped = Robot.from_yaml(config_file(name))
    data = yaml.safe_load(config_file(name).read_text())
    data["joints"][0]["dh"]["d"] += 0.3  # the working directory's arm: its base 0.3 m taller
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    (cwd / name).write_text(yaml.safe_dump(data))
    other = Robot.from_yaml(cwd / name)
    monkeypatch.chdir(cwd)  # the recorder's working directory
    bag_path = tmp_path / "bag"
    recorder = launch("recorder", parameters={"output": str(bag_path),
                                              "robot_description_file": name})
    assert recorder.wait_for_log("recording 10 topics", START_TIMEOUT), recorder.log_tail()
    publisher = probe.node.create_publisher(JointState, contract.JOINT_STATES.name,
                                            QoSProfile(depth=100))
    _wait_matched({contract.JOINT_STATES.name: publisher})
    q = [0.3, -0.4, 0.5, 0.2, -0.6, 0.7]
    publisher.publish(JointState(name=shipped.joint_names, position=q))
    time.sleep(0.5)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(10.0) == 0, recorder.log_tail()
    (sample,) = read_tf(bag_path)
    np.testing.assert_allclose(sample.compose("base_link", "tool0"), shipped.fkine(q),
                               rtol=0, atol=1e-9)
    assert abs(other.fkine(q)[2, 3] - shipped.fkine(q)[2, 3]) > 0.29  # the test tells them apart


def test_a_run_gives_the_recorder_its_section_of_the_parameter_file(tmp_path):
    """``arm-motion run --gains FILE``: the file's arm_recorder values reach the recorder (the
    run's parameters.yaml, which it is started with), with the run's bag and the plant's robot;
    a bad one is refused before any node starts, naming the file, the section and the key."""
    import yaml
    from arm_model import config_file
    from arm_motion import orchestrator
    gains = yaml.safe_load(config_file("gains.yaml").read_text())
    section = gains[contract.RECORDER]["ros__parameters"]
    section["flush_period"] = 0.125
    path = tmp_path / "gains.yaml"
    path.write_text(yaml.safe_dump(gains))
    options = orchestrator.RunOptions(scenario="step", gains=str(path), out=str(tmp_path / "run"),
                                      robot="robot_friction.yaml")
    prepared = orchestrator.prepare(options)
    orchestrator.write_parameters(prepared, tmp_path / "parameters.yaml")
    written = yaml.safe_load((tmp_path / "parameters.yaml").read_text())
    recorder = written[contract.RECORDER]["ros__parameters"]
    assert recorder["flush_period"] == 0.125 and recorder["topics"] == section["topics"]
    assert recorder["output"] == str(tmp_path / "run" / "bag")
    assert recorder["robot_description_file"] == str(config_file("robot_friction.yaml"))
    section["flush_period"] = 0.0
    path.write_text(yaml.safe_dump(gains))
    with pytest.raises(ValueError, match=r"gains.yaml: arm_recorder.ros__parameters."
                                         r"flush_period: expected a number > 0, got 0.0"):
        orchestrator.prepare(options)
