"""The one node skeleton of the suite: initialisation, signals, the parameter schema declared
with full descriptors and validated at start and on every set, reader gating, throttled
reason logs, release, and one exit-code convention:

    0 done (duration reached, or SIGINT / SIGTERM), 1 failure at run time, 2 bad configuration.

A node is a ``SuiteNode`` subclass with a NAME and a SCHEMA (``arm_ros.params``) that builds its
cores in ``configure``, applies run-time changes in ``apply`` and loops in ``run``; its console
script is ``main = entry_point(TheNode)``.
"""
from __future__ import annotations

import re
import signal
import sys
import time

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.experimental import EventsExecutor
from rclpy.logging import get_logger
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from arm_model import Robot
from arm_model.paths import ConfigFileNotFound, resolve_config_path
from arm_ros.contract import Topic
from arm_ros.transport import use_fastdds_profile
from arm_ros.params import ROS_DECLARED, Param, ParameterError, Schema
from arm_ros.qos import writer_qos
from arm_ros.subscribe import subscribe

EXIT_OK, EXIT_FAILURE, EXIT_CONFIG = 0, 1, 2
POLL = 0.05  # s: longest blocking wait, so a signal is noticed promptly

_TYPES = {"bool": Parameter.Type.BOOL, "int": Parameter.Type.INTEGER,
          "float": Parameter.Type.DOUBLE, "str": Parameter.Type.STRING,
          "float[]": Parameter.Type.DOUBLE_ARRAY, "str[]": Parameter.Type.STRING_ARRAY}


_TYPE_WORDS = {"bool": "a bool", "int": "an integer", "float": "a float", "str": "a string",
               "float[]": "a list of double", "str[]": "a list of string"}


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


def descriptor(param: Param) -> ParameterDescriptor:
    """The full ParameterDescriptor of a schema entry: what ``ros2 param describe`` shows."""
    text = param.description + (f" [{param.unit}]" if param.unit else "")
    constraints = f"one of {', '.join(param.choices)}" if param.choices else ""
    if not param.choices and param.range_text():
        constraints = ("each item in " if param.is_array else "in ") + param.range_text()
    if param.per_joint:
        constraints += ("; " if constraints else "") + "one item per joint of the model"
    out = ParameterDescriptor(name=param.name, type=_TYPES[param.kind].value, description=text,
                              additional_constraints=constraints, read_only=param.read_only)
    if param.low is not None and param.high is not None and not param.low_open:
        # rclpy checks these for scalars; for arrays they document the items' range
        if param.kind.startswith("float"):
            out.floating_point_range = [FloatingPointRange(
                from_value=float(param.low), to_value=float(param.high), step=0.0)]
        elif param.kind.startswith("int"):
            out.integer_range = [IntegerRange(from_value=int(param.low), to_value=int(param.high),
                                              step=1)]
    return out


def declare_schema(node, schema: Schema) -> dict:
    """Declare every parameter of ``schema`` with its descriptor and return {name: value},
    each checked (type, range, choices); StartupError naming the first bad one.

    Every parameter ends up *set* (so ``ros2 param dump`` round-trips): an empty-list default
    cannot carry its array type in rclpy, so it is declared by type and then set to [].
    One that rclpy has declared already (``ROS_DECLARED``: use_sim_time) gets its descriptor.
    """
    values = {}
    for param in schema:
        final = descriptor(param)
        try:
            if node.has_parameter(param.name):
                value = node.get_parameter(param.name).value
                node.set_descriptor(param.name, final)
            elif param.is_array and not param.default:
                writable = ParameterDescriptor(name=param.name, type=final.type,
                                               description=final.description)
                value = node.declare_parameter(param.name, _TYPES[param.kind], writable).value
                if value is None:  # no override (or a YAML [] override, which rcl leaves unset)
                    node.set_parameters([Parameter(param.name, _TYPES[param.kind], [])])
                    value = []
                node.set_descriptor(param.name, final)
            else:
                value = node.declare_parameter(param.name, param.default, final).value
        except InvalidParameterTypeException:
            # rclpy keeps the given value only in its overrides
            given = getattr(node, "_parameter_overrides", {}).get(param.name)
            shown = repr(given.value) if given is not None else "another type"
            raise StartupError(f"{param.name}: expected {_TYPE_WORDS[param.kind]}, got {shown} "
                               f"({param.expected()})") from None
        try:
            values[param.name] = param.check(list(value) if param.is_array else value)
        except ParameterError as error:
            raise StartupError(str(error)) from None
    return values


