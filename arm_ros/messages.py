"""The suite's messages to and from plain arrays (SI units, radians), checked at the boundary as
joint_trajectory_controller checks its inputs: each rejection a MessageError naming the field.
Knows no core type: the nodes turn the arrays into their cores' objects."""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from scipy.spatial.transform import Rotation
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

FRAME = "base_link"
# A quaternion from a message is normalised if its norm is this close to 1, else rejected.
QUATERNION_NORM_TOLERANCE = 1e-3


def counted(count: int, noun: str) -> str:
    """'1 point', '3 points': a count of a noun in a log line."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


class MessageError(ValueError):
    """A message is malformed; the text names the field and what was expected."""


def seconds(stamp) -> float:
    """A builtin_interfaces Time or Duration in s; nanosec / 1e9 is correctly rounded, so
    every node reads the same float from the same stamp."""
    return stamp.sec + stamp.nanosec / 1e9


def time_msg(seconds_: float) -> Time:
    """builtin_interfaces/Time of ``seconds_`` >= 0, rounded to the nanosecond."""
    sec, nanosec = divmod(int(round(seconds_ * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def duration_msg(seconds_: float) -> Duration:
    """builtin_interfaces/Duration of ``seconds_`` >= 0, rounded to the nanosecond."""
    sec, nanosec = divmod(int(round(seconds_ * 1e9)), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


def joint_order(names, model: list[str]) -> np.ndarray | str:
    """Indices that put a message's per-joint arrays (named ``names``) in the model's order, or
    the reason they cannot: a duplicated, unknown or missing joint."""
    key = tuple(names)
    if len(set(key)) != len(key):
        return f"name: duplicated joint {sorted({x for x in key if key.count(x) > 1})[0]!r}"
    unknown = [x for x in key if x not in model]
    if unknown:
        return f"name: unknown joint {unknown[0]!r}, expected {model}"
    missing = [x for x in model if x not in key]
    if missing:
        return f"name: missing joint {missing[0]!r}, expected {model}"
    return np.array([key.index(x) for x in model], dtype=np.intp)


def trajectory_arrays(msg) -> tuple[list[str], list[float], dict, float]:
    """(joint names, knot times s, {positions, velocities, accelerations: (m, n) or None},
    header stamp s) of a trajectory_msgs/JointTrajectory. Velocities and accelerations count
    only when every point has them; MessageError naming the field otherwise."""
    names = list(msg.joint_names)
    n = len(names)
    points = msg.points
    if not points:
        raise MessageError("points: expected at least one point, got none")
    times = [seconds(p.time_from_start) for p in points]
    arrays = {}
    for field in ("positions", "velocities", "accelerations"):
        lengths = [len(getattr(p, field)) for p in points]
        if field != "positions" and all(x == 0 for x in lengths):
            arrays[field] = None
            continue
        for i, length in enumerate(lengths):
            if length != n:
                extra = "" if field == "positions" else ", or none in every point"
                raise MessageError(f"points[{i}].{field}: expected {n} values (one per joint "
                                   f"name{extra}), got {length}")
        arrays[field] = np.array([getattr(p, field) for p in points], dtype=float)
    return names, times, arrays, seconds(msg.header.stamp)


def trajectory_msg(joint_names, times, positions, velocities, accelerations,
                   stamp: float) -> JointTrajectory:
    """A JointTrajectory of knots at ``times`` s (rows rad, rad/s, rad/s^2), time zero at sim
    time ``stamp`` s."""
    msg = JointTrajectory(joint_names=list(joint_names))
    msg.header.stamp = time_msg(stamp)
    for k, t in enumerate(times):
        msg.points.append(JointTrajectoryPoint(
            positions=positions[k].tolist(), velocities=velocities[k].tolist(),
            accelerations=accelerations[k].tolist(), time_from_start=duration_msg(float(t))))
    return msg


def path_msg(times, poses, stamp: float) -> Path:
    """A nav_msgs/Path of 4x4 ``poses`` (base frame) at ``times`` s from ``stamp`` s; each
    pose's stamp is its time from start."""
    msg = Path()
    msg.header.frame_id = FRAME
    msg.header.stamp = time_msg(stamp)
    for t, pose in zip(times, poses):
        x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
        item = PoseStamped()
        item.header.frame_id = FRAME
        item.header.stamp = time_msg(float(t))
        item.pose.position.x, item.pose.position.y, item.pose.position.z = pose[:3, 3].tolist()
        item.pose.orientation.x, item.pose.orientation.y = float(x), float(y)
        item.pose.orientation.z, item.pose.orientation.w = float(z), float(w)
        msg.poses.append(item)
    return msg


def path_arrays(msg) -> tuple[np.ndarray, np.ndarray, Rotation]:
    """(times (P,) s from start, positions (P, 3) m, orientations) of a nav_msgs/Path in the
    base frame (frame base_link or ""); MessageError naming the pose and the reason."""
    if msg.header.frame_id not in ("", FRAME):
        raise MessageError(f"header.frame_id: expected '{FRAME}', got '{msg.header.frame_id}'")
    if not msg.poses:
        raise MessageError("poses: expected at least one pose, got none")
    times, positions, quaternions = [], [], []
    for i, item in enumerate(msg.poses):
        if item.header.frame_id not in ("", FRAME):
            raise MessageError(f"poses[{i}].header.frame_id: expected '{FRAME}', "
                               f"got '{item.header.frame_id}'")
        p, o = item.pose.position, item.pose.orientation
        quaternion = np.array([o.x, o.y, o.z, o.w])
        norm = float(np.linalg.norm(quaternion))
        if not math.isfinite(norm) or abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise MessageError(f"poses[{i}].pose.orientation: expected a unit quaternion (norm 1 "
                               f"+- {QUATERNION_NORM_TOLERANCE:g}), got {quaternion.tolist()}")
        times.append(seconds(item.header.stamp))
        positions.append([p.x, p.y, p.z])
        quaternions.append(quaternion / norm)
    return np.array(times), np.array(positions), Rotation.from_quat(quaternions)


def joint_positions(msg, model: list[str]) -> tuple[np.ndarray, float]:
    """(q (n,) rad in the model's joint order, stamp s) of a JointState; MessageError when a
    joint's position is missing or not finite."""
    if len(msg.position) != len(msg.name):
        raise MessageError(f"{len(msg.name)} names but {len(msg.position)} positions")
    positions = dict(zip(msg.name, msg.position))
    missing = [name for name in model if name not in positions]
    if missing:
        raise MessageError(f"no position for joint '{missing[0]}'")
    q = np.array([positions[name] for name in model])
    if not np.all(np.isfinite(q)):
        raise MessageError(f"non-finite joint positions {q.tolist()}")
    return q, seconds(msg.header.stamp)


def tf_msg(transforms, stamp):
    """A tf2_msgs/TFMessage of (joint, parent, child, 4x4 parent <- child) transforms, all
    stamped ``stamp`` (a builtin_interfaces Time); tf2_msgs is imported here, where it is
    installed (a ROS 2 install)."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
    msg = TFMessage()
    for _, parent, child, matrix in transforms:
        item = TransformStamped(child_frame_id=child)
        item.header.stamp, item.header.frame_id = stamp, parent
        x, y, z, w = Rotation.from_matrix(matrix[:3, :3]).as_quat()
        t, r = item.transform.translation, item.transform.rotation
        t.x, t.y, t.z = matrix[:3, 3].tolist()
        r.x, r.y, r.z, r.w = float(x), float(y), float(z), float(w)
        msg.transforms.append(item)
    return msg
