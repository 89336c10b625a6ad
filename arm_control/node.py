"""``arm_controller``: CTC or PD+G as a ROS 2 node (an adapter over arm_control.controller).

Subscribes /joint_states and /arm_controller/joint_trajectory; answers every valid state with
one /effort_controller/commands (N m, in the order of ``joints``) and, when ``publish_state``
is true and someone reads them, the three controller_state JointStates stamped with the
state's sim time (topics and QoS: ``arm_ros.contract``; parameters: ``arm_control.parameters``).

A trajectory's header.stamp is its time zero in sim time, as joint_trajectory_controller
reads it: 0 = now; one that ends before the current sim time is rejected, and so is one
stamped more than an hour after it (another clock's time: a wall-clock stamp), both times
said; one that started earlier is followed from its current sample (with a warning). The
current sim time is the latest state's stamp: a trajectory stamped other than 0 that comes
before any state waits for the first one to be checked. kp, kv, control_law,
gravity_compensation and publish_state may change at run time; a change is checked as at
start and refused, old values kept, when the sampled loop would diverge. Commands only ever
answer states: without a valid state for ``state_timeout`` s the controller says once that
it has stopped commanding. A torque beyond an effort limit is clipped and the saturation
logged (at most once a second, with a running count).
"""
from __future__ import annotations

import gc
import math
import sys
import time

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from arm_control.controller import Controller
from arm_control.laws import sampling_problems
from arm_control.parameters import SCHEMA
from arm_control.reference import JointTrajectory, TrajectoryError
from arm_model.warmup import LAWS, announce
from arm_ros import contract, messages
from arm_ros.node import ReasonLog, StartupError, SuiteNode, entry_point, load_robot
from arm_ros.params import ParameterError


def trajectory_from_msg(msg) -> tuple[JointTrajectory, float]:
    """(JointTrajectory, start s) of a trajectory_msgs/JointTrajectory; TrajectoryError naming
    the field."""
    try:
        names, times, arrays, stamp = messages.trajectory_arrays(msg)
    except messages.MessageError as error:
        raise TrajectoryError(str(error)) from None
    return JointTrajectory(names, times, arrays["positions"], arrays["velocities"],
                           arrays["accelerations"]), stamp


