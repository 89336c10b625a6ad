"""The node tests' probe: the test's own ROS node, publishing the nodes' inputs and recording
their outputs (every message kept), and the nodes' parameter services as ``ros2 param`` calls
them."""
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,  # noqa: E402
                                SetParameters)
from rclpy.experimental import EventsExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from arm_ros import contract  # noqa: E402
from arm_ros.qos import reader_qos, writer_qos  # noqa: E402

LATCHED = writer_qos(contract.LATCHED)
# deep reader queues so the probe keeps what the writers send while it is busy
RECORD = reader_qos(contract.STREAM, depth=4000)
RELIABLE = reader_qos(contract.STREAM)
# what `ros2 topic pub` offers by default, as every joint_trajectory_controller client does:
# reliable, volatile
CLI = RELIABLE
START_TIMEOUT = 30.0   # s: rclpy, numpy and the cached numba code load on a busy 2-core machine
NAMES = [f"joint{i}" for i in range(1, 7)]


class Probe:
    def __init__(self, context):
        self.node = rclpy.create_node("probe", context=context)
        # the events executor keeps up with a 1-2 kHz lockstep loop; the single-threaded
        # one drops most of its states on a busy machine
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self.records: dict[str, list] = {}
        self.publishers = {}

    def record(self, topic, kind, qos=RECORD):
        store = self.records.setdefault(topic, [])
        self.node.create_subscription(kind, topic, store.append, qos)
        return store

    def publisher(self, topic, kind, qos=RELIABLE):
        if topic not in self.publishers:
            self.publishers[topic] = self.node.create_publisher(kind, topic, qos)
        return self.publishers[topic]

    def spin_until(self, condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_stamp(self, store, t_ns: int, timeout: float = 10.0) -> bool:
        """Spin until a message stamped ``t_ns`` is in ``store`` (the last one of a run)."""
        return self.spin_until(lambda: any(stamp_ns(m) == t_ns for m in store), timeout)

    def matched(self, topic) -> bool:
        return self.publishers[topic].get_subscription_count() > 0

    # -- message builders -------------------------------------------------
    @staticmethod
    def joint_state(t_ns, q, qd, names=NAMES, effort=()):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
        msg.name = list(names)
        msg.position = [float(x) for x in q]
        msg.velocity = [float(x) for x in qd]
        msg.effort = [float(x) for x in effort]
        return msg

    @staticmethod
    def trajectory(times, positions, names=NAMES, velocities=None, stamp_ns=0):
        msg = JointTrajectory()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        msg.joint_names = list(names)
        for k, t in enumerate(times):
            point = JointTrajectoryPoint()
            t_ns = int(round(t * 1e9))
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(t_ns, 1_000_000_000)
            point.positions = [float(x) for x in positions[k]]
            if velocities is not None:
                point.velocities = [float(x) for x in velocities[k]]
            msg.points.append(point)
        return msg

    @staticmethod
    def command(values):
        msg = Float64MultiArray()
        msg.data = [float(x) for x in values]
        return msg

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


T = ParameterType
_FIELDS = {T.PARAMETER_BOOL: "bool_value", T.PARAMETER_INTEGER: "integer_value",
           T.PARAMETER_DOUBLE: "double_value", T.PARAMETER_STRING: "string_value",
           T.PARAMETER_DOUBLE_ARRAY: "double_array_value",
           T.PARAMETER_STRING_ARRAY: "string_array_value"}


class ParameterService:
    """The parameter services of one node, called as the ros2 param verbs call them."""

    def __init__(self, probe, node):
        self.probe = probe
        self.node = node
        self.clients = {kind: probe.node.create_client(kind, f"/{node}/{name}") for kind, name in (
            (ListParameters, "list_parameters"), (GetParameters, "get_parameters"),
            (DescribeParameters, "describe_parameters"), (SetParameters, "set_parameters"))}
        for client in self.clients.values():
            assert client.wait_for_service(timeout_sec=START_TIMEOUT), node

    def _call(self, kind, request):
        """As ros2 param does it, once more when no answer came: a node serves its parameters
        once it spins, after its start-up, and Fast DDS drops a response sent before the
        server has matched the client's response reader ("failed to send response")."""
        for _ in range(4):
            future = self.clients[kind].call_async(request)
            if self.probe.spin_until(future.done, START_TIMEOUT / 4):
                return future.result()
            self.clients[kind].remove_pending_request(future)
        raise AssertionError(f"{self.node}: no answer to {kind.__name__} in {START_TIMEOUT} s")

    def dump(self) -> dict:
        """{name: value} as ``ros2 param dump`` builds it (list, then get of every name)."""
        names = list(self._call(ListParameters, ListParameters.Request()).result.names)
        values = self._call(GetParameters, GetParameters.Request(names=names)).values
        out = {}
        for name, value in zip(names, values):
            assert value.type != T.PARAMETER_NOT_SET, f"{self.node}: {name} is not set"
            field = getattr(value, _FIELDS[value.type])
            out[name] = list(field) if isinstance(field, (list, tuple)) or hasattr(
                field, "tolist") else field
        return {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in out.items()}

    def describe(self, names):
        return self._call(DescribeParameters, DescribeParameters.Request(names=names)).descriptors

    def set(self, name, kind, value):
        parameter = Parameter(name=name, value=ParameterValue(type=kind,
                                                              **{_FIELDS[kind]: value}))
        (result,) = self._call(SetParameters,
                               SetParameters.Request(parameters=[parameter])).results
        return result


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def assert_clean_exit(proc, timeout=10.0):
    """The process ends by itself (or after SIGINT from the fixture) with 0 and no traceback."""
    code = proc.wait(timeout)
    assert code == 0, f"{proc.name} exit {code}:\n{proc.log_tail(30)}"
    assert "Traceback" not in proc.log_path.read_text(), proc.log_tail(40)


def log_text(proc) -> str:
    return proc.log_path.read_text(errors="replace")


def effort_limited_description(tmp_path, limits):
    """The default robot description with these effort limits (N m, one per joint), as a file."""
    import yaml
    from arm_model import config_file
    data = yaml.safe_load(config_file("robot.yaml").read_text())
    for joint, limit in zip(data["joints"], limits, strict=True):
        joint["limits"]["effort"] = limit
    path = tmp_path / "limited.yaml"
    path.write_text(yaml.safe_dump(data))
    return path
