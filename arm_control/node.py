"""``arm_controller``: CTC or PD+G as a ROS 2 node (thin adapter over arm_control.controller).

Subscribes /joint_states (sensor_msgs/JointState) and /arm_controller/joint_trajectory
(trajectory_msgs/JointTrajectory, reliable, transient local, depth 1); answers every valid
state with one /effort_controller/commands (std_msgs/Float64MultiArray, N m, in the order
of the ``joints`` parameter), then, when ``publish_state`` is true, with three
sensor_msgs/JointState topics stamped with the state's sim time, names = joints:

- /arm_controller/controller_state/reference: position = q_d rad, velocity = qd_d rad/s,
  effort = qdd_d rad/s^2 (an acceleration, not a torque, in the effort field);
- /arm_controller/controller_state/error: position = e = q_d - q rad, velocity = de rad/s;
- /arm_controller/controller_state/output: effort = the commanded torque after saturation, N m.

A trajectory's header.stamp is the absolute sim time of its time zero (stamp 0 = sim time
0), unlike JTC where 0 means "now". kp, kv, control_law and gravity_compensation may be
changed at run time through the parameter service; they are validated first.
Commands only ever answer states: when no valid state comes for ``state_timeout`` wall s
(the simulator died) the controller logs once that it has stopped commanding, and once
again when states come back (a restarted simulator is answered from its first state).
A torque beyond a joint's effort limit is clipped to it, and the saturation is logged (at most
once a second, with a running count).
"""
from __future__ import annotations

import gc
import math
import sys
import time

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from arm_control.controller import START_POLICIES, Controller, stamp_seconds
from arm_control.laws import LAWS, MODES, GainError, sampled_pd_bounds, validate_gains
from arm_control.reference import JointTrajectory, TrajectoryError
from arm_ros.nodeutil import (ReasonLog, StartupError, declare, load_robot, reader_names,
                                 release, run_node, unmatched_readers)

RELIABLE = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
# Publisher history: a reliable writer keeping only the last sample drops what a slower
# reader (a recorder) has not acknowledged yet when the lockstep loop bursts ahead.
PUBLISHED = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # ~1 s at 1 kHz
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
BOUND_POLICIES = ("warn", "refuse")
POLL = 0.05  # s: longest blocking wait, so a signal is noticed promptly
RUNTIME = ("kp", "kv", "control_law", "gravity_compensation", "publish_state")


def trajectory_from_msg(msg) -> tuple[JointTrajectory, float]:
    """(JointTrajectory, start s) of a trajectory_msgs/JointTrajectory; TrajectoryError naming
    the field. Velocities/accelerations count only when every point has them."""
    names = list(msg.joint_names)
    n = len(names)
    points = msg.points
    if not points:
        raise TrajectoryError("points: expected at least one point, got none")
    times = [stamp_seconds(p.time_from_start.sec, p.time_from_start.nanosec) for p in points]
    arrays = {}
    for field in ("positions", "velocities", "accelerations"):
        lengths = [len(getattr(p, field)) for p in points]
        if field != "positions" and all(x == 0 for x in lengths):
            arrays[field] = None
            continue
        for i, length in enumerate(lengths):
            if length != n:
                extra = "" if field == "positions" else ", or none in every point"
                raise TrajectoryError(f"points[{i}].{field}: expected {n} values (one per joint "
                                      f"name{extra}), got {length}")
        arrays[field] = np.array([getattr(p, field) for p in points], dtype=float)
    trajectory = JointTrajectory(names, times, arrays["positions"], arrays["velocities"],
                                 arrays["accelerations"])
    return trajectory, stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)


