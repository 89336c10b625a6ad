"""Writing the suite's bags: rosbag2 (MCAP storage) through ``rosbags``, flushed so that a
killed recorder loses at most the last flush period."""
from __future__ import annotations

from pathlib import Path

from arm_bag.types import JOINT_STATE, BagError, typestore
from arm_ros import contract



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
    store = typestore()
    for topic, (msgtype, kind) in topics.items():
        if msgtype not in store.types:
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
        store = typestore()
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create the bag: {exc}") from None
        self.connections = {
            topic: self._writer.add_connection(topic, msgtype, typestore=store,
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
