"""ROS 2 node ``arm_planner``: plans the scenario, publishes it, and serves Cartesian replans.

A thin adapter over the ROS-free core (parameters -> Scenario and Robot, messages -> arrays,
JointTrajectory -> message); all planning happens in ``arm_planner.planner``.

Parameters
  scenario_file (string)         path (absolute, or relative to config/) or bare name (``step``);
                                 "" = no initial plan, serve replans only
  spline (string)                clamped | natural
  points_per_segment (int)       via-point steps per Cartesian segment (>= 1)
  robot_description_file (str)   robot YAML (absolute or relative to config/); "" = default arm
  start_delay (double, s)        sim time of the initial trajectory's time zero (its stamp)
  replan_lead (double, s)        a replan starts this long after the /joint_states stamp it uses
  state_timeout (double, s)      a replan waits this long for a /joint_states message
  wait_for_readers (string[])    publish the scenario only once these nodes read the
                                 trajectory and the planned path ([] = at once; a run sets
                                 [arm_recorder], which must miss nothing)

Topics
  publishes /arm_controller/joint_trajectory (trajectory_msgs/JointTrajectory, reliable,
    transient local, depth 1): positions rad, velocities rad/s, accelerations rad/s^2 at every
    knot; header.stamp = absolute sim time of the trajectory's time zero
  publishes /arm_planner/planned_path (nav_msgs/Path, frame base_link, transient local):
    fkine of every knot; header.stamp as the trajectory's, each pose's stamp = time from start
  subscribes /arm_planner/cartesian_path (nav_msgs/Path, frame base_link or ""): flange poses,
    each PoseStamped's stamp = its time from the start; planned from the current joint state
  subscribes /joint_states (sensor_msgs/JointState, best effort) only while a replan waits:
    the first message after the path gives the current state and sim time

A replan starts from the current joint positions at rest (clamped: zero velocity); if the first
pose has t > 0 the arm moves there in joint space, if t = 0 it must be the current flange pose.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from arm_model import Robot, config_dir
from arm_ros.nodeutil import (StartupError, declare, reader_names, unmatched_readers,
                                 use_fastdds_profile)
from arm_planner.cartesian import CartesianPath
from arm_planner.errors import PathError, PlanningError, ScenarioError
from arm_planner.planner import make_plan, plan_from_state
from arm_planner.scenario import LimitOptions, load_scenario
from arm_planner.spline import SPLINE_TYPES

NODE_NAME = "arm_planner"
TRAJECTORY_TOPIC = "/arm_controller/joint_trajectory"
PLANNED_PATH_TOPIC = "/arm_planner/planned_path"
CARTESIAN_PATH_TOPIC = "/arm_planner/cartesian_path"
JOINT_STATES_TOPIC = "/joint_states"
FRAME = "base_link"
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Best effort matches a reliable or a best-effort /joint_states publisher; only the latest counts.
STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
REQUEST_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Above this joint speed the arm is not at rest when a replan (which starts at rest) begins.
MOVING_RAD_S = 0.05
# A quaternion from a message is normalised if its norm is this close to 1, else rejected.
QUATERNION_NORM_TOLERANCE = 1e-3


PARAMETERS = (  # name, default (its type is the expected one), description
    ("scenario_file", "scenarios/pick_place.yaml",
     "scenario YAML: absolute, relative to config/, or a bare name; '' = none"),
    ("spline", "clamped", "clamped (zero end velocities) or natural (zero end accelerations)"),
    ("points_per_segment", 10, "via-point steps per Cartesian segment, >= 1"),
    ("robot_description_file", "", "robot YAML, absolute or relative to config/; '' = default"),
    ("start_delay", 0.0, "s, sim time of the initial trajectory's time zero"),
    ("replan_lead", 0.1, "s, a replan starts this long after the latest /joint_states stamp"),
    ("state_timeout", 1.0, "s, a replan waits this long for /joint_states, then is rejected"),
)
READERS_DESCRIPTION = "publish the scenario once these nodes read the trajectory and the path"


_KIND_NAMES = {str: "a string", int: "an integer", float: "a number"}


def stamp_seconds(stamp) -> float:
    """A builtin_interfaces Time (or a header stamp) in s."""
    return stamp.sec + stamp.nanosec * 1e-9


def time_msg(seconds: float) -> Time:
    """builtin_interfaces/Time of ``seconds`` >= 0, rounded to the nanosecond."""
    total = int(round(seconds * 1e9))
    return Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


def duration_msg(seconds: float) -> Duration:
    """builtin_interfaces/Duration of ``seconds`` >= 0, rounded to the nanosecond."""
    total = int(round(seconds * 1e9))
    return Duration(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


def trajectory_msg(trajectory, stamp: float) -> JointTrajectoryMsg:
    """A JointTrajectory message of the core's trajectory, time zero at sim time ``stamp`` s."""
    msg = JointTrajectoryMsg()
    msg.header.stamp = time_msg(stamp)
    msg.joint_names = list(trajectory.joint_names)
    for k, t in enumerate(trajectory.times):
        msg.points.append(JointTrajectoryPoint(
            positions=trajectory.positions[k].tolist(),
            velocities=trajectory.velocities[k].tolist(),
            accelerations=trajectory.accelerations[k].tolist(),
            time_from_start=duration_msg(float(t))))
    return msg


