"""Reading the suite's rosbag2 bags (MCAP storage) into numpy arrays, and recovering killed ones.

ROS-free: messages are decoded with the ``rosbags`` library and its ROS 2 Jazzy type store, so
the metrics, the plots and the tests work on a machine without rclpy.

Times are seconds. ``stamp`` arrays are the message header stamps (simulation time for the
suite); ``receive_time`` arrays are the bag timestamps (when the recorder received the message,
its node clock). Integer nanosecond stamps (``stamp_ns``) are kept beside the float seconds so
that topics are joined exactly, never by comparing floats.

A recorder killed by SIGKILL leaves an MCAP file without its summary and footer and no
``metadata.yaml``; ``rosbags`` refuses such a bag. ``recover_bag`` rebuilds a readable bag from
the complete records at the start of that file (see its docstring); also from the shell:
``python -m arm_motion.bag recover BAG_DIR``.
"""
from __future__ import annotations

import argparse
import os
import shutil
import struct
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arm_ros import contract

JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
PATH = "nav_msgs/msg/Path"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"
DECODED_TYPES = (JOINT_STATE, FLOAT64_MULTI_ARRAY, JOINT_TRAJECTORY, PATH, CLOCK, STRING)

# Every topic the suite's nodes publish: name -> (type, QoS kind name). The recorder's default.
SUITE_TOPICS: dict[str, tuple[str, str]] = {t.name: (t.type, t.qos.name) for t in contract.RECORDED}


class BagError(RuntimeError):
    """A bag that cannot be read or recovered; the message names the bag and the topic or field."""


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
# Writing


def offered_qos(kind: str):
    """The rosbags QoS profile stored for a topic, so that ``ros2 bag play`` offers it again:
    the contract's writer profile of that QoS kind."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    default = QosTime(0, 0)  # 0 = the RMW default (infinite)
    qos = contract.QOS_KINDS[kind]
    return Qos(QosHistory.KEEP_LAST, qos.writer_depth,
               QosReliability.RELIABLE if qos.reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if qos.latched else QosDurability.VOLATILE,
               default, default, QosLiveliness.AUTOMATIC, default, False)


def check_topics(topics: dict[str, tuple[str, str]]) -> None:
    """BagError naming the first topic whose type rosbags cannot write or whose QoS kind is
    not the contract's. topics: name -> (type, QoS kind)."""
    typestore = _typestore()
    for topic, (msgtype, kind) in topics.items():
        if msgtype not in typestore.types:
            raise BagError(f"topic {topic}: unknown message type {msgtype!r} "
                           f"(expected a ROS 2 Jazzy type such as {JOINT_STATE})")
        if kind not in contract.QOS_KINDS:
            raise BagError(f"topic {topic}: unknown QoS kind {kind!r}")


class BagWriter:
    """A rosbag2 bag (version 9, MCAP storage) being written with ``rosbags``, flushable.

    ``rosbags``' MCAP writer keeps the current chunk in memory until it reaches 1 MiB and writes
    the summary, footer and metadata.yaml only on close, so a killed process would lose every
    message of the open chunk. ``flush`` closes the chunk and flushes the file, so after a kill
    the file holds every message written before the last flush and ``recover_bag`` rebuilds it.
    """

    def __init__(self, path: str | Path, topics: dict[str, tuple[str, str]]):
        """path: bag directory to create (must not exist). topics: name -> (type, QoS kind)."""
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        check_topics(topics)
        typestore = _typestore()
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create the bag: {exc}") from None
        self.connections = {
            topic: self._writer.add_connection(topic, msgtype, typestore=typestore,
                                               offered_qos_profiles=[offered_qos(kind)])
            for topic, (msgtype, kind) in topics.items()}
        self.counts = {topic: 0 for topic in topics}
        self.closed = False

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message of ``topic`` received at ``timestamp_ns``."""
        self._writer.write(self.connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Put every message written so far in the file (one MCAP chunk per flush)."""
        storage = self._writer.storage
        # rosbags has no public flush: McapWriter.close_chunk is the step its close() takes.
        if storage is not None and storage.chunk.msgs:
            storage.close_chunk()
            storage.bio.flush()

    def close(self) -> None:
        """Write the MCAP summary and footer and metadata.yaml; idempotent."""
        if not self.closed:
            self.closed = True
            self._writer.close()


