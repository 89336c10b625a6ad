"""arm_ros.subscribe in one process over DDS: a topic read from latched and volatile writers
alike gets every writer's samples, each once, under both of rclpy's executors (which call a
message-info callback differently)."""
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from nodeprobe import CLI, LATCHED  # noqa: E402

from arm_ros import contract  # noqa: E402
from arm_ros.subscribe import Once, subscribe  # noqa: E402

TOPIC = "/test_subscribe/latched_any"  # not a topic of the suite


def _spin(executor, seconds, until=lambda: False):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        executor.spin_once(timeout_sec=0.02)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("executor_class", [EventsExecutor, SingleThreadedExecutor])
def test_latched_and_volatile_writers_each_sample_once(ros_context, executor_class):
    writer = rclpy.create_node("writer", context=ros_context)
    reader = rclpy.create_node("reader", context=ros_context)
    executor = executor_class(context=ros_context)
    executor.add_node(writer)
    executor.add_node(reader)
    latched = writer.create_publisher(String, TOPIC, LATCHED)
    latched.publish(String(data="before the reader"))
    got = []
    subscriptions = subscribe(reader, String, TOPIC, contract.LATCHED_ANY,
                              lambda msg: got.append(msg.data))
    assert len(subscriptions) == 2
    volatile = writer.create_publisher(String, TOPIC, CLI)
    _spin(executor, 15.0, lambda: got and latched.get_subscription_count() == 2
          and volatile.get_subscription_count() == 1)
    assert got == ["before the reader"]  # the transient-local reader's history only
    assert latched.get_subscription_count() == 2 and volatile.get_subscription_count() == 1
    for publisher, text in ((latched, "latched, live"), (volatile, "volatile"),
                            (volatile, "volatile")):
        publisher.publish(String(data=text))
        _spin(executor, 0.3)
    _spin(executor, 0.5)
    # the live latched sample reached both readers, the volatile writer only one
    assert got == ["before the reader", "latched, live", "volatile", "volatile"]
    executor.shutdown()
    reader.destroy_node()
    writer.destroy_node()


def test_once_passes_on_what_it_cannot_tell_apart():
    got = []
    once = Once(got.append)
    info = {"source_timestamp": 5, "publication_sequence_number": 1}
    once("a", info)
    once(("a", dict(info)))  # the EventsExecutor's way: one (msg, info) tuple
    once("b", {"source_timestamp": 5, "publication_sequence_number": 2})
    once("c", {"source_timestamp": 6, "publication_sequence_number": 1})  # another writer
    # an rmw without sequence numbers: every sample is passed on
    once("d", {"source_timestamp": 7, "publication_sequence_number": None})
    once("d", {"source_timestamp": 7, "publication_sequence_number": None})
    assert got == ["a", "b", "c", "d", "d"]
