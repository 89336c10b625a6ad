"""Subscribing to a topic with its QoS kind's readers, each sample taken once (imports rclpy).

A kind read from any writer (``contract.LATCHED_ANY``: the trajectory) is two subscriptions:
transient local, which alone gets a latched sample written before it existed, and volatile,
which alone matches a volatile writer (a joint_trajectory_controller client). A latched writer
matched by both delivers each of its samples twice; ``Once`` passes on the first delivery
only, recognising the second by the sample's source timestamp and publication sequence
number (rmw's message info: Jazzy's rclpy does not give the writer's GID). A writer's next
sample has the next sequence number, so a second identical publish is a new sample, taken.
"""
from __future__ import annotations

import inspect
from collections import deque

from rclpy.event_handler import SubscriptionEventCallbacks

from arm_ros.contract import QosKind
from arm_ros.qos import reader_profiles

# Both deliveries of a sample come within a spin or two of each other; a few dozen samples of
# memory is far more than that.
_REMEMBERED = 32


class Once:
    """``callback(msg)`` once per sample, however many of the subscriptions it serves deliver
    it. A sample without a publication sequence number (an rmw that has none) is always
    passed on."""

    # a callback of two parameters gets the message info; rclpy reads this to decide
    __signature__ = inspect.Signature([
        inspect.Parameter("msg", inspect.Parameter.POSITIONAL_ONLY),
        inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY)])

    def __init__(self, callback):
        self.callback = callback
        self._seen: deque[tuple[int, int]] = deque(maxlen=_REMEMBERED)

    def __call__(self, *delivered):
        # rclpy's SingleThreadedExecutor calls callback(msg, info); Jazzy's EventsExecutor
        # (7.1) calls callback((msg, info))
        msg, info = delivered if len(delivered) == 2 else delivered[0]
        sequence = info.get("publication_sequence_number")
        if sequence is not None:
            key = (info["source_timestamp"], sequence)
            if key in self._seen:
                return None
            self._seen.append(key)
        return self.callback(msg)


def subscribe(node, message_type, name: str, kind: QosKind, callback, *,
              keep_all: bool = False, depth: int | None = None, raw: bool = False) -> tuple:
    """The subscriptions of ``node`` to topic ``name`` for a reader of ``kind``
    (``arm_ros.qos.reader_profiles``), the volatile one last; ``callback(msg)`` gets each
    sample once."""
    profiles = reader_profiles(kind, keep_all, depth)
    if len(profiles) == 1:
        return (node.create_subscription(message_type, name, callback, profiles[0], raw=raw),)
    once = Once(callback)
    latched, volatile = profiles
    # A volatile writer is incompatible with the transient-local reader by design (its twin
    # takes it): rclpy's default warning would say its samples are lost. The volatile twin
    # still warns of every other incompatibility (reliability, type).
    quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
    return (node.create_subscription(message_type, name, once, latched, raw=raw,
                                     event_callbacks=quiet),
            node.create_subscription(message_type, name, once, volatile, raw=raw))