def _ros_declared_type_error(error: InvalidParameterTypeException) -> str:
    """The StartupError text of a parameter rclpy declares itself given a value of another
    type (``-p use_sim_time:=1``): rclpy's message names the value, ours what is expected."""
    given = re.search(r"to '(.*)' of type '(\w+)'", str(error))
    shown = f"{given.group(1)}, {given.group(2).lower()}" if given else "another type"
    name = error.args[1] if len(error.args) > 1 else ROS_DECLARED[0]
    return f"{name}: expected a bool (true or false), got {shown}"


def load_robot(value: str, name: str = "robot_description_file") -> Robot:
    """The robot of a file parameter (the suite's one rule: ``arm_model.paths``); a
    StartupError naming the parameter, the file and the key on failure."""
    try:
        return Robot.from_yaml(resolve_config_path(value, "robot.yaml"))
    except ConfigFileNotFound as error:
        raise StartupError(f"{name}: expected an existing file, got {value!r} (looked "
                           f"for {error.places})") from None
    except ValueError as error:  # DescriptionError names the file and key
        raise StartupError(f"{name}: {error}") from None


class ReasonLog:
    """Logs each kind of event at most once per ``period`` s (a flood of the same bad message
    must not flood the log, but every new kind of mistake gets its line). The kind is the text
    itself, or ``key`` when the text carries changing numbers; ``counts`` holds how many of
    each kind came."""

    def __init__(self, logger, period: float = 1.0, level: str = "error"):
        # rclpy ties a severity to each line that logs: one line per level
        self.emit = (lambda text: logger.warning(text)) if level == "warning" else (
            lambda text: logger.error(text))
        self.period = period
        self.last: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.count = 0

    def __call__(self, reason: str, key: str | None = None) -> None:
        key = reason if key is None else key
        self.count += 1
        self.counts[key] = self.counts.get(key, 0) + 1
        now = time.monotonic()
        if now - self.last.get(key, -1e9) >= self.period:
            if len(self.last) > 256:
                self.last.clear()
                self.counts = {key: self.counts[key]}
            self.last[key] = now
            self.emit(reason)


