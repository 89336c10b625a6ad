"""``arm_simulator``: the plant as a ROS 2 node (thin adapter over arm_sim.plant).

Publishes /joint_states (sensor_msgs/JointState, reliable, depth 1: name, position rad,
velocity rad/s, effort = the torque tau of eq. (30) applied over the period that just
ended, N m, zero in the first state; stamped with sim time) and /clock; applies
/effort_controller/commands (std_msgs/Float64MultiArray, one torque per joint in the
plant's joint order, N m).

lockstep: publish state k, wait for the command that answers it (the first valid command
received after the publish; up to startup_timeout for step 0, command_timeout later), then
integrate step k. realtime: step on the wall clock at rate_hz with the newest command
(zero-order hold), counting overruns, late answers and stale commands. Either way the
node exits 0 once sim time reaches ``duration`` (0 = forever), after logging
"duration reached".
"""
from __future__ import annotations

import functools
import gc
import json
import math
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from arm_ros.nodeutil import (LatencyRecord, ReasonLog, StartupError, declare, float_list,
                                 load_robot, reader_names, release, run_node,
                                 unmatched_readers)
from arm_sim.disturbance import DISTURBANCE_KINDS, Disturbance, FlangeWrench, InputError
from arm_sim.integrate import INTEGRATORS
from arm_sim.plant import Plant, PlantDivergence

MODES = ("lockstep", "realtime")
TIMEOUT_POLICIES = ("hold", "zero")
DIVERGENCE_POLICIES = ("exit", "freeze")
RELIABLE = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
# Publisher history: a reliable writer keeping only the last sample drops what a slower
# reader (a recorder) has not acknowledged yet when the lockstep loop bursts ahead.
PUBLISHED = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # ~1 s at 1 kHz
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as rclpy's TimeSource
POLL = 0.05  # s: longest blocking wait, so a signal is noticed promptly
REPUBLISH = 0.2  # s: lockstep re-sends an unanswered state this often


def _choice(name: str, value: str, options) -> str:
    if value not in options:
        raise StartupError(f"{name}: expected one of {list(options)}, got {value!r}")
    return value


