"""What the suite's nodes share: typed parameters, clean signal handling, start-up errors.

Only the node modules import this (it imports rclpy).
"""
from __future__ import annotations

import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from arm_model import Robot, config_dir, config_file


class StartupError(ValueError):
    """A parameter is invalid at start; the message names it and the expected value."""


class StopFlag:
    """Set by SIGINT or SIGTERM; the nodes' loops poll it so they end cleanly (exit 0)."""

    def __init__(self):
        self.stop = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, _signum, _frame):
        self.stop = True

    def __bool__(self):
        return self.stop


PROFILES_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def use_fastdds_profile(environ=os.environ) -> None:
    """Point Fast DDS at config/fastdds.xml (short writer heartbeats) unless the user gave a
    profiles file or another RMW is selected."""
    rmw = environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if rmw.startswith("rmw_fastrtps") and not any(environ.get(x) for x in PROFILES_VARIABLES):
        environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_file("fastdds.xml"))


def init(args=None):
    """rclpy.init with our own signal handlers (rclpy's would raise inside callbacks)."""
    use_fastdds_profile()
    context = rclpy.context.Context()
    rclpy.init(args=args if args is not None else sys.argv, context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    return context, StopFlag()


def parameter_files(args) -> list[str]:
    """The ``--params-file`` arguments of a ROS command line, in order."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == "--params-file"]


def run_node(name: str, make, args=None) -> int:
    """Build a node with ``make(context, stop)`` and return its ``run()`` exit code: 2 (one
    fatal line naming the parameter) on a StartupError; ``destroy()`` and shutdown always."""
    context, stop = init(args)
    node = None
    code = 0
    try:
        node = make(context, stop)
        code = node.run()
    except StartupError as error:
        files = parameter_files(sys.argv if args is None else args)
        where = f" (parameters from {', '.join(files)})" if files else ""
        rclpy.logging.get_logger(name).fatal(f"{error}{where}")
        code = 2
    finally:
        if node is not None:
            node.destroy()
        context.try_shutdown()
    return code


def release(node, executor, writers, timeout: float = 1.0) -> None:
    """End a node: a writer's history goes with its node, so first let a lagging reader (the
    recorder) take what ``writers`` published, at most ``timeout`` s for all of them."""
    deadline = time.monotonic() + timeout
    for writer in writers:
        writer.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()


_EMPTY_TYPES = {"double": Parameter.Type.DOUBLE_ARRAY, "string": Parameter.Type.STRING_ARRAY}


def declare(node, name: str, default, description: str, read_only: bool = False,
            empty: str = "double"):
    """Declare a typed parameter (type from ``default``; an empty list is a ``empty`` array)
    and return its value. A value of the wrong type is a StartupError naming the parameter."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    try:
        if isinstance(default, list) and not default:
            value = node.declare_parameter(name, _EMPTY_TYPES[empty], descriptor).value
            return [] if value is None else list(value)
        value = node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException as error:
        if not isinstance(default, list):
            kind = type(default).__name__
        else:
            kind = f"list of {type(default[0]).__name__ if default else empty}"
        raise StartupError(f"{name}: expected a {kind} like {default!r} ({error})") from None
    return list(value) if isinstance(default, list) else value


def resolve_description(value: str) -> Path:
    """robot_description_file: "" = config/robot.yaml, relative = against config_dir()."""
    if not value:
        return config_file("robot.yaml")
    path = Path(value)
    return path if path.is_absolute() else config_dir() / path


def load_robot(value: str) -> Robot:
    """The robot of a robot_description_file parameter; StartupError naming it on failure."""
    path = resolve_description(value)
    if not path.is_file():
        raise StartupError(f"robot_description_file: expected an existing file, got {value!r} "
                           f"(resolved to {path})")
    try:
        return Robot.from_yaml(path)
    except ValueError as error:  # DescriptionError names the file and key
        raise StartupError(f"robot_description_file: {error}") from None


class ReasonLog:
    """Logs each distinct rejection reason at most once per ``period`` s (a flood of the same
    bad message must not flood the log, but every new kind of mistake gets its line)."""

    def __init__(self, logger, period: float = 1.0):
        self.logger = logger
        self.period = period
        self.last: dict[str, float] = {}
        self.count = 0

    def __call__(self, reason: str) -> None:
        self.count += 1
        now = time.monotonic()
        if now - self.last.get(reason, -1e9) >= self.period:
            if len(self.last) > 256:
                self.last.clear()
            self.last[reason] = now
            self.logger.error(reason)


def unmatched_readers(node, topic: str, names) -> list[str]:
    """The nodes of ``names`` that do not read ``topic`` yet: "name" matches a node of that
    name in any namespace, "/ns/name" only that fully qualified node."""
    present = set()
    for info in node.get_subscriptions_info_by_topic(topic):
        present.add(info.node_name)
        present.add(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
    return [name for name in names if name not in present]


def reader_names(value, name: str) -> list[str]:
    """A ``wait_for_readers`` parameter: node names, each non-empty; StartupError otherwise."""
    names = [str(x) for x in value]
    if any(not x.strip() for x in names):
        raise StartupError(f"{name}: expected node names (like arm_recorder), got {names}")
    return names


def float_list(value) -> list[float]:
    return [float(x) for x in value]


class LatencyRecord:
    """Latencies (s in, us out) counted in 1 us bins up to ``limit_us``, with the exact maximum.

    Fixed memory: a realtime run of any length at 1 kHz must not grow the process (a list of
    floats grows by ~32 MB an hour). Percentiles are exact to the bin: the upper edge of the
    bin that holds the rank, never above the maximum.
    """

    def __init__(self, limit_us: int = 100_000):
        self.limit = int(limit_us)
        self.clear()

    def clear(self) -> None:
        self.counts = np.zeros(self.limit + 1, dtype=np.int64)  # pages touched only when used
        self.count = 0
        self.max_us = 0.0

    def add(self, seconds: float) -> None:
        us = seconds * 1e6
        if us > self.max_us:
            self.max_us = us
        i = int(us)
        self.counts[i if i < self.limit else self.limit] += 1
        self.count += 1

    def percentile(self, p: float) -> float:
        """The p-th percentile (0 < p <= 100) in us; nan when nothing was recorded."""
        if not self.count:
            return float("nan")
        if p >= 100.0:
            return self.max_us
        rank = max(1, math.ceil(p / 100.0 * self.count))
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(float(i + 1), self.max_us)