def path_msg(robot, trajectory, stamp: float) -> PathMsg:
    """The flange pose (fkine) of every knot, frame base_link; pose stamps = time from start."""
    msg = PathMsg()
    msg.header.frame_id = FRAME
    msg.header.stamp = time_msg(stamp)
    for t, q in zip(trajectory.times, trajectory.positions):
        pose = robot.fkine(q)
        x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
        item = PoseStamped()
        item.header.frame_id = FRAME
        item.header.stamp = time_msg(float(t))
        item.pose.position.x, item.pose.position.y, item.pose.position.z = pose[:3, 3].tolist()
        item.pose.orientation.x, item.pose.orientation.y = float(x), float(y)
        item.pose.orientation.z, item.pose.orientation.w = float(z), float(w)
        msg.poses.append(item)
    return msg


def cartesian_path_from_msg(msg: PathMsg) -> CartesianPath:
    """The message's poses as a CartesianPath; PathError naming the pose and the reason."""
    if msg.header.frame_id not in ("", FRAME):
        raise PathError(f"header.frame_id: expected '{FRAME}', got '{msg.header.frame_id}'")
    if not msg.poses:
        raise PathError("poses: expected at least one pose, got none")
    times, positions, quaternions = [], [], []
    for i, item in enumerate(msg.poses):
        if item.header.frame_id not in ("", FRAME):
            raise PathError(f"poses[{i}].header.frame_id: expected '{FRAME}', "
                            f"got '{item.header.frame_id}'")
        p, o = item.pose.position, item.pose.orientation
        quaternion = np.array([o.x, o.y, o.z, o.w])
        norm = float(np.linalg.norm(quaternion))
        if not math.isfinite(norm) or abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise PathError(f"poses[{i}].pose.orientation: expected a unit quaternion (norm 1 +- "
                            f"{QUATERNION_NORM_TOLERANCE:g}), got {quaternion.tolist()}")
        times.append(stamp_seconds(item.header.stamp))
        positions.append([p.x, p.y, p.z])
        quaternions.append(quaternion / norm)
    return CartesianPath(np.array(times), np.array(positions), Rotation.from_quat(quaternions))


def _config_path(text: str) -> Path:
    """An absolute path as given; a relative one against config/, then the working directory."""
    path = Path(text).expanduser()
    if path.is_absolute() or (config_dir() / path).is_file() or not path.is_file():
        return path if path.is_absolute() else config_dir() / path
    return path


