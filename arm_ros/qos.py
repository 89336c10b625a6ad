"""rclpy QoS profiles of the contract's QoS kinds (imports rclpy)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from arm_ros.contract import QosKind


def _profile(kind: QosKind, depth: int, history=HistoryPolicy.KEEP_LAST) -> QoSProfile:
    return QoSProfile(
        history=history, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if kind.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if kind.latched else DurabilityPolicy.VOLATILE)


def writer_qos(kind: QosKind) -> QoSProfile:
    """A publisher's profile for a topic of this QoS kind (``topic.qos``)."""
    return _profile(kind, kind.writer_depth)


def reader_qos(kind: QosKind, keep_all: bool = False, depth: int | None = None) -> QoSProfile:
    """A subscriber's profile for a topic of this QoS kind: the loop partner's depth, or
    KEEP_ALL for a reader that must miss nothing (the recorder; ``depth`` then only sizes the
    first allocation)."""
    if keep_all:
        return _profile(kind, depth or 1000, HistoryPolicy.KEEP_ALL)
    return _profile(kind, depth or kind.reader_depth)


def reader_profiles(kind: QosKind, keep_all: bool = False,
                    depth: int | None = None) -> tuple[QoSProfile, ...]:
    """The profiles a reader of this kind subscribes with: ``reader_qos``'s, and for a kind
    read from any writer (``any_writer``) first that one, transient local, then its volatile
    twin, which matches volatile writers as well (and gets no history)."""
    profile = reader_qos(kind, keep_all, depth)
    if not kind.any_writer:
        return (profile,)
    twin = reader_qos(kind, keep_all, depth)
    twin.durability = DurabilityPolicy.VOLATILE
    return profile, twin