class SuiteNode:
    """Base of the suite's nodes (composition over an rclpy node: ``self.node``).

    Subclasses set NAME and SCHEMA and implement ``configure(values)`` (build the cores from
    the checked parameter values; raise StartupError), ``run()`` (the loop; an exit code)
    and, for run-time parameters, ``apply(changes)`` (check the change as a whole against
    the node's state and apply it; raise ParameterError to refuse it, leaving every old
    value in force). ``writers`` are the publishers whose last samples readers must get
    before the node goes.
    """

    NAME = ""
    SCHEMA: Schema = ()

    def __init__(self, context, stop: StopFlag):
        self.stop = stop
        self.context = context
        try:
            self.node = rclpy.create_node(self.NAME, context=context)
        except InvalidParameterTypeException as error:
            # rclpy declares use_sim_time itself, from the overrides, while it builds the node
            raise StartupError(_ros_declared_type_error(error)) from None
        self.log = self.node.get_logger()
        # what waits for other nodes waits on this, whatever use_sim_time says (wall_timer)
        self.wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.reject = ReasonLog(self.log)
        self.writers: list = []
        self.n: int | None = None  # joints of the node's model, for per-joint parameters
        self.schema = {p.name: p for p in self.SCHEMA}
        self.values = declare_schema(self.node, self.SCHEMA)
        self.configure(self.values)
        self.node.add_on_set_parameters_callback(self._on_set_parameters)
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)

    # -- to implement -------------------------------------------------------------------
    def configure(self, values: dict) -> None:
        raise NotImplementedError

    def apply(self, changes: dict) -> None:
        raise ParameterError(f"{next(iter(changes))}: cannot change at run time")

    def run(self) -> int:
        raise NotImplementedError

    # -- parameters ---------------------------------------------------------------------
    def joint_values(self, values: dict, n: int) -> None:
        """Check the per-joint parameters' lengths once the model (n joints) is known."""
        self.n = n
        for name, param in self.schema.items():
            if param.per_joint:
                try:
                    param.check(values[name], n)
                except ParameterError as error:
                    raise StartupError(str(error)) from None

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        changes, own = {}, {}
        for parameter in parameters:
            param = self.schema.get(parameter.name)
            if param is None:
                return SetParametersResult(
                    successful=False, reason=f"{parameter.name}: not a parameter of {self.NAME}")
            if not param.runtime:
                return SetParametersResult(
                    successful=False, reason=f"{param.name}: read-only, set it at start")
            try:
                value = parameter.value
                checked = param.check(list(value) if param.is_array else value, self.n)
            except ParameterError as error:
                return SetParametersResult(successful=False, reason=str(error))
            # rclpy's own callback, called after this one, applies what it declared
            (own if param.name in ROS_DECLARED else changes)[param.name] = checked
        if changes:
            try:
                self.apply(changes)
            except ParameterError as error:
                self.log.warning(f"parameter change refused: {error}")
                return SetParametersResult(successful=False, reason=str(error))
        self.values.update(changes, **own)
        self.log.info(f"parameters changed: {sorted({**changes, **own})}")
        return SetParametersResult(successful=True)

    # -- topics ---------------------------------------------------------------------------
    def publisher(self, topic: Topic, message_type):
        """A publisher of a contract topic with its writer QoS."""
        return self.node.create_publisher(message_type, topic.name, writer_qos(topic.qos))

    def subscription(self, topic: Topic, message_type, callback, **qos):
        """A subscription to a contract topic with its reader QoS (``keep_all``, ``depth``).
        A topic read from any writer (``arm_ros.subscribe``) gets two, each sample passed on
        once; the volatile one, which matches every writer, is returned."""
        return subscribe(self.node, message_type, topic.name, topic.qos, callback, **qos)[-1]

    def unmatched_readers(self, topic: str, names) -> list[str]:
        """The nodes of ``names`` that do not read ``topic`` yet: "name" matches a node of that
        name in any namespace, "/ns/name" only that fully qualified node."""
        present = set()
        for info in self.node.get_subscriptions_info_by_topic(topic):
            present.add(info.node_name)
            present.add(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
        return [name for name in names if name not in present]

    def wall_timer(self, period: float, callback):
        """A timer on the wall clock (steady time), not the node's: with use_sim_time a timer
        on the node's clock would wait for /clock, which only the run, waiting for this
        timer, would advance."""
        return self.node.create_timer(period, callback, clock=self.wall_clock)

    def spin(self, timeout: float = POLL) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    # -- the end ----------------------------------------------------------------------------
    def destroy(self, timeout: float = 1.0) -> None:
        """A writer's history goes with its node, so first let a lagging reader (the
        recorder) take what ``writers`` published, at most ``timeout`` s for all of them."""
        deadline = time.monotonic() + timeout
        for writer in self.writers:
            writer.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def parameter_files(args) -> list[str]:
    """The ``--params-file`` arguments of a ROS command line, in order."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == "--params-file"]


def transport_policy(name: str):
    """Choose the suite's Fast DDS profile (arm_ros.transport) and log once, as ``name``,
    which transport policy is in force; before rclpy.init."""
    policy = use_fastdds_profile(node_name=name)
    get_logger(name).info(policy.describe())
    return policy


def init(args=None, name: str = "arm_motion"):
    """rclpy.init with our own signal handlers (rclpy's would raise inside callbacks) and
    the suite's Fast DDS profile; returns (context, StopFlag)."""
    transport_policy(name)
    context = rclpy.context.Context()
    rclpy.init(args=args if args is not None else sys.argv, context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    return context, StopFlag()


def run(node_class, args=None) -> int:
    """Build a ``node_class`` node and return its ``run()`` exit code: EXIT_CONFIG with one
    fatal line naming the parameter (and the parameter files given) on a StartupError;
    ``destroy()`` and shutdown always."""
    argv = sys.argv if args is None else args
    try:
        context, stop = init(args, node_class.NAME)
    except Exception as error:  # rcl's RCLError: a --ros-args value that is not YAML
        print(f"[{node_class.NAME}] error: cannot start ROS: {error}", file=sys.stderr,
              flush=True)
        return EXIT_CONFIG
    node = None
    code = EXIT_OK
    try:
        node = node_class(context, stop)
        code = node.run()
    except StartupError as error:
        files = parameter_files(argv)
        where = f" (parameters from {', '.join(files)})" if files else ""
        rclpy.logging.get_logger(node_class.NAME).fatal(f"{error}{where}")
        code = EXIT_CONFIG
    finally:
        if node is not None:
            node.destroy()
        context.try_shutdown()
    return code


def entry_point(node_class):
    """The console script of a node class: ``main(args=None) -> exit code``."""
    def main(args=None) -> int:
        return run(node_class, args)
    main.__doc__ = f"Console script of {node_class.NAME}: 0 done, 1 failure, 2 bad configuration."
    return main
