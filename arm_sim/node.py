"""``arm_simulator``: the plant as a ROS 2 node (an adapter over arm_sim.plant and arm_sim.loop).

Publishes /joint_states (effort = the torque applied over the period that just ended, zero in
the first state; stamped with sim time), /clock while someone reads it, and the URDF on
/robot_description; applies /effort_controller/commands (topics and QoS:
``arm_ros.contract``; parameters: ``arm_sim.parameters``, all read-only).

The initial state is published as soon as the node is up, and again every 0.2 s while the
plant's step compiles (a first start after an install says so: tens of seconds) and while the
simulator waits (once, in its log, it says for whom and how long): for a controller (a
reader of /joint_states that publishes commands) and the nodes of ``wait_for_readers``, at
most ``startup_timeout`` s. lockstep: publish state k, wait for the command that answers it
(the first valid command after the publish; ``command_timeout`` s), then step; with no
controller ever matched, step on the wall clock at rate_hz instead; realtime: step on the
wall clock at rate_hz with the newest command, warn (throttled) while the loop falls behind,
and log a summary at the end. When, how long and with which command each period steps, and
what is said about it, is the policy of ``arm_sim.loop`` (``LockstepPacer``,
``RealtimePacer``; without an answer in time ``SteppingPolicy`` applies
``on_command_timeout``; a step the plant refuses, ``on_divergence``): this node only spins,
steps, publishes and logs what they say. The node exits 0 once sim time reaches ``duration``
(0 = forever), 1 at once on a divergence with ``on_divergence: exit``, 1 at the duration when
a step was refused in the run (``on_divergence: freeze``: it stays up meanwhile), and 1 on a
timeout with ``stop_on_command_timeout``.
"""
from __future__ import annotations

import gc
import json
import math
import sys
import threading
import time

import numpy as np
from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from arm_model.paths import ConfigFileNotFound
from arm_model.warmup import KINEMATICS, announce
from arm_model.urdf import joint_transforms, robot_urdf
from arm_ros import contract, messages
from arm_ros.node import (EXIT_FAILURE, POLL, ReasonLog, StartupError, SuiteNode, entry_point,
                          load_robot)
from arm_sim.disturbance import Disturbance, FlangeWrench, InputError
from arm_sim.loop import LockstepPacer, RealtimePacer, RunStats, SteppingPolicy
from arm_sim.parameters import SCHEMA
from arm_sim.plant import Plant
from arm_sim.warmup import PLANT, compile_plant

REPUBLISH = 0.2  # s: an unanswered state is published again this often


def _scenario_start(value: str, robot) -> list[float]:
    from arm_planner.scenario import start_positions
    try:
        return start_positions(value, robot)
    except (ConfigFileNotFound, ValueError) as error:  # ScenarioError names file and key
        raise StartupError(f"scenario_file: {error}") from None


