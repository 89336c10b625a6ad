"""Reading the suite's bags into numpy arrays, and joining the state with the reference.

ROS-free: messages are decoded with the ``rosbags`` library and its ROS 2 Jazzy type store.
Times are seconds; ``stamp`` arrays are the message header stamps (sim time), ``receive_time``
the bag timestamps; integer nanosecond stamps (``stamp_ns``) are kept beside them so that
topics are joined exactly, never by comparing floats.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arm_bag.types import (CLOCK, DECODED_TYPES, FLOAT64_MULTI_ARRAY, JOINT_STATE,
                           JOINT_TRAJECTORY, PATH, STRING, BagError, typestore)
from arm_ros import contract


# ----------------------------------------------------------------------------------------------
# Arrays per message type


@dataclass(frozen=True)
class JointStateSeries:
    """sensor_msgs/JointState messages of one topic, N messages of n joints.

    stamp: (N,) s, header stamps; stamp_ns: (N,) int64 ns, the same exactly.
    receive_time: (N,) s, bag timestamps. names: the n joint names (the same in every message).
    position: (N, n) rad; velocity: (N, n) rad/s; effort: (N, n) N m (the suite puts other
    quantities in these fields on some topics, e.g. qdd_d in rad/s^2 on the reference's effort).
    A field a message leaves empty is NaN in its row.
    """

    stamp: np.ndarray
    stamp_ns: np.ndarray
    receive_time: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __len__(self) -> int:
        return len(self.stamp)


@dataclass(frozen=True)
class ArraySeries:
    """std_msgs/Float64MultiArray messages of one topic: receive_time (N,) s, data (N, m)."""

    receive_time: np.ndarray
    data: np.ndarray

    def __len__(self) -> int:
        return len(self.receive_time)


@dataclass(frozen=True)
class ClockSeries:
    """rosgraph_msgs/Clock messages: receive_time (N,) s, clock (N,) s, clock_ns (N,) int64."""

    receive_time: np.ndarray
    clock: np.ndarray
    clock_ns: np.ndarray

    def __len__(self) -> int:
        return len(self.clock)


@dataclass(frozen=True)
class Trajectory:
    """One trajectory_msgs/JointTrajectory message of P points for n joints.

    stamp: s, absolute time of the trajectory's time zero (0 means "start on receipt").
    time_from_start: (P,) s. positions (P, n) rad, velocities (P, n) rad/s,
    accelerations (P, n) rad/s^2; a field the points leave empty is NaN.
    """

    stamp: float
    receive_time: float
    joint_names: list[str]
    time_from_start: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


@dataclass(frozen=True)
class PlannedPath:
    """One nav_msgs/Path message of P poses.

    stamp: s; frame_id: the frame the poses are in (the base frame for the suite).
    pose_stamp: (P,) s, the stamp of each pose. position: (P, 3) m.
    orientation: (P, 4) unit quaternions (x, y, z, w).
    """

    stamp: float
    receive_time: float
    frame_id: str
    pose_stamp: np.ndarray
    position: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True)
class Bag:
    """A bag read into arrays: ``bag[topic]`` is the series (or list of messages) of one topic.

    JointState -> JointStateSeries, Float64MultiArray -> ArraySeries, Clock -> ClockSeries,
    JointTrajectory -> list[Trajectory], Path -> list[PlannedPath], String -> list[str].
    Topics of other types are counted (``counts``) but not decoded.
    """

    path: Path
    types: dict[str, str]
    counts: dict[str, int]
    topics: dict[str, object] = field(repr=False)

    def __getitem__(self, topic: str):
        if topic not in self.topics:
            known = ", ".join(sorted(self.topics)) or "none"
            raise BagError(f"{self.path}: no topic {topic} in the bag (topics: {known})")
        return self.topics[topic]

    def __contains__(self, topic: str) -> bool:
        return topic in self.topics


# ----------------------------------------------------------------------------------------------
# Reading


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _rows(values: list, n: int, where: str) -> np.ndarray:
    """(N, n) array of per-message vectors: an empty vector is a NaN row, another length an
    error naming ``where`` and the message index."""
    out = np.full((len(values), n), np.nan)
    for k, value in enumerate(values):
        if len(value) == n:
            out[k] = value
        elif len(value):
            raise BagError(f"{where}[{k}]: expected {n} values (one per joint) or none, "
                           f"got {len(value)}")
    return out


def _joint_states(messages: list, where: str) -> JointStateSeries:
    names = list(messages[0][1].name) if messages else []
    for k, (_, msg) in enumerate(messages):
        if list(msg.name) != names:
            raise BagError(f"{where}: message {k}: joint names {list(msg.name)} differ from the "
                           f"first message's {names}")
    stamp_ns = np.array([_stamp_ns(m.header.stamp) for _, m in messages], dtype=np.int64)
    n = len(names)
    return JointStateSeries(
        stamp=stamp_ns / 1e9, stamp_ns=stamp_ns,
        receive_time=np.array([t for t, _ in messages], dtype=float) / 1e9, names=names,
        position=_rows([m.position for _, m in messages], n, f"{where}: position"),
        velocity=_rows([m.velocity for _, m in messages], n, f"{where}: velocity"),
        effort=_rows([m.effort for _, m in messages], n, f"{where}: effort"))


def _arrays(messages: list, where: str) -> ArraySeries:
    width = len(messages[0][1].data) if messages else 0
    return ArraySeries(receive_time=np.array([t for t, _ in messages], dtype=float) / 1e9,
                       data=_rows([m.data for _, m in messages], width, f"{where}: data"))


def _clock(messages: list) -> ClockSeries:
    clock_ns = np.array([_stamp_ns(m.clock) for _, m in messages], dtype=np.int64)
    return ClockSeries(receive_time=np.array([t for t, _ in messages], dtype=float) / 1e9,
                       clock=clock_ns / 1e9, clock_ns=clock_ns)


def _trajectory(receive_ns: int, msg, where: str) -> Trajectory:
    n = len(msg.joint_names)
    points = msg.points
    return Trajectory(
        stamp=_stamp_ns(msg.header.stamp) / 1e9, receive_time=receive_ns / 1e9,
        joint_names=list(msg.joint_names),
        time_from_start=np.array([_stamp_ns(p.time_from_start) / 1e9 for p in points]),
        positions=_rows([p.positions for p in points], n, f"{where}: points.positions"),
        velocities=_rows([p.velocities for p in points], n, f"{where}: points.velocities"),
        accelerations=_rows([p.accelerations for p in points], n,
                            f"{where}: points.accelerations"))


def _path(receive_ns: int, msg) -> PlannedPath:
    poses = msg.poses
    return PlannedPath(
        stamp=_stamp_ns(msg.header.stamp) / 1e9, receive_time=receive_ns / 1e9,
        frame_id=msg.header.frame_id,
        pose_stamp=np.array([_stamp_ns(p.header.stamp) / 1e9 for p in poses]),
        position=np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                           for p in poses]).reshape(-1, 3),
        orientation=np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                               p.pose.orientation.w] for p in poses]).reshape(-1, 4))


def _decode(msgtype: str, messages: list, where: str):
    if msgtype == JOINT_STATE:
        return _joint_states(messages, where)
    if msgtype == FLOAT64_MULTI_ARRAY:
        return _arrays(messages, where)
    if msgtype == CLOCK:
        return _clock(messages)
    if msgtype == JOINT_TRAJECTORY:
        return [_trajectory(t, m, f"{where}: message {k}") for k, (t, m) in enumerate(messages)]
    if msgtype == PATH:
        return [_path(t, m) for t, m in messages]
    if msgtype == STRING:
        return [m.data for _, m in messages]
    raise AssertionError(msgtype)  # callers pass DECODED_TYPES only


def read_bag(path: str | Path, topics: list[str] | None = None) -> Bag:
    """Read a rosbag2 bag directory (or its .mcap file) into arrays per topic.

    topics: only these topics (default: all). Raises BagError naming the bag when it is missing,
    unreadable or was never closed (then pointing to ``recover_bag``).
    """
    from rosbags.rosbag2 import Reader, ReaderError

    path = Path(path)
    if path.suffix == ".mcap" and path.is_file():
        path = path.parent
    if not path.is_dir():
        raise BagError(f"{path}: no such bag directory")
    if not (path / "metadata.yaml").is_file():
        hint = (" - the recorder was not closed (killed?); rebuild it with "
                f"'python -m arm_bag recover {path}'" if any(path.glob("*.mcap")) else "")
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml){hint}")
    store = typestore()
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections
                           if topics is None or c.topic in topics]
            types = {c.topic: c.msgtype for c in connections}
            raw: dict[str, list] = {topic: [] for topic in types}
            # rosbags reads every connection when given none: skip the call then.
            for connection, timestamp, data in (reader.messages(connections=connections)
                                                if connections else ()):
                raw[connection.topic].append((timestamp, data))
    except ReaderError as exc:
        raise BagError(f"{path}: cannot read the bag ({exc})") from None
    missing = sorted(set(topics or []) - set(types))
    if missing:
        raise BagError(f"{path}: topic {missing[0]} is not in the bag "
                       f"(topics: {', '.join(sorted(types)) or 'none'})")
    decoded = {}
    for topic, msgtype in types.items():
        if msgtype in DECODED_TYPES:
            messages = [(t, store.deserialize_cdr(data, msgtype)) for t, data in raw[topic]]
            decoded[topic] = _decode(msgtype, messages, f"{path}: {topic}")
    return Bag(path=path, types=types, counts={t: len(m) for t, m in raw.items()},
               topics=decoded)


# ----------------------------------------------------------------------------------------------
# Joining state and reference


@dataclass(frozen=True)
class Tracking:
    """State and reference of one run at the samples where both exist, N samples of n joints.

    t: (N,) s, sim time. q: (N, n) rad, qd: (N, n) rad/s, tau: (N, n) N m applied torque (all
    from /joint_states). q_d: (N, n) rad, qd_d: (N, n) rad/s, qdd_d: (N, n) rad/s^2 (from the
    controller's reference).
    """

    t: np.ndarray
    joint_names: list[str]
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray


STATE_TOPIC = contract.JOINT_STATES.name
REFERENCE_TOPIC = contract.REFERENCE.name
PATH_TOPIC = contract.PLANNED_PATH.name


def _reorder(series: JointStateSeries, names: list[str], where: str) -> JointStateSeries:
    if series.names == names:
        return series
    if sorted(series.names) != sorted(names):
        raise BagError(f"{where}: joint names {series.names} are not those of "
                       f"{STATE_TOPIC} {names}")
    index = [series.names.index(name) for name in names]
    return JointStateSeries(series.stamp, series.stamp_ns, series.receive_time, list(names),
                            series.position[:, index], series.velocity[:, index],
                            series.effort[:, index])


def join_tracking(bag: Bag, state_topic: str = STATE_TOPIC,
                  reference_topic: str = REFERENCE_TOPIC) -> Tracking:
    """Join the state and the reference by identical header stamps (integer ns).

    Both are stamped with the simulation time of the state they belong to, so a sample is kept
    where both topics have that stamp; a stamp repeated on one topic keeps its last message.
    Raises BagError when nothing joins.
    """
    state, reference = bag[state_topic], bag[reference_topic]
    if not isinstance(state, JointStateSeries) or not isinstance(reference, JointStateSeries):
        raise BagError(f"{bag.path}: {state_topic} and {reference_topic} must be "
                       f"sensor_msgs/msg/JointState")
    reference = _reorder(reference, state.names, f"{bag.path}: {reference_topic}")
    # np.unique keeps the first of equal stamps: reverse so the last message wins.
    s_stamps, s_rev = np.unique(state.stamp_ns[::-1], return_index=True)
    r_stamps, r_rev = np.unique(reference.stamp_ns[::-1], return_index=True)
    common, s_pos, r_pos = np.intersect1d(s_stamps, r_stamps, return_indices=True)
    if common.size == 0:
        raise BagError(f"{bag.path}: no message of {state_topic} ({len(state)}) has the stamp of "
                       f"a message of {reference_topic} ({len(reference)})")
    si = len(state) - 1 - s_rev[s_pos]
    ri = len(reference) - 1 - r_rev[r_pos]
    return Tracking(t=common / 1e9, joint_names=list(state.names),
                    q=state.position[si], qd=state.velocity[si], tau=state.effort[si],
                    q_d=reference.position[ri], qd_d=reference.velocity[ri],
                    qdd_d=reference.effort[ri])


def planned_positions(bag: Bag, topic: str = PATH_TOPIC) -> np.ndarray | None:
    """(P, 3) m, the last planned end-effector path of the bag, None if none was recorded."""
    if topic not in bag or not bag[topic]:
        return None
    return bag[topic][-1].position
