"""``arm_planner``: plans the scenario, publishes it, and serves Cartesian replans (an adapter
over ``arm_planner.planner``: parameters -> Scenario and Robot, messages -> arrays,
JointTrajectory -> message).

Topics (``arm_ros.contract``): publishes the trajectory (positions rad, velocities rad/s,
accelerations rad/s^2 at every knot; header.stamp = start_delay, 0 = "start on receipt" as
joint_trajectory_controller reads it) and the planned path (fkine of every knot, frame
base_link, each pose's stamp = its time from start); serves /arm_planner/cartesian_path
(flange poses, each stamp = its time from the start, frame base_link or ""), planned from the
first /joint_states after the request (subscribed only while a replan waits). Parameters:
``arm_planner.parameters``.

A replan starts from the current joint positions at rest (clamped: zero velocity); if the first
pose has t > 0 the arm moves there in joint space, if t = 0 it must be the current flange pose.
"""
from __future__ import annotations

import sys

import numpy as np
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from arm_planner.cartesian import CartesianPath
from arm_planner.errors import PathError, PlanningError, ScenarioError
from arm_planner.parameters import SCHEMA
from arm_planner.planner import make_plan, plan_from_state
from arm_planner.scenario import LimitOptions, load_scenario
from arm_ros import contract, messages
from arm_ros.node import StartupError, SuiteNode, entry_point, load_robot

# Above this joint speed the arm is not at rest when a replan (which starts at rest) begins.
MOVING_RAD_S = 0.05


def cartesian_path_from_msg(msg) -> CartesianPath:
    """The message's poses as a CartesianPath; PathError naming the pose and the reason."""
    try:
        return CartesianPath(*messages.path_arrays(msg))
    except messages.MessageError as error:
        raise PathError(str(error)) from None