class ControllerNode(SuiteNode):
    NAME = contract.CONTROLLER
    SCHEMA = SCHEMA

    def configure(self, v: dict) -> None:
        robot = load_robot(v["robot_description_file"])
        self.joint_values(v, robot.n)
        joints = v["joints"]
        if sorted(joints) != sorted(robot.joint_names) or len(set(joints)) != len(joints):
            raise StartupError(f"joints: expected a permutation of the model's joints "
                               f"{robot.joint_names}, got {joints}")
        known = None
        if any(v["wrench"]):
            w, zero = np.array(v["wrench"]), np.zeros(6)
            start, stop = v["wrench_start"], v["wrench_stop"]
            known = (lambda t: w if t >= start and not (stop and t >= stop) else zero)
        self.joints = list(joints)
        self.core = Controller(robot, v["control_law"], v["kp"], v["kv"],
                               gravity=v["gravity_compensation"], wrench=known,
                               start_tolerance=v["start_tolerance"],
                               on_start_error=v["on_start_error"])
        # commands and states in ``joints`` order; the core works in the model's order
        self.out_order = np.array([robot.joint_names.index(x) for x in self.joints],
                                  dtype=np.intp)
        self.log.info(f"{v['control_law']} on {robot.name} ({robot.source}), joints {self.joints}")
        # both laws, since control_law may change at run time: B(q) for the sampled bound, and
        # the inverse dynamics of CTC and of PD+G's G(q), before the topics exist, not inside
        # the first answer
        with announce(self.log.info, LAWS, "CTC's and PD+G's inverse dynamics and B(q)"):
            problems = self._sampling_problems(v["control_law"], v["kp"], v["kv"])
            zero = np.zeros(robot.n)
            robot.inverse_dynamics(zero, zero, zero, np.zeros(6))
            robot.gravity(zero)
            robot.inertia(zero)  # CTC's check does without B: a change to PD+G needs it
        for text in problems:
            if v["on_sampling_bound"] == "refuse":
                raise StartupError(text)
            self.log.warning(text)
        self.early = None  # a stamped trajectory that came before any state
        self._topics(robot.n)

    def _topics(self, n: int) -> None:
        self.q = np.zeros(n)
        self.qd = np.zeros(n)
        self.measured = False
        self.now = None  # sim time s of the latest valid state
        self.index_cache: dict[tuple, np.ndarray | str] = {}
        self.cmd_pub = self.publisher(contract.COMMANDS, Float64MultiArray)
        self.state_pubs = [self.publisher(t, JointState) for t in contract.CONTROLLER_STATE]
        self.writers = [self.cmd_pub, *self.state_pubs]
        self.subscription(contract.JOINT_STATES, JointState, self._on_state)
        self.subscription(contract.TRAJECTORY, JointTrajectoryMsg, self._on_trajectory)
        self.cmd_msg = Float64MultiArray()
        self.cmd_msg.layout.dim = [MultiArrayDimension(label="joints", size=n, stride=n)]
        self.state_msgs = [JointState(name=self.joints) for _ in range(3)]
        self.last_stamp = None  # (sec, nanosec) of the last state answered
        self.readers_ready = False
        self.limited = bool(np.isfinite(self.core.effort_limits).any())
        self.saturated = 0
        self.saturation_log = ReasonLog(self.log, level="warning")
        self.state_at = None      # time.monotonic() of the newest valid state
        self.states_lost = False  # state_timeout passed without a valid state (logged once)

    # -- parameters -----------------------------------------------------------
    def _sampling_problems(self, law: str, kp, kv) -> list[str]:
        return sampling_problems(self.core.robot, law, kp, kv, self.values["rate_hz"],
                                 self.values["loop_mode"])

    def apply(self, changes: dict) -> None:
        law = changes.get("control_law", self.core.law)
        kp = changes.get("kp", list(self.core.kp))
        kv = changes.get("kv", list(self.core.kv))
        if {"control_law", "kp", "kv"} & set(changes):
            problems = self._sampling_problems(law, kp, kv)
            if problems:  # whatever on_sampling_bound says: a run must not be killed by a set
                label = {"ctc": "CTC", "pdg": "PD+G"}[law]
                raise ParameterError(f"kp, kv: beyond the sampled {label} stability bound, "
                                     f"refused: {problems[0]}")
        self.core.set_law(law)
        self.core.set_gains(kp, kv)
        if "gravity_compensation" in changes:
            self.core.gravity = changes["gravity_compensation"]

    # -- messages -------------------------------------------------------------
    def _state_order(self, names) -> np.ndarray | str:
        """Indices that put a JointState's arrays in the model's order, or the rejection reason."""
        key = tuple(names)
        cached = self.index_cache.get(key)
        if cached is None:
            cached = messages.joint_order(key, self.core.joint_names)
            if len(self.index_cache) < 64:
                self.index_cache[key] = cached
        return cached

    def _reject_state(self, reason: str):
        self.reject(f"/joint_states rejected: {reason}; no command for this state")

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
        stamp = msg.header.stamp
        self.q, self.qd, self.measured = q, qd, True
        self.now = messages.seconds(stamp)
        self.state_at = time.monotonic()
        if self.early is not None:
            early, self.early = self.early, None
            self._on_trajectory(early)
        if self.states_lost:
            self.states_lost = False
            self.log.info(f"/joint_states again at sim time {self.now:.9f} s: commanding")
        if self.values["wait_for_trajectory"] and self.core.trajectory is None:
            return
        if not self.readers_ready:
            # unanswered, the lockstep simulator re-sends this state: answer once every reader
            # (the simulator, and a recorder that must miss nothing) is matched
            self.readers_ready = self.cmd_pub.get_subscription_count() > 0 and not any(
                self.unmatched_readers(pub.topic_name, self.values["wait_for_readers"])
                for pub in self.writers)
            if not self.readers_ready:
                return
        key = (stamp.sec, stamp.nanosec)
        if key == self.last_stamp:  # a lockstep re-send of a state already answered
            return
        if self.last_stamp is not None and key < self.last_stamp:
            self.log.warning(f"sim time went back to {self.now:.9f} s: the simulator "
                             f"restarted; holding its first position again")
            self.core.restart()
        self.last_stamp = key
        out = self.core.update(self.now, q, qd)
        tau = out.tau
        if not np.isfinite(tau).all():
            self.reject(f"computed torque is not finite ({tau.tolist()}); nothing "
                        f"published (check the model and gains)")
            return
        if self.limited and (tau != out.tau_raw).any():
            self._report_saturation(out.tau_raw)
        order_out = self.out_order
        self.cmd_msg.data = tau[order_out].tolist()
        self.cmd_pub.publish(self.cmd_msg)
        # a topic nobody reads is not built (~20 us a cycle without a recorder): DDS would
        # send it to no one, and a reader matched later never gets old samples (volatile)
        if self.values["publish_state"] and any(p.get_subscription_count()
                                                for p in self.state_pubs):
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
        limits = self.core.effort_limits
        i = int(np.argmax(np.abs(tau_raw) - limits))
        self.saturation_log(f"torque saturated: {self.core.joint_names[i]} at its effort limit "
                            f"{limits[i]:g} N m (the law asked {tau_raw[i]:.6g} N m); "
                            f"{self.saturated} saturated commands so far", key="saturated")

    def _on_trajectory(self, msg):
        if self.now is None and (msg.header.stamp.sec or msg.header.stamp.nanosec):
            # its stamp can only be checked against a sim time, which the first state brings
            if self.early is None:
                self.log.info(f"{contract.TRAJECTORY.name}: stamped "
                              f"{messages.seconds(msg.header.stamp):.6f} s before any "
                              f"{contract.JOINT_STATES.name}: checked against the first state's "
                              f"sim time")
            self.early = msg
            return
        try:
            trajectory, start = trajectory_from_msg(msg)
            warning = self.core.set_trajectory(trajectory, start,
                                               self.q if self.measured else None, self.now,
                                               self.qd if self.measured else None)
        except TrajectoryError as error:
            self.log.error(f"{contract.TRAJECTORY.name} rejected: {error}; the current "
                           f"reference stays")
            return
        if warning:
            self.log.warning(f"{contract.TRAJECTORY.name}: {warning}")
        when = "the next state's sim time" if self.core.starts_on_next_update else \
            f"sim time {self.core.start:.6f} s"
        points = messages.counted(len(trajectory.times), "point")
        self.log.info(f"trajectory accepted: {points} over {trajectory.duration:g} s from {when}")

    def run(self) -> int:
        gc.collect()
        gc.freeze()  # no collector stalls in the loop (the start-up objects are never freed)
        while not self.stop:
            self.spin()
            self._check_state_timeout()
        return 0

    def _check_state_timeout(self) -> None:
        """Commands only answer states: say so once when none came for state_timeout s."""
        timeout = self.values["state_timeout"]
        if (timeout and self.state_at is not None and not self.states_lost
                and time.monotonic() - self.state_at > timeout):
            self.states_lost = True
            self.log.warning(f"no valid /joint_states for state_timeout = {timeout:g} s"
                             f": no commands are published until the simulator is back")


main = entry_point(ControllerNode)

if __name__ == "__main__":
    sys.exit(main())