class PlannerNode(Node):
    """The ``arm_planner`` node (see the module docstring for parameters and topics).

    Raises StartupError from the constructor when a parameter, the robot description or
    the scenario is invalid or the scenario cannot be planned.
    """

    def __init__(self):
        super().__init__(NODE_NAME)
        for name, default, description in PARAMETERS:
            # Dynamic typing so a wrongly typed value reaches _read_parameters' named error.
            self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                      dynamic_typing=True))
        self.wait_for_readers = reader_names(
            declare(self, "wait_for_readers", [], READERS_DESCRIPTION, empty="string"),
            "parameter wait_for_readers")
        self._read_parameters()
        self.trajectory_pub = self.create_publisher(JointTrajectoryMsg, TRAJECTORY_TOPIC, LATCHED)
        self.path_pub = self.create_publisher(PathMsg, PLANNED_PATH_TOPIC, LATCHED)
        # /joint_states comes at the simulator's rate (1 kHz): a standing subscription would
        # cost a quarter of a core in rclpy callbacks, so the node subscribes only while a
        # replan waits for the current state.
        self.pending: CartesianPath | None = None
        self.state_sub = None
        self.state_timer = None
        self.create_subscription(PathMsg, CARTESIAN_PATH_TOPIC, self._on_path, REQUEST_QOS)
        if self.scenario is not None:
            self._plan_scenario()
        else:
            self.get_logger().info("no scenario_file: waiting for paths on "
                                   f"{CARTESIAN_PATH_TOPIC}")

    # -- start-up -----------------------------------------------------------
    def _read_parameters(self):
        value = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}
        for name, default, _ in PARAMETERS:
            kind = type(default)
            v = value[name]
            if kind is float and isinstance(v, int) and not isinstance(v, bool):
                v = value[name] = float(v)
            if not isinstance(v, kind) or isinstance(v, bool):
                raise StartupError(f"parameter {name}: expected {_KIND_NAMES[kind]}, got {v!r}")
        if value["spline"] not in SPLINE_TYPES:
            raise StartupError(f"parameter spline: expected one of {list(SPLINE_TYPES)}, "
                               f"got {value['spline']!r}")
        if value["points_per_segment"] < 1:
            raise StartupError(f"parameter points_per_segment: expected an integer >= 1, "
                               f"got {value['points_per_segment']}")
        for name in ("start_delay", "replan_lead"):
            if not math.isfinite(value[name]) or value[name] < 0.0:
                raise StartupError(f"parameter {name}: expected a time >= 0 s, "
                                   f"got {value[name]!r}")
        if not math.isfinite(value["state_timeout"]) or value["state_timeout"] <= 0.0:
            raise StartupError(f"parameter state_timeout: expected a time > 0 s, "
                               f"got {value['state_timeout']!r}")
        self.state_timeout = value["state_timeout"]
        self.spline = value["spline"]
        self.points_per_segment = value["points_per_segment"]
        self.start_delay = value["start_delay"]
        self.replan_lead = value["replan_lead"]
        try:
            description = value["robot_description_file"]
            self.robot = Robot.from_yaml(_config_path(description)) if description else \
                Robot.default()
            self.scenario = load_scenario(value["scenario_file"], self.robot) \
                if value["scenario_file"] else None
        except (ScenarioError, ValueError) as exc:
            raise StartupError(str(exc)) from None

    def _plan_scenario(self):
        """Plan the scenario and publish it with time zero at sim time start_delay."""
        try:
            result = make_plan(self.scenario, self.robot, self.spline, self.points_per_segment)
        except PlanningError as exc:
            raise StartupError(f"scenario cannot be planned: {exc}") from None
        # latched, but a reader discovered after this node has gone would miss it: publish
        # once every reader is matched (a run's recorder), checked every 20 ms
        self.ready_timer = None
        if not self._publish_when_matched(result):
            self.ready_timer = self.create_timer(0.02, lambda: self._publish_when_matched(result))

    def _publish_when_matched(self, result) -> bool:
        if any(unmatched_readers(self, pub.topic_name, self.wait_for_readers)
               for pub in (self.trajectory_pub, self.path_pub)):
            return False
        if self.ready_timer is not None:
            self.destroy_timer(self.ready_timer)
            self.ready_timer = None
        self._publish(result.trajectory, self.start_delay)
        scaled = f", slowed {result.time_scale:.4g}x to fit the limits" \
            if result.time_scale > 1.0 else ""
        self.get_logger().info(
            f"published scenario '{self.scenario.name}' ({self.scenario.kind}): "
            f"{len(result.trajectory.times)} points, {self.spline} spline, "
            f"{result.trajectory.duration:.6g} s, stamp {self.start_delay:.6g} s{scaled}")
        return True

    # -- run time -----------------------------------------------------------
    def _on_path(self, msg: PathMsg):
        """A replan request: validate it now, plan it when the next /joint_states arrives."""
        try:
            path = cartesian_path_from_msg(msg)
        except PathError as exc:
            self._reject(exc)
            return
        if self.pending is not None:
            self.get_logger().warning(f"{CARTESIAN_PATH_TOPIC}: a newer path replaces the one "
                                      f"waiting for {JOINT_STATES_TOPIC}")
        self.pending = path
        if self.state_sub is None:
            self.state_sub = self.create_subscription(JointState, JOINT_STATES_TOPIC,
                                                      self._on_state, STATE_QOS)
            self.state_timer = self.create_timer(self.state_timeout, self._on_state_timeout)

    def _on_state(self, msg: JointState):
        """The state a waiting replan starts from: plan, publish (or reject), stop listening."""
        path, self.pending = self.pending, None
        self._stop_waiting()
        if path is None:
            return
        try:
            q_now, now = self._joint_state(msg)
            limits = self.scenario.limits if self.scenario is not None else LimitOptions()
            profile = self.scenario.profile if self.scenario is not None else "linear"
            trajectory, factor = plan_from_state(self.robot, path, q_now, self.spline,
                                                 self.points_per_segment, limits, profile)
        except (PathError, PlanningError) as exc:
            self._reject(exc)
            return
        stamp = now + self.replan_lead
        self._publish(trajectory, stamp)
        speed = np.abs(np.asarray(msg.velocity, dtype=float)) if len(msg.velocity) else None
        if speed is not None and np.all(np.isfinite(speed)) and speed.max() > MOVING_RAD_S:
            self.get_logger().warning(
                f"the arm moves at up to {speed.max():.3g} rad/s: the replan starts at rest "
                f"from the measured position, so the reference steps in velocity")
        scaled = f", slowed {factor:.4g}x to fit the limits" if factor > 1.0 else ""
        self.get_logger().info(f"replanned {len(path)} poses: {len(trajectory.times)} points, "
                               f"{trajectory.duration:.6g} s, stamp {stamp:.9g} s{scaled}")

    def _on_state_timeout(self):
        self.pending = None
        self._stop_waiting()
        self._reject(PathError(f"no {JOINT_STATES_TOPIC} within {self.state_timeout:g} s: the "
                               f"current joint state is unknown"))

    def _stop_waiting(self):
        if self.state_timer is not None:
            self.destroy_timer(self.state_timer)
            self.state_timer = None
        if self.state_sub is not None:
            self.destroy_subscription(self.state_sub)
            self.state_sub = None

    def _reject(self, reason: Exception):
        self.get_logger().error(f"{CARTESIAN_PATH_TOPIC} rejected: {reason}; nothing published")

    def _joint_state(self, msg: JointState) -> tuple[np.ndarray, float]:
        """(n,) rad in the robot's joint order and the state's stamp s; PathError if unusable."""
        if len(msg.position) != len(msg.name):
            raise PathError(f"{JOINT_STATES_TOPIC}: {len(msg.name)} names but "
                            f"{len(msg.position)} positions")
        positions = dict(zip(msg.name, msg.position))
        missing = [name for name in self.robot.joint_names if name not in positions]
        if missing:
            raise PathError(f"{JOINT_STATES_TOPIC}: no position for joint '{missing[0]}'")
        q = np.array([positions[name] for name in self.robot.joint_names])
        if not np.all(np.isfinite(q)):
            raise PathError(f"{JOINT_STATES_TOPIC}: non-finite joint positions {q.tolist()}")
        return q, stamp_seconds(msg.header.stamp)

    def _publish(self, trajectory, stamp: float):
        self.trajectory_pub.publish(trajectory_msg(trajectory, stamp))
        self.path_pub.publish(path_msg(self.robot, trajectory, stamp))


def main(args=None) -> int:
    """Console script ``planner``: 0 after SIGINT/SIGTERM, 1 on a start-up error."""
    use_fastdds_profile()
    rclpy.init(args=args)  # installs SIGINT and SIGTERM handlers that end spin()
    node = None
    code = 0
    try:
        node = PlannerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        logger = node.get_logger() if node is not None else get_logger(NODE_NAME)
        logger.error(str(exc))
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