# ----------------------------------------------------------------------------------------------
# Reading


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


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
                f"'python -m arm_motion.bag recover {path}'" if any(path.glob("*.mcap")) else "")
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml){hint}")
    typestore = _typestore()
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
            messages = [(t, typestore.deserialize_cdr(data, msgtype)) for t, data in raw[topic]]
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


# ----------------------------------------------------------------------------------------------
# Recovery of a bag whose recorder was killed

@dataclass(frozen=True)
class Recovery:
    """What ``recover_bag`` did: messages kept per topic, bytes discarded at the end of the
    file, where the truncated original was kept, and why the scan stopped ("torn record",
    "end of file", "data end", "malformed record at byte ...")."""

    path: Path
    recovered: bool
    counts: dict[str, int]
    discarded_bytes: int
    original: Path | None
    stop: str


def _scan(source: Path, take) -> tuple[int, str]:
    """Call ``take`` with every Schema, Channel and Message record of the MCAP file ``source``,
    from the start up to the first record that is torn or does not parse; return (the byte
    offset where the last complete record ends, why the scan stopped).

    The records are read with the ``mcap`` library's StreamReader, which reads each chunk
    whole (decompressing it and checking its CRC) before it yields any of its records, so a
    chunk counts all or nothing.
    """
    import zstandard
    from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
    from mcap.records import Channel, DataEnd, Footer, Message, Schema
    from mcap.stream_reader import MAGIC_SIZE, StreamReader

    size = source.stat().st_size
    if size < MAGIC_SIZE:
        raise BagError(f"{source}: the file is empty: nothing was flushed before the recorder "
                       f"stopped")
    with open(source, "rb") as stream:
        # A record said to be longer than the whole file is torn (or its length is): refused
        # before it is read, instead of at the library's default of 4 GiB.
        records = StreamReader(stream, validate_crcs=True, record_size_limit=size).records
        good = MAGIC_SIZE
        while True:
            try:
                record = next(records)
            except StopIteration:  # after a footer: a closed file
                return good, "end of file"
            except InvalidMagic:
                raise BagError(f"{source}: not an MCAP file (bad magic)") from None
            except (EndOfFile, struct.error, RecordLengthLimitExceeded) as exc:
                # mcap 1.6 raises EndOfFile where a read finds no byte left and struct.error
                # where it finds too few: the reader ran into the end of the file, unless this
                # happened inside a chunk it had read whole (then that chunk is malformed)
                if good == size:
                    return good, "end of file"
                if isinstance(exc, RecordLengthLimitExceeded) or stream.tell() == size:
                    return good, "torn record"
                return good, f"malformed record at byte {good}: {str(exc) or type(exc).__name__}"
            except (McapError, ValueError, RuntimeError, zstandard.ZstdError) as exc:
                # a chunk's CRC mismatch, a string that is not UTF-8, a chunk that does not
                # decompress (lz4 raises RuntimeError): whole there, but corrupt
                return good, f"malformed record at byte {good}: {exc}"
            if isinstance(record, (DataEnd, Footer)):
                return stream.tell(), "data end"
            if isinstance(record, (Schema, Channel, Message)):
                take(record)
            good = stream.tell()