class PlannerNode(SuiteNode):
    """The ``arm_planner`` node (see the module docstring for parameters and topics)."""

    NAME = contract.PLANNER
    SCHEMA = SCHEMA

    def configure(self, v: dict) -> None:
        self.robot = load_robot(v["robot_description_file"])
        try:
            self.scenario = load_scenario(v["scenario_file"], self.robot) \
                if v["scenario_file"] else None
        except (ScenarioError, ValueError) as exc:
            raise StartupError(f"scenario_file: {exc}") from None
        self.trajectory_pub = self.publisher(contract.TRAJECTORY, JointTrajectoryMsg)
        self.path_pub = self.publisher(contract.PLANNED_PATH, PathMsg)
        # /joint_states comes at the simulator's rate (1 kHz): a standing subscription would
        # cost a quarter of a core in rclpy callbacks, so the node subscribes only while a
        # replan waits for the current state.
        self.pending: CartesianPath | None = None
        self.state_sub = None
        self.state_timer = None
        self.ready_timer = None
        self.subscription(contract.CARTESIAN_PATH, PathMsg, self._on_path)
        if self.scenario is not None:
            self._plan_scenario()
        else:
            self.log.info(f"no scenario_file: waiting for paths on {contract.CARTESIAN_PATH.name}")

    def run(self) -> int:
        while not self.stop:
            self.spin()
        return 0

    # -- start-up -----------------------------------------------------------
    def _plan_scenario(self):
        """Plan the scenario and publish it with time zero at sim time start_delay."""
        v = self.values
        try:
            result = make_plan(self.scenario, self.robot, v["spline"], v["points_per_segment"])
        except PlanningError as exc:
            raise StartupError(f"scenario cannot be planned: {exc}") from None
        # latched, but a reader discovered after this node has gone would miss it: publish
        # once every reader is matched (a run's recorder), checked every 20 ms
        if not self._publish_when_matched(result):
            self.ready_timer = self.wall_timer(0.02, lambda: self._publish_when_matched(result))

    def _publish_when_matched(self, result) -> bool:
        if any(self.unmatched_readers(pub.topic_name, self.values["wait_for_readers"])
               for pub in (self.trajectory_pub, self.path_pub)):
            return False
        if self.ready_timer is not None:
            self.node.destroy_timer(self.ready_timer)
            self.ready_timer = None
        delay = self.values["start_delay"]
        self._publish(result.trajectory, delay)
        scaled = f", slowed {result.time_scale:.4g}x to fit the limits" \
            if result.time_scale > 1.0 else ""
        self.log.info(
            f"published scenario '{self.scenario.name}' ({self.scenario.kind}): "
            f"{messages.counted(len(result.trajectory.times), 'point')}, "
            f"{self.values['spline']} spline, "
            f"{result.trajectory.duration:.6g} s, stamp {delay:.6g} s{scaled}")
        return True

    # -- run time -----------------------------------------------------------
    def _on_path(self, msg: PathMsg):
        """A replan request: validate it now, plan it when the next /joint_states arrives."""
        try:
            path = cartesian_path_from_msg(msg)
        except PathError as exc:
            self._reject(exc)
            return
        if self.pending is not None:
            self.log.warning(f"{contract.CARTESIAN_PATH.name}: a newer path replaces the one "
                             f"waiting for {contract.JOINT_STATES.name}")
        self.pending = path
        if self.state_sub is None:
            self.state_sub = self.subscription(contract.JOINT_STATES, JointState, self._on_state)
            self.state_timer = self.wall_timer(self.values["state_timeout"],
                                               self._on_state_timeout)

    def _on_state(self, msg: JointState):
        """The state a waiting replan starts from: plan, publish (or reject), stop listening."""
        path, self.pending = self.pending, None
        self._stop_waiting()
        if path is None:
            return
        try:
            q_now, now = self._joint_state(msg)
            limits = self.scenario.limits if self.scenario is not None else LimitOptions()
            profile = self.scenario.profile if self.scenario is not None else "linear"
            trajectory, factor = plan_from_state(self.robot, path, q_now, self.values["spline"],
                                                 self.values["points_per_segment"], limits,
                                                 profile)
        except (PathError, PlanningError) as exc:
            self._reject(exc)
            return
        stamp = now + self.values["replan_lead"]
        self._publish(trajectory, stamp)
        speed = np.abs(np.asarray(msg.velocity, dtype=float)) if len(msg.velocity) else None
        if speed is not None and np.all(np.isfinite(speed)) and speed.max() > MOVING_RAD_S:
            self.log.warning(
                f"the arm moves at up to {speed.max():.3g} rad/s: the replan starts at rest "
                f"from the measured position, so the reference steps in velocity")
        scaled = f", slowed {factor:.4g}x to fit the limits" if factor > 1.0 else ""
        self.log.info(f"replanned {messages.counted(len(path), 'pose')}: "
                      f"{messages.counted(len(trajectory.times), 'point')}, "
                      f"{trajectory.duration:.6g} s, stamp {stamp:.9g} s{scaled}")

    def _on_state_timeout(self):
        self.pending = None
        self._stop_waiting()
        self._reject(PathError(f"no {contract.JOINT_STATES.name} within "
                               f"{self.values['state_timeout']:g} s: the current joint state is "
                               f"unknown"))

    def _stop_waiting(self):
        if self.state_timer is not None:
            self.node.destroy_timer(self.state_timer)
            self.state_timer = None
        if self.state_sub is not None:
            self.node.destroy_subscription(self.state_sub)
            self.state_sub = None

    def _reject(self, reason: Exception):
        self.log.error(f"{contract.CARTESIAN_PATH.name} rejected: {reason}; nothing published")

    def _joint_state(self, msg: JointState) -> tuple[np.ndarray, float]:
        """(n,) rad in the robot's joint order and the state's stamp s; PathError if unusable."""
        try:
            return messages.joint_positions(msg, self.robot.joint_names)
        except messages.MessageError as error:
            raise PathError(f"{contract.JOINT_STATES.name}: {error}") from None

    def _publish(self, trajectory, stamp: float):
        t = trajectory
        self.trajectory_pub.publish(messages.trajectory_msg(
            t.joint_names, t.times, t.positions, t.velocities, t.accelerations, stamp))
        self.path_pub.publish(messages.path_msg(t.times, [self.robot.fkine(q) for q in t.positions],
                                                stamp))


main = entry_point(PlannerNode)

if __name__ == "__main__":
    sys.exit(main())