class Simulator(SuiteNode):
    NAME = contract.SIMULATOR
    SCHEMA = SCHEMA

    def configure(self, v: dict) -> None:
        robot = load_robot(v["robot_description_file"])
        self.joint_values(v, robot.n)
        n = robot.n
        q0 = v["initial_positions"]
        if not q0 and v["scenario_file"]:
            with announce(self.log.info, KINEMATICS, "the kinematics of the scenario's start"):
                q0 = _scenario_start(v["scenario_file"], robot)
        q0 = q0 or [0.0] * n
        try:
            disturbance = Disturbance(kind=v["disturbance_type"],
                                      magnitude=v["disturbance_magnitude"],
                                      start=v["disturbance_start"],
                                      frequency=v["disturbance_frequency"],
                                      seed=v["disturbance_seed"], n=n)
            wrench = FlangeWrench(v["wrench"], v["wrench_start"], v["wrench_stop"])
            self.plant = Plant(robot, q0, v["initial_velocities"] or None, rate_hz=v["rate_hz"],
                               integrator=v["integrator"], substeps=v["substeps"],
                               disturbance=disturbance, wrench=wrench,
                               velocity_factor=v["divergence_velocity_factor"])
        except (InputError, ValueError) as error:
            raise StartupError(str(error)) from None
        self.policy = SteppingPolicy(self.plant, v["on_command_timeout"],
                                     on_divergence=v["on_divergence"])
        self.mode = v["mode"]
        self.duration = v["duration"]
        self.steps = int(round(self.duration * v["rate_hz"])) if self.duration else None
        self.log.info(f"{robot.name} ({n} joints, {robot.source}), {self.mode} at "
                      f"{v['rate_hz']:g} Hz, {v['integrator']} x{v['substeps']}, duration "
                      f"{self.duration:g} s, from q = {np.round(self.plant.q, 6).tolist()} rad")
        self._topics(robot)

    def _topics(self, robot) -> None:
        n = robot.n
        self.names = list(robot.joint_names)
        self.received = np.zeros(n)  # the newest valid command, N m
        self.stats = RunStats(self.mode, self.plant.rate_hz)
        v = self.values
        if self.mode == "lockstep":
            self.pacer = LockstepPacer(self.stats, v["startup_timeout"], v["command_timeout"],
                                       v["on_command_timeout"], v["stop_on_command_timeout"])
        else:
            self.pacer = RealtimePacer(self.stats, v["command_timeout"],
                                       v["on_command_timeout"], v["stop_on_command_timeout"])
        self.diverged = None
        self.saturation_log = ReasonLog(self.log, level="warning")
        self.js_pub = self.publisher(contract.JOINT_STATES, JointState)
        self.clock_pub = self.publisher(contract.CLOCK_TOPIC, Clock)
        self.cmd_sub = self.subscription(contract.COMMANDS, Float64MultiArray, self._on_command)
        self.writers = [self.js_pub]
        self.state_msg = JointState(name=self.names, effort=[0.0] * n)
        self.clock_msg = Clock()
        # the arm for robot_state_publisher and RViz, as the URDF of the plant's description
        self.description_pub = self.publisher(contract.ROBOT_DESCRIPTION, String)
        self.description_pub.publish(String(data=robot_urdf(robot)))
        self.tf = self._tf_publisher(robot) if self.values["publish_tf"] else None

    def _tf_publisher(self, robot):
        """(publisher, message builder) of live /tf, or None where tf2_msgs is missing."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.log.info("publish_tf: tf2_msgs is not installed (a ROS 2 install has it), so "
                          "/tf is not published live; a run's recorder writes it into the bag")
            return None
        return self.publisher(contract.TF, TFMessage), (
            lambda q, stamp: messages.tf_msg(joint_transforms(robot, q), stamp))

    # -- messages -----------------------------------------------------------
    def _on_command(self, msg):
        data = msg.data
        n = len(self.names)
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
        self.pacer.command(time.perf_counter())

    def _reject(self, reason: str):
        self.stats.rejected += 1
        self.reject(f"{contract.COMMANDS.name} rejected: {reason}; the previous torque stays")

    def _publish_state(self, tau_applied):
        time_ns = self.plant.time_ns
        sec, nanosec = divmod(time_ns, 1_000_000_000)
        stamp = self.state_msg.header.stamp
        stamp.sec, stamp.nanosec = sec, nanosec
        self.state_msg.position = self.plant.q.tolist()
        self.state_msg.velocity = self.plant.qd.tolist()
        self.state_msg.effort = tau_applied.tolist()
        self.pacer.published(time.perf_counter())
        self.js_pub.publish(self.state_msg)
        if self.clock_pub.get_subscription_count():  # unread, it would reach no one
            self.clock_msg.clock.sec, self.clock_msg.clock.nanosec = sec, nanosec
            self.clock_pub.publish(self.clock_msg)
        if self.tf is not None and self.tf[0].get_subscription_count():
            self.tf[0].publish(self.tf[1](self.plant.q, stamp))

    def _controller_matched(self) -> bool:
        """A controller is there: someone reads the states and publishes commands."""
        return (self.js_pub.get_subscription_count() > 0
                and self.cmd_sub.get_publisher_count() > 0)

    def _missing(self) -> list[str]:
        """Who the start still waits for: a controller and the nodes of wait_for_readers;
        [] once all are there."""
        missing = [] if self._controller_matched() else ["a controller"]
        return missing + self.unmatched_readers(self.js_pub.topic_name,
                                                self.values["wait_for_readers"])

    def _spin_until(self, done, deadline: float, republish: bool = True) -> bool:
        """Spin (re-publishing the unanswered state every REPUBLISH s, unless told not to)
        until ``done()`` or the perf_counter ``deadline``; False on a timeout or a stop."""
        again = time.perf_counter() + REPUBLISH if republish else math.inf
        while not done():
            now = time.perf_counter()
            if now >= deadline or self.stop:
                return False
            self.spin(min(deadline - now, POLL))
            if time.perf_counter() >= again and not done():
                again = time.perf_counter() + REPUBLISH
                self.js_pub.publish(self.state_msg)
        return True

    def _compile_plant(self) -> threading.Event:
        """The first step must not compile inside the loop (tens of seconds after an install):
        compile it in a thread, so that this one keeps the initial state visible meanwhile (a
        reader matched after its first publish would get none). Set when done."""
        done = threading.Event()

        def compile_():
            try:
                with announce(self.log.info, PLANT,
                              "the plant's forward dynamics, RK4 step and end stops"):
                    compile_plant(self.plant)
            finally:  # should it fail, the first step compiles instead
                done.set()

        threading.Thread(target=compile_, name="compile_plant", daemon=True).start()
        return done

    def _start(self) -> bool:
        """Publish the initial state at once and keep it visible while the plant's step
        compiles, then while waiting for the controller and the named readers (at most
        startup_timeout s: a node's own compile does not count). True when they came."""
        timeout = self.values["startup_timeout"]
        self._publish_state(np.zeros(len(self.names)))
        compiled = self._compile_plant()
        self._spin_until(compiled.is_set, math.inf)
        if self.stop:
            return False
        deadline = time.perf_counter() + timeout
        if self.mode == "lockstep":
            self.pacer.start(time.perf_counter())
        missing = self._missing()
        if missing:
            topic = self.js_pub.topic_name
            whom = [f"a controller (a node reading {topic} that publishes "
                    f"{contract.COMMANDS.name})" if m == "a controller" else f"{m} reading {topic}"
                    for m in missing]
            self.log.info(f"published the initial state on {topic} (again every {REPUBLISH:g} s); "
                          f"waiting up to startup_timeout = {timeout:g} s for "
                          f"{' and '.join(whom)}")
        if self._spin_until(lambda: not self._missing(), deadline):
            if self.values["wait_for_readers"]:
                self.js_pub.publish(self.state_msg)  # the named readers are there: state 0 again
            return True
        if not self.stop:
            self.log.warning(f"not matched within startup_timeout = {timeout:g} s: "
                             f"{', '.join(self._missing())}; starting anyway with "
                             f"on_command_timeout = {self.policy.on_timeout} until a command "
                             f"comes")
        return False

    # -- loops ----------------------------------------------------------------
    def run(self) -> int:
        self.loop_end = None  # perf_counter() once duration is reached
        self.drain_s = 0.0    # wall s then spent waiting for the readers' acknowledgements
        self.drained = None   # whether every reader acknowledged every state within 1 s
        self.wall_start = time.perf_counter()
        gc.collect()
        gc.freeze()  # no collector stalls in the loop (the start-up objects are never freed)
        matched = self._start()
        if self.stop:
            return 0
        self.wall_start = time.perf_counter()  # the loop's own time, without discovery
        try:
            code = self._loop(matched)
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

    def _step(self, answer) -> np.ndarray | None:
        """One period through the stepping policy; the applied torque (zero over a frozen
        period), None when the run ends at a divergence (``on_divergence: exit``). What the
        policy says is logged; saturation at most once a second."""
        outcome = self.policy.step(answer)
        if outcome.saturated:
            self._report_saturation()
        self._say(outcome.events)
        if outcome.divergence is not None:
            self.diverged = self.diverged or str(outcome.divergence)
            if not outcome.frozen:
                return None
        return outcome.tau

    def _report_saturation(self) -> None:
        """A command beyond an effort limit is applied clipped: said, at most once a second."""
        self.stats.saturated += 1
        limits = self.plant.effort_limits
        command = self.policy.command
        i = int(np.argmax(np.abs(command) - limits))
        self.saturation_log(f"command saturated: {self.names[i]} at its effort limit "
                            f"{limits[i]:g} N m (commanded {command[i]:.6g} N m); "
                            f"{self.stats.saturated} saturated periods so far", key="saturated")

    def _say(self, events) -> None:
        for level, text in events:  # rclpy ties a severity to each line that logs
            if level == "error":
                self.log.error(text)
            elif level == "warning":
                self.log.warning(text)
            else:
                self.log.info(text)

    def _loop(self, matched: bool) -> int:
        """The run after the start: the pacer's periods, then in realtime the summary; the
        exit code."""
        if self.mode == "realtime" and not self._start_clock(matched):
            return 0
        code = self._periods()
        if self.mode == "realtime":
            end = self.loop_end or time.perf_counter()
            self.log.info(self.stats.summary(self.plant.k, end - self.wall_start,
                                             self._controller_matched()))
        if self.policy.frozen:
            self.log.error(f"{self.policy.frozen} steps of the run were refused and the arm "
                           f"stopped (on_divergence = freeze); the first: {self.diverged}")
            if self.loop_end is not None:  # the run reached its duration: it failed
                return EXIT_FAILURE
        return code

    def _start_clock(self, matched: bool) -> bool:
        """realtime: the wall clock starts once the controller has answered state 0 (a
        controller still loading must not find the arm already fallen); False on a stop."""
        startup = self.values["startup_timeout"]
        if not self._spin_until(lambda: self.pacer.answered,
                                time.perf_counter() + (startup if matched else 0.0)):
            if self.stop:
                return False
            if matched:
                self.log.warning(f"no answer to the first state within startup_timeout = "
                                 f"{startup:g} s; starting the clock anyway")
        self.pacer.start(time.perf_counter())
        return True

    def _periods(self) -> int:
        """Publish, wait as the pacer says, step with the command it says; 0 at the duration
        or on a stop, EXIT_FAILURE when the pacer stops the run or the plant diverges."""
        pacer = self.pacer
        republish = self.mode == "lockstep"  # an unanswered lockstep state is sent again
        tau = np.zeros(len(self.names))
        first = True
        while not self.stop:
            if not first:
                self._publish_state(tau)
            first = False
            if self._finished():
                return 0
            self._say(pacer.prepare(time.perf_counter(), self.plant.t, self._controller_matched))
            self._spin_until(lambda: pacer.ready, pacer.due, republish)
            if self.stop:
                break
            period = pacer.period(time.perf_counter(), self.plant.t)
            self._say(period.events)
            if period.stop:
                return EXIT_FAILURE
            tau = self._step(self.received.copy() if period.command else None)
            if tau is None:
                return EXIT_FAILURE
        return 0

    def _write_stats(self):
        path = self.values["stats_file"]
        if path:
            end = self.loop_end if self.loop_end is not None else time.perf_counter()
            stats = self.stats.as_dict(self.plant.k, loop_wall_s=end - self.wall_start,
                                       drain_s=self.drain_s, drained=self.drained,
                                       diverged=self.diverged, frozen=self.policy.frozen)
            with open(path, "w") as handle:
                json.dump(stats, handle, indent=1)


main = entry_point(Simulator)

if __name__ == "__main__":
    sys.exit(main())