def recover_bag(path: str | Path, keep_original: bool = True) -> Recovery:
    """Rebuild a readable bag from the MCAP file of a recorder that was killed.

    The recorder closes its MCAP chunk and flushes the file every ``flush_period``; on SIGKILL
    the file ends after the last flushed chunk (possibly in a torn record) and has no summary,
    footer or metadata.yaml. This reads the file's records from the start with the ``mcap``
    library's stream reader (chunks compressed or not, their CRCs checked), keeps every complete
    chunk (schemas, channels, messages), drops the torn tail, and writes a new bag with the same
    topics, types and QoS in the same directory with ``rosbags``; the truncated file is kept as
    ``<name>.mcap.truncated`` unless keep_original is False. A bag that was closed is left as is
    (``recovered`` False). Raises BagError naming the bag when there is nothing to recover from.
    """
    from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer

    path = Path(path)
    if path.suffix == ".mcap" and path.is_file():
        path = path.parent
    files = sorted(path.glob("*.mcap")) if path.is_dir() else []
    if not files:
        raise BagError(f"{path}: no .mcap file to recover")
    if len(files) > 1:
        raise BagError(f"{path}: {len(files)} .mcap files; recovery handles one")
    source = files[0]
    if (path / "metadata.yaml").is_file():
        try:
            with Reader(path) as reader:
                counts = {c.topic: c.msgcount for c in reader.connections}
            return Recovery(path, False, counts, 0, None, "closed bag")
        except ReaderError:
            pass  # metadata present but storage torn: rebuild below
    from mcap.records import Channel, Message, Schema
    from rosbags.rosbag2.metadata import parse_qos

    size = source.stat().st_size
    typestore = _typestore()
    schemas: dict[int, str] = {}  # schema id -> message type
    connections: dict = {}        # channel id -> the rebuilt bag's connection
    counts: dict[str, int] = {}

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel) and record.id not in connections:
            msgtype = schemas.get(record.schema_id)
            if msgtype not in typestore.types:
                raise BagError(f"{source}: topic {record.topic}: type {msgtype} is not a ROS 2 "
                               f"Jazzy type known to rosbags; cannot rebuild it")
            qos = record.metadata.get("offered_qos_profiles")
            connections[record.id] = writer.add_connection(
                record.topic, msgtype, typestore=typestore,
                serialization_format=record.message_encoding,
                offered_qos_profiles=parse_qos(qos) if qos else [])
            counts[record.topic] = 0
        elif isinstance(record, Message) and record.channel_id in connections:
            connection = connections[record.channel_id]
            writer.write(connection, record.log_time, record.data)
            counts[connection.topic] += 1

    temp = Path(tempfile.mkdtemp(prefix=f".{path.name}.recover-", dir=path.parent))
    try:
        rebuilt = temp / path.name
        with Writer(rebuilt, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            good, reason = _scan(source, take)
        target = path / f"{path.name}.mcap"
        original = None
        if keep_original:
            original = source.with_name(source.name + ".truncated")
            os.replace(source, original)
        elif source != target:
            source.unlink()
        os.replace(rebuilt / f"{path.name}.mcap", target)
        os.replace(rebuilt / "metadata.yaml", path / "metadata.yaml")
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    return Recovery(path, True, counts, size - good, original, reason)


# ----------------------------------------------------------------------------------------------
# Command line: python -m arm_motion.bag info|recover BAG


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m arm_motion.bag",
                                     description="Inspect or recover a suite bag.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="topics, types and message counts").add_argument("bag")
    rec = sub.add_parser("recover", help="rebuild a bag whose recorder was killed")
    rec.add_argument("bag")
    args = parser.parse_args(argv)
    try:
        if args.command == "recover":
            result = recover_bag(args.bag)
            if not result.recovered:
                print(f"{result.path}: already a closed bag, nothing to do")
            else:
                print(f"{result.path}: recovered {sum(result.counts.values())} messages, "
                      f"discarded the last {result.discarded_bytes} bytes ({result.stop}); "
                      f"the truncated file is kept as {result.original.name}")
            counts = result.counts
        else:
            bag = read_bag(args.bag)
            counts = bag.counts
            for topic in sorted(counts):
                print(f"{topic}  {bag.types[topic]}  {counts[topic]}")
            return 0
        for topic in sorted(counts):
            print(f"  {topic}: {counts[topic]}")
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