def _positive(name: str, value: float, allow_zero: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        expected = ">= 0" if allow_zero else "> 0"
        raise StartupError(f"{name}: expected a finite number {expected}, got {value!r}")
    return value


class Simulator:
    """The node and its loop; ``run`` returns the process exit code."""

    def __init__(self, context, stop):
        self.stop = stop
        self.node = rclpy.create_node("arm_simulator", context=context)
        self.log = self.node.get_logger()
        self._read_parameters()
        n = self.plant.robot.n
        self.names = list(self.plant.robot.joint_names)
        self.command = np.zeros(n)
        self.received = np.zeros(n)
        self.fresh = False        # a valid command arrived since the last state was published
        self.received_at = None   # perf_counter() of the newest valid command
        self.ever_commanded = False
        self.rejected = 0
        self.reject_log = ReasonLog(self.log)
        self.answered = True
        self.published_at = 0.0
        self.latencies = None  # LatencyRecord in realtime mode
        self.diverged = None
        self.js_pub = self.node.create_publisher(JointState, "/joint_states", PUBLISHED)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.cmd_sub = self.node.create_subscription(
            Float64MultiArray, "/effort_controller/commands", self._on_command, RELIABLE)
        self.state_msg = JointState()
        self.state_msg.name = self.names
        self.state_msg.effort = [0.0] * n
        self.clock_msg = Clock()
        # the arm for robot_state_publisher and RViz, as the URDF of the plant's description
        from arm_model.urdf import robot_urdf
        self.description_pub = self.node.create_publisher(String, "/robot_description", LATCHED)
        self.description_pub.publish(String(data=robot_urdf(self.plant.robot)))
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        # load the compiled dynamics now, not inside the first step
        robot = self.plant.robot
        robot.forward_dynamics(self.plant.q, self.plant.qd, np.zeros(n), np.zeros(6))

    # -- parameters ---------------------------------------------------------
    def _read_parameters(self):
        # read once at start: none can change at run time (read-only)
        decl = functools.partial(declare, self.node, read_only=True)
        robot = load_robot(decl("robot_description_file", "", "plant's robot YAML; '' = "
                                "config/robot.yaml, relative to config/"))
        n = robot.n
        rate = _positive("rate_hz", decl("rate_hz", 1000.0, "control rate, Hz"))
        self.mode = _choice("mode", decl("mode", "lockstep", "lockstep | realtime"), MODES)
        q0 = decl("initial_positions", [0.0] * n, "initial joint positions, rad")
        qd0 = decl("initial_velocities", [], "initial joint velocities, rad/s ([] = 0)")
        self.duration = _positive("duration", decl("duration", 0.0,
                                                      "sim time to run, s (0 = forever)"), True)
        self.policy = _choice("on_command_timeout", decl(
            "on_command_timeout", "hold", "hold (last torque) | zero"), TIMEOUT_POLICIES)
        self.command_timeout = _positive("command_timeout", decl(
            "command_timeout", 0.5, "lockstep: wall s to wait for an answer; realtime: "
            "oldest usable command, s"))
        self.startup_timeout = _positive("startup_timeout", decl(
            "startup_timeout", 30.0, "wall s to wait for the answer to the first state"))
        self.wait_for_readers = reader_names(decl(
            "wait_for_readers", [], "start only once these nodes (a recorder that must miss "
            "nothing) read /joint_states, besides the controller", empty="string"),
            "wait_for_readers")
        self.stop_on_timeout = decl("stop_on_command_timeout", False,
                                       "exit (code 2) instead of going on after a timeout")
        integrator = _choice("integrator", decl("integrator", "rk4", "rk4 | dop853"),
                             INTEGRATORS)
        substeps = decl("substeps", 1, "integrator sub-steps per control period")
        if substeps < 1:
            raise StartupError(f"substeps: expected an integer >= 1, got {substeps}")
        velocity_factor = decl("divergence_velocity_factor", 10.0,
                                  "divergence when |qd| exceeds this x the velocity limit")
        if not (math.isfinite(velocity_factor) and velocity_factor > 1.0):
            raise StartupError(f"divergence_velocity_factor: expected a number > 1, "
                               f"got {velocity_factor!r}")
        self.on_divergence = _choice("on_divergence", decl(
            "on_divergence", "exit", "exit (code 1) | freeze (stop stepping, stay up)"),
            DIVERGENCE_POLICIES)
        self.stats_file = decl("stats_file", "", "write run statistics as JSON here "
                                  "at exit ('' = no)")
        try:
            disturbance = Disturbance(
                kind=_choice("disturbance_type", decl("disturbance_type", "none",
                                                         " | ".join(DISTURBANCE_KINDS)),
                             DISTURBANCE_KINDS),
                magnitude=decl("disturbance_magnitude", [0.0] * n,
                                  "per joint N m (amplitude, or standard deviation for noise)"),
                start=decl("disturbance_start", 0.0, "s"),
                frequency=decl("disturbance_frequency", 0.0, "Hz (sine)"),
                seed=decl("disturbance_seed", 0, "noise generator seed"), n=n)
            wrench = FlangeWrench(decl("wrench", [0.0] * 6,
                                          "[Fx, Fy, Fz, Mx, My, Mz] N, N m, base frame, exerted "
                                          "by the flange on the environment"),
                                  decl("wrench_start", 0.0, "s"),
                                  decl("wrench_stop", 0.0, "s (0 = never)"))
        except InputError as error:
            raise StartupError(str(error)) from None
        try:
            self.plant = Plant(robot, float_list(q0), float_list(qd0) if qd0 else None,
                               rate_hz=rate, integrator=integrator, substeps=substeps,
                               disturbance=disturbance, wrench=wrench,
                               velocity_factor=velocity_factor)
        except ValueError as error:
            raise StartupError(str(error)) from None
        self.steps = int(round(self.duration * rate)) if self.duration else None
        self.log.info(f"{robot.name} ({n} joints, {robot.source}), {self.mode} at {rate:g} Hz, "
                      f"{integrator} x{substeps}, duration {self.duration:g} s")

    # -- messages -----------------------------------------------------------
    def _on_command(self, msg):
        data = msg.data
        n = self.plant.robot.n
        if len(data) != n:
            self._reject(f"data: expected {n} torques (N m) in the order {self.names}, "
                         f"got {len(data)} values")
            return
        if not all(map(math.isfinite, data)):
            values = np.asarray(data, dtype=float)
            i = int(np.argmin(np.isfinite(values)))
            self._reject(f"data[{i}] ({self.names[i]}): expected a finite torque, "
                         f"got {float(values[i])!r}")
            return
        self.received[:] = data
        self.received_at = time.perf_counter()
        self.fresh = True
        self.ever_commanded = True
        if not self.answered:  # the first command after a publish is its answer
            self.answered = True
            if self.latencies is not None:
                self.latencies.add(self.received_at - self.published_at)

    def _reject(self, reason: str):
        self.rejected += 1
        self.reject_log(f"/effort_controller/commands rejected: {reason}; the previous torque "
                        f"stays")

    def _publish_state(self, tau_applied):
        time_ns = self.plant.time_ns
        sec, nanosec = divmod(time_ns, 1_000_000_000)
        stamp = self.state_msg.header.stamp
        stamp.sec, stamp.nanosec = sec, nanosec
        self.state_msg.position = self.plant.q.tolist()
        self.state_msg.velocity = self.plant.qd.tolist()
        self.state_msg.effort = tau_applied.tolist()
        self.fresh = False
        self.answered = False
        self.published_at = time.perf_counter()
        self.js_pub.publish(self.state_msg)
        if self.clock_pub.get_subscription_count():  # unread, it would reach no one
            self.clock_msg.clock.sec, self.clock_msg.clock.nanosec = sec, nanosec
            self.clock_pub.publish(self.clock_msg)

    def _unmatched(self) -> list[str]:
        """Who is still missing: the controller (someone reads the states and publishes
        commands) and the nodes of wait_for_readers; [] once discovery is done."""
        missing = [] if (self.js_pub.get_subscription_count() > 0
                         and self.cmd_sub.get_publisher_count() > 0) else ["a controller"]
        return missing + unmatched_readers(self.node, self.js_pub.topic_name,
                                           self.wait_for_readers)

    def _wait_for_controller(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not self.stop and (missing := self._unmatched()):
            if time.monotonic() > deadline:
                self.log.warning(f"not matched within startup_timeout = "
                                 f"{self.startup_timeout:g} s: {', '.join(missing)}; "
                                 f"starting anyway")
                return False
            self.executor.spin_once(timeout_sec=POLL)
        return not self.stop

    # -- loops ----------------------------------------------------------------
    def run(self) -> int:
        self.latencies = LatencyRecord() if self.mode == "realtime" else None
        self.late = self.overruns = self.stale = self.timeouts = 0
        self.loop_end = None  # perf_counter() once duration is reached
        self.drain_s = 0.0    # wall s then spent waiting for the readers' acknowledgements
        self.drained = None   # whether every reader acknowledged every state within 1 s
        self.wall_start = time.perf_counter()
        gc.collect()
        gc.freeze()  # no collector stalls in the loop (the start-up objects are never freed)
        if not self._wait_for_controller(self.startup_timeout) and self.stop:
            return 0
        self.wall_start = time.perf_counter()  # the loop's own time, without discovery
        try:
            code = self._lockstep() if self.mode == "lockstep" else self._realtime()
        finally:
            self._write_stats()
        return code

    def _finished(self) -> bool:
        if self.steps is not None and self.plant.k >= self.steps:
            self.loop_end = time.perf_counter()
            # let the last states reach their readers (a recorder) before the writer goes away;
            # an idle reader acknowledges only at the writer's next heartbeat
            self.drained = self.js_pub.wait_for_all_acked(Duration(seconds=1.0))
            self.drain_s = time.perf_counter() - self.loop_end
            self.log.info(f"duration reached: {self.duration:g} s of sim time in "
                          f"{self.loop_end - self.wall_start:.3f} s wall time "
                          f"({self.plant.k} steps), then {self.drain_s:.3f} s for the readers' "
                          f"acknowledgements")
            return True
        return False

    def _step(self, command) -> np.ndarray | None:
        """Integrate one period; None after a divergence (logged)."""
        try:
            return self.plant.step(command)
        except PlantDivergence as error:
            self.log.error(f"{error}; the plant is stopped")
            self.diverged = str(error)
            return None

    def _lockstep(self) -> int:
        tau = np.zeros(self.plant.robot.n)
        timed_out = False
        while not self.stop:
            self._publish_state(tau)
            if self._finished():
                return 0
            timeout = self.startup_timeout if self.plant.k == 0 else self.command_timeout
            if self._await_answer(timeout):
                self.command[:] = self.received
                if timed_out:
                    self.log.info(f"commands resumed at t = {self.plant.t:.6f} s")
                timed_out = False
            elif self.stop:
                break
            else:
                self.timeouts += 1
                if not timed_out:  # once per episode, not once per step
                    self.log.warning(f"no command within {timeout:g} s at t = {self.plant.t:.6f} s;"
                                     f" on_command_timeout = {self.policy}")
                timed_out = True
                if self.policy == "zero":
                    self.command[:] = 0.0
                if self.stop_on_timeout:
                    self.log.error("stopping: stop_on_command_timeout is set")
                    return 2
            tau = self._step(self.command)
            if tau is None:
                return self._diverged()
        return 0

    def _await_answer(self, timeout: float) -> bool:
        """Spin until a valid command arrives after the last publish, or ``timeout`` wall s.

        While no answer comes the state is published again every REPUBLISH s: a controller
        that matched late or restarted gets it (the controller answers each stamp once).
        """
        deadline = time.perf_counter() + timeout
        republish = time.perf_counter() + REPUBLISH
        while not self.fresh:
            now = time.perf_counter()
            if now >= deadline or self.stop:
                return False
            self.executor.spin_once(timeout_sec=min(deadline - now, POLL))
            if not self.fresh and time.perf_counter() >= republish:
                republish = time.perf_counter() + REPUBLISH
                self.js_pub.publish(self.state_msg)
        return True

    def _realtime(self) -> int:
        period = self.plant.dt
        tau = np.zeros(self.plant.robot.n)
        stale_logged = False
        # the wall clock starts once the controller has answered state 0 (or startup_timeout
        # passed): a controller still loading must not find the arm already fallen
        self._publish_state(tau)
        if self._await_answer(self.startup_timeout):
            self.command[:] = self.received
        elif self.stop:
            return 0
        else:
            self.log.warning(f"no answer to the first state within startup_timeout = "
                             f"{self.startup_timeout:g} s; starting the clock anyway")
        self.latencies.clear()
        tick = time.perf_counter()
        first = True
        while not self.stop:
            if not first:
                self._publish_state(tau)
            first = False
            if self._finished():
                return 0
            tick += period
            while not self.stop:
                now = time.perf_counter()
                if now >= tick:
                    break
                self.executor.spin_once(timeout_sec=min(tick - now, POLL))
            now = time.perf_counter()
            if now - tick > period:  # a whole period lost: count it, do not try to catch up
                self.overruns += 1
                tick = now
            if not self.answered:
                self.late += 1
            if self.ever_commanded and now - self.received_at <= self.command_timeout:
                self.command[:] = self.received
                if stale_logged:
                    self.log.info(f"fresh commands again at t = {self.plant.t:.6f} s")
                stale_logged = False
            else:
                self.stale += 1
                if self.ever_commanded and not stale_logged:
                    self.log.warning(f"newest command older than command_timeout = "
                                     f"{self.command_timeout:g} s at t = {self.plant.t:.6f} s; "
                                     f"on_command_timeout = {self.policy}")
                    stale_logged = True
                    if self.stop_on_timeout:
                        self.log.error("stopping: stop_on_command_timeout is set")
                        return 2
                if self.policy == "zero":
                    self.command[:] = 0.0
            tau = self._step(self.command)
            if tau is None:
                return self._diverged()
        return 0

    def _diverged(self) -> int:
        if self.on_divergence == "exit":
            return 1
        while not self.stop:  # freeze: stay up, publish nothing more
            self.executor.spin_once(timeout_sec=POLL)
        return 0

    def _write_stats(self):
        if not self.stats_file:
            return
        latencies = self.latencies
        answers = latencies.count if latencies is not None else 0
        end = self.loop_end if self.loop_end is not None else time.perf_counter()
        stats = {"mode": self.mode, "steps": self.plant.k,
                 "loop_wall_s": end - self.wall_start, "drain_s": self.drain_s,
                 "drained": self.drained,
                 "timeouts": self.timeouts, "late": self.late, "overruns": self.overruns,
                 "stale": self.stale, "rejected": self.rejected, "diverged": self.diverged,
                 "answers": answers}
        if answers:
            stats.update({f"latency_{k}_us": latencies.percentile(p)
                          for k, p in (("p50", 50), ("p99", 99), ("max", 100))})
        with open(self.stats_file, "w") as handle:
            json.dump(stats, handle, indent=1)

    def destroy(self):
        release(self.node, self.executor, (self.js_pub,))


def main(args=None) -> int:
    """Console script: 0 when done or signalled, 2 on a start-up error (see run_node)."""
    return run_node("arm_simulator", Simulator, args)


if __name__ == "__main__":
    sys.exit(main())
