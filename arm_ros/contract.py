"""The suite's topics, written once: name, message type, QoS, who publishes and who reads.

ROS-free (plain data), so the bag reader and the tests use the same table as the nodes;
``arm_ros.qos`` turns a QoS kind into an rclpy profile. A change of name or depth is one line
here. The README's topic table is checked against this one (test/test_architecture.py).
"""
from __future__ import annotations

from dataclasses import dataclass

# Node names of the suite.
SIMULATOR = "arm_simulator"
CONTROLLER = "arm_controller"
PLANNER = "arm_planner"
RECORDER = "arm_recorder"
NODES = (PLANNER, CONTROLLER, SIMULATOR, RECORDER)  # every node, each with a parameter schema
USER = "you"  # a topic the suite reads and a user (or a test) publishes


@dataclass(frozen=True)
class QosKind:
    """How a topic's samples travel.

    reliable: reliable (else best effort); latched: transient local durability (a late reader
    still gets the last sample); writer_depth / reader_depth: KEEP_LAST history depths;
    any_writer (latched kinds): readers take volatile writers' samples too (see LATCHED_ANY).
    """

    name: str
    reliable: bool
    latched: bool
    writer_depth: int
    reader_depth: int
    any_writer: bool = False


# stream: a reliable writer keeping only the last sample would drop what a slower reader (a
# recorder) has not acknowledged yet when the lockstep loop bursts ahead: it keeps ~1 s at
# 1 kHz; the loop partner reads only the newest sample.
STREAM = QosKind("stream", reliable=True, latched=False, writer_depth=1000, reader_depth=1)
LATCHED = QosKind("latched", reliable=True, latched=True, writer_depth=1, reader_depth=1)
# latched_any: written as latched (a controller or recorder that starts after the planner still
# gets its trajectory), but read from volatile writers too: joint_trajectory_controller reads
# its topic with the default profile (reliable, volatile), so each of its clients (ros2 topic
# pub, rqt_joint_trajectory_controller, scripts) publishes volatile, which a transient-local
# reader does not match. A reader subscribes twice, transient local (the latched sample) and
# volatile (every writer, no history), and takes a sample both deliver once: by its source
# timestamp and publication sequence number (``arm_ros.subscribe``).
LATCHED_ANY = QosKind("latched_any", reliable=True, latched=True, writer_depth=1,
                      reader_depth=1, any_writer=True)
# clock: best effort, depth 1, as rclcpp's ClockQoS and rclpy's time source
CLOCK = QosKind("clock", reliable=False, latched=False, writer_depth=1, reader_depth=1)
REQUEST = QosKind("request", reliable=True, latched=False, writer_depth=10, reader_depth=10)
QOS_KINDS = {kind.name: kind for kind in (STREAM, LATCHED, LATCHED_ANY, CLOCK, REQUEST)}


@dataclass(frozen=True)
class Topic:
    """One topic: ``type`` is the ROS 2 interface name (pkg/msg/Type), ``publisher`` the node
    that publishes it (USER: you do), ``readers`` the suite's nodes that subscribe."""

    name: str
    type: str
    qos: QosKind
    publisher: str
    readers: tuple[str, ...]
    meaning: str

    @property
    def package(self) -> str:
        return self.type.split("/")[0]

    @property
    def short_type(self) -> str:
        """pkg/Type, as the README and ``ros2 topic info`` without -v write it."""
        package, _, name = self.type.split("/")
        return f"{package}/{name}"


JOINT_STATES = Topic(
    "/joint_states", "sensor_msgs/msg/JointState", STREAM, SIMULATOR,
    (CONTROLLER, PLANNER, RECORDER),
    "position rad, velocity rad/s, effort = torque applied over the period that just ended, "
    "N m; stamped with sim time. The planner subscribes only while a replan waits for the "
    "state it plans from")
CLOCK_TOPIC = Topic(
    "/clock", "rosgraph_msgs/msg/Clock", CLOCK, SIMULATOR, (CONTROLLER, PLANNER, RECORDER),
    "sim time of the latest state (published only while someone reads it): the clock of every "
    "node run with use_sim_time true (rclpy's time source reads it), as in a run and the launch")
COMMANDS = Topic(
    "/effort_controller/commands", "std_msgs/msg/Float64MultiArray", STREAM, CONTROLLER,
    (SIMULATOR, RECORDER), "N m, one torque per joint in the controller's `joints` order")
TRAJECTORY = Topic(
    "/arm_controller/joint_trajectory", "trajectory_msgs/msg/JointTrajectory", LATCHED_ANY,
    PLANNER, (CONTROLLER, RECORDER),
    "positions, velocities, accelerations per knot; header.stamp = sim time of its time zero, "
    "0 = start now (as joint_trajectory_controller). Yours too, from a latched or a volatile "
    "writer (`ros2 topic pub`, rqt_joint_trajectory_controller)")
REFERENCE = Topic(
    "/arm_controller/controller_state/reference", "sensor_msgs/msg/JointState", STREAM,
    CONTROLLER, (RECORDER,),
    "position q_d, velocity qd_d, effort = qdd_d in rad/s^2 (an acceleration in the effort "
    "field)")
ERROR = Topic(
    "/arm_controller/controller_state/error", "sensor_msgs/msg/JointState", STREAM, CONTROLLER,
    (RECORDER,), "position e = q_d - q, velocity de")
OUTPUT = Topic(
    "/arm_controller/controller_state/output", "sensor_msgs/msg/JointState", STREAM, CONTROLLER,
    (RECORDER,), "effort = commanded torque after saturation")
PLANNED_PATH = Topic(
    "/arm_planner/planned_path", "nav_msgs/msg/Path", LATCHED, PLANNER, (RECORDER,),
    "flange pose of every knot, frame base_link")
CARTESIAN_PATH = Topic(
    "/arm_planner/cartesian_path", "nav_msgs/msg/Path", REQUEST, USER, (PLANNER,),
    "flange poses to replan from the current state; each pose's stamp = its time from start")
ROBOT_DESCRIPTION = Topic(
    "/robot_description", "std_msgs/msg/String", LATCHED, SIMULATOR, (RECORDER,),
    "the URDF of `arm-motion urdf` for the plant's description")

# In the bag the recorder writes it itself, from each /joint_states sample it records; on the
# wire only the simulator's publish_tf puts it, where tf2_msgs is installed (the recorder never
# subscribes to it).
TF = Topic(
    "/tf", "tf2_msgs/msg/TFMessage", STREAM, RECORDER, (),
    "one transform per URDF joint (base_link .. tool0, the fixed flange included) for every "
    "/joint_states sample, stamped with its sim time, as robot_state_publisher would publish; "
    "live from the simulator where tf2_msgs is installed (publish_tf)")

TOPICS: tuple[Topic, ...] = (JOINT_STATES, CLOCK_TOPIC, COMMANDS, TRAJECTORY, REFERENCE, ERROR,
                             OUTPUT, PLANNED_PATH, CARTESIAN_PATH, ROBOT_DESCRIPTION, TF)
BY_NAME: dict[str, Topic] = {topic.name: topic for topic in TOPICS}
# what the recorder takes by default: everything the suite's nodes publish
RECORDED: tuple[Topic, ...] = tuple(t for t in TOPICS if t.publisher != USER)
CONTROLLER_STATE = (REFERENCE, ERROR, OUTPUT)


def topic(name: str) -> Topic:
    """The suite's topic of this name; KeyError naming the known ones."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"{name} is not a topic of the suite ({', '.join(BY_NAME)})") from None