class ControllerNode:
    """The node; ``run`` spins until SIGINT/SIGTERM and returns the exit code."""

    def __init__(self, context, stop):
        self.stop = stop
        self.node = rclpy.create_node("arm_controller", context=context)
        self.log = self.node.get_logger()
        self._read_parameters()
        n = self.core.n
        # load the compiled dynamics before the topics exist, not inside the first answer
        zero = np.zeros(n)
        self.core.robot.inverse_dynamics(zero, zero, zero, np.zeros(6))
        self.core.robot.gravity(zero)
        self.q = np.zeros(n)
        self.qd = np.zeros(n)
        self.measured = False
        self.index_cache: dict[tuple, np.ndarray | str] = {}
        self.reject_log = ReasonLog(self.log)
        self.cmd_pub = self.node.create_publisher(Float64MultiArray, "/effort_controller/commands",
                                                  PUBLISHED)
        prefix = "/arm_controller/controller_state/"
        self.state_pubs = [self.node.create_publisher(JointState, prefix + x, PUBLISHED)
                           for x in ("reference", "error", "output")]
        self.node.create_subscription(JointState, "/joint_states", self._on_state, RELIABLE)
        self.node.create_subscription(JointTrajectoryMsg, "/arm_controller/joint_trajectory",
                                      self._on_trajectory, LATCHED)
        self.node.add_on_set_parameters_callback(self._on_set_parameters)
        self.cmd_msg = Float64MultiArray()
        self.cmd_msg.layout.dim = [MultiArrayDimension(label="joints", size=n, stride=n)]
        self.state_msgs = [JointState() for _ in range(3)]
        for msg in self.state_msgs:
            msg.name = self.joints
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self.last_stamp = None  # (sec, nanosec) of the last state answered
        self.readers_ready = False
        # saturation at the effort limits is reported (at most once a second) and counted
        self.limited = bool(np.isfinite(self.core.effort_limits).any())
        self.saturated = 0
        self.saturation_logged = -math.inf
        self.state_at = None      # time.monotonic() of the newest valid state
        self.states_lost = False  # state_timeout passed without a valid state (logged once)

    # -- parameters -----------------------------------------------------------
    def _read_parameters(self):
        node = self.node
        robot = load_robot(declare(node, "robot_description_file", "",
                                   "controller's own robot YAML; '' = config/robot.yaml, "
                                   "relative to config/", read_only=True))
        n = robot.n
        law = declare(node, "control_law", "ctc", "ctc | pdg")
        if law not in LAWS:
            raise StartupError(f"control_law: expected one of {list(LAWS)}, got {law!r}")
        kp = declare(node, "kp", [900.0] * n, "proportional gains (CTC 1/s^2, PD+G N m/rad)")
        kv = declare(node, "kv", [60.0] * n, "derivative gains (CTC 1/s, PD+G N m s/rad)")
        try:
            validate_gains(kp, kv, n)
        except GainError as error:
            raise StartupError(str(error)) from None
        joints = declare(node, "joints", list(robot.joint_names),
                         "joint order of the commands; a permutation of the model's joints",
                         read_only=True)
        if sorted(joints) != sorted(robot.joint_names) or len(set(joints)) != len(joints):
            raise StartupError(f"joints: expected a permutation of the model's joints "
                               f"{robot.joint_names}, got {joints}")
        gravity = declare(node, "gravity_compensation", True, "PD+G: add G(q) (false = plain PD)")
        self.publish_state = declare(node, "publish_state", True,
                                     "publish /arm_controller/controller_state/*")
        self.wait_for_trajectory = declare(node, "wait_for_trajectory", False,
                                           "publish no command before a trajectory arrives",
                                           read_only=True)
        self.wait_for_readers = reader_names(declare(
            node, "wait_for_readers", [], "answer states only once these nodes (a recorder that "
            "must miss nothing) read the commands and the controller-state topics, besides the "
            "simulator", read_only=True, empty="string"), "wait_for_readers")
        self.state_timeout = declare(
            node, "state_timeout", 1.0, "wall s without a valid /joint_states after which the "
            "controller logs that it has stopped commanding (0 = never)", read_only=True)
        if not (math.isfinite(self.state_timeout) and self.state_timeout >= 0.0):
            raise StartupError(f"state_timeout: expected a finite time >= 0 s, "
                               f"got {self.state_timeout!r}")
        tolerance = declare(node, "start_tolerance", 0.1,
                            "rad: largest accepted gap between a trajectory's first point and q",
                            read_only=True)
        on_start = declare(node, "on_start_error", "accept",
                           "accept (with a warning) | reject a trajectory starting far away",
                           read_only=True)
        if on_start not in START_POLICIES:
            raise StartupError(f"on_start_error: expected one of {list(START_POLICIES)}, "
                               f"got {on_start!r}")
        if not (tolerance >= 0.0):
            raise StartupError(f"start_tolerance: expected an angle >= 0 rad, got {tolerance!r}")
        self.rate_hz = declare(node, "rate_hz", 1000.0, "loop rate, Hz, for the sampled-PD check",
                               read_only=True)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise StartupError(f"rate_hz: expected a finite rate > 0 Hz, got {self.rate_hz!r}")
        self.loop_mode = declare(node, "loop_mode", "lockstep",
                                 "lockstep | realtime: for the sampled-PD check", read_only=True)
        if self.loop_mode not in MODES:
            raise StartupError(f"loop_mode: expected one of {list(MODES)}, got {self.loop_mode!r}")
        self.on_bound = declare(node, "on_sampling_bound", "warn",
                                "warn | refuse (exit 2) when PD+G's Kv T / B_ii passes its bound",
                                read_only=True)
        if self.on_bound not in BOUND_POLICIES:
            raise StartupError(f"on_sampling_bound: expected one of {list(BOUND_POLICIES)}, "
                               f"got {self.on_bound!r}")
        wrench = declare(node, "wrench", [0.0] * 6, "flange wrench CTC compensates: [F N, M N m], "
                         "base frame, flange on environment; zeros = not told", read_only=True)
        if len(wrench) != 6 or not all(math.isfinite(x) for x in wrench):
            raise StartupError(f"wrench: expected 6 finite numbers, got {wrench}")
        w_start = declare(node, "wrench_start", 0.0, "s", read_only=True)
        w_stop = declare(node, "wrench_stop", 0.0, "s (0 = never)", read_only=True)
        known = None
        if any(wrench):
            w = np.array(wrench, dtype=float)
            zero = np.zeros(6)
            known = (lambda t: w if t >= w_start and not (w_stop and t >= w_stop) else zero)
        self.joints = list(joints)
        self.core = Controller(robot, law, kp, kv, gravity=gravity, wrench=known,
                               start_tolerance=tolerance, on_start_error=on_start)
        # commands and states in ``joints`` order; the core works in the model's order
        self.out_order = np.array([robot.joint_names.index(x) for x in self.joints], dtype=np.intp)
        self.log.info(f"{law} on {robot.name} ({robot.source}), joints {self.joints}")
        self._check_sampling(law, np.asarray(kv, dtype=float))

    def _check_sampling(self, law: str, kv: np.ndarray) -> bool:
        """PD+G's sampled stability bound at q = 0 (see laws.sampled_pd_bounds); True if met."""
        if law != "pdg":
            return True
        bad = sampled_pd_bounds(self.core.robot, np.zeros(self.core.n), kv, self.rate_hz,
                                self.loop_mode)
        for i, ratio, bound in bad:
            text = (f"kv[{i}]: {self.core.joint_names[i]} has Kv T / B_ii = {ratio:.3g} "
                    f">= {bound:g} "
                    f"at {self.rate_hz:g} Hz {self.loop_mode}: sampled PD+G will diverge on this "
                    f"joint (lower kv, raise the rate, or use ctc)")
            if self.on_bound == "refuse":
                raise StartupError(text)
            self.log.warning(text)
        return not bad

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        unknown = [x for x in values if x not in RUNTIME]
        if unknown:
            return SetParametersResult(successful=False,
                                       reason=f"{unknown[0]}: cannot change at run time")
        law = values.get("control_law", self.core.law)
        if law not in LAWS:
            return SetParametersResult(successful=False,
                                       reason=f"control_law: expected one of {list(LAWS)}, "
                                              f"got {law!r}")
        try:
            kp, kv = validate_gains(values.get("kp", self.core.kp), values.get("kv", self.core.kv),
                                    self.core.n)
        except GainError as error:
            return SetParametersResult(successful=False, reason=str(error))
        if law == "pdg" and self.on_bound == "refuse":
            if sampled_pd_bounds(self.core.robot, np.zeros(self.core.n), kv, self.rate_hz,
                                 self.loop_mode):
                return SetParametersResult(successful=False, reason="kv: beyond the sampled "
                                           "PD+G stability bound (on_sampling_bound = refuse)")
        else:
            self._check_sampling(law, kv)
        self.core.set_law(law)
        self.core.set_gains(kp, kv)
        if "gravity_compensation" in values:
            self.core.gravity = bool(values["gravity_compensation"])
        if "publish_state" in values:
            self.publish_state = bool(values["publish_state"])
        self.log.info(f"parameters changed: {sorted(values)}")
        return SetParametersResult(successful=True)

    # -- messages -------------------------------------------------------------
    def _state_order(self, names) -> np.ndarray | str:
        """Indices that put a JointState's arrays in the model's order, or the rejection reason."""
        key = tuple(names)
        cached = self.index_cache.get(key)
        if cached is not None:
            return cached
        model = self.core.joint_names
        if len(set(key)) != len(key):
            dup = sorted({x for x in key if key.count(x) > 1})[0]
            result = f"name: duplicated joint {dup!r}"
        elif any(x not in model for x in key):
            result = f"name: unknown joint {[x for x in key if x not in model][0]!r}, " \
                     f"expected {model}"
        elif any(x not in key for x in model):
            result = f"name: missing joint {[x for x in model if x not in key][0]!r}, " \
                     f"expected {model}"
        else:
            result = np.array([key.index(x) for x in model], dtype=np.intp)
        if len(self.index_cache) < 64:
            self.index_cache[key] = result
        return result

    def _reject_state(self, reason: str):
        self.reject_log(f"/joint_states rejected: {reason}; no command for this state")

    def _on_state(self, msg):
        order = self._state_order(msg.name)
        if isinstance(order, str):
            return self._reject_state(order)
        m = len(msg.name)
        if len(msg.position) != m or len(msg.velocity) != m:
            return self._reject_state(f"position/velocity: expected {m} values each (one per "
                                      f"name), got {len(msg.position)} and {len(msg.velocity)}")
        q = np.asarray(msg.position)[order]
        qd = np.asarray(msg.velocity)[order]
        if not (all(map(math.isfinite, msg.position)) and all(map(math.isfinite, msg.velocity))):
            for label, values in (("position", q), ("velocity", qd)):
                finite = np.isfinite(values)
                if not finite.all():
                    i = int(np.argmin(finite))
                    return self._reject_state(f"{label} of {self.core.joint_names[i]}: expected "
                                              f"a finite value, got {float(values[i])!r}")
        self.q, self.qd, self.measured = q, qd, True
        self.state_at = time.monotonic()
        if self.states_lost:
            self.states_lost = False
            self.log.info(f"/joint_states again at sim time {msg.header.stamp.sec}."
                          f"{msg.header.stamp.nanosec:09d} s: commanding")
        if self.wait_for_trajectory and self.core.trajectory is None:
            return
        if not self.readers_ready:
            # unanswered, the lockstep simulator re-sends this state: answer once every reader
            # (the simulator, and a recorder that must miss nothing) is matched
            self.readers_ready = self.cmd_pub.get_subscription_count() > 0 and not any(
                unmatched_readers(self.node, pub.topic_name, self.wait_for_readers)
                for pub in (self.cmd_pub, *self.state_pubs))
            if not self.readers_ready:
                return
        stamp = msg.header.stamp
        key = (stamp.sec, stamp.nanosec)
        if key == self.last_stamp:  # a lockstep re-send of a state already answered
            return
        if self.last_stamp is not None and key < self.last_stamp:
            self.log.warning(f"sim time went back to {key[0]}.{key[1]:09d} s: the simulator "
                             f"restarted; holding its first position again")
            self.core.restart()
        self.last_stamp = key
        out = self.core.update(stamp_seconds(stamp.sec, stamp.nanosec), q, qd)
        tau = out.tau
        if not np.isfinite(tau).all():
            self.reject_log(f"computed torque is not finite ({tau.tolist()}); nothing "
                            f"published (check the model and gains)")
            return
        if self.limited and (tau != out.tau_raw).any():
            self._report_saturation(out.tau_raw)
        order_out = self.out_order
        self.cmd_msg.data = tau[order_out].tolist()
        self.cmd_pub.publish(self.cmd_msg)
        # a topic nobody reads is not built (~20 us a cycle without a recorder): DDS would
        # send it to no one, and a reader matched later never gets old samples (volatile)
        if self.publish_state and any(pub.get_subscription_count() for pub in self.state_pubs):
            ref, err, output = self.state_msgs
            for m_ in self.state_msgs:
                m_.header.stamp = stamp
            ref.position = out.q_d[order_out].tolist()
            ref.velocity = out.qd_d[order_out].tolist()
            ref.effort = out.qdd_d[order_out].tolist()
            err.position = out.e[order_out].tolist()
            err.velocity = out.de[order_out].tolist()
            output.effort = self.cmd_msg.data
            for pub, m_ in zip(self.state_pubs, self.state_msgs):
                pub.publish(m_)

    def _report_saturation(self, tau_raw: np.ndarray) -> None:
        """The law asked more than an effort limit: the command is clipped, tracking suffers."""
        self.saturated += 1
        now = time.monotonic()
        if now - self.saturation_logged < 1.0:
            return
        self.saturation_logged = now
        limits = self.core.effort_limits
        i = int(np.argmax(np.abs(tau_raw) - limits))
        self.log.warning(f"torque saturated: {self.core.joint_names[i]} at its effort limit "
                         f"{limits[i]:g} N m (the law asked {tau_raw[i]:.6g} N m); "
                         f"{self.saturated} saturated commands so far")

    def _on_trajectory(self, msg):
        try:
            trajectory, start = trajectory_from_msg(msg)
            warning = self.core.set_trajectory(trajectory, start,
                                               self.q if self.measured else None)
        except TrajectoryError as error:
            self.log.error(f"/arm_controller/joint_trajectory rejected: {error}; "
                           f"the current reference stays")
            return
        if warning:
            self.log.warning(f"/arm_controller/joint_trajectory: {warning}")
        self.log.info(f"trajectory accepted: {len(trajectory.times)} points over "
                      f"{trajectory.duration:g} s from sim time {start:.6f} s")

    def run(self) -> int:
        gc.collect()
        gc.freeze()  # no collector stalls in the loop (the start-up objects are never freed)
        while not self.stop:
            self.executor.spin_once(timeout_sec=POLL)
            self._check_state_timeout()
        return 0

    def _check_state_timeout(self) -> None:
        """Commands only answer states: say so once when none came for state_timeout s."""
        if (self.state_timeout and self.state_at is not None and not self.states_lost
                and time.monotonic() - self.state_at > self.state_timeout):
            self.states_lost = True
            self.log.warning(f"no valid /joint_states for state_timeout = {self.state_timeout:g} s"
                             f": no commands are published until the simulator is back")

    def destroy(self):
        release(self.node, self.executor, (self.cmd_pub, *self.state_pubs))


def main(args=None) -> int:
    """Console script: 0 when done or signalled, 2 on a start-up error (see run_node)."""
    return run_node("arm_controller", ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
